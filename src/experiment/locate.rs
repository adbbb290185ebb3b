//! `locate`: the inverse problem the paper is motivated by. Given the measured velocity of
//! one probe grain near the surface after a kick, find the impurity block buried in a
//! column of otherwise known grains: its depth, its mass (and its size, when searched),
//! with uncertainties, or decide that there is none.
//!
//! The method (justified in EXPERIMENTS.md):
//! - The impurity-free chain runs first. Before the earliest reflection any candidate
//!   could send back has reached the probe, model and measurement differ by noise alone:
//!   that window gives the noise level `sigma` (its root mean square).
//! - The misfit of a candidate (depth, count, mass) is `chi2 = sum (v - v_model)^2 /
//!   sigma^2` over the record. Candidates run as ensembles (thousands of chains at once
//!   on a GPU, all cores of the CPU otherwise), coarse to fine: every `coarse_step`-th
//!   depth with a log grid of masses over the whole ranges; then every depth around the
//!   best two and around the depth whose models depart from the clean chain when the
//!   record does (the reflection's arrival), with a finer mass grid; then fine mass
//!   grids at the best depths, zooming in until they resolve the interval.
//! - Uncertainty from the profile likelihood: a depth (or mass) is inside the 95% interval
//!   when its best misfit, the other parameter free, is within 3.84 of the minimum (the
//!   chi-square quantile for one parameter). The mass interval comes from a parabola in
//!   log mass through the finest grid around the minimum.
//! - Detection is a model comparison: the impurity-free chain is the nested model (mass
//!   1), and an impurity is reported when the best candidate lowers chi2 by more than
//!   [`DETECTION_THRESHOLD`], which allows for the look-elsewhere effect of searching
//!   about a thousand depths and a continuum of masses.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use serde::Serialize;

use crate::backend::{Backend, BackendChoice, Chosen};
use crate::durable::{hash_hex, Folder, Line, Manifest, Shard};
use crate::ensemble::Ensemble;
use crate::error::{Error, Result};
use crate::experiment::arrival::{carries_linear_waves, Arrivals};
use crate::integrate::Method;
use crate::model::{Chain, ChainSpec, Impurities};
use crate::progress::{reporting, Progress, UnderWay, Watch};
use crate::real::max_abs;
use crate::simulate::plan::is_whole_multiple;
use crate::simulate::{Integration, Observation, RunPlan};

/// Lowering of chi2 below the impurity-free chain's that counts as a detection. With
/// Gaussian noise the lowering by a fitted nuisance of two parameters is chi-square with
/// two degrees of freedom, exceeding 30 with probability 3e-7; searching ~1000 depths
/// makes that at most ~3e-4 per record.
pub const DETECTION_THRESHOLD: f64 = 30.0;

/// The chi-square quantile of one parameter at 95%.
pub const INTERVAL_DELTA: f64 = 3.84;

/// The least noise a record is taken to carry, relative to its peak |v|. A record made
/// without noise (a simulation) matches the clean column to rounding in its quiet part,
/// and that rounding (1e-12 of the peak between schemes and backends, or none at all)
/// would be the scale of every chi2; below a billionth of the peak the record's own
/// digits, not noise, set what can be told apart.
pub const NOISE_FLOOR: f64 = 1e-9;

/// The largest quiet-part residual, relative to the clean column's incident pulse there
/// (rms over rms), that a record of the column is taken to have.
pub const MISMATCH: f64 = 0.5;

/// The best candidate's chi2 per sample (about 1 for a model that leaves only the noise)
/// above which the search warns that its models do not fit the record to its noise.
pub const MISFIT_WARNING: f64 = 4.0;

/// A measured probe record: velocities `v` at uniformly spaced times `t` from 0.
#[derive(Clone, Debug)]
pub struct Record {
    pub t: Vec<f64>,
    pub v: Vec<f64>,
}

impl Record {
    /// Checks the record: at least 20 samples, finite, starting at t = 0, uniformly spaced.
    pub fn new(t: Vec<f64>, v: Vec<f64>) -> Result<Record> {
        let bad = |why: String| Error::invalid("measured", why);
        if t.len() != v.len() {
            return Err(bad(format!("{} times but {} velocities", t.len(), v.len())));
        }
        if t.len() < 20 {
            return Err(bad(format!("{} samples; a record needs at least 20", t.len())));
        }
        if let Some(i) = (0..t.len()).find(|&i| !t[i].is_finite() || !v[i].is_finite()) {
            return Err(bad(format!("sample {} (t = {}, v = {}) is not a finite number", i + 1, t[i], v[i])));
        }
        let dt = t[1] - t[0];
        if t[0].abs() > 1e-9 * dt.abs().max(1.0) {
            return Err(bad(format!("the record starts at t = {}; it must start at t = 0, the kick", t[0])));
        }
        if dt <= 0.0 {
            return Err(bad(format!("times must increase; t = {} then {}", t[0], t[1])));
        }
        for (i, w) in t.windows(2).enumerate() {
            if ((w[1] - w[0]) - dt).abs() > 1e-6 * dt {
                return Err(bad(format!(
                    "times are not uniformly spaced: t[{}] - t[{}] = {} but the first interval is {dt}",
                    i + 2,
                    i + 1,
                    w[1] - w[0]
                )));
            }
        }
        if v.iter().all(|&x| x == 0.0) {
            return Err(bad(
                "every velocity is zero: the probe never moved; check the record's v column".into()
            ));
        }
        Ok(Record { t, v })
    }

