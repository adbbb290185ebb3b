//! The `gchain` command line: parse, resolve into a validated configuration, hand to the
//! library. Data goes to files, logs and summaries to stderr. Exit codes: 0 success;
//! 1 the run failed on its own terms (a blow-up, a verification outside its tolerance:
//! results kept, marked incomplete); 2 something the user must change first: invalid
//! input, a file that cannot be read or written (a full disk), a GPU that does not open;
//! 130 interrupted.

mod cli;

use std::process::ExitCode;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use clap::{CommandFactory, FromArgMatches};

use cli::args::{Cli, Command, RunArgs};
use cli::resolve::{RunConfig, ScatterConfig};

/// Mesa's Vulkan device-selection layer asks the display server which GPU drives the
/// screen. Without a session (no `XDG_RUNTIME_DIR`: a cluster node, a batch job, CI) it
/// cannot connect, and libwayland prints "error: XDG_RUNTIME_DIR is invalid or not set"
/// on stderr, gchain's log stream, several times per adapter scan. gchain chooses its
/// adapter itself (`gpu::context`), so there the layer is switched off by its own
/// variable, unless the user steers it (`MESA_VK_DEVICE_SELECT`, `NODEVICE_SELECT`).
/// First in `main`: the environment is set before any thread exists to read it.
fn headless_vulkan_without_display_probe() {
    let unset = |name: &str| std::env::var_os(name).is_none();
    if unset("XDG_RUNTIME_DIR") && unset("NODEVICE_SELECT") && unset("MESA_VK_DEVICE_SELECT") {
        std::env::set_var("NODEVICE_SELECT", "1");
    }
}

fn main() -> ExitCode {
    headless_vulkan_without_display_probe();
    let matches = Cli::command().get_matches();
    let cli = Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    let level = if cli.quiet { "error" } else { ["warn", "info", "debug"][usize::from(cli.verbose).min(2)] };
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or(level))
        .target(env_logger::Target::Stderr)
        .init();
    // Ctrl-C: a command with a folder to resume finishes the group in flight, saves, and
    // prints how to resume; bench finishes its measurement in flight and writes those
    // done; the others keep nothing a stop could save, and end at once.
    let resumable = resumable(&cli.command);
    let unit_in_flight = match &cli.command {
        Some(Command::Bench(_)) => Some("measurement"),
        _ if resumable => Some("group"),
        _ => None,
    };
    let flag = Arc::new(AtomicBool::new(false));
    let handler = flag.clone();
    let _ = ctrlc::set_handler(move || {
        let stop: &AtomicBool = &handler;
        let Some(unit) = unit_in_flight.filter(|_| !stop.swap(true, Ordering::SeqCst)) else {
            std::process::exit(130);
        };
        eprintln!("gchain: stopping after the current {unit} (Ctrl-C again to abort)");
    });
    match execute(cli.command, &matches, cli.quiet, &flag) {
        Ok(code) => code,
        Err(err) => failure(&err, resumable),
    }
}

/// Runs `command` (the paper's Fig. 1 setup where none was given) until done or stopped.
fn execute(
    command: Option<Command>,
    matches: &clap::ArgMatches,
    quiet: bool,
    flag: &Arc<AtomicBool>,
) -> anyhow::Result<ExitCode> {
    let stop: &AtomicBool = flag;
    match command {
        Some(Command::Run(args)) => run(&args, &explicit_in(matches, "run"), quiet, stop),
        Some(Command::Verify(args)) => {
            let mut run_args = args.run.clone();
            run_args.verify = args.chains.max(1);
            run(&run_args, &explicit_in(matches, "verify"), quiet, stop)
        }
        Some(Command::Scatter(args)) => ScatterConfig::from_args(&args, &explicit_in(matches, "scatter"))
            .and_then(|config| cli::scatter::execute(&config, quiet, stop))
            .map(cli::Ending::exit_code)
            .map_err(Into::into),
        Some(Command::Merge(args)) => {
            cli::merge::execute(&args, quiet).map(|()| ExitCode::SUCCESS).map_err(Into::into)
        }
        Some(Command::Fit(args)) => {
            cli::fit::execute(&args, quiet).map(|()| ExitCode::SUCCESS).map_err(Into::into)
        }
        Some(Command::Locate(args)) => cli::locate::LocateConfig::from_args(&args)
            .and_then(|config| cli::locate::execute(&config, quiet, flag.clone()))
            .map(cli::Ending::exit_code)
            .map_err(Into::into),
        Some(Command::Reproduce(args)) => {
            cli::reproduce::execute(&args, quiet).map(|()| ExitCode::SUCCESS).map_err(Into::into)
        }
        Some(Command::Info) => {
            cli::info::execute();
            Ok(ExitCode::SUCCESS)
        }
        Some(Command::Bench(args)) => cli::resolve::BenchConfig::from_args(&args)
            .and_then(|config| cli::bench::execute(&config, quiet, stop))
            .map(cli::Ending::exit_code)
            .map_err(Into::into),
        None => {
            eprintln!("gchain: no command given: running the paper's Fig. 1 setup (`gchain run` defaults)");
            run(&RunArgs::default(), &|_| false, quiet, stop)
        }
    }
}

/// Says what failed on stderr, with how to resume where a full disk stopped a command
/// that can, and gives the exit code: 2 where the user must act, 1 otherwise.
fn failure(err: &anyhow::Error, resumable: bool) -> ExitCode {
    // gchain's errors state their cause in their own message (Python shows only that),
    // so printing the chain after it would repeat the cause.
    let user_must_act = match err.downcast_ref::<gchain::Error>() {
        Some(e) => {
            eprintln!("gchain: error: {e}");
            if e.is_disk_full() && resumable {
                eprintln!("gchain: once there is room, continue with:\n  {}", cli::resume_hint());
            }
            e.user_must_act()
        }
        None => {
            eprintln!("gchain: error: {err:#}");
            false
        }
    };
    ExitCode::from(if user_must_act { 2 } else { 1 })
}

/// Whether the command keeps its results in a folder that `--resume` continues.
fn resumable(command: &Option<Command>) -> bool {
    matches!(
        command,
        None | Some(Command::Run(_) | Command::Verify(_) | Command::Scatter(_) | Command::Locate(_))
    )
}

/// Whether a flag of `subcommand` was given on the command line (not defaulted), so
/// that it overrides a config file.
fn explicit_in<'a>(matches: &'a clap::ArgMatches, subcommand: &str) -> impl Fn(&str) -> bool + 'a {
    let sub = matches.subcommand_matches(subcommand).expect("the subcommand was parsed");
    move |id| sub.value_source(id) == Some(clap::parser::ValueSource::CommandLine)
}

fn run(
    args: &RunArgs,
    explicit: &dyn Fn(&str) -> bool,
    quiet: bool,
    stop: &AtomicBool,
) -> anyhow::Result<ExitCode> {
    let config = RunConfig::from_args(args, explicit)?;
    Ok(cli::run::execute(config, quiet, stop)?.exit_code())
}
