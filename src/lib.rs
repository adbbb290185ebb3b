//! # gchain
//!
//! An ensemble simulator for vertical granular chains: many independent chains of
//! elastic beads under gravity, each kicked at the top, advanced at once on the GPU
//! (WGSL compute through wgpu) or on the CPU, and measured the way the seed paper
//! (Xu, impulse scattering off light impurities) measures them.
//!
//! The front door is [`Ensemble`]: describe the chains (the axes of an
//! [`EnsembleSpec`], whose cartesian product they are), adjust the plan, run, and read
//! the probe series as one dense `[chain][probe][sample]` array:
//!
//! ```
//! use gchain::{BackendChoice, Ensemble, EnsembleSpec};
//!
//! fn main() -> gchain::Result<()> {
//!     // Two 400-grain columns, five light impurities around grain 200, kicked with v_i = 0.1 and 1.
//!     let spec = EnsembleSpec { grains: vec![400], impurity_depth: vec![200], impulse: vec![0.1, 1.0], ..Default::default() };
//!     let ensemble = Ensemble::new(&spec)?.t_end(4.0).probes(&[100]).backend(BackendChoice::Cpu).verify(1);
//!     let results = ensemble.run()?;
//!     assert_eq!(results.v.shape(), [2, 1, 401]); // [chain][probe][sample], a sample every 0.01
//!     let peak = |row| results.v.series(row, 0).iter().fold(0.0f64, |m, v| m.max(v.abs()));
//!     println!("peak velocity at grain 100: {:.4} and {:.4}", peak(0), peak(1));
//!     assert!(results.verified()); // Verlet at dt = 1e-3 within its error of Bulirsch-Stoer
//!     Ok(())
//! }
//! ```
//!
//! Modules, each using only those above it in this list:
//! - [`real`], [`error`], [`axes`], [`progress`]: precision, the error type, parameter
//!   spaces, progress reports;
//! - [`model`]: chains, their exact static equilibrium, contact forces, energy;
//! - [`integrate`]: CPU integrators (velocity Verlet, RK4, Bulirsch-Stoer) over [`Real`];
//! - [`simulate`]: run plans, records, the native CPU ensemble driver, verification;
//! - [`gpu`]: the wgpu ensemble engine (WGSL kernels in `shaders/`, one CPU twin each);
//! - [`backend`]: the choice between the CPU driver and the GPU engine;
//! - [`ensemble`]: [`Ensemble`] -> [`Results`], in memory;
//! - [`io`]: atomic files and the writers of [`Results`];
//! - [`durable`]: resumable, shardable result folders and the one driver that fills them;
//! - [`throughput`]: grain-steps per second of each backend, for `gchain bench`;
//! - [`experiment`]: arrivals, peaks, scattering sweeps, fits, figures, the reproduction;
//! - [`config`]: run files and sweep files (TOML).
//!
//! The command-line interface (`gchain`) is a thin layer over this library, and the only
//! part that prints; the library logs (`log`) or returns.

pub mod axes;
pub mod backend;
pub mod config;
pub mod durable;
pub mod ensemble;
pub mod error;
pub mod experiment;
pub mod gpu;
pub mod integrate;
pub mod io;
pub mod model;
pub mod progress;
pub mod real;
pub mod simulate;
pub mod throughput;

/// The README's code blocks, run as doctests (its library example is this page's).
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;

pub use backend::BackendChoice;
pub use ensemble::{Ensemble, EnsembleSpec, Results};
pub use error::{Error, Result};
pub use real::{Precision, Real};
