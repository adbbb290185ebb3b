//! The library's error type. Every user-facing error names what is wrong and how to fix it.

use std::path::PathBuf;

/// ` (grain N)`, or nothing for a failure of no grain in particular (grain 0).
fn at_grain(grain: usize) -> String {
    if grain == 0 {
        String::new()
    } else {
        format!(" (grain {grain})")
    }
}

/// Errors of the gchain library.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A parameter is out of its physical or numerical range.
    #[error("invalid {name}: {message}")]
    InvalidParameter { name: String, message: String },

    /// The integration produced NaN or infinity.
    #[error(
        "integration blew up in chain {chain} at t = {time}{}: {what}; \
         results written so far are kept and marked incomplete",
        at_grain(*.grain)
    )]
    NonFinite { chain: usize, time: f64, grain: usize, what: String },

    /// A stop was requested (Ctrl-C) before the run finished; nothing of it is returned.
    #[error("interrupted before the run finished")]
    Interrupted,

    /// The GPU could not be used.
    #[error("GPU: {0}")]
    Gpu(String),

    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    /// Writing CSV failed.
    #[error("{path}: {source}")]
    Csv {
        path: PathBuf,
        #[source]
        source: csv::Error,
    },
}

impl Error {
    pub fn invalid(name: &str, message: impl Into<String>) -> Error {
        Error::InvalidParameter { name: name.to_string(), message: message.into() }
    }

    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Error {
        Error::Io { path: path.into(), source }
    }

    /// The same error under the parameter name `to` where it names one of `from`: for a
    /// front end that folded one parameter into others (the command line's first
    /// `--kick` becomes the impulse and its grain), so that the error names what was given.
    pub fn renamed(self, from: &[&str], to: &str) -> Error {
        match self {
            Error::InvalidParameter { name, message } if from.contains(&name.as_str()) => {
                Error::InvalidParameter { name: to.to_string(), message }
            }
            other => other,
        }
    }

    /// True for errors caused by the user's input (exit code 2 on the command line).
    pub fn is_usage(&self) -> bool {
        matches!(self, Error::InvalidParameter { .. })
    }
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
