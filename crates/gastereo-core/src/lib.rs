//! Shapes, host tensors, op parameters and errors: the vocabulary every gastereo backend shares.
//!
//! Tensors are row-major (C order) like PyTorch's contiguous tensors: NCHW for 2D feature maps,
//! NCDHW for cost volumes.

pub mod collective;
mod error;
pub mod executor;
pub mod files;
pub mod fusion;
pub mod graph;
pub mod interpreter;
pub mod kernels;
pub mod ops;
mod params;
mod random;
pub mod shapes;
mod tensor;

pub use error::{Error, Result};
pub use executor::Executor;
pub use params::*;
pub use random::SeededRng;
pub use tensor::{Real, Tensor};
