//! Stable step sizes of the explicit fixed-step schemes.
//!
//! Linearised about a state, the chain is a mass-spring chain with contact stiffnesses
//! `k = p eta (delta + u)^(p-1)`. By Gershgorin's theorem its highest angular frequency
//! obeys `omega_max^2 <= max_j 2 (k_{j-1} + k_j) / m_j` (k_0 a top wall's contact when it
//! is driven in displacement, k_N the bottom wall's, else 0). Velocity Verlet is stable for
//! `omega dt < 2`, classical RK4 for `omega dt < 2.785` (its stability interval on the
//! imaginary axis is 2 sqrt 2).
//!
//! The compression `u` a contact reaches is estimated from the impulse (the chain's velocity
//! scale: its largest kick, or its drive's speed if larger): two grains of the lightest mass
//! meeting at `v_i` store their relative kinetic energy
//! `(m/2) v_i^2 / 2 = eta u^(p+1) / (p+1)`. For p > 1 the stiffness grows with
//! compression, so this bounds the dynamic stiffness of a pulse that does not focus.
//!
//! Damping adds a real part to the eigenvalues: `gamma omega^2` for the hertz law (it
//! scales the stiffness), `2 c / m` for a linear dashpot, `zeta / m` for drag. Adding it
//! to `omega` keeps the bound conservative for the lightly damped chains of interest.

use crate::integrate::Method;
use crate::model::Chain;

/// An upper bound on the chain's highest angular frequency during the run.
pub fn max_angular_frequency(chain: &Chain) -> f64 {
    let p = chain.spec.exponent;
    let top_eta = chain.top.map_or(0.0, |top| top.eta);
    let eta_max = chain.eta.iter().cloned().fold(chain.spec.eta.max(top_eta), f64::max);
    let m_min = chain.mass.iter().cloned().fold(f64::INFINITY, f64::min);
    let v = chain.velocity_scale();
    let kick = ((p + 1.0) * 0.5 * m_min * v * v / (2.0 * eta_max)).powf(1.0 / (p + 1.0));
    let spring = |eta: f64, delta: f64| p * eta * (delta + kick).powf(p - 1.0);
    let stiffness = |k: usize| spring(chain.eta[k], chain.delta[k]);
    // A top wall driven in displacement presses on grain 1 through a contact of its own.
    let top = chain.top.map_or(0.0, |top| spring(top.eta, top.delta));
    let n = chain.grains();
    let mut omega2: f64 = 0.0;
    for j in 0..n {
        let above = if j > 0 { stiffness(j - 1) } else { top };
        let below = if j + 1 < n || chain.has_wall() { stiffness(j) } else { 0.0 };
        omega2 = omega2.max(2.0 * (above + below) / chain.mass[j]);
    }
    let omega = omega2.sqrt();
    let d = &chain.spec.damping;
    let damping = match d.law {
        crate::model::DampingLaw::Hertz => d.coefficient * omega2,
        crate::model::DampingLaw::Linear => 4.0 * d.coefficient / m_min,
    };
    omega + damping + d.drag / m_min
}

/// The largest stable step of a fixed-step `method`, or `None` for adaptive ones.
pub fn stable_dt_limit(chain: &Chain, method: Method) -> Option<f64> {
    let bound = match method {
        Method::Verlet => 2.0,
        Method::Rk4 => 2.0 * std::f64::consts::SQRT_2,
        Method::Bs => return None,
    };
    Some(bound / max_angular_frequency(chain))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::ChainSpec;

    #[test]
    fn paper_step_is_stable_for_the_default_chain() {
        let chain = Chain::new(&ChainSpec::default()).unwrap();
        let limit = stable_dt_limit(&chain, Method::Verlet).unwrap();
        assert!(limit > 1e-3 && limit < 1e-2, "limit {limit}");
    }

    #[test]
    fn a_fast_drive_lowers_the_limit_as_a_kick_of_its_speed_would() {
        use crate::model::{Drive, DriveKind, End, Signal};
        let rest = ChainSpec { impulse: 0.0, ..ChainSpec::default() };
        let signal = Signal::Sine { amplitude: 0.1, frequency: 10.0 / (2.0 * std::f64::consts::PI) };
        let drive = Drive { end: End::Top, kind: DriveKind::Displacement, signal };
        let driven = ChainSpec { drive: Some(drive), precompression: 1.0, ..rest.clone() };
        let kicked = ChainSpec { impulse: 1.0, precompression: 1.0, ..rest };
        let limit = |spec: &ChainSpec| stable_dt_limit(&Chain::new(spec).unwrap(), Method::Verlet).unwrap();
        let at_rest = ChainSpec { drive: None, ..driven.clone() };
        // The wall's largest speed is 0.1 x 10 = 1: the bound of a kick of 1.
        assert!(limit(&driven) < limit(&at_rest), "{} vs {}", limit(&driven), limit(&at_rest));
        assert!((limit(&driven) - limit(&kicked)).abs() <= 1e-12 * limit(&kicked));
    }

    #[test]
    fn a_displacement_driven_top_wall_stiffens_the_first_grain() {
        use crate::model::{Drive, DriveKind, End, Impurities, Signal};
        // The first grain the lightest, so that its springs set the bound: a wall driven
        // in displacement adds the contact above it, as stiff as the one below (both carry
        // about F0), and the highest frequency grows by about sqrt 2.
        let light_top = ChainSpec {
            impurities: Impurities { depth: 1, count: 1, mass: 0.01 },
            precompression: 1.0,
            gravity: 0.0,
            ..ChainSpec::default()
        };
        let signal = Signal::Sine { amplitude: 1e-6, frequency: 1.0 };
        let drive = Drive { end: End::Top, kind: DriveKind::Displacement, signal };
        let driven = ChainSpec { drive: Some(drive), ..light_top.clone() };
        let omega = |spec: &ChainSpec| max_angular_frequency(&Chain::new(spec).unwrap());
        let ratio = omega(&driven) / omega(&light_top);
        assert!((ratio - std::f64::consts::SQRT_2).abs() < 0.02, "ratio {ratio}");
    }
}
