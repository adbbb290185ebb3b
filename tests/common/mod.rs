//! Helpers shared by the integration tests.
#![allow(dead_code)]

pub mod dd;

use gchain::integrate::Method;
use gchain::model::{Chain, ChainSpec};
use gchain::simulate::{cpu, ChainRecord, RunPlan};
use gchain::Precision;

/// A plan for `method` at step `dt` to `t_end`, probing `probes` every `sample_dt`.
pub fn plan(method: Method, dt: f64, t_end: f64, probes: Vec<usize>, sample_dt: f64) -> RunPlan {
    let mut plan = RunPlan::default();
    plan.integration.method = method;
    plan.integration.dt = dt;
    plan.integration.t_end = t_end;
    plan.observation.probes = probes;
    plan.observation.sample_dt = sample_dt;
    plan.observation.snapshot_times = vec![];
    plan.observation.energy_dt = None;
    plan
}

pub fn with_precision(mut plan: RunPlan, precision: Precision) -> RunPlan {
    plan.integration.precision = precision;
    plan
}

/// Runs one chain on the CPU and insists it completes.
pub fn run(spec: &ChainSpec, plan: &RunPlan) -> ChainRecord {
    let chains = cpu::prepare(std::slice::from_ref(spec), plan).expect("valid test input");
    let record = cpu::run_chain(&chains[0], plan, 0);
    assert!(record.is_complete(), "run failed: {:?}", record.failure);
    record
}

pub fn chain(spec: &ChainSpec) -> Chain {
    Chain::new(spec).expect("valid test chain")
}

/// max |a - b| / max |a|.
pub fn relative_deviation(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let scale = a.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max) / scale
}

/// Time of the maximum of `v`, refined by a parabola through the three samples around it.
pub fn peak_time(times: &[f64], v: &[f64]) -> (f64, f64) {
    let (i, _) =
        v.iter().enumerate().fold((0, f64::NEG_INFINITY), |b, (i, &x)| if x > b.1 { (i, x) } else { b });
    assert!(i > 0 && i + 1 < v.len(), "peak at the edge of the window");
    let (a, b, c) = (v[i - 1], v[i], v[i + 1]);
    let denom = a - 2.0 * b + c;
    let shift = 0.5 * (a - c) / denom;
    let dt = times[i + 1] - times[i];
    (times[i] + shift * dt, b - 0.25 * (a - c) * shift)
}

/// The name the engine gives a resident layout of `threads` threads of `grains` grains on
/// `ctx`'s adapter: marked `/sg` where its subgroups all have one size and the threads are
/// a whole number of them (the halo exchange by subgroup shuffles).
pub fn resident_layout(ctx: &gchain::gpu::GpuContext, threads: u32, grains: u32) -> String {
    let shuffled = ctx.subgroup_size().is_some_and(|lanes| threads.is_multiple_of(lanes));
    format!("{threads}x{grains}{}", if shuffled { "/sg" } else { "" })
}

/// Opens a GPU context on any adapter (lavapipe included). Without one the test is
/// skipped with its reason printed, unless GCHAIN_REQUIRE_GPU is set (as in CI), where
/// a missing adapter fails the test.
pub fn gpu() -> Option<gchain::gpu::GpuContext> {
    match gchain::gpu::GpuContext::open(gchain::gpu::AdapterChoice::Any, None) {
        Ok(ctx) => {
            eprintln!("GPU tests on {}", ctx.describe());
            Some(ctx)
        }
        Err(e) if std::env::var_os("GCHAIN_REQUIRE_GPU").is_some() => {
            panic!("GCHAIN_REQUIRE_GPU is set but no adapter opened: {e}")
        }
        Err(e) => {
            eprintln!("SKIPPED: no wgpu adapter: {e}");
            None
        }
    }
}

/// max over probes of max |a - b| / max |b|.
pub fn record_deviation(a: &ChainRecord, b: &ChainRecord) -> f64 {
    assert_eq!(a.times.len(), b.times.len(), "records of different length");
    a.probe_v.iter().zip(&b.probe_v).map(|(x, y)| relative_deviation(y, x)).fold(0.0, f64::max)
}

/// A fresh scratch directory, removed with everything in it when the guard drops (also
/// when the test fails), so that test runs leave nothing behind.
pub fn scratch_root() -> tempfile::TempDir {
    tempfile::Builder::new().prefix("gchain-test-").tempdir().expect("a temporary directory")
}

/// A scratch directory and inside it the not-yet-existing path `name`, for a command's
/// `--out`: gchain creates its output folders itself and refuses some that exist.
pub fn scratch(name: &str) -> (tempfile::TempDir, std::path::PathBuf) {
    let root = scratch_root();
    let path = root.path().join(name);
    (root, path)
}

/// What a long-running call reports: the totals of its starts, and the share done of each
/// unit of work while it runs ([`gchain::progress::Progress::part`]), as they came.
#[derive(Default)]
pub struct Reports {
    pub starts: std::sync::Mutex<Vec<usize>>,
    pub parts: std::sync::Mutex<Vec<(usize, f64)>>,
}

impl gchain::progress::Progress for Reports {
    fn start(&self, total: usize, _: &str) {
        self.starts.lock().unwrap().push(total);
    }
    fn advance(&self, _: usize, _: &str) {}
    fn finish(&self) {}
    fn part(&self, items: usize, share: f64) {
        self.parts.lock().unwrap().push((items, share));
    }
    /// Often enough that a unit of a tenth of a second reports several times on any
    /// machine, where the default quarter second left the tests' count of reports to the
    /// speed of the processor.
    fn period(&self) -> std::time::Duration {
        std::time::Duration::from_millis(10)
    }
}

/// A fresh (not resumed) durable folder `dir` of the whole job, reporting to `progress`.
pub fn durable<'a>(
    dir: &std::path::Path,
    progress: &'a dyn gchain::progress::Progress,
) -> gchain::durable::Durable<'a> {
    gchain::durable::Durable {
        dir: dir.to_path_buf(),
        resume: false,
        shard: gchain::durable::Shard::WHOLE,
        stop: None,
        progress,
        format: gchain::io::Format::Csv,
    }
}
