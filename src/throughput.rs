//! Throughput measurements in grain-steps per second, for `gchain bench`: the native CPU
//! integrators over an ensemble (rayon) and the GPU engine, on identical chains.

use std::time::Instant;

use serde::Serialize;

use crate::error::{Error, Result};
use crate::gpu::{GpuContext, GpuRun, HaloExchange};
use crate::integrate::{Method, State};
use crate::model::{Chain, ChainConstants, ChainSpec, Forces, SmallStrain};
use crate::real::{Precision, Real};
use crate::simulate::{cpu, RunPlan};

/// One measured configuration.
#[derive(Clone, Debug, Serialize)]
pub struct Measurement {
    pub backend: String,
    pub device: String,
    pub precision: Precision,
    pub method: Method,
    pub chains: usize,
    pub grains: usize,
    pub steps: u64,
    /// End-to-end wall time of the timed run \[s\].
    pub wall_s: f64,
    /// Kernel time from GPU timestamp queries \[s\]; `None` on the CPU or without timestamps.
    pub device_s: Option<f64>,
    /// GPU dispatches of the timed run (0 on the CPU).
    pub dispatches: u64,
    /// The GPU kernel layout (see `KernelKey::layout_name`); empty on the CPU.
    pub layout: String,
}

/// Steps of a measurement of `chains` x `grains` that integrates about `budget`
/// grain-steps, within 10..20000; errors name what makes it impossible.
pub fn budget_steps(budget: f64, chains: usize, grains: usize) -> Result<u64> {
    if !(budget.is_finite() && budget > 0.0) {
        return Err(Error::invalid(
            "budget",
            format!("{budget}: give the grain-steps per measurement, e.g. 2e8"),
        ));
    }
    if chains == 0 {
        return Err(Error::invalid("chains", "0: an ensemble needs at least one chain"));
    }
    if grains < 2 {
        return Err(Error::invalid("grains", format!("{grains}: a chain needs at least 2 grains")));
    }
    Ok((budget / (chains * grains) as f64).clamp(10.0, 20000.0) as u64)
}

/// How the GPU engine is driven in a measurement.
#[derive(Clone, Copy, Debug)]
pub struct GpuTuning {
    /// Most steps per dispatch ([`GpuRun::max_steps_per_dispatch`]).
    pub steps_per_dispatch: u64,
    /// Target grains per thread ([`GpuRun::grains_per_thread`]); `None`: the engine's
    /// default for the adapter and the chain's path.
    pub grains_per_thread: Option<u32>,
    /// The global-memory kernels even where the chain fits in registers
    /// ([`GpuRun::force_global`]).
    pub force_global: bool,
    /// How the resident kernels exchange their halo edges ([`GpuRun::halo`]).
    pub halo: HaloExchange,
}

impl Default for GpuTuning {
    fn default() -> GpuTuning {
        GpuTuning {
            steps_per_dispatch: crate::gpu::engine::STEPS_PER_DISPATCH,
            grains_per_thread: None,
            force_global: false,
            halo: HaloExchange::Auto,
        }
    }
}

impl Measurement {
    fn new(
        backend: &str,
        device: String,
        precision: Precision,
        method: Method,
        (chains, grains, steps): (usize, usize, u64),
        wall_s: f64,
        device_s: Option<f64>,
    ) -> Measurement {
        Measurement {
            backend: backend.into(),
            device,
            precision,
            method,
            chains,
            grains,
            steps,
            wall_s,
            device_s,
            dispatches: 0,
            layout: String::new(),
        }
    }

    /// What was measured, as the first columns of the benchmark CSV files: backend,
    /// device, precision, method, chains, grains, steps.
    pub fn identity(&self) -> [String; 7] {
        [
            self.backend.clone(),
            self.device.clone(),
            self.precision.name().to_string(),
            self.method.name().to_string(),
            self.chains.to_string(),
            self.grains.to_string(),
            self.steps.to_string(),
        ]
    }