    /// Reads a CSV file with the header `t,v`.
    pub fn read(path: &Path) -> Result<Record> {
        let csv_err = |e: csv::Error| Error::invalid("measured", format!("{}: {e}", path.display()));
        let mut reader = csv::Reader::from_path(path).map_err(|e| match e.kind() {
            csv::ErrorKind::Io(_) => {
                Error::invalid("measured", format!("{}: cannot be read: {e}", path.display()))
            }
            _ => csv_err(e),
        })?;
        let header: Vec<String> =
            reader.headers().map_err(csv_err)?.iter().map(|h| h.trim().to_string()).collect();
        if header != ["t", "v"] {
            return Err(Error::invalid(
                "measured",
                format!(
                    "{}: the header is {:?}; write `t,v` (time, probe velocity)",
                    path.display(),
                    header.join(",")
                ),
            ));
        }
        let (mut t, mut v) = (Vec::new(), Vec::new());
        for (line, row) in reader.records().enumerate() {
            let row = row.map_err(csv_err)?;
            let num = |k: usize| -> Result<f64> {
                let cell = row.get(k).unwrap_or("").trim();
                cell.parse::<f64>().map_err(|_| {
                    Error::invalid(
                        "measured",
                        format!("{}: line {}: {cell:?} is not a number", path.display(), line + 2),
                    )
                })
            };
            t.push(num(0)?);
            v.push(num(1)?);
        }
        Record::new(t, v).map_err(|e| match e {
            Error::InvalidParameter { name, message } => {
                Error::InvalidParameter { name, message: format!("{}: {message}", path.display()) }
            }
            other => other,
        })
    }

    pub fn sample_dt(&self) -> f64 {
        (self.t[self.t.len() - 1] - self.t[0]) / (self.t.len() - 1) as f64
    }

    pub fn t_end(&self) -> f64 {
        self.t[self.t.len() - 1]
    }

    /// SHA-256 of the samples, which keys a durable search to its record.
    pub fn digest(&self) -> String {
        let bytes: Vec<u8> = self.t.iter().chain(&self.v).flat_map(|x| x.to_le_bytes()).collect();
        hash_hex(&bytes)
    }
}

/// What is searched, and how the candidates run.
#[derive(Clone, Debug, Serialize)]
pub struct Locate {
    /// The known chain; its impurities are ignored (they are what is searched).
    pub chain: ChainSpec,
    /// The probe grain of the record.
    pub probe: usize,
    /// Impurity block centres searched, inclusive.
    pub depth_range: (usize, usize),
    /// Impurity masses searched, inclusive.
    pub mass_range: (f64, f64),
    /// Block sizes searched, inclusive (one value when the size is known).
    pub count_range: (usize, usize),
    /// Scheme, precision and step of the model runs.
    pub integration: Integration,
    /// Depth step of the first, coarse pass (0: about 60 depths over the range).
    pub coarse_step: usize,
}

/// One candidate column and how well it fits.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Candidate {
    pub depth: usize,
    pub count: usize,
    pub mass: f64,
    /// chi2 per sample: about 1 for a model that leaves only the noise.
    pub misfit: f64,
}

/// What `locate` found.
#[derive(Clone, Debug, Serialize)]
pub struct Located {
    /// Whether an impurity is detected (the best candidate beats the clean chain by more
    /// than [`DETECTION_THRESHOLD`] in chi2).
    pub detected: bool,
    /// The best candidate (reported even when not detected).
    pub depth: usize,
    pub count: usize,
    pub mass: f64,
    /// 95% profile-likelihood intervals.
    pub depth_interval: [usize; 2],
    pub mass_interval: [f64; 2],
    /// chi2 per sample of the best candidate and of the impurity-free chain.
    pub misfit: f64,
    pub misfit_clean: f64,
    /// chi2 of the clean chain minus chi2 of the best candidate, with the noise of the
    /// best fit's residual.
    pub delta_chi2: f64,
    /// Noise level (rms) estimated from the record's quiet part, and that part's end.
    pub noise: f64,
    /// Noise level (rms) of the best fit's residual over the whole record.
    pub noise_fit: f64,
    pub quiet_until: f64,
    pub samples: usize,
    /// Every candidate run, in the order run.
    #[serde(skip)]
    pub candidates: Vec<Candidate>,
    /// Probe velocity of the best candidate and of the clean chain at the record's times.
    #[serde(skip)]
    pub best_fit: Vec<f64>,
    #[serde(skip)]
    pub clean_fit: Vec<f64>,
}

