//! Writing files whole or not at all.

use crate::{Error, Result};
use std::path::Path;

/// Runs `write` on a temporary next to `path`, then renames it: `path` is written whole or not at
/// all.
pub fn atomically(path: &Path, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let ext = path.extension().map(|e| e.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = path.with_extension(format!("partial.{ext}"));
    if let Err(e) = write(&tmp) {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    std::fs::rename(&tmp, path).map_err(|e| Error::file(path, e))
}
