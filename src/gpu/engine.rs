//! The batched GPU ensemble driver.
//!
//! Chains are grouped by contact law and by kernel layout (threads per chain and grains
//! per thread, from the chain length), then split into batches that respect the device's
//! largest storage binding and workgroup count. Each batch runs as a series of
//! dispatches, each advancing every chain of the batch by up to
//! [`GpuRun::max_steps_per_dispatch`] steps with probes recorded on the GPU. The host
//! reads back each dispatch's samples and per-chain finiteness flag while the next
//! dispatch runs (a ring of two readback slots, so the device does not wait for the
//! host), and the whole state only at snapshot and energy times.

use std::sync::Arc;
use std::time::Instant;

use bytemuck::{Pod, Zeroable};

use crate::error::{Error, Result};
use crate::gpu::context::{GpuContext, Kernel, KernelTimer};
use crate::gpu::shaders::{edge_values, halo_workgroup_bytes, KernelKey};
use crate::integrate::Method;
use crate::model::{Chain, ContactLaw, Forces, Signal, SmallStrain};
use crate::progress::Watch;
use crate::real::{Precision, Real};
use crate::simulate::plan::{Event, RunPlan};
use crate::simulate::record::{recorded_energy, ChainRecord, Failure};

const NO_FAILURE: u32 = u32::MAX;

/// The uniform of one dispatch: `struct Dispatch` of shaders/chain_common.wgsl, field for
/// field ([`DISPATCH_LAYOUT`] is checked against the kernels by a test).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct DispatchParams {
    pub steps: u32,
    pub first_step: u32,
    pub sample_stride: u32,
    pub first_sample: u32,
    pub sample_capacity: u32,
    pub probes: u32,
    pub padded: u32,
    pub chain_u32_stride: u32,
}

/// The fields of [`DispatchParams`] with their byte offsets, as the kernels must see them.
pub const DISPATCH_LAYOUT: [(&str, usize); 8] = {
    use std::mem::offset_of;
    [
        ("steps", offset_of!(DispatchParams, steps)),
        ("first_step", offset_of!(DispatchParams, first_step)),
        ("sample_stride", offset_of!(DispatchParams, sample_stride)),
        ("first_sample", offset_of!(DispatchParams, first_sample)),
        ("sample_capacity", offset_of!(DispatchParams, sample_capacity)),
        ("probes", offset_of!(DispatchParams, probes)),
        ("padded", offset_of!(DispatchParams, padded)),
        ("chain_u32_stride", offset_of!(DispatchParams, chain_u32_stride)),
    ]
};

/// One buffer a chain kernel binds in group 0.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Binding {
    /// The WGSL variable.
    pub name: &'static str,
    pub number: u32,
    /// Whether the kernel writes it (storage `read_write`); the uniform is read-only.
    pub written: bool,
}

const fn binding(name: &'static str, number: u32, written: bool) -> Binding {
    Binding { name, number, written }
}

/// The bindings of the chain kernels, in the order the engine lists its buffers; the
/// bind groups are built from this table, and a test checks it against the kernels.
pub const BINDINGS: [Binding; 10] = [
    binding("run", 0, false),
    binding("coeffs", 1, false),
    binding("chain_u32", 2, false),
    binding("contact_eta", 3, false),
    binding("grain_const", 4, false),
    binding("state", 5, true),
    binding("samples", 6, true),
    binding("status", 7, true),
    binding("scratch", 8, true),
    binding("drive_signal", 9, false),
];

/// The bindings the engine binds for the kernel `key`: the global kernels' scratch only
/// for them, since a pipeline's layout holds only what its entry point uses. Every kernel
/// binds the drive signal (the general path reads it; without a drive it is a placeholder).
pub fn bindings_for(key: &KernelKey) -> impl Iterator<Item = Binding> + '_ {
    BINDINGS.into_iter().filter(|b| b.name != "scratch" || key.uses_scratch())
}

/// Whether the GPU kernels can run `chain` under `plan` on `ctx`; the error says why not.
pub fn gpu_supports(ctx: &GpuContext, chain: &Chain, plan: &RunPlan) -> Result<()> {
    let i = &plan.integration;
    if i.method == Method::Bs {
        return Err(Error::invalid(
            "method",
            "Bulirsch-Stoer is adaptive and runs on the CPU only; use --method verlet|rk4 on the GPU or --backend cpu",
        ));
    }
    if !chain.law.is_sqrt_only() {
        return Err(Error::invalid(
            "exponent",
            format!(
                "the GPU kernels need p = k/2 (1, 1.5, 2, 2.5, ...): WGSL's pow/exp/log are 32-bit only and \
                 would lose the small force increments; p = {} runs with --backend cpu",
                chain.spec.exponent
            ),
        ));
    }
    if plan.end_step() >= u64::from(u32::MAX) {
        return Err(Error::invalid(
            "t-end",
            format!(
                "t-end / dt = {} steps, and the GPU kernels number steps in 32 bits (at most {}); use a \
                 shorter --t-end, a larger --dt, or --backend cpu",
                plan.end_step(),
                u32::MAX - 1
            ),
        ));
    }
    if i.precision == Precision::F64 && !ctx.supports_f64() {
        return Err(Error::Gpu(format!(
            "adapter {} has no SHADER_F64: use --precision f32 or --backend cpu",
            ctx.info.name
        )));
    }
    Ok(())
}

fn twice_p(law: ContactLaw) -> u32 {
    match law {
        ContactLaw::Hertz => 3,
        ContactLaw::HalfInteger { twice_p } => twice_p,
        ContactLaw::General { .. } => unreachable!("checked by gpu_supports"),
    }
}

/// Dispatches in flight at once: one runs while the host reads back the one before.
const RING: usize = 2;