/// The least of the values given for each depth: a profile likelihood in depth from
/// candidates' misfits (the other parameters free).
fn least_by_depth(values: impl Iterator<Item = (usize, f64)>) -> BTreeMap<usize, f64> {
    let mut profile = BTreeMap::new();
    for (depth, x) in values {
        let e = profile.entry(depth).or_insert(f64::INFINITY);
        *e = e.min(x);
    }
    profile
}

impl Located {
    /// The misfit against depth: at each depth tried, the least misfit of its candidates
    /// with the best candidate's count (any mass), by depth.
    pub fn depth_profile(&self) -> Vec<(usize, f64)> {
        let of_count = self.candidates.iter().filter(|c| c.count == self.count);
        least_by_depth(of_count.map(|c| (c.depth, c.misfit))).into_iter().collect()
    }

    /// What to tell the user when the best model misses the record by more than its
    /// noise ([`MISFIT_WARNING`]): the intervals, which take the misfit as noise, are then
    /// narrower than the record supports.
    pub fn misfit_warning(&self) -> Option<String> {
        (self.misfit > MISFIT_WARNING).then(|| {
            format!(
                "the best candidate leaves {:.1} times the quiet part's noise power: the models miss the \
                 record by more than its noise (another scheme, step or precision than the record's, or a \
                 column not fully described), and the intervals, which take the misfit as noise, are \
                 narrower than the record supports",
                self.misfit
            )
        })
    }
}

fn log_grid(lo: f64, hi: f64, points: usize) -> Vec<f64> {
    if points <= 1 || lo == hi {
        return vec![(lo * hi).sqrt()];
    }
    (0..points).map(|k| (lo.ln() + (hi.ln() - lo.ln()) * k as f64 / (points - 1) as f64).exp()).collect()
}

impl Locate {
    /// Every block centre below `probe` at which a block of up to `largest` grains fits
    /// in a chain of `grains`: the default search.
    pub fn whole_depth_range(grains: usize, probe: usize, largest: usize) -> (usize, usize) {
        let below = largest.saturating_sub(1) - largest / 2;
        (probe + largest / 2 + 1, grains.saturating_sub(below).max(1))
    }

    /// Opens the backend for `choice`, checked against the clean column the candidates
    /// vary.
    pub fn choose_backend(&self, choice: BackendChoice, adapter: Option<&str>) -> Result<Chosen> {
        let clean = vec![Chain::new(&ChainSpec { impurities: Impurities::NONE, ..self.chain.clone() })?];
        let mut plan = RunPlan { integration: self.integration.clone(), ..RunPlan::default() };
        Backend::choose(choice, adapter, false, &clean, &mut plan)
    }

    fn plan(&self, record: &Record) -> RunPlan {
        RunPlan {
            integration: Integration { t_end: record.t_end(), ..self.integration.clone() },
            observation: Observation {
                probes: vec![self.probe],
                sample_dt: record.sample_dt(),
                snapshot_times: vec![],
                energy_dt: None,
            },
        }
    }

    fn spec(&self, depth: usize, count: usize, mass: f64) -> ChainSpec {
        ChainSpec { impurities: Impurities { count, mass, depth }, ..self.chain.clone() }
    }

    /// Checks the search against the chain and the record; errors name the parameter.
    pub fn validate(&self, record: &Record) -> Result<()> {
        self.validate_ranges()?;
        self.validate_sampling(record)?;
        self.validate_record_length(record)
    }

    /// The chain carries linear waves, and the probe and the ranges searched fit in it,
    /// every candidate block below the probe.
    fn validate_ranges(&self) -> Result<()> {
        if !carries_linear_waves(&self.chain) {
            return Err(Error::invalid(
                "gravity",
                "a horizontal chain (gravity 0) with no precompression carries no linear waves, so no \
                 reflection's arrival can be timed against the record; give --gravity > 0 or --precompression > 0",
            ));
        }
        let n = self.chain.grains;
        if self.probe < 1 || self.probe > n {
            let cure = "the probe is the grain the record was measured at, numbered from the top";
            return Err(Error::invalid(
                "probe",
                format!("grain {} is outside the chain 1..{n}; {cure}", self.probe),
            ));
        }
        let (lo, hi) = self.depth_range;
        let (clo, chi) = self.count_range;
        if clo == 0 || chi < clo {
            return Err(Error::invalid(
                "count-range",
                format!("{clo}:{chi} is empty; give A:B with 1 <= A <= B"),
            ));
        }
        if hi < lo {
            return Err(Error::invalid("depth-range", format!("{lo}:{hi} is empty; give A:B with A <= B")));
        }
        let (mlo, mhi) = self.mass_range;
        if !(mlo.is_finite() && mhi.is_finite() && mlo > 0.0 && mhi >= mlo) {
            return Err(Error::invalid("mass-range", format!("{mlo}:{mhi}: give A:B with 0 < A <= B")));
        }
        if Impurities::first_of(lo, chi) <= self.probe as i64 {
            return Err(Error::invalid(
                "depth-range",
                format!(
                    "a block of {chi} around grain {lo} reaches the probe (grain {}); start the range below grain {}",
                    self.probe,
                    self.probe + chi / 2 + 1
                ),
            ));
        }
        if Impurities::first_of(hi, chi) + chi as i64 - 1 > n as i64 {
            return Err(Error::invalid(
                "depth-range",
                format!("a block of {chi} around grain {hi} does not fit in the chain of {n} grains"),
            ));
        }
        Ok(())
    }

