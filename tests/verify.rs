//! The cross-check itself: a correct fixed-step result passes, a corrupted one fails.

mod common;

use common::*;
use gchain::integrate::Method;
use gchain::model::ChainSpec;
use gchain::simulate::cpu;
use gchain::simulate::verify::{pick_chains, verify_chain};
use gchain::Precision;

#[test]
fn verification_passes_a_correct_result_and_fails_a_corrupted_one() {
    let spec = ChainSpec { impulse: 1.0, ..ChainSpec::default() };
    let plan = with_precision(plan(Method::Verlet, 1e-3, 4.0, vec![50, 150], 0.01), Precision::F32);
    let chains = cpu::prepare(std::slice::from_ref(&spec), &plan).unwrap();
    let good = cpu::run_chain(&chains[0], &plan, 0);
    let v = verify_chain(&chains[0], &plan, &good);
    assert!(v.pass && v.probes_compared == 2, "{v:?}");
    let mut bad = good.clone();
    let peak = bad.probe_v[1].iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let mid = bad.probe_v[1].len() / 2;
    bad.probe_v[1][mid] += 0.05 * peak;
    let v = verify_chain(&chains[0], &plan, &bad);
    assert!(!v.pass && v.deviation >= 0.05, "a 5% error must fail: {v:?}");
}

/// A probe the pulse has not reached holds only the precursor, whose relative error means
/// nothing: it is left out, and a chain with no other probe cannot pass.
#[test]
fn verification_leaves_out_probes_the_pulse_has_not_reached_and_fails_without_any() {
    let spec = ChainSpec { impulse: 1.0, ..ChainSpec::default() };
    for (probes, compared) in [(vec![50, 900], 1), (vec![900], 0)] {
        let plan = with_precision(plan(Method::Verlet, 1e-3, 2.0, probes.clone(), 0.01), Precision::F32);
        let chains = cpu::prepare(std::slice::from_ref(&spec), &plan).unwrap();
        let run = cpu::run_chain(&chains[0], &plan, 0);
        let v = verify_chain(&chains[0], &plan, &run);
        assert_eq!(v.probes_compared, compared, "probes {probes:?}: {v:?}");
        assert_eq!(v.pass, compared > 0, "probes {probes:?}: {v:?}");
    }
}

#[test]
fn picks_cover_first_last_strongest_and_longest() {
    let specs: Vec<ChainSpec> = (0..10)
        .map(|i| ChainSpec {
            grains: if i == 4 { 2000 } else { 1000 },
            impulse: if i == 6 { 9.0 } else { 1.0 },
            ..ChainSpec::default()
        })
        .collect();
    let chains: Vec<_> = specs.iter().map(chain).collect();
    let picks = pick_chains(&chains, 5);
    for c in [0, 9, 6, 4] {
        assert!(picks.contains(&c), "{picks:?} lacks {c}");
    }
    assert_eq!(picks.len(), 5);
}
