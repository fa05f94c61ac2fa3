//! The architectures gastereo knows and what their inputs must look like.

use gastereo_core::{Error, Result};
use std::fmt;
use std::str::FromStr;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Arch {
    /// `models/GANet_deep.py`, the released model: 22 3D convolutions, 7 SGA, 2 LGA.
    GanetDeep,
    /// `models/GANet11.py`: 11 3D convolutions, 4 SGA, 2 LGA.
    Ganet11,
    /// The paper's real-time GA-Net-1 (gastereo's definition, see `ganet1`): 1/4 resolution, one 3D
    /// convolution, one SGA, no LGA.
    Ganet1,
    /// GA-Net-1 followed by gastereo's refinement of its disparity at full resolution, guided by the
    /// left image (see `ganet1`).
    Ganet1Refined,
    /// GA-Net-1r with a second SGA layer on its cost volume, guided by a second guidance head (see
    /// `ganet1`).
    Ganet1Refined2,
    /// GA-Net-1r2 with a second refinement that sees the right view: full-resolution features of
    /// both views, the right ones warped by the disparity (see `ganet1`).
    Ganet1Refined3,
    /// The paper's GA-Net-2 (gastereo's definition, see `ganet_n`): the official feature net and
    /// guidance, two 3D convolutions, one SGA, LGA.
    Ganet2,
    /// The paper's GA-Net-3 (see `ganet_n`): three 3D convolutions, two SGA, LGA.
    Ganet3,
    /// The paper's GA-Net-7 (see `ganet_n`): seven 3D convolutions in an hourglass, two SGA, LGA.
    Ganet7,
}

impl Arch {
    pub const ALL: [Arch; 9] = [
        Arch::GanetDeep,
        Arch::Ganet11,
        Arch::Ganet1,
        Arch::Ganet1Refined,
        Arch::Ganet1Refined2,
        Arch::Ganet1Refined3,
        Arch::Ganet2,
        Arch::Ganet3,
        Arch::Ganet7,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Arch::GanetDeep => "ganet-deep",
            Arch::Ganet11 => "ganet11",
            Arch::Ganet1 => "ganet-1",
            Arch::Ganet1Refined => "ganet-1r",
            Arch::Ganet1Refined2 => "ganet-1r2",
            Arch::Ganet1Refined3 => "ganet-1r3",
            Arch::Ganet2 => "ganet-2",
            Arch::Ganet3 => "ganet-3",
            Arch::Ganet7 => "ganet-7",
        }
    }

    /// GA-Net-1 and its refinements: the real-time models at 1/4 resolution (`ganet1`).
    pub fn is_real_time(self) -> bool {
        matches!(self, Arch::Ganet1 | Arch::Ganet1Refined | Arch::Ganet1Refined2 | Arch::Ganet1Refined3)
    }

    /// Inputs are zero-padded to a multiple of this (how far the feature net goes down: 1/48, or
    /// 1/16 for GA-Net-1).
    pub fn multiple(self) -> usize {
        if self.is_real_time() {
            16
        } else {
            48
        }
    }

    /// The prefixes of the tensors that training has and weights for inference may lack, so that
    /// `train --init` makes them fresh: the official models' extra training heads (disp0, disp1) and
    /// GA-Net-7's (disp0),
    /// GA-Net-1r's refinement, when it starts from GA-Net-1 weights, GA-Net-1r2's second SGA,
    /// when it starts from GA-Net-1r weights, and GA-Net-1r3's matching refinement, when it starts
    /// from GA-Net-1r2 weights.
    pub fn training_only(self) -> &'static [&'static str] {
        match self {
            Arch::GanetDeep | Arch::Ganet11 => &["cost_agg.disp0.", "cost_agg.disp1."],
            Arch::Ganet7 => &["cost_agg.disp0."],
            Arch::Ganet1 | Arch::Ganet2 | Arch::Ganet3 => &[],
            Arch::Ganet1Refined => &["refine."],
            Arch::Ganet1Refined2 => &["refine.", "cost_agg.sga2.", "guidance.weight_sg2."],
            Arch::Ganet1Refined3 => &["refine.", "cost_agg.sga2.", "guidance.weight_sg2.", "match."],
        }
    }

    /// The maximum disparity must be a multiple of this: the cost volume's scale (1/3, 1/4),
    /// times 4 where its disparity axis is halved twice.
    pub fn max_disp_multiple(self) -> usize {
        if self.is_real_time() {
            4
        } else {
            12
        }
    }
}

impl fmt::Display for Arch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Arch {
    type Err = Error;

    fn from_str(s: &str) -> Result<Arch> {
        Arch::ALL.into_iter().find(|a| a.name() == s).ok_or_else(|| {
            let known: Vec<&str> = Arch::ALL.iter().map(|a| a.name()).collect();
            Error::shape("arch", format!("unknown architecture {s:?}; known: {}", known.join(", ")))
        })
    }
}