    /// The models can be sampled at the record's times, resolve its drive, and make a
    /// valid plan.
    fn validate_sampling(&self, record: &Record) -> Result<()> {
        let (sample_dt, dt) = (record.sample_dt(), self.integration.dt);
        // A step that is no number at all is the plan's to refuse, below.
        let fixed_step = self.integration.method != Method::Bs && dt.is_finite() && dt > 0.0;
        if fixed_step && !is_whole_multiple(sample_dt, dt) {
            return Err(Error::invalid(
                "dt",
                format!(
                    "the record's spacing {sample_dt} is not a whole multiple of the model step dt = {dt}, so the \
                     models cannot be sampled at its times; give a --dt that divides it, e.g. --dt {:.3e}",
                    sample_dt / (sample_dt / dt).ceil()
                ),
            ));
        }
        let plan = self.plan(record);
        // Said here in the record's terms: the sampling is the record's, not a flag's.
        if let Some(scale) = self.chain.drive.as_ref().and_then(|d| plan.unresolved_drive_scale(d)) {
            return Err(Error::invalid(
                "drive",
                format!(
                    "its shortest time scale (period, width, duration or sample spacing) is {scale}, which \
                     a record sampled every {sample_dt} with model steps of {dt} cannot resolve; give a \
                     record sampled every {:.1e} or less (and --dt at most {:.1e}), or check the drive",
                    scale / 2.0,
                    scale / 10.0
                ),
            ));
        }
        plan.validate()
    }

    /// The record reaches the earliest return of a reflection from the deepest candidate,
    /// plus the time the reflection takes to rise.
    fn validate_record_length(&self, record: &Record) -> Result<()> {
        let (lo, hi) = self.depth_range;
        let clo = self.count_range.0;
        let arrivals = Arrivals::new(&self.chain, self.chain.grains);
        let needed = |d: usize| {
            arrivals.reflected(Impurities::first_of(d, clo).max(1) as usize, self.probe) * 1.1 + 1.0
        };
        if needed(hi) > record.t_end() {
            let deepest = (lo..=hi).rev().find(|&d| needed(d) <= record.t_end());
            return Err(Error::invalid(
                "measured",
                format!(
                    "the record ends at t = {}, before a reflection from depth {hi} can reach grain {} (about t = {:.1}); {}",
                    record.t_end(),
                    self.probe,
                    needed(hi),
                    match deepest {
                        Some(d) => format!("it sees depths down to {d}: use --depth-range {lo}:{d}, or a longer record"),
                        None => "it sees none of the range: record longer".into(),
                    }
                ),
            ));
        }
        Ok(())
    }

    /// The noise level (rms of the record minus the clean chain) over the quiet part,
    /// before the earliest reflection from the shallowest candidate can arrive, and the
    /// end of that part; a record the clean chain does not explain there is refused (see
    /// [`MISMATCH`]), and a noise below [`NOISE_FLOOR`] is raised to it.
    fn quiet_noise(&self, record: &Record, residual: &[f64]) -> Result<(f64, f64)> {
        let arrivals = Arrivals::new(&self.chain, self.chain.grains);
        let lo = self.depth_range.0;
        let first = Impurities::first_of(lo, self.count_range.1).max(1) as usize;
        let quiet_until = arrivals.reflected(first, self.probe) * 0.9;
        // (residual, clean column's velocity) of each quiet sample.
        let quiet: Vec<(f64, f64)> = residual
            .iter()
            .zip(&record.v)
            .zip(&record.t)
            .filter(|(_, &t)| t < quiet_until)
            .map(|((&r, &v), _)| (r, v - r))
            .collect();
        if quiet.len() < 10 {
            return Err(Error::invalid(
                "depth-range",
                format!(
                    "the record has {} samples before a reflection from depth {lo} could arrive (t = {quiet_until:.2}); \
                     the noise cannot be estimated: start the range deeper or sample more finely",
                    quiet.len()
                ),
            ));
        }
        let rms = |x: fn(&(f64, f64)) -> f64| {
            (quiet.iter().map(|q| x(q).powi(2)).sum::<f64>() / quiet.len() as f64).sqrt()
        };
        let (noise, pulse) = (rms(|q| q.0), rms(|q| q.1));
        // The quiet part holds the incident pulse, which the clean column must explain: a
        // residual as large as that pulse is a record of another column (or noise no
        // reflection, smaller than the pulse, could be told from).
        if noise > MISMATCH * pulse && pulse > 0.0 {
            return Err(Error::invalid(
                "measured",
                format!(
                    "before any reflection can arrive (t < {quiet_until:.2}) the record differs from the clean \
                     column's probe velocity by rms {noise:.3e}, {:.0}% of that velocity's own rms ({pulse:.3e}): \
                     it is not a record of this column (check --probe, --impulse, --impulse-grain and the \
                     column's flags) or its noise drowns the pulse",
                    100.0 * noise / pulse
                ),
            ));
        }
        let floor = NOISE_FLOOR * max_abs(&record.v);
        if noise < floor {
            log::warn!(
                "the record's quiet part matches the clean column to {noise:.3e} (rms): a record without \
                 noise; its noise is taken as {NOISE_FLOOR:e} of its peak, {floor:.3e}"
            );
        }
        Ok((noise.max(floor).max(f64::MIN_POSITIVE), quiet_until))
    }

