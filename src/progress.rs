//! [`Progress`]: how long-running library calls report how far they are, without
//! printing. The command line shows it as a bar; Python or a test may ignore it. The
//! integrators count how far a unit of work has come in an [`UnderWay`], which the
//! drivers of units of work (durable folders, a search's rounds) report as
//! [`Progress::part`] while the unit runs ([`reporting`]).

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

/// Receives progress reports of a long-running call (a durable run, a sweep).
pub trait Progress: Sync {
    /// Work of `total` items (`unit`: "chains", "points") is about to start.
    fn start(&self, total: usize, unit: &str);
    /// `done` more items are finished; `status` is a short rate or remark.
    fn advance(&self, done: usize, status: &str);
    /// The work is over (finished or stopped).
    fn finish(&self);
    /// The `items` of the unit of work under way (those of the next
    /// [`Progress::advance`]) are `share` (0 to 1) done: a report while it runs, such as
    /// one long chain.
    fn part(&self, items: usize, share: f64) {
        let _ = (items, share);
    }
    /// How long a unit of work runs between two [`Progress::part`] reports: a quarter of
    /// a second, about as often as a person reads a bar; a receiver that checks the
    /// reports (a test) may ask for them more often, so that a unit of any speed reports.
    fn period(&self) -> Duration {
        Duration::from_millis(250)
    }
}

/// Reports nowhere.
pub struct Silent;

impl Progress for Silent {
    fn start(&self, _: usize, _: &str) {}
    fn advance(&self, _: usize, _: &str) {}
    fn finish(&self) {}
}

/// How far the chains of a unit of work under way have come, for a report while it runs
/// (a long chain is one unit): the integrators add each chain's progress in millionths of
/// the run's end time as they go, from whichever thread runs it, and
/// [`UnderWay::share`] reads it from another.
#[derive(Debug)]
pub struct UnderWay {
    done: AtomicU64,
    chains_per_item: AtomicU64,
}

impl Default for UnderWay {
    fn default() -> UnderWay {
        UnderWay { done: AtomicU64::new(0), chains_per_item: AtomicU64::new(1) }
    }
}

impl UnderWay {
    const WHOLE: u64 = 1_000_000;

    /// `chains` chains have each gone from `from` to `to`, as fractions of the end time.
    pub fn advanced(&self, chains: usize, from: f64, to: f64) {
        let part = |x: f64| (x.clamp(0.0, 1.0) * Self::WHOLE as f64).round() as u64;
        self.done.fetch_add(chains as u64 * part(to).saturating_sub(part(from)), Ordering::Relaxed);
    }

    /// Each item of the unit runs as `chains` chains of the same end time (a scatter
    /// point beside its impurity-free twin: 2); one unless set.
    pub fn set_chains_per_item(&self, chains: usize) {
        self.chains_per_item.store(chains.max(1) as u64, Ordering::Relaxed);
    }

    /// How far the count has come, to go back to with [`UnderWay::rewind`].
    pub fn mark(&self) -> u64 {
        self.done.load(Ordering::Relaxed)
    }

    /// Takes back what was counted since `mark`: an attempt that failed (a GPU fault) and
    /// runs its chains again counts them once.
    pub fn rewind(&self, mark: u64) {
        let since = self.done.load(Ordering::Relaxed).saturating_sub(mark);
        self.done.fetch_sub(since, Ordering::Relaxed);
    }

    /// The share done of a unit of `items` items, from 0 to 1.
    pub fn share(&self, items: usize) -> f64 {
        let chains = items.max(1) as u64 * self.chains_per_item.load(Ordering::Relaxed);
        (self.done.load(Ordering::Relaxed) as f64 / (chains * Self::WHOLE) as f64).min(1.0)
    }
}

