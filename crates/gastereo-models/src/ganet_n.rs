//! The paper's GA-Net-N family (its Table "Comparisons of different cost aggregation methods": N
//! 3D convolutions and a few GA layers for the cost aggregation, the feature extraction fixed). The
//! paper lists their sizes but gives a layer table only for GA-Net-15, and the official code only
//! `GANet11` and `GANet_deep`; so this is gastereo's definition, cut from that table with the
//! official blocks and names: the official feature net, cost volume and guidance branch (`ganet`,
//! only the SGA heads used), then
//!
//! | `cost_agg` | GA-Net-2 | GA-Net-3 | GA-Net-7 | GA-Net-15's layers |
//! |---|---|---|---|---|
//! | `conv_start`: 3×3×3 conv 64→32, BN | ✓ | ✓ | ✓ | [1] |
//! | `sga1`: SGA (guidance `sg1`), BN, ReLU, skip | with `conv_refine` (3D conv 32→32, BN) | with `conv_refine` | bare | [2] and [3], add (1,3) |
//! | `sga2`: SGA (guidance `sg2`), as `sga1` | | with `conv_refine` | | |
//! | `conv1a`, `conv2a`: 3D conv s2 32→48, 48→64 | | | ✓ | [4], [5] |
//! | `deconv2a`, `deconv1a`: `Conv2x` 3D deconvs 64→48, 48→32 with skips | | | ✓ | [6]–[9] |
//! | `sga2` after the hourglass, bare | | | ✓ | [10] |
//! | `disp1`: 3D conv 32→1, up-sampling, LGA, softmin, LGA, regression (`DispAgg`) | ✓ | ✓ | ✓ | final output |
//! | 3D convolutions (N); SGA layers and the LGA stage | 2; 1 + 1 | 3; 2 + 1 | 7; 2 + 1 | 15; 3 + 1 |
//!
//! GA-Net-2 is the paper's "two GA layers and two 3D convolutions" and GA-Net-7 its "three GA
//! layers and seven 3D convolutions", counting the LGA stage (LGA, softmin, LGA) as one; GA-Net-3 (of which the paper says only its size) is GA-Net-2
//! with a second refined SGA block, the ablation's "+2 SGA". GA-Net-7 is GA-Net-11 (the official
//! `GANet11`) without the SGA blocks at 1/6 and 1/12 (`sga11`, `sga12`) and without the refining
//! convolutions of `sga1` and `sga2`, so the names it shares with `GANet11` are its tensors.
//!
//! Training heads: GA-Net-7 also trains `disp0` after `sga1` (the official `Disp`, loss weight
//! 0.4, the final head 1.2, as `GANet11`); GA-Net-2 and -3 train their one head with weight 1.
//!
//! Parameters beside the paper's (`tests/architecture.rs` prints them; README): 2.73, 2.95 and
//! 3.42 M against 0.7, 0.8 and 1.3 M. The official feature net with the 2D convolutions around it
//! holds 2.40 M, more than the paper's GA-Net-2 in all, so the paper's counts are of a smaller
//! feature net; what the members add over GA-Net-2 (0.22 and 0.69 M) is near the paper's (0.1 and
//! 0.6 M). FLOPs at 1000×300: 527, 681 and 848 G (GANet11: 1215 G).

use crate::builder::{Builder, Kind};
use crate::ganet::{disp_agg, Guidance};
use crate::Arch;
use gastereo_core::graph::Value;
use gastereo_core::Result;

/// The cost aggregation of GA-Net-2, -3 or -7 on the cost volume `cv`; its heads and their loss
/// weights (the training head only when `b` trains).
pub(crate) fn cost_aggregation(
    b: &mut Builder,
    arch: Arch,
    cv: Value,
    g: &Guidance,
    max_disp: usize,
) -> Result<Vec<(Value, f64)>> {
    let k3: &[usize] = &[3, 3, 3];
    let x = b.basic_conv("conv_start", cv, 32, Kind::Conv3d, k3, 1, 1, false)?;
    match arch {
        Arch::Ganet2 => {
            let x = b.sga_block("sga1", x, g.sg["sg1"], true)?;
            Ok(vec![(disp_agg(b, "disp1", x, g.lg1, g.lg2, max_disp)?, 1.0)])
        }
        Arch::Ganet3 => {
            let x = b.sga_block("sga1", x, g.sg["sg1"], true)?;
            let x = b.sga_block("sga2", x, g.sg["sg2"], true)?;
            Ok(vec![(disp_agg(b, "disp1", x, g.lg1, g.lg2, max_disp)?, 1.0)])
        }
        Arch::Ganet7 => {
            let mut heads = Vec::new();
            let rem0 = b.sga_block("sga1", x, g.sg["sg1"], false)?;
            if b.training() {
                heads.push((b.disp("disp0", rem0, 3, max_disp)?, 0.4));
            }
            let rem1 = b.basic_conv("conv1a", rem0, 48, Kind::Conv3d, k3, 2, 1, true)?;
            let x = b.basic_conv("conv2a", rem1, 64, Kind::Conv3d, k3, 2, 1, true)?;
            let x = b.conv2x("deconv2a", x, rem1, 48, Kind::Deconv3d, true)?;
            let x = b.conv2x("deconv1a", x, rem0, 32, Kind::Deconv3d, false)?;
            let x = b.sga_block("sga2", x, g.sg["sg2"], false)?;
            heads.push((disp_agg(b, "disp1", x, g.lg1, g.lg2, max_disp)?, 1.2));
            Ok(heads)
        }
        _ => unreachable!("{arch} is not of the GA-Net-N family"),
    }
}
