//! Running ensembles of chains: the validated plan of a run ([`RunPlan`]), what is
//! recorded of each chain ([`ChainRecord`]) and the native CPU driver ([`cpu`]).
//! The GPU engine fills the same records.

pub mod cpu;
pub mod plan;
pub mod record;
pub mod verify;

pub use plan::{Event, Integration, Observation, RunPlan};
pub use record::{ChainRecord, Failure};
