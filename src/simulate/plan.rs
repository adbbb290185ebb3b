//! [`RunPlan`]: how chains are integrated and observed, validated against each chain.

use serde::{Deserialize, Serialize};

use crate::error::{readable, Error, Result};
use crate::integrate::stability::stable_dt_limit;
use crate::integrate::{Method, Tolerance};
use crate::model::{Chain, Drive, Forces};
use crate::real::Precision;

/// The tightest relative tolerance Bulirsch-Stoer takes in f64: ten rounding units.
pub const F64_RTOL_FLOOR: f64 = 10.0 * f64::EPSILON;

/// How to integrate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Integration {
    /// Scheme. Default velocity Verlet.
    pub method: Method,
    /// Arithmetic precision. Default f64.
    pub precision: Precision,
    /// Fixed step of Verlet and RK4 \[time\]; first guess for Bulirsch-Stoer. Default 1e-3.
    pub dt: f64,
    /// Tolerances of Bulirsch-Stoer. Default rtol 1e-10, atol = rtol times each chain's
    /// velocity scale (its largest kick, or its drive's speed: `Chain::velocity_scale`).
    pub rtol: f64,
    /// Absolute tolerance; `None` means `rtol` times each chain's velocity scale.
    pub atol: Option<f64>,
    /// End time \[time\]. Default 20.
    pub t_end: f64,
    /// Run a fixed-step scheme beyond its estimated stability limit. Default false.
    pub allow_unstable: bool,
    /// How Verlet and RK4 evaluate contact forces: the small-strain polynomial where it
    /// covers a contact (default) or the exact forms everywhere; the same error, rounding
    /// only. Bulirsch-Stoer, the reference, always takes the exact forms.
    #[serde(default)]
    pub forces: Forces,
}

impl Default for Integration {
    fn default() -> Self {
        Integration {
            method: Method::Verlet,
            precision: Precision::F64,
            dt: 1e-3,
            rtol: 1e-10,
            atol: None,
            t_end: 20.0,
            allow_unstable: false,
            forces: Forces::default(),
        }
    }
}

/// What to record.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Observation {
    /// Probe grains (1-based): their v and psi are recorded every `sample_dt`.
    pub probes: Vec<usize>,
    /// Sampling interval of probes and energy \[time\]; a multiple of dt. Default 0.01.
    pub sample_dt: f64,
    /// Times of whole-chain velocity snapshots \[time\].
    pub snapshot_times: Vec<f64>,
    /// Interval of the total-energy series \[time\], a multiple of dt for fixed steps;
    /// `None` records no energy. Default 0.1.
    pub energy_dt: Option<f64>,
}

impl Default for Observation {
    fn default() -> Self {
        Observation { probes: vec![300], sample_dt: 0.01, snapshot_times: vec![], energy_dt: Some(0.1) }
    }
}

/// Snapshot times of a run that names none: the four panels of the paper's Fig. 1.
pub const DEFAULT_SNAPSHOTS: [f64; 4] = [5.0, 10.0, 15.0, 20.0];

/// The [`DEFAULT_SNAPSHOTS`] within a run that ends at `t_end`.
pub fn default_snapshots(t_end: f64) -> Vec<f64> {
    DEFAULT_SNAPSHOTS.iter().copied().filter(|&t| t <= t_end).collect()
}

const GIB: f64 = (1u64 << 30) as f64;

/// A run's peak memory over its records' numbers: the records, the growth of their
/// vectors, and the results' arrays gathered from them as they are freed at the end (the
/// file tables are written in parts). Measured as the peak resident memory of `gchain run`
/// (`/usr/bin/time`, dev-epyc, 2026-12-24; BENCHMARKS.md, "Memory at a run's end"): 1.30x
/// for one chain of 1e7 samples of one probe, 1.01x and 1.04x for 16 chains of 8 probes
/// (CSV, Parquet) and 1.25x and 1.34x on lavapipe beyond its own 88 MB, where the results
/// copied whole and the tables made whole had taken 2.45x to 3.5x. Twice, for what a run holds
/// that was not measured: a verification's reference runs, sweeps' twins.
const RECORD_PEAK: f64 = 2.0;

