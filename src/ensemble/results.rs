//! [`Results`]: what an ensemble run hands back in memory. Probe series are one dense
//! array indexed `[chain][probe][sample]` over shared sample times; energy, snapshots,
//! statistics and failures stay per chain, since a failed chain's series end early.

use serde::Serialize;

use crate::backend::BackendInfo;
use crate::integrate::Stats;
use crate::model::ChainSpec;
use crate::simulate::verify::Verification;
use crate::simulate::{ChainRecord, Failure, RunPlan};

/// A dense `[chain][probe][sample]` array of f64, row-major. Samples a chain did not
/// reach (it failed earlier) are NaN; [`ChainResult::samples`] says how many it has.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ProbeArray {
    shape: [usize; 3],
    data: Vec<f64>,
}

impl ProbeArray {
    /// An array of `shape` whose rows [`ProbeArray::set_series`] writes. Zeros, which the
    /// system maps only as rows are written ([`Results::assemble`]).
    fn zeroed(shape: [usize; 3]) -> ProbeArray {
        ProbeArray { shape, data: vec![0.0; shape.iter().product()] }
    }

    /// `[chains, probes, samples]`.
    pub fn shape(&self) -> [usize; 3] {
        self.shape
    }

    /// The values, `[chain][probe][sample]` row-major.
    pub fn as_slice(&self) -> &[f64] {
        &self.data
    }

    /// The values, `[chain][probe][sample]` row-major, handed over without a copy (the
    /// Python module's arrays take them so, where a copy would double a large run's
    /// memory at its end).
    pub fn into_vec(self) -> Vec<f64> {
        self.data
    }

    /// The series of probe `probe` (its index in [`Results::probes`]) of row `row`.
    pub fn series(&self, row: usize, probe: usize) -> &[f64] {
        let n = self.shape[2];
        &self.data[(row * self.shape[1] + probe) * n..][..n]
    }

    /// Writes the series of probe `probe` of row `row`: `values`, then NaN for the
    /// samples its chain did not reach.
    fn set_series(&mut self, row: usize, probe: usize, values: &[f64]) {
        let n = self.shape[2];
        let (recorded, unreached) =
            self.data[(row * self.shape[1] + probe) * n..][..n].split_at_mut(values.len());
        recorded.copy_from_slice(values);
        unreached.fill(f64::NAN);
    }
}

/// Where and when results were made.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Provenance {
    pub gchain_version: &'static str,
    pub git_commit: &'static str,
    pub backend: BackendInfo,
    pub wall_time_s: f64,
}

impl Provenance {
    pub fn new(backend: BackendInfo, wall_time_s: f64) -> Provenance {
        Provenance {
            gchain_version: env!("CARGO_PKG_VERSION"),
            git_commit: env!("GCHAIN_GIT_COMMIT"),
            backend,
            wall_time_s,
        }
    }
}

/// Everything but the probe series of one finished chain.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ChainResult {
    /// Index of the chain in the ensemble (and in [`Results::specs`]).
    pub chain: usize,
    /// Samples recorded: all of [`Results::t`] unless the chain failed.
    pub samples: usize,
    pub energy_times: Vec<f64>,
    /// Total energy relative to equilibrium at `energy_times`.
    pub energy: Vec<f64>,
    /// Work taken by dampers and drag since t = 0, at `energy_times` (zeros without).
    pub dissipated: Vec<f64>,
    /// Work done by the drive since t = 0, at `energy_times` (zeros without).
    pub work: Vec<f64>,
    /// `(time, v of every grain)` snapshots.
    pub snapshots: Vec<(f64, Vec<f64>)>,
    pub stats: Stats,
    pub failure: Option<Failure>,
}

impl ChainResult {
    pub fn is_complete(&self) -> bool {
        self.failure.is_none()
    }

    /// The energy balance's error, max_t |E(t) + W(t) - W_drive(t) - E(0)| relative to the
    /// run's energy scale, max(|E(0)|, max_t |W_drive(t)|) (absolute where that is 0), if
    /// energy was recorded; W and W_drive are zero for a conservative chain, where this is
    /// the energy drift. The drive's work enters the scale because a chain the drive alone
    /// moves starts with E(0) = 0, or rounding's worth of it.
    pub fn energy_drift(&self) -> Option<f64> {
        let e0 = *self.energy.first()?;
        let at = |i: usize| {
            self.dissipated.get(i).copied().unwrap_or(0.0) - self.work.get(i).copied().unwrap_or(0.0)
        };
        let drift = self.energy.iter().enumerate().map(|(i, x)| (x + at(i) - e0).abs()).fold(0.0, f64::max);
        let scale = self.work.iter().fold(e0.abs(), |m, w| m.max(w.abs()));
        Some(if scale != 0.0 { drift / scale } else { drift })
    }
}