    pub fn grain_steps(&self) -> f64 {
        self.chains as f64 * self.grains as f64 * self.steps as f64
    }

    /// Grain-steps per second of wall time (GPU: including uploads and readback).
    pub fn rate(&self) -> f64 {
        self.grain_steps() / self.wall_s
    }

    /// The fraction of wall time the kernels did not run: uploads, dispatch, readback and
    /// the host's work on the results. Where kernel time is measured.
    pub fn overhead(&self) -> Option<f64> {
        self.device_s.filter(|_| self.wall_s > 0.0).map(|d| 1.0 - d / self.wall_s)
    }

    /// Grain-steps per second of kernel time, where measured.
    pub fn device_rate(&self) -> Option<f64> {
        self.device_s.filter(|&s| s > 0.0).map(|s| self.grain_steps() / s)
    }

    /// [`Measurement::device_rate`] where kernel time is measured, else [`Measurement::rate`]:
    /// what a ratio between kernels compares.
    pub fn device_rate_or_rate(&self) -> f64 {
        self.device_rate().unwrap_or(self.rate())
    }
}

/// The chain every benchmark integrates: the paper's, kicked hard enough that the pulse
/// (and every branch of the force law) is busy from the first step, and every grain
/// below the kicked one set moving (alternately down and up at a hundredth of the kick),
/// so that no grain rests: the fixed-step passes leave resting grains out
/// ([`crate::integrate`]'s `rest`), and a benchmark measures the cost of the grain-steps
/// it computes. Chains too short for the paper's block of 5 impurities (under 6 grains)
/// have none.
pub fn bench_spec(grains: usize) -> ChainSpec {
    let background = |j: usize| crate::model::general::Kick {
        grain: j,
        velocity: if j.is_multiple_of(2) { 1e-2 } else { -1e-2 },
    };
    ChainSpec {
        grains,
        impulse: 1.0,
        impurities: if grains >= 6 {
            crate::model::Impurities { depth: grains / 2, ..Default::default() }
        } else {
            crate::model::Impurities::NONE
        },
        kicks: (2..=grains).map(background).collect(),
        ..ChainSpec::default()
    }
}

/// [`bench_spec`] with the general path's terms: hertz damping (gamma 1e-4) and drag
/// (zeta 1e-3), which make every force pass the general one, and per-grain constants
/// from a taper (radii down 10% along the chain, whatever its length) and a
/// precompression (F0 = 1e-3). What the issue of general chains calls "all features on
/// but drives", less the extra impurity blocks, which change only the constants as the
/// taper does.
pub fn general_bench_spec(grains: usize) -> ChainSpec {
    let mut spec = bench_spec(grains);
    spec.profile.taper = 0.1 / grains as f64;
    spec.precompression = 1e-3;
    spec.damping =
        crate::model::Damping { coefficient: 1e-4, law: crate::model::DampingLaw::Hertz, drag: 1e-3 };
    spec
}

/// The chain a measurement integrates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BenchChain {
    /// [`bench_spec`].
    Uniform,
    /// [`general_bench_spec`].
    General,
}

impl BenchChain {
    pub fn spec(self, grains: usize) -> ChainSpec {
        match self {
            BenchChain::Uniform => bench_spec(grains),
            BenchChain::General => general_bench_spec(grains),
        }
    }

    /// The measured path's name: [`backend_name`] for the uniform chain, `cpu-general` or
    /// `gpu-general` for the general one, whose passes keep the exact forms whatever the
    /// forces asked.
    pub fn path(self, backend: &str, forces: Forces) -> String {
        match self {
            BenchChain::Uniform => backend_name(backend, forces),
            BenchChain::General => format!("{backend}-general"),
        }
    }
}

