//! The small-strain force path (src/model/small_strain.rs): its polynomial is within 4 ulps
//! of P(x) = ((1 + x)^p - 1)/x over its whole interval, checked against the binomial
//! series summed in double-double arithmetic, and runs with it equal the exact-force runs
//! to rounding.

mod common;

use common::dd::Dd;
use common::{plan, record_deviation, with_precision};
use gchain::integrate::Method;
use gchain::model::{ChainSpec, ContactLaw, Forces, SmallStrain};
use gchain::{Precision, Real};

/// `P(x) = sum_{n>=1} C(p, n) x^(n-1)` in double-double, summed until the terms fall
/// below 2^-120 of the sum (|x| <= 1/8 here, so about 40 terms).
fn p_reference(p: f64, x: f64) -> f64 {
    let (mut c, mut power, mut sum) = (Dd(p, 0.0), Dd(1.0, 0.0), Dd(0.0, 0.0));
    for n in 1..400 {
        let term = c.mul(power);
        sum = sum.add(term);
        if term.0.abs() < 1e-36 * sum.0.abs() {
            break;
        }
        // C(p, n + 1) = C(p, n) (p - n) / (n + 1); p - n is exact for p = k/2.
        c = c.mul(Dd(p - n as f64, 0.0)).div(n as f64 + 1.0);
        power = power.mul(Dd(x, 0.0));
    }
    sum.0 + sum.1
}

/// Largest error of the polynomial of `law` in precision `T` over its interval (the inner
/// tier's over its own if `inner`), in ulps of the reference value (in `T`), and the
/// interval's radius.
fn worst_ulps<T: Real>(law: ContactLaw, p: f64, inner: bool) -> (f64, f64) {
    let ss = SmallStrain::<T>::for_law(law).expect("p = k/2 has a polynomial");
    let r = if inner { ss.inner_radius.f64() } else { ss.radius.f64() };
    assert!(r > 0.0, "p = {p}: no inner tier");
    let mantissa = if T::PRECISION == Precision::F64 { 52 } else { 23 };
    let mut points: Vec<f64> = (0..=40_000).map(|i| r * (i as f64 / 20_000.0 - 1.0)).collect();
    // Near zero on a logarithmic scale, where the precursor lives.
    points.extend((1..200).flat_map(|e| [r * 0.9f64.powi(e), -r * 0.9f64.powi(e)]));
    let mut worst: f64 = 0.0;
    for x in points {
        let xt = T::of(x);
        let want = p_reference(p, xt.f64());
        let got = if inner { ss.inner_p_of(xt) } else { ss.p_of(xt) }.f64();
        let ulp = 2f64.powi(want.abs().log2().floor() as i32 - mantissa);
        worst = worst.max((got - want).abs() / ulp);
    }
    (worst, r)
}

#[test]
fn polynomial_is_within_4_ulps_of_a_double_double_series_over_its_interval() {
    let laws = [
        (ContactLaw::Hertz, 1.5),
        (ContactLaw::HalfInteger { twice_p: 5 }, 2.5),
        (ContactLaw::HalfInteger { twice_p: 7 }, 3.5),
        (ContactLaw::HalfInteger { twice_p: 2 }, 1.0),
        (ContactLaw::HalfInteger { twice_p: 4 }, 2.0),
    ];
    for (law, p) in laws {
        for (inner, tier) in [(false, "outer"), (true, "inner")] {
            let (f64_ulps, f64_r) = worst_ulps::<f64>(law, p, inner);
            let (f32_ulps, f32_r) = worst_ulps::<f32>(law, p, inner);
            println!(
                "p = {p}, {tier} tier: f64 {f64_ulps:.2} ulps on |x| <= {f64_r}, f32 {f32_ulps:.2} ulps on |x| \
                 <= {f32_r}"
            );
            assert!(f64_ulps <= 4.0, "p = {p}: f64 {tier} polynomial off by {f64_ulps} ulps");
            assert!(f32_ulps <= 4.0, "p = {p}: f32 {tier} polynomial off by {f32_ulps} ulps");
        }
    }
}

#[test]
fn forces_of_the_polynomial_and_the_exact_form_agree_to_a_few_ulps() {
    // The whole force L x P(x) against the exact cancellation-free form, over a chain's
    // contacts and increments spanning the interval: both are correct to a few roundings.
    let ss = SmallStrain::<f64>::for_law(ContactLaw::Hertz).unwrap();
    let eta = 5657.0;
    let mut worst: f64 = 0.0;
    for k in [1.0, 10.0, 300.0, 1000.0] {
        let delta = f64::powf(k / eta, 2.0 / 3.0);
        for i in 1..=1000 {
            let x = (i as f64 / 1000.0 - 0.5) * 2.0 * ss.radius;
            let u = x * delta;
            let exact = gchain::model::forces::hertz_force(u, delta, delta.sqrt(), k, eta);
            let poly = ss.force(u * (1.0 / delta), k);
            worst = worst.max((poly - exact).abs() / exact.abs());
        }
    }
    println!("largest relative difference of the two forms: {worst:.2e}");
    assert!(worst <= 8.0 * f64::EPSILON, "{worst:e}");
}

/// Probe records of one chain with exact and small-strain forces.
fn both(spec: &ChainSpec, method: Method, precision: Precision) -> f64 {
    let mut p = with_precision(plan(method, 1e-3, 3.0, vec![1, 100, 300, 499, 700, 1000], 0.01), precision);
    p.integration.forces = Forces::Exact;
    let exact = common::run(spec, &p);
    p.integration.forces = Forces::SmallStrain;
    let small = common::run(spec, &p);
    record_deviation(&small, &exact)
}