/// One slot of the readback ring: a dispatch's parameters, and where its samples,
/// status and kernel time are copied for the host.
struct Slot {
    uniform: wgpu::Buffer,
    /// The drive's signal at this slot's dispatch (a placeholder without a drive).
    drive_signal: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    samples: wgpu::Buffer,
    status: wgpu::Buffer,
    timer: Option<KernelTimer>,
}

/// One ring slot of a batch on `kernel`: its dispatch uniform and drive signal, bound
/// with the batch's `shared` buffers (in the order of `BINDINGS`, `None` at the slot's own
/// two), and readback buffers of `(samples, status)` bytes.
fn slot(
    ctx: &GpuContext,
    kernel: &Kernel,
    shared: [Option<&wgpu::Buffer>; 10],
    (samples_bytes, status_bytes): (u64, u64),
    drive_bytes: u64,
) -> Slot {
    let device = &ctx.device;
    let uniform = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("dispatch"),
        size: std::mem::size_of::<DispatchParams>() as u64,
        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let drive_signal = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("drive_signal"),
        size: drive_bytes,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let at = |name: &str| BINDINGS.iter().position(|b| b.name == name).expect("a binding of the table");
    let mut buffers = shared;
    buffers[at("run")] = Some(&uniform);
    buffers[at("drive_signal")] = Some(&drive_signal);
    let entries: Vec<wgpu::BindGroupEntry> = BINDINGS
        .iter()
        .zip(buffers)
        .filter(|(b, _)| bindings_for(&kernel.key).any(|bound| bound == **b))
        .map(|(b, buffer)| wgpu::BindGroupEntry {
            binding: b.number,
            resource: buffer.expect("the kernel's buffers exist").as_entire_binding(),
        })
        .collect();
    let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("chains"),
        layout: &kernel.layout,
        entries: &entries,
    });
    Slot {
        uniform,
        drive_signal,
        bind_group,
        samples: ctx.readback("samples readback", samples_bytes),
        status: ctx.readback("status readback", status_bytes),
        timer: KernelTimer::new(ctx),
    }
}

/// A dispatch submitted and not yet read back: steps `step + 1 ..= step + steps`.
struct InFlight {
    slot: usize,
    submission: wgpu::SubmissionIndex,
    step: u64,
    steps: u64,
}

/// Where the kernel puts a sample: `((chain * slots + probe) * capacity + sample) * 2`.
struct SampleLayout {
    stride: u64,
    dt: f64,
    slots: usize,
    capacity: usize,
    probes: usize,
}

/// Time spent by a GPU run.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct GpuTimings {
    /// Kernel execution time from timestamp queries (0 when the adapter has none).
    pub device_s: f64,
    /// Wall time including uploads, dispatches and readbacks.
    pub wall_s: f64,
    pub dispatches: u64,
    pub batches: u64,
}

/// A GPU ensemble run on a context.
pub struct GpuRun<'a> {
    pub ctx: &'a GpuContext,
    /// Most steps one dispatch advances. Bounds each dispatch's duration and the sample
    /// buffer; more steps per dispatch means less overhead.
    pub max_steps_per_dispatch: u64,
    /// Most chains per batch, on top of the device limits (for tests of batching).
    pub max_chains_per_batch: Option<usize>,
    /// Use the global-memory kernels even for chains that fit in registers.
    pub force_global: bool,
    /// Whether the kernels take small-strain forces where the plan leaves the choice to
    /// the engine ([`Forces::Auto`]; asked for by name, they are taken on any adapter). By
    /// default where the adapter skips a branch side that none of a subgroup's lanes take
    /// ([`skips_untaken_branches`](crate::gpu::context::skips_untaken_branches): hardware
    /// GPUs, lavapipe from Mesa 25): elsewhere the polynomial costs on top of the exact
    /// form. The kernels themselves are the CPU's twins either way (tests/gpu_engine.rs,
    /// on lavapipe).
    pub small_strain_kernels: bool,
    /// About how many grains each thread keeps in registers (a tuning knob: fewer means
    /// more threads per chain and more halo exchange, more means more registers); `None`:
    /// the adapter's default ([`default_grains_per_thread`]).
    pub grains_per_thread: Option<u32>,
    /// How the resident kernels' threads exchange their halo edges.
    pub halo: HaloExchange,
    pub timings: GpuTimings,
    /// The kernel and the number of chains of each batch run so far.
    pub batches: Vec<(KernelKey, usize)>,
    /// Its stop flag is checked between dispatches (once set, the run ends with
    /// [`Error::Interrupted`]); each dispatch counts its steps in it.
    pub watch: Watch<'a>,
}

/// How the threads of a resident kernel exchange their halo edges
/// ([`GpuRun::halo`]); the results are the same either way.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum HaloExchange {
    /// By shuffles within subgroups where the adapter's subgroups all have one size
    /// ([`GpuContext::subgroup_size`]), only each subgroup's edge lanes through workgroup
    /// memory; else every thread's edges through workgroup memory.
    #[default]
    Auto,
    /// Every thread's edges through workgroup memory.
    Workgroup,
    /// By shuffles within subgroups of this many lanes whatever sizes the adapter reports
    /// (for one that reports a range but runs compute in one size), on an adapter with
    /// subgroup operations (elsewhere through workgroup memory). The kernels check the
    /// subgroups they run in: where they are not full subgroups of this many lanes the run
    /// fails with [`Error::Gpu`] and no result is kept.
    Subgroups(u32),
}

/// Most grains a thread keeps in registers; longer chains use the global-memory kernels.
/// It is also the most lavapipe (Mesa 22.3) computes correctly: at 36 grains per thread
/// its resident kernels went wrong after a few thousand steps even without naga's index
/// clamps (which broke them from 26 on; see `GpuContext::compile`).
pub const MAX_RESIDENT_GRAINS_PER_THREAD: u32 = 32;

/// The default of [`GpuRun::max_steps_per_dispatch`].
pub const STEPS_PER_DISPATCH: u64 = 2000;

