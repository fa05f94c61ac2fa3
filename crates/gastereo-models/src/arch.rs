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
}

impl Arch {
    pub const ALL: [Arch; 2] = [Arch::GanetDeep, Arch::Ganet11];

    pub fn name(self) -> &'static str {
        match self {
            Arch::GanetDeep => "ganet-deep",
            Arch::Ganet11 => "ganet11",
        }
    }

    /// Inputs are zero-padded to a multiple of this (the feature net goes down to 1/48).
    pub fn multiple(self) -> usize {
        48
    }

    /// The maximum disparity must be a multiple of this (1/3 resolution, then halved twice).
    pub fn max_disp_multiple(self) -> usize {
        12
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
