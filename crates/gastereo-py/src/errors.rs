//! gastereo's errors as the Python exceptions a caller expects, with the CLI's messages.

use gastereo_core::Error;
use pyo3::exceptions::{PyFileNotFoundError, PyRuntimeError, PyValueError};
use pyo3::PyErr;

/// A missing file is `FileNotFoundError`; bad input, weights or arguments are `ValueError`; the
/// GPU failing is `RuntimeError`.
pub fn to_py(e: Error) -> PyErr {
    let message = e.to_string();
    match e {
        Error::Missing { .. } => PyFileNotFoundError::new_err(message),
        Error::Gpu(_) => PyRuntimeError::new_err(message),
        Error::Shape { .. } | Error::File { .. } | Error::Weights { .. } | Error::Invalid(_) => {
            PyValueError::new_err(message)
        }
    }
}

/// Runs `f`, a panic inside it becoming `RuntimeError` instead of unwinding into Python.
pub fn guarded<T>(f: impl FnOnce() -> gastereo_core::Result<T>) -> Result<T, PyErr> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(result) => result.map_err(to_py),
        Err(panic) => {
            let what = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "a panic".into());
            Err(PyRuntimeError::new_err(format!("gastereo failed inside ({what}); please report it")))
        }
    }
}