/// The default of [`GpuRun::grains_per_thread`] on a hardware GPU (to be tuned on one:
/// `gchain bench --grains-per-thread 4,8,16`).
pub const GRAINS_PER_THREAD: u32 = 8;

/// The default of [`GpuRun::grains_per_thread`] on a CPU adapter such as lavapipe, where
/// invocations are vector lanes and fewer of them per chain pay less for the halo
/// exchange. Measured on lavapipe, 256 and 4096 chains of 1000, 2000 and 5000 grains,
/// both schemes and precisions, two runs each (wall grain-steps/s): 32 per thread was
/// faster than 16 in 44 of the 48 pairs, by 9% in the median, from -12% to +40%.
/// The general path (damping, drag, a drive) takes it too: against the 24 it had (16 a
/// thread at 1000 and 2000 grains) 32 was faster in 14 of 16 cases once its kernels
/// recorded probes by selects (lavapipe 22.3 on dev-zen5, two runs each; BENCHMARKS.md,
/// "Probes recorded by selects"). It is also the most there is
/// ([`MAX_RESIDENT_GRAINS_PER_THREAD`]).
pub const CPU_ADAPTER_GRAINS_PER_THREAD: u32 = 32;

/// The default grains per thread for the adapter of `ctx`, on either path. Hardware
/// GPUs take [`GRAINS_PER_THREAD`] (not yet measured on one).
pub fn default_grains_per_thread(ctx: &GpuContext) -> u32 {
    if ctx.info.device_type == wgpu::DeviceType::Cpu {
        CPU_ADAPTER_GRAINS_PER_THREAD
    } else {
        GRAINS_PER_THREAD
    }
}

/// The forces a run's kernels take on the adapter of `ctx` when `asked` is asked for, with
/// the engine's default choice ([`GpuRun::small_strain_kernels`]): the kernels' twin of
/// `simulate::cpu::forces_taken`.
pub fn forces_taken(ctx: &GpuContext, asked: Forces) -> Forces {
    resolve_forces(ctx.skips_untaken_branches(), asked)
}

/// [`Forces::Auto`] as the small-strain forces where `small_strain_kernels`, else the
/// exact ones; a named choice as named.
fn resolve_forces(small_strain_kernels: bool, asked: Forces) -> Forces {
    match asked {
        Forces::Auto if small_strain_kernels => Forces::SmallStrain,
        Forces::Auto => Forces::Exact,
        named => named,
    }
}

/// The fewest and the most threads a chain's workgroup may have on the device of `ctx`.
/// The fewest is one subgroup, the lanes that run in lockstep (a warp of 32 on NVIDIA, 8
/// vector lanes on lavapipe), but no more than 32: fewer threads would leave lanes idle,
/// and on lavapipe each further subgroup adds a switch at every barrier. Measured there,
/// 4096 chains, Verlet f32 (f64), grain-steps/s: 128 grains as 8x16 5.4e8 (3.7e8)
/// against 32x4 3.1e8 (2.0e8); 256 grains as 16x16 5.4e8 (3.6e8) against 32x8 3.1e8
/// (3.0e8).
pub fn threads_per_chain(ctx: &GpuContext) -> (u32, u32) {
    let limits = ctx.device.limits();
    let most = limits.max_compute_invocations_per_workgroup.min(limits.max_compute_workgroup_size_x).max(1);
    (ctx.info.subgroup_max_size.clamp(1, 32).min(most), most)
}

/// `(fewest, most)` threads per chain ([`threads_per_chain`]) with the most halved until
/// the halo exchange's arrays, edges of `edge_values` reals, fit `memory_bytes` of
/// workgroup memory (chains too long for the threads left take the global-memory
/// kernels). The exchange keeps an edge for every `threads_per_slot` threads: 1 through
/// workgroup memory, a subgroup's lanes with the subgroup halo.
pub fn halo_fitting(
    (fewest, most): (u32, u32),
    memory_bytes: u32,
    precision: Precision,
    edge_values: u32,
    threads_per_slot: u32,
) -> (u32, u32) {
    let slots = |threads: u32| threads.div_ceil(threads_per_slot.max(1));
    let mut most = most;
    while most > fewest && halo_workgroup_bytes(precision, edge_values, slots(most)) > memory_bytes {
        most /= 2;
    }
    (fewest, most.max(fewest))
}

/// Threads per chain and grains per thread for chains of up to `n` grains: about
/// `target` grains per thread, threads a power of two within `(fewest, most)`
/// ([`threads_per_chain`]).
pub fn layout_for(n: usize, (fewest, most): (u32, u32), target: u32) -> (u32, u32) {
    let threads =
        (n.div_ceil(target.max(1) as usize) as u32).next_power_of_two().clamp(fewest, most.max(fewest));
    let g = (n as u32).div_ceil(threads);
    (threads, g)
}

