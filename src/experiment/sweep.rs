//! Scattering sweeps: the cartesian product of the parameter lists, each point sized by
//! [`ScatterSetup`], run as [`Ensemble`]s on a [`Backend`] (chains sharing an end time and
//! probe run together, impurity-free twins beside their chains) and measured into a
//! [`ScatterTable`]. [`ResolvedConfig`] is a sweep's canonical form (`sweep.toml`).

use std::collections::BTreeMap;
use std::sync::atomic::AtomicBool;

use serde::Serialize;

use crate::backend::{Backend, BackendChoice, Chosen};
use crate::ensemble::Ensemble;
use crate::error::{Error, Result};
use crate::experiment::scatter::{
    separate_raw, separate_twin, ScatterPoint, ScatterRow, ScatterSetup, Separation,
};
use crate::model::{Chain, ChainSpec};
use crate::progress::Watch;
use crate::simulate::{Integration, Observation, RunPlan};

/// Most parameter sets one sweep may hold.
pub const MAX_POINTS: usize = 10_000_000;

/// Names of the sweep axes, as in sweep files and `zip` groups.
pub const AXES: [&str; 6] =
    ["exponent", "impurity_count", "impurity_mass", "probe_distance", "impulse", "impurity_depth"];

/// A sweep: lists of parameters and how to run and measure them.
#[derive(Clone, Debug, Serialize)]
pub struct Sweep {
    /// Grain numbers of the impurity block's centre (d_imp).
    pub impurity_depth: Vec<usize>,
    /// Probe distances d above the impurity centre (probe grain d_imp - d).
    pub probe_distance: Vec<usize>,
    /// Initial velocities v_i of the kicked grain.
    pub impulse: Vec<f64>,
    pub impurity_mass: Vec<f64>,
    pub impurity_count: Vec<usize>,
    pub exponent: Vec<f64>,
    /// Groups of axes (names from [`AXES`]) that vary together instead of spanning a
    /// product; the axes of a group have equal lengths.
    pub zip: Vec<Vec<String>>,
    pub separation: Separation,
    /// Chain length and end time; `None` chooses them from the physics.
    pub grains: Option<usize>,
    pub t_end: Option<f64>,
    /// Peak threshold as a fraction of the window's largest magnitude.
    pub noise: f64,
    /// Everything else about the chains (eta, gravity, grain mass, bottom).
    pub base: ChainSpec,
    /// Scheme, precision and step; `t_end` is set per point.
    pub integration: Integration,
    pub sample_dt: f64,
}

impl Default for Sweep {
    /// The paper's Fig. 2(a) sweep: d = 200, v_i = 1, five impurities of mass 0.1 at
    /// d_imp = 300, 400, ..., 1100.
    fn default() -> Sweep {
        Sweep {
            impurity_depth: (3..=11).map(|k| 100 * k).collect(),
            probe_distance: vec![200],
            impulse: vec![1.0],
            impurity_mass: vec![0.1],
            impurity_count: vec![5],
            exponent: vec![1.5],
            zip: vec![],
            separation: Separation::Twin,
            grains: None,
            t_end: None,
            noise: 0.05,
            base: ChainSpec::default(),
            integration: Integration::default(),
            sample_dt: 0.005,
        }
    }
}

/// The probe series behind one point's row.
#[derive(Clone, Debug)]
pub struct PointSeries {
    pub times: Vec<f64>,
    pub with_impurities: Vec<f64>,
    pub twin: Option<Vec<f64>>,
}

/// What a sweep measured: one row per point, and the series behind each (empty when
/// the table was read back from a scatter.csv).
#[derive(Clone, Debug, Default)]
pub struct ScatterTable {
    pub rows: Vec<ScatterRow>,
    pub series: Vec<PointSeries>,
}

/// One finished point: its index in the sweep, its row and its series.
pub type Measured = (usize, ScatterRow, PointSeries);