/// The results of an ensemble run: for the finished chains (all of them, unless a
/// durable run was interrupted or sharded), in ensemble order.
#[derive(Clone, Debug, Serialize)]
pub struct Results {
    /// Every chain of the ensemble, finished or not.
    pub specs: Vec<ChainSpec>,
    /// The plan the chains ran under (f32 if an f64 plan fell back).
    pub plan: RunPlan,
    /// Sample times, shared by every chain and probe.
    pub t: Vec<f64>,
    /// Probe grain numbers (1-based), the middle axis of [`Results::v`].
    pub probes: Vec<usize>,
    /// Probe velocities, `[row][probe][sample]`; row `r` is chain `chains[r].chain`.
    pub v: ProbeArray,
    /// Probe displacements from equilibrium, laid out as `v`.
    pub psi: ProbeArray,
    /// The finished chains, one per row of `v` and `psi`.
    pub chains: Vec<ChainResult>,
    /// The cross-checks against the reference, when asked for.
    pub verification: Vec<Verification>,
    pub provenance: Provenance,
    /// What the choice of backend means for the user (not written to files).
    #[serde(skip)]
    pub notes: Vec<String>,
}

impl Results {
    /// Gathers `records` (by ensemble index, any subset) into dense arrays.
    pub fn assemble(
        specs: Vec<ChainSpec>,
        plan: RunPlan,
        mut records: Vec<ChainRecord>,
        provenance: Provenance,
    ) -> Results {
        records.sort_by_key(|r| r.chain);
        // Each series is freed once it is copied, and the longest record's times become
        // the shared ones, so that the results grow as the records shrink: a run's memory
        // at its end is about that of its records, not twice it.
        let samples: Vec<usize> = records.iter().map(|r| r.times.len()).collect();
        let longest = (0..records.len()).max_by_key(|&row| samples[row]);
        let t = longest.map(|row| std::mem::take(&mut records[row].times)).unwrap_or_default();
        let probes = plan.observation.probes.clone();
        let shape = [records.len(), probes.len(), t.len()];
        let (mut v, mut psi) = (ProbeArray::zeroed(shape), ProbeArray::zeroed(shape));
        let mut chains = Vec::with_capacity(records.len());
        for (row, mut r) in records.into_iter().enumerate() {
            let samples = samples[row];
            for p in 0..probes.len() {
                v.set_series(row, p, &std::mem::take(&mut r.probe_v[p]));
                psi.set_series(row, p, &std::mem::take(&mut r.probe_psi[p]));
            }
            chains.push(ChainResult {
                chain: r.chain,
                samples,
                energy_times: r.energy_times,
                energy: r.energy,
                dissipated: r.dissipated,
                work: r.work,
                snapshots: r.snapshots,
                stats: r.stats,
                failure: r.failure,
            });
        }
        Results {
            specs,
            plan,
            t,
            probes,
            v,
            psi,
            chains,
            verification: Vec::new(),
            provenance,
            notes: Vec::new(),
        }
    }

    /// Whether every finished chain ran to the end time.
    pub fn is_complete(&self) -> bool {
        self.chains.iter().all(ChainResult::is_complete)
    }

    /// Whether every verified chain passed (true when none was verified).
    pub fn verified(&self) -> bool {
        self.verification.iter().all(|v| v.pass)
    }

    /// The row of ensemble chain `chain`, if it finished.
    pub fn row_of(&self, chain: usize) -> Option<usize> {
        self.chains.binary_search_by_key(&chain, |c| c.chain).ok()
    }

    /// The recorded part of the velocity series of probe grain `grain` in row `row`.
    pub fn velocity(&self, row: usize, grain: usize) -> Option<&[f64]> {
        let p = self.probes.iter().position(|&g| g == grain)?;
        Some(&self.v.series(row, p)[..self.chains[row].samples])
    }

    /// Force evaluations of all finished chains.
    pub fn force_evaluations(&self) -> u64 {
        self.chains.iter().map(|c| c.stats.force_evaluations).sum()
    }
}
