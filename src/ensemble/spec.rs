//! [`EnsembleSpec`]: an ensemble described by its axes (lists of chain parameters whose
//! cartesian product, with zipped groups, gives the chains), and [`ResolvedRun`], the
//! axes with the plan as a run writes them to `run.toml`.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::model::{ChainSpec, Impurities};
use crate::simulate::RunPlan;

/// Names of the ensemble axes, as in flags, run files and `zip` groups.
pub const RUN_AXES: [&str; 8] =
    ["grains", "exponent", "eta", "gravity", "impurity_count", "impurity_mass", "impurity_depth", "impulse"];

/// Most chains one ensemble may hold.
pub const MAX_CHAINS: usize = 10_000_000;

/// The parameter lists of an ensemble; its chains are their product (zipped groups vary together).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnsembleSpec {
    pub grains: Vec<usize>,
    pub exponent: Vec<f64>,
    pub eta: Vec<f64>,
    pub gravity: Vec<f64>,
    pub impurity_count: Vec<usize>,
    pub impurity_mass: Vec<f64>,
    pub impurity_depth: Vec<usize>,
    pub impulse: Vec<f64>,
    pub zip: Vec<Vec<String>>,
    /// Everything not swept: grain mass, diameter, impulse grain, bottom.
    pub base: ChainSpec,
}

impl Default for EnsembleSpec {
    fn default() -> Self {
        let d = ChainSpec::default();
        EnsembleSpec {
            grains: vec![d.grains],
            exponent: vec![d.exponent],
            eta: vec![d.eta],
            gravity: vec![d.gravity],
            impurity_count: vec![d.impurities.count],
            impurity_mass: vec![d.impurities.mass],
            impurity_depth: vec![d.impurities.depth],
            impulse: vec![d.impulse],
            zip: vec![],
            base: d,
        }
    }
}

impl EnsembleSpec {
    /// The chains, in a fixed order (the axes of [`RUN_AXES`], last fastest), each validated.
    pub fn chains(&self) -> Result<Vec<ChainSpec>> {
        let lens = [
            self.grains.len(),
            self.exponent.len(),
            self.eta.len(),
            self.gravity.len(),
            self.impurity_count.len(),
            self.impurity_mass.len(),
            self.impurity_depth.len(),
            self.impulse.len(),
        ];
        let names: Vec<String> = RUN_AXES.iter().map(|n| n.replace('_', "-")).collect();
        let names: Vec<&str> = names.iter().map(String::as_str).collect();
        let zip: Vec<Vec<String>> =
            self.zip.iter().map(|g| g.iter().map(|n| n.replace('_', "-")).collect()).collect();
        let indices = crate::axes::product(&lens, &names, &zip, MAX_CHAINS)
            .map_err(|(k, why)| Error::invalid(&k, why))?;
        indices
            .into_iter()
            .map(|i| {
                let spec = ChainSpec {
                    grains: self.grains[i[0]],
                    exponent: self.exponent[i[1]],
                    eta: self.eta[i[2]],
                    gravity: self.gravity[i[3]],
                    impurities: Impurities {
                        count: self.impurity_count[i[4]],
                        mass: self.impurity_mass[i[5]],
                        depth: self.impurity_depth[i[6]],
                    },
                    impulse: self.impulse[i[7]],
                    ..self.base.clone()
                };
                spec.validate()?;
                Ok(spec)
            })
            .collect()
    }
}

/// The resolved configuration of a run, as written to `run.toml`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ResolvedRun {
    pub ensemble: EnsembleSpec,
    pub plan: RunPlan,
}

impl ResolvedRun {
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("the resolved run serialises")
    }

    /// Reads a `run.toml` written by a run.
    pub fn read(path: &Path) -> Result<ResolvedRun> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        toml::from_str(&text)
            .map_err(|e| Error::invalid("config", format!("{}: {}", path.display(), e.message())))
    }
}
