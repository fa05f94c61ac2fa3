//! The built-in model: GA-Net-1r2 trained by gastereo on its own synthetic scenes
//! (docs/model-card.md says how), embedded so that `infer` and `eval` need no weights file.

use gastereo_core::{Error, Result};
use gastereo_models::weights::{parse_safetensors, Checkpoint};
use std::path::Path;

const BYTES: &[u8] = include_bytes!("../../../assets/default-model/ganet1-synthetic.safetensors");

/// What errors call the embedded weights.
const SOURCE: &str = "built-in model";

/// The embedded weights, with their architecture, maximum disparity and provenance.
pub fn load() -> Result<Checkpoint> {
    parse_safetensors(BYTES, Path::new(SOURCE))
}

/// The model's name from its metadata, such as `gastereo-ganet1r-synthetic-5`.
pub fn name() -> Result<String> {
    load()?.meta.get("name").cloned().ok_or_else(|| Error::file(Path::new(SOURCE), "no name in the metadata"))
}