/// Runs `work`, the unit of work of `items` items, and meanwhile reports to `progress` the
/// share of it done that `under_way` counts, every [`Progress::period`] (a unit shorter
/// than that never reports); the unit's end wakes the reporter, so that the next unit
/// does not wait for it.
pub fn reporting<T>(
    progress: &dyn Progress,
    under_way: &UnderWay,
    items: usize,
    work: impl FnOnce() -> T,
) -> T {
    let finished = AtomicBool::new(false);
    std::thread::scope(|s| {
        let (period, finished) = (progress.period(), &finished);
        let reporter = s.spawn(move || loop {
            std::thread::park_timeout(period);
            if finished.load(Ordering::Acquire) {
                break;
            }
            let share = under_way.share(items);
            if share > 0.0 {
                progress.part(items, share);
            }
        });
        let out = work();
        finished.store(true, Ordering::Release);
        reporter.thread().unpark();
        out
    })
}

/// What a running ensemble is watched by: a flag that stops it at its next stop to
/// record, and a count of how far it has come. Either may be absent.
#[derive(Clone, Copy, Debug, Default)]
pub struct Watch<'a> {
    pub stop: Option<&'a AtomicBool>,
    pub under_way: Option<&'a UnderWay>,
}

impl Watch<'_> {
    /// Whether the stop flag is set.
    pub fn stopped(&self) -> bool {
        self.stop.is_some_and(|s| s.load(Ordering::Relaxed))
    }

    /// [`UnderWay::advanced`], where there is a count.
    pub fn advanced(&self, chains: usize, from: f64, to: f64) {
        if let Some(u) = self.under_way {
            u.advanced(chains, from, to);
        }
    }

    /// [`UnderWay::mark`], where there is a count (0 where there is none).
    pub fn mark(&self) -> u64 {
        self.under_way.map_or(0, UnderWay::mark)
    }

    /// [`UnderWay::rewind`], where there is a count.
    pub fn rewind(&self, mark: u64) {
        if let Some(u) = self.under_way {
            u.rewind(mark);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn under_way_counts_each_chains_share_of_its_end_time() {
        let u = UnderWay::default();
        assert_eq!(u.share(2), 0.0);
        u.advanced(2, 0.0, 0.25);
        assert_eq!(u.share(2), 0.25);
        // One chain's steps past its end, by rounding, count as its end.
        u.advanced(1, 0.25, 1.0 + 1e-9);
        assert_eq!(u.share(2), 0.625);
        u.advanced(1, 0.25, 1.0 - 1e-9);
        assert_eq!(u.share(2), 1.0);
        u.advanced(2, 0.0, 1.0);
        assert_eq!(u.share(2), 1.0, "never past the whole");
    }

    #[test]
    fn a_rewound_count_forgets_what_an_attempt_counted_and_only_that() {
        let u = UnderWay::default();
        u.advanced(1, 0.0, 0.5);
        let mark = u.mark();
        u.advanced(2, 0.5, 0.75);
        u.rewind(mark);
        assert_eq!(u.share(2), 0.25);
        u.advanced(2, 0.5, 1.0);
        assert_eq!(u.share(2), 0.75, "the attempt run again is counted once");
    }

    /// Reports every minute.
    struct Patient;

    impl Progress for Patient {
        fn start(&self, _: usize, _: &str) {}
        fn advance(&self, _: usize, _: &str) {}
        fn finish(&self) {}
        fn period(&self) -> Duration {
            Duration::from_secs(60)
        }
    }

    #[test]
    fn a_unit_of_work_ends_without_waiting_for_its_reporters_period() {
        let started = std::time::Instant::now();
        let out = reporting(&Patient, &UnderWay::default(), 1, || 7);
        assert_eq!(out, 7);
        let waited = started.elapsed();
        assert!(waited < Duration::from_secs(30), "the unit's end wakes the reporter: {waited:?}");
    }

    #[test]
    fn under_way_counts_an_item_of_two_chains_done_when_both_are() {
        let u = UnderWay::default();
        u.set_chains_per_item(2);
        u.advanced(2, 0.0, 0.5);
        assert_eq!(u.share(2), 0.25);
        u.advanced(3, 0.5, 1.0);
        assert_eq!(u.share(2), 0.625);
    }
}
