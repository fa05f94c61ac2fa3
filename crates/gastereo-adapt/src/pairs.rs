//! The user's pairs, found as `infer --list` and `eval` find them but with no ground truth needed
//! (nor read where a layout has it): a list file of `LEFT RIGHT [DISP]` lines, or a folder that is
//! (or holds, one or two levels down) Middlebury scenes (`im0.png`, `im1.png`), KITTI's
//! `image_2`/`image_3` (2015) or `colored_0`/`colored_1` (2012), or `left/` and `right/`
//! folders of images with the same names.

use gastereo_core::{Error, Result};
use gastereo_io::images::{read_rgb, RgbImage};
use std::path::{Path, PathBuf};

/// One pair's files, and how messages name it.
#[derive(Clone, Debug, PartialEq)]
pub struct PairFiles {
    pub name: String,
    pub left: PathBuf,
    pub right: PathBuf,
}

const IMAGES: [&str; 7] = ["png", "jpg", "jpeg", "ppm", "bmp", "tif", "tiff"];

fn is_image(p: &Path) -> bool {
    p.extension().and_then(|e| e.to_str()).is_some_and(|e| IMAGES.contains(&e.to_ascii_lowercase().as_str()))
}

fn sorted(dir: &Path) -> Vec<PathBuf> {
    let mut found: Vec<PathBuf> =
        std::fs::read_dir(dir).map(|r| r.filter_map(|e| e.ok().map(|e| e.path())).collect()).unwrap_or_default();
    found.sort();
    found
}

/// The images of `left_dir` with a namesake in `right_dir`; `only` keeps names ending so.
fn namesakes(left_dir: &Path, right_dir: &Path, only: &str) -> Vec<PairFiles> {
    sorted(left_dir)
        .into_iter()
        .filter(|l| is_image(l) && l.to_string_lossy().ends_with(only))
        .filter_map(|l| {
            let right = right_dir.join(l.file_name()?);
            right.is_file().then(|| PairFiles { name: l.display().to_string(), left: l.clone(), right })
        })
        .collect()
}

/// The pairs `dir` itself holds in one of the layouts.
fn in_folder(dir: &Path) -> Vec<PairFiles> {
    let has = |d: &str| dir.join(d).is_dir();
    if has("image_2") && has("image_3") {
        return namesakes(&dir.join("image_2"), &dir.join("image_3"), "_10.png");
    }
    if has("colored_0") && has("colored_1") {
        return namesakes(&dir.join("colored_0"), &dir.join("colored_1"), "_10.png");
    }
    if has("left") && has("right") {
        return namesakes(&dir.join("left"), &dir.join("right"), "");
    }
    let (l, r) = (dir.join("im0.png"), dir.join("im1.png"));
    if l.is_file() && r.is_file() {
        return vec![PairFiles { name: dir.display().to_string(), left: l, right: r }];
    }
    vec![]
}

/// The pairs of a list file or a folder (see the module's documentation), in order.
pub fn find(spec: &Path) -> Result<Vec<PairFiles>> {
    if !spec.exists() {
        return Err(Error::missing(spec));
    }
    let found = if spec.is_dir() {
        let mut found = in_folder(spec);
        // Scenes one level down (Middlebury's), else two (an archive's root folder).
        for depth in 0..2 {
            if !found.is_empty() {
                break;
            }
            let mut dirs = vec![spec.to_path_buf()];
            for _ in 0..=depth {
                dirs = dirs.iter().flat_map(|d| sorted(d)).filter(|p| p.is_dir()).collect();
            }
            found = dirs.iter().flat_map(|d| in_folder(d)).collect();
        }
        found
    } else {
        gastereo_data::dataset::pairs(spec)?
            .into_iter()
            .map(|(line, left, right)| PairFiles { name: format!("{} line {line}", spec.display()), left, right })
            .collect()
    };
    if found.is_empty() {
        let what = if spec.is_dir() {
            "holds no pairs: expected Middlebury scenes (im0.png, im1.png), KITTI's image_2 and image_3, \
             left/ and right/ folders of images with the same names, or a list file of LEFT RIGHT lines"
        } else {
            "names no pair"
        };
        return Err(Error::file(spec, what));
    }
    Ok(found)
}

/// Both views of `pair`, refused in one line unless they are images of one size.
pub fn read(pair: &PairFiles) -> Result<(RgbImage, RgbImage)> {
    let (l, r) = (read_rgb(&pair.left)?, read_rgb(&pair.right)?);
    if (l.width, l.height) != (r.width, r.height) {
        return Err(Error::Invalid(format!(
            "{}: the left view is {}×{}, the right view {}×{}; a pair's views must be the same size",
            pair.name, l.width, l.height, r.width, r.height
        )));
    }
    Ok((l, r))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn touch(root: &Path, files: &[&str]) {
        for f in files {
            let p = root.join(f);
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            std::fs::write(p, b"").unwrap();
        }
    }

    fn names(found: &[PairFiles], root: &Path) -> Vec<(String, String)> {
        let rel = |p: &Path| p.strip_prefix(root).unwrap().display().to_string();
        found.iter().map(|p| (rel(&p.left), rel(&p.right))).collect()
    }

    /// Each layout's pairs, found with no ground truth there, a level or two down too.
    #[test]
    fn pairs_are_found_in_every_layout_without_ground_truth() {
        let root = std::env::temp_dir().join(format!("gastereo-pairs-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        touch(&root, &["kitti/training/image_2/000000_10.png", "kitti/training/image_2/000000_11.png"]);
        touch(&root, &["kitti/training/image_3/000000_10.png", "kitti/training/image_3/000000_11.png"]);
        let found = find(&root.join("kitti")).unwrap();
        let kitti = root.join("kitti");
        assert_eq!(
            names(&found, &kitti),
            [("training/image_2/000000_10.png".into(), "training/image_3/000000_10.png".into())]
        );
        touch(&root, &["rig/left/a.jpg", "rig/left/b.jpg", "rig/left/notes.txt", "rig/right/a.jpg"]);
        let found = find(&root.join("rig")).unwrap();
        assert_eq!(
            names(&found, &root.join("rig")),
            [("left/a.jpg".into(), "right/a.jpg".into())],
            "b has no right view"
        );
        touch(
            &root,
            &["mb/Aloe/im0.png", "mb/Aloe/im1.png", "mb/Bike/im0.png", "mb/Bike/im1.png", "mb/Bike/disp0.pfm"],
        );
        let found = find(&root.join("mb")).unwrap();
        assert_eq!(found.len(), 2);
        assert!(found[0].name.ends_with("Aloe") && found[1].right.ends_with("Bike/im1.png"));
        let err = find(&root.join("rig/left")).unwrap_err().to_string();
        assert!(err.contains("holds no pairs"), "{err}");
        assert!(find(&root.join("nowhere")).unwrap_err().to_string().contains("nowhere"));
        std::fs::remove_dir_all(&root).unwrap();
    }
}
