use thiserror::Error as ThisError;

/// Everything that can go wrong in gastereo, with enough context to name the culprit.
#[derive(Debug, ThisError)]
pub enum Error {
    #[error("shape mismatch in {op}: {detail}")]
    Shape { op: &'static str, detail: String },
    #[error("GPU: {0}")]
    Gpu(String),
    /// A file that is not there.
    #[error("{path}: no such file")]
    Missing { path: String },
    /// A file that cannot be read, written or understood.
    #[error("{path}: {detail}")]
    File { path: String, detail: String },
    /// Weights that do not fit the model.
    #[error("{path}: {detail}")]
    Weights { path: String, detail: String },
    /// A bad argument or input that is not a shape.
    #[error("{0}")]
    Invalid(String),
}

pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    pub fn shape(op: &'static str, detail: impl Into<String>) -> Self {
        Error::Shape { op, detail: detail.into() }
    }

    pub fn file(path: impl AsRef<std::path::Path>, detail: impl std::fmt::Display) -> Self {
        Error::File { path: path.as_ref().display().to_string(), detail: detail.to_string() }
    }

    pub fn missing(path: impl AsRef<std::path::Path>) -> Self {
        Error::Missing { path: path.as_ref().display().to_string() }
    }

    pub fn weights(path: impl AsRef<std::path::Path>, detail: impl std::fmt::Display) -> Self {
        Error::Weights { path: path.as_ref().display().to_string(), detail: detail.to_string() }
    }
}
