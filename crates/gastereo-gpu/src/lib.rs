//! The wgpu runtime and the WGSL kernels of every gastereo op.
//!
//! Each op module mirrors the module of the same name in `gastereo-ref` and loads
//! `shaders/<module>.wgsl`. Tensors may be larger than one storage binding: every op splits its
//! work into dispatches whose windows fit, along an axis where the split is exact.

pub mod resize;
pub mod runtime;

mod axis;
pub mod disparity_confidence;
pub mod disparity_regression;
pub mod l1_normalize;
pub mod lga;
pub mod matmul;
pub mod smooth_l1;
pub mod softmin;
pub mod warp;

pub use executor::GpuExecutor;
pub use runtime::{adapters, Gpu, GpuOptions, GpuTensor, KernelTimes};
pub mod batch_norm;
pub mod conv;
pub mod conv_transpose;
pub mod cost_volume;
pub mod cost_volume_conv;
pub mod elementwise;
pub mod executor;
pub mod kernels;
pub mod sga;
