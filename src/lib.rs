//! # gchain
//!
//! An ensemble simulator for vertical granular chains: many independent chains of
//! elastic beads under gravity, each kicked at the top, advanced at once on the GPU
//! (WGSL compute through wgpu) or on the CPU, and measured the way the seed paper
//! (Xu, impulse scattering off light impurities) measures them.
//!
//! Modules, in the one direction of dependency:
//! - [`model`]: chains, their exact static equilibrium, contact forces, energy;
//! - [`integrate`]: CPU integrators (velocity Verlet, RK4, Bulirsch-Stoer) over [`Real`];
//! - [`simulate`]: run plans, records and the native CPU ensemble driver;
//! - [`gpu`]: the wgpu ensemble engine (WGSL kernels in `shaders/`);
//! - [`backend`]: the choice between the CPU driver and the GPU engine;
//! - [`output`]: result files (CSV, run.json);
//! - [`throughput`]: grain-steps per second of each backend, for `gchain bench`;
//! - [`experiment`]: peaks and power-law fits of probe series.
//!
//! The command-line interface (`gchain`) is a thin layer over this library.

pub mod axes;
pub mod backend;
pub mod config;
pub mod durable;
pub mod ensemble;
pub mod error;
pub mod experiment;
pub mod gpu;
pub mod integrate;
pub mod model;
pub mod output;
pub mod real;
pub mod simulate;
pub mod throughput;

pub use error::{Error, Result};
pub use real::{Precision, Real};
