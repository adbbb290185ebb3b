//! Physics of general chains (PHYSICS.md, "General chains"): per-grain and per-contact
//! constants, precompression, kicks, damping, drag and drives, each pinned by a result
//! from the literature or by the schemes' own orders, all through the library's runs.

mod common;

use common::*;
use gchain::integrate::Method;
use gchain::model::general::Disorder;
use gchain::model::{
    Bottom, Chain, ChainSpec, Damping, DampingLaw, Drive, DriveKind, End, Impurities, Kick, Profile, Signal,
};
use gchain::simulate::ChainRecord;

fn horizontal(grains: usize) -> ChainSpec {
    ChainSpec { grains, gravity: 0.0, impurities: Impurities::NONE, impulse: 1.0, ..ChainSpec::default() }
}

fn with_energy(mut plan: gchain::simulate::RunPlan, energy_dt: f64) -> gchain::simulate::RunPlan {
    plan.observation.energy_dt = Some(energy_dt);
    plan
}

/// max_t |E + W - W_drive - E(0)| / E(0) of a record.
fn balance_error(r: &ChainRecord) -> f64 {
    let e0 = r.energy[0];
    (0..r.energy.len()).map(|i| (r.energy[i] + r.dissipated[i] - r.work[i] - e0).abs()).fold(0.0, f64::max)
        / e0
}

/// Local maxima of |spectrum| of `x` (sampled every `dt`) between `f_lo` and `f_hi`, each
/// refined by a parabola through the log magnitudes of three neighbouring bins.
fn spectral_peaks(x: &[f64], dt: f64, f_lo: f64, f_hi: f64, df: f64) -> Vec<f64> {
    let n = x.len();
    let window: Vec<f64> = (0..n)
        .map(|i| {
            let s = (std::f64::consts::PI * i as f64 / (n - 1) as f64).sin();
            s * s * x[i]
        })
        .collect();
    let freqs: Vec<f64> = (0..).map(|k| f_lo + k as f64 * df).take_while(|&f| f <= f_hi).collect();
    let power: Vec<f64> = freqs
        .iter()
        .map(|&f| {
            let w = 2.0 * std::f64::consts::PI * f * dt;
            let (mut re, mut im) = (0.0, 0.0);
            for (i, &y) in window.iter().enumerate() {
                re += y * (w * i as f64).cos();
                im += y * (w * i as f64).sin();
            }
            (re * re + im * im).ln()
        })
        .collect();
    let top = power.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    // A mode's peak dominates the window's sidelobes (spaced 1/T) around it.
    let reach = 40;
    let mut peaks = Vec::new();
    for k in 1..power.len() - 1 {
        let (a, b, c) = (power[k - 1], power[k], power[k + 1]);
        let around = &power[k.saturating_sub(reach)..(k + reach + 1).min(power.len())];
        if b > a && b >= c && b > top - 25.0 && around.iter().all(|&x| x <= b) {
            peaks.push(freqs[k] + 0.5 * df * (a - c) / (a - 2.0 * b + c));
        }
    }
    peaks
}

/// The eigenfrequencies f = omega / 2 pi of the linearised chain, M psi'' = -K psi.
fn linear_frequencies(chain: &Chain) -> Vec<f64> {
    let n = chain.grains();
    let k: Vec<f64> = chain.static_stiffness().collect();
    let mut a = nalgebra::DMatrix::<f64>::zeros(n, n);
    for j in 0..n {
        let above = if j > 0 { k[j - 1] } else { 0.0 };
        let below = if j + 1 < n || chain.has_wall() { k[j] } else { 0.0 };
        a[(j, j)] = (above + below) / chain.mass[j];
        if j + 1 < n {
            let off = -k[j] / (chain.mass[j] * chain.mass[j + 1]).sqrt();
            a[(j, j + 1)] = off;
            a[(j + 1, j)] = off;
        }
    }
    let mut f: Vec<f64> = nalgebra::SymmetricEigen::new(a)
        .eigenvalues
        .iter()
        .map(|&w2| w2.sqrt() / (2.0 * std::f64::consts::PI))
        .collect();
    f.sort_by(f64::total_cmp);
    f
}