impl<'a> GpuRun<'a> {
    pub fn new(ctx: &'a GpuContext) -> GpuRun<'a> {
        GpuRun {
            ctx,
            max_steps_per_dispatch: STEPS_PER_DISPATCH,
            max_chains_per_batch: None,
            force_global: false,
            small_strain_kernels: ctx.skips_untaken_branches(),
            grains_per_thread: None,
            halo: HaloExchange::Auto,
            timings: GpuTimings::default(),
            batches: Vec::new(),
            watch: Watch::default(),
        }
    }

    /// The forces the kernels take when `asked` is asked for: [`Forces::Auto`] resolved
    /// by [`GpuRun::small_strain_kernels`], a named one as named.
    pub fn forces_taken(&self, asked: Forces) -> Forces {
        resolve_forces(self.small_strain_kernels, asked)
    }

    /// The most steps one dispatch of `plan` runs: no more than the run has, so the
    /// samples buffer is sized by the run, not by a large `max_steps_per_dispatch`.
    fn steps_per_dispatch(&self, plan: &RunPlan) -> u64 {
        self.max_steps_per_dispatch.clamp(1, plan.end_step().max(1))
    }

    /// The samples a probe of `plan` can record in one dispatch: the slots of the samples
    /// buffer, a chain's probe at a time.
    fn sample_capacity(&self, plan: &RunPlan) -> usize {
        (self.steps_per_dispatch(plan) / plan.steps_per_sample() + 1) as usize
    }

    /// Runs every chain; records come back in ensemble order.
    pub fn run(&mut self, chains: &[Chain], plan: &RunPlan) -> Result<Vec<ChainRecord>> {
        for chain in chains {
            gpu_supports(self.ctx, chain, plan)?;
        }
        // Fault injection for tests of the recovery paths: GCHAIN_INJECT_GPU_FAULTS=N fails
        // the first N runs of this process as a lost device would.
        if let Ok(n) = std::env::var("GCHAIN_INJECT_GPU_FAULTS") {
            use std::sync::atomic::{AtomicUsize, Ordering};
            static INJECTED: AtomicUsize = AtomicUsize::new(0);
            if INJECTED.fetch_add(1, Ordering::SeqCst) < n.parse().unwrap_or(0) {
                return Err(Error::Gpu("injected fault (GCHAIN_INJECT_GPU_FAULTS)".into()));
            }
        }
        let start = Instant::now();
        let records = crate::with_real!(plan.integration.precision, T => self.run_in::<T>(chains, plan));
        self.timings.wall_s += start.elapsed().as_secs_f64();
        records
    }

    fn run_in<T: Real>(&mut self, chains: &[Chain], plan: &RunPlan) -> Result<Vec<ChainRecord>> {
        let (order, keys) = self.kernel_keys::<T>(chains, plan);
        let mut records: Vec<Option<ChainRecord>> = vec![None; chains.len()];
        let mut at = 0;
        while at < order.len() {
            // One group per kernel; chains are sorted by length, so the group's last chain
            // is its longest and sets what each chain may need.
            let key = keys[order[at]];
            let group_end = (at..order.len()).find(|&i| keys[order[i]] != key).unwrap_or(order.len());
            let fit = self.chains_per_batch::<T>(key, chains[order[group_end - 1]].grains(), plan)?;
            // Batches of equal size: a last batch of a few chains would take as long on the
            // device as a full one.
            let group = group_end - at;
            let per_batch = group.div_ceil(group.div_ceil(fit));
            for batch in order[at..group_end].chunks(per_batch) {
                let batch_chains: Vec<&Chain> = batch.iter().map(|&i| &chains[i]).collect();
                let out = self.run_batch::<T>(key, &batch_chains, batch, plan)?;
                self.batches.push((key, batch.len()));
                for (i, r) in batch.iter().zip(out) {
                    records[*i] = Some(r);
                }
                self.timings.batches += 1;
            }
            at = group_end;
        }
        Ok(records.into_iter().map(|r| r.expect("every chain ran in a batch")).collect())
    }

    /// The order the chains run in, those of one kernel together and each kernel's by
    /// length, and each chain's kernel (by its index in `chains`).
    fn kernel_keys<T: Real>(&self, chains: &[Chain], plan: &RunPlan) -> (Vec<usize>, Vec<KernelKey>) {
        let limits = self.ctx.device.limits();
        let threads_range = threads_per_chain(self.ctx);
        let max_threads = threads_range.1;
        // The general path (velocity- and time-dependent forces) and its damping law.
        let damping_of = |c: &Chain| c.spec.is_dissipative_or_driven().then_some(c.spec.damping.law);
        let drive_of = |c: &Chain| c.spec.drive.as_ref().map(|d| (d.end, d.kind));
        // Small-strain forces where asked for, or left to the engine on adapters where
        // they pay, for the chains the CPU twin takes them for (`Chain::constants_for`);
        // decided once per chain (it reads every static overlap).
        let polynomial = self.forces_taken(plan.integration.forces) == Forces::SmallStrain;
        let small_strain =
            |c: &Chain| polynomial && c.takes_small_strain() && SmallStrain::<T>::for_law(c.law).is_some();
        let (force_global, asked, ctx) = (self.force_global, self.grains_per_thread, self.ctx);
        let target = asked.unwrap_or_else(|| default_grains_per_thread(ctx));
        let tallies = plan.sums_dissipated_work();
        let subgroup = match self.halo {
            HaloExchange::Auto => self.ctx.subgroup_size(),
            HaloExchange::Workgroup => None,
            HaloExchange::Subgroups(lanes) => self.ctx.has_subgroups().then_some(lanes.max(1)),
        };
        // The threads and grains per thread of a chain whose halo exchange keeps an edge
        // for every `threads_per_slot` threads. The general path's edges carry velocities
        // too, so fewer of its threads fit the workgroup memory of the per-thread exchange.
        let memory = limits.max_compute_workgroup_storage_size;
        let layout = |c: &Chain, threads_per_slot: u32| {
            let edges = edge_values(damping_of(c));
            layout_for(
                c.grains(),
                halo_fitting(threads_range, memory, T::PRECISION, edges, threads_per_slot),
                target,
            )
        };
        let key_of = |c: &Chain| {
            // The subgroup halo where its layout is a whole number of subgroups, else the
            // layout the per-thread exchange fits.
            let ((threads, g), halo_lanes) = match subgroup.map(|lanes| (lanes, layout(c, lanes))) {
                Some((lanes, (threads, g))) if threads.is_multiple_of(lanes) => ((threads, g), Some(lanes)),
                _ => (layout(c, 1), None),
            };
            let resident = g <= MAX_RESIDENT_GRAINS_PER_THREAD && !force_global;
            KernelKey {
                method: plan.integration.method,
                precision: T::PRECISION,
                grains_per_thread: if resident { g } else { 1 },
                workgroup_size: if resident { threads } else { max_threads.min(256) },
                twice_p: twice_p(c.law),
                resident,
                subgroup_halo: halo_lanes.filter(|_| resident),
                damping: damping_of(c),
                drive: drive_of(c),
                dissipated_work: damping_of(c).is_some() && tallies,
                small_strain: small_strain(c),
            }
        };
        let keys: Vec<KernelKey> = chains.iter().map(key_of).collect();
        let mut order: Vec<usize> = (0..chains.len()).collect();
        order.sort_by_key(|&i| {
            let k = &keys[i];
            let drive = k.drive.map(|(end, kind)| (end as u8, kind as u8));
            (k.twice_p, k.damping.map(|l| l as u8), drive, k.small_strain, chains[i].grains())
        });
        (order, keys)
    }

    /// How many chains of kernel `key`, the longest of `longest` grains, one batch holds:
    /// as many as the device's largest binding and dispatch allow (and
    /// [`GpuRun::max_chains_per_batch`]); an error where not even one fits.
    fn chains_per_batch<T: Real>(&self, key: KernelKey, longest: usize, plan: &RunPlan) -> Result<usize> {
        let limits = self.ctx.device.limits();
        let size = std::mem::size_of::<T>() as u64;
        let max_binding = limits.max_storage_buffer_binding_size.min(limits.max_buffer_size);
        let probes = plan.observation.probes.len().max(1) as u64;
        let sample_capacity = self.sample_capacity(plan) as u64;
        // The largest per-chain bindings: the constants, the state, the global kernels'
        // scratch, and the samples.
        let rows = key.scratch_rows().max(key.const_rows()).max(key.state_rows()) as u64;
        let need = (rows * key.padded(longest) as u64 * size).max(probes * sample_capacity * 2 * size);
        let mut fit = (max_binding / need).min(limits.max_compute_workgroups_per_dimension as u64) as usize;
        if let Some(cap) = self.max_chains_per_batch {
            fit = fit.min(cap);
        }
        if fit == 0 {
            return Err(Error::Gpu(format!(
                "a chain of {longest} grains needs {need} bytes per buffer, more than the device's largest \
                 binding ({max_binding} bytes); use --backend cpu"
            )));
        }
        Ok(fit)
    }

    /// Reads back the finished dispatch `done` of `batch` into the records.
    fn collect<T: Real>(
        &mut self,
        batch: &Batch<'_>,
        done: &InFlight,
        records: &mut [ChainRecord],
        failed_at: &mut [bool],
    ) -> Result<()> {
        let (slot, layout) = (&batch.buffers.slots[done.slot], &batch.layout);
        let first_sample = done.step / layout.stride + 1;
        let last_sample = (done.step + done.steps) / layout.stride;
        let sampled = last_sample >= first_sample;
        let mut buffers = vec![&slot.status];
        if sampled {
            buffers.push(&slot.samples);
        }
        if let Some(timer) = &slot.timer {
            buffers.push(&timer.read);
        }
        self.ctx.map_all(&buffers, done.submission.clone())?;
        let mut status: Vec<u32> = GpuContext::take(&slot.status)?;
        if status.pop() != Some(NO_FAILURE) {
            let key = batch.kernel.key;
            return Err(Error::Gpu(format!(
                "the {} kernel of layout {} ran in subgroups other than the full ones of {} lanes \
                 that its halo exchange assumes; its results are discarded",
                key.entry_point(),
                key.layout_name(),
                key.subgroup_halo.unwrap_or(0)
            )));
        }
        let samples: Vec<T> = if sampled { GpuContext::take(&slot.samples)? } else { Vec::new() };
        if let Some(timer) = &slot.timer {
            self.timings.device_s += timer.seconds(self.ctx)?;
        }
        for (c, record) in records.iter_mut().enumerate() {
            if failed_at[c] {
                continue;
            }
            for s in first_sample..=last_sample {
                if !sampled {
                    break;
                }
                let at_sample = (s - first_sample) as usize;
                let values: Vec<(f64, f64)> = (0..layout.probes)
                    .map(|q| {
                        let at = ((c * layout.slots + q) * layout.capacity + at_sample) * 2;
                        (samples[at].f64(), samples[at + 1].f64())
                    })
                    .collect();
                if values.iter().any(|(v, p)| !(v.is_finite() && p.is_finite())) {
                    break;
                }
                record.times.push((s * layout.stride) as f64 * layout.dt);
                for (q, (v, p)) in values.into_iter().enumerate() {
                    record.probe_v[q].push(v);
                    record.probe_psi[q].push(p);
                }
            }
            if status[c] != NO_FAILURE {
                failed_at[c] = true;
                record.failure = Some(Failure::blow_up(
                    (done.step + done.steps) as f64 * layout.dt,
                    status[c] as usize + 1,
                    " (detected at the end of a GPU dispatch)",
                ));
            }
        }
        Ok(())
    }

    fn run_batch<T: Real>(
        &mut self,
        key: KernelKey,
        chains: &[&Chain],
        indices: &[usize],
        plan: &RunPlan,
    ) -> Result<Vec<ChainRecord>> {
        let batch = self.prepare_batch::<T>(key, chains, plan)?;
        let probes = &plan.observation.probes;
        let mut records: Vec<ChainRecord> = indices.iter().map(|&i| ChainRecord::new(i, probes)).collect();
        let mut failed_at = vec![false; chains.len()];
        let mut step: u64 = 0;
        // Samples are recorded by the kernel: the host stops only where it must read state.
        let mut events = plan.events().peekable();
        let stops = std::iter::from_fn(|| loop {
            let e = events.next()?;
            if events.peek().is_none() || e.step == 0 || e.energy || e.snapshot.is_some() {
                return Some(e);
            }
        });
        for event in stops {
            self.advance_batch::<T>(&batch, plan, (step, event.step), &mut records, &mut failed_at)?;
            step = step.max(event.step);
            if event.sample && event.step == 0 {
                record_initial_samples(chains, probes, &mut records);
            }
            if event.snapshot.is_some() || (event.energy && plan.observation.energy_dt.is_some()) {
                self.read_state::<T>(
                    &batch.buffers,
                    chains,
                    (batch.padded as usize, key.state_rows() as usize),
                    &event,
                    &mut records,
                    &failed_at,
                )?;
            }
        }
        count_work(&mut records, plan, step);
        Ok(records)
    }

    /// The batch of `chains` on kernel `key`: compiled, packed and uploaded.
    fn prepare_batch<'c, T: Real>(
        &mut self,
        key: KernelKey,
        chains: &[&'c Chain],
        plan: &RunPlan,
    ) -> Result<Batch<'c>> {
        let kernel = self.ctx.kernel(key)?;
        let np = key.padded(chains.iter().map(|c| c.grains()).max().unwrap_or(1)) as usize;
        let probes = &plan.observation.probes;
        let sample_capacity = self.sample_capacity(plan);
        let (signals, drive_rows) = distinct_signals(chains);
        let packed = pack::<T>(chains, probes, np, &key, &drive_rows);
        // Without a drive the kernels still bind the table, but never read it.
        let table_len = match key.drive {
            None => 2,
            Some(_) => {
                signals.len()
                    * self.steps_per_dispatch(plan) as usize
                    * key.evaluations_per_step() as usize
                    * 2
            }
        };
        let buffers = self.upload(&kernel, &packed, plan.integration.dt, sample_capacity, table_len);
        let layout = SampleLayout {
            stride: plan.steps_per_sample(),
            dt: plan.integration.dt,
            slots: packed.probe_slots,
            capacity: sample_capacity,
            probes: probes.len(),
        };
        Ok(Batch {
            kernel,
            buffers,
            layout,
            signals,
            padded: packed.padded as u32,
            u32_stride: packed.u32_stride as u32,
        })
    }