    /// Runs the search on `backend`, in memory; once `stop` is set (if given) it ends
    /// within a recording interval with [`Error::Interrupted`].
    pub fn run(
        &self,
        record: &Record,
        backend: &Backend,
        progress: &dyn Progress,
        stop: Option<Arc<AtomicBool>>,
    ) -> Result<Located> {
        self.search(record, backend, progress, None, stop)
    }

    /// Runs the search on `backend` with every candidate logged in the durable folder
    /// `dir` (`locate.toml`, `manifest.json`, `results.jsonl`): a search interrupted or
    /// run again reuses the candidates already run for the same record and search, and a
    /// folder of another search is refused (`resume` continues a folder explicitly).
    /// Once `stop` is set the search ends within a recording interval, with
    /// [`Error::Interrupted`] and every finished batch of candidates logged.
    pub fn run_in(
        &self,
        record: &Record,
        backend: &Backend,
        progress: &dyn Progress,
        dir: &Path,
        resume: bool,
        stop: Option<Arc<AtomicBool>>,
    ) -> Result<Located> {
        let config = format!(
            "# gchain locate: the search, and a digest of the record it fits\nrecord = \"{}\"\n{}",
            record.digest(),
            toml::to_string(self).expect("the search serialises")
        );
        let manifest = Manifest::new("locate", &config, Shard::WHOLE, 0);
        let (folder, lines) = Folder::open::<Tried1>(dir, manifest, "locate.toml", &config, resume)?;
        let known = lines
            .into_iter()
            .map(|l| ((l.item.0, l.item.1, l.item.2.to_bits()), (l.item.3, l.item.4)))
            .collect();
        self.search(record, backend, progress, Some((folder, known)), stop)
    }

    fn search(
        &self,
        record: &Record,
        backend: &Backend,
        progress: &dyn Progress,
        log: Option<(Folder, Tried)>,
        stop: Option<Arc<AtomicBool>>,
    ) -> Result<Located> {
        self.validate(record)?;
        let plan = self.plan(record);
        let clean_spec = ChainSpec { impurities: Impurities::NONE, ..self.chain.clone() };
        let clean = Ensemble::of_chains(vec![clean_spec]).plan(plan.clone()).run_on(backend)?;
        let clean_fit: Vec<f64> = clean.v.series(0, 0).to_vec();
        let residual: Vec<f64> = record.v.iter().zip(&clean_fit).map(|(v, m)| v - m).collect();
        let (noise, quiet_until) = self.quiet_noise(record, &residual)?;
        let (folder, known) = match log {
            Some((folder, known)) => (Some(folder), known),
            None => (None, BTreeMap::new()),
        };
        let mut search = Search {
            locate: self,
            record,
            plan,
            backend,
            progress,
            noise,
            clean_fit,
            known,
            tried: BTreeMap::new(),
            folder,
            stop,
        };
        search.coarse()?;
        search.around_the_best(&residual)?;
        let (grid, depths) = search.refine_mass()?;
        search.summarise(&grid, &depths, quiet_until)
    }
}

/// A search in progress: every candidate run so far, by (depth, count, mass bits), with
/// its chi2 and the time its model departs from the clean chain (see [`departure`]).
struct Search<'a> {
    locate: &'a Locate,
    record: &'a Record,
    plan: RunPlan,
    backend: &'a Backend,
    progress: &'a dyn Progress,
    noise: f64,
    clean_fit: Vec<f64>,
    /// Candidates a durable folder already holds (chi2 with the noise of that run).
    known: Tried,
    tried: Tried,
    /// Where each candidate is logged, for a durable search.
    folder: Option<Folder>,
    /// Ends the candidates' ensembles once set.
    stop: Option<Arc<AtomicBool>>,
}

