//! [`ChainSpec`], the one documented parameter struct of a chain, and its validation.
//!
//! Units are the paper's program units: length 1e-5 m, mass 2.36e-5 kg, time
//! 1.0102e-3 s, so that g = 1. Depths are grain numbers (1 = top).

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// What is below the last grain.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Bottom {
    /// Grain N rests on a rigid flat wall through contact N (same law and eta).
    Wall,
    /// Nothing below grain N. Only has a static equilibrium without gravity.
    Free,
}

impl Bottom {
    pub fn name(self) -> &'static str {
        match self {
            Bottom::Wall => "wall",
            Bottom::Free => "free",
        }
    }
}

/// A block of light (or heavy) grains buried in the chain.
///
/// `count` impurities "around depth `depth`" occupy grains
/// `depth - floor(count/2) ..= depth - floor(count/2) + count - 1` (for 5: depth-2..depth+2).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Impurities {
    /// Number of impurity grains; 0 for a chain without impurities. Default 5.
    pub count: usize,
    /// Mass of each impurity grain [program mass units]. Default 0.1.
    pub mass: f64,
    /// Grain number of the centre of the block (1 = top). Default 500.
    pub depth: usize,
}

impl Impurities {
    /// No impurities at all.
    pub const NONE: Impurities = Impurities { count: 0, mass: 1.0, depth: 1 };

    /// The 1-based grain numbers of the impurities (empty when `count == 0`).
    pub fn grains(&self) -> std::ops::RangeInclusive<usize> {
        if self.count == 0 {
            #[allow(clippy::reversed_empty_ranges)]
            return 1..=0;
        }
        let first = self.depth as i64 - (self.count / 2) as i64;
        let first = first.max(0) as usize;
        first..=first + self.count - 1
    }
}

impl Default for Impurities {
    fn default() -> Self {
        Impurities { count: 5, mass: 0.1, depth: 500 }
    }
}

/// One chain: its grains, contacts, impurities and initial impulse.
///
/// Defaults are the seed paper's Fig. 1 setup.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ChainSpec {
    /// Number of grains N (>= 2). Default 1000.
    pub grains: usize,
    /// Contact exponent p (>= 1): force = eta * overlap^p. Default 1.5 (Hertz).
    pub exponent: f64,
    /// Elastic constant eta [mass length^(1-p) time^-2]. Default 5657.
    pub eta: f64,
    /// Grain diameter D0 \[length\]. Default 100. Enters no equation of motion in displacement
    /// form; kept for absolute positions in output and for the record.
    pub diameter: f64,
    /// Gravitational acceleration g >= 0 [length time^-2], pointing down. Default 1.
    /// g = 0 is the horizontal chain: no precompression, grains just touching.
    pub gravity: f64,
    /// Mass of an ordinary grain \[mass\]. Default 1.
    pub grain_mass: f64,
    /// The impurity block. Default: 5 grains of mass 0.1 around depth 500.
    pub impurities: Impurities,
    /// What is below grain N. Default wall.
    pub bottom: Bottom,
    /// Grain that receives the initial velocity (1 = top). Default 1.
    pub impulse_grain: usize,
    /// Initial downward velocity v_i of `impulse_grain` [length time^-1]. Default 0.1.
    pub impulse: f64,
}

impl Default for ChainSpec {
    fn default() -> Self {
        ChainSpec {
            grains: 1000,
            exponent: 1.5,
            eta: 5657.0,
            diameter: 100.0,
            gravity: 1.0,
            grain_mass: 1.0,
            impurities: Impurities::default(),
            bottom: Bottom::Wall,
            impulse_grain: 1,
            impulse: 0.1,
        }
    }
}

fn finite_positive(name: &str, value: f64, fix: &str) -> Result<()> {
    if !(value.is_finite() && value > 0.0) {
        return Err(Error::invalid(name, format!("must be a finite number > 0, got {value}; {fix}")));
    }
    Ok(())
}

impl ChainSpec {
    /// A chain without impurities, otherwise equal to `self` (the "twin" of a scattering run).
    pub fn without_impurities(&self) -> ChainSpec {
        ChainSpec { impurities: Impurities { count: 0, ..self.impurities }, ..self.clone() }
    }

    /// Mass of grain `j` (1-based).
    pub fn mass_of(&self, grain: usize) -> f64 {
        if self.impurities.grains().contains(&grain) {
            self.impurities.mass
        } else {
            self.grain_mass
        }
    }

    /// Checks that the chain is physical; every error names the parameter and the fix.
    pub fn validate(&self) -> Result<()> {
        if self.grains < 2 {
            return Err(Error::invalid(
                "grains",
                format!("a chain needs at least 2 grains, got {}; pass --grains 2 or more", self.grains),
            ));
        }
        if !(self.exponent.is_finite() && self.exponent >= 1.0) {
            return Err(Error::invalid(
                "exponent",
                format!(
                    "the contact exponent p must be >= 1 (1.5 is Hertz), got {}; pass e.g. --exponent 1.5",
                    self.exponent
                ),
            ));
        }
        finite_positive("eta", self.eta, "the elastic constant is 5657 in program units")?;
        finite_positive("diameter", self.diameter, "the paper's grains have diameter 100")?;
        finite_positive("grain-mass", self.grain_mass, "the paper's grains have mass 1")?;
        if !(self.gravity.is_finite() && self.gravity >= 0.0) {
            return Err(Error::invalid(
                "gravity",
                format!("must be >= 0 (pointing down; 0 = horizontal chain), got {}", self.gravity),
            ));
        }
        if self.bottom == Bottom::Free && self.gravity > 0.0 {
            return Err(Error::invalid(
                "bottom",
                "a chain with a free bottom under gravity has no static equilibrium (it falls); \
                 use --bottom wall, or --gravity 0 for a horizontal chain"
                    .to_string(),
            ));
        }
        let imp = &self.impurities;
        if imp.count > 0 {
            finite_positive("impurity-mass", imp.mass, "impurities in the paper have mass 0.1")?;
            let first = imp.depth as i64 - (imp.count / 2) as i64;
            let last = first + imp.count as i64 - 1;
            if first < 1 || last > self.grains as i64 {
                return Err(Error::invalid(
                    "impurity-depth",
                    format!(
                        "{} impurities around depth {} occupy grains {}..{}, outside the chain 1..{}; \
                         choose a depth between {} and {} or more grains",
                        imp.count,
                        imp.depth,
                        first,
                        last,
                        self.grains,
                        1 + imp.count / 2,
                        self.grains as i64 - (imp.count as i64 - 1 - (imp.count / 2) as i64)
                    ),
                ));
            }
        }
        if self.impulse_grain < 1 || self.impulse_grain > self.grains {
            return Err(Error::invalid(
                "impulse-grain",
                format!("grain {} is outside the chain 1..{}", self.impulse_grain, self.grains),
            ));
        }
        if !self.impulse.is_finite() {
            return Err(Error::invalid("impulse", format!("must be finite, got {}", self.impulse)));
        }
        Ok(())
    }
}

impl ChainSpec {
    /// A small impurity-free chain for tests and examples.
    pub fn default_small() -> ChainSpec {
        ChainSpec { grains: 100, impurities: Impurities::NONE, ..ChainSpec::default() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn five_impurities_sit_two_either_side_of_depth() {
        let imp = Impurities { count: 5, mass: 0.1, depth: 500 };
        assert_eq!(imp.grains(), 498..=502);
        let four = Impurities { count: 4, ..imp };
        assert_eq!(four.grains(), 498..=501);
        assert!(Impurities::NONE.grains().is_empty());
    }
}
