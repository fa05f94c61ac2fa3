//! The wgpu runtime: device and adapter choice, pipeline cache, buffer pool, tensors on the device,
//! dispatch recording with binding windows, and GPU-timestamp timing.

mod device;
mod dispatch;
mod pipelines;
mod pool;
mod split;
mod tensor;
mod timing;

pub mod validation;

pub use device::{adapters, Gpu, GpuOptions};
pub use dispatch::{grid, Kernel, Shader, Window};
pub use split::pieces;
pub use tensor::{Blocks, GpuTensor};
pub use timing::KernelTimes;
