//! [`ChainRecord`]: what a run keeps of one chain, and the energy it keeps of a state.

use serde::{Deserialize, Serialize};

use crate::integrate::Stats;
use crate::model::energy::total_energy;
use crate::model::Chain;
use crate::real::Real;

/// The energy a record keeps of a state ([`total_energy`]), in the widest vectors the
/// processor has: its passes over the contacts are hot loops too, one every `energy_dt`.
pub fn recorded_energy<T: Real>(chain: &Chain, psi: &[T], v: &[T], t: f64) -> f64 {
    let mut e = 0.0;
    crate::integrate::simd::dispatch!(true, e = total_energy(chain, psi, v, t));
    e
}

/// Why a chain's record stops before the end time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Failure {
    pub time: f64,
    /// The grain (1-based) whose state failed first, or 0 when the failure is not one
    /// grain's (a Bulirsch-Stoer step-size underflow).
    pub grain: usize,
    /// What went wrong, and the cure.
    pub what: String,
}

impl Failure {
    /// A blow-up: the state of grain `grain` (1-based) became NaN or infinite by `time`;
    /// `seen` says where it was noticed, if anywhere particular.
    pub fn blow_up(time: f64, grain: usize, seen: &str) -> Failure {
        Failure {
            time,
            grain,
            what: format!(
                "displacement or velocity became NaN or infinite{seen}; reduce --dt or check the parameters"
            ),
        }
    }
}

/// Observations of one chain of an ensemble.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct ChainRecord {
    /// Index of the chain in the ensemble (0-based).
    pub chain: usize,
    /// Sample times (shared by all probes and the energy series).
    pub times: Vec<f64>,
    /// Probe grain numbers (1-based), in the plan's order.
    pub probes: Vec<usize>,
    /// `probe_v[p][s]`: velocity of probe `p` at sample `s`.
    pub probe_v: Vec<Vec<f64>>,
    /// `probe_psi[p][s]`: displacement of probe `p` at sample `s`.
    pub probe_psi: Vec<Vec<f64>>,
    /// Times of the energy series.
    pub energy_times: Vec<f64>,
    /// Total energy relative to equilibrium at `energy_times`.
    pub energy: Vec<f64>,
    /// Work W taken by dampers and drag since t = 0, at `energy_times`.
    #[serde(default)]
    pub dissipated: Vec<f64>,
    /// Work done by the drive since t = 0, at `energy_times`.
    #[serde(default)]
    pub work: Vec<f64>,
    /// `(time, v of every grain)` snapshots.
    pub snapshots: Vec<(f64, Vec<f64>)>,
    pub stats: Stats,
    /// Set when the integration stopped early; the series above end there.
    pub failure: Option<Failure>,
}

impl ChainRecord {
    pub fn new(chain: usize, probes: &[usize]) -> ChainRecord {
        ChainRecord {
            chain,
            probes: probes.to_vec(),
            probe_v: vec![Vec::new(); probes.len()],
            probe_psi: vec![Vec::new(); probes.len()],
            ..ChainRecord::default()
        }
    }

    pub fn is_complete(&self) -> bool {
        self.failure.is_none()
    }

    /// The velocity series of probe grain `grain`, if it was probed.
    pub fn velocity_of(&self, grain: usize) -> Option<&[f64]> {
        self.probes.iter().position(|&g| g == grain).map(|i| self.probe_v[i].as_slice())
    }
}
