//! [`ChainSpec`], the one documented parameter struct of a chain, and its validation.
//!
//! Units are the paper's program units: length 1e-5 m, mass 2.36e-5 kg, time
//! 1.0102e-3 s, so that g = 1. Depths are grain numbers (1 = top).

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::model::general::{Damping, Drive, DriveKind, End, Kick, Profile};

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

    /// The first and last grain the block would occupy, before any check that they are
    /// in the chain.
    pub fn span(&self) -> (i64, i64) {
        let first = Impurities::first_of(self.depth, self.count);
        (first, first + self.count as i64 - 1)
    }

    /// The first grain of a block of `count` around grain `depth` (the middle one, or the
    /// one below the middle for an even count), before any check that it is in a chain.
    pub fn first_of(depth: usize, count: usize) -> i64 {
        depth as i64 - (count / 2) as i64
    }

    /// The 1-based grain numbers of the impurities (empty when `count == 0`).
    pub fn grains(&self) -> std::ops::RangeInclusive<usize> {
        if self.count == 0 {
            #[allow(clippy::reversed_empty_ranges)]
            return 1..=0;
        }
        let first = self.span().0.max(0) as usize;
        first..=first + self.count - 1
    }
}

/// `DEPTH:COUNT:MASS`, as `--impurity-block` reads it.
impl std::fmt::Display for Impurities {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}:{}:{}", self.depth, self.count, self.mass)
    }
}

impl Default for Impurities {
    fn default() -> Self {
        Impurities { count: 5, mass: 0.1, depth: 500 }
    }
}

