//! The native CPU driver: integrates each chain of an ensemble on its own, in parallel
//! across cores (rayon), stopping at the plan's events to record.

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::integrate::bulirsch_stoer::BsFailure;
use crate::integrate::{BulirschStoer, FixedStep, Method, Rk4, State, Verlet};
use crate::model::{Chain, ChainSpec, Forces};
use crate::progress::Watch;
use crate::real::Real;
use crate::simulate::plan::{Event, RunPlan};
use crate::simulate::record::{recorded_energy, ChainRecord, Failure};

/// Validates `specs` against `plan` and resolves them into chains.
pub fn prepare(specs: &[ChainSpec], plan: &RunPlan) -> Result<Vec<Chain>> {
    plan.validate()?;
    specs
        .iter()
        .map(|spec| {
            let chain = Chain::new(spec)?;
            plan.validate_for(&chain)?;
            Ok(chain)
        })
        .collect()
}

/// Runs every chain on the CPU, in parallel; records come back in ensemble order.
pub fn run_ensemble(chains: &[Chain], plan: &RunPlan) -> Vec<ChainRecord> {
    run_ensemble_until(chains, plan, Watch::default())
        .expect("a run without a stop flag is never interrupted")
}

/// [`run_ensemble`], stopping every chain at its next recording event once the watch's
/// stop flag is set (then [`Error::Interrupted`]), and counting how far the chains have
/// come in its [`crate::progress::UnderWay`].
pub fn run_ensemble_until(chains: &[Chain], plan: &RunPlan, watch: Watch<'_>) -> Result<Vec<ChainRecord>> {
    let records: Option<Vec<ChainRecord>> = chains
        .par_iter()
        .enumerate()
        .map(|(i, chain)| crate::with_real!(plan.integration.precision, T => run_chain_in::<T>(chain, plan, i, watch)))
        .collect();
    records.ok_or(Error::Interrupted)
}

/// Records what `event` asks for of one chain's `state` at `time`.
fn record_event<T: Real>(
    record: &mut ChainRecord,
    chain: &Chain,
    state: &State<T>,
    event: &Event,
    time: f64,
    plan: &RunPlan,
) {
    if event.sample {
        record.times.push(time);
        for (i, &g) in plan.observation.probes.iter().enumerate() {
            record.probe_v[i].push(state.v[g - 1].f64());
            record.probe_psi[i].push(state.psi[g - 1].f64());
        }
    }
    if event.energy {
        record.energy_times.push(time);
        record.energy.push(recorded_energy(chain, &state.psi, &state.v, time));
        record.dissipated.push(state.dissipated);
        record.work.push(state.work);
    }
    if event.snapshot.is_some() {
        record.snapshots.push((time, state.v.iter().map(|x| x.f64()).collect()));
    }
}

/// Runs one chain in the plan's precision.
pub fn run_chain(chain: &Chain, plan: &RunPlan, index: usize) -> ChainRecord {
    crate::with_real!(plan.integration.precision, T => run_chain_in::<T>(chain, plan, index, Watch::default()))
        .expect("a run without a stop flag is never interrupted")
}

enum Stepper<T: Real> {
    Fixed(Box<dyn FixedStep<T> + Send>),
    Adaptive(Box<BulirschStoer<T>>),
}

/// The forces a CPU run with `method` in `precision` evaluates when `asked` is asked for.
/// Bulirsch-Stoer, the reference, keeps the exact forms. [`Forces::Auto`] takes the
/// polynomial only in f64 on a processor with 512-bit vectors whose divider is not
/// full-width, the one kind of CPU where it measured faster: on an AVX-512 Xeon f64 Verlet
/// gained 1.26-1.58x from it (RK4 1.09-1.13x), while f32 (whose exact loops run 16 lanes
/// in one pass) lost, and on an AVX2 Zen 3, whose square root and division nearly keep up
/// with its fused multiply-adds, f64 Verlet ran 0.97-1.05x (weak pulses) and 0.94x
/// (strong) with it (BENCHMARKS.md, "Forces chosen by the hardware"). On Zen 5, whose
/// exact f64 loops run at 512 bits ([`crate::integrate::has_full_width_512_bit_divider`]),
/// the exact forms' whole runs took 0.85x (Verlet) and 0.61x (RK4) of the polynomial's
/// time.
pub fn forces_taken(method: Method, precision: crate::real::Precision, asked: Forces) -> Forces {
    match asked {
        _ if method == Method::Bs => Forces::Exact,
        Forces::Auto
            if precision == crate::real::Precision::F64
                && crate::integrate::has_512_bit_vectors()
                && !crate::integrate::has_full_width_512_bit_divider() =>
        {
            Forces::SmallStrain
        }
        Forces::Auto => Forces::Exact,
        explicit => explicit,
    }
}