/// This machine's physical memory in bytes, where the system says.
fn physical_memory() -> Option<f64> {
    #[cfg(unix)]
    {
        // SAFETY: sysconf only reads system configuration; it has no preconditions.
        let (pages, page) =
            unsafe { (libc::sysconf(libc::_SC_PHYS_PAGES), libc::sysconf(libc::_SC_PAGESIZE)) };
        (pages > 0 && page > 0).then_some(pages as f64 * page as f64)
    }
    #[cfg(not(unix))]
    {
        None
    }
}

/// Whether `interval` is a whole number (>= 1) of steps `dt`, to rounding.
pub fn is_whole_multiple(interval: f64, dt: f64) -> bool {
    let steps = interval / dt;
    steps.round() >= 1.0 && (steps - steps.round()).abs() <= 1e-6 * steps
}

fn whole_multiple(name: &str, interval: f64, dt: f64) -> Result<()> {
    let steps = interval / dt;
    if !is_whole_multiple(interval, dt) {
        return Err(Error::invalid(
            name,
            format!(
                "{} is not a whole multiple of dt = {}; choose e.g. --{name} {}",
                readable(interval),
                readable(dt),
                readable(dt * steps.round().max(1.0))
            ),
        ));
    }
    Ok(())
}

/// A run's integration and observation settings.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RunPlan {
    pub integration: Integration,
    pub observation: Observation,
}

/// A moment at which the driver stops to record.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Event {
    /// For fixed-step schemes the step index; the time is `step * dt`.
    pub step: u64,
    pub time: f64,
    pub sample: bool,
    /// Index into `snapshot_times`, if a snapshot is due.
    pub snapshot: Option<usize>,
    /// Whether the energy is due.
    pub energy: bool,
}

impl RunPlan {
    /// Whether the run reads the work its dampers and drag take: only with the energy
    /// series (energy.csv's `dissipated`). Where it does not, the CPU schemes and the GPU
    /// kernels leave that power out of their passes, the states the same (BENCHMARKS.md,
    /// "The dissipated work where nothing reads it", "Probes recorded by selects").
    pub fn sums_dissipated_work(&self) -> bool {
        self.observation.energy_dt.is_some()
    }

    /// Steps of a fixed-step scheme per sample interval.
    pub fn steps_per_sample(&self) -> u64 {
        (self.observation.sample_dt / self.integration.dt).round() as u64
    }

    /// Checks the settings on their own (independent of any chain).
    pub fn validate(&self) -> Result<()> {
        let i = &self.integration;
        let o = &self.observation;
        let positive = |name: &str, x: f64, fix: &str| -> Result<()> {
            if x.is_finite() && x > 0.0 {
                Ok(())
            } else {
                Err(Error::invalid(name, format!("must be a finite number > 0, got {x}; {fix}")))
            }
        };
        positive("dt", i.dt, "1e-3 is typical for the paper's chains")?;
        positive("t-end", i.t_end, "the paper's Fig. 1 runs to 20")?;
        positive("sample-dt", o.sample_dt, "0.01 resolves the paper's velocity curves")?;
        if let Some(e) = o.energy_dt {
            positive("energy-dt", e, "0.1 gives 10 energy rows per time unit")?;
        }
        if i.method == Method::Bs {
            if !(i.rtol.is_finite() && i.rtol > 0.0 && i.rtol < 1.0) {
                return Err(Error::invalid("rtol", format!("must lie in (0, 1), got {}; try 1e-10", i.rtol)));
            }
            if i.precision == Precision::F32 && i.rtol < 1e-6 {
                return Err(Error::invalid(
                    "rtol",
                    format!("{} is below what f32 can resolve; use --precision f64 or rtol >= 1e-6", i.rtol),
                ));
            }
            // Below ten rounding units the extrapolation's own rounding exceeds the
            // tolerance: the step size then shrinks towards the time's resolution, where
            // steps of 1e-15 crawl rather than fail (rtol 1e-20 ran for minutes).
            if i.rtol < F64_RTOL_FLOOR {
                return Err(Error::invalid(
                    "rtol",
                    format!(
                        "{} is below what f64 can resolve (ten times its rounding unit); use rtol >= {:.1e} \
                         (1e-12 is already a tight reference)",
                        readable(i.rtol),
                        F64_RTOL_FLOOR
                    ),
                ));
            }
            if let Some(atol) = i.atol {
                positive("atol", atol, "it defaults to rtol times the chain's largest kick or drive speed")?;
            }
        } else {
            whole_multiple("sample-dt", o.sample_dt, i.dt)?;
            if let Some(e) = o.energy_dt {
                whole_multiple("energy-dt", e, i.dt)?;
            }
        }
        for &t in &o.snapshot_times {
            if !(t.is_finite() && (0.0..=i.t_end).contains(&t)) {
                return Err(Error::invalid(
                    "snapshot-at",
                    format!("time {t} is outside the run 0..{}; choose times within --t-end", i.t_end),
                ));
            }
        }
        Ok(())
    }