// Linear limit (PHYSICS.md, "Linear limit"): about a precompressed state a tiny kick
// excites the normal modes of M^-1 K, whose frequencies are the spectrum's peaks.
fn linear_limit_case(spec: ChainSpec) {
    let chain = chain(&spec);
    let want = linear_frequencies(&chain);
    let sample_dt = 0.01;
    let r = run(&spec, &plan(Method::Verlet, 1e-3, 400.0, vec![1], sample_dt));
    let df = 0.25 / 400.0;
    let got = spectral_peaks(&r.probe_v[0], sample_dt, 0.5 * want[0], want[4] * 1.02, df);
    assert!(got.len() >= 5, "peaks {got:?}, modes {:?}", &want[..5]);
    for (g, w) in got.iter().zip(&want).take(5) {
        assert!(
            (g / w - 1.0).abs() < 5e-3,
            "peak {g} against mode {w}: peaks {got:?} modes {:?}",
            &want[..5]
        );
    }
}

#[test]
fn linear_limit_spectrum_peaks_are_the_eigenfrequencies_of_m_inverse_k_precompressed() {
    // A tapered chain (per-contact stiffness) squeezed by F0 alone, without gravity.
    let spec = ChainSpec {
        grains: 16,
        gravity: 0.0,
        precompression: 100.0,
        impulse: 1e-6,
        profile: Profile { taper: 0.01, ..Profile::default() },
        ..horizontal(16)
    };
    linear_limit_case(spec);
}

#[test]
fn linear_limit_spectrum_peaks_are_the_eigenfrequencies_of_m_inverse_k_under_gravity() {
    let spec = ChainSpec { grains: 12, gravity: 1.0, impulse: 1e-7, ..horizontal(12) };
    linear_limit_case(spec);
}

/// The coefficient of restitution of two equal grains meeting at `v` with hertz damping.
fn restitution(v: f64, gamma: f64) -> f64 {
    let spec = ChainSpec {
        grains: 2,
        bottom: Bottom::Free,
        impulse: v,
        damping: Damping { coefficient: gamma, law: DampingLaw::Hertz, drag: 0.0 },
        ..horizontal(2)
    };
    // Contact time ~ 3 (m^2 / (eta^2 v))^(1/5): a few of them separate the grains.
    let t_c = 3.0 * (0.25 / (5657.0f64.powi(2) * v)).powf(0.2);
    let r = run(&spec, &plan(Method::Rk4, t_c / 2000.0, 4.0 * t_c, vec![1, 2], t_c / 2000.0));
    let last = r.times.len() - 1;
    (r.probe_v[1][last] - r.probe_v[0][last]) / v
}

#[test]
fn hertz_damping_gives_one_minus_restitution_proportional_to_v_to_the_fifth() {
    // Kuwabara and Kono, Jpn. J. Appl. Phys. 26, 1230 (1987); Brilliantov, Spahn, Hertzsch
    // and Poeschel, PRE 53, 5382 (1996): 1 - e = C gamma^... v^(1/5) at small dissipation.
    let gamma = 1e-5;
    let speeds: [f64; 7] = [1e-3, 3e-3, 1e-2, 3e-2, 0.1, 0.3, 1.0];
    let (xs, ys): (Vec<f64>, Vec<f64>) =
        speeds.iter().map(|&v| (v.ln(), (1.0 - restitution(v, gamma)).ln())).unzip();
    let n = xs.len() as f64;
    let (mx, my) = (xs.iter().sum::<f64>() / n, ys.iter().sum::<f64>() / n);
    let slope = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum::<f64>()
        / xs.iter().map(|x| (x - mx).powi(2)).sum::<f64>();
    assert!((slope - 0.2).abs() < 0.01, "1 - e ~ v^{slope}, want v^(1/5)");
    let e = restitution(0.1, gamma);
    assert!(e < 1.0 && e > 0.99, "e = {e}");
}

