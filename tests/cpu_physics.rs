//! Physics of the model and the CPU integrators: exact rest, convergence orders, energy
//! conservation, linearity, Hong's amplitude law and Nesterenko's solitary wave.

mod common;

use common::dd::Dd;
use common::*;
use gchain::experiment::{fit, peaks};
use gchain::integrate::{BulirschStoer, FixedStep, Method, Rk4, State, Tolerance, Verlet};
use gchain::model::energy::{potential_shape, total_energy};
use gchain::model::{Bottom, ChainSpec, Impurities};
use gchain::Precision;
use gchain::Real;

fn at_rest<T: Real>() {
    let spec = ChainSpec { impulse: 0.0, ..ChainSpec::default() };
    let chain = chain(&spec);
    let c = chain.constants::<T>();
    let (psi, v) = chain.initial_state::<T>();
    let mut state = State::new(psi, v);
    let mut verlet = Verlet::new(&c, &state, 1e-3);
    verlet.advance(&c, &mut state, 10_000);
    assert!(state.psi.iter().chain(&state.v).all(|&x| x == T::zero()), "Verlet left equilibrium");
    let mut rk4 = Rk4::new(&c, 1e-3);
    rk4.advance(&c, &mut state, 10_000);
    assert!(state.psi.iter().chain(&state.v).all(|&x| x == T::zero()), "RK4 left equilibrium");
}

#[test]
fn rest_state_stays_exactly_at_equilibrium_f32() {
    at_rest::<f32>();
}

#[test]
fn rest_state_stays_exactly_at_equilibrium_f64() {
    at_rest::<f64>();
}

/// A weak-impulse chain: 200 grains, no impurities, kicked at 1e-3.
fn weak_chain() -> ChainSpec {
    ChainSpec { grains: 200, impulse: 1e-3, impurities: Impurities::NONE, ..ChainSpec::default() }
}

fn final_state<T: Real>(spec: &ChainSpec, method: Method, dt: f64, t_end: f64) -> State<f64> {
    let chain = chain(spec);
    let c = chain.constants::<T>();
    let (psi, v) = chain.initial_state::<T>();
    let mut state = State::new(psi, v);
    let steps = (t_end / dt).round() as u64;
    match method {
        Method::Verlet => Verlet::new(&c, &state, dt).advance(&c, &mut state, steps),
        Method::Rk4 => Rk4::new(&c, dt).advance(&c, &mut state, steps),
        Method::Bs => unreachable!(),
    }
    State::new(
        gchain::real::stream(state.psi.iter().map(|x| x.f64())),
        gchain::real::stream(state.v.iter().map(|x| x.f64())),
    )
}

fn bs_final_state(spec: &ChainSpec, rtol: f64, t_end: f64) -> State<f64> {
    let chain = chain(spec);
    let c = chain.constants::<f64>();
    let (psi, v) = chain.initial_state::<f64>();
    let mut state = State::new(psi, v);
    let mut bs = BulirschStoer::new(chain.grains(), Tolerance { rtol, atol: rtol * spec.impulse }, 1e-3);
    let mut t = 0.0;
    bs.integrate_to(&c, &mut state, &mut t, t_end).expect("BS integrates the weak chain");
    state
}

