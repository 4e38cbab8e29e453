//! The library's error type. Every error names the file, line or object it is about and, where
//! possible, what the user can do about it. The library never panics on user input.

use std::path::Path;

/// Errors returned by every fallible function of the library.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A scene or settings file could not be parsed or holds invalid values.
    #[error("{location}: {message}")]
    Input {
        /// File (and line or object) the problem is in.
        location: String,
        /// What is wrong and what to do.
        message: String,
    },
    /// A value given on the command line or in settings is out of range.
    #[error("invalid setting: {0}")]
    Setting(String),
    /// The requested work would not fit the memory budget.
    #[error("{0}")]
    Budget(String),
    /// An output could not be encoded (PNG, EXR, GLB); no file was written.
    #[error("{path}: {message}")]
    Output {
        /// The file that was to be written.
        path: String,
        /// What failed.
        message: String,
    },
    /// A stage produced a value it must never produce (a NaN or infinite radiosity, node value
    /// or pixel): a bug in the library, not a problem of the input. It is refused rather than
    /// written out as a black pixel or a broken .glb.
    #[error("internal error in the {stage} stage: {message}; this is a bug, please report it with the scene")]
    Internal {
        /// The stage whose result was checked (`solve`, `render`, ...).
        stage: &'static str,
        /// What was wrong and how much of it.
        message: String,
    },
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The operating system's error.
        source: std::io::Error,
    },
}

impl Error {
    /// An input error at `location` (a file, `file:line` or object name).
    pub fn input(location: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Input {
            location: location.into(),
            message: message.into(),
        }
    }

    /// An internal error found after `stage` (see [`Error::Internal`]).
    pub fn internal(stage: &'static str, message: impl Into<String>) -> Self {
        Error::Internal {
            stage,
            message: message.into(),
        }
    }

    /// An I/O error on `path`.
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        Error::Io {
            path: path.display().to_string(),
            source,
        }
    }
}

/// Result with the library's [`Error`].
pub type Result<T> = std::result::Result<T, Error>;
