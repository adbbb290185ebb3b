//! The vector-dispatched CPU path (`FixedStep::advance`) matches the baseline scalar
//! step functions bit for bit, and the flush of values below `Real::TINY` keeps
//! subnormal numbers out of the state at no cost in accuracy.

mod common;

use gchain::integrate::{FixedStep, Rk4, State, Verlet};
use gchain::model::{ChainConstants, ChainSpec, Damping, DampingLaw, ForceScratch};
use gchain::Real;

/// `spec`'s constants in precision `T` (exact forces) and its state at t = 0.
fn constants_and_start<T: Real>(spec: &ChainSpec) -> (ChainConstants<T>, State<T>) {
    let chain = common::chain(spec);
    let (psi, v) = chain.initial_state::<T>();
    (chain.constants::<T>(), State::new(psi, v))
}

fn compare<T: Real>() {
    let spec = ChainSpec { grains: 777, impulse: 2.0, ..ChainSpec::default() };
    let (c, start) = constants_and_start::<T>(&spec);

    let (mut a, mut b) = (start.clone(), start.clone());
    let mut fast = Verlet::new(&c, &a, 1e-3);
    fast.advance(&c, &mut a, 3000);
    let mut slow = Verlet::new(&c, &b, 1e-3);
    for _ in 0..3000 {
        slow.verlet_step(&c, &mut b);
    }
    assert_eq!(a, b, "Verlet {}: dispatched and baseline paths differ", T::PRECISION);
    assert!(a.v.iter().any(|&x| x != T::zero()));

    let (mut a, mut b) = (start.clone(), start);
    Rk4::new(&c, 1e-3).advance(&c, &mut a, 1000);
    let mut slow = Rk4::new(&c, 1e-3);
    for _ in 0..1000 {
        slow.rk4_step(&c, &mut b);
    }
    assert_eq!(a, b, "RK4 {}: dispatched and baseline paths differ", T::PRECISION);
}

#[test]
fn vectorised_cpu_path_matches_scalar_bit_for_bit_f32() {
    compare::<f32>();
}

#[test]
fn vectorised_cpu_path_matches_scalar_bit_for_bit_f64() {
    compare::<f64>();
}

#[test]
fn plain_loop_baseline_computes_the_same_step_bit_for_bit() {
    let spec = ChainSpec {
        grains: 500,
        impulse: 1.5,
        impurities: gchain::model::Impurities { depth: 250, ..Default::default() },
        ..ChainSpec::default()
    };
    let chain = common::chain(&spec);
    let c = chain.constants::<f64>();
    let (psi, v) = chain.initial_state::<f64>();
    let (mut a, mut b) = (State::new(psi.clone(), v.clone()), State::new(psi, v));
    Verlet::new(&c, &a, 1e-3).advance(&c, &mut a, 2000);
    let mut acc = vec![0.0; chain.grains()];
    gchain::throughput::plain_verlet_steps::<f64, true>(&c, &mut b, &mut acc, 1e-3, 2000);
    assert_eq!(a, b, "the benchmark baseline integrates a different step");
}

/// The paper's chain kicked at the top (1000 grains, v_i = 1, impurities at depth 500),
/// the rest at rest: ahead of the pulse its displacements fall off through the
/// subnormal numbers.
fn top_kicked_chain() -> gchain::model::Chain {
    let impurities = gchain::model::Impurities { depth: 500, ..Default::default() };
    common::chain(&ChainSpec { grains: 1000, impulse: 1.0, impurities, ..ChainSpec::default() })
}

fn subnormals<T: Real>(s: &State<T>) -> usize {
    s.psi.iter().chain(&s.v).filter(|x| x.is_subnormal()).count()
}