    /// Checks the settings against one chain: probes inside it, a stable step, a record
    /// that fits in memory.
    pub fn validate_for(&self, chain: &Chain) -> Result<()> {
        self.validate_probes(chain)?;
        self.validate_drive(chain)?;
        self.validate_for_stability(chain)?;
        self.validate_memory([chain.grains()])
    }

    /// Bytes a run holds at its peak for one chain of `grains`: its record (the sample
    /// times, each probe's velocity and displacement at them, the energy series of time,
    /// energy, dissipated and drive work, and the snapshots), held until the run ends, and
    /// the results' arrays gathered from it (`RECORD_PEAK`).
    pub fn memory_per_chain(&self, grains: usize) -> f64 {
        let o = &self.observation;
        let samples = self.moments(o.sample_dt);
        let energies = o.energy_dt.map_or(0.0, |e| self.moments(e));
        let snapshots = o.snapshot_times.len() as f64;
        let values = samples * (1.0 + 2.0 * o.probes.len() as f64)
            + 4.0 * energies
            + snapshots * (1.0 + grains as f64);
        RECORD_PEAK * 8.0 * values
    }

    /// Checks that what a run of chains of `grains` holds until it ends
    /// ([`RunPlan::memory_per_chain`], summed) fits in this machine's memory: a run that
    /// cannot would be ended by the system, hours in and with nothing written, where this
    /// names the setting to change.
    pub fn validate_memory(&self, grains: impl IntoIterator<Item = usize>) -> Result<()> {
        let Some(memory) = physical_memory() else { return Ok(()) };
        let (mut needed, mut chains) = (0.0, 0);
        for n in grains {
            needed += self.memory_per_chain(n);
            chains += 1;
        }
        if needed <= memory {
            return Ok(());
        }
        let o = &self.observation;
        let samples = self.moments(o.sample_dt);
        // A power of ten that would fit with room to spare (and is a whole number of any
        // decimal step).
        let coarser = 10f64.powf((o.sample_dt * (2.0 * needed / memory).max(2.0)).log10().ceil());
        Err(Error::invalid(
            "sample-dt",
            format!(
                "the run would hold {} GiB in memory ({} samples to t_end = {} for each of {} chain(s), \
                 with {} probe(s), the energy series and snapshots), more than this machine's {} GiB; \
                 raise --sample-dt (and --energy-dt) to {} or more, record fewer probes or chains at a time, \
                 or lower --t-end",
                readable((needed / GIB * 10.0).round() / 10.0),
                readable(samples),
                readable(self.integration.t_end),
                chains,
                o.probes.len(),
                readable((memory / GIB * 10.0).round() / 10.0),
                readable(coarser),
            ),
        ))
    }

