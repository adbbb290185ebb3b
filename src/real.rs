//! The floating-point switch between f32 and f64 (rapier's `Real`, made generic).
//!
//! Every integrator and force law is written once over [`Real`], so the CPU can run
//! in f32 exactly the arithmetic an f32 GPU kernel performs, and in f64 as the
//! reference.

use std::fmt::{Debug, Display};

/// A floating-point type the simulator can integrate in.
pub trait Real:
    num_traits::Float
    + num_traits::FromPrimitive
    + num_traits::ToPrimitive
    + bytemuck::Pod
    + Default
    + Send
    + Sync
    + Debug
    + Display
    + std::ops::AddAssign
    + std::ops::SubAssign
    + std::ops::MulAssign
    + 'static
{
    /// The precision, as the user names it.
    const PRECISION: Precision;

    /// Converts from f64, rounding to nearest.
    #[inline(always)]
    fn of(x: f64) -> Self {
        <Self as num_traits::FromPrimitive>::from_f64(x).expect("every f64 converts to a float")
    }

    /// Converts to f64 (exact for f32 and f64).
    #[inline(always)]
    fn f64(self) -> f64 {
        <Self as num_traits::ToPrimitive>::to_f64(&self).expect("every float converts to f64")
    }
}

impl Real for f32 {
    const PRECISION: Precision = Precision::F32;
}

impl Real for f64 {
    const PRECISION: Precision = Precision::F64;
}

/// Arithmetic precision of an integration.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    F32,
    F64,
}

impl Precision {
    /// The name used on the command line and in output files.
    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::F64 => "f64",
        }
    }

    /// Machine epsilon of this precision.
    pub fn epsilon(self) -> f64 {
        match self {
            Precision::F32 => f32::EPSILON as f64,
            Precision::F64 => f64::EPSILON,
        }
    }
}

impl std::fmt::Display for Precision {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}