#[test]
fn colliding_solitary_waves_cross_and_reemerge_with_energy_conserved_to_second_order() {
    // Two equal kicks from both ends of a horizontal chain (PHYSICS.md, "Kicks"); the
    // solitary waves cross and re-emerge with a small loss to secondary waves (Manciu,
    // Sen and Hurd, Physica D 157, 226 (2001)).
    let spec = ChainSpec {
        kicks: vec![Kick { grain: 120, velocity: -1.0 }],
        bottom: Bottom::Free,
        ..horizontal(120)
    };
    let run_at = |dt: f64| run(&spec, &with_energy(plan(Method::Verlet, dt, 8.0, vec![30, 91], 0.01), 0.1));
    let r = run_at(1e-3);
    let v30 = &r.probe_v[0];
    let incoming = v30.iter().cloned().fold(0.0, f64::max);
    let returning = v30.iter().cloned().fold(0.0, f64::min);
    assert!(incoming > 0.5, "the downward wave passed grain 30 with {incoming}");
    assert!(
        (-returning / incoming - 1.0).abs() < 0.1,
        "the upward wave re-emerged at grain 30 with {returning} against {incoming} incoming"
    );
    // Mirror symmetry: grain 91 sees the same with the signs reversed.
    let v90 = &r.probe_v[1];
    assert!((v90.iter().cloned().fold(0.0, f64::min) + incoming).abs() < 1e-6 * incoming);
    let fine = run_at(5e-4);
    let (coarse_err, fine_err) = (balance_error(&r), balance_error(&fine));
    let ratio = coarse_err / fine_err;
    assert!(coarse_err < 1e-3 && (3.0..5.5).contains(&ratio), "energy error {coarse_err:e}, ratio {ratio}");
}

#[test]
fn a_tapered_chain_speeds_up_its_leading_pulse_and_sheds_its_energy_behind() {
    // Sen, Manciu and Wright, PRE 57, 2386 (1998); Doney and Sen, PRE 72, 041304 (2005):
    // in a tapered chain struck at its wide end the leading grain's velocity grows while
    // the pulse's energy leaks into the grains behind it.
    let striker = 4.0;
    let spec = ChainSpec {
        impulse: 1.0,
        profile: Profile { taper: 0.02, ..Profile::default() },
        blocks: vec![Impurities { depth: 1, count: 1, mass: striker }],
        ..horizontal(80)
    };
    let chain = chain(&spec);
    let probes = vec![10, 30, 60];
    let r = run(&spec, &plan(Method::Rk4, 2e-4, 6.0, probes.clone(), 2e-3));
    let peak = |i: usize| r.probe_v[i].iter().cloned().fold(0.0, f64::max);
    let energy = |i: usize| 0.5 * chain.mass[probes[i] - 1] * peak(i).powi(2);
    assert!(peak(0) < peak(1) && peak(1) < peak(2), "peaks {} {} {}", peak(0), peak(1), peak(2));
    assert!(
        energy(0) > energy(1) && energy(1) > energy(2),
        "energies {} {} {}",
        energy(0),
        energy(1),
        energy(2)
    );
}

/// The probe series at grain `probe` of a horizontal chain kicked at grain 1 with an
/// intruder of mass `mass` at grain 60, minus the same chain's without it, and as it is.
/// Precompressed with `preload` against the wall, or without (free ends, no echo).
fn scattered(mass: f64, probe: usize, preload: f64) -> (Vec<f64>, Vec<f64>) {
    let bottom = if preload > 0.0 { Bottom::Wall } else { Bottom::Free };
    let spec = ChainSpec {
        impurities: Impurities { depth: 60, count: 1, mass },
        precompression: preload,
        bottom,
        ..horizontal(120)
    };
    let p = plan(Method::Rk4, 5e-4, 6.0, vec![probe], 5e-3);
    let with = run(&spec, &p);
    let twin = run(&spec.without_impurities(), &p);
    let diff = with.probe_v[0].iter().zip(&twin.probe_v[0]).map(|(a, b)| a - b).collect();
    (diff, with.probe_v[0].clone())
}

