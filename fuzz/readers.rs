//! What each fuzz target reads, in one place: the targets (`fuzz_targets/`) and the ordinary test
//! that runs every committed corpus file through the same readers (`tests/readers.rs`) include
//! this file. A reader's outcome, a value or an error, is dropped: only a panic, a hang or an
//! allocation that the input cannot back is a failure.

use gastereo_io::disparity::{decode, Format};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Reads `data` as fuzz target `target` (as `cargo +nightly fuzz list` names it) does.
pub fn read(target: &str, data: &[u8]) {
    let disparity = |format, name: &str| drop(decode(format, data, Path::new(name)));
    match target {
        // Middlebury's calib.txt or KITTI's calib_cam_to_cam.txt, chosen as `--calib` chooses.
        "calib" => {
            if let Ok(text) = std::str::from_utf8(data) {
                drop(gastereo_io::camera::Camera::parse(text, (2, 3), Path::new("calib.txt")));
            }
        }
        "disparity_png" => disparity(Format::Png, "fuzzed.png"),
        "exr" => disparity(Format::Exr, "fuzzed.exr"),
        "npy" => disparity(Format::Npy, "fuzzed.npy"),
        "pfm" => disparity(Format::Pfm, "fuzzed.pfm"),
        // The images of a pair, PNG or JPEG of any depth and channels.
        "image" => drop(gastereo_io::images::decode_rgb("left", data)),
        // List files of `LEFT RIGHT [DISP]` lines, for `infer --list`, `eval` and `train`.
        "list" => list(data),
        // PyTorch checkpoints: the zip format and the legacy pickle.
        "pth" => drop(gastereo_models::weights::parse_pth(data.to_vec(), Path::new("fuzzed.pth"))),
        // Weights and the model metadata they carry (architecture, maximum disparity).
        "safetensors" => drop(gastereo_models::weights::parse_safetensors(data, Path::new("fuzzed.safetensors"))),
        _ => panic!("no fuzz target {target}"),
    }
}

/// The list readers take a path: the input is written to a file of this process's own.
fn list(data: &[u8]) {
    static PATH: OnceLock<PathBuf> = OnceLock::new();
    let path = PATH.get_or_init(|| std::env::temp_dir().join(format!("gastereo-fuzz-list-{}.txt", std::process::id())));
    std::fs::write(path, data).expect("a writable temporary folder");
    drop(gastereo_data::dataset::pairs(path));
    drop(gastereo_data::dataset::ListFile::open(path));
}