/// A plan of `steps` steps with one probe sampled at the end and nothing else recorded.
fn bench_plan(precision: Precision, method: Method, forces: Forces, steps: u64) -> RunPlan {
    let mut plan = RunPlan::default();
    plan.integration.method = method;
    plan.integration.forces = forces;
    plan.integration.precision = precision;
    plan.integration.t_end = steps as f64 * plan.integration.dt;
    plan.observation.probes = vec![1];
    plan.observation.sample_dt = plan.integration.t_end;
    plan.observation.energy_dt = None;
    plan.observation.snapshot_times.clear();
    plan
}

/// The GPU engine on `ctx` as a run uses it: `steps` steps of `chains` copies of `chain`
/// in dispatches of at most `tuning.steps_per_dispatch`, one probe read back after each.
pub fn measure_gpu(
    ctx: &GpuContext,
    (chain, precision, method, forces): (BenchChain, Precision, Method, Forces),
    (chains, grains, steps): (usize, usize, u64),
    tuning: GpuTuning,
) -> Result<Measurement> {
    let plan = bench_plan(precision, method, forces, steps);
    let specs = vec![chain.spec(grains); chains];
    let prepared = cpu::prepare(&specs, &plan)?;
    // Warm-up: compiles the kernel and touches every buffer path.
    let mut warm = plan.clone();
    warm.integration.t_end = 10.0 * warm.integration.dt;
    warm.observation.sample_dt = warm.integration.t_end;
    let tuned = || {
        let mut run = GpuRun::new(ctx);
        run.grains_per_thread = tuning.grains_per_thread.map(|g| g.max(1));
        run.max_steps_per_dispatch = tuning.steps_per_dispatch.max(1);
        run.force_global = tuning.force_global;
        run.halo = tuning.halo;
        run
    };
    tuned().run(&prepared, &warm)?;
    let mut run = tuned();
    let start = Instant::now();
    run.run(&prepared, &plan)?;
    let wall_s = start.elapsed().as_secs_f64();
    let device_s = ctx.supports_timestamps().then_some(run.timings.device_s);
    let backend = chain.path("gpu", forces);
    let mut m = Measurement::new(
        &backend,
        ctx.describe(),
        precision,
        method,
        (chains, grains, steps),
        wall_s,
        device_s,
    );
    m.dispatches = run.timings.dispatches;
    m.layout = run.batches.first().map(|(k, _)| k.layout_name()).unwrap_or_default();
    Ok(m)
}

/// The card's sqrt+division ceiling ([`crate::gpu::ceiling`]) in the layout the engine
/// gives `chains` chains of `grains` grains: one workgroup per chain, each grain doing
/// only a square root and a division per step. Counts the padded grains it computes.
pub fn measure_gpu_ceiling(
    ctx: &GpuContext,
    precision: Precision,
    (chains, grains, steps): (usize, usize, u64),
    tuning: GpuTuning,
) -> Result<Measurement> {
    let target =
        tuning.grains_per_thread.unwrap_or_else(|| crate::gpu::engine::default_grains_per_thread(ctx));
    let range = crate::gpu::engine::threads_per_chain(ctx);
    let (threads, g) = crate::gpu::engine::layout_for(grains, range, target);
    let workgroups = u32::try_from(chains).unwrap_or(u32::MAX);
    let steps = u32::try_from(steps).unwrap_or(u32::MAX);
    let run = crate::gpu::ceiling::measure(ctx, precision, workgroups, (threads, g), steps)?;
    let device = format!("{}, one sqrt and one division per grain only", ctx.describe());
    let shape = (chains, (threads * g) as usize, u64::from(steps));
    let mut m =
        Measurement::new("gpu-ceiling", device, precision, Method::Verlet, shape, run.wall_s, run.device_s);
    m.dispatches = 1;
    m.layout = format!("{threads}x{g}");
    Ok(m)
}

