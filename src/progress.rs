//! [`Progress`]: how long-running library calls report how far they are, without
//! printing. The command line shows it as a bar; Python or a test may ignore it.

/// Receives progress reports of a long-running call (a durable run, a sweep).
pub trait Progress: Sync {
    /// Work of `total` items (`unit`: "chains", "points") is about to start.
    fn start(&self, total: usize, unit: &str);
    /// `done` more items are finished; `status` is a short rate or remark.
    fn advance(&self, done: usize, status: &str);
    /// The work is over (finished or stopped).
    fn finish(&self);
}

/// Reports nowhere.
pub struct Silent;

impl Progress for Silent {
    fn start(&self, _: usize, _: &str) {}
    fn advance(&self, _: usize, _: &str) {}
    fn finish(&self) {}
}