/// The sign of the first value above a tenth of the largest magnitude.
fn leading_sign(x: &[f64]) -> f64 {
    let top = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    x.iter().find(|v| v.abs() > 0.1 * top).map(|v| v.signum()).unwrap_or(0.0)
}

/// Separate pulses: maxima above a fifth of the largest, with the series below a
/// twentieth of it between them.
fn pulses(x: &[f64]) -> usize {
    let top = x.iter().cloned().fold(0.0, f64::max);
    let (mut count, mut inside) = (0, false);
    for &v in x {
        if !inside && v > 0.2 * top {
            count += 1;
            inside = true;
        } else if inside && v < 0.05 * top {
            inside = false;
        }
    }
    count
}

#[test]
fn a_heavy_intruder_splits_the_transmitted_wave_and_reflects_opposite_to_a_light_one() {
    // Hascoet and Herrmann, Eur. Phys. J. B 14, 183 (2000): a heavy intruder breaks the
    // transmitted solitary wave into a train; the grains before it bounce back, so its
    // reflection leads with the opposite velocity sign to a light intruder's (in a
    // precompressed chain, as for an impedance step; without precompression a light
    // intruder rattles and also sends the grains above it back).
    let (heavy_reflected, _) = scattered(5.0, 30, 20.0);
    let (light_reflected, _) = scattered(0.2, 30, 20.0);
    assert_eq!(leading_sign(&heavy_reflected), -1.0, "a heavy intruder bounces the wave back");
    assert_eq!(leading_sign(&light_reflected), 1.0);
    let (_, heavy_transmitted) = scattered(5.0, 100, 0.0);
    let (_, light_transmitted) = scattered(0.2, 100, 0.0);
    assert!(pulses(&heavy_transmitted) >= 2, "heavy: {} pulses", pulses(&heavy_transmitted));
    assert_eq!(pulses(&light_transmitted), 1);
}

/// A damped, dragged chain whose bottom wall is shaken, under gravity.
fn damped_driven() -> ChainSpec {
    ChainSpec {
        grains: 60,
        impurities: Impurities { depth: 30, count: 3, mass: 0.3 },
        impulse: 0.1,
        precompression: 2.0,
        profile: Profile { decoration: 0.8, ..Profile::default() },
        damping: Damping { coefficient: 2e-3, law: DampingLaw::Hertz, drag: 0.02 },
        drive: Some(Drive {
            end: End::Bottom,
            kind: DriveKind::Displacement,
            signal: Signal::Sine { amplitude: 2e-4, frequency: 1.5 },
        }),
        ..ChainSpec::default()
    }
}