    /// Dispatches `batch` from step `from` to step `to`, each dispatch's samples and
    /// status read back while the next one runs, the last read before it returns.
    fn advance_batch<T: Real>(
        &mut self,
        batch: &Batch<'_>,
        plan: &RunPlan,
        (from, to): (u64, u64),
        records: &mut [ChainRecord],
        failed_at: &mut [bool],
    ) -> Result<()> {
        let (layout, key) = (&batch.layout, batch.kernel.key);
        let end = plan.end_step() as f64;
        let mut in_flight: Option<InFlight> = None;
        let mut step = from;
        while step < to {
            if self.watch.stopped() {
                return Err(Error::Interrupted);
            }
            let steps = (to - step).min(self.steps_per_dispatch(plan));
            let params = DispatchParams {
                steps: steps as u32,
                first_step: step as u32,
                sample_stride: layout.stride as u32,
                first_sample: (step / layout.stride + 1) as u32,
                sample_capacity: layout.capacity as u32,
                probes: layout.probes as u32,
                padded: batch.padded,
                chain_u32_stride: batch.u32_stride,
            };
            let table = drive_table::<T>(&batch.signals, &key, step, steps, plan.integration.dt);
            let this =
                self.dispatch(&batch.kernel, &batch.buffers, params, step, bytemuck::cast_slice(&table));
            if let Some(done) = in_flight.replace(this) {
                self.collect::<T>(batch, &done, records, failed_at)?;
            }
            self.watch.advanced(batch.buffers.chains, step as f64 / end, (step + steps) as f64 / end);
            step += steps;
        }
        if let Some(done) = in_flight.take() {
            self.collect::<T>(batch, &done, records, failed_at)?;
        }
        Ok(())
    }