    /// The shortest time scale of `drive` where this plan cannot resolve it: a drive's
    /// must span two probe samples (Nyquist) and ten steps.
    pub fn unresolved_drive_scale(&self, drive: &Drive) -> Option<f64> {
        let scale = drive.signal.time_scale();
        (scale < 2.0 * self.observation.sample_dt || scale < 10.0 * self.integration.dt).then_some(scale)
    }

    fn validate_drive(&self, chain: &Chain) -> Result<()> {
        let Some(drive) = &chain.spec.drive else { return Ok(()) };
        let (sample_dt, dt) = (self.observation.sample_dt, self.integration.dt);
        if let Some(scale) = self.unresolved_drive_scale(drive) {
            return Err(Error::invalid(
                "drive",
                format!(
                    "its shortest time scale (period, width, duration or sample spacing) is {scale}, which \
                     probes sampled every {sample_dt} with steps of {dt} cannot resolve; use --sample-dt {:.1e} \
                     or less (and --dt at most a tenth of it), or a slower drive",
                    scale / 2.0
                ),
            ));
        }
        Ok(())
    }

    fn validate_probes(&self, chain: &Chain) -> Result<()> {
        let n = chain.grains();
        for &p in &self.observation.probes {
            if p < 1 || p > n {
                return Err(Error::invalid(
                    "probe",
                    format!("grain {p} is outside the chain 1..{n}; probes are grain numbers from the top"),
                ));
            }
        }
        Ok(())
    }

