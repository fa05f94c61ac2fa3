//! The disparity regression's window. The official regression averages every plane, so where a
//! pixel's distribution has two modes (a depth edge: the foreground and the background beside it)
//! its disparity comes out between them, right on neither; averaging only the planes near the most
//! probable one keeps it on one side (`Op::DisparityRegression`). Models record the window they
//! were chosen with in their metadata; the official checkpoints have none and regress as the
//! official code does.

use gastereo_core::{Error, Result};
use gastereo_models::weights::Checkpoint;

/// The metadata key of the window, in planes on either side of the most probable one.
pub const WINDOW_KEY: &str = "regression_window";

/// `--window`: planes on either side of the most probable one, or `all` (the official regression).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Window(pub Option<usize>);

impl std::str::FromStr for Window {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Window, String> {
        match s {
            "all" => Ok(Window(None)),
            _ => s.parse().map(|k| Window(Some(k))).map_err(|_| format!("{s:?}: give a number of planes or `all`")),
        }
    }
}

/// The window `flag` asks for, else the one `ckpt` records, else every plane.
pub fn window(ckpt: &Checkpoint, flag: Option<Window>) -> Result<Option<usize>> {
    if let Some(Window(k)) = flag {
        return Ok(k);
    }
    ckpt.meta
        .get(WINDOW_KEY)
        .map(|s| {
            s.parse().map_err(|_| {
                Error::weights(&ckpt.path, format!("metadata {WINDOW_KEY} {s:?} is not a number of planes"))
            })
        })
        .transpose()
}

/// ", regression over ±8 planes" for a summary, or nothing for the official regression.
pub fn describe(window: Option<usize>) -> String {
    window.map_or(String::new(), |k| format!(", regression over ±{k} planes"))
}