/// `steps` Verlet steps without the flush (the loop as users write it).
fn unflushed_verlet<T: Real>(chain: &gchain::model::Chain, steps: u64) -> State<T> {
    let c = chain.constants::<T>();
    let (psi, v) = chain.initial_state::<T>();
    let mut s = State::new(psi, v);
    let mut acc = vec![T::zero(); chain.grains()];
    gchain::throughput::plain_verlet_steps::<T, false>(&c, &mut s, &mut acc, 1e-3, steps);
    s
}

fn flushed_verlet<T: Real>(chain: &gchain::model::Chain, steps: u64) -> State<T> {
    let c = chain.constants::<T>();
    let (psi, v) = chain.initial_state::<T>();
    let mut s = State::new(psi, v);
    Verlet::new(&c, &s, 1e-3).advance(&c, &mut s, steps);
    s
}

fn flushed_state_holds_no_subnormals<T: Real>() {
    let chain = top_kicked_chain();
    // The band is there without the flush (else this test would show nothing)...
    assert!(subnormals(&unflushed_verlet::<T>(&chain, 2500)) > 0);
    // ... and absent with it, for both schemes, mid-flight, and on the general path,
    // where the dampers and drag spread velocities ahead of the pulse (unflushed, a band
    // of a few subnormal velocities rode ahead of it there).
    let damping = Damping { coefficient: 1e-4, law: DampingLaw::Hertz, drag: 1e-3 };
    let damped = common::chain(&ChainSpec { damping, ..chain.spec.clone() });
    for (chain, which) in [(&chain, "conservative"), (&damped, "damped")] {
        assert_eq!(subnormals(&flushed_verlet::<T>(chain, 2500)), 0, "Verlet {} {which}", T::PRECISION);
        let c = chain.constants::<T>();
        let (psi, v) = chain.initial_state::<T>();
        let mut s = State::new(psi, v);
        Rk4::new(&c, 4e-3).advance(&c, &mut s, 600);
        assert!(s.v.iter().any(|&x| x != T::zero()));
        assert_eq!(subnormals(&s), 0, "RK4 {} {which}", T::PRECISION);
    }
}

#[test]
fn flushed_state_holds_no_subnormal_numbers_f32() {
    flushed_state_holds_no_subnormals::<f32>();
}

#[test]
fn flushed_state_holds_no_subnormal_numbers_f64() {
    flushed_state_holds_no_subnormals::<f64>();
}

#[test]
fn flush_changes_f64_results_only_in_values_below_1e_120() {
    // On this chain and up to 10000 steps; measured: at most 7e-136 (2000 steps) and
    // 2e-131 (10000 steps) differ. Longer runs can carry the change into the signal at
    // the level of f64 rounding (see `flush_keeps_f64_within_rounding_over_long_runs`).
    let chain = top_kicked_chain();
    for steps in [2000, 10000] {
        let (a, b) = (flushed_verlet::<f64>(&chain, steps), unflushed_verlet::<f64>(&chain, steps));
        let pairs = a.psi.iter().chain(&a.v).zip(b.psi.iter().chain(&b.v));
        let worst = pairs.filter(|(x, y)| x != y).map(|(x, y)| x.abs().max(y.abs())).fold(0.0, f64::max);
        assert!(worst < 1e-120, "{steps} steps: a value of {worst:e} changed with the flush");
        assert!(a.v.iter().any(|&x| x.abs() > 0.1), "the pulse is in the chain");
    }
}

#[test]
fn flush_keeps_f64_within_rounding_over_long_runs() {
    // The first point of the reproduction whose ratios moved (d_imp = 1000, v_i = 0.01,
    // 1300 grains), over the 22500 steps that point runs.
    let spec = ChainSpec {
        grains: 1300,
        impulse: 0.01,
        impurities: gchain::model::Impurities { depth: 1000, ..Default::default() },
        ..ChainSpec::default()
    };
    let chain = common::chain(&spec);
    let (a, b) = (flushed_verlet::<f64>(&chain, 22500), unflushed_verlet::<f64>(&chain, 22500));
    let peak = b.v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let worst = a.v.iter().zip(&b.v).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    println!("22500 steps: largest velocity change {worst:e}, peak {peak:e}");
    assert!(worst > 0.0, "the flush changed nothing here: the test shows nothing");
    // Measured: 2.0e-16 against a peak of 1.4e-3, 1.4e-13 of it.
    assert!(worst <= 1e-12 * peak, "the flush moved a velocity by {worst:e} (peak {peak:e})");
}

