//! Dataset folders in their own layouts, found by their subfolders: SceneFlow
//! (`frames_finalpass/…/left/*.png`, `disparity/…/left/*.pfm`), KITTI 2015 (`image_2`, `image_3`,
//! `disp_occ_0`), KITTI 2012 (`colored_0`, `colored_1`, `disp_occ`) and Middlebury 2014 (one folder
//! per scene with `im0.png`, `im1.png`, `disp0GT.pfm` or `disp0.pfm`).

use crate::dataset::{Entry, ListFile};
use gastereo_core::{Error, Result};
use std::path::{Path, PathBuf};

/// The files of `dir` (recursively) whose names end with `ext`, sorted.
fn files(dir: &Path, ext: &str, out: &mut Vec<PathBuf>) -> Result<()> {
    let mut entries: Vec<PathBuf> =
        std::fs::read_dir(dir).map_err(|e| Error::file(dir, e))?.filter_map(|e| e.ok().map(|e| e.path())).collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            files(&p, ext, out)?;
        } else if p.to_string_lossy().ends_with(ext) {
            out.push(p);
        }
    }
    Ok(())
}

fn kitti(root: &Path, left: &str, right: &str, disp: &str) -> Result<Vec<Entry>> {
    let mut found = Vec::new();
    files(&root.join(disp), "_10.png", &mut found)?;
    Ok(found
        .into_iter()
        .map(|d| {
            let name = d.file_name().expect("a file").to_owned();
            Entry { left: root.join(left).join(&name), right: root.join(right).join(&name), disp: d, line: 0 }
        })
        .collect())
}

fn sceneflow(root: &Path) -> Result<Vec<Entry>> {
    let frames = root.join("frames_finalpass");
    let mut found = Vec::new();
    files(&frames, ".png", &mut found)?;
    let sep = std::path::MAIN_SEPARATOR;
    let (l, r) = (format!("{sep}left{sep}"), format!("{sep}right{sep}"));
    Ok(found
        .into_iter()
        .filter(|p| p.to_string_lossy().contains(&l))
        .map(|left| {
            let rel = left.strip_prefix(&frames).expect("under frames").to_path_buf();
            let right = PathBuf::from(left.to_string_lossy().replace(&l, &r));
            let disp = root.join("disparity").join(rel).with_extension("pfm");
            Entry { left, right, disp, line: 0 }
        })
        .collect())
}

fn middlebury(root: &Path) -> Result<Vec<Entry>> {
    let mut scenes: Vec<PathBuf> =
        std::fs::read_dir(root).map_err(|e| Error::file(root, e))?.filter_map(|e| e.ok().map(|e| e.path())).collect();
    scenes.sort();
    Ok(scenes
        .into_iter()
        .filter(|s| s.join("im0.png").exists() && s.join("im1.png").exists())
        .filter_map(|s| {
            let disp = ["disp0GT.pfm", "disp0.pfm"].iter().map(|d| s.join(d)).find(|d| d.exists())?;
            Some(Entry { left: s.join("im0.png"), right: s.join("im1.png"), disp, line: 0 })
        })
        .collect())
}

/// The pairs of a dataset folder, as a list (each entry's `line` is its index + 1).
pub fn open_folder(root: &Path) -> Result<ListFile> {
    let has = |d: &str| root.join(d).is_dir();
    let (layout, mut entries) = if has("frames_finalpass") && has("disparity") {
        ("SceneFlow", sceneflow(root)?)
    } else if has("image_2") && has("image_3") && has("disp_occ_0") {
        ("KITTI 2015", kitti(root, "image_2", "image_3", "disp_occ_0")?)
    } else if has("colored_0") && has("colored_1") && has("disp_occ") {
        ("KITTI 2012", kitti(root, "colored_0", "colored_1", "disp_occ")?)
    } else {
        let m = middlebury(root)?;
        if m.is_empty() {
            return Err(Error::file(
                root,
                "no known dataset layout (SceneFlow, KITTI 2012 or 2015, Middlebury 2014) and no pairs: \
                 give a list file of LEFT RIGHT DISP lines",
            ));
        }
        ("Middlebury 2014", m)
    };
    if entries.is_empty() {
        return Err(Error::file(root, format!("looks like {layout} but holds no pair")));
    }
    for (i, e) in entries.iter_mut().enumerate() {
        e.line = i + 1;
    }
    Ok(ListFile { path: root.join(format!("({layout})")), entries })
}
