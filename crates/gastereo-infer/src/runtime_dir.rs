//! Mesa prints "error: XDG_RUNTIME_DIR is invalid or not set" for every Vulkan instance made
//! without one (a server shell, a container, a notebook kernel): the command and the Python
//! package give their process a private one, removed at exit.

use std::path::{Path, PathBuf};

/// A new private folder (mode 0700) for `XDG_RUNTIME_DIR` where the environment has no valid
/// one; the caller sets the variable (before other threads read the environment) and removes
/// the folder at exit.
pub fn needed() -> Option<PathBuf> {
    if std::env::var_os("XDG_RUNTIME_DIR").is_some_and(|d| Path::new(&d).is_dir()) {
        return None;
    }
    let dir = std::env::temp_dir().join(format!("gastereo-runtime-{}", std::process::id()));
    std::fs::create_dir_all(&dir).ok()?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let _ = std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700));
    }
    Some(dir)
}