#[test]
fn flush_keeps_f32_within_its_own_rounding_error() {
    // In f32 any perturbation reaches the pulse at the level of f32 rounding, as a change
    // in the order of the arithmetic would; the flush must not make f32 less accurate.
    // Measured largest velocity error against f64 after 10000 steps: 6.5e-6 flushed,
    // 7.1e-6 unflushed (peak velocity 0.2).
    let chain = top_kicked_chain();
    let steps = 10000;
    let reference = flushed_verlet::<f64>(&chain, steps);
    let error = |s: &State<f32>| {
        s.v.iter().zip(&reference.v).map(|(&x, &y)| (x as f64 - y).abs()).fold(0.0, f64::max)
    };
    let (flushed, unflushed) =
        (error(&flushed_verlet(&chain, steps)), error(&unflushed_verlet(&chain, steps)));
    assert!(unflushed > 0.0 && unflushed < 1e-4, "unflushed f32 error {unflushed:e}");
    assert!(flushed <= 1.5 * unflushed, "flushed f32 error {flushed:e} vs unflushed {unflushed:e}");
}

/// RK4's update of one grain from its stage accelerations in the schemes' order of
/// operations: `psi + dt/6 (v + 2 (x2 + x3) + x4)` with the stage velocities written out,
/// `psi + dt (v + dt/6 (a1 + a2 + a3))`, and `v + dt/6 (a1 + 2 (a2 + a3) + a4)` with the
/// last stage's term added last by a fused multiply-add.
fn update<T: Real>(psi: T, v: T, [a1, a2, a3, a4]: [T; 4], (h, h6, two): (T, T, T)) -> (T, T) {
    let a23 = a2 + a3;
    let psi = psi + h * (v + h6 * (a1 + a23));
    let v = h6.mul_add(a4, v + h6 * (a1 + two * a23));
    (psi.flush_tiny(), v.flush_tiny())
}

/// RK4 as the textbook writes it: whole-chain stages, one after another.
fn textbook_rk4<T: Real>(c: &ChainConstants<T>, s: &mut State<T>, dt: f64, steps: u64) {
    let n = c.grains();
    let (h, h2, h6, two) = (T::of(dt), T::of(0.5 * dt), T::of(dt / 6.0), T::of(2.0));
    let mut g = vec![T::zero(); n + 1];
    let [mut a1, mut a2, mut a3, mut a4] = std::array::from_fn(|_| vec![T::zero(); n]);
    for _ in 0..steps {
        c.accelerations(&s.psi, &mut g, &mut a1);
        let sp: Vec<T> = (0..n).map(|j| s.psi[j] + h2 * s.v[j]).collect();
        c.accelerations(&sp, &mut g, &mut a2);
        let sp: Vec<T> = (0..n).map(|j| s.psi[j] + h2 * (s.v[j] + h2 * a1[j])).collect();
        c.accelerations(&sp, &mut g, &mut a3);
        let sp: Vec<T> = (0..n).map(|j| s.psi[j] + h * (s.v[j] + h2 * a2[j])).collect();
        c.accelerations(&sp, &mut g, &mut a4);
        for j in 0..n {
            (s.psi[j], s.v[j]) = update(s.psi[j], s.v[j], [a1[j], a2[j], a3[j], a4[j]], (h, h6, two));
        }
    }
}

