//! Raw command-line arguments (clap). Nothing here is validated beyond its type; see
//! [`crate::cli::config`] for what they resolve into.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};

#[derive(Parser, Debug)]
#[command(
    name = "gchain",
    version = concat!(env!("CARGO_PKG_VERSION"), " (commit ", env!("GCHAIN_GIT_COMMIT"), ")"),
    about = "Ensemble simulator for vertical granular chains"
)]
pub struct Cli {
    /// Only errors on stderr (no summaries, no progress bar).
    #[arg(short, long, global = true)]
    pub quiet: bool,
    /// More log messages on stderr (-v info, -vv debug); RUST_LOG overrides.
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    pub verbose: u8,
    #[command(subcommand)]
    pub command: Option<Command>,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Integrate one chain or an ensemble (the cartesian product of list-valued parameters).
    Run(RunArgs),
    /// Run like `run`, then re-run chosen chains on the CPU Bulirsch-Stoer reference and
    /// compare; exits non-zero when a result is off by more than its scheme allows.
    Verify(VerifyArgs),
    /// Scattering sweep: reflection off impurities at depth d_imp, measured at grain d_imp - d.
    Scatter(ScatterArgs),
    /// Power-law fits ratio ~ d_imp^-beta of a scatter.csv, per (d, v_i, ratio).
    Fit(FitArgs),
    /// Combine the folders of a sharded sweep into one, checking that none is missing or duplicated.
    Merge(MergeArgs),
    /// Find a buried impurity block (depth, mass, size) from a probe record near the
    /// surface, with uncertainties, or decide there is none.
    Locate(LocateArgs),
    /// Reproduce the paper's measurements and figures into one folder with a report.
    Reproduce(ReproduceArgs),
    /// List the GPU adapters wgpu sees, with their limits and features.
    Info,
    /// Measure throughput in grain-steps per second for each backend, precision,
    /// integrator, chain count and chain length.
    Bench(BenchArgs),
}

#[derive(Args, Debug, Clone)]
pub struct VerifyArgs {
    #[command(flatten)]
    pub run: RunArgs,
    /// Number of chains to check (the first, the last, the strongest impulse, ...).
    #[arg(long, default_value_t = 3)]
    pub chains: usize,
}

/// Where and how to integrate, shared by the experiment commands.
#[derive(Args, Debug, Clone)]
pub struct EngineArgs {
    /// Integration scheme (fixed step).
    #[arg(long, value_enum, default_value = "verlet")]
    pub method: FixedMethodArg,
    /// Time step.
    #[arg(long, default_value_t = 1e-3, allow_negative_numbers = true)]
    pub dt: f64,
    /// Arithmetic precision.
    #[arg(long, value_enum, default_value = "f64")]
    pub precision: PrecisionArg,
    /// Contact forces: the small-strain polynomial where it covers a contact, the exact
    /// forms, or whichever measured faster on this kind of hardware.
    #[arg(long, value_enum, default_value = "auto")]
    pub forces: ForcesArg,
    #[command(flatten)]
    pub device: DeviceArgs,
}

/// Where to run.
#[derive(Args, Debug, Clone)]
pub struct DeviceArgs {
    /// The native CPU integrators, any GPU adapter, or a hardware GPU when one can run the plan.
    #[arg(long, value_enum, default_value = "auto")]
    pub backend: BackendArg,
    /// GPU adapter name substring (also WGPU_ADAPTER_NAME; WGPU_BACKEND picks the API).
    #[arg(long)]
    pub adapter: Option<String>,
}

/// The configuration file and the durable folder of `run` and `scatter`.
#[derive(Args, Debug, Clone)]
pub struct DurableArgs {
    /// A TOML run file (`run`: sections sweep, chain, integrator, observe, run) or sweep
    /// file (`scatter`: sweep, chain, measure, integrator, run); see src/config/ and
    /// examples/. Flags given on the command line override it.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Continue in --out, skipping the chains (or sweep points) already finished.
    #[arg(long)]
    pub resume: bool,
    /// Format of the large files: probes, snapshots and energy of a run, the probe series
    /// behind a sweep's rows (chains.csv, scatter.csv, fit.csv and verify.csv stay CSV).
    #[arg(long, value_enum, default_value = "csv")]
    pub format: FormatArg,
    /// Run shard I of N (the chains or points whose index is I modulo N) [default: from
    /// SLURM_ARRAY_TASK_ID and SLURM_ARRAY_TASK_COUNT, else all of them].
    #[arg(long)]
    pub shard: Option<String>,
}

