//! Cross-checking fixed-step results (typically from the GPU) against the CPU's adaptive
//! Bulirsch-Stoer reference.
//!
//! For each chosen chain the deviation of its probe velocities from the reference,
//! relative to each probe's peak, is set beside what the scheme itself must show at that
//! step: the same scheme run by the CPU in the same precision (its truncation error plus
//! that precision's rounding). A result passes when its deviation is within 1.5 times that
//! expectation (plus a few ulps of the probe peak). Probes the pulse has not reached
//! (peak below 1e-3 of the largest probe peak or of the impulse) are left out: their
//! relative error is the ratio of two precursors and means nothing. A chain none of whose
//! probes the pulse reached cannot be verified, and does not pass. (The pulse's velocity
//! falls off only as depth^(-1/4), PHYSICS.md: about 0.1 of the impulse at depth 5000.)

use serde::Serialize;

use crate::integrate::Method;
use crate::model::Chain;
use crate::real::{max_abs, Precision};
use crate::simulate::cpu;
use crate::simulate::plan::RunPlan;
use crate::simulate::record::ChainRecord;

/// Tightness of the reference relative to the expected truncation error.
pub const REFERENCE_RTOL: f64 = 1e-11;

/// A probe counts as reached by the pulse when its peak velocity is at least this
/// fraction of the impulse (and of the largest probe peak).
pub const PULSE_FLOOR: f64 = 1e-3;

/// How one chain's result compares with the reference.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Verification {
    pub chain: usize,
    /// max over reached probes of max_t |v - v_ref| / max_t |v_ref|.
    pub deviation: f64,
    /// The same for the CPU run of the same scheme in the same precision.
    pub expected: f64,
    /// The same for the CPU run of the same scheme in f64 (truncation error alone).
    pub truncation: f64,
    pub allowed: f64,
    /// Probes the pulse reached; with none the chain cannot be verified and fails.
    pub probes_compared: usize,
    pub pass: bool,
}

/// Up to `k` chains worth checking: the first, the last, the strongest impulse, the
/// longest chain, then evenly spread others.
pub fn pick_chains(chains: &[Chain], k: usize) -> Vec<usize> {
    let n = chains.len();
    let mut picks: Vec<usize> = Vec::new();
    // Each chain's scale once (a sampled drive's is a pass over its samples), not per comparison.
    let strongest =
        (0..n).map(|i| (i, chains[i].velocity_scale())).max_by(|a, b| a.1.total_cmp(&b.1)).map(|(i, _)| i);
    let longest = (0..n).max_by_key(|&i| chains[i].grains());
    for c in [Some(0), n.checked_sub(1), strongest, longest].into_iter().flatten() {
        if picks.len() < k && !picks.contains(&c) {
            picks.push(c);
        }
    }
    let mut i = 1;
    while picks.len() < k.min(n) {
        let c = i * n / (k + 1);
        if !picks.contains(&c) {
            picks.push(c);
        }
        i += 1;
        if i > 4 * k + n {
            break;
        }
    }
    picks
}

/// The largest relative deviation of `a` from `reference` over the probes the pulse
/// reached (peak at least `floor` and 1e-3 of the largest), and how many those are.
fn deviation(a: &ChainRecord, reference: &ChainRecord, floor: f64) -> (f64, usize) {
    let largest = reference.probe_v.iter().map(|v| max_abs(v)).fold(0.0, f64::max);
    let reached = (1e-3 * largest).max(floor);
    let mut worst: f64 = 0.0;
    let mut compared = 0;
    let len = a.times.len().min(reference.times.len());
    for (x, r) in a.probe_v.iter().zip(&reference.probe_v) {
        let p = max_abs(r);
        if p < reached || p == 0.0 {
            continue;
        }
        compared += 1;
        let d = x[..len].iter().zip(&r[..len]).map(|(x, r)| (x - r).abs()).fold(0.0, f64::max);
        worst = worst.max(if d.is_nan() { f64::INFINITY } else { d / p });
    }
    (worst, compared)
}

/// Checks `record` (chain `chain` of the ensemble, run under `plan`) against the CPU.
pub fn verify_chain(chain: &Chain, plan: &RunPlan, record: &ChainRecord) -> Verification {
    let mut reference_plan = plan.clone();
    reference_plan.integration.method = Method::Bs;
    reference_plan.integration.precision = Precision::F64;
    reference_plan.integration.rtol = REFERENCE_RTOL;
    reference_plan.integration.atol = None;
    reference_plan.observation.snapshot_times.clear();
    reference_plan.observation.energy_dt = None;
    let mut twin_plan = plan.clone();
    twin_plan.observation.snapshot_times.clear();
    twin_plan.observation.energy_dt = None;
    let reference = cpu::run_chain(chain, &reference_plan, record.chain);
    let twin = cpu::run_chain(chain, &twin_plan, record.chain);
    twin_plan.integration.precision = Precision::F64;
    let twin64 = cpu::run_chain(chain, &twin_plan, record.chain);
    let floor = PULSE_FLOOR * chain.velocity_scale();
    let (dev, compared) = deviation(record, &reference, floor);
    let (expected, _) = deviation(&twin, &reference, floor);
    let (truncation, _) = deviation(&twin64, &reference, floor);
    let allowed = 1.5 * expected + 16.0 * plan.integration.precision.epsilon();
    Verification {
        chain: record.chain,
        deviation: dev,
        expected,
        truncation,
        allowed,
        probes_compared: compared,
        pass: record.is_complete() && compared > 0 && dev <= allowed,
    }
}
