//! Scattering sweeps: the cartesian product of the parameter lists, each point sized by
//! [`ScatterSetup`], run as ensembles on a [`Backend`] (chains sharing an end time and
//! probe run together, impurity-free twins beside their chains) and measured.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::experiment::scatter::{
    separate_raw, separate_twin, ScatterPoint, ScatterRow, ScatterSetup, Separation,
};
use crate::model::{Chain, ChainSpec};
use crate::simulate::{cpu, Integration, Observation, RunPlan};

/// A sweep: lists of parameters and how to run and measure them.
#[derive(Clone, Debug, Serialize)]
pub struct Sweep {
    pub d_imp: Vec<usize>,
    pub d: Vec<usize>,
    pub v_i: Vec<f64>,
    pub m_imp: Vec<f64>,
    pub n_imp: Vec<usize>,
    pub exponent: Vec<f64>,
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
            d_imp: (3..=11).map(|k| 100 * k).collect(),
            d: vec![200],
            v_i: vec![1.0],
            m_imp: vec![0.1],
            n_imp: vec![5],
            exponent: vec![1.5],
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

/// Series of one point, kept for figures.
#[derive(Clone, Debug)]
pub struct PointSeries {
    pub times: Vec<f64>,
    pub with_impurities: Vec<f64>,
    pub twin: Option<Vec<f64>>,
}

/// A finished sweep.
pub struct SweepOutput {
    pub setups: Vec<ScatterSetup>,
    pub rows: Vec<ScatterRow>,
    pub series: Vec<PointSeries>,
}

impl Sweep {
    /// Every point of the sweep, in a fixed order (exponent, n_imp, m_imp, d, v_i, d_imp; last fastest).
    pub fn points(&self) -> Result<Vec<ScatterPoint>> {
        for (name, empty) in [
            ("impurity-depth", self.d_imp.is_empty()),
            ("probe-distance", self.d.is_empty()),
            ("impulse", self.v_i.is_empty()),
            ("impurity-mass", self.m_imp.is_empty()),
            ("impurity-count", self.n_imp.is_empty()),
            ("exponent", self.exponent.is_empty()),
        ] {
            if empty {
                return Err(Error::invalid(name, "the list is empty; give at least one value"));
            }
        }
        if !(self.noise > 0.0 && self.noise < 1.0) {
            return Err(Error::invalid("noise", format!("must lie in (0, 1), got {}", self.noise)));
        }
        let mut out = Vec::new();
        for &exponent in &self.exponent {
            for &n_imp in &self.n_imp {
                if n_imp == 0 {
                    return Err(Error::invalid(
                        "impurity-count",
                        "a scattering run needs at least one impurity",
                    ));
                }
                for &m_imp in &self.m_imp {
                    for &d in &self.d {
                        for &v_i in &self.v_i {
                            for &d_imp in &self.d_imp {
                                out.push(ScatterPoint { d_imp, d, v_i, m_imp, n_imp, exponent });
                            }
                        }
                    }
                }
            }
        }
        Ok(out)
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

    /// Runs the sweep on `backend`, reporting progress on stderr.
    pub fn run(&self, backend: &Backend) -> Result<SweepOutput> {
        let setups = self.setups()?;
        let twin = self.separation == Separation::Twin;
        // Group points that share (t_end, probe): one ensemble each.
        let mut groups: BTreeMap<(u64, usize), Vec<usize>> = BTreeMap::new();
        for (i, s) in setups.iter().enumerate() {
            groups.entry((s.t_end.to_bits(), s.probe)).or_default().push(i);
        }
        let mut series: Vec<Option<PointSeries>> = vec![None; setups.len()];
        let total = groups.len();
        for (g, ((t_end, probe), members)) in groups.into_iter().enumerate() {
            let plan = self.plan(f64::from_bits(t_end), probe);
            let mut specs: Vec<ChainSpec> = Vec::new();
            for &i in &members {
                specs.push(setups[i].spec.clone());
                if twin {
                    specs.push(setups[i].twin());
                }
            }
            let chains: Vec<Chain> = cpu::prepare(&specs, &plan)?;
            eprintln!(
                "gchain: scatter group {}/{}: {} chain(s), probe {}, t_end {:.2}",
                g + 1,
                total,
                chains.len(),
                probe,
                plan.integration.t_end
            );
            let records = backend.run(&chains, &plan)?;
            if let Some(bad) = records.iter().find(|r| !r.is_complete()) {
                let f = bad.failure.as_ref().expect("incomplete records carry their failure");
                return Err(Error::NonFinite {
                    chain: bad.chain,
                    time: f.time,
                    grain: f.grain,
                    what: f.what.clone(),
                });
            }
            let per = if twin { 2 } else { 1 };
            for (k, &i) in members.iter().enumerate() {
                let r = &records[per * k];
                series[i] = Some(PointSeries {
                    times: r.times.clone(),
                    with_impurities: r.probe_v[0].clone(),
                    twin: twin.then(|| records[per * k + 1].probe_v[0].clone()),
                });
            }
        }
        let series: Vec<PointSeries> = series.into_iter().map(|s| s.expect("every point ran")).collect();
        let rows = setups
            .iter()
            .zip(&series)
            .map(|(setup, s)| {
                let separated = match &s.twin {
                    Some(tw) => separate_twin(&s.times, &s.with_impurities, tw, self.noise),
                    None => {
                        let width = 0.05 * (setup.t_ref - setup.t_inc) + 5.0 * self.sample_dt;
                        separate_raw(&s.times, &s.with_impurities, setup.t_split, width, self.noise)
                    }
                };
                ScatterRow::new(setup, self.separation, separated)
            })
            .collect();
        Ok(SweepOutput { setups, rows, series })
    }
}