/// Velocity Verlet as the textbook writes it: whole-chain kick, drift, force, kick.
fn textbook_verlet<T: Real>(c: &ChainConstants<T>, s: &mut State<T>, dt: f64, steps: u64) {
    let n = c.grains();
    let (h, h2) = (T::of(dt), T::of(0.5 * dt));
    let mut g = vec![T::zero(); n + 1];
    let mut a = vec![T::zero(); n];
    c.accelerations(&s.psi, &mut g, &mut a);
    for _ in 0..steps {
        for ((v, psi), &a) in s.v.iter_mut().zip(s.psi.iter_mut()).zip(&a) {
            *v += h2 * a;
            *psi = (*psi + h * *v).flush_tiny();
        }
        c.accelerations(&s.psi, &mut g, &mut a);
        for (v, &a) in s.v.iter_mut().zip(&a) {
            *v += h2 * a;
        }
    }
}

#[test]
fn small_strain_blocks_compute_each_contacts_own_force_bit_for_bit() {
    // The fused passes take contacts in blocks (64, then 8, then one by one) and evaluate
    // a whole block by one form where they can; the textbook steps evaluate every contact
    // on its own (`SmallStrain::force_or`). With a strong pulse in a 301-grain chain,
    // blocks of every kind (all covered, none, mixed) occur; the results must not differ.
    fn check<T: Real>() {
        let impurities = gchain::model::Impurities { depth: 150, ..Default::default() };
        let spec = ChainSpec { grains: 301, impulse: 3.0, impurities, ..ChainSpec::default() };
        let chain = common::chain(&spec);
        let c = chain.constants_for::<T>(gchain::model::Forces::SmallStrain);
        assert!(c.small_strain.is_some());
        let (psi, v) = chain.initial_state::<T>();
        let start = State::new(psi, v);
        let (mut a, mut b) = (start.clone(), start.clone());
        Verlet::new(&c, &a, 1e-3).advance(&c, &mut a, 1500);
        textbook_verlet(&c, &mut b, 1e-3, 1500);
        assert_eq!(a, b, "Verlet {}: blocks differ from contact by contact", T::PRECISION);
        let (mut a, mut b) = (start.clone(), start);
        Rk4::new(&c, 2e-3).advance(&c, &mut a, 600);
        textbook_rk4(&c, &mut b, 2e-3, 600);
        assert_eq!(a, b, "RK4 {}: blocks differ from contact by contact", T::PRECISION);
        // And the run differs from the exact forces' (the path was taken).
        let exact = chain.constants::<T>();
        let (psi, v) = chain.initial_state::<T>();
        let mut e = State::new(psi, v);
        Rk4::new(&exact, 2e-3).advance(&exact, &mut e, 600);
        assert_ne!(a, e, "RK4 {}: the small-strain path was not taken", T::PRECISION);
    }
    check::<f32>();
    check::<f64>();
}

fn rk4_matches_textbook<T: Real>() {
    for bottom in [gchain::model::Bottom::Wall, gchain::model::Bottom::Free] {
        let gravity = if bottom == gchain::model::Bottom::Free { 0.0 } else { 1.0 };
        let impurities = gchain::model::Impurities { depth: 150, ..Default::default() };
        let spec =
            ChainSpec { grains: 301, impulse: 1.5, bottom, gravity, impurities, ..ChainSpec::default() };
        let chain = common::chain(&spec);
        let c = chain.constants::<T>();
        let (psi, v) = chain.initial_state::<T>();
        let (mut a, mut b) = (State::new(psi.clone(), v.clone()), State::new(psi, v));
        Rk4::new(&c, 2e-3).advance(&c, &mut a, 800);
        textbook_rk4(&c, &mut b, 2e-3, 800);
        assert_eq!(a, b, "RK4 {} ({bottom:?} bottom): fused passes differ from the textbook", T::PRECISION);
        assert!(a.v.iter().any(|&x| x != T::zero()));
    }
}

#[test]
fn rk4_fused_passes_equal_the_textbook_stage_order_bit_for_bit() {
    rk4_matches_textbook::<f32>();
    rk4_matches_textbook::<f64>();
}