/// The same velocity Verlet step written as the plain loop a user would write, for the
/// baseline of `gchain bench --compare`: one pass per step over the grains, the contact
/// force carried from grain to grain, compiled for baseline x86-64 without gchain's
/// vector dispatch. With `FLUSH` it is [`Verlet`](crate::integrate::Verlet)'s arithmetic, flush included (results
/// agree bit for bit); without, it is the loop as users write it, which computes the
/// pulse's subnormal precursor through slow processor assists (see [`Real::TINY`]).
#[inline(never)]
#[allow(clippy::needless_range_loop)] // indexed on purpose: this is the loop as users write it
pub fn plain_verlet_steps<T: Real, const FLUSH: bool>(
    c: &ChainConstants<T>,
    s: &mut State<T>,
    acc: &mut [T],
    dt: f64,
    steps: u64,
) {
    let n = c.grains();
    let (dt, h) = (T::of(dt), T::of(0.5 * dt));
    // The arrays as a user's `Vec`s would be: slices, indexed (a `Stream` indexed in the
    // loop would derive its slice at every index).
    let (psi, v) = (&mut s.psi[..], &mut s.v[..]);
    let (delta, sqrt_delta, static_force, eta, inv_mass) =
        (&c.delta[..], &c.sqrt_delta[..], &c.static_force[..], &c.eta[..], &c.inv_mass[..]);
    for _ in 0..steps {
        for j in 0..n {
            v[j] += h * acc[j];
            let moved = psi[j] + dt * v[j];
            psi[j] = if FLUSH { moved.flush_tiny() } else { moved };
        }
        let mut g_above = T::zero();
        for j in 0..n {
            let u = psi[j] - if j + 1 < n { psi[j + 1] } else { T::zero() };
            let g = if j + 1 < n || c.wall {
                crate::model::forces::hertz_force(u, delta[j], sqrt_delta[j], static_force[j], eta[j])
            } else {
                T::zero()
            };
            acc[j] = (g_above - g) * inv_mass[j];
            v[j] += h * acc[j];
            g_above = g;
        }
    }
}

/// The shortest of `runs` timings: on a shared machine noise only ever adds time, and
/// the one-core measurements are short (a tenth of a second).
fn fastest_of(runs: usize, mut time: impl FnMut() -> f64) -> f64 {
    (0..runs).map(|_| time()).fold(f64::INFINITY, f64::min)
}

/// The fastest of `runs` measurements (the least wall time): on a shared machine noise
/// only ever adds time.
pub fn fastest(runs: usize, mut measure: impl FnMut() -> Result<Measurement>) -> Result<Measurement> {
    let mut best = measure()?;
    for _ in 1..runs {
        let again = measure()?;
        if again.wall_s < best.wall_s {
            best = again;
        }
    }
    Ok(best)
}

/// Grain-steps per second of [`plain_verlet_steps`] on one core, with or without the
/// flush: the fastest of three runs from the same initial state.
pub fn measure_plain(precision: Precision, grains: usize, steps: u64, flush: bool) -> Result<Measurement> {
    fn go<T: Real, const FLUSH: bool>(chain: &Chain, steps: u64) -> f64 {
        let c = chain.constants::<T>();
        let (psi, v) = chain.initial_state::<T>();
        let mut s = State::new(psi, v);
        let mut acc = vec![T::zero(); chain.grains()];
        plain_verlet_steps::<T, FLUSH>(&c, &mut s, &mut acc, 1e-3, 10);
        let start = Instant::now();
        plain_verlet_steps::<T, FLUSH>(&c, &mut s, &mut acc, 1e-3, steps);
        start.elapsed().as_secs_f64()
    }
    let chain = Chain::new(&bench_spec(grains))?;
    let once = || match (precision, flush) {
        (Precision::F32, true) => go::<f32, true>(&chain, steps),
        (Precision::F32, false) => go::<f32, false>(&chain, steps),
        (Precision::F64, true) => go::<f64, true>(&chain, steps),
        (Precision::F64, false) => go::<f64, false>(&chain, steps),
    };
    let wall_s = fastest_of(3, once);
    let (backend, device) = if flush {
        ("plain-loop", "one core, plain scalar loop")
    } else {
        ("plain-noflush", "one core, plain scalar loop without the flush")
    };
    Ok(Measurement::new(backend, device.into(), precision, Method::Verlet, (1, grains, steps), wall_s, None))
}

