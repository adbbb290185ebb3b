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

/// Most parameter sets one sweep may hold.
pub const MAX_POINTS: usize = 10_000_000;

/// Names of the sweep axes, as in sweep files and `zip` groups.
pub const AXES: [&str; 6] =
    ["exponent", "impurity_count", "impurity_mass", "probe_distance", "impulse", "impurity_depth"];

/// A sweep: lists of parameters and how to run and measure them.
#[derive(Clone, Debug, Serialize)]
pub struct Sweep {
    pub d_imp: Vec<usize>,
    pub d: Vec<usize>,
    pub v_i: Vec<f64>,
    pub m_imp: Vec<f64>,
    pub n_imp: Vec<usize>,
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
            d_imp: (3..=11).map(|k| 100 * k).collect(),
            d: vec![200],
            v_i: vec![1.0],
            m_imp: vec![0.1],
            n_imp: vec![5],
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
    /// Every point of the sweep, in a fixed order: the product over axes (and zipped
    /// groups) in the order of [`AXES`], the last fastest.
    pub fn points(&self) -> Result<Vec<ScatterPoint>> {
        let lens = [
            self.exponent.len(),
            self.n_imp.len(),
            self.m_imp.len(),
            self.d.len(),
            self.v_i.len(),
            self.d_imp.len(),
        ];
        if !(self.noise > 0.0 && self.noise < 1.0) {
            return Err(Error::invalid("noise", format!("must lie in (0, 1), got {}", self.noise)));
        }
        if self.n_imp.contains(&0) {
            return Err(Error::invalid("impurity-count", "a scattering run needs at least one impurity"));
        }
        let indices = crate::axes::product(&lens, &AXES, &self.zip, MAX_POINTS)
            .map_err(|(k, why)| Error::invalid(&k, why))?;
        Ok(indices
            .into_iter()
            .map(|i| ScatterPoint {
                exponent: self.exponent[i[0]],
                n_imp: self.n_imp[i[1]],
                m_imp: self.m_imp[i[2]],
                d: self.d[i[3]],
                v_i: self.v_i[i[4]],
                d_imp: self.d_imp[i[5]],
            })
            .collect())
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
        let all: Vec<usize> = (0..setups.len()).collect();
        let mut found: Vec<Option<(ScatterRow, PointSeries)>> = vec![None; setups.len()];
        self.run_points(backend, &setups, &all, None, |done| {
            for (i, row, series) in done {
                found[i] = Some((row, series));
            }
            Ok(())
        })?;
        let (rows, series) = found.into_iter().map(|x| x.expect("every point ran")).unzip();
        Ok(SweepOutput { setups, rows, series })
    }

    /// Runs the points `indices` of `setups`, one ensemble per (t_end, probe) group, and
    /// hands each finished group to `done` before starting the next. Stops between
    /// groups once `stop` is set; returns whether every group ran.
    pub fn run_points(
        &self,
        backend: &Backend,
        setups: &[ScatterSetup],
        indices: &[usize],
        stop: Option<&std::sync::atomic::AtomicBool>,
        mut done: impl FnMut(Vec<(usize, ScatterRow, PointSeries)>) -> Result<()>,
    ) -> Result<bool> {
        let twin = self.separation == Separation::Twin;
        let mut groups: BTreeMap<(u64, usize), Vec<usize>> = BTreeMap::new();
        for &i in indices {
            let s = &setups[i];
            groups.entry((s.t_end.to_bits(), s.probe)).or_default().push(i);
        }
        let total = groups.len();
        for (g, ((t_end, probe), members)) in groups.into_iter().enumerate() {
            if stop.is_some_and(|s| s.load(std::sync::atomic::Ordering::SeqCst)) {
                return Ok(false);
            }
            let plan = self.plan(f64::from_bits(t_end), probe);
            let mut specs: Vec<ChainSpec> = Vec::new();
            for &i in &members {
                specs.push(setups[i].spec.clone());
                if twin {
                    specs.push(setups[i].twin());
                }
            }
            let chains: Vec<Chain> = cpu::prepare(&specs, &plan)?;
            log::info!(
                "scatter group {}/{}: {} chain(s), probe {}, t_end {:.2}",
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
            let finished = members
                .iter()
                .enumerate()
                .map(|(k, &i)| {
                    let r = &records[per * k];
                    let series = PointSeries {
                        times: r.times.clone(),
                        with_impurities: r.probe_v[0].clone(),
                        twin: twin.then(|| records[per * k + 1].probe_v[0].clone()),
                    };
                    (i, self.measure(&setups[i], &series), series)
                })
                .collect();
            done(finished)?;
        }
        Ok(true)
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
