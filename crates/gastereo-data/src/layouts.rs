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

/// The layout of `root` and its pairs, if it has a known one with ground truth.
fn layout(root: &Path) -> Result<Option<(&'static str, Vec<Entry>)>> {
    let has = |d: &str| root.join(d).is_dir();
    Ok(if has("frames_finalpass") && has("disparity") {
        Some(("SceneFlow", sceneflow(root)?))
    } else if has("image_2") && has("image_3") && has("disp_occ_0") {
        Some(("KITTI 2015", kitti(root, "image_2", "image_3", "disp_occ_0")?))
    } else if has("colored_0") && has("colored_1") && has("disp_occ") {
        Some(("KITTI 2012", kitti(root, "colored_0", "colored_1", "disp_occ")?))
    } else {
        let m = middlebury(root)?;
        (!m.is_empty()).then_some(("Middlebury 2014", m))
    })
}

/// The subfolders of `dir`, sorted.
fn subfolders(dir: &Path) -> Vec<PathBuf> {
    let mut found: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|r| r.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.is_dir()).collect())
        .unwrap_or_default();
    found.sort();
    found
}

/// The pairs of a dataset folder, as a list (each entry's `line` is its index + 1). The folder
/// may be the layout itself or hold it a level or two down, as the archives unpack (KITTI's
/// `data_scene_flow/training`, Middlebury's `MiddEval3/trainingQ`): the one split with ground
/// truth is taken; with several, `split` names one (a subfolder's path), else the error lists them.
pub fn open_folder(root: &Path, split: Option<&str>) -> Result<ListFile> {
    let (dir, layout_name, mut entries) = match split {
        Some(split) => {
            let dir = root.join(split);
            if !dir.is_dir() {
                return Err(Error::file(root, format!("has no split {split:?} (--split names a subfolder)")));
            }
            let (name, entries) =
                layout(&dir)?.ok_or_else(|| Error::file(&dir, "no known dataset layout with ground truth"))?;
            (dir, name, entries)
        }
        None => match layout(root)? {
            Some((name, entries)) => (root.to_path_buf(), name, entries),
            None => {
                let mut found = Vec::new();
                for sub in subfolders(root) {
                    match layout(&sub)? {
                        Some((name, entries)) => found.push((sub, name, entries)),
                        None => {
                            for subsub in subfolders(&sub) {
                                if let Some((name, entries)) = layout(&subsub)? {
                                    found.push((subsub, name, entries));
                                }
                            }
                        }
                    }
                }
                match found.len() {
                    0 => {
                        return Err(Error::file(
                            root,
                            "no known dataset layout (SceneFlow, KITTI 2012 or 2015, Middlebury 2014) with ground \
                             truth here or two levels down: give a list file of LEFT RIGHT DISP lines",
                        ))
                    }
                    1 => found.remove(0),
                    _ => {
                        let splits: Vec<String> = found
                            .iter()
                            .map(|(dir, name, entries)| {
                                let rel = dir.strip_prefix(root).unwrap_or(dir).display();
                                format!("{rel} ({name}, {} pairs)", entries.len())
                            })
                            .collect();
                        return Err(Error::file(
                            root,
                            format!(
                                "holds several splits with ground truth: {}; choose one with --split",
                                splits.join(", ")
                            ),
                        ));
                    }
                }
            }
        },
    };
    if entries.is_empty() {
        return Err(Error::file(&dir, format!("looks like {layout_name} but holds no pair")));
    }
    for (i, e) in entries.iter_mut().enumerate() {
        e.line = i + 1;
    }
    Ok(ListFile { path: dir.join(format!("({layout_name})")), entries })
}

/// What `--data` names: a dataset folder (with `split`, see [`open_folder`]) or a list file.
pub fn open_data(spec: &Path, split: Option<&str>) -> Result<ListFile> {
    if spec.is_dir() {
        return open_folder(spec, split);
    }
    if split.is_some() {
        return Err(Error::file(spec, "--split chooses a subfolder of a dataset folder, not of a list file"));
    }
    ListFile::open(spec)
}