/// The rate at which one core can do the only work a Hertz contact cannot share: one
/// square root and one division (`u / (sqrt(delta + u) + sqrt(delta))`), over 1000-grain
/// arrays with the same vector dispatch as the integrators. Every grain-step needs one
/// of each, so this bounds any correct step from above: the CPU's ceiling. The fastest
/// of three runs.
pub fn measure_sqrt_div_ceiling(precision: Precision, passes: u64) -> Measurement {
    fn go<T: Real>(passes: u64) -> f64 {
        let n = 1000;
        let chain = crate::model::Chain::new(&bench_spec(n)).expect("the benchmark chain is valid");
        let c = chain.constants::<T>();
        let u: Vec<T> = (0..n).map(|k| T::of(1e-6 * (k as f64 + 1.0))).collect();
        let mut out = vec![T::zero(); n];
        let start = Instant::now();
        for _ in 0..passes {
            crate::integrate::simd::dispatch!(
                crate::integrate::simd::exact_loops_prefer_512_bit_vectors(T::PRECISION),
                {
                    // Every slice cut to n: a bounds check left on one keeps the loop scalar.
                    let (u, d, sd, out) = (&u[..n], &c.delta[..n], &c.sqrt_delta[..n], &mut out[..n]);
                    for k in 0..n {
                        out[k] = u[k] / ((d[k] + u[k]).sqrt() + sd[k]);
                    }
                }
            );
            std::hint::black_box(&mut out);
        }
        start.elapsed().as_secs_f64()
    }
    let wall_s = fastest_of(3, || crate::with_real!(precision, T => go::<T>(passes)));
    let device = "one core, one sqrt and one division per grain only".to_string();
    Measurement::new("ceiling", device, precision, Method::Verlet, (1, 1000, passes), wall_s, None)
}

/// The rate at which one core can do the only work a small-strain contact cannot share:
/// its ratio `x = u / delta` (a multiply) and the force `L x P(x)` (the inner tier's fused
/// multiply-adds, the shortest polynomial, and two multiplies), over 1000-grain arrays
/// with the vector dispatch of the small-strain path. Every covered grain-step needs at
/// least this, so it bounds the small-strain step from above: the FMA ceiling. The
/// fastest of three runs.
pub fn measure_small_strain_ceiling(precision: Precision, passes: u64) -> Measurement {
    fn go<T: Real>(passes: u64) -> f64 {
        const N: usize = 1000;
        let n = N;
        let chain = crate::model::Chain::new(&bench_spec(n)).expect("the benchmark chain is valid");
        let c = chain.constants::<T>();
        let ss = SmallStrain::<T>::for_law(chain.law).expect("the benchmark chain is Hertzian");
        let u: Vec<T> = (0..n).map(|k| T::of(1e-6 * (k as f64 + 1.0))).collect();
        let mut out = vec![T::zero(); n];
        // The scratch lives outside the timed passes: zeroing it in each would be timed too.
        let (mut x, mut g) = ([T::zero(); N], [T::zero(); N]);
        let start = Instant::now();
        for _ in 0..passes {
            crate::integrate::simd::dispatch!(true, {
                let (u, inv_d, sf, out) = (&u[..n], &c.inv_delta[..n], &c.static_force[..n], &mut out[..n]);
                for k in 0..n {
                    x[k] = u[k] * inv_d[k];
                }
                ss.inner_forces(&x, &mut g);
                for k in 0..n {
                    out[k] = sf[k] * g[k];
                }
            });
            std::hint::black_box(&mut out);
        }
        start.elapsed().as_secs_f64()
    }
    let wall_s = fastest_of(3, || crate::with_real!(precision, T => go::<T>(passes)));
    let device = "one core, the small-strain polynomial per grain only".to_string();
    Measurement::new("fma-ceiling", device, precision, Method::Verlet, (1, 1000, passes), wall_s, None)
}

