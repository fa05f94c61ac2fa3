//! Every op, one module per op family (named as in `gastereo-ref`, `gastereo-gpu` and `shaders/`):
//! the CPU reference against finite differences and PyTorch fixtures, and the GPU against the CPU.

mod common;

mod batch_norm;
mod binding_limit;
mod conv;
mod conv_transpose;
mod cost_volume;
mod cost_volume_conv;
mod disparity_confidence;
mod disparity_regression;
mod elementwise;
mod l1_normalize;
mod lga;
mod matmul;
mod resize;
mod sga;
mod smooth_l1;
mod softmin;
mod warp;
