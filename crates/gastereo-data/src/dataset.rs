//! Where training pairs come from: a list file (`LEFT RIGHT DISP` per line, relative to the
//! list's folder) or the synthetic scene generator.

use crate::sample::Sample;
use crate::synth;
use gastereo_core::{Error, Result, SeededRng};
use gastereo_io::{disparity, images};
use std::path::{Path, PathBuf};

pub trait Dataset: Send + Sync {
    /// The number of pairs; `None` for an unlimited source.
    fn pairs(&self) -> Option<usize>;
    /// Pair `index` (modulo the length), images in [0, 1], not yet standardized.
    fn get(&self, index: u64) -> Result<Sample>;
    /// One line for the logs.
    fn describe(&self) -> String;
}

/// Synthetic scenes of a fixed size; scene `index` is the same on every run with this seed.
pub struct Synthetic {
    pub seed: u64,
    pub height: usize,
    pub width: usize,
    pub max_disp: f32,
    /// Each scene rendered smaller by a factor drawn in [1, zoom] and up-sampled back
    /// ([`synth::zoomed_scene`]); 1 renders every scene at its size.
    pub zoom: f32,
    /// What shares of the scenes get more ([`synth::Mix`]).
    pub mix: synth::Mix,
}

impl Dataset for Synthetic {
    fn pairs(&self) -> Option<usize> {
        None
    }

    fn get(&self, index: u64) -> Result<Sample> {
        let seed = self.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ index;
        let zoom = if self.zoom <= 1.0 { 1.0 } else { SeededRng::new(seed ^ 0x2004).between(1.0, self.zoom) };
        Ok(synth::zoomed_scene(seed, self.height, self.width, self.max_disp, zoom, self.mix))
    }

    fn describe(&self) -> String {
        let mut zoom = if self.zoom > 1.0 { format!(", zoomed up to {}×", self.zoom) } else { String::new() };
        for (share, what) in [
            (self.mix.solid, "built in 3D"),
            (self.mix.near, "with a near plant"),
            (self.mix.perspective, "in perspective"),
            (self.mix.thin, "of the 3D ones with thin structures"),
            (self.mix.camera, "through real cameras"),
        ] {
            if share > 0.0 {
                zoom += &format!(", {:.0} % {what}", 100.0 * share);
            }
        }
        format!("synthetic scenes {}×{} (seed {}{zoom})", self.height, self.width, self.seed)
    }
}

/// The lines of a list file that name files, with their line numbers: blank lines and `#`
/// comments skipped, each field a path relative to the list's folder.
fn lines(path: &Path) -> Result<Vec<(usize, Vec<PathBuf>)>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::file(path, e))?;
    let dir = path.parent().unwrap_or(Path::new("."));
    Ok(text
        .lines()
        .enumerate()
        .map(|(i, line)| (i + 1, line.split_whitespace().collect::<Vec<_>>()))
        .filter(|(_, fields)| !fields.is_empty() && !fields[0].starts_with('#'))
        .map(|(n, fields)| (n, fields.iter().map(|f| dir.join(f)).collect()))
        .collect())
}

/// The pairs of a list of `LEFT RIGHT` lines for inference (a third column, the ground truth of
/// `eval` lists, is allowed and ignored), with their line numbers.
pub fn pairs(path: &Path) -> Result<Vec<(usize, PathBuf, PathBuf)>> {
    lines(path)?
        .into_iter()
        .map(|(line, fields)| match &fields[..] {
            [l, r] | [l, r, _] => Ok((line, l.clone(), r.clone())),
            _ => Err(Error::file(
                path,
                format!("line {line}: expected \"LEFT RIGHT [DISP]\", got {} fields", fields.len()),
            )),
        })
        .collect()
}

/// One pair of a list file and the line it is on.
#[derive(Clone, Debug)]
pub struct Entry {
    pub left: PathBuf,
    pub right: PathBuf,
    pub disp: PathBuf,
    pub line: usize,
}

pub struct ListFile {
    pub path: PathBuf,
    pub entries: Vec<Entry>,
}

impl ListFile {
    /// Reads a list: `LEFT RIGHT DISP` per line, blank lines and `#` comments skipped.
    pub fn open(path: &Path) -> Result<ListFile> {
        let mut entries = Vec::new();
        for (line, fields) in lines(path)? {
            let [left, right, disp] = &fields[..] else {
                return Err(Error::file(
                    path,
                    format!("line {line}: expected LEFT RIGHT DISP, got {} fields", fields.len()),
                ));
            };
            entries.push(Entry { left: left.clone(), right: right.clone(), disp: disp.clone(), line });
        }
        if entries.is_empty() {
            return Err(Error::file(path, "the list names no pair"));
        }
        Ok(ListFile { path: path.to_path_buf(), entries })
    }

    /// An error unless some pair is at least `crop` (h, w): a crop larger than every image would
    /// train on padding alone. Reads only the left images' headers.
    pub fn check_crop(&self, crop: (usize, usize)) -> Result<()> {
        let mut largest = (0, 0);
        for e in &self.entries {
            let (w, h) = image::image_dimensions(&e.left).map_err(|err| {
                Error::Invalid(format!("{} line {}: {}: {err}", self.path.display(), e.line, e.left.display()))
            })?;
            let (h, w) = (h as usize, w as usize);
            if h >= crop.0 && w >= crop.1 {
                return Ok(());
            }
            largest = (largest.0.max(h), largest.1.max(w));
        }
        Err(Error::Invalid(format!(
            "--crop {}x{} is larger than every image of {} (the largest are {}×{} pixels high and wide)",
            crop.0,
            crop.1,
            self.path.display(),
            largest.0,
            largest.1
        )))
    }

    /// Pair `e`, its files checked against each other; an error names the file and its line.
    pub fn read(&self, e: &Entry) -> Result<Sample> {
        let at = |err: Error| Error::Invalid(format!("{} line {}: {err}", self.path.display(), e.line));
        let left = images::read_rgb(&e.left).map_err(at)?;
        let right = images::read_rgb(&e.right).map_err(at)?;
        let disp = disparity::read(&e.disp).map_err(at)?;
        let size = |w: usize, h: usize| format!("{w}×{h}");
        if (right.width, right.height) != (left.width, left.height) {
            return Err(at(Error::file(
                &e.right,
                format!("is {}, the left image {}", size(right.width, right.height), size(left.width, left.height)),
            )));
        }
        if disp.shape() != [left.height, left.width] {
            let [h, w] = disp.shape()[..] else { unreachable!("disparity maps are 2D") };
            return Err(at(Error::file(
                &e.disp,
                format!("is {}, the images {}", size(w, h), size(left.width, left.height)),
            )));
        }
        Ok(Sample {
            height: left.height,
            width: left.width,
            left: left.planes,
            right: right.planes,
            disp: disp.data().to_vec(),
        })
    }
}

impl Dataset for ListFile {
    fn pairs(&self) -> Option<usize> {
        Some(self.entries.len())
    }

    fn get(&self, index: u64) -> Result<Sample> {
        self.read(&self.entries[(index % self.entries.len() as u64) as usize])
    }

    fn describe(&self) -> String {
        format!("{} ({} pairs)", self.path.display(), self.entries.len())
    }
}