/// The longest chain gchain takes: 1e8 grains, 15 GB or more in f64. Longer ones would
/// exhaust memory before the first step rather than fail with a message.
pub const MAX_GRAINS: usize = 100_000_000;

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
    /// The first kick: the one `scatter` and `locate` sweep.
    pub impulse: f64,
    /// Further impurity blocks (light or heavy), beside `impurities`. Default none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub blocks: Vec<Impurities>,
    /// Radii and masses along the chain (taper, decoration, disorder, a profile file).
    /// Default uniform.
    #[serde(default, skip_serializing_if = "Profile::is_uniform")]
    pub profile: Profile,
    /// Static precompression F0 >= 0 on grain 1 from above \[force\]. Default 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub precompression: f64,
    /// Further kicks beside the impulse (strikers, colliding waves). Default none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub kicks: Vec<Kick>,
    /// Contact damping and on-site drag. Default none.
    #[serde(default, skip_serializing_if = "Damping::is_none")]
    pub damping: Damping,
    /// A driven boundary. Default none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drive: Option<Drive>,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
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
            blocks: Vec::new(),
            profile: Profile::default(),
            precompression: 0.0,
            kicks: Vec::new(),
            damping: Damping::default(),
            drive: None,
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
    /// Keeps everything else: the profile, kicks, damping and drive.
    pub fn without_impurities(&self) -> ChainSpec {
        ChainSpec {
            impurities: Impurities { count: 0, ..self.impurities },
            blocks: Vec::new(),
            ..self.clone()
        }
    }

    /// Every impurity block: `impurities` (when it has grains) and `blocks`.
    pub fn all_blocks(&self) -> impl Iterator<Item = &Impurities> {
        std::iter::once(&self.impurities).chain(&self.blocks).filter(|b| b.count > 0)
    }

    /// Every initial kick: the impulse, then `kicks`.
    pub fn all_kicks(&self) -> impl Iterator<Item = Kick> + '_ {
        std::iter::once(Kick { grain: self.impulse_grain, velocity: self.impulse })
            .chain(self.kicks.iter().copied())
    }

    /// The largest initial speed (with a drive, `Chain::velocity_scale` is the scale of
    /// the motion).
    pub fn largest_kick(&self) -> f64 {
        self.all_kicks().map(|k| k.velocity.abs()).fold(0.0, f64::max)
    }

    /// Whether forces depend on velocity or time (damping, drag, a drive): such chains
    /// take the integrators' general path.
    pub fn is_dissipative_or_driven(&self) -> bool {
        !self.damping.is_none() || self.drive.is_some()
    }

    /// Whether the chain is more than the paper's: any profile, further blocks,
    /// precompression, further kicks, damping or a drive.
    pub fn is_general(&self) -> bool {
        !self.profile.is_uniform()
            || !self.blocks.is_empty()
            || self.precompression != 0.0
            || !self.kicks.is_empty()
            || self.is_dissipative_or_driven()
    }

    /// Whether the chain has a contact above grain 1 (a top wall driven in displacement).
    pub fn has_top_wall(&self) -> bool {
        matches!(&self.drive, Some(Drive { end: End::Top, kind: DriveKind::Displacement, .. }))
    }

    /// Checks that the chain is physical; every error names the parameter and the fix.
    pub fn validate(&self) -> Result<()> {
        if self.grains < 2 {
            return Err(Error::invalid(
                "grains",
                format!("a chain needs at least 2 grains, got {}; pass --grains 2 or more", self.grains),
            ));
        }
        if self.grains > MAX_GRAINS {
            return Err(Error::invalid(
                "grains",
                format!(
                    "{} grains would take at least {:.0} GB (about 150 bytes a grain for its constants, \
                     state and scheme); a chain has at most {MAX_GRAINS} grains",
                    self.grains,
                    self.grains as f64 * 150.0 / 1e9
                ),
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
            let (first, last) = imp.span();
            if first < 1 || last > self.grains as i64 {
                let (lo, hi) =
                    (1 + imp.count / 2, self.grains as i64 - (imp.count as i64 - 1 - (imp.count / 2) as i64));
                let cure = if (lo as i64) <= hi {
                    // The default block (depth 500) is what a short chain trips over unasked.
                    let default = Impurities::default().depth;
                    format!(
                        "choose a depth between {lo} and {hi} (the default is {default}), a longer chain, \
                         or --impurity-count 0 for no such block"
                    )
                } else {
                    format!(
                        "the block is longer than the chain: use --grains {} or more, or --impurity-count 0",
                        imp.count
                    )
                };
                return Err(Error::invalid(
                    "impurity-depth",
                    format!(
                        "{} impurities around depth {} occupy grains {}..{}, outside the chain 1..{}; {cure}",
                        imp.count, imp.depth, first, last, self.grains,
                    ),
                ));
            }
        }
        if !self.impulse.is_finite() {
            return Err(Error::invalid("impulse", format!("must be finite, got {}", self.impulse)));
        }
        self.validate_general()
    }

    /// The general-chain parts: profile, blocks, precompression, kicks, damping, drive.
    fn validate_general(&self) -> Result<()> {
        self.validate_profile()?;
        self.validate_blocks()?;
        let f0 = self.precompression;
        if !(f0.is_finite() && f0 >= 0.0) {
            return Err(Error::invalid(
                "precompression",
                format!(
                    "F0 must be a finite force >= 0 (pushing down on grain 1), got {f0}; pass 0 for none"
                ),
            ));
        }
        if self.bottom == Bottom::Free && f0 > 0.0 {
            return Err(Error::invalid(
                "bottom",
                "a precompressed chain with a free bottom has no static equilibrium (F0 pushes it away); \
                 use --bottom wall or --precompression 0"
                    .to_string(),
            ));
        }
        let mut kicked = std::collections::BTreeSet::new();
        for (i, k) in self.all_kicks().enumerate() {
            if k.grain < 1 || k.grain > self.grains {
                // The first kick is --impulse-grain's, or the first of --kick's.
                let name = if i == 0 && self.kicks.is_empty() { "impulse-grain" } else { "kick" };
                return Err(Error::invalid(
                    name,
                    format!(
                        "grain {} is outside the chain 1..{}; kick a grain of the chain",
                        k.grain, self.grains
                    ),
                ));
            }
            if !k.velocity.is_finite() {
                return Err(Error::invalid(
                    "kick",
                    format!("the velocity of grain {} is {}", k.grain, k.velocity),
                ));
            }
            if !kicked.insert(k.grain) {
                return Err(Error::invalid(
                    "kick",
                    format!("grain {} is kicked twice; give each grain one velocity", k.grain),
                ));
            }
        }
        self.damping.validate()?;
        if let Some(drive) = &self.drive {
            drive.signal.validate()?;
            if drive.end == End::Bottom && self.bottom == Bottom::Free {
                return Err(Error::invalid(
                    "drive",
                    "a drive at the bottom moves the bottom wall, and this chain has a free bottom; \
                     use --bottom wall or drive the top"
                        .to_string(),
                ));
            }
        }
        Ok(())
    }

    fn validate_profile(&self) -> Result<()> {
        let p = &self.profile;
        if !(p.taper.is_finite() && p.taper < 1.0) {
            return Err(Error::invalid(
                "taper",
                format!("Q must be a finite number < 1 (radii shrink by 1 - Q per grain), got {}", p.taper),
            ));
        }
        if p.taper != 0.0 {
            let last = (self.diameter / 2.0) * (1.0 - p.taper).powi(self.grains as i32 - 1);
            if !(last.is_finite() && last > 1e-300) {
                return Err(Error::invalid(
                    "taper",
                    format!(
                        "taper {} makes grain {}'s radius {last:e}, not a positive number; use a smaller |Q| \
                         or fewer grains",
                        p.taper, self.grains
                    ),
                ));
            }
        }
        finite_positive(
            "decoration",
            p.decoration,
            "it is the radius ratio of even to odd grains; 1 = none",
        )?;
        p.disorder.validate()?;
        if let Some(listed) = &p.listed {
            if p.taper != 0.0 || p.decoration != 1.0 || !p.disorder.is_none() {
                return Err(Error::invalid(
                    "profile",
                    format!(
                        "{} gives every radius; drop --taper, --decoration and --disorder, or the file",
                        listed.source
                    ),
                ));
            }
            if listed.radius.len() != self.grains {
                return Err(Error::invalid(
                    "profile",
                    format!(
                        "{} has {} grains and the chain {}; give one row per grain or --grains {}",
                        listed.source,
                        listed.radius.len(),
                        self.grains,
                        listed.radius.len()
                    ),
                ));
            }
            for (j, &r) in listed.radius.iter().enumerate() {
                if !(r.is_finite() && r > 0.0) {
                    return Err(Error::invalid(
                        "profile",
                        format!("{}: grain {} has radius {r}; radii must be > 0", listed.source, j + 1),
                    ));
                }
            }
            if !listed.mass.is_empty() && listed.mass.len() != self.grains {
                return Err(Error::invalid(
                    "profile",
                    format!("{}: a mass for every grain or none", listed.source),
                ));
            }
            for (j, &m) in listed.mass.iter().enumerate() {
                if !(m.is_finite() && m > 0.0) {
                    return Err(Error::invalid(
                        "profile",
                        format!("{}: grain {} has mass {m}; masses must be > 0", listed.source, j + 1),
                    ));
                }
            }
        }
        Ok(())
    }

    fn validate_blocks(&self) -> Result<()> {
        let mut taken: Vec<(usize, std::ops::RangeInclusive<usize>)> = Vec::new();
        for (i, b) in self.blocks.iter().enumerate() {
            if b.count == 0 {
                return Err(Error::invalid(
                    "impurity-block",
                    format!("block {} has no grains; give DEPTH:COUNT:MASS with COUNT >= 1", i + 1),
                ));
            }
            finite_positive("impurity-block", b.mass, "give DEPTH:COUNT:MASS with a mass > 0")?;
            let (first, last) = b.span();
            if first < 1 || last > self.grains as i64 {
                return Err(Error::invalid(
                    "impurity-block",
                    format!(
                        "{} grains around depth {} occupy grains {first}..{last}, outside the chain 1..{}; \
                         move the block inside the chain or lengthen it",
                        b.count, b.depth, self.grains
                    ),
                ));
            }
        }
        for (i, b) in self.all_blocks().enumerate() {
            let grains = b.grains();
            if let Some((j, other)) =
                taken.iter().find(|(_, o)| o.start() <= grains.end() && grains.start() <= o.end())
            {
                return Err(Error::invalid(
                    "impurity-block",
                    format!(
                        "blocks overlap: grains {}..{} and {}..{} (blocks {} and {}); move one",
                        other.start(),
                        other.end(),
                        grains.start(),
                        grains.end(),
                        j + 1,
                        i + 1
                    ),
                ));
            }
            taken.push((i, grains));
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
