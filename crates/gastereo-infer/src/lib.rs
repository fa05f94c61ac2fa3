//! GA-Net stereo inference: a model (a weights file, an official checkpoint or the built-in
//! model) on a backend (a GPU through wgpu, the native CPU backend, or the CPU reference), each
//! pair's disparity range found or given, the pair resized to fit it, and the model's filters of
//! the map. The `gastereo` command, the Python package and the browser build call this API.
//!
//! ```
//! use gastereo_infer::Model;
//! use gastereo_io::images::RgbImage;
//!
//! // A textured pair whose right view is the left shifted by 3 px.
//! let (w, h) = (96, 32);
//! let texture = |x: usize, y: usize| ((x * 37 + y * 11) % 17) as f32 / 16.0;
//! let view = |shift: usize| RgbImage {
//!     width: w,
//!     height: h,
//!     planes: (0..3 * w * h).map(|i| texture((i % w) + shift, (i / w) % h)).collect(),
//! };
//! let (left, right) = (view(0), view(3));
//! let mut model = Model::builtin()?;
//! let out = model.infer(&left, &right)?;
//! assert_eq!(out.disparity.shape(), [h, w]);
//! println!("{}", out.describe()); // "range found 0–… px (…), run at 1.75× (192 there)"
//! # Ok::<(), gastereo_core::Error>(())
//! ```

pub mod auto_range;
pub mod border;
pub mod confidence;
#[cfg(feature = "builtin")]
pub mod default_model;
pub mod devices;
pub mod engine;
pub mod metadata;
pub mod model;
pub mod regression;
pub mod runtime_dir;
pub mod scale;
pub mod weighted_median;

pub use engine::{Device, Engine, Inferred};
pub use gastereo_cpu::Precision;
pub use model::{Model, Options};