impl Search<'_> {
    fn chi2(&self, model: &[f64]) -> f64 {
        self.record.v.iter().zip(model).map(|(v, m)| ((v - m) / self.noise).powi(2)).sum()
    }

    /// Runs the candidates not run yet (those a durable folder holds are taken from it),
    /// in ensembles of a few hundred chains (memory stays small and progress visible),
    /// logging each to the folder.
    fn evaluate(&mut self, candidates: Vec<(usize, usize, f64)>) -> Result<()> {
        let mut new = Vec::new();
        for (d, c, m) in candidates {
            let key = (d, c, m.to_bits());
            if self.tried.contains_key(&key) {
                continue;
            }
            match self.known.get(&key) {
                Some(&found) => {
                    self.tried.insert(key, found);
                }
                None => new.push((d, c, m)),
            }
        }
        if new.is_empty() {
            return Ok(());
        }
        self.progress.start(new.len(), "candidates");
        for chunk in new.chunks(256) {
            let specs: Vec<ChainSpec> = chunk.iter().map(|&(d, c, m)| self.locate.spec(d, c, m)).collect();
            let ensemble = Ensemble::of_chains(specs).plan(self.plan.clone());
            let under_way = UnderWay::default();
            let watch = Watch { stop: self.stop.as_deref(), under_way: Some(&under_way) };
            let results = reporting(self.progress, &under_way, chunk.len(), || {
                ensemble.run_watched(self.backend, watch)
            })
            .inspect_err(|_| self.progress.finish())?;
            let mut lines = Vec::new();
            for (row, &(d, c, m)) in chunk.iter().enumerate() {
                let model = results.v.series(row, 0);
                let apart: Vec<f64> = model.iter().zip(&self.clean_fit).map(|(a, b)| a - b).collect();
                let found = (self.chi2(model), departure(&self.record.t, &apart, 0.0));
                self.tried.insert((d, c, m.to_bits()), found);
                lines.push(Line {
                    index: self.tried.len(),
                    hash: format!("{d}:{c}:{m:e}"),
                    item: (d, c, m, found.0, found.1),
                });
            }
            if let Some(folder) = &self.folder {
                folder.append(&lines)?;
            }
            self.progress.advance(chunk.len(), "");
        }
        self.progress.finish();
        Ok(())
    }

    /// The best candidate so far: (depth, count, mass, chi2).
    fn best(&self) -> (usize, usize, f64, f64) {
        self.ranked()[0]
    }

    fn ranked(&self) -> Vec<(usize, usize, f64, f64)> {
        let mut all: Vec<(usize, usize, f64, f64)> =
            self.tried.iter().map(|(&(d, c, m), (x, _))| (d, c, f64::from_bits(m), *x)).collect();
        all.sort_by(|a, b| a.3.total_cmp(&b.3));
        all
    }

    /// Depths within `r` of `d`, inside the range.
    fn near(&self, d: usize, r: usize) -> std::ops::RangeInclusive<usize> {
        let (lo, hi) = self.locate.depth_range;
        d.saturating_sub(r).max(lo)..=(d + r).min(hi)
    }

    fn coarse_step(&self) -> usize {
        let (lo, hi) = self.locate.depth_range;
        if self.locate.coarse_step > 0 {
            self.locate.coarse_step
        } else {
            ((hi - lo) / 60).max(1)
        }
    }

    /// The mass grid's ratio of pass 1 (9 masses over the range).
    fn mass_ratio(&self) -> f64 {
        let (mlo, mhi) = self.locate.mass_range;
        (mhi / mlo).powf(1.0 / 8.0).max(1.0 + 1e-9)
    }

    fn masses(&self, centre: f64, ratio: f64, points: usize) -> Vec<f64> {
        let (mlo, mhi) = self.locate.mass_range;
        log_grid((centre / ratio).max(mlo), (centre * ratio).min(mhi), points)
    }

    /// Pass 1: every coarse step of the depth range, 9 masses log-spaced over the range,
    /// each block size.
    fn coarse(&mut self) -> Result<()> {
        let (lo, hi) = self.locate.depth_range;
        let (mlo, mhi) = self.locate.mass_range;
        let masses = log_grid(mlo, mhi, 9);
        let mut candidates = Vec::new();
        for c in self.locate.count_range.0..=self.locate.count_range.1 {
            for d in (lo..=hi).step_by(self.coarse_step()).chain(std::iter::once(hi)) {
                candidates.extend(masses.iter().map(|&m| (d, c, m)));
            }
        }
        self.evaluate(candidates)
    }

    /// Pass 2: every depth around the two best coarse depths and around the depth whose
    /// models depart from the clean chain when the record does, with 5 masses around the
    /// best coarse mass there.
    fn around_the_best(&mut self, residual: &[f64]) -> Result<()> {
        let step = self.coarse_step();
        let ranked = self.ranked();
        let mut centres: Vec<(usize, usize, f64)> = Vec::new();
        for &(d, c, m, _) in &ranked {
            if centres.len() == 2 {
                break;
            }
            if centres.iter().all(|&(e, _, _)| e.abs_diff(d) > 2 * step) {
                centres.push((d, c, m));
            }
        }
        let count = self.locate.count_range.0;
        if let Some(d) = departure_depth(self.record, residual, self.noise, &self.tried, count) {
            let (_, c, m, _) = *ranked.iter().min_by_key(|r| r.0.abs_diff(d)).expect("candidates ran");
            centres.push((d, c, m));
        }
        let ratio = self.mass_ratio();
        let mut candidates = Vec::new();
        for &(centre, c, m) in &centres {
            for d in self.near(centre, step) {
                candidates.extend(self.masses(m, ratio, 5).into_iter().map(|m| (d, c, m)));
            }
        }
        self.evaluate(candidates)
    }

    /// Passes 3 and 4: 11 masses at the best depth +-3, then zooms in mass around the
    /// parabola's minimum (twice) until the grid resolves the interval (chi2 rises
    /// steeply with mass where the noise is small). Returns the last grid and its depths.
    fn refine_mass(&mut self) -> Result<(Vec<f64>, std::ops::RangeInclusive<usize>)> {
        let (bd, bc, bm, _) = self.best();
        let mut grid = self.masses(bm, self.mass_ratio().sqrt(), 11);
        let mut depths = self.near(bd, 3);
        self.evaluate(depths.clone().flat_map(|d| grid.iter().map(move |&m| (d, bc, m))).collect())?;
        for _ in 0..2 {
            let (bd, bc, _, best) = self.best();
            let points = mass_profile(&self.tried, bc, &self.near(bd, 1), &grid);
            let Some((centre, [a, b])) = parabola_interval(&points, best, INTERVAL_DELTA) else { break };
            let half = (0.5 * (b / a).ln()).max(1e-4);
            let zoom = self.masses(centre, (3.0 * half).exp(), 9);
            if zoom.len() < 3 || (zoom[1] / zoom[0]).ln() < 1e-6 {
                break;
            }
            grid = zoom;
            depths = self.near(bd, 1);
            self.evaluate(depths.clone().flat_map(|d| grid.iter().map(move |&m| (d, bc, m))).collect())?;
        }
        Ok((grid, depths))
    }

    /// The depths whose profile likelihood (each depth's best chi2, any mass, blocks of
    /// `count`) lies within [`INTERVAL_DELTA`] of the `best` chi2, rescaled by `scale`:
    /// their least and greatest, or none.
    fn depth_interval(&self, count: usize, best: f64, scale: f64) -> Option<[usize; 2]> {
        let profile =
            least_by_depth(self.tried.iter().filter(|(k, _)| k.1 == count).map(|(k, (x, _))| (k.0, *x)));
        let mut inside =
            profile.iter().filter(|(_, &x)| (x - best) * scale <= INTERVAL_DELTA).map(|(&d, _)| d);
        let first = inside.next()?;
        Some([first, inside.next_back().unwrap_or(first)])
    }

    /// The best candidate with its profile-likelihood intervals, and the detection.
    fn summarise(
        self,
        grid: &[f64],
        depths: &std::ops::RangeInclusive<usize>,
        quiet_until: f64,
    ) -> Result<Located> {
        let (bd, bc, bm, best) = self.best();
        let samples = self.record.v.len() as f64;
        // The noise re-estimated from the best fit's residual (chi2 per sample -> 1): the
        // intervals and the detection use it, so that a noise level the quiet part
        // under- or overestimates does not narrow or widen them.
        let scale = samples / best.max(f64::MIN_POSITIVE);
        let depth_interval = self.depth_interval(bc, best, scale).unwrap_or([bd, bd]);
        // Profile in mass over the last grid, the depths next to the best free.
        let points = mass_profile(&self.tried, bc, depths, grid);
        let (mass, mass_interval) = match parabola_interval(&points, best, INTERVAL_DELTA / scale) {
            Some((centre, interval)) if grid[0] <= centre && centre <= grid[grid.len() - 1] => {
                (centre, interval)
            }
            _ => (bm, [bm, bm]),
        };
        let chi2_clean = self.chi2(&self.clean_fit);
        let best_spec = self.locate.spec(bd, bc, bm);
        let best_fit = Ensemble::of_chains(vec![best_spec])
            .plan(self.plan.clone())
            .run_on(self.backend)?
            .v
            .series(0, 0)
            .to_vec();
        let candidates = self
            .tried
            .iter()
            .map(|(&(d, c, m), (x, _))| Candidate {
                depth: d,
                count: c,
                mass: f64::from_bits(m),
                misfit: x / samples,
            })
            .collect();
        let delta = (chi2_clean - best) * scale;
        let found = Located {
            detected: delta > DETECTION_THRESHOLD,
            depth: bd,
            count: bc,
            mass,
            depth_interval,
            mass_interval,
            misfit: best / samples,
            misfit_clean: chi2_clean / samples,
            delta_chi2: delta,
            noise: self.noise,
            noise_fit: self.noise / scale.sqrt(),
            quiet_until,
            samples: self.record.v.len(),
            candidates,
            best_fit,
            clean_fit: self.clean_fit,
        };
        if let Some(warning) = found.misfit_warning() {
            log::warn!("{warning}");
        }
        Ok(found)
    }
}

