//! The vector-dispatched CPU path (`FixedStep::advance`) matches the baseline scalar
//! step functions bit for bit.

mod common;

use gchain::integrate::{FixedStep, Rk4, State, Verlet};
use gchain::model::ChainSpec;
use gchain::Real;

fn compare<T: Real>() {
    let spec = ChainSpec { grains: 777, impulse: 2.0, ..ChainSpec::default() };
    let chain = common::chain(&spec);
    let c = chain.constants::<T>();
    let (psi, v) = chain.initial_state::<T>();
    let start = State { psi, v };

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
    let (mut a, mut b) = (State { psi: psi.clone(), v: v.clone() }, State { psi, v });
    Verlet::new(&c, &a, 1e-3).advance(&c, &mut a, 2000);
    let mut acc = vec![0.0; chain.grains()];
    gchain::throughput::plain_verlet_steps(&c, &mut b, &mut acc, 1e-3, 2000);
    assert_eq!(a, b, "the benchmark baseline integrates a different step");
}
