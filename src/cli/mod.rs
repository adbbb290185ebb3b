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