/// Velocity Verlet for a general chain as separate steps over the whole chain, each
/// evaluation by `ChainConstants::dynamics` (the work by the trapezoidal rule, as the
/// scheme documents it), the half kicks flushed and the displacements not, as the scheme
/// documents too.
fn textbook_general_verlet<T: Real>(c: &ChainConstants<T>, s: &mut State<T>, dt: f64, steps: u64) {
    let n = c.grains();
    let (h, h2) = (T::of(dt), T::of(0.5 * dt));
    let (mut scratch, mut a, mut pred) = (ForceScratch::default(), vec![T::zero(); n], vec![T::zero(); n]);
    let mut last = c.dynamics(&s.psi, &s.v, 0.0, &mut scratch, &mut a);
    for step in 1..=steps {
        for j in 0..n {
            let kick = (h2 * a[j]).flush_tiny();
            s.v[j] += kick;
            // The general path drifts with a fused multiply-add and leaves the
            // displacements unflushed (integrate/verlet.rs).
            s.psi[j] = h.mul_add(s.v[j], s.psi[j]);
            pred[j] = s.v[j] + kick;
        }
        // Times in the scheme's precision's dt, as the integrators take them.
        let power = c.dynamics(&s.psi, &pred, step as f64 * h.f64(), &mut scratch, &mut a);
        for (v, &a) in s.v.iter_mut().zip(&a) {
            *v += (h2 * a).flush_tiny();
        }
        s.dissipated += h2.f64() * (last.dissipated + power.dissipated);
        s.work += h2.f64() * (last.drive + power.drive);
        last = power;
    }
}

/// Classical RK4 for a general chain as the textbook stages over the whole chain.
fn textbook_general_rk4<T: Real>(c: &ChainConstants<T>, s: &mut State<T>, dt: f64, steps: u64) {
    let n = c.grains();
    let (h, h2, h6, two) = (T::of(dt), T::of(0.5 * dt), T::of(dt / 6.0), T::of(2.0));
    let mut scratch = ForceScratch::default();
    let mut a = [vec![T::zero(); n], vec![T::zero(); n], vec![T::zero(); n], vec![T::zero(); n]];
    for step in 0..steps {
        let t = step as f64 * h.f64();
        let (psi, v) = (s.psi.clone(), s.v.clone());
        // The general path's stages are fused multiply-adds (integrate/rk4.rs).
        let p1 = c.dynamics(&psi, &v, t, &mut scratch, &mut a[0]);
        let sp: Vec<T> = (0..n).map(|j| h2.mul_add(v[j], psi[j])).collect();
        let sv: Vec<T> = (0..n).map(|j| h2.mul_add(a[0][j], v[j])).collect();
        let p2 = c.dynamics(&sp, &sv, t + h2.f64(), &mut scratch, &mut a[1]);
        let sp: Vec<T> = (0..n).map(|j| h2.mul_add(h2.mul_add(a[0][j], v[j]), psi[j])).collect();
        let sv: Vec<T> = (0..n).map(|j| h2.mul_add(a[1][j], v[j])).collect();
        let p3 = c.dynamics(&sp, &sv, t + h2.f64(), &mut scratch, &mut a[2]);
        let sp: Vec<T> = (0..n).map(|j| h.mul_add(h2.mul_add(a[1][j], v[j]), psi[j])).collect();
        let sv: Vec<T> = (0..n).map(|j| h.mul_add(a[2][j], v[j])).collect();
        let p4 = c.dynamics(&sp, &sv, t + h.f64(), &mut scratch, &mut a[3]);
        for j in 0..n {
            let stages = [a[0][j], a[1][j], a[2][j], a[3][j]];
            (s.psi[j], s.v[j]) = update(psi[j], v[j], stages, (h, h6, two));
        }
        let sixth = h6.f64();
        s.dissipated += sixth * (p1.dissipated + 2.0 * (p2.dissipated + p3.dissipated) + p4.dissipated);
        s.work += sixth * (p1.drive + 2.0 * (p2.drive + p3.drive) + p4.drive);
    }
}

