//! Checking where outputs will go before any work starts: a run that takes minutes (an hour on
//! lavapipe) should not end with "No such file or directory" about a temporary file. Each check
//! names the flag and the path the user gave, and leaves nothing behind.

use gastereo_core::{Error, Result};
use std::path::{Path, PathBuf};

/// `flag PATH: detail`.
fn refused(flag: &str, path: &Path, detail: impl std::fmt::Display) -> Error {
    Error::Invalid(format!("{flag} {}: {detail}", path.display()))
}

/// Whether files can be made in the folder `dir`: it is not read-only (no write permission for
/// anyone: refused even for root, who could write there, since that is what a read-only folder
/// says), and a probe file is made and removed at once.
fn writable(dir: &Path) -> bool {
    if std::fs::metadata(dir).is_ok_and(|m| m.permissions().readonly()) {
        return false;
    }
    let probe = dir.join(format!(".gastereo-probe-{}", std::process::id()));
    let made = std::fs::OpenOptions::new().write(true).create_new(true).open(&probe).is_ok();
    if made {
        let _ = std::fs::remove_file(&probe);
    }
    made
}

/// The folder a file `path` goes into ("." for a bare name).
fn folder_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// A file output (`-o`, `--color`, …): its folder exists and takes files, and the path is not a
/// folder itself.
pub fn check_file(flag: &str, path: &Path) -> Result<()> {
    if path.is_dir() {
        return Err(refused(flag, path, "is a folder; give a file name"));
    }
    let dir = folder_of(path);
    if !dir.is_dir() {
        let what = if dir.exists() { "is not a folder" } else { "no such folder" };
        return Err(refused(flag, path, format!("{what}: {}", dir.display())));
    }
    if !writable(&dir) {
        return Err(refused(flag, path, format!("the folder {} is not writable", dir.display())));
    }
    Ok(())
}

/// A folder output (`--out`, `--out-dir`, `--save`): a writable folder, or one that can be made
/// (its nearest existing ancestor is a writable folder). Nothing is made here.
pub fn check_folder(flag: &str, path: &Path) -> Result<()> {
    if path.exists() {
        if !path.is_dir() {
            return Err(refused(flag, path, "is a file, not a folder"));
        }
        if !writable(path) {
            return Err(refused(flag, path, "is not writable"));
        }
        return Ok(());
    }
    let mut ancestor = folder_of(path);
    while !ancestor.exists() {
        ancestor = folder_of(&ancestor);
    }
    if !ancestor.is_dir() {
        return Err(refused(flag, path, format!("{} is a file, not a folder", ancestor.display())));
    }
    if !writable(&ancestor) {
        return Err(refused(flag, path, format!("cannot be made: {} is not writable", ancestor.display())));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("gastereo-outputs-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn file_outputs_name_what_is_wrong() {
        let dir = scratch("files");
        assert!(check_file("-o", &dir.join("d.exr")).is_ok());
        let err = |p: &Path| check_file("-o", p).unwrap_err().to_string();
        let missing = dir.join("no/such/d.exr");
        assert_eq!(
            err(&missing),
            format!("-o {}: no such folder: {}", missing.display(), dir.join("no/such").display())
        );
        assert!(err(&dir).ends_with("is a folder; give a file name"));
        std::fs::write(dir.join("f"), "").unwrap();
        assert!(err(&dir.join("f/d.exr")).contains("is not a folder"));
        // Nothing left behind by the probes.
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
    }

    #[test]
    fn folder_outputs_may_be_made_but_are_not() {
        let dir = scratch("folders");
        let deep = dir.join("a/b/c");
        assert!(check_folder("--out", &deep).is_ok());
        assert!(!dir.join("a").exists());
        std::fs::write(dir.join("f"), "").unwrap();
        let e = check_folder("--out", &dir.join("f")).unwrap_err().to_string();
        assert!(e.ends_with("is a file, not a folder"), "{e}");
        let e = check_folder("--out", &dir.join("f/g")).unwrap_err().to_string();
        assert!(e.contains("is a file, not a folder"), "{e}");
        // A read-only folder takes neither files nor new folders.
        let ro = dir.join("ro");
        std::fs::create_dir(&ro).unwrap();
        let mut perms = std::fs::metadata(&ro).unwrap().permissions();
        perms.set_readonly(true);
        std::fs::set_permissions(&ro, perms).unwrap();
        assert!(check_folder("--out", &ro).unwrap_err().to_string().ends_with("is not writable"));
        assert!(check_folder("--out", &ro.join("x")).unwrap_err().to_string().contains("is not writable"));
        assert!(check_file("-o", &ro.join("d.exr")).unwrap_err().to_string().contains("is not writable"));
    }
}
