//! gastereo: GA-Net stereo matching as WGSL compute kernels on wgpu, with a CPU reference.
//!
//! The crates, in the direction they depend on each other: `gastereo-core` (tensors, shapes, the
//! graph), `gastereo-ref` (CPU reference) and `gastereo-gpu` (wgpu kernels), `gastereo-models`
//! (architectures, weights, preprocessing), `gastereo-io` (files); this package adds the
//! inference engine and the `gastereo` command.

pub mod engine;

pub use gastereo_core as core;
pub use gastereo_gpu as gpu;
pub use gastereo_io as io;
pub use gastereo_models as models;
pub use gastereo_ref as reference;
