//! The command-line interface: clap argument structs ([`args`]) kept apart from the
//! validated run configuration they resolve into ([`config`]), and the commands.

pub mod args;
pub mod bench;
pub mod compare;
pub mod config;
pub mod info;
pub mod reproduce;
pub mod run;
pub mod scatter;

/// A summary line on stderr ("wrote ...", "merged ..."), which `--quiet` silences. Errors
/// and the resume hint of an interrupted run are printed regardless.
pub fn summary(quiet: bool, message: std::fmt::Arguments) {
    if !quiet {
        eprintln!("gchain: {message}");
    }
}
