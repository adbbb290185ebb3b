//! Where an ensemble runs: the native CPU integrators or the GPU engine, chosen once
//! ([`Backend::choose`]) and then used by `run`, `verify` and the experiments alike.
//! The choice is explained in [`Chosen::notes`], never printed: the caller decides
//! whether to show it.

use std::sync::atomic::Ordering;

use serde::Serialize;

use crate::error::{Error, Result};
use crate::gpu::{gpu_supports, AdapterChoice, GpuContext, GpuRun};
use crate::model::Chain;
use crate::progress::Watch;
use crate::real::Precision;
use crate::simulate::{cpu, ChainRecord, Integration, RunPlan};

/// Which engine ran the chains, as recorded in run.json.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BackendInfo {
    /// "cpu" (native integrators) or "gpu".
    pub backend: String,
    /// Adapter name and type for the GPU; the CPU description otherwise.
    pub device: String,
    /// The contact forces the backend takes for the plan's forces ("auto" resolved on
    /// this hardware): "small-strain" or "exact". Chains the polynomial does not serve
    /// (damped, driven, another law, an unloaded contact) keep the exact forms either way.
    /// A merged run keeps the plan's own forces, which its shards resolved each on theirs.
    pub forces: String,
}

impl BackendInfo {
    /// "cpu: native CPU integrators, 2 threads, exact forces", for a run's summary line.
    pub fn describe(&self) -> String {
        format!("{}: {}, {} forces", self.backend, self.device, self.forces)
    }
}

/// A backend opened for a plan, and what the user should know about the choice (why
/// `auto` fell back to the CPU, or that f64 was lowered to f32).
pub struct Chosen {
    pub backend: Backend,
    pub notes: Vec<String>,
}

/// What the user asked for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BackendChoice {
    /// A hardware GPU when one can run the plan, else the native CPU integrators.
    Auto,
    Cpu,
    /// Any wgpu adapter, software ones included.
    Gpu,
}

/// A chosen backend.
pub enum Backend {
    Cpu,
    /// The GPU, and whether it has failed for good (the rest then runs on the CPU).
    Gpu(Box<GpuContext>, std::sync::atomic::AtomicBool),
}

impl Backend {
    /// Opens the backend for `choice`; the CPU choice opens no GPU adapter at all, and
    /// neither does `auto` for a plan only the CPU can run (Bulirsch-Stoer). With
    /// `f32_fallback`, a plan in f64 is lowered to f32 where the adapter lacks f64.
    pub fn choose(
        choice: BackendChoice,
        adapter: Option<&str>,
        f32_fallback: bool,
        chains: &[Chain],
        plan: &mut RunPlan,
    ) -> Result<Chosen> {
        let mut notes = Vec::new();
        let mut check = |ctx: &GpuContext, plan: &mut RunPlan| -> Result<()> {
            if plan.integration.precision == Precision::F64 && !ctx.supports_f64() && f32_fallback {
                notes.push(format!(
                    "warning: {} has no f64 shaders; running in f32 (--f32-fallback)",
                    ctx.info.name
                ));
                plan.integration.precision = Precision::F32;
            }
            chains.iter().try_for_each(|c| gpu_supports(ctx, c, plan))
        };
        let gpu = |ctx: GpuContext| Backend::Gpu(Box::new(ctx), Default::default());
        let backend = match choice {
            BackendChoice::Cpu => Backend::Cpu,
            BackendChoice::Gpu => {
                let ctx = GpuContext::open(AdapterChoice::Any, adapter)?;
                check(&ctx, plan)?;
                gpu(ctx)
            }
            BackendChoice::Auto if plan.integration.method == crate::integrate::Method::Bs => Backend::Cpu,
            BackendChoice::Auto => match GpuContext::open(AdapterChoice::Hardware, adapter) {
                Ok(ctx) => match check(&ctx, plan) {
                    Ok(()) => gpu(ctx),
                    Err(why) => {
                        notes.push(format!(
                            "{} cannot run this plan ({why}); using the native CPU integrators",
                            ctx.info.name
                        ));
                        Backend::Cpu
                    }
                },
                Err(_) => {
                    notes.push(
                        "no hardware GPU adapter; using the native CPU integrators (faster here than a software \
                         Vulkan adapter; --backend gpu forces one)"
                            .into(),
                    );
                    Backend::Cpu
                }
            },
        };
        Ok(Chosen { backend, notes })
    }

    /// What run.json records of this backend running `integration`.
    pub fn info(&self, integration: &Integration) -> BackendInfo {
        let Integration { method, precision, forces, .. } = *integration;
        match self {
            Backend::Cpu => BackendInfo {
                backend: "cpu".into(),
                device: format!("native CPU integrators, {} threads", rayon::current_num_threads()),
                forces: cpu::forces_taken(method, precision, forces).name().into(),
            },
            Backend::Gpu(ctx, _) => BackendInfo {
                backend: "gpu".into(),
                device: ctx.describe(),
                forces: crate::gpu::engine::forces_taken(ctx, forces).name().into(),
            },
        }
    }

    /// Runs `chains` under `plan`; records in ensemble order. Once the watch's stop flag is
    /// set the run ends within a recording interval (CPU) or a dispatch (GPU) with
    /// [`Error::Interrupted`]; meanwhile it counts how far the chains have come in the
    /// watch (once: what an attempt that met a GPU fault counted is taken back before
    /// its chains run again).
    pub fn run(&self, chains: &[Chain], plan: &RunPlan, watch: Watch<'_>) -> Result<Vec<ChainRecord>> {
        match self {
            Backend::Cpu => cpu::run_ensemble_until(chains, plan, watch),
            Backend::Gpu(_, failed) if failed.load(Ordering::SeqCst) => {
                cpu::run_ensemble_until(chains, plan, watch)
            }
            Backend::Gpu(ctx, failed) => {
                // A GPU fault (out of memory, a lost device) is retried once with batches
                // half as large, then the chains run on the CPU; nothing finished is lost,
                // since results are only handed on once a whole ensemble has run.
                let mut cap: Option<usize> = None;
                let mark = watch.mark();
                for attempt in 0..2 {
                    let mut run = GpuRun::new(ctx);
                    run.max_chains_per_batch = cap;
                    run.watch = watch;
                    match run.run(chains, plan) {
                        Ok(records) => {
                            log::info!(
                                "GPU: {} batch(es), {} dispatches, kernel time {:.3} s",
                                run.timings.batches,
                                run.timings.dispatches,
                                run.timings.device_s
                            );
                            return Ok(records);
                        }
                        Err(e @ Error::Gpu(_)) => {
                            watch.rewind(mark);
                            let smaller = (chains.len() / 2).max(1);
                            if attempt == 0 {
                                log::warn!("{e}; retrying with at most {smaller} chains per batch");
                                cap = Some(smaller);
                            } else {
                                log::warn!(
                                    "{e}; running these and all further chains on the native CPU integrators"
                                );
                                failed.store(true, Ordering::SeqCst);
                            }
                        }
                        Err(e) => return Err(e),
                    }
                }
                cpu::run_ensemble_until(chains, plan, watch)
            }
        }
    }
}