    /// Checks that the fixed step is stable for `chain` (unless allowed otherwise).
    pub fn validate_for_stability(&self, chain: &Chain) -> Result<()> {
        let i = &self.integration;
        if let Some(limit) = stable_dt_limit(chain, i.method) {
            if i.dt > limit && !i.allow_unstable {
                return Err(Error::invalid(
                    "dt",
                    format!(
                        "{} exceeds the estimated stability limit {:.3e} of {} for this chain (stiffest \
                         contact with the lightest grain {}); use --dt {:.1e} or smaller, or --allow-unstable",
                        i.dt,
                        limit,
                        i.method,
                        readable(chain.mass.iter().cloned().fold(f64::INFINITY, f64::min)),
                        limit * 0.5
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The tolerance for a chain whose motion has velocity scale `scale`
    /// (`Chain::velocity_scale`).
    pub fn tolerance(&self, scale: f64) -> Tolerance {
        let rtol = self.integration.rtol;
        let atol = self.integration.atol.unwrap_or(rtol * scale.abs().max(f64::MIN_POSITIVE));
        Tolerance { rtol, atol }
    }

    /// The step a fixed-step scheme ends on: t_end / dt, rounded up past rounding noise.
    pub fn end_step(&self) -> u64 {
        (self.integration.t_end / self.integration.dt * (1.0 - 1e-12)).ceil() as u64
    }

    /// Number of sample times, `0, sample_dt, ...` up to `t_end`.
    pub fn sample_count(&self) -> usize {
        self.moments(self.observation.sample_dt) as usize
    }

    /// Number of times `0, interval, ...` up to `t_end` (past rounding noise), in f64: a
    /// mistyped t_end makes counts beyond usize.
    fn moments(&self, interval: f64) -> f64 {
        (self.integration.t_end / interval * (1.0 + 1e-12)).floor() + 1.0
    }

    /// The ordered moments to stop at: samples, snapshots, energies and the end, one event
    /// per distinct time with its flags merged. They are made as a run takes them: a long
    /// run has as many as samples, and a list of them would take more memory than one
    /// probe's record.
    pub fn events(&self) -> Events<'_> {
        let i = &self.integration;
        let o = &self.observation;
        let fixed = i.method != Method::Bs;
        let dt = i.dt;
        let at = move |t: f64| -> (u64, f64) {
            if fixed {
                let step = (t / dt).round() as u64;
                (step, step as f64 * dt)
            } else {
                (0, t)
            }
        };
        let blank =
            |(step, time): (u64, f64)| Event { step, time, sample: false, snapshot: None, energy: false };
        let stride = self.steps_per_sample();
        let sample_dt = o.sample_dt;
        let samples = (0..self.sample_count()).map(move |s| {
            let when = if fixed {
                (s as u64 * stride, s as f64 * stride as f64 * dt)
            } else {
                at(s as f64 * sample_dt)
            };
            Event { sample: true, ..blank(when) }
        });
        let mut snapshots: Vec<Event> = o
            .snapshot_times
            .iter()
            .enumerate()
            .map(|(idx, &t)| Event { snapshot: Some(idx), ..blank(at(t)) })
            .collect();
        snapshots.sort_by(|a, b| a.time.total_cmp(&b.time));
        let energies = o.energy_dt.into_iter().flat_map(move |e| {
            (0..self.moments(e) as usize).map(move |k| Event { energy: true, ..blank(at(k as f64 * e)) })
        });
        let end_step = self.end_step();
        let end = blank(if fixed { (end_step, end_step as f64 * dt) } else { (0, i.t_end) });
        // In the order a stable sort by time keeps the events of one time in.
        let streams: [Box<dyn Iterator<Item = Event> + '_>; 4] = [
            Box::new(samples),
            Box::new(snapshots.into_iter()),
            Box::new(energies),
            Box::new(std::iter::once(end)),
        ];
        Events { streams: streams.map(Iterator::peekable) }
    }
}

/// [`RunPlan::events`]: four streams each in time order (samples, snapshots, energies, the
/// end), merged as they are taken.
pub struct Events<'a> {
    streams: [std::iter::Peekable<Box<dyn Iterator<Item = Event> + 'a>>; 4],
}

impl Events<'_> {
    /// The stream whose next event comes first; of several at one time, the first stream.
    fn first(&mut self) -> Option<usize> {
        let mut first: Option<(usize, f64)> = None;
        for (k, stream) in self.streams.iter_mut().enumerate() {
            if let Some(e) = stream.peek() {
                if first.is_none_or(|(_, t)| e.time.total_cmp(&t).is_lt()) {
                    first = Some((k, e.time));
                }
            }
        }
        first.map(|(k, _)| k)
    }
}

impl Iterator for Events<'_> {
    type Item = Event;

    fn next(&mut self) -> Option<Event> {
        let k = self.first()?;
        let mut merged = self.streams[k].next()?;
        while let Some(k) = self.first() {
            let e = *self.streams[k].peek().expect("the first stream has an event");
            if merged.step != e.step || (merged.time - e.time).abs() > 1e-12 * e.time.abs() {
                break;
            }
            self.streams[k].next();
            merged.sample |= e.sample;
            merged.energy |= e.energy;
            merged.snapshot = merged.snapshot.or(e.snapshot);
        }
        Some(merged)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::ChainSpec;

    /// The moments as a list: every sample, snapshot, energy and the end, sorted by time
    /// (stably), those of one step and time merged into one (how the events were made
    /// before they were made as a run takes them).
    fn sorted_and_merged(plan: &RunPlan) -> Vec<Event> {
        let (i, o) = (&plan.integration, &plan.observation);
        let fixed = i.method != Method::Bs;
        let at = |t: f64| if fixed { ((t / i.dt).round() as u64, (t / i.dt).round() * i.dt) } else { (0, t) };
        let blank = |(step, time)| Event { step, time, sample: false, snapshot: None, energy: false };
        let stride = plan.steps_per_sample();
        let mut all: Vec<Event> = (0..plan.sample_count())
            .map(|s| {
                let when = if fixed {
                    (s as u64 * stride, s as f64 * stride as f64 * i.dt)
                } else {
                    at(s as f64 * o.sample_dt)
                };
                Event { sample: true, ..blank(when) }
            })
            .collect();
        all.extend(
            o.snapshot_times.iter().enumerate().map(|(k, &t)| Event { snapshot: Some(k), ..blank(at(t)) }),
        );
        if let Some(e) = o.energy_dt {
            let count = (i.t_end / e * (1.0 + 1e-12)).floor() as usize + 1;
            all.extend((0..count).map(|k| Event { energy: true, ..blank(at(k as f64 * e)) }));
        }
        let end = plan.end_step();
        all.push(blank(if fixed { (end, end as f64 * i.dt) } else { (0, i.t_end) }));
        all.sort_by(|a, b| a.time.total_cmp(&b.time));
        let mut merged: Vec<Event> = Vec::new();
        for e in all {
            match merged.last_mut() {
                Some(last) if last.step == e.step && (last.time - e.time).abs() <= 1e-12 * e.time.abs() => {
                    last.sample |= e.sample;
                    last.energy |= e.energy;
                    last.snapshot = last.snapshot.or(e.snapshot);
                }
                _ => merged.push(e),
            }
        }
        merged
    }

    #[test]
    fn events_are_every_moment_in_time_order_each_time_once() {
        for method in [Method::Verlet, Method::Bs] {
            for energy_dt in [None, Some(0.1), Some(0.35)] {
                let plan = RunPlan {
                    integration: Integration { method, t_end: 2.05, ..Integration::default() },
                    observation: Observation {
                        sample_dt: 0.05,
                        // Unsorted, repeated, between steps, at a sample, at the end.
                        snapshot_times: vec![1.5, 0.3, 0.3, 0.12345, 2.05, 0.0],
                        energy_dt,
                        ..Observation::default()
                    },
                };
                let events: Vec<Event> = plan.events().collect();
                assert_eq!(events, sorted_and_merged(&plan), "{method:?}, energy every {energy_dt:?}");
                assert!(
                    events.windows(2).all(|w| w[0].time < w[1].time),
                    "{method:?}: strictly in time order"
                );
                assert_eq!(events.iter().filter(|e| e.sample).count(), plan.sample_count());
                let seen: Vec<usize> = events.iter().filter_map(|e| e.snapshot).collect();
                assert_eq!(seen.len(), 5, "the repeated snapshot time is one event: {seen:?}");
                assert_eq!(
                    events.last().map(|e| e.time),
                    Some(2.05f64).map(|t| if method == Method::Bs {
                        t
                    } else {
                        plan.end_step() as f64 * plan.integration.dt
                    })
                );
            }
        }
    }

    #[test]
    fn memory_per_chain_counts_the_record_values() {
        let plan = RunPlan {
            integration: Integration { t_end: 1.0, ..Integration::default() },
            observation: Observation {
                probes: vec![1, 2],
                sample_dt: 0.5,
                snapshot_times: vec![0.5],
                energy_dt: Some(0.25),
            },
        };
        // 3 samples of time and two probes' v and psi, 5 energy rows of 4 values, one
        // snapshot of 10 grains and its time.
        assert_eq!(plan.memory_per_chain(10), RECORD_PEAK * 8.0 * (3.0 * 5.0 + 5.0 * 4.0 + 11.0));
    }

    #[test]
    #[cfg(unix)]
    fn a_record_larger_than_the_machine_is_refused_naming_the_sampling() {
        let chain = Chain::new(&ChainSpec::default()).unwrap();
        let mut plan = RunPlan::default();
        plan.validate_for(&chain).expect("the default run fits");
        plan.integration.t_end = 1e12;
        let e = plan.validate_for(&chain).expect_err("1e14 samples do not fit").to_string();
        assert!(e.starts_with("invalid sample-dt: the run would hold"), "{e}");
        assert!(e.contains("1e14 samples") && e.contains("--sample-dt") && e.contains("--t-end"), "{e}");
        // Chains that fit one by one but not together.
        plan.integration.t_end = 1e4;
        plan.validate_for(&chain).expect("one chain of 1e6 samples fits");
        let memory = physical_memory().expect("a unix machine says its memory");
        let chains = (2.0 * memory / plan.memory_per_chain(chain.grains())).ceil() as usize;
        let e = plan.validate_memory(vec![chain.grains(); chains]).expect_err("twice the memory").to_string();
        assert!(e.contains(&format!("each of {chains} chain(s)")), "{e}");
    }
}