#[test]
fn passes_over_the_moving_grains_equal_whole_chain_steps_bit_for_bit() {
    // The fixed-step schemes leave out the grains below a pulse that have not moved yet
    // (integrate/rest.rs). Chains long enough that the pulse reaches only part of them
    // within the run, advanced in calls of a few steps as a run samples them, must end
    // exactly where whole-chain textbook steps end: conservative and general (damped
    // both ways, dragged, precompressed, a driven top wall, a second kick deep down, a
    // free bottom), both schemes, both precisions, the resting tail at every length.
    use gchain::model::general::{Drive, DriveKind, End, Kick, Signal};
    fn check<T: Real>(spec: &ChainSpec, what: &str) {
        let (c, start) = constants_and_start::<T>(spec);
        let general = c.general.is_some();
        let verlet = format!("Verlet {} {what}", T::PRECISION);
        let a = same_as_textbook(&c, &start, Verlet::new(&c, &start, 1e-3), (150, 7), &verlet, |b| {
            if general {
                textbook_general_verlet(&c, b, 1e-3, 1050)
            } else {
                textbook_verlet(&c, b, 1e-3, 1050)
            }
        });
        let resting = a.psi.iter().rev().take_while(|&&x| x == T::zero()).count();
        assert!(resting > 50 && resting < spec.grains - 20, "{what}: {resting} grains at rest");
        let rk4 = format!("RK4 {} {what}", T::PRECISION);
        same_as_textbook(&c, &start, Rk4::new(&c, 2e-3), (100, 5), &rk4, |b| {
            if general {
                textbook_general_rk4(&c, b, 2e-3, 500)
            } else {
                textbook_rk4(&c, b, 2e-3, 500)
            }
        });
    }
    /// `start` advanced by `fast` in `calls` calls of `per_call` steps, as a run samples
    /// them, asserted bit for bit equal to `textbook`'s advance of it; the fast state.
    fn same_as_textbook<T: Real>(
        c: &ChainConstants<T>,
        start: &State<T>,
        mut fast: impl FixedStep<T>,
        (calls, per_call): (u64, u64),
        what: &str,
        textbook: impl FnOnce(&mut State<T>),
    ) -> State<T> {
        let (mut a, mut b) = (start.clone(), start.clone());
        for _ in 0..calls {
            fast.advance(c, &mut a, per_call);
        }
        textbook(&mut b);
        assert_same(&a, &b, what);
        a
    }
    fn assert_same<T: Real>(a: &State<T>, b: &State<T>, what: &str) {
        let first = |x: &[T], y: &[T]| x.iter().zip(y).position(|(p, q)| p != q);
        assert_eq!(first(&a.psi, &b.psi), None, "{what}: first displacement that differs");
        assert_eq!(first(&a.v, &b.v), None, "{what}: first velocity that differs");
        assert_eq!(a.work, b.work, "{what}: drive work");
        // The schemes tally the dampers' power per grain over up to TALLY_PASSES passes,
        // then sum the grains in LANES partial sums; the textbook sums each pass's grains
        // so. The same terms, none negative, in another order: they agree to the
        // recursive sums' bound, (TALLY_PASSES + 2 (N / LANES + LANES)) unit roundoffs.
        let unit = match T::PRECISION {
            gchain::Precision::F32 => f64::from(f32::EPSILON) / 2.0,
            gchain::Precision::F64 => f64::EPSILON / 2.0,
        };
        let lanes = gchain::real::LANES;
        let terms = gchain::model::chain::TALLY_PASSES as usize + 2 * (a.psi.len() / lanes + lanes);
        let off = (a.dissipated - b.dissipated).abs();
        assert!(
            off <= terms as f64 * unit * b.dissipated,
            "{what}: dissipated work {} against {}, {off:e} apart",
            a.dissipated,
            b.dissipated
        );
    }
    let impurities = gchain::model::Impurities { depth: 100, ..Default::default() };
    let plain = ChainSpec { grains: 400, impulse: 1.0, impurities, ..ChainSpec::default() };
    let general = |law| ChainSpec {
        precompression: 0.5,
        damping: Damping { coefficient: 1e-2, law, drag: 1e-2 },
        kicks: vec![Kick { grain: 60, velocity: -0.5 }],
        drive: Some(Drive {
            end: End::Top,
            kind: DriveKind::Displacement,
            signal: Signal::Gaussian { amplitude: 1e-3, center: 0.3, width: 0.1 },
        }),
        ..plain.clone()
    };
    let free = ChainSpec {
        gravity: 0.0,
        bottom: gchain::model::Bottom::Free,
        damping: Damping { coefficient: 5e-3, law: DampingLaw::Hertz, drag: 0.0 },
        ..plain.clone()
    };
    for (spec, what) in [
        (general(DampingLaw::Hertz), "hertz-damped, driven"),
        (general(DampingLaw::Linear), "linearly damped, driven"),
        (free, "unloaded, free bottom, damped"),
        (plain, "conservative"),
    ] {
        check::<f32>(&spec, what);
        check::<f64>(&spec, what);
    }
}

