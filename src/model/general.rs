//! The general-chain parts of a [`ChainSpec`](crate::model::ChainSpec) (PHYSICS.md,
//! "General chains"): the radius and mass profile, further kicks, damping and drag, and a
//! driven boundary. Each is inert at its default, so a spec without them is the paper's
//! chain and serialises exactly as before (old folders keep their config hashes).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// How radii (and, through R^3, masses) vary along the chain. Radii are relative to
/// grain 1's, R_1 = D0/2; the effects multiply: taper, then decoration, then disorder.
/// A listed profile (a file) replaces all three.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Profile {
    /// Taper Q: R_{j+1} = (1 - Q) R_j (Q < 0 grows). Default 0.
    #[serde(skip_serializing_if = "is_zero")]
    pub taper: f64,
    /// Decorated chain: even grains have radius `decoration` R (odd ones R). Default 1 (none).
    #[serde(skip_serializing_if = "is_one")]
    pub decoration: f64,
    /// Seeded random disorder of masses or radii. Default none.
    #[serde(skip_serializing_if = "Disorder::is_none")]
    pub disorder: Disorder,
    /// Radii and optionally masses of every grain, from a profile file.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub listed: Option<Listed>,
}

impl Default for Profile {
    fn default() -> Self {
        Profile { taper: 0.0, decoration: 1.0, disorder: Disorder::default(), listed: None }
    }
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

fn is_one(x: &f64) -> bool {
    *x == 1.0
}

impl Profile {
    pub fn is_uniform(&self) -> bool {
        *self == Profile::default()
    }
}

/// Radii (in the diameter's length units) and masses of every grain, as read from a
/// `grain,radius[,mass]` CSV file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Listed {
    /// Where the profile came from (for the record).
    pub source: String,
    /// R_j in length units, grain j at index j - 1.
    pub radius: Vec<f64>,
    /// m_j when the file gives masses (else m0 (R_j/R_1)^3).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub mass: Vec<f64>,
}

/// What a disorder perturbs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DisorderOf {
    /// Masses only (radii, hence stiffnesses, stay): the mass-disordered chain.
    #[default]
    Mass,
    /// Radii; masses follow as R^3 and stiffnesses through Hertz.
    Radius,
}

impl DisorderOf {
    pub fn name(self) -> &'static str {
        match self {
            DisorderOf::Mass => "mass",
            DisorderOf::Radius => "radius",
        }
    }
}

/// The distribution of a disorder factor f_j, each grain's own, independent.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DisorderLaw {
    /// f = 1 + spread U, U uniform on [-1, 1] (spread < 1).
    #[default]
    Uniform,
    /// f = exp(spread Z), Z standard normal: always positive, median 1.
    Lognormal,
}

impl DisorderLaw {
    pub fn name(self) -> &'static str {
        match self {
            DisorderLaw::Uniform => "uniform",
            DisorderLaw::Lognormal => "lognormal",
        }
    }
}

/// Seeded random disorder: grain j's mass or radius is multiplied by f_j. The same seed
/// gives the same chain on every machine (ChaCha8).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Disorder {
    /// Width of the distribution; 0 = no disorder. Default 0.
    pub spread: f64,
    pub of: DisorderOf,
    pub law: DisorderLaw,
    /// Seed of the realisation. Default 0.
    pub seed: u64,
}

impl Disorder {
    pub fn is_none(&self) -> bool {
        self.spread == 0.0
    }

    /// The factors f_1..f_N.
    pub fn factors(&self, grains: usize) -> Vec<f64> {
        if self.is_none() {
            return vec![1.0; grains];
        }
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        match self.law {
            DisorderLaw::Uniform => {
                (0..grains).map(|_| 1.0 + self.spread * rng.random_range(-1.0..=1.0)).collect()
            }
            DisorderLaw::Lognormal => {
                let normal = rand_distr::StandardNormal;
                (0..grains)
                    .map(|_| {
                        let z: f64 = rng.sample(normal);
                        (self.spread * z).exp()
                    })
                    .collect()
            }
        }
    }