    /// Creates the batch's buffers from `packed` and one readback slot per ring entry.
    fn upload<T: Real>(
        &self,
        kernel: &Kernel,
        packed: &Packed<T>,
        dt: f64,
        sample_capacity: usize,
        drive_table_len: usize,
    ) -> Buffers {
        let ctx = self.ctx;
        let device = &ctx.device;
        let key = kernel.key;
        let size = std::mem::size_of::<T>() as u64;
        let nc = packed.chain_u32.len() / packed.u32_stride;
        let coeffs = [T::of(dt), T::of(0.5 * dt), T::of(dt / 6.0)];
        let none = wgpu::BufferUsages::empty();
        let coeffs_buf = ctx.storage("coeffs", bytemuck::cast_slice(&coeffs), none);
        let chain_u32_buf = ctx.storage("chain_u32", bytemuck::cast_slice(&packed.chain_u32), none);
        let eta_buf = ctx.storage("contact_eta", bytemuck::cast_slice(&packed.contact_eta), none);
        let const_buf = ctx.storage("grain_const", bytemuck::cast_slice(&packed.grain_const), none);
        let state_buf =
            ctx.storage("state", bytemuck::cast_slice(&packed.state), wgpu::BufferUsages::COPY_SRC);
        let samples_bytes = (nc * packed.probe_slots * sample_capacity * 2) as u64 * size;
        let samples_buf = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("samples"),
            size: samples_bytes,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        // The chains' words, then the batch's layout word.
        let status_init = vec![NO_FAILURE; nc + 1];
        let status_buf =
            ctx.storage("status", bytemuck::cast_slice(&status_init), wgpu::BufferUsages::COPY_SRC);
        let state_bytes = packed.state.len() as u64 * size;
        let state_read = ctx.readback("state readback", state_bytes);
        let scratch_buf = key.uses_scratch().then(|| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("scratch"),
                size: (nc * key.scratch_rows() as usize * packed.padded) as u64 * size,
                usage: wgpu::BufferUsages::STORAGE,
                mapped_at_creation: false,
            })
        });
        // In the order of BINDINGS, the slot's own uniform and drive signal left out.
        let shared = [
            None,
            Some(&coeffs_buf),
            Some(&chain_u32_buf),
            Some(&eta_buf),
            Some(&const_buf),
            Some(&state_buf),
            Some(&samples_buf),
            Some(&status_buf),
            scratch_buf.as_ref(),
            None,
        ];
        let status_bytes = std::mem::size_of_val(status_init.as_slice()) as u64;
        let readbacks = (samples_bytes, status_bytes);
        let drive_bytes = drive_table_len as u64 * size;
        let slots = (0..RING).map(|_| slot(ctx, kernel, shared, readbacks, drive_bytes)).collect();
        Buffers {
            state: state_buf,
            samples: samples_buf,
            samples_bytes,
            status: status_buf,
            status_bytes,
            state_read,
            state_bytes,
            chains: nc,
            slots,
        }
    }

    /// Submits one dispatch of `params` in the next ring slot, with the copies of its
    /// samples and status for the host.
    fn dispatch(
        &mut self,
        kernel: &Kernel,
        b: &Buffers,
        params: DispatchParams,
        step: u64,
        drive_table: &[u8],
    ) -> InFlight {
        let ctx = self.ctx;
        let slot_index = self.timings.dispatches as usize % RING;
        let slot = &b.slots[slot_index];
        ctx.queue.write_buffer(&slot.uniform, 0, bytemuck::bytes_of(&params));
        if !drive_table.is_empty() {
            ctx.queue.write_buffer(&slot.drive_signal, 0, drive_table);
        }
        let mut encoder = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some(kernel.key.entry_point()),
                timestamp_writes: slot.timer.as_ref().map(KernelTimer::pass_writes),
            });
            pass.set_pipeline(&kernel.pipeline);
            pass.set_bind_group(0, &slot.bind_group, &[]);
            pass.dispatch_workgroups(b.chains as u32, 1, 1);
        }
        let steps = u64::from(params.steps);
        if (step + steps) / u64::from(params.sample_stride) >= u64::from(params.first_sample) {
            encoder.copy_buffer_to_buffer(&b.samples, 0, &slot.samples, 0, b.samples_bytes);
        }
        encoder.copy_buffer_to_buffer(&b.status, 0, &slot.status, 0, b.status_bytes);
        if let Some(timer) = &slot.timer {
            timer.resolve(&mut encoder);
        }
        let submission = ctx.queue.submit([encoder.finish()]);
        self.timings.dispatches += 1;
        InFlight { slot: slot_index, submission, step, steps }
    }

    /// Reads the whole state back for a snapshot or an energy at `event`.
    fn read_state<T: Real>(
        &self,
        b: &Buffers,
        chains: &[&Chain],
        (np, rows): (usize, usize),
        event: &Event,
        records: &mut [ChainRecord],
        failed_at: &[bool],
    ) -> Result<()> {
        let ctx = self.ctx;
        let mut encoder = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
        encoder.copy_buffer_to_buffer(&b.state, 0, &b.state_read, 0, b.state_bytes);
        let submission = ctx.queue.submit([encoder.finish()]);
        ctx.map_all(&[&b.state_read], submission)?;
        let state: Vec<T> = GpuContext::take(&b.state_read)?;
        for (c, record) in records.iter_mut().enumerate() {
            if failed_at[c] {
                continue;
            }
            let n = chains[c].grains();
            let psi = &state[(c * rows) * np..][..n];
            let v = &state[(c * rows + 1) * np..][..n];
            if event.energy {
                record.energy_times.push(event.time);
                record.energy.push(recorded_energy(chains[c], psi, v, event.time));
                // Each thread's share at its slot, summed here (no rows without damping).
                let row = |r: usize| if rows > r { &state[(c * rows + r) * np..][..n] } else { &[][..] };
                record.dissipated.push(row(3).iter().map(|x| x.f64()).sum());
                // The drive's work, kept by the thread of the driven grain.
                record.work.push(row(5).iter().map(|x| x.f64()).sum());
            }
            if event.snapshot.is_some() {
                record.snapshots.push((event.time, v.iter().map(|x| x.f64()).collect()));
            }
        }
        Ok(())
    }
}

