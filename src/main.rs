//! The `gchain` command line: parse, resolve into a validated configuration, hand to the
//! library. Data goes to files, logs and summaries to stderr. Exit codes: 0 success,
//! 1 failure during the run (results kept, marked incomplete), 2 invalid input.

mod cli;

use std::process::ExitCode;

use clap::Parser;

use cli::args::{Cli, Command, RunArgs};
use cli::config::RunConfig;

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Some(Command::Run(args)) => run(&args),
        Some(Command::Verify(args)) => {
            let mut run_args = args.run.clone();
            run_args.verify = args.chains.max(1);
            run(&run_args)
        }
        Some(Command::Scatter(args)) => {
            cli::scatter::execute(&args).map(|()| ExitCode::SUCCESS).map_err(Into::into)
        }
        Some(Command::Fit(args)) => cli::scatter::fit(&args).map(|()| ExitCode::SUCCESS).map_err(Into::into),
        Some(Command::Reproduce(args)) => {
            cli::reproduce::execute(&args).map(|()| ExitCode::SUCCESS).map_err(Into::into)
        }
        Some(Command::Info) => {
            cli::info::execute();
            Ok(ExitCode::SUCCESS)
        }
        Some(Command::Bench(args)) => {
            cli::bench::execute(&args).map(|()| ExitCode::SUCCESS).map_err(Into::into)
        }
        None => {
            eprintln!("gchain: no command given: running the paper's Fig. 1 setup (`gchain run` defaults)");
            run(&RunArgs::default())
        }
    };
    match result {
        Ok(code) => code,
        Err(err) => {
            eprintln!("gchain: error: {err:#}");
            let usage = err.downcast_ref::<gchain::Error>().is_some_and(|e| e.is_usage());
            ExitCode::from(if usage { 2 } else { 1 })
        }
    }
}

fn run(args: &RunArgs) -> anyhow::Result<ExitCode> {
    let config = RunConfig::from_args(args)?;
    let outcome = cli::run::execute(&config)?;
    Ok(if outcome.complete && outcome.verified { ExitCode::SUCCESS } else { ExitCode::from(1) })
}