    pub fn validate(&self) -> Result<()> {
        let ok = self.spread.is_finite()
            && self.spread >= 0.0
            && (self.law == DisorderLaw::Lognormal || self.spread < 1.0);
        if !ok {
            return Err(Error::invalid(
                "disorder",
                format!(
                    "the spread must be >= 0 (and < 1 for the uniform law, which would make a \
                     grain of zero size), got {}; use e.g. --disorder 0.2, or --disorder-law lognormal",
                    self.spread
                ),
            ));
        }
        Ok(())
    }
}

/// A further initial kick: grain `grain` (1 = top) starts with velocity `velocity`
/// (positive = down).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Kick {
    pub grain: usize,
    pub velocity: f64,
}

/// The dissipative law of the contacts (PHYSICS.md, "Damping").
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DampingLaw {
    /// Kuwabara-Kono: D = gamma eta_k p (delta+u)^(p-1) du/dt; gamma is a time.
    #[default]
    Hertz,
    /// Dashpot: D = c du/dt; c is a mass per time.
    Linear,
}

impl DampingLaw {
    pub fn name(self) -> &'static str {
        match self {
            DampingLaw::Hertz => "hertz",
            DampingLaw::Linear => "linear",
        }
    }
}

/// Contact damping and on-site drag. Both zero by default (a conservative chain).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Damping {
    /// gamma (hertz law, time) or c (linear law, mass/time) of every contact. Default 0.
    pub coefficient: f64,
    pub law: DampingLaw,
    /// On-site drag zeta: a force -zeta v_j on every grain (mass/time). Default 0.
    pub drag: f64,
}

impl Damping {
    pub fn is_none(&self) -> bool {
        self.coefficient == 0.0 && self.drag == 0.0
    }