/// Runs one chain in precision `T`; `None` if the watch's stop flag was set before it
/// finished. Each stop to record counts the chain's progress in the watch.
pub fn run_chain_in<T: Real>(
    chain: &Chain,
    plan: &RunPlan,
    index: usize,
    watch: Watch<'_>,
) -> Option<ChainRecord> {
    let integration = &plan.integration;
    let constants =
        chain.constants_for::<T>(forces_taken(integration.method, T::PRECISION, integration.forces));
    let (psi, v) = chain.initial_state::<T>();
    let mut state = State::new(psi, v);
    let tallies = plan.sums_dissipated_work();
    let mut stepper = match integration.method {
        Method::Verlet => Stepper::Fixed(Box::new(
            Verlet::new(&constants, &state, integration.dt).with_dissipated_work(tallies),
        )),
        Method::Rk4 => {
            Stepper::Fixed(Box::new(Rk4::new(&constants, integration.dt).with_dissipated_work(tallies)))
        }
        Method::Bs => Stepper::Adaptive(Box::new(BulirschStoer::new(
            chain.grains(),
            plan.tolerance(chain.velocity_scale()),
            integration.dt,
        ))),
    };
    let mut record = ChainRecord::new(index, &plan.observation.probes);
    let (mut step, mut time) = (0u64, 0.0f64);
    // Counted every thousandth of the way (and at the end): an atomic shared by the
    // threads at every sample of a short chain would cost it a few percent.
    let (t_end, mut counted) = (integration.t_end, 0.0);
    for event in plan.events() {
        if watch.stopped() {
            return None;
        }
        let outcome = match &mut stepper {
            Stepper::Fixed(s) => {
                s.advance(&constants, &mut state, event.step - step);
                step = event.step;
                time = event.time;
                match state.first_non_finite() {
                    Some(grain) => Err(BsFailure::NonFinite { time, grain }),
                    None => Ok(()),
                }
            }
            Stepper::Adaptive(bs) => bs.integrate_to(&constants, &mut state, &mut time, event.time),
        };
        if let Err(failure) = outcome {
            record.failure = Some(match failure {
                BsFailure::NonFinite { time, grain } => Failure::blow_up(time, grain + 1, ""),
                BsFailure::StepUnderflow { time, step } => Failure {
                    time,
                    grain: 0,
                    what: format!(
                        "Bulirsch-Stoer step size underflow (h = {step:e}): its tolerance cannot be met; \
                         loosen --rtol or --atol (atol defaults to rtol times the largest kick or drive speed)"
                    ),
                },
            });
            break;
        }
        record_event(&mut record, chain, &state, &event, time, plan);
        if time / t_end >= counted + 1e-3 {
            watch.advanced(1, counted, time / t_end);
            counted = time / t_end;
        }
    }
    watch.advanced(1, counted, time / t_end);
    record.stats = match &stepper {
        Stepper::Fixed(s) => s.stats(),
        Stepper::Adaptive(bs) => bs.stats(),
    };
    Some(record)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::progress::UnderWay;

    #[test]
    fn a_finished_run_has_counted_each_chain_to_its_end_and_a_stopped_one_ends_at_once() {
        let specs = vec![ChainSpec { grains: 40, ..ChainSpec::default_small() }; 3];
        for method in [Method::Verlet, Method::Bs] {
            let mut plan = RunPlan::default();
            plan.integration.method = method;
            plan.integration.t_end = 0.5;
            plan.observation.probes = vec![10];
            let chains = prepare(&specs, &plan).unwrap();
            let under_way = UnderWay::default();
            let watch = Watch { stop: None, under_way: Some(&under_way) };
            run_ensemble_until(&chains, &plan, watch).unwrap();
            assert_eq!(under_way.share(chains.len()), 1.0, "{method:?}");
            let stop = std::sync::atomic::AtomicBool::new(true);
            let stopped = UnderWay::default();
            let watch = Watch { stop: Some(&stop), under_way: Some(&stopped) };
            assert!(matches!(run_ensemble_until(&chains, &plan, watch), Err(Error::Interrupted)));
            assert_eq!(stopped.share(chains.len()), 0.0, "{method:?}: stopped before its first stop");
        }
    }
}