#[test]
fn small_strain_runs_equal_the_exact_force_runs_to_1e_12_of_the_peak_in_f64() {
    // Weak, intermediate and strong pulses: the polynomial covers most contacts of the
    // first, fewer of the last; every difference is rounding, carried by the dynamics.
    for impulse in [1e-3, 0.1, 1.0, 5.0] {
        let spec = ChainSpec { impulse, ..ChainSpec::default() };
        for method in [Method::Verlet, Method::Rk4] {
            let dev = both(&spec, method, Precision::F64);
            assert!(dev > 0.0, "v_i = {impulse}, {method}: no difference at all, so no polynomial taken");
            println!("v_i = {impulse}, {method} f64: {dev:.2e} of the peak");
            assert!(dev <= 1e-12, "v_i = {impulse}, {method}: {dev:e}");
        }
    }
}

/// The velocities of `spec`'s chain every 100 steps of f32 RK4 with `forces`, driving the
/// integrator directly: runs (`gchain run`) keep the exact forms in f32 on the CPU, and
/// these passes are the CPU twins of the GPU's f32 small-strain kernels.
fn f32_rk4_velocities(spec: &ChainSpec, forces: Forces, steps: u64) -> Vec<Vec<f32>> {
    use gchain::integrate::{FixedStep, Rk4, State};
    let chain = common::chain(spec);
    let constants = chain.constants_for::<f32>(forces);
    assert_eq!(constants.small_strain.is_some(), forces == Forces::SmallStrain);
    let (psi, v) = chain.initial_state::<f32>();
    let mut state = State::new(psi, v);
    let mut rk4 = Rk4::new(&constants, 1e-3);
    (0..steps / 100)
        .map(|_| {
            rk4.advance(&constants, &mut state, 100);
            state.v.to_vec()
        })
        .collect()
}

#[test]
fn small_strain_f32_rk4_stays_within_the_f32_error_budget() {
    // f32 against its exact-force run: within 1e-4 of the peak, the bound the GPU's f32
    // kernels are held to against the CPU's f32 (tests/gpu_engine.rs). Verlet's f32
    // small-strain pass is pinned contact by contact in tests/cpu_simd.rs.
    for impulse in [0.1, 5.0] {
        let spec = ChainSpec { impulse, ..ChainSpec::default() };
        let small = f32_rk4_velocities(&spec, Forces::SmallStrain, 3000);
        let exact = f32_rk4_velocities(&spec, Forces::Exact, 3000);
        let peak = exact.iter().flatten().fold(0.0f32, |m, v| m.max(v.abs()));
        let worst =
            small.iter().flatten().zip(exact.iter().flatten()).fold(0.0f32, |m, (s, e)| m.max((s - e).abs()));
        let dev = f64::from(worst / peak);
        println!("v_i = {impulse}, rk4 f32: {dev:.2e} of the peak");
        assert!(dev > 0.0 && dev <= 1e-4, "v_i = {impulse}: {dev:e}");
    }
}

#[test]
fn chains_with_an_unloaded_contact_or_another_law_take_the_exact_forces() {
    // A horizontal chain without precompression has delta = 0: x = u/delta is undefined.
    let horizontal = ChainSpec { gravity: 0.0, bottom: gchain::model::Bottom::Free, ..ChainSpec::default() };
    let chain = common::chain(&horizontal);
    assert!(chain.constants_for::<f64>(Forces::SmallStrain).small_strain.is_none());
    let general = ChainSpec { exponent: 1.7, ..ChainSpec::default() };
    assert!(common::chain(&general).constants_for::<f64>(Forces::SmallStrain).small_strain.is_none());
    let hertz = common::chain(&ChainSpec::default());
    assert!(hertz.constants_for::<f64>(Forces::SmallStrain).small_strain.is_some());
    assert!(hertz.constants_for::<f64>(Forces::Exact).small_strain.is_none());
}

#[test]
fn auto_forces_take_the_polynomial_only_where_it_measured_faster() {
    // BENCHMARKS.md, "Small-strain forces": the polynomial paid in f64 on an AVX-512 Xeon
    // and lost on an AVX2 Zen 3, on Zen 5 (512-bit exact loops) and in f32 on all; forces
    // named are taken as named, but Bulirsch-Stoer, the reference, keeps the exact forms.
    use gchain::integrate::{has_512_bit_vectors, has_full_width_512_bit_divider};
    use gchain::simulate::cpu::forces_taken;
    let polynomial_pays = has_512_bit_vectors() && !has_full_width_512_bit_divider();
    let f64_auto = if polynomial_pays { Forces::SmallStrain } else { Forces::Exact };
    for method in [Method::Verlet, Method::Rk4] {
        assert_eq!(forces_taken(method, Precision::F64, Forces::Auto), f64_auto, "{method}");
        assert_eq!(forces_taken(method, Precision::F32, Forces::Auto), Forces::Exact, "{method}");
        for precision in [Precision::F32, Precision::F64] {
            for named in [Forces::SmallStrain, Forces::Exact] {
                assert_eq!(forces_taken(method, precision, named), named, "{method} {precision}");
            }
        }
    }
    assert_eq!(forces_taken(Method::Bs, Precision::F64, Forces::SmallStrain), Forces::Exact);
    // A run honours a name: f32 named small-strain takes the polynomial (its records
    // differ from the exact forms', by rounding only).
    let dev = both(&ChainSpec::default(), Method::Verlet, Precision::F32);
    assert!(dev > 0.0 && dev <= 1e-4, "f32 Verlet small-strain against exact: {dev:e}");
}