/// Candidates by (depth, count, mass bits): chi2, and when the model departs from the clean chain.
type Tried = BTreeMap<(usize, usize, u64), (f64, Option<f64>)>;

/// One logged candidate: depth, count, mass, chi2, departure time.
type Tried1 = (usize, usize, f64, f64, Option<f64>);

/// `(ln m, best chi2 over `depths`)` for each mass of `grid` run with `count` grains.
fn mass_profile(
    tried: &Tried,
    count: usize,
    depths: &std::ops::RangeInclusive<usize>,
    grid: &[f64],
) -> Vec<(f64, f64)> {
    grid.iter()
        .filter_map(|&m| {
            let best = depths
                .clone()
                .filter_map(|d| tried.get(&(d, count, m.to_bits())).map(|(x, _)| *x))
                .fold(f64::INFINITY, f64::min);
            best.is_finite().then_some((m.ln(), best))
        })
        .collect()
}

/// The minimum of a parabola in log mass fitted (least squares) to the five points of
/// `points` around their lowest, and the masses where it is within `delta` of `best`
/// (or of its own minimum, when lower).
fn parabola_interval(points: &[(f64, f64)], best: f64, delta: f64) -> Option<(f64, [f64; 2])> {
    let k = (0..points.len()).min_by(|&a, &b| points[a].1.total_cmp(&points[b].1))?;
    let window = &points[k.saturating_sub(2)..(k + 3).min(points.len())];
    if window.len() < 3 {
        return None;
    }
    let x0 = points[k].0;
    let a = nalgebra::DMatrix::from_fn(window.len(), 3, |i, j| (window[i].0 - x0).powi(j as i32));
    let b = nalgebra::DVector::from_iterator(window.len(), window.iter().map(|p| p.1));
    let coef = (a.transpose() * &a).try_inverse()? * a.transpose() * b;
    let (c0, c1, c2) = (coef[0], coef[1], coef[2]);
    if c2.is_nan() || c2 <= 0.0 {
        return None;
    }
    let vertex = c0 - c1 * c1 / (4.0 * c2);
    let centre = -c1 / (2.0 * c2);
    let half = ((vertex.min(best) + delta - vertex) / c2).max(0.0).sqrt();
    Some(((x0 + centre).exp(), [(x0 + centre - half).exp(), (x0 + centre + half).exp()]))
}

