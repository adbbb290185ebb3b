//! [`EnsembleSpec`]: an ensemble described by its axes (lists of chain parameters whose
//! cartesian product, with zipped groups, gives the chains), and [`ResolvedRun`], the
//! axes with the plan as a run writes them to `run.toml`.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::model::general::{Disorder, Listed};
use crate::model::{ChainSpec, Damping, Impurities, Profile};
use crate::simulate::RunPlan;

/// Names of the ensemble axes, as in flags, run files and `zip` groups.
pub const RUN_AXES: [&str; 16] = [
    "grains",
    "exponent",
    "eta",
    "gravity",
    "impurity_count",
    "impurity_mass",
    "impurity_depth",
    "impulse",
    "taper",
    "decoration",
    "disorder",
    "disorder_seed",
    "profile",
    "precompression",
    "damping",
    "drag",
];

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
    /// Taper Q of the radii (PHYSICS.md, "General chains"). Default `[0]`.
    #[serde(default = "zero", skip_serializing_if = "is_zero")]
    pub taper: Vec<f64>,
    /// Radius ratio of even to odd grains. Default `[1]`.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub decoration: Vec<f64>,
    /// Spread of the random disorder (`base.profile.disorder` says of what and how). Default `[0]`.
    #[serde(default = "zero", skip_serializing_if = "is_zero")]
    pub disorder: Vec<f64>,
    /// Seeds of the disorder's realisations. Default `[0]`.
    #[serde(default = "seed", skip_serializing_if = "is_seed")]
    pub disorder_seed: Vec<u64>,
    /// Profiles read from files; empty = none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub profile: Vec<Listed>,
    /// Static precompression F0. Default `[0]`.
    #[serde(default = "zero", skip_serializing_if = "is_zero")]
    pub precompression: Vec<f64>,
    /// Contact damping coefficient (`base.damping.law` says which law). Default `[0]`.
    #[serde(default = "zero", skip_serializing_if = "is_zero")]
    pub damping: Vec<f64>,
    /// On-site drag zeta. Default `[0]`.
    #[serde(default = "zero", skip_serializing_if = "is_zero")]
    pub drag: Vec<f64>,
    pub zip: Vec<Vec<String>>,
    /// Everything not swept: grain mass, diameter, impulse grain, bottom, further kicks and
    /// impurity blocks, the laws of damping and disorder, the drive.
    pub base: ChainSpec,
}

fn zero() -> Vec<f64> {
    vec![0.0]
}
fn one() -> Vec<f64> {
    vec![1.0]
}
fn seed() -> Vec<u64> {
    vec![0]
}
fn is_zero(v: &Vec<f64>) -> bool {
    *v == zero()
}
fn is_one(v: &Vec<f64>) -> bool {
    *v == one()
}
fn is_seed(v: &Vec<u64>) -> bool {
    *v == seed()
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
            taper: zero(),
            decoration: one(),
            disorder: zero(),
            disorder_seed: seed(),
            profile: Vec::new(),
            precompression: zero(),
            damping: zero(),
            drag: zero(),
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
            self.taper.len(),
            self.decoration.len(),
            self.disorder.len(),
            self.disorder_seed.len(),
            self.profile.len().max(1),
            self.precompression.len(),
            self.damping.len(),
            self.drag.len(),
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
                let b = &self.base;
                let profile = Profile {
                    taper: self.taper[i[8]],
                    decoration: self.decoration[i[9]],
                    disorder: Disorder {
                        spread: self.disorder[i[10]],
                        seed: self.disorder_seed[i[11]],
                        ..b.profile.disorder
                    },
                    listed: self.profile.get(i[12]).cloned().or_else(|| b.profile.listed.clone()),
                };
                let damping =
                    Damping { coefficient: self.damping[i[14]], drag: self.drag[i[15]], ..b.damping };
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
                    profile,
                    precompression: self.precompression[i[13]],
                    damping,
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
