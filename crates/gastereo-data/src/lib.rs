//! Training data: stereo pairs with ground truth from list files or generated scenes, standardized
//! as the official loader does, cropped at random and batched on background threads.

mod camera;
pub mod dataset;
pub mod layouts;
pub mod loader;
pub mod sample;
mod solid;
mod supersample;
pub mod synth;
mod textures;

pub use dataset::Dataset;
pub use sample::Sample;