impl Sweep {
    /// Every point of the sweep, in a fixed order: the product over axes (and zipped
    /// groups) in the order of [`AXES`], the last fastest.
    pub fn points(&self) -> Result<Vec<ScatterPoint>> {
        if !(self.noise > 0.0 && self.noise < 1.0) {
            return Err(Error::invalid("noise", format!("must lie in (0, 1), got {}", self.noise)));
        }
        if self.impurity_count.contains(&0) {
            return Err(Error::invalid("impurity-count", "a scattering run needs at least one impurity"));
        }
        if let Some(v) = self.impulse.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
            // Grain 1 kicked up, or not at all, sends no pulse down to time the windows by.
            return Err(Error::invalid(
                "impulse",
                format!("a scattering point needs a kick into the chain, v_i > 0 (the reproduction sweeps 0.01 to 20), got {v}"),
            ));
        }
        Ok(self
            .combinations()?
            .into_iter()
            .map(|i| ScatterPoint {
                exponent: self.exponent[i[0]],
                impurity_count: self.impurity_count[i[1]],
                impurity_mass: self.impurity_mass[i[2]],
                probe_distance: self.probe_distance[i[3]],
                impulse: self.impulse[i[4]],
                impurity_depth: self.impurity_depth[i[5]],
            })
            .collect())
    }

    /// The points' indices into the axes, in the order of [`AXES`]: the product of the
    /// axes and zipped groups, whatever their values; errors name the axis or `zip`.
    pub fn combinations(&self) -> Result<Vec<Vec<usize>>> {
        let lens = [
            self.exponent.len(),
            self.impurity_count.len(),
            self.impurity_mass.len(),
            self.probe_distance.len(),
            self.impulse.len(),
            self.impurity_depth.len(),
        ];
        crate::axes::product(&lens, &AXES, &self.zip, MAX_POINTS).map_err(|(k, why)| Error::invalid(&k, why))
    }

    /// Sizes every point; errors name the offending parameter.
    pub fn setups(&self) -> Result<Vec<ScatterSetup>> {
        self.points()?
            .into_iter()
            .map(|p| ScatterSetup::new(p, &self.base, self.grains, self.t_end))
            .collect()
    }

    fn plan(&self, t_end: f64, probe: usize) -> RunPlan {
        RunPlan {
            integration: Integration { t_end, ..self.integration.clone() },
            observation: Observation {
                probes: vec![probe],
                sample_dt: self.sample_dt,
                snapshot_times: vec![],
                energy_dt: None,
            },
        }
    }

    /// Opens the backend for `choice`, checking that it can run every chain of the sweep
    /// (and that the step is stable for each) before anything runs.
    pub fn choose_backend(&self, choice: BackendChoice, adapter: Option<&str>) -> Result<Chosen> {
        let chains: Vec<Chain> = self.setups()?.iter().map(|s| Chain::new(&s.spec)).collect::<Result<_>>()?;
        let mut plan = RunPlan { integration: self.integration.clone(), ..RunPlan::default() };
        plan.observation.sample_dt = self.sample_dt;
        plan.validate()?;
        for c in &chains {
            plan.validate_for_stability(c)?;
        }
        Backend::choose(choice, adapter, false, &chains, &mut plan)
    }

    /// Runs the whole sweep on `backend`; once `stop` is set, it ends soon with
    /// [`Error::Interrupted`].
    pub fn run(&self, backend: &Backend, stop: Option<&AtomicBool>) -> Result<ScatterTable> {
        let setups = self.setups()?;
        let all: Vec<usize> = (0..setups.len()).collect();
        let mut found: Vec<Option<(ScatterRow, PointSeries)>> = vec![None; setups.len()];
        let watch = Watch { stop, under_way: None };
        for group in self.groups(&setups, &all) {
            for (i, row, series) in self.run_group(backend, &setups, &group, watch)? {
                found[i] = Some((row, series));
            }
        }
        let (rows, series) = found.into_iter().map(|x| x.expect("every point ran")).unzip();
        Ok(ScatterTable { rows, series })
    }

    /// The points `indices` of `setups` in groups that run as one ensemble: those
    /// sharing an end time and a probe.
    pub fn groups(&self, setups: &[ScatterSetup], indices: &[usize]) -> Vec<Vec<usize>> {
        let mut groups: BTreeMap<(u64, usize), Vec<usize>> = BTreeMap::new();
        for &i in indices {
            let s = &setups[i];
            groups.entry((s.t_end.to_bits(), s.probe)).or_default().push(i);
        }
        groups.into_values().collect()
    }

    /// Runs one group of points (of [`Sweep::groups`]) as an ensemble watched by `watch`,
    /// each chain with its impurity-free twin beside it for the twin separation, and
    /// measures them. A count in `watch` is told how many chains a point runs as.
    pub fn run_group(
        &self,
        backend: &Backend,
        setups: &[ScatterSetup],
        group: &[usize],
        watch: Watch<'_>,
    ) -> Result<Vec<Measured>> {
        let twin = self.separation == Separation::Twin;
        let first = &setups[group[0]];
        let plan = self.plan(first.t_end, first.probe);
        let mut specs: Vec<ChainSpec> = Vec::new();
        for &i in group {
            specs.push(setups[i].spec.clone());
            if twin {
                specs.push(setups[i].twin());
            }
        }
        log::info!(
            "scatter group: {} chain(s), probe {}, t_end {:.2}",
            specs.len(),
            first.probe,
            first.t_end
        );
        if let Some(under_way) = watch.under_way {
            under_way.set_chains_per_item(if twin { 2 } else { 1 });
        }
        let results = Ensemble::of_chains(specs).plan(plan).run_watched(backend, watch)?;
        if let Some(bad) = results.chains.iter().find(|c| !c.is_complete()) {
            let f = bad.failure.as_ref().expect("incomplete chains carry their failure");
            return Err(Error::NonFinite {
                chain: bad.chain,
                time: f.time,
                grain: f.grain,
                what: f.what.clone(),
            });
        }
        let per = if twin { 2 } else { 1 };
        Ok(group
            .iter()
            .enumerate()
            .map(|(k, &i)| {
                let series = PointSeries {
                    times: results.t.clone(),
                    with_impurities: results.v.series(per * k, 0).to_vec(),
                    twin: twin.then(|| results.v.series(per * k + 1, 0).to_vec()),
                };
                (i, self.measure(&setups[i], &series), series)
            })
            .collect())
    }

    /// The row of one point from its probe series.
    pub fn measure(&self, setup: &ScatterSetup, s: &PointSeries) -> ScatterRow {
        let separated = match &s.twin {
            Some(tw) => separate_twin(&s.times, &s.with_impurities, tw, self.noise),
            None => {
                let width = 0.05 * (setup.t_ref - setup.t_inc) + 5.0 * self.sample_dt;
                separate_raw(&s.times, &s.with_impurities, setup.t_split, width, self.noise)
            }
        };
        ScatterRow::new(setup, self.separation, separated)
    }
}