/// How [`measure_cpu_ensemble`] names the native CPU on `threads` threads.
pub fn cpu_device(threads: usize) -> String {
    format!("native CPU, {threads} thread(s)")
}

/// The native CPU ensemble path on `threads` threads, over `chains` copies of `chain`.
pub fn measure_cpu_ensemble(
    (chain, precision, method, forces): (BenchChain, Precision, Method, Forces),
    chains: usize,
    grains: usize,
    steps: u64,
    threads: usize,
) -> Result<Measurement> {
    let plan = bench_plan(precision, method, forces, steps);
    let prepared = cpu::prepare(&vec![chain.spec(grains); chains], &plan)?;
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("a thread pool starts");
    let wall_s = pool.install(|| {
        let start = Instant::now();
        cpu::run_ensemble(&prepared, &plan);
        start.elapsed().as_secs_f64()
    });
    let device = cpu_device(threads);
    Ok(Measurement::new(
        &chain.path("cpu", forces),
        device,
        precision,
        method,
        (chains, grains, steps),
        wall_s,
        None,
    ))
}

/// Where a measurement of a [`BenchGrid`] runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BenchBackend {
    /// The native CPU integrators on [`BenchGrid::threads`] threads.
    Cpu,
    /// The GPU engine, once per layout of [`BenchGrid::grains_per_thread`].
    Gpu,
}

/// Every combination `gchain bench` and Python's `gchain.bench` measure: each backend,
/// precision, scheme, ensemble size and chain length in that order, each a measurement of
/// about `budget` grain-steps.
#[derive(Clone, Debug)]
pub struct BenchGrid {
    pub backends: Vec<BenchBackend>,
    pub precisions: Vec<Precision>,
    pub methods: Vec<Method>,
    pub chains: Vec<usize>,
    pub grains: Vec<usize>,
    pub chain: BenchChain,
    pub forces: Forces,
    /// Grain-steps a measurement integrates ([`budget_steps`]).
    pub budget: f64,
    /// The GPU layouts measured, one after the other: `None` is the engine's default for
    /// the adapter and the chain's path.
    pub grains_per_thread: Vec<Option<u32>>,
    /// The rest of the GPU engine's tuning (its `grains_per_thread` is each of the
    /// above in turn).
    pub tuning: GpuTuning,
    /// Threads of the native CPU measurements.
    pub threads: usize,
}

impl BenchGrid {
    /// Checks that every measurement has a possible size, before any runs.
    pub fn validate(&self) -> Result<()> {
        for &chains in &self.chains {
            for &grains in &self.grains {
                budget_steps(self.budget, chains, grains)?;
            }
        }
        Ok(())
    }

