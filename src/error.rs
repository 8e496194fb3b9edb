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

    /// The same kind of error with every `from` in its file name and message replaced by
    /// `to`: for a front end that works on a copy of the user's file and reports the user's
    /// file (`feasible run` reads the problem's copy in its staging folder). An I/O error keeps
    /// its [`std::io::ErrorKind`].
    pub fn renamed(&self, from: &str, to: &str) -> Self {
        let r = |s: &str| s.replace(from, to);
        match self {
            Error::Io { path, source } => Error::Io {
                path: PathBuf::from(r(&path.to_string_lossy())),
                source: std::io::Error::new(source.kind(), r(&source.to_string())),
            },
            Error::Format { path, message } => Error::Format {
                path: PathBuf::from(r(&path.to_string_lossy())),
                message: r(message),
            },
            Error::Invalid(m) => Error::Invalid(r(m)),
            Error::Infeasible(m) => Error::Infeasible(r(m)),
            Error::Numerical(m) => Error::Numerical(r(m)),
            Error::Cancelled => Error::Cancelled,
        }
    }
}

/// Result alias of the library.
pub type Result<T, E = Error> = std::result::Result<T, E>;

#[cfg(test)]
mod tests {
    use super::Error;

    #[test]
    fn a_renamed_error_keeps_its_kind_and_names_the_new_file_everywhere() {
        let copy = "/tmp/.out.partial/problem.toml";
        let user = "in/latch.toml";
        let cases = [
            Error::format(copy, format!("[domain] voxel; see {copy}")),
            Error::Invalid(format!("{copy}: bad")),
            Error::Infeasible(format!("{copy}: constraint `clamp` removes `bore`")),
            Error::Numerical(format!("{copy}: not connected to any support")),
            Error::io(
                copy,
                std::io::Error::new(std::io::ErrorKind::NotFound, "gone"),
            ),
            Error::Cancelled,
        ];
        for e in &cases {
            let r = e.renamed(copy, user);
            assert_eq!(
                std::mem::discriminant(e),
                std::mem::discriminant(&r),
                "{e} became {r}"
            );
            assert_eq!(r.to_string(), e.to_string().replace(copy, user));
        }
        let Error::Io { source, .. } = cases[4].renamed(copy, user) else {
            unreachable!("an I/O error stays one")
        };
        assert_eq!(source.kind(), std::io::ErrorKind::NotFound);
        // A message that does not name the copy is unchanged.
        assert_eq!(
            Error::Invalid("x".into()).renamed(copy, user).to_string(),
            "x"
        );
    }
}
