//! The physical model of PHYSICS.md: what a chain is ([`ChainSpec`]), its exact static
//! equilibrium and per-contact constants ([`Chain`]), the displacement-form contact
//! forces ([`forces`]) and the energy relative to equilibrium ([`energy`]).
//!
//! Conventions (binding, from PHYSICS.md): grains `j = 1..N` are counted from the top and
//! gravity points down (+x). Contact `k` sits below grain `k`; contact `N` is grain `N` on
//! the wall. In code, arrays are 0-based: grain `j` lives at index `j - 1`, and so does
//! contact `k`. The state is the displacement `psi_j` from equilibrium (down = +) and the
//! velocity `v_j`; absolute positions are never integrated.

pub mod chain;
pub mod energy;
pub mod forces;
pub mod general;
pub mod params;
pub mod small_strain;

pub use chain::{Chain, ChainConstants, ForceScratch};
pub use forces::ContactLaw;
pub use general::{Damping, DampingLaw, Drive, DriveKind, End, Kick, Profile, Signal};
pub use params::{Bottom, ChainSpec, Impurities};
pub use small_strain::{Forces, SmallStrain};