fn final_v(spec: &ChainSpec, method: Method, dt: f64) -> (Vec<f64>, ChainRecord) {
    let r = run(spec, &with_energy(plan(method, dt, 2.0, vec![5, 20, 40, 60], 0.04), 0.04));
    (r.probe_v.iter().map(|p| *p.last().unwrap()).collect(), r)
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

fn bs_reference(spec: &ChainSpec) -> (Vec<f64>, ChainRecord) {
    let mut p = with_energy(plan(Method::Bs, 1e-3, 2.0, vec![5, 20, 40, 60], 0.04), 0.04);
    p.integration.rtol = 1e-12;
    p.integration.atol = Some(1e-15);
    let r = run(spec, &p);
    (r.probe_v.iter().map(|p| *p.last().unwrap()).collect(), r)
}

#[test]
fn damped_and_driven_verlet_and_rk4_converge_to_bulirsch_stoer_at_orders_two_and_four() {
    for spec in [damped_driven(), ChainSpec { drive: None, ..damped_driven() }] {
        let (reference, bs) = bs_reference(&spec);
        assert!(balance_error(&bs) < 1e-9, "BS balance {:e}", balance_error(&bs));
        for (method, order, dt) in [(Method::Verlet, 2.0, 2e-3), (Method::Rk4, 4.0, 4e-3)] {
            let (coarse, _) = final_v(&spec, method, dt);
            let (fine, _) = final_v(&spec, method, dt / 2.0);
            let ratio = max_diff(&coarse, &reference) / max_diff(&fine, &reference);
            let measured = ratio.log2();
            println!("{method}: measured order {measured:.3} (drive: {})", spec.drive.is_some());
            assert!((measured - order).abs() < 0.3, "{method}: measured order {measured}, want {order}");
        }
    }
}

#[test]
fn a_drive_only_chain_takes_its_tolerance_from_the_drive_and_bulirsch_stoer_matches_rk4() {
    // No kick: the chain starts at rest and the displacement-driven top wall alone moves
    // it. Bulirsch-Stoer's absolute tolerance scales with the wall's speed (with the kick's,
    // zero, every step was refused down to underflow); its probes then agree with RK4's.
    let spec = ChainSpec {
        grains: 50,
        impulse: 0.0,
        impurities: Impurities { count: 0, ..Impurities::default() },
        precompression: 1.0,
        drive: Some(Drive {
            end: End::Top,
            kind: DriveKind::Displacement,
            signal: Signal::Gaussian { amplitude: 1e-3, center: 0.5, width: 0.1 },
        }),
        ..ChainSpec::default()
    };
    let chain = common::chain(&spec);
    let speed = 1e-3 * (-0.5f64).exp() / 0.1;
    assert!((chain.velocity_scale() - speed).abs() <= 1e-15 * speed, "{}", chain.velocity_scale());
    let bs = run(&spec, &plan(Method::Bs, 1e-3, 1.5, vec![1, 25, 50], 0.01));
    let rk4 = run(&spec, &plan(Method::Rk4, 1e-3, 1.5, vec![1, 25, 50], 0.01));
    let peak = rk4.probe_v.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(peak > 0.1 * speed, "the drive moved the chain: peak {peak:e}");
    let dev = common::record_deviation(&bs, &rk4);
    println!("drive-only chain: BS against RK4 (dt = 1e-3) {dev:.2e} of the peak");
    assert!(dev < 1e-6, "{dev:e}");
}

#[test]
fn energy_balances_with_dampers_drag_and_drive_as_each_scheme_promises() {
    // E(t) + W(t) - W_drive(t) = E(0): second order for Verlet (the trapezoidal work
    // over its evaluations), fourth for RK4, to the tolerance for BS.
    let spec = damped_driven();
    let (_, v1) = final_v(&spec, Method::Verlet, 2e-3);
    let (_, v2) = final_v(&spec, Method::Verlet, 1e-3);
    let verlet_ratio = balance_error(&v1) / balance_error(&v2);
    assert!((3.0..5.5).contains(&verlet_ratio), "Verlet balance ratio {verlet_ratio}");
    let (_, r1) = final_v(&spec, Method::Rk4, 4e-3);
    let (_, r2) = final_v(&spec, Method::Rk4, 2e-3);
    let rk4_ratio = balance_error(&r1) / balance_error(&r2);
    assert!(rk4_ratio > 10.0, "RK4 balance ratio {rk4_ratio}");
    // The dampers took a real share, and the drive did work.
    let last = r2.energy.len() - 1;
    assert!(r2.dissipated[last] > 0.05 * r2.energy[0], "dissipated {}", r2.dissipated[last]);
    assert!(r2.work[last].abs() > 1e-6, "drive work {}", r2.work[last]);
    assert!(r2.dissipated.windows(2).all(|w| w[1] >= w[0]), "dissipation never gives energy back");
}

#[test]
fn a_force_driven_top_piston_and_a_displacement_driven_top_wall_balance_their_work() {
    for kind in [DriveKind::Force, DriveKind::Displacement] {
        let amplitude = if kind == DriveKind::Force { 5.0 } else { 1e-3 };
        let spec = ChainSpec {
            grains: 50,
            impulse: 0.0,
            impurities: Impurities::NONE,
            precompression: 1.0,
            // Smooth signals: a jump in the wall's speed (a half-sine's end) would cost the
            // work integral one order at the step it falls in.
            drive: Some(Drive {
                end: End::Top,
                kind,
                signal: if kind == DriveKind::Force {
                    Signal::HalfSine { amplitude, duration: 0.5 }
                } else {
                    Signal::Gaussian { amplitude, center: 0.6, width: 0.1 }
                },
            }),
            ..ChainSpec::default()
        };
        let r = run(&spec, &with_energy(plan(Method::Rk4, 1e-3, 3.0, vec![25], 0.01), 0.01));
        let last = r.energy.len() - 1;
        assert!(r.work[last] > 0.0, "{kind:?}: the impact put energy in");
        let err =
            (0..r.energy.len()).map(|i| (r.energy[i] - r.work[i]).abs()).fold(0.0, f64::max) / r.work[last];
        assert!(err < 1e-6, "{kind:?}: balance {err:e}");
        assert!(
            r.probe_v[0].iter().cloned().fold(0.0, f64::max) > 0.0,
            "{kind:?}: the pulse reached grain 25"
        );
    }
}

#[test]
fn damping_never_pulls_a_contact_together() {
    // c_k = max(0, elastic + D): with strong damping an opening contact would pull; the
    // clamp stops it at zero, so grains separate as without damping, only slower.
    let spec = ChainSpec {
        grains: 2,
        bottom: Bottom::Free,
        damping: Damping { coefficient: 0.05, ..Damping::default() },
        ..horizontal(2)
    };
    let r = run(&spec, &plan(Method::Rk4, 1e-5, 1.0, vec![1, 2], 1e-3));
    let last = r.times.len() - 1;
    assert!(r.probe_v[1][last] > r.probe_v[0][last], "the grains separated");
    assert!(r.probe_v[0].iter().all(|&v| v >= -1e-12), "the striker was never pulled back past rest");
}

#[test]
fn per_grain_constants_follow_radii_as_physics_md_says() {
    let spec = ChainSpec {
        grains: 4,
        profile: Profile { taper: 0.1, ..Profile::default() },
        blocks: vec![Impurities { depth: 3, count: 1, mass: 7.0 }],
        precompression: 2.0,
        ..horizontal(4)
    };
    let c = chain(&spec);
    assert!((c.mass[1] - 0.9f64.powi(3)).abs() < 1e-15);
    assert_eq!(c.mass[2], 7.0, "a block overrides the mass, not the radius");
    assert!((c.radius[2] - 50.0 * 0.81).abs() < 1e-12);
    let (r1, r2) = (c.radius[0], c.radius[1]);
    let want = 5657.0 * ((r1 * r2 / (r1 + r2)) / (r1 / 2.0)).sqrt();
    assert!((c.eta[0] - want).abs() < 1e-9 * want);
    assert!((c.eta[3] - 5657.0 * (c.radius[3] / r1).sqrt()).abs() < 1e-9);
    assert!(c.load.iter().all(|&l| l == 2.0), "F0 alone loads every contact without gravity");
    let uniform = chain(&ChainSpec::default());
    assert!(uniform.eta.iter().all(|&e| e == 5657.0), "a uniform chain keeps eta exactly");
    let disordered = ChainSpec {
        profile: Profile {
            disorder: Disorder { spread: 0.2, seed: 3, ..Disorder::default() },
            ..Profile::default()
        },
        ..horizontal(50)
    };
    let d = chain(&disordered);
    assert!(
        d.mass.iter().any(|&m| m != 1.0) && d.eta.iter().all(|&e| e == 5657.0),
        "mass disorder keeps stiffness"
    );
}

#[test]
fn the_general_run_example_file_resolves_to_its_four_chains() {
    let (spec, plan, _) = gchain::config::load_run(
        std::path::Path::new("examples/run_general.toml"),
        gchain::EnsembleSpec::default(),
        gchain::simulate::RunPlan::default(),
    )
    .expect("examples/run_general.toml loads");
    let chains = spec.chains().unwrap();
    assert_eq!(chains.len(), 4);
    assert!(chains
        .iter()
        .all(|c| c.kicks == vec![Kick { grain: 400, velocity: -0.2 }] && c.blocks.len() == 1));
    assert_eq!(plan.integration.method, Method::Rk4);
}
