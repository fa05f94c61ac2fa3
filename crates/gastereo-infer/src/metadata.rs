//! Settings that weights carry in their metadata, which flags override.

use gastereo_core::{Error, Result};
use gastereo_models::weights::Checkpoint;

/// A number of pixels: `flag` if given, else what `ckpt` records under `key`, else none; 0 is none.
pub fn pixels(ckpt: &Checkpoint, key: &str, flag: Option<usize>) -> Result<Option<usize>> {
    let n = match flag {
        Some(n) => n,
        None => match ckpt.meta.get(key) {
            None => 0,
            Some(s) => s
                .parse()
                .map_err(|_| Error::weights(&ckpt.path, format!("metadata {key} {s:?} is not a number of pixels")))?,
        },
    };
    Ok((n > 0).then_some(n))
}
