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
}

impl Arch {
    pub const ALL: [Arch; 6] =
        [Arch::GanetDeep, Arch::Ganet11, Arch::Ganet1, Arch::Ganet1Refined, Arch::Ganet1Refined2, Arch::Ganet1Refined3];

    pub fn name(self) -> &'static str {
        match self {
            Arch::GanetDeep => "ganet-deep",
            Arch::Ganet11 => "ganet11",
            Arch::Ganet1 => "ganet-1",
            Arch::Ganet1Refined => "ganet-1r",
            Arch::Ganet1Refined2 => "ganet-1r2",
            Arch::Ganet1Refined3 => "ganet-1r3",
        }
    }

    /// Inputs are zero-padded to a multiple of this (how far the feature net goes down: 1/48, or
    /// 1/16 for GA-Net-1).
    pub fn multiple(self) -> usize {
        match self {
            Arch::GanetDeep | Arch::Ganet11 => 48,
            Arch::Ganet1 | Arch::Ganet1Refined | Arch::Ganet1Refined2 | Arch::Ganet1Refined3 => 16,
        }
    }

    /// The prefixes of the tensors that training has and weights for inference may lack, so that
    /// `train --init` makes them fresh: the official models' extra training heads (disp0, disp1),
    /// GA-Net-1r's refinement, when it starts from GA-Net-1 weights, GA-Net-1r2's second SGA,
    /// when it starts from GA-Net-1r weights, and GA-Net-1r3's matching refinement, when it starts
    /// from GA-Net-1r2 weights.
    pub fn training_only(self) -> &'static [&'static str] {
        match self {
            Arch::GanetDeep | Arch::Ganet11 => &["cost_agg.disp0.", "cost_agg.disp1."],
            Arch::Ganet1 => &[],
            Arch::Ganet1Refined => &["refine."],
            Arch::Ganet1Refined2 => &["refine.", "cost_agg.sga2.", "guidance.weight_sg2."],
            Arch::Ganet1Refined3 => &["refine.", "cost_agg.sga2.", "guidance.weight_sg2.", "match."],
        }
    }

    /// The maximum disparity must be a multiple of this: the cost volume's scale (1/3, 1/4),
    /// times 4 where its disparity axis is halved twice.
    pub fn max_disp_multiple(self) -> usize {
        match self {
            Arch::GanetDeep | Arch::Ganet11 => 12,
            Arch::Ganet1 | Arch::Ganet1Refined | Arch::Ganet1Refined2 | Arch::Ganet1Refined3 => 4,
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