/// A batch's chains laid out for the kernels.
struct Packed<T> {
    /// Per chain: grains, last contact, then the probes' grain indices.
    chain_u32: Vec<u32>,
    u32_stride: usize,
    probe_slots: usize,
    /// Grains per chain in the buffers.
    padded: usize,
    /// `[chain][grain]`: eta_k of the contact below the grain.
    contact_eta: Vec<T>,
    /// `[chain][row][grain]`: 1/m, delta, sqrt(delta), static force.
    grain_const: Vec<T>,
    /// `[chain][row][grain]`: psi, v, a at t = 0.
    state: Vec<T>,
}

/// Packs `chains` padded to `np` grains each, on all cores: for thousands of long chains
/// this would otherwise take as long as the kernels.
fn pack<T: Real>(
    chains: &[&Chain],
    probes: &[usize],
    np: usize,
    key: &KernelKey,
    drive_rows: &[u32],
) -> Packed<T> {
    use rayon::prelude::*;
    let nc = chains.len();
    let probe_slots = probes.len().max(1);
    let u32_stride = 3 + probe_slots;
    let mut chain_u32 = vec![0u32; nc * u32_stride];
    let mut contact_eta = vec![T::zero(); nc * np];
    let (const_rows, state_rows) = (key.const_rows() as usize, key.state_rows() as usize);
    let mut grain_const = vec![T::zero(); nc * const_rows * np];
    let mut state = vec![T::zero(); nc * state_rows * np];
    chains
        .par_iter()
        .zip(chain_u32.par_chunks_mut(u32_stride))
        .zip(contact_eta.par_chunks_mut(np))
        .zip(grain_const.par_chunks_mut(const_rows * np))
        .zip(state.par_chunks_mut(state_rows * np))
        .zip(drive_rows.par_iter())
        .for_each(|(((((chain, info), eta), constants), state), &drive_row)| {
            let n = chain.grains();
            let k = chain.constants::<T>();
            info[0] = n as u32;
            info[1] = if k.wall { n as u32 - 1 } else { n as u32 - 2 };
            info[2] = drive_row;
            for q in 0..probe_slots {
                info[3 + q] = probes.get(q).map(|&g| g as u32 - 1).unwrap_or(u32::MAX);
            }
            eta[..n].copy_from_slice(&k.eta);
            let rows = [&k.inv_mass, &k.delta, &k.sqrt_delta, &k.static_force];
            for (r, row) in rows.iter().enumerate() {
                constants[r * np..][..n].copy_from_slice(row);
            }
            if key.small_strain {
                constants[4 * np..][..n].copy_from_slice(&k.inv_delta);
            }
            if let (Some(general), true) = (&k.general, const_rows > 4) {
                constants[4 * np..][..2].copy_from_slice(&[general.damp_scale, general.drag]);
                if let (Some(top), true) = (&general.top, const_rows > 5) {
                    let row = [top.eta, top.delta, top.sqrt_delta, top.static_force];
                    constants[5 * np..][..4].copy_from_slice(&row);
                }
            }
            let (psi, v) = chain.initial_state::<T>();
            let mut scratch = crate::model::ForceScratch::default();
            let mut acc = vec![T::zero(); n];
            let power = k.dynamics(&psi, &v, 0.0, &mut scratch, &mut acc);
            state[..n].copy_from_slice(&psi);
            state[np..][..n].copy_from_slice(&v);
            state[2 * np..][..n].copy_from_slice(&acc);
            if state_rows > 3 {
                // The power taken at t = 0, which the trapezoidal work starts from, summed
                // per thread in the order the thread meets its grains.
                for (j, &p) in scratch.power[..n].iter().enumerate() {
                    state[4 * np + key.thread_slot(j)] += p;
                }
            }
            if let (Some((end, _)), true) = (key.drive, state_rows > 5) {
                // The drive's power at t = 0, kept by the driven grain's thread.
                state[6 * np + key.thread_slot(end.grain(n))] = T::of(power.drive);
            }
        });
    Packed { chain_u32, u32_stride, probe_slots, padded: np, contact_eta, grain_const, state }
}