fn velocity_error(a: &State<f64>, b: &State<f64>) -> f64 {
    a.v.iter().zip(&b.v).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

#[test]
fn verlet_and_rk4_converge_at_orders_two_and_four() {
    let spec = weak_chain();
    let t_end = 2.0;
    let reference = bs_final_state(&spec, 1e-13, t_end);
    for (method, dts, expected) in
        [(Method::Verlet, [4e-3, 2e-3, 1e-3], 4.0), (Method::Rk4, [8e-3, 4e-3, 2e-3], 16.0)]
    {
        let errors: Vec<f64> = dts
            .iter()
            .map(|&dt| velocity_error(&final_state::<f64>(&spec, method, dt, t_end), &reference))
            .collect();
        for pair in errors.windows(2) {
            let ratio = pair[0] / pair[1];
            println!("{method}: error ratio on halving dt = {ratio:.3} (errors {errors:?})");
            assert!(
                (ratio / expected - 1.0).abs() < 0.1,
                "{method}: halving dt shrank the error by {ratio}, expected {expected}"
            );
        }
    }
}

fn bs_advance(spec: &ChainSpec, from: &State<f64>, rtol: f64, t0: f64, t1: f64) -> State<f64> {
    let chain = chain(spec);
    let c = chain.constants::<f64>();
    let mut state = from.clone();
    let mut bs = BulirschStoer::new(chain.grains(), Tolerance { rtol, atol: rtol * spec.impulse }, 1e-3);
    let mut t = t0;
    bs.integrate_to(&c, &mut state, &mut t, t1).expect("BS integrates the weak chain");
    state
}

#[test]
fn bulirsch_stoer_meets_its_requested_tolerance() {
    // The tolerance bounds the error committed in each step: |err_i| <= atol + rtol |y_i|.
    // From a mid-run state, one short interval (a step or two) must honour it per component.
    let spec = weak_chain();
    let mid = bs_final_state(&spec, 1e-13, 1.0);
    let exact = bs_advance(&spec, &mid, 1e-14, 1.0, 1.01);
    for rtol in [1e-6, 1e-8, 1e-10] {
        let got = bs_advance(&spec, &mid, rtol, 1.0, 1.01);
        let atol = rtol * spec.impulse;
        let worst = got
            .psi
            .iter()
            .chain(&got.v)
            .zip(exact.psi.iter().chain(&exact.v))
            .map(|(g, e)| (g - e).abs() / (atol + rtol * e.abs()))
            .fold(0.0, f64::max);
        println!("BS rtol {rtol:e}: local error / tolerance = {worst:.3}");
        assert!(worst <= 1.0, "rtol {rtol}: local error is {worst} times the tolerance");
    }
}

#[test]
fn bulirsch_stoer_global_error_is_proportional_to_tolerance() {
    // Over many steps local errors add up; a well-controlled integrator keeps the global
    // error proportional to the tolerance.
    let spec = weak_chain();
    let reference = bs_final_state(&spec, 1e-13, 2.0);
    let errors: Vec<f64> = [1e-6, 1e-8, 1e-10]
        .iter()
        .map(|&rtol| velocity_error(&bs_final_state(&spec, rtol, 2.0), &reference) / spec.impulse)
        .collect();
    println!("BS global velocity error / v_i at rtol 1e-6, 1e-8, 1e-10: {errors:?}");
    for pair in errors.windows(2) {
        let ratio = pair[0] / pair[1];
        assert!((30.0..300.0).contains(&ratio), "100x tighter rtol shrank the global error {ratio}x");
    }
}

/// Max |E - E0| / E0 over windows of a long Verlet run of a short chain.
fn verlet_energy_errors(dt: f64, steps: u64, windows: u64) -> Vec<f64> {
    let spec = ChainSpec { grains: 16, impulse: 0.01, impurities: Impurities::NONE, ..ChainSpec::default() };
    let chain = chain(&spec);
    let c = chain.constants::<f64>();
    let (psi, v) = chain.initial_state::<f64>();
    let mut state = State::new(psi, v);
    let e0 = total_energy(&chain, &state.psi, &state.v, 0.0);
    let mut verlet = Verlet::new(&c, &state, dt);
    let per_window = steps / windows;
    let mut out = Vec::new();
    for _ in 0..windows {
        let mut worst: f64 = 0.0;
        for _ in 0..per_window / 100 {
            verlet.advance(&c, &mut state, 100);
            worst = worst.max((total_energy(&chain, &state.psi, &state.v, 0.0) - e0).abs() / e0);
        }
        out.push(worst);
    }
    out
}

#[test]
fn verlet_energy_error_is_bounded_over_a_million_steps_and_scales_as_dt_squared() {
    let windows = verlet_energy_errors(1e-3, 1_000_000, 10);
    println!("Verlet max relative energy error per 1e5-step window: {windows:?}");
    let first = windows[0];
    let last = *windows.last().unwrap();
    assert!(last < 1.5 * first, "energy error grew from {first:e} to {last:e}: drift");
    let half = verlet_energy_errors(5e-4, 200_000, 1)[0];
    let full = verlet_energy_errors(1e-3, 100_000, 1)[0];
    let ratio = full / half;
    println!("Verlet energy error ratio dt / (dt/2) = {ratio:.3}");
    assert!((ratio / 4.0 - 1.0).abs() < 0.1, "energy error ratio {ratio}, expected 4");
}

#[test]
fn bulirsch_stoer_conserves_energy_to_its_tolerance() {
    let spec = ChainSpec::default();
    let mut p = plan(Method::Bs, 1e-3, 20.0, vec![300], 0.05);
    p.observation.energy_dt = Some(0.05);
    for rtol in [1e-8, 1e-10] {
        p.integration.rtol = rtol;
        let r = run(&spec, &p);
        let e0 = r.energy[0];
        let worst = r.energy.iter().map(|e| (e - e0).abs() / e0).fold(0.0, f64::max);
        println!("BS rtol {rtol:e}: max relative energy error {worst:.2e}, {:?}", r.stats);
        assert!(worst < 10.0 * rtol, "rtol {rtol}: energy error {worst}");
    }
}

#[test]
fn weak_impulses_are_linear_probe_series_scale_with_impulse() {
    let series = |v_i: f64| {
        let spec = ChainSpec { impulse: v_i, ..ChainSpec::default() };
        let r = run(&spec, &plan(Method::Rk4, 1e-3, 20.0, vec![300], 0.01));
        r.probe_v[0].iter().map(|v| v / v_i).collect::<Vec<f64>>()
    };
    let (s4, s3, s2) = (series(1e-4), series(1e-3), series(1e-2));
    let dev_32 = relative_deviation(&s3, &s2);
    let dev_43 = relative_deviation(&s4, &s3);
    println!(
        "normalised probe series: v_i 1e-3 vs 1e-2 differ by {dev_32:.3e}, 1e-4 vs 1e-3 by {dev_43:.3e}"
    );
    // The leading nonlinear correction is first order in u/delta, hence in v_i: the deviation
    // must shrink tenfold with the impulse, and is small already at 1e-2.
    assert!(dev_32 < 0.05, "v_i = 1e-2 is not in the linear regime: deviation {dev_32}");
    let ratio = dev_43 / dev_32;
    assert!((0.07..0.14).contains(&ratio), "deviation did not scale with v_i: ratio {ratio}");
}

#[test]
fn weak_pulse_leading_peak_decays_as_depth_to_minus_one_quarter() {
    // Hong, Ji and Kim: v ~ h^(-(1/4)(1/3 + 1/p)) = h^(-1/4) for Hertz, in the linear regime.
    let depths: Vec<usize> = vec![200, 300, 400, 500, 600, 800, 1000, 1200];
    let spec =
        ChainSpec { grains: 2000, impulse: 1e-3, impurities: Impurities::NONE, ..ChainSpec::default() };
    let r = run(&spec, &plan(Method::Verlet, 1e-3, 24.0, depths.clone(), 0.002));
    let mut amplitude = Vec::new();
    for (i, &d) in depths.iter().enumerate() {
        let v = &r.probe_v[i];
        let vmax = v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let lead = peaks::leading_peak(&r.times, v, 0.1 * vmax).expect("pulse reached the probe");
        println!("depth {d}: leading peak {:.5e} at t = {:.3}", lead.value, lead.time);
        amplitude.push(lead.value.abs());
    }
    let x: Vec<f64> = depths.iter().map(|&d| d as f64).collect();
    let law = fit::power_law(&x, &amplitude).unwrap();
    println!("leading-peak exponent {:.4} +- {:.4}", law.beta, law.beta_error);
    assert!((law.beta - 0.25).abs() <= 0.02, "exponent {} is not 1/4", law.beta);
}

#[test]
fn horizontal_chain_carries_nesterenko_solitary_wave() {
    let v0 = 1.0;
    let spec = ChainSpec {
        grains: 400,
        gravity: 0.0,
        impulse: v0,
        impurities: Impurities::NONE,
        bottom: Bottom::Wall,
        ..ChainSpec::default()
    };
    let probes: Vec<usize> = (100..=250).step_by(10).collect();
    let r = run(&spec, &with_precision(plan(Method::Rk4, 2e-4, 12.0, probes.clone(), 2e-4), Precision::F64));
    let mut times = Vec::new();
    let mut amplitudes = Vec::new();
    for (i, _) in probes.iter().enumerate() {
        let (t, v) = peak_time(&r.times, &r.probe_v[i]);
        times.push(t);
        amplitudes.push(v);
    }
    let x: Vec<f64> = probes.iter().map(|&p| p as f64).collect();
    let n = x.len() as f64;
    let (mt, mx) = (times.iter().sum::<f64>() / n, x.iter().sum::<f64>() / n);
    let speed = x.iter().zip(&times).map(|(x, t)| (x - mx) * (t - mt)).sum::<f64>()
        / times.iter().map(|t| (t - mt) * (t - mt)).sum::<f64>();
    let v_m = amplitudes.iter().sum::<f64>() / n;
    let theory = 28.99 * v_m.powf(0.2);
    println!(
        "solitary wave: speed {speed:.4} grains/time, v_m = {v_m:.4} (v_m/v0 = {:.4}), theory {theory:.4}",
        v_m / v0
    );
    assert!((speed / theory - 1.0).abs() < 0.015, "speed {speed} vs Nesterenko {theory}");
    assert!((v_m / v0 - 0.68).abs() < 0.02, "v_m / v0 = {}", v_m / v0);
}

/// `phi(x) = ((1 + x)^(p+1) - 1)/(p + 1) - x = sum_{n>=2} c_n x^n` in double-double,
/// `c_2 = p/2`, `c_{n+1} = c_n (p - n + 1)/(n + 1)`, summed until the terms fall below
/// 2^-120 of the sum.
fn phi_reference(p: f64, x: f64) -> f64 {
    let (mut c, mut power, mut sum) = (Dd(p, 0.0).div(2.0), Dd(x, 0.0).mul(Dd(x, 0.0)), Dd(0.0, 0.0));
    for n in 2..400 {
        let term = c.mul(power);
        sum = sum.add(term);
        if term.0.abs() < 1e-36 * sum.0.abs() {
            break;
        }
        c = c.mul(Dd(p, 0.0).add(Dd(1.0 - n as f64, 0.0))).div(n as f64 + 1.0);
        power = power.mul(Dd(x, 0.0));
    }
    sum.0 + sum.1
}

#[test]
fn contact_potential_is_within_4_ulps_of_a_double_double_series() {
    // The energies take the series' first 32 terms for |x| <= 1/4 and 64 up to 1/2, by
    // Horner's rule: both against the reference, across the switch, and deep into the
    // precursor's tiny strains (log-spaced).
    let mut points: Vec<f64> = (0..=20_000).map(|i| 0.499 * (i as f64 / 10_000.0 - 1.0)).collect();
    points.extend((1..700).flat_map(|e| [0.25 * 0.8f64.powi(e), -0.25 * 0.8f64.powi(e)]));
    points.extend([0.25, -0.25, 0.25f64.next_up(), (-0.25f64).next_down()]);
    for &p in &[1.5, 1.0, 2.0, 2.5, 1.3, 2.3] {
        let mut worst: f64 = 0.0;
        for &x in &points {
            let want = phi_reference(p, x);
            if want == 0.0 {
                continue;
            }
            let ulp = 2f64.powi(want.abs().log2().floor() as i32 - 52);
            worst = worst.max((potential_shape(x, p) - want).abs() / ulp);
        }
        assert!(worst <= 4.0, "p = {p}: {worst} ulps");
    }
}
