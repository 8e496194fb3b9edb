//! Error values of the library: every message names the file or element at fault and what to do.

use std::path::PathBuf;

/// The library's error type.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A file was read but its content is malformed or unusable.
    #[error("{}: {message}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong, and where in the file.
        message: String,
    },
    /// An input value (not from a file) is invalid.
    #[error("{0}")]
    Invalid(String),
    /// The input is valid but the problem has no solution (e.g. a constraint removes a
    /// preserved cell, or nothing is left).
    #[error("infeasible: {0}")]
    Infeasible(String),
    /// A numerical method failed (no convergence, breakdown, non-finite values).
    #[error("numerical failure: {0}")]
    Numerical(String),
    /// The caller's progress callback asked to stop ([`crate::cancel`]); nothing was returned.
    #[error("cancelled by the caller (progress callback); no result was produced")]
    Cancelled,
}

impl Error {
    /// A format error for `path`.
    pub fn format(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Error::Format {
            path: path.into(),
            message: message.into(),
        }
    }

    /// An I/O error for `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }
}

/// Result alias of the library.
pub type Result<T, E = Error> = std::result::Result<T, E>;
