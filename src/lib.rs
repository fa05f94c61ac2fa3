//! gastereo: GA-Net stereo matching as WGSL compute kernels on wgpu, with a CPU reference.
//!
//! The crates, in the direction they depend on each other: `gastereo-core` (tensors, shapes, the
//! graph), `gastereo-ref` (CPU reference) and `gastereo-gpu` (wgpu kernels), `gastereo-models`
//! (architectures, weights, preprocessing), `gastereo-io` (files), `gastereo-infer` (the
//! inference library: models, backends, range, filters); this package adds the `gastereo`
//! command.

pub use gastereo_infer::{auto_range, border, default_model, engine, metadata, regression, scale, weighted_median};

pub use gastereo_core as core;
pub use gastereo_gpu as gpu;
pub use gastereo_infer as infer;
pub use gastereo_io as io;
pub use gastereo_models as models;
pub use gastereo_ref as reference;
