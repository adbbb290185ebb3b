//! The library's error type. Every user-facing error names what is wrong and how to fix it.

use std::path::PathBuf;

/// `x` as a message shows it: as written where that is short (0.1, 2.5), else with an
/// exponent and at most four digits (a tapered chain's last mass 8.292e-14, an rtol
/// 1e-20, rather than a dozen zeros first).
pub(crate) fn readable(x: f64) -> String {
    if !x.is_finite() || x == 0.0 || (1e-3..1e6).contains(&x.abs()) {
        return x.to_string();
    }
    let text = format!("{x:.3e}");
    let (mantissa, exponent) = text.split_once('e').expect("an exponent format has an e");
    format!("{}e{exponent}", mantissa.trim_end_matches('0').trim_end_matches('.'))
}

/// ` (grain N)`, or nothing for a failure of no grain in particular (grain 0).
fn at_grain(grain: usize) -> String {
    if grain == 0 {
        String::new()
    } else {
        format!(" (grain {grain})")
    }
}

/// A write refused for want of space: a full disk or quota.
fn is_full(kind: std::io::ErrorKind) -> bool {
    matches!(kind, std::io::ErrorKind::StorageFull | std::io::ErrorKind::QuotaExceeded)
}

/// What to do about a write the disk refused; nothing where the cause already says it.
fn io_fix(kind: std::io::ErrorKind) -> &'static str {
    if is_full(kind) {
        "; free space on that disk or choose another output folder (results saved so far are kept)"
    } else if kind == std::io::ErrorKind::ReadOnlyFilesystem {
        "; choose an output folder on a writable disk"
    } else {
        ""
    }
}

/// The I/O error inside a CSV error, if that is what it is.
fn csv_io(e: &csv::Error) -> Option<&std::io::Error> {
    match e.kind() {
        csv::ErrorKind::Io(e) => Some(e),
        _ => None,
    }
}

/// [`io_fix`] of the I/O error inside a CSV error.
fn csv_fix(e: &csv::Error) -> &'static str {
    csv_io(e).map_or("", |e| io_fix(e.kind()))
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
    #[error("{path}: {source}{}", io_fix(source.kind()))]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    /// Writing CSV failed.
    #[error("{path}: {source}{}", csv_fix(source))]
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

    /// True for errors the user must act on before the run can be done: invalid input, a
    /// file that cannot be read or written (a full disk), a GPU that does not open (exit
    /// code 2 on the command line). A blow-up is the run's own failure, its partial results
    /// kept and marked; an interruption was asked for.
    pub fn user_must_act(&self) -> bool {
        matches!(self, Error::InvalidParameter { .. } | Error::Gpu(_) | Error::Io { .. } | Error::Csv { .. })
    }

    /// True for a write the disk refused for want of space (a full disk or quota): the
    /// command line then says how to continue once there is room.
    pub fn is_disk_full(&self) -> bool {
        match self {
            Error::Io { source, .. } => is_full(source.kind()),
            Error::Csv { source, .. } => csv_io(source).is_some_and(|e| is_full(e.kind())),
            _ => false,
        }
    }
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::ErrorKind;

    #[test]
    fn messages_show_ordinary_numbers_as_written_and_tiny_or_huge_ones_with_four_digits() {
        for (x, shown) in [
            (0.0, "0"),
            (0.1, "0.1"),
            (2.5, "2.5"),
            (5657.0, "5657"),
            (1e-20, "1e-20"),
            (8.292361160943689e-14, "8.292e-14"),
            (-1.5e-9, "-1.5e-9"),
            (3e9, "3e9"),
            (f64::NAN, "NaN"),
            (f64::INFINITY, "inf"),
        ] {
            assert_eq!(readable(x), shown);
        }
    }

    #[test]
    fn a_full_disk_says_to_free_space_through_io_and_csv_errors_alike() {
        let full = || std::io::Error::from(ErrorKind::StorageFull);
        let io = Error::io("out/probes.csv", full());
        let csv = Error::Csv { path: "out/probes.csv".into(), source: csv::Error::from(full()) };
        for e in [io, csv] {
            assert!(e.to_string().starts_with("out/probes.csv: "), "{e}");
            assert!(
                e.to_string().ends_with(
                    "free space on that disk or choose another output folder (results saved so far are kept)"
                ),
                "{e}"
            );
            assert!(e.is_disk_full() && e.user_must_act(), "{e}");
        }
    }

    #[test]
    fn an_io_error_with_nothing_to_add_is_its_cause_alone() {
        let e = Error::io("in.csv", std::io::Error::from(ErrorKind::NotFound));
        assert_eq!(e.to_string(), format!("in.csv: {}", std::io::Error::from(ErrorKind::NotFound)));
        assert!(!e.is_disk_full() && e.user_must_act());
    }

    #[test]
    fn a_blow_up_is_the_runs_own_failure_not_the_users() {
        let e = Error::NonFinite { chain: 0, time: 1.0, grain: 3, what: "reduce --dt".into() };
        assert!(!e.user_must_act() && !e.is_disk_full());
        assert!(Error::Gpu("lost".into()).user_must_act());
    }
}