/// The fully expanded configuration of a sweep: what a run writes next to its results
/// (`sweep.toml`); its TOML's hash (in the manifest) recognises the folder's own
/// results. It parses back as a sweep file.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct ResolvedConfig {
    pub sweep: ResolvedAxes,
    pub chain: ResolvedChain,
    pub measure: ResolvedMeasure,
    pub integrator: ResolvedIntegrator,
    /// Absent for the paper's chains, so their folders keep their config hashes.
    #[serde(skip_serializing_if = "ResolvedGeneral::is_empty")]
    pub general: ResolvedGeneral,
}

/// The general-chain parts of a sweep's chains, as a sweep file's `[general]` reads them.
#[derive(Clone, Debug, Default, Serialize, PartialEq)]
pub struct ResolvedGeneral {
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub kick: Vec<String>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub impurity_block: Vec<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub taper: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub decoration: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub disorder: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub disorder_seed: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub disorder_of: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub disorder_law: Option<String>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub profile: Vec<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub precompression: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub damping: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub damping_law: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub drag: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub drive: Option<String>,
}

impl ResolvedGeneral {
    pub fn is_empty(&self) -> bool {
        *self == ResolvedGeneral::default()
    }

    /// What of `base` differs from the paper's chain.
    pub fn of(base: &ChainSpec) -> ResolvedGeneral {
        let p = &base.profile;
        let d = &base.damping;
        let some = |x: f64, default: f64| (x != default).then_some(x);
        let disordered = !p.disorder.is_none();
        ResolvedGeneral {
            kick: base.kicks.iter().map(|k| k.to_string()).collect(),
            impurity_block: base.blocks.iter().map(|b| b.to_string()).collect(),
            taper: some(p.taper, 0.0),
            decoration: some(p.decoration, 1.0),
            disorder: some(p.disorder.spread, 0.0),
            disorder_seed: disordered.then_some(p.disorder.seed as f64),
            disorder_of: disordered.then(|| format!("{:?}", p.disorder.of).to_lowercase()),
            disorder_law: disordered.then(|| format!("{:?}", p.disorder.law).to_lowercase()),
            profile: p.listed.iter().map(|l| l.source.clone()).collect(),
            precompression: some(base.precompression, 0.0),
            damping: some(d.coefficient, 0.0),
            damping_law: (d.coefficient != 0.0).then(|| d.law.name().to_string()),
            drag: some(d.drag, 0.0),
            drive: base.drive.as_ref().map(|d| d.to_string()),
        }
    }
}