    pub fn validate(&self) -> Result<()> {
        for (name, x) in [("damping", self.coefficient), ("drag", self.drag)] {
            if !(x.is_finite() && x >= 0.0) {
                return Err(Error::invalid(
                    name,
                    format!(
                        "must be a finite number >= 0 (a negative coefficient would feed energy in), \
                         got {x}; pass --{name} 0 for none"
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// Which end of the chain a drive acts on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum End {
    /// A wall or piston above grain 1.
    Top,
    /// The bottom wall, below grain N.
    Bottom,
}

impl End {
    /// The grain (0-based) a drive at this end of a chain of `grains` moves or pushes.
    pub fn grain(self, grains: usize) -> usize {
        match self {
            End::Top => 0,
            End::Bottom => grains - 1,
        }
    }
}

/// What a drive prescribes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DriveKind {
    /// The wall's position w(t) (into the chain = +); it touches the end grain through a
    /// contact of the chain's law (the top wall carries the precompression F0).
    Displacement,
    /// A massless piston pressing on the end grain with its static load plus F(t)
    /// (into the chain = +); the contact law there plays no part.
    Force,
}

/// A prescribed signal s(t) and its rate s'(t), zero before t = 0.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "kebab-case")]
pub enum Signal {
    /// A sin(2 pi f t).
    Sine { amplitude: f64, frequency: f64 },
    /// A exp(-(t - t0)^2 / (2 w^2)).
    Gaussian { amplitude: f64, center: f64, width: f64 },
    /// A sin(pi t / T) for 0 <= t <= T, then 0: an impact of duration T.
    HalfSine { amplitude: f64, duration: f64 },
    /// Linear interpolation between samples (t_i, s_i); held at the last value after.
    Samples { source: String, t: Vec<f64>, value: Vec<f64> },
}

impl Signal {
    /// (s(t), s'(t)).
    pub fn at(&self, t: f64) -> (f64, f64) {
        use std::f64::consts::PI;
        if t < 0.0 {
            return (0.0, 0.0);
        }
        match *self {
            Signal::Sine { amplitude, frequency } => {
                let w = 2.0 * PI * frequency;
                (amplitude * (w * t).sin(), amplitude * w * (w * t).cos())
            }
            Signal::Gaussian { amplitude, center, width } => {
                let z = (t - center) / width;
                let s = amplitude * (-0.5 * z * z).exp();
                (s, -s * z / width)
            }
            Signal::HalfSine { amplitude, duration } => {
                if t > duration {
                    (0.0, 0.0)
                } else {
                    let w = PI / duration;
                    (amplitude * (w * t).sin(), amplitude * w * (w * t).cos())
                }
            }
            Signal::Samples { t: ref ts, ref value, .. } => {
                let i = ts.partition_point(|&x| x <= t);
                if i == 0 {
                    return (0.0, 0.0);
                }
                if i == ts.len() {
                    return (value[i - 1], 0.0);
                }
                let slope = (value[i] - value[i - 1]) / (ts[i] - ts[i - 1]);
                (value[i - 1] + slope * (t - ts[i - 1]), slope)
            }
        }
    }

    /// The largest |s(t)| and |s'(t)| the signal takes.
    pub fn peaks(&self) -> (f64, f64) {
        use std::f64::consts::PI;
        match self {
            Signal::Sine { amplitude, frequency } => {
                (amplitude.abs(), amplitude.abs() * 2.0 * PI * frequency)
            }
            // |s'| is largest one width from the centre: A e^(-1/2) / w.
            Signal::Gaussian { amplitude, width, .. } => {
                (amplitude.abs(), amplitude.abs() * (-0.5f64).exp() / width)
            }
            Signal::HalfSine { amplitude, duration } => (amplitude.abs(), amplitude.abs() * PI / duration),
            Signal::Samples { t, value, .. } => {
                let peak = crate::real::max_abs(value);
                let slope = t
                    .windows(2)
                    .zip(value.windows(2))
                    .fold(0.0, |m: f64, (t, v)| m.max(((v[1] - v[0]) / (t[1] - t[0])).abs()));
                (peak, slope)
            }
        }
    }

    /// The shortest time scale the signal has, to be resolved by the step and the sampling.
    pub fn time_scale(&self) -> f64 {
        match self {
            Signal::Sine { frequency, .. } => 1.0 / frequency,
            Signal::Gaussian { width, .. } => *width,
            Signal::HalfSine { duration, .. } => *duration,
            Signal::Samples { t, .. } => t.windows(2).map(|w| w[1] - w[0]).fold(f64::INFINITY, f64::min),
        }
    }

    pub fn validate(&self) -> Result<()> {
        let bad = |why: String| Err(Error::invalid("drive", why));
        let finite_positive = |x: f64| x.is_finite() && x > 0.0;
        match self {
            Signal::Sine { amplitude, frequency } => {
                if !amplitude.is_finite() || !finite_positive(*frequency) {
                    return bad(format!(
                        "a sine needs a finite amplitude and a frequency > 0, got {amplitude} and {frequency}; \
                         e.g. --drive bottom:displacement:sine:1e-3:2"
                    ));
                }
            }
            Signal::Gaussian { amplitude, center, width } => {
                if !amplitude.is_finite() || !center.is_finite() || !finite_positive(*width) {
                    return bad(format!(
                        "a Gaussian pulse needs a finite amplitude and centre and a width > 0, got \
                         {amplitude}, {center}, {width}; e.g. --drive top:force:gaussian:10:1:0.2"
                    ));
                }
            }
            Signal::HalfSine { amplitude, duration } => {
                if !amplitude.is_finite() || !finite_positive(*duration) {
                    return bad(format!(
                        "a half-sine impact needs a finite amplitude and a duration > 0, got {amplitude} \
                         and {duration}; e.g. --drive top:force:half-sine:50:0.2"
                    ));
                }
            }
            Signal::Samples { source, t, value } => {
                if t.len() < 2 || t.len() != value.len() {
                    return bad(format!("{source}: a drive file needs at least two rows t,value"));
                }
                if t.iter().chain(value).any(|x| !x.is_finite()) {
                    return bad(format!("{source}: every t and value must be a finite number"));
                }
                if t.windows(2).any(|w| w[1] <= w[0]) {
                    return bad(format!("{source}: the times must increase strictly, row by row"));
                }
            }
        }
        Ok(())
    }
}

/// A driven boundary.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Drive {
    pub end: End,
    pub kind: DriveKind,
    pub signal: Signal,
}

impl Drive {
    /// The scale of the velocities the drive gives a chain whose driven grain has mass
    /// `mass`: a moving wall's largest speed, or for a force the speed its peak gives that
    /// grain over the signal's time scale (the impulse of one pulse).
    pub fn velocity_scale(&self, mass: f64) -> f64 {
        let (peak, rate) = self.signal.peaks();
        match self.kind {
            DriveKind::Displacement => rate,
            DriveKind::Force => peak * self.signal.time_scale() / mass,
        }
    }
}

/// `GRAIN:V`, as `--kick` reads it.
impl std::fmt::Display for Kick {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}:{}", self.grain, self.velocity)
    }
}

/// `END:KIND:SHAPE:PARAMS`, as `--drive` reads it.
impl std::fmt::Display for Drive {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let end = match self.end {
            End::Top => "top",
            End::Bottom => "bottom",
        };
        let kind = match self.kind {
            DriveKind::Displacement => "displacement",
            DriveKind::Force => "force",
        };
        write!(f, "{end}:{kind}:")?;
        match &self.signal {
            Signal::Sine { amplitude, frequency } => write!(f, "sine:{amplitude}:{frequency}"),
            Signal::Gaussian { amplitude, center, width } => {
                write!(f, "gaussian:{amplitude}:{center}:{width}")
            }
            Signal::HalfSine { amplitude, duration } => write!(f, "half-sine:{amplitude}:{duration}"),
            Signal::Samples { source, .. } => write!(f, "file:{source}"),
        }
    }
}

/// Radii R_j (length units) of a chain of `grains` grains of diameter `diameter`.
pub fn radii(profile: &Profile, grains: usize, diameter: f64) -> Vec<f64> {
    if let Some(listed) = &profile.listed {
        return listed.radius.clone();
    }
    let disorder = match profile.disorder.of {
        DisorderOf::Radius => profile.disorder.factors(grains),
        DisorderOf::Mass => vec![1.0; grains],
    };
    let mut r = diameter / 2.0;
    (0..grains)
        .map(|i| {
            let here = r;
            r *= 1.0 - profile.taper;
            let decorated = if i % 2 == 1 { profile.decoration } else { 1.0 };
            here * decorated * disorder[i]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_seed_gives_the_same_disorder_everywhere_and_another_seed_another() {
        let d = Disorder { spread: 0.3, seed: 7, ..Disorder::default() };
        let a = d.factors(100);
        assert_eq!(a, d.factors(100));
        assert_ne!(a, Disorder { seed: 8, ..d }.factors(100));
        assert!(a.iter().all(|&f| (0.7..=1.3).contains(&f)));
        let mean = a.iter().sum::<f64>() / 100.0;
        assert!((mean - 1.0).abs() < 0.1, "{mean}");
    }

    #[test]
    fn signals_rates_are_their_derivatives() {
        let signals = [
            Signal::Sine { amplitude: 2.0, frequency: 0.7 },
            Signal::Gaussian { amplitude: 1.5, center: 1.0, width: 0.3 },
            Signal::HalfSine { amplitude: 3.0, duration: 2.0 },
            Signal::Samples { source: "x".into(), t: vec![0.0, 1.0, 3.0], value: vec![0.0, 2.0, 1.0] },
        ];
        for s in &signals {
            for &t in &[0.3, 0.9, 1.7] {
                let h = 1e-6;
                let numeric = (s.at(t + h).0 - s.at(t - h).0) / (2.0 * h);
                assert!((numeric - s.at(t).1).abs() < 1e-6, "{s:?} at {t}");
            }
        }
    }

    #[test]
    fn taper_shrinks_each_radius_by_one_minus_q() {
        let p = Profile { taper: 0.1, ..Profile::default() };
        let r = radii(&p, 4, 100.0);
        assert_eq!(r[0], 50.0);
        assert!((r[3] - 50.0 * 0.9f64.powi(3)).abs() < 1e-12);
        let dec = Profile { decoration: 0.5, ..Profile::default() };
        assert_eq!(radii(&dec, 4, 100.0), vec![50.0, 25.0, 50.0, 25.0]);
    }
}