/// The distinct drive signals of a batch, and each chain's row among them (0 without a
/// drive): an ensemble's chains usually share one.
fn distinct_signals<'c>(chains: &[&'c Chain]) -> (Vec<&'c Signal>, Vec<u32>) {
    let mut signals: Vec<&Signal> = Vec::new();
    let rows = chains
        .iter()
        .map(|c| match &c.spec.drive {
            None => 0,
            Some(d) => match signals.iter().position(|&s| *s == d.signal) {
                Some(row) => row as u32,
                None => {
                    signals.push(&d.signal);
                    (signals.len() - 1) as u32
                }
            },
        })
        .collect();
    (signals, rows)
}

/// `drive_signal` for the dispatch of steps `first_step + 1 ..= first_step + steps`:
/// each signal's value and rate at each force evaluation, at the times the CPU twins
/// evaluate them (Verlet at the step's end; RK4 at t, t + dt/2, t + dt from its start),
/// computed from the step in the integration precision as they are. Empty without a drive.
fn drive_table<T: Real>(
    signals: &[&Signal],
    key: &KernelKey,
    first_step: u64,
    steps: u64,
    dt: f64,
) -> Vec<T> {
    if key.drive.is_none() {
        return Vec::new();
    }
    let (h, h2) = (T::of(dt).f64(), T::of(0.5 * dt).f64());
    let offsets: &[f64] = match key.method {
        Method::Rk4 => &[0.0, h2, h],
        _ => &[0.0],
    };
    debug_assert_eq!(offsets.len(), key.evaluations_per_step() as usize, "the kernels index the table so");
    let start = if key.method == Method::Rk4 { first_step } else { first_step + 1 };
    let mut table = Vec::with_capacity(signals.len() * steps as usize * offsets.len() * 2);
    for signal in signals {
        for s in 0..steps {
            let t = (start + s) as f64 * h;
            for &offset in offsets {
                let (x, rate) = signal.at(t + offset);
                table.push(T::of(x));
                table.push(T::of(rate));
            }
        }
    }
    table
}

/// One batch on the device ([`GpuRun::prepare_batch`]): its kernel, its buffers, and what
/// its dispatches are told.
struct Batch<'c> {
    kernel: Arc<Kernel>,
    buffers: Buffers,
    layout: SampleLayout,
    /// The drives' distinct signals, a row of the drive table each.
    signals: Vec<&'c Signal>,
    padded: u32,
    u32_stride: u32,
}

/// The device buffers of one batch that the host touches after upload.
struct Buffers {
    state: wgpu::Buffer,
    samples: wgpu::Buffer,
    samples_bytes: u64,
    status: wgpu::Buffer,
    /// The chains' status words and the batch's layout word.
    status_bytes: u64,
    state_read: wgpu::Buffer,
    state_bytes: u64,
    chains: usize,
    slots: Vec<Slot>,
}

/// The samples at t = 0, from the initial state on the host.
fn record_initial_samples(chains: &[&Chain], probes: &[usize], records: &mut [ChainRecord]) {
    for (chain, record) in chains.iter().zip(records) {
        let (psi, v) = chain.initial_state::<f64>();
        record.times.push(0.0);
        for (q, &g) in probes.iter().enumerate() {
            record.probe_v[q].push(v[g - 1]);
            record.probe_psi[q].push(psi[g - 1]);
        }
    }
}

/// Steps and force evaluations of each chain, which ran `steps` steps or up to its failure.
fn count_work(records: &mut [ChainRecord], plan: &RunPlan, steps: u64) {
    let i = &plan.integration;
    for record in records {
        let done = match &record.failure {
            Some(f) => (f.time / i.dt).round() as u64,
            None => steps,
        };
        record.stats.steps = done;
        let per_step = if i.method == Method::Rk4 { 4 } else { 1 };
        record.stats.force_evaluations = per_step * done + u64::from(i.method == Method::Verlet);
    }
}
