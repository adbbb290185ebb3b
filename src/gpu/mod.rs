//! The GPU ensemble engine on wgpu: one small context ([`GpuContext`]: adapter, device,
//! queue, cached pipelines), the WGSL kernels in `shaders/` assembled for a precision and
//! size ([`shaders`]), the batched ensemble driver ([`engine`]) that fills the same
//! [`crate::simulate::ChainRecord`]s as the CPU driver, and the card's measured
//! sqrt+division ceiling ([`ceiling`]) for the benchmarks.

pub mod ceiling;
pub mod context;
pub mod engine;
pub mod shaders;

pub use context::{AdapterChoice, GpuContext};
pub use engine::{gpu_supports, GpuRun, HaloExchange};
