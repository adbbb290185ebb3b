//! Measurements on probe series: peaks (first and second extrema above a noise
//! threshold, as the paper uses them) and power-law fits in log-log.

pub mod arrival;
pub mod figures;
pub mod files;
pub mod fit;
pub mod peaks;
pub mod production;
pub mod reproduce;
pub mod scatter;
pub mod sweep;
