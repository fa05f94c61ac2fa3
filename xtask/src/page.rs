//! The page, built into one folder: `crates/gastereo-web` compiled for wasm32 (release), its
//! JavaScript bindings (wasm-bindgen, as a library: no tool to install), the static files of
//! `crates/gastereo-web/www`, the built-in model beside them (the wasm does not embed it) and the
//! Aloe pair.

use crate::Result;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The repository's root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("xtask lies in the repository").to_path_buf()
}

/// Where `cargo xtask web` builds the page.
pub fn default_out() -> PathBuf {
    root().join("target/web")
}

/// Builds the page into `out`.
pub fn build(out: &Path) -> Result<()> {
    let root = root();
    // A target folder of its own, so that a build from a test does not wait on the test's.
    let target = root.join("target/wasm");
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let status = Command::new(cargo)
        .args(["build", "--release", "--locked", "--target", "wasm32-unknown-unknown", "-p", "gastereo-web"])
        .env("CARGO_TARGET_DIR", &target)
        .current_dir(&root)
        .status()
        .map_err(|e| format!("cannot run cargo: {e}"))?;
    if !status.success() {
        return Err(format!(
            "building gastereo-web for wasm32 failed ({status}); `rustup target add wasm32-unknown-unknown` installs the target"
        ));
    }
    let wasm = target.join("wasm32-unknown-unknown/release/gastereo_web.wasm");
    let pkg = out.join("pkg");
    std::fs::create_dir_all(&pkg).map_err(|e| format!("{}: {e}", pkg.display()))?;
    wasm_bindgen_cli_support::Bindgen::new()
        .input_path(&wasm)
        .web(true)
        .and_then(|b| b.typescript(false).generate(&pkg))
        .map_err(|e| format!("wasm-bindgen on {}: {e}", wasm.display()))?;
    let www = root.join("crates/gastereo-web/www");
    let entries = std::fs::read_dir(&www).map_err(|e| format!("{}: {e}", www.display()))?;
    for entry in entries {
        let path = entry.map_err(|e| format!("{}: {e}", www.display()))?.path();
        copy(&path, &out.join(path.file_name().expect("a file")))?;
    }
    copy(&root.join("assets/default-model/ganet1-synthetic.safetensors"), &out.join("model.safetensors"))?;
    for view in ["left", "right"] {
        let from = root.join(format!("assets/middlebury2006-aloe/half/{view}.png"));
        copy(&from, &out.join(format!("aloe/{view}.png")))?;
    }
    Ok(())
}

fn copy(from: &Path, to: &Path) -> Result<()> {
    if let Some(dir) = to.parent() {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    }
    std::fs::copy(from, to).map(|_| ()).map_err(|e| format!("copying {} to {}: {e}", from.display(), to.display()))
}