    /// Measures every combination, handing each measurement to `each` as it is done. The
    /// GPU's are left out without `gpu`, and in f64 where it has no f64 shaders. Once
    /// `stop` is set the measurement in flight is the last: [`Error::Interrupted`], after
    /// `each` has had all that were done.
    pub fn run(
        &self,
        gpu: Option<&GpuContext>,
        stop: Option<&std::sync::atomic::AtomicBool>,
        mut each: impl FnMut(Measurement),
    ) -> Result<()> {
        self.validate()?;
        let stopped = || stop.is_some_and(|s| s.load(std::sync::atomic::Ordering::SeqCst));
        for &backend in &self.backends {
            for &precision in &self.precisions {
                for &method in &self.methods {
                    for &chains in &self.chains {
                        for &grains in &self.grains {
                            let shape = (chains, grains, budget_steps(self.budget, chains, grains)?);
                            self.measure_at(gpu, backend, (precision, method), shape, &stopped, &mut each)?;
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// The measurements of one combination on `backend`: one on the CPU, one per layout
    /// on the GPU (none without one, or in f64 where it has no f64 shaders), each after a
    /// look at `stopped`.
    fn measure_at(
        &self,
        gpu: Option<&GpuContext>,
        backend: BenchBackend,
        (precision, method): (Precision, Method),
        (chains, grains, steps): (usize, usize, u64),
        stopped: &dyn Fn() -> bool,
        each: &mut impl FnMut(Measurement),
    ) -> Result<()> {
        let path = (self.chain, precision, method, self.forces);
        match backend {
            BenchBackend::Cpu => {
                if stopped() {
                    return Err(Error::Interrupted);
                }
                each(measure_cpu_ensemble(path, chains, grains, steps, self.threads)?);
            }
            BenchBackend::Gpu => {
                let Some(ctx) = gpu.filter(|c| precision == Precision::F32 || c.supports_f64()) else {
                    return Ok(());
                };
                for &grains_per_thread in &self.grains_per_thread {
                    if stopped() {
                        return Err(Error::Interrupted);
                    }
                    let tuning = GpuTuning { grains_per_thread, ..self.tuning };
                    each(measure_gpu(ctx, path, (chains, grains, steps), tuning)?);
                }
            }
        }
        Ok(())
    }
}

/// A measurement as a row of `gchain bench`'s table and of `gchain.bench`'s columns.
#[derive(Clone, Debug, Default, Serialize)]
pub struct BenchRow {
    /// The measured path ([`BenchChain::path`]).
    pub backend: String,
    pub device: String,
    pub precision: String,
    pub method: String,
    pub chains: usize,
    pub grains: usize,
    pub steps: u64,
    /// The GPU kernel layout; empty on the CPU.
    pub layout: String,
    /// \[s\]
    pub wall_s: f64,
    /// Kernel time \[s\], where measured.
    pub device_s: Option<f64>,
    pub grain_steps_per_s: f64,
    /// Per second of kernel time, where measured.
    pub device_grain_steps_per_s: Option<f64>,
    pub dispatches: u64,
    /// The share of wall time the kernels did not run, where kernel time is measured.
    pub overhead: Option<f64>,
}

impl Measurement {
    /// This measurement as a [`BenchRow`].
    pub fn row(&self) -> BenchRow {
        BenchRow {
            backend: self.backend.clone(),
            device: self.device.clone(),
            precision: self.precision.name().into(),
            method: self.method.name().into(),
            chains: self.chains,
            grains: self.grains,
            steps: self.steps,
            layout: self.layout.clone(),
            wall_s: self.wall_s,
            device_s: self.device_s,
            grain_steps_per_s: self.rate(),
            device_grain_steps_per_s: self.device_rate(),
            dispatches: self.dispatches,
            overhead: self.overhead(),
        }
    }
}

/// A measured path's name: `cpu`, `gpu` with the forces left to the path
/// ([`Forces::Auto`]), `cpu-small-strain`, `gpu-exact`, ... with the forces named.
pub fn backend_name(backend: &str, forces: Forces) -> String {
    match forces {
        Forces::Auto => backend.to_string(),
        named => format!("{backend}-{}", named.name()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bench_chains_are_valid_at_any_length_and_the_general_one_takes_the_general_path() {
        for grains in [2, 5, 6, 1000, 40000] {
            Chain::new(&bench_spec(grains)).expect("a valid chain");
            let chain = Chain::new(&general_bench_spec(grains)).expect("a valid chain");
            assert!(chain.constants::<f64>().general.is_some(), "{grains} grains: the general path");
            // Radii 10% down along the chain, whatever its length.
            let shrink = chain.radius[grains - 1] / chain.radius[0];
            let want = (1.0 - 0.1 / grains as f64).powi(grains as i32 - 1);
            assert!((shrink - want).abs() < 1e-12 && (0.9..0.96).contains(&shrink), "{grains}: {shrink}");
            // Every grain moving, as in the uniform benchmark chain.
            let (_, v) = chain.initial_state::<f64>();
            assert!(v.iter().all(|&v| v != 0.0), "{grains} grains");
        }
        assert!(Chain::new(&bench_spec(1000)).unwrap().constants::<f64>().general.is_none());
    }
}
