//! The command-line interface, the only part of gchain that writes to the terminal: raw
//! clap arguments ([`args`]) resolved into validated configurations ([`resolve`]), one
//! thin file per command over the library, and what they share: summaries, the progress
//! bar, the resume hint.

pub mod args;
pub mod bench;
pub mod compare;
pub mod fit;
pub mod info;
pub mod locate;
pub mod merge;
pub mod reproduce;
pub mod resolve;
pub mod run;
pub mod scatter;

use std::io::IsTerminal;

/// The processor's model name with its family and model numbers (Linux), or its
/// architecture. The numbers tell apart processors a virtual machine names alike ("AMD
/// EPYC" is Zen 1 at family 23 model 1 and Zen 3 at family 25 model 1), whose benchmark
/// rows are not comparable.
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| cpu_model_of(&t))
        .unwrap_or_else(|| std::env::consts::ARCH.to_string())
}

/// [`cpu_model`] from the text of `/proc/cpuinfo`.
fn cpu_model_of(cpuinfo: &str) -> Option<String> {
    let field = |key: &str| {
        cpuinfo.lines().find_map(|l| {
            let (k, v) = l.split_once(':')?;
            (k.trim() == key).then(|| v.trim().to_string())
        })
    };
    let name = field("model name")?;
    Some(match (field("cpu family"), field("model")) {
        (Some(family), Some(model)) => format!("{name} (family {family} model {model})"),
        _ => name,
    })
}

/// How a command that can be stopped ended, for its exit code.
pub enum Ending {
    /// Everything ran (and every verified chain passed).
    Done,
    /// A chain failed, or a verification did (`run`, `verify`).
    Failed,
    /// Stopped by Ctrl-C after saving what was finished.
    Interrupted,
}

impl Ending {
    pub fn exit_code(self) -> std::process::ExitCode {
        match self {
            Ending::Done => std::process::ExitCode::SUCCESS,
            Ending::Failed => std::process::ExitCode::from(1),
            Ending::Interrupted => std::process::ExitCode::from(130),
        }
    }
}

/// A summary line on stderr ("wrote ...", "merged ..."), which `--quiet` silences. Errors
/// and the resume hint of an interrupted run are printed regardless.
pub fn summary(quiet: bool, message: std::fmt::Arguments) {
    if !quiet {
        eprintln!("gchain: {message}");
    }
}

/// What the library said about its choice of backend.
pub fn notes(quiet: bool, notes: &[String]) {
    for n in notes {
        summary(quiet, format_args!("{n}"));
    }
}

/// The command line that continues an interrupted run: this one with `--resume`.
pub fn resume_hint() -> String {
    let mut args: Vec<String> = std::env::args().collect();
    if args.len() == 1 {
        args.push("run".into());
    }
    if !args.iter().any(|a| a == "--resume") {
        args.push("--resume".into());
    }
    args.join(" ")
}

/// A progress bar on stderr, shown when stderr is a terminal and not `--quiet`. It counts
/// in thousandths of an item, so that a unit of work under way (one long chain) moves it
/// and gives it an ETA; the items finished are counted apart, and shown.
pub struct Bar {
    bar: indicatif::ProgressBar,
    finished: std::sync::atomic::AtomicU64,
}

/// The parts of an item the bar counts in.
const PARTS: u64 = 1000;

impl Bar {
    pub fn new(quiet: bool) -> Bar {
        let shown = !quiet && std::io::stderr().is_terminal();
        let bar = if shown { indicatif::ProgressBar::new(0) } else { indicatif::ProgressBar::hidden() };
        Bar { bar, finished: Default::default() }
    }
}

impl gchain::progress::Progress for Bar {
    fn start(&self, total: usize, unit: &str) {
        // From nothing at each start: `locate` starts the bar again for each round of
        // candidates, after finishing the one before.
        self.finished.store(0, std::sync::atomic::Ordering::Relaxed);
        self.bar.reset();
        self.bar.set_length(total as u64 * PARTS);
        let whole = |f: fn(&indicatif::ProgressState) -> u64| {
            move |s: &indicatif::ProgressState, w: &mut dyn std::fmt::Write| {
                let _ = write!(w, "{}", f(s) / PARTS);
            }
        };
        self.bar.set_style(
            indicatif::ProgressStyle::with_template(&format!(
                "{{bar:40}} {{done}}/{{total}} {unit}, {{msg}} [{{elapsed}} elapsed, eta {{eta}}]"
            ))
            .expect("the progress template is valid")
            .with_key("done", whole(|s| s.pos()))
            .with_key("total", whole(|s| s.len().unwrap_or(0))),
        );
    }

    fn advance(&self, done: usize, status: &str) {
        let finished =
            self.finished.fetch_add(done as u64, std::sync::atomic::Ordering::Relaxed) + done as u64;
        self.bar.set_position(finished * PARTS);
        self.bar.set_message(status.to_string());
    }

    fn part(&self, items: usize, share: f64) {
        let finished = self.finished.load(std::sync::atomic::Ordering::Relaxed);
        self.bar.set_position(finished * PARTS + (share * (items as u64 * PARTS) as f64) as u64);
        if self.bar.message().is_empty() {
            self.bar.set_message("under way");
        }
    }

    fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_processor_is_named_with_its_family_and_model() {
        let cpuinfo = "processor\t: 0\nvendor_id\t: AuthenticAMD\ncpu family\t: 23\nmodel\t\t: 1\nmodel name\t: AMD EPYC\nstepping\t: 2\n";
        assert_eq!(super::cpu_model_of(cpuinfo).as_deref(), Some("AMD EPYC (family 23 model 1)"));
        assert_eq!(super::cpu_model_of("model name\t: Some CPU\n").as_deref(), Some("Some CPU"));
        assert_eq!(super::cpu_model_of("processor\t: 0\n"), None);
    }
}
