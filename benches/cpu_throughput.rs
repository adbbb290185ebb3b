//! CPU throughput in grain-steps per second: one 1000-grain chain on one core, and an
//! ensemble of independent chains across all cores (rayon). Criterion reports the
//! throughput as "elements" per second, each element one grain advanced one step.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use rayon::prelude::*;

use gchain::integrate::{FixedStep, Rk4, State, Verlet};
use gchain::model::{Chain, ChainConstants, ChainSpec, Damping, DampingLaw};
use gchain::Real;

const STEPS: u64 = 1000;

fn setup<T: Real>(spec: &ChainSpec) -> (ChainConstants<T>, State<T>) {
    let chain = Chain::new(spec).unwrap();
    let (psi, v) = chain.initial_state::<T>();
    (chain.constants::<T>(), State::new(psi, v))
}

/// A chain mid-flight (pulse inside), so every branch of the force law is exercised.
fn warmed<T: Real>(spec: &ChainSpec) -> (ChainConstants<T>, State<T>) {
    let (c, mut s) = setup::<T>(spec);
    Verlet::new(&c, &s, 1e-3).advance(&c, &mut s, 5000);
    (c, s)
}

/// The general path's price: the paper's chain with hertz damping and drag on every
/// grain, beside the uniform chain it costs more than (issue 13 asks for at most 1.3x).
fn damped() -> ChainSpec {
    let damping = Damping { coefficient: 1e-4, law: DampingLaw::Hertz, drag: 1e-3 };
    ChainSpec { impulse: 1.0, damping, ..ChainSpec::default() }
}

fn single_chain(cr: &mut Criterion) {
    single_chain_of(cr, "cpu_single_chain_1000", ChainSpec { impulse: 1.0, ..ChainSpec::default() });
    single_chain_of(cr, "cpu_single_damped_chain_1000", damped());
}

fn single_chain_of(cr: &mut Criterion, name: &str, spec: ChainSpec) {
    let mut group = cr.benchmark_group(name);
    group.throughput(Throughput::Elements(STEPS * spec.grains as u64));
    macro_rules! bench {
        ($name:expr, $t:ty, $make:expr) => {
            group.bench_function($name, |b| {
                let (c, s0) = warmed::<$t>(&spec);
                let mut s = s0.clone();
                let mut integrator = $make(&c, &s);
                b.iter(|| integrator.advance(&c, &mut s, STEPS));
            });
        };
    }
    bench!("verlet_f64", f64, |c, s| Verlet::new(c, s, 1e-3));
    bench!("verlet_f32", f32, |c, s| Verlet::new(c, s, 1e-3));
    bench!("rk4_f64", f64, |c, _s| Rk4::new(c, 1e-3));
    bench!("rk4_f32", f32, |c, _s| Rk4::new(c, 1e-3));
    group.finish();
}

fn ensemble(cr: &mut Criterion) {
    let threads = rayon::current_num_threads();
    let chains = 4 * threads;
    let spec = ChainSpec { impulse: 1.0, ..ChainSpec::default() };
    let mut group = cr.benchmark_group("cpu_ensemble_1000");
    group.throughput(Throughput::Elements(STEPS * (chains * spec.grains) as u64));
    group.sample_size(10);
    group.bench_function(BenchmarkId::new("verlet_f64", format!("{chains}chains_{threads}threads")), |b| {
        let mut work: Vec<_> = (0..chains)
            .map(|_| {
                let (c, s) = warmed::<f64>(&spec);
                let v = Verlet::new(&c, &s, 1e-3);
                (c, s, v)
            })
            .collect();
        b.iter(|| work.par_iter_mut().for_each(|(c, s, v)| v.advance(c, s, STEPS)));
    });
    group.finish();
}

criterion_group!(benches, single_chain, ensemble);
criterion_main!(benches);
