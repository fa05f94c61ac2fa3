//! The CPU reference of every gastereo op, forward and backward.
//!
//! Plain loops, generic over f32 (to compare with the GPU) and f64 (for finite differences). This
//! crate is the specification: each module states the official semantics it reproduces. Module names
//! match the GPU modules in `gastereo-gpu`, the kernels in `shaders/` and the tests in `tests/ops/`.

pub mod batch_norm;
pub mod conv;
pub mod conv_transpose;
pub mod cost_volume;
pub mod cost_volume_conv;
pub mod disparity_confidence;
pub mod disparity_regression;
pub mod elementwise;
pub mod executor;
pub mod kernels;
pub mod l1_normalize;
pub mod lga;
pub mod matmul;
pub mod resize;
pub mod sga;
pub mod smooth_l1;
pub mod softmin;
pub mod warp;