#[derive(Args, Debug, Clone)]
pub struct ScatterArgs {
    #[command(flatten)]
    pub durable: DurableArgs,
    /// Impurity depths: values and ranges START:STOP:STEP, comma-separated.
    #[arg(long, default_value = "300:1100:100")]
    pub impurity_depth: String,
    /// Probe distances d above the impurity centre (probe grain d_imp - d).
    #[arg(long, default_value = "200")]
    pub probe_distance: String,
    /// Impulses v_i.
    #[arg(long, value_delimiter = ',', default_value = "1", allow_negative_numbers = true)]
    pub impulse: Vec<f64>,
    /// Impurity masses.
    #[arg(long, value_delimiter = ',', default_value = "0.1", allow_negative_numbers = true)]
    pub impurity_mass: Vec<f64>,
    /// Impurity counts.
    #[arg(long, value_delimiter = ',', default_value = "5")]
    pub impurity_count: Vec<usize>,
    /// Contact exponents.
    #[arg(long, value_delimiter = ',', default_value = "1.5", allow_negative_numbers = true)]
    pub exponent: Vec<f64>,
    /// Gravitational acceleration (0 = horizontal chain, which needs --precompression).
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub gravity: f64,
    /// Elastic constant eta.
    #[arg(long, default_value_t = 5657.0, allow_negative_numbers = true)]
    pub eta: f64,
    /// Mass of an ordinary grain.
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub grain_mass: f64,
    /// How incident and reflected pulses are separated at the probe.
    #[arg(long, value_enum, default_value = "twin")]
    pub separation: SeparationArg,
    /// Chain length for every point [default: chosen so the wall echo stays out of the window].
    #[arg(long)]
    pub grains: Option<usize>,
    /// End time for every point [default: from the reflected pulse's estimated arrival].
    #[arg(long, allow_negative_numbers = true)]
    pub t_end: Option<f64>,
    #[command(flatten)]
    pub general: GeneralArgs,
    /// Peak threshold, as a fraction of the largest magnitude in the window.
    #[arg(long, default_value_t = 0.05, allow_negative_numbers = true)]
    pub noise: f64,
    /// Probe sampling interval (a multiple of dt).
    #[arg(long, default_value_t = 0.005, allow_negative_numbers = true)]
    pub sample_dt: f64,
    #[command(flatten)]
    pub engine: EngineArgs,
    /// Output folder.
    #[arg(long, default_value = "gchain-scatter")]
    pub out: PathBuf,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum SeparationArg {
    /// Impurity-free twin chain; the scattered wave is the difference of the two series.
    Twin,
    /// The paper's split of one series into incident and reflected windows.
    Raw,
}

#[derive(Args, Debug, Clone)]
pub struct MergeArgs {
    /// Shard folders written by `gchain scatter --shard I/N`.
    #[arg(required = true)]
    pub shards: Vec<PathBuf>,
    /// Folder for the merged scatter.csv and sweep.toml.
    #[arg(long)]
    pub out: PathBuf,
    /// Format of a merged run's large files (see `gchain run --format`).
    #[arg(long, value_enum, default_value = "csv")]
    pub format: FormatArg,
}

#[derive(Args, Debug, Clone)]
pub struct FitArgs {
    /// A scatter.csv written by `gchain scatter`.
    pub scatter: PathBuf,
    /// Fit only rows with d_imp at least this.
    #[arg(long, default_value_t = 0)]
    pub min_depth: usize,
    /// Where to write the fits [default: fit.csv beside the input].
    #[arg(long)]
    pub out: Option<PathBuf>,
}

// The known column is kicked once and holds no block but the one searched, so the
// general-chain flags that add kicks or blocks are refused here, and hidden from help.
#[derive(Args, Debug, Clone)]
#[command(mut_arg("kick", |a| a.hide(true)), mut_arg("impurity_block", |a| a.hide(true)))]
pub struct LocateArgs {
    /// The measured record: a CSV file with header `t,v` (time from the kick, velocity of
    /// the probe grain), uniformly sampled from t = 0.
    #[arg(long)]
    pub measured: PathBuf,
    /// The probe grain of the record (1 = top).
    #[arg(long)]
    pub probe: usize,
    /// Number of grains N of the column.
    #[arg(long, default_value_t = 1000)]
    pub grains: usize,
    /// Initial downward velocity v_i of the kicked grain.
    #[arg(long, default_value_t = 0.1, allow_negative_numbers = true)]
    pub impulse: f64,
    /// Grain that received the impulse (1 = top).
    #[arg(long, default_value_t = 1)]
    pub impulse_grain: usize,
    /// Gravitational acceleration (0 = horizontal chain).
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub gravity: f64,
    /// Elastic constant eta.
    #[arg(long, default_value_t = 5657.0, allow_negative_numbers = true)]
    pub eta: f64,
    /// Contact exponent p (1.5 = Hertz).
    #[arg(long, default_value_t = 1.5, allow_negative_numbers = true)]
    pub exponent: f64,
    /// Mass of an ordinary grain.
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub grain_mass: f64,
    /// What is below the last grain.
    #[arg(long, value_enum, default_value = "wall")]
    pub bottom: BottomArg,
    /// Grains in the impurity block, when known.
    #[arg(long, default_value_t = 5)]
    pub impurity_count: usize,
    /// Block sizes to search, A:B (instead of --impurity-count).
    #[arg(long)]
    pub count_range: Option<String>,
    /// Block centres to search, A:B [default: every depth below the probe the block fits].
    #[arg(long)]
    pub depth_range: Option<String>,
    /// Impurity masses to search, A:B (in grain masses' units).
    #[arg(long, default_value = "0.01:10")]
    pub mass_range: String,
    /// Depth step of the first, coarse pass [default: about 60 depths over the range].
    #[arg(long, default_value_t = 0)]
    pub coarse_step: usize,
    /// Continue the search logged in --out (a rerun of the same search there continues
    /// it anyway; a folder of another search is refused without it).
    #[arg(long)]
    pub resume: bool,
    /// The column's general-chain parts, one value each (no further kicks or blocks).
    #[command(flatten)]
    pub general: GeneralArgs,
    #[command(flatten)]
    pub engine: EngineArgs,
    /// Output folder: locate.json, candidates.csv, fit.png and fit.svg, run.json, and the
    /// durable log of the candidates (locate.toml, manifest.json, results.jsonl).
    #[arg(long, default_value = "gchain-locate")]
    pub out: PathBuf,
}

#[derive(Args, Debug, Clone)]
pub struct ReproduceArgs {
    /// A reduced sweep that finishes in a few minutes on a 2-core machine without a GPU.
    #[arg(long)]
    pub quick: bool,
    #[command(flatten)]
    pub engine: EngineArgs,
    /// Format of the probe series behind each sweep's rows.
    #[arg(long, value_enum, default_value = "csv")]
    pub format: FormatArg,
    /// Output folder.
    #[arg(long, default_value = "gchain-reproduce")]
    pub out: PathBuf,
}

#[derive(Args, Debug, Clone)]
pub struct BenchArgs {
    /// Backends to measure [default: cpu, and gpu where an adapter opens].
    #[arg(long, value_enum, value_delimiter = ',')]
    pub backend: Vec<BenchBackend>,
    /// Precisions to measure.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "f32,f64")]
    pub precision: Vec<PrecisionArg>,
    /// Integrators to measure.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "verlet,rk4")]
    pub method: Vec<FixedMethodArg>,
    /// Ensemble sizes.
    #[arg(long, value_delimiter = ',', default_value = "1,16,256,4096")]
    pub chains: Vec<usize>,
    /// Chain lengths.
    #[arg(long, value_delimiter = ',', default_value = "1000,5000")]
    pub grains: Vec<usize>,
    /// Measure the general chain (hertz damping, drag, a taper and a precompression: the
    /// general path's passes and kernels) instead of the uniform one; --compare measures
    /// both.
    #[arg(long)]
    pub general: bool,
    /// Grain-steps per measurement; steps = budget / (chains x grains), between 10 and 20000.
    #[arg(long, default_value_t = 2e8)]
    pub budget: f64,
    /// Most steps per GPU dispatch, as in a run (the samples and status are read back
    /// after each dispatch, overlapped with the next).
    #[arg(long, default_value_t = 2000, value_parser = clap::value_parser!(u64).range(1..))]
    pub steps_per_dispatch: u64,
    /// Target grains per GPU thread, a list to sweep the kernel layout (threads per
    /// chain follow from the chain length; --compare uses the first) [default: 8 on a
    /// GPU; on a CPU adapter such as lavapipe 32].
    #[arg(long, value_delimiter = ',', value_parser = clap::value_parser!(u32).range(1..=32))]
    pub grains_per_thread: Vec<u32>,
    /// Measure the global-memory kernels (made for chains too long to keep in registers)
    /// on every chain length.
    #[arg(long)]
    pub global_kernel: bool,
    /// Exchange every thread's halo through workgroup memory (by default, on an adapter
    /// whose subgroups all have one size, a subgroup's lanes exchange theirs by shuffles,
    /// and only its edge lanes through workgroup memory).
    #[arg(long)]
    pub workgroup_halo: bool,
    /// Contact forces of the measured runs (--compare measures both); small-strain takes
    /// the polynomial on any adapter, where auto leaves an adapter that evaluates both
    /// sides of a branch (lavapipe before Mesa 25, see `gchain info`) the exact forms.
    #[arg(long, value_enum, default_value = "auto")]
    pub forces: ForcesArg,
    /// GPU adapter name substring (also WGPU_ADAPTER_NAME).
    #[arg(long)]
    pub adapter: Option<String>,
    /// CSV file the table is also written to.
    #[arg(long, default_value = "gchain-bench.csv")]
    pub out: PathBuf,
    /// Side by side on this machine: the plain scalar loop, the native CPU path (one
    /// thread and all), and the GPU kernels, with ratios, and the general chain beside
    /// the uniform one on each path; appended to --results. It takes
    /// --precision, and --backend cpu leaves the GPU out (--backend gpu fails where none
    /// opens, as without --compare); it always measures both integrators (its ratios are
    /// to the Verlet rows).
    #[arg(long)]
    pub compare: bool,
    /// Where --compare appends its rows (created with a header when missing).
    #[arg(long, default_value = "bench/results.csv")]
    pub results: PathBuf,
}

/// How the large result files are written.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum FormatArg {
    /// CSV: a header line, then data in long format.
    Csv,
    /// Parquet: the same columns, typed and compressed (pandas, polars, pyarrow read it).
    Parquet,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum BenchBackend {
    Cpu,
    Gpu,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum FixedMethodArg {
    Verlet,
    Rk4,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum MethodArg {
    Verlet,
    Rk4,
    Bs,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ForcesArg {
    /// Whichever measured faster on this kind of hardware.
    Auto,
    /// The polynomial of u/delta where |u/delta| <= 1/16, the exact forms elsewhere.
    SmallStrain,
    /// The exact, cancellation-free forms for every contact.
    Exact,
}

impl From<ForcesArg> for gchain::model::Forces {
    fn from(f: ForcesArg) -> Self {
        match f {
            ForcesArg::Auto => gchain::model::Forces::Auto,
            ForcesArg::SmallStrain => gchain::model::Forces::SmallStrain,
            ForcesArg::Exact => gchain::model::Forces::Exact,
        }
    }
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum PrecisionArg {
    F32,
    F64,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum BottomArg {
    Wall,
    Free,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum BackendArg {
    /// A hardware GPU if there is one (and it can run the plan), else the native CPU integrators.
    Auto,
    /// The native CPU integrators.
    Cpu,
    /// Any wgpu adapter, Mesa's lavapipe (a Vulkan driver on the CPU) included.
    Gpu,
}

/// Chain parameters; each accepts a comma-separated list, and a run covers every combination.
#[derive(Args, Debug, Clone)]
pub struct ChainArgs {
    /// Number of grains N.
    #[arg(long, value_delimiter = ',', default_value = "1000")]
    pub grains: Vec<usize>,
    /// Initial downward velocity v_i of the kicked grain [program units].
    #[arg(long, value_delimiter = ',', default_value = "0.1", allow_negative_numbers = true)]
    pub impulse: Vec<f64>,
    /// Grain number of the centre of the impurity block.
    #[arg(long, value_delimiter = ',', default_value = "500")]
    pub impurity_depth: Vec<usize>,
    /// Number of impurity grains (0 for none).
    #[arg(long, value_delimiter = ',', default_value = "5")]
    pub impurity_count: Vec<usize>,
    /// Mass of each impurity grain.
    #[arg(long, value_delimiter = ',', default_value = "0.1", allow_negative_numbers = true)]
    pub impurity_mass: Vec<f64>,
    /// Gravitational acceleration (0 = horizontal chain).
    #[arg(long, value_delimiter = ',', default_value = "1", allow_negative_numbers = true)]
    pub gravity: Vec<f64>,
    /// Elastic constant eta.
    #[arg(long, value_delimiter = ',', default_value = "5657", allow_negative_numbers = true)]
    pub eta: Vec<f64>,
    /// Contact exponent p (1.5 = Hertz).
    #[arg(long, value_delimiter = ',', default_value = "1.5", allow_negative_numbers = true)]
    pub exponent: Vec<f64>,
    /// Mass of an ordinary grain.
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub grain_mass: f64,
    /// Grain diameter (enters no equation of motion).
    #[arg(long, default_value_t = 100.0, allow_negative_numbers = true)]
    pub diameter: f64,
    /// Grain that receives the impulse (1 = top).
    #[arg(long, default_value_t = 1)]
    pub impulse_grain: usize,
    /// What is below the last grain.
    #[arg(long, value_enum, default_value = "wall")]
    pub bottom: BottomArg,
    #[command(flatten)]
    pub general: GeneralArgs,
}

/// The general-chain flags (PHYSICS.md, "General chains"); list-valued ones are axes.
#[derive(Args, Debug, Clone)]
pub struct GeneralArgs {
    /// Initial kicks GRAIN:V, repeatable or comma-separated (1:1,200:-1); replaces
    /// --impulse and --impulse-grain.
    #[arg(long, action = clap::ArgAction::Append, allow_hyphen_values = true)]
    pub kick: Vec<String>,
    /// A further impurity block DEPTH:COUNT:MASS (light or heavy), repeatable; beside the
    /// block of --impurity-depth/count/mass (--impurity-count 0 leaves only these).
    #[arg(long, action = clap::ArgAction::Append)]
    pub impurity_block: Vec<String>,
    /// Taper Q: each radius is (1 - Q) times the one above; masses go as R^3.
    #[arg(long, value_delimiter = ',', default_value = "0", allow_negative_numbers = true)]
    pub taper: Vec<f64>,
    /// Decorated chain: even grains have this times the radius of odd ones.
    #[arg(long, value_delimiter = ',', default_value = "1", allow_negative_numbers = true)]
    pub decoration: Vec<f64>,
    /// Random disorder of masses or radii: the spread of each grain's factor.
    #[arg(long, value_delimiter = ',', default_value = "0", allow_negative_numbers = true)]
    pub disorder: Vec<f64>,
    /// What the disorder perturbs.
    #[arg(long, value_enum, default_value = "mass")]
    pub disorder_of: DisorderOfArg,
    /// Distribution of the disorder factor: 1 + spread U(-1, 1), or exp(spread N(0, 1)).
    #[arg(long, value_enum, default_value = "uniform")]
    pub disorder_law: DisorderLawArg,
    /// Seeds of the disorder (one realisation each).
    #[arg(long, value_delimiter = ',', default_value = "0")]
    pub disorder_seed: Vec<u64>,
    /// Profile files, CSV `grain,radius[,mass]` (radii in the diameter's units); each a chain.
    #[arg(long, value_delimiter = ',')]
    pub profile: Vec<PathBuf>,
    /// Static precompression F0 on grain 1 from above.
    #[arg(long, value_delimiter = ',', default_value = "0", allow_negative_numbers = true)]
    pub precompression: Vec<f64>,
    /// Contact damping: gamma (a time) for the hertz law, c for the linear law.
    #[arg(long, value_delimiter = ',', default_value = "0", allow_negative_numbers = true)]
    pub damping: Vec<f64>,
    /// The damping law of the contacts.
    #[arg(long, value_enum, default_value = "hertz")]
    pub damping_law: DampingLawArg,
    /// On-site drag zeta: a force -zeta v on every grain.
    #[arg(long, value_delimiter = ',', default_value = "0", allow_negative_numbers = true)]
    pub drag: Vec<f64>,
    /// A driven boundary END:KIND:SHAPE:PARAMS: END top|bottom, KIND displacement (a wall
    /// at w(t)) or force (a piston pressing with F(t)), SHAPE sine:A:FREQ,
    /// gaussian:A:T0:WIDTH, half-sine:A:DURATION or file:PATH (CSV t,value); positive
    /// values point into the chain.
    #[arg(long, allow_hyphen_values = true)]
    pub drive: Option<String>,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum DisorderOfArg {
    Mass,
    Radius,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum DisorderLawArg {
    Uniform,
    Lognormal,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum DampingLawArg {
    Hertz,
    Linear,
}

impl From<DisorderOfArg> for gchain::model::general::DisorderOf {
    fn from(d: DisorderOfArg) -> Self {
        match d {
            DisorderOfArg::Mass => Self::Mass,
            DisorderOfArg::Radius => Self::Radius,
        }
    }
}

impl From<DisorderLawArg> for gchain::model::general::DisorderLaw {
    fn from(d: DisorderLawArg) -> Self {
        match d {
            DisorderLawArg::Uniform => Self::Uniform,
            DisorderLawArg::Lognormal => Self::Lognormal,
        }
    }
}

impl From<DampingLawArg> for gchain::model::DampingLaw {
    fn from(d: DampingLawArg) -> Self {
        match d {
            DampingLawArg::Hertz => Self::Hertz,
            DampingLawArg::Linear => Self::Linear,
        }
    }
}

#[derive(Args, Debug, Clone)]
pub struct RunArgs {
    #[command(flatten)]
    pub durable: DurableArgs,
    /// Chains per batch; each finished batch is saved before the next starts.
    #[arg(long, default_value_t = 256)]
    pub batch: usize,
    #[command(flatten)]
    pub chain: ChainArgs,
    /// Integration scheme.
    #[arg(long, value_enum, default_value = "verlet")]
    pub method: MethodArg,
    /// Time step of verlet/rk4; first guess for bs.
    #[arg(long, default_value_t = 1e-3, allow_negative_numbers = true)]
    pub dt: f64,
    /// Relative tolerance of bs.
    #[arg(long, default_value_t = 1e-10, allow_negative_numbers = true)]
    pub rtol: f64,
    /// Absolute tolerance of bs [default: rtol * the largest kick, or the drive's speed].
    #[arg(long, allow_negative_numbers = true)]
    pub atol: Option<f64>,
    /// End time.
    #[arg(long, default_value_t = 20.0, allow_negative_numbers = true)]
    pub t_end: f64,
    /// Probe grain (repeatable or comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "300")]
    pub probe: Vec<usize>,
    /// Sampling interval of probes and energy (a multiple of dt for verlet/rk4).
    #[arg(long, default_value_t = 0.01, allow_negative_numbers = true)]
    pub sample_dt: f64,
    /// Interval of the energy series (a multiple of dt for verlet/rk4).
    #[arg(long, default_value_t = 0.1, allow_negative_numbers = true)]
    pub energy_dt: f64,
    /// Record no energy series: energy.csv holds its header only and the summary no
    /// energy balance. Damped chains then run without summing their dissipated work on
    /// the CPU, which is faster.
    #[arg(long, conflicts_with = "energy_dt")]
    pub no_energy: bool,
    /// Time of a whole-chain velocity snapshot (repeatable or comma-separated)
    /// [default: 5,10,15,20, those within --t-end].
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
    pub snapshot_at: Vec<f64>,
    /// Arithmetic precision.
    #[arg(long, value_enum, default_value = "f64")]
    pub precision: PrecisionArg,
    #[command(flatten)]
    pub device: DeviceArgs,
    /// Where the adapter lacks f64 shaders, run in f32 instead of refusing.
    #[arg(long)]
    pub f32_fallback: bool,
    /// Re-run this many chains on the CPU Bulirsch-Stoer reference and compare.
    #[arg(long, default_value_t = 0)]
    pub verify: usize,
    /// Output folder.
    #[arg(long, default_value = "gchain-out")]
    pub out: PathBuf,
    /// Run verlet/rk4 beyond the estimated stability limit of dt.
    #[arg(long)]
    pub allow_unstable: bool,
    /// How verlet/rk4 evaluate contact forces: the small-strain polynomial where it covers
    /// a contact, the exact forms everywhere (the same error, rounding only), or whichever
    /// measured faster on this kind of hardware (auto: the polynomial for f64 on CPUs with
    /// AVX-512, and on hardware GPUs and lavapipe from Mesa 25).
    #[arg(long, value_enum, default_value = "auto")]
    pub forces: ForcesArg,
}

impl Default for RunArgs {
    fn default() -> Self {
        match Cli::parse_from(["gchain", "run"]).command {
            Some(Command::Run(args)) => args,
            _ => unreachable!("`gchain run` parses into Command::Run"),
        }
    }
}

// The one place each flag enum becomes its library type.

impl From<PrecisionArg> for gchain::Precision {
    fn from(p: PrecisionArg) -> Self {
        match p {
            PrecisionArg::F32 => gchain::Precision::F32,
            PrecisionArg::F64 => gchain::Precision::F64,
        }
    }
}

impl From<MethodArg> for gchain::integrate::Method {
    fn from(m: MethodArg) -> Self {
        use gchain::integrate::Method;
        match m {
            MethodArg::Verlet => Method::Verlet,
            MethodArg::Rk4 => Method::Rk4,
            MethodArg::Bs => Method::Bs,
        }
    }
}

impl From<BenchBackend> for gchain::throughput::BenchBackend {
    fn from(b: BenchBackend) -> Self {
        match b {
            BenchBackend::Cpu => gchain::throughput::BenchBackend::Cpu,
            BenchBackend::Gpu => gchain::throughput::BenchBackend::Gpu,
        }
    }
}

impl From<FixedMethodArg> for gchain::integrate::Method {
    fn from(m: FixedMethodArg) -> Self {
        use gchain::integrate::Method;
        match m {
            FixedMethodArg::Verlet => Method::Verlet,
            FixedMethodArg::Rk4 => Method::Rk4,
        }
    }
}

impl From<BackendArg> for gchain::BackendChoice {
    fn from(b: BackendArg) -> Self {
        use gchain::BackendChoice;
        match b {
            BackendArg::Auto => BackendChoice::Auto,
            BackendArg::Cpu => BackendChoice::Cpu,
            BackendArg::Gpu => BackendChoice::Gpu,
        }
    }
}

impl From<BottomArg> for gchain::model::Bottom {
    fn from(b: BottomArg) -> Self {
        match b {
            BottomArg::Wall => gchain::model::Bottom::Wall,
            BottomArg::Free => gchain::model::Bottom::Free,
        }
    }
}

impl From<SeparationArg> for gchain::experiment::scatter::Separation {
    fn from(s: SeparationArg) -> Self {
        use gchain::experiment::scatter::Separation;
        match s {
            SeparationArg::Twin => Separation::Twin,
            SeparationArg::Raw => Separation::Raw,
        }
    }
}

impl From<FormatArg> for gchain::io::Format {
    fn from(f: FormatArg) -> Self {
        match f {
            FormatArg::Csv => gchain::io::Format::Csv,
            FormatArg::Parquet => gchain::io::Format::Parquet,
        }
    }
}