#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct ResolvedAxes {
    pub impurity_depth: Vec<f64>,
    pub probe_distance: Vec<f64>,
    pub impulse: Vec<f64>,
    pub impurity_mass: Vec<f64>,
    pub impurity_count: Vec<f64>,
    pub exponent: Vec<f64>,
    pub zip: Vec<Vec<String>>,
}

#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct ResolvedChain {
    pub eta: f64,
    pub gravity: f64,
    pub grain_mass: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub grains: Option<i64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub t_end: Option<f64>,
}

#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct ResolvedMeasure {
    pub separation: String,
    pub noise: f64,
    pub sample_dt: f64,
}

#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct ResolvedIntegrator {
    pub method: String,
    pub dt: f64,
    pub precision: String,
    pub forces: String,
}

impl ResolvedConfig {
    pub fn of(s: &Sweep) -> ResolvedConfig {
        let f = |v: &[usize]| v.iter().map(|&x| x as f64).collect();
        ResolvedConfig {
            sweep: ResolvedAxes {
                impurity_depth: f(&s.impurity_depth),
                probe_distance: f(&s.probe_distance),
                impulse: s.impulse.clone(),
                impurity_mass: s.impurity_mass.clone(),
                impurity_count: f(&s.impurity_count),
                exponent: s.exponent.clone(),
                zip: s.zip.clone(),
            },
            chain: ResolvedChain {
                eta: s.base.eta,
                gravity: s.base.gravity,
                grain_mass: s.base.grain_mass,
                grains: s.grains.map(|n| n as i64),
                t_end: s.t_end,
            },
            measure: ResolvedMeasure {
                separation: s.separation.name().into(),
                noise: s.noise,
                sample_dt: s.sample_dt,
            },
            integrator: ResolvedIntegrator {
                method: s.integration.method.name().into(),
                dt: s.integration.dt,
                precision: s.integration.precision.name().into(),
                forces: s.integration.forces.name().into(),
            },
            general: ResolvedGeneral::of(&s.base),
        }
    }

    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("the resolved configuration serialises")
    }
}