/// When `residual` (a series minus the clean chain's) first departs from zero: the first
/// of three samples in a row beyond `floor` and beyond 5% of its largest magnitude (a
/// relative threshold, so that a record and its models are timed alike, and the
/// exponentially small precursor of a discrete chain never counts).
fn departure(t: &[f64], residual: &[f64], floor: f64) -> Option<f64> {
    let peak = residual.iter().fold(0.0f64, |m, r| m.max(r.abs()));
    let level = floor.max(0.05 * peak);
    if peak == 0.0 {
        return None;
    }
    (0..residual.len().saturating_sub(2))
        .find(|&k| residual[k..k + 3].iter().all(|r| r.abs() > level))
        .map(|k| t[k])
}

/// The depth whose models depart from the clean chain when the record does: the coarse
/// candidates' departure times (their strongest-reflecting mass at each depth) against
/// depth, interpolated at the record's departure (beyond 6 sigma).
fn departure_depth(
    record: &Record,
    residual: &[f64],
    noise: f64,
    tried: &Tried,
    count: usize,
) -> Option<usize> {
    let measured = departure(&record.t, residual, 6.0 * noise)?;
    let mut strongest: BTreeMap<usize, (f64, Option<f64>)> = BTreeMap::new();
    for (&(d, c, m), &(_, departs)) in tried {
        let strength = f64::from_bits(m).ln().abs();
        if c == count && strongest.get(&d).is_none_or(|(s, _)| strength > *s) {
            strongest.insert(d, (strength, departs));
        }
    }
    let timed: Vec<(usize, f64)> =
        strongest.into_iter().filter_map(|(d, (_, t))| t.map(|t| (d, t))).collect();
    let k = timed.iter().position(|&(_, t)| t >= measured)?;
    if k == 0 {
        return Some(timed[0].0);
    }
    let ((d0, t0), (d1, t1)) = (timed[k - 1], timed[k]);
    let f = if t1 > t0 { (measured - t0) / (t1 - t0) } else { 0.0 };
    Some((d0 as f64 + f * (d1 as f64 - d0 as f64)).round() as usize)
}