#[test]
fn leaving_the_dissipated_work_out_steps_the_same_states_bit_for_bit() {
    // A run that records no energy steps without the dampers' and drag's power
    // (`with_dissipated_work(false)`, chosen by the CPU driver): the power is read by nothing
    // else, so displacements, velocities and the drive's work must come out bit for bit
    // as with it, and the dissipated work untouched. Both damping laws, a damped driven top
    // wall (its damper's power is the first grain's), precompression, drag, both schemes,
    // both precisions, in calls of a few steps as runs make them.
    use gchain::model::general::{Drive, DriveKind, End, Signal};
    fn check<T: Real>(spec: &ChainSpec, what: &str) {
        let (c, start) = constants_and_start::<T>(spec);
        let same = |mut with: Box<dyn FixedStep<T>>, mut without: Box<dyn FixedStep<T>>, scheme: &str| {
            let (mut a, mut b) = (start.clone(), start.clone());
            for _ in 0..40 {
                with.advance(&c, &mut a, 9);
                without.advance(&c, &mut b, 9);
            }
            let what = format!("{scheme} {} {what}", T::PRECISION);
            assert!(a.dissipated > 0.0, "{what}: the dampers took no work");
            assert_eq!(b.dissipated, 0.0, "{what}: work left out");
            assert_eq!((&a.psi, &a.v, a.work), (&b.psi, &b.v, b.work), "{what}");
        };
        same(
            Box::new(Verlet::new(&c, &start, 1e-3)),
            Box::new(Verlet::new(&c, &start, 1e-3).with_dissipated_work(false)),
            "Verlet",
        );
        same(Box::new(Rk4::new(&c, 2e-3)), Box::new(Rk4::new(&c, 2e-3).with_dissipated_work(false)), "RK4");
    }
    let general = |law| ChainSpec {
        grains: 300,
        impulse: 1.0,
        impurities: gchain::model::Impurities { depth: 100, ..Default::default() },
        precompression: 0.5,
        damping: Damping { coefficient: 1e-2, law, drag: 1e-2 },
        drive: Some(Drive {
            end: End::Top,
            kind: DriveKind::Displacement,
            signal: Signal::Gaussian { amplitude: 1e-3, center: 0.1, width: 0.05 },
        }),
        ..ChainSpec::default()
    };
    for (law, what) in [(DampingLaw::Hertz, "hertz-damped"), (DampingLaw::Linear, "linearly damped")] {
        check::<f32>(&general(law), what);
        check::<f64>(&general(law), what);
    }
}
