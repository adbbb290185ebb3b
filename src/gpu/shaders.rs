//! WGSL sources and their assembly: one source per integrator (`shaders/verlet.wgsl`,
//! `shaders/rk4.wgsl`) after the shared `shaders/chain_common.wgsl` and one of the halo
//! exchanges (`shaders/halo_workgroup.wgsl`, `shaders/halo_subgroup.wgsl`), with the real type,
//! the grains per thread, the workgroup size and the contact exponent substituted as
//! constants in a short header. Every assembled source can be validated by naga
//! ([`validate`]) without a GPU.

use crate::error::{Error, Result};
use crate::integrate::Method;
use crate::model::small_strain::{degree, inner_degree, SmallStrain};
use crate::model::ContactLaw;
use crate::model::{DriveKind, End};
use crate::real::Precision;
use crate::real::Real;

pub const COMMON: &str = include_str!("../../shaders/chain_common.wgsl");
pub const VERLET: &str = include_str!("../../shaders/verlet.wgsl");
pub const RK4: &str = include_str!("../../shaders/rk4.wgsl");
pub const HALO_WORKGROUP: &str = include_str!("../../shaders/halo_workgroup.wgsl");
pub const HALO_SUBGROUP: &str = include_str!("../../shaders/halo_subgroup.wgsl");

/// What a compiled kernel is specialised for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct KernelKey {
    pub method: Method,
    pub precision: Precision,
    /// Grains per thread.
    pub grains_per_thread: u32,
    /// Threads per workgroup (= per chain).
    pub workgroup_size: u32,
    /// Twice the contact exponent (3 for Hertz).
    pub twice_p: u32,
    /// Chains kept in registers (`verlet`, `rk4`) or in global memory (`verlet_global`,
    /// `rk4_global`, for chains too long to keep resident; `grains_per_thread` is then 1).
    pub resident: bool,
    /// Halo exchange by subgroup shuffles, on an adapter whose subgroups all have this
    /// many lanes (`GpuContext::subgroup_size`), for resident chains whose workgroup is a
    /// whole number of them: only the subgroups' edge lanes exchange through workgroup
    /// memory, and a chain one subgroup holds takes no barrier and touches none of it
    /// (its one-entry arrays are declared all the same).
    /// `None`: every thread's edges through workgroup memory.
    pub subgroup_halo: Option<u32>,
    /// The general path: forces that depend on velocity and time, with this damping law,
    /// or `None` for a conservative chain. Driven chains take it too, with their damping
    /// (which may be zero).
    pub damping: Option<crate::model::DampingLaw>,
    /// A driven boundary (general path only): which end, prescribing what. Its signal
    /// comes from the host per dispatch, in `drive_signal`.
    pub drive: Option<(End, DriveKind)>,
    /// Whether the general path sums the work its dampers and drag take (`state` rows 3
    /// and 4), which only a run recording energy reads: without it the kernels leave the
    /// powers out, as the CPU schemes' `with_dissipated_work(false)` do, and the rows keep
    /// their values. False on the conservative path.
    pub dissipated_work: bool,
    /// Small-strain forces (conservative path only): contacts with `|u/delta| <= r` take
    /// the polynomial of src/model/small_strain.rs, its coefficients compiled into the
    /// kernel, `1/delta` in a fifth constant row.
    pub small_strain: bool,
}

impl KernelKey {
    /// Threads per chain x grains per thread (`256x8`, `32x32/sg` with the subgroup halo
    /// exchange), or `global/256` for the global-memory kernels.
    pub fn layout_name(&self) -> String {
        if self.resident {
            let halo = if self.subgroup_halo.is_some() { "/sg" } else { "" };
            format!("{}x{}{halo}", self.workgroup_size, self.grains_per_thread)
        } else {
            format!("global/{}", self.workgroup_size)
        }
    }

    /// The kernel's entry point, named like its CPU twin.
    pub fn entry_point(&self) -> &'static str {
        match (self.method, self.resident) {
            (Method::Verlet, true) => "verlet",
            (Method::Verlet, false) => "verlet_global",
            (Method::Rk4, true) => "rk4",
            (Method::Rk4, false) => "rk4_global",
            (Method::Bs, _) => unreachable!("Bulirsch-Stoer runs on the CPU only"),
        }
    }

    /// Grains per chain in the buffers for chains of up to `n` grains.
    pub fn padded(&self, n: usize) -> u32 {
        if self.resident {
            self.grains_per_thread * self.workgroup_size
        } else {
            (n as u32).div_ceil(self.workgroup_size) * self.workgroup_size
        }
    }

    /// Where, in a state row, the per-thread values of the thread that owns `grain` sit:
    /// at that thread's first grain. A register kernel's thread holds G consecutive
    /// grains; a global-memory kernel's thread t the grains t, t + WG, t + 2 WG, ...
    pub fn thread_slot(&self, grain: usize) -> usize {
        if self.resident {
            let g = self.grains_per_thread as usize;
            grain / g * g
        } else {
            grain % self.workgroup_size as usize
        }
    }

    /// Rows of `padded` values per chain in `state`: psi, v, a; on the general path the
    /// work its dampers and drag took so far and their power at the last evaluation, and
    /// with a drive the drive's work so far and its power at the last evaluation, each
    /// summed per thread ([`KernelKey::thread_slot`]; only the driven grain's thread has
    /// the drive's nonzero).
    pub fn state_rows(&self) -> u32 {
        match (self.damping, self.drive) {
            (None, _) => 3,
            (Some(_), None) => 5,
            (Some(_), Some(_)) => 7,
        }
    }

    /// Rows of `padded` values per chain in `grain_const`: 1/m, delta, sqrt(delta), the
    /// static force; with small-strain forces 1/delta; on the general path the chain's
    /// damper scale (gamma p or c, a contact's coefficient being it times eta_k under the
    /// hertz law) and drag in the first two entries of a fifth row, and with a top wall
    /// driven in displacement the wall contact's eta, delta, sqrt(delta) and static force
    /// in the first four of a sixth. The kernels keep the damper scale, not a private
    /// array of coefficients: on lavapipe the general Verlet kernel ran 1.05x faster in
    /// f32 (BENCHMARKS.md, "Dispatches in segments").
    pub fn const_rows(&self) -> u32 {
        match (self.damping, self.drive) {
            (None, _) if self.small_strain => 5,
            (None, _) => 4,
            (Some(_), Some((End::Top, DriveKind::Displacement))) => 6,
            (Some(_), _) => 5,
        }
    }

    /// The kernels' code for the drive: 0 none, 1 top displacement, 2 top force, 3 bottom
    /// displacement, 4 bottom force (a piston).
    pub fn drive_code(&self) -> u32 {
        match self.drive {
            None => 0,
            Some((End::Top, DriveKind::Displacement)) => 1,
            Some((End::Top, DriveKind::Force)) => 2,
            Some((End::Bottom, DriveKind::Displacement)) => 3,
            Some((End::Bottom, DriveKind::Force)) => 4,
        }
    }

    /// Force evaluations per step, each at its own time in the drive's signal table:
    /// Verlet's one, RK4's at t, t + dt/2 (stages 2 and 3) and t + dt.
    pub fn evaluations_per_step(&self) -> u32 {
        match self.method {
            Method::Rk4 => 3,
            _ => 1,
        }
    }

    /// Whether the kernel binds the `scratch` buffer (binding 8): the global-memory
    /// kernels do.
    pub fn uses_scratch(&self) -> bool {
        !self.resident
    }

    /// Rows of `padded` values per chain in `scratch`: the global-memory kernels keep
    /// their contact forces there, and RK4 also its stage displacements and a1, a2, a3; on
    /// the general path Verlet its predicted velocities, RK4 its stage velocities.
    pub fn scratch_rows(&self) -> u32 {
        let general = self.damping.is_some();
        match (self.resident, self.method) {
            (true, _) => 0,
            (false, Method::Rk4) if general => 6,
            (false, Method::Rk4) => 5,
            (false, _) if general => 2,
            (false, _) => 1,
        }
    }

    /// Reals per edge of the halo exchange ([`edge_values`]).
    pub fn edge_values(&self) -> u32 {
        edge_values(self.damping)
    }

    /// Workgroup memory the kernel declares: two double-buffered edge arrays, with an
    /// entry per thread, or with the subgroup halo exchange an entry per subgroup.
    pub fn workgroup_bytes(&self) -> u32 {
        let slots = match self.subgroup_halo {
            Some(lanes) => self.workgroup_size / lanes,
            None => self.workgroup_size,
        };
        halo_workgroup_bytes(self.precision, self.edge_values(), slots)
    }
}

/// Reals per edge of the halo exchange of a kernel with `damping`: the displacement, and on
/// the general path the velocity its dampers need.
pub fn edge_values(damping: Option<crate::model::DampingLaw>) -> u32 {
    if damping.is_some() {
        2
    } else {
        1
    }
}

/// What a kernel of the subgroup halo exchange writes into the batch's layout word, the
/// word of `status` past the chains' ones, where it runs in subgroups other than the
/// full ones of [`KernelKey::subgroup_halo`] lanes that its shuffles assume.
pub const SUBGROUP_LAYOUT_FAULT: u32 = 0;

/// Workgroup memory of a halo exchange with `slots` entries (threads with
/// `shaders/halo_workgroup.wgsl`, subgroups with `shaders/halo_subgroup.wgsl`) and edges of
/// `edge_values` reals: two double-buffered edge arrays.
pub fn halo_workgroup_bytes(precision: Precision, edge_values: u32, slots: u32) -> u32 {
    let real = crate::with_real!(precision, T => std::mem::size_of::<T>()) as u32;
    2 * 2 * slots * edge_values * real
}

/// The complete WGSL source of the kernel `key`.
pub fn source(key: &KernelKey) -> String {
    let body = match key.method {
        Method::Verlet => VERLET,
        Method::Rk4 => RK4,
        Method::Bs => unreachable!("Bulirsch-Stoer runs on the CPU only"),
    };
    format!(
        "// Assembled by gchain: {method} in {real}, {g} grains per thread, {wg} threads per chain, p = {twice}/2.\n\
         alias real = {real};\nconst G: u32 = {g}u;\nconst WG: u32 = {wg}u;\nconst TWICE_P: u32 = {twice}u;\n\
         const TINY: real = {tiny};\nconst DAMPING: u32 = {damping}u;\nconst STATE_ROWS: u32 = {state_rows}u;\n\
         const CONST_ROWS: u32 = {const_rows}u;\nconst DRIVE: u32 = {drive}u;\n\
         const EVALUATIONS: u32 = {evaluations}u;\nconst DISSIPATED_WORK: bool = {dissipated_work};\n{small_strain}\n{edge}\n{COMMON}\n{halo}\n{body}",
        small_strain = small_strain_source(key),
        edge = edge_source(key),
        drive = key.drive_code(),
        evaluations = key.evaluations_per_step(),
        dissipated_work = key.dissipated_work,
        damping = match key.damping {
            None => 0,
            Some(crate::model::DampingLaw::Hertz) => 1,
            Some(crate::model::DampingLaw::Linear) => 2,
        },
        state_rows = key.state_rows(),
        const_rows = key.const_rows(),
        method = key.method,
        real = key.precision.name(),
        g = key.grains_per_thread,
        wg = key.workgroup_size,
        twice = key.twice_p,
        halo = match key.subgroup_halo {
            Some(lanes) => {
                format!("const SG: u32 = {lanes}u;\nconst LAYOUT_FAULT: u32 = {SUBGROUP_LAYOUT_FAULT}u;\n{HALO_SUBGROUP}")
            }
            None => HALO_WORKGROUP.to_string(),
        },
        // Exact hexadecimal literals of `Real::TINY` (tests/gpu_shaders.rs).
        tiny = match key.precision {
            Precision::F32 => "0x1p-63f",
            Precision::F64 => "0x1p-511lf",
        },
    )
}

/// `edge`, what one halo exchange carries per edge ([`KernelKey::edge_values`]), and its
/// accessors: the displacement, and on the general path the velocity beside it, so that
/// one exchange (one barrier) serves each force evaluation on either path.
fn edge_source(key: &KernelKey) -> String {
    if key.edge_values() == 2 {
        "alias edge = vec2<real>;\nfn edge_of(x: real, v: real) -> edge { return edge(x, v); }\n\
         fn edge_x(e: edge) -> real { return e.x; }\nfn edge_v(e: edge) -> real { return e.y; }\n"
    } else {
        "alias edge = real;\nfn edge_of(x: real, v: real) -> edge { return x; }\n\
         fn edge_x(e: edge) -> real { return e; }\nfn edge_v(e: edge) -> real { return real(0.0); }\n"
    }
    .into()
}

/// `SMALL_STRAIN`, `SS_RADIUS`, `SS_INNER_RADIUS`, `small_strain_p(x)` and
/// `small_strain_inner_p(x)`: the two tiers' P(x) by Horner's rule in [`degree`] and
/// [`inner_degree`] fused multiply-adds with the coefficients of [`SmallStrain::for_law`]
/// as exact hexadecimal literals, the CPU twin's arithmetic, operation for operation.
fn small_strain_source(key: &KernelKey) -> String {
    fn horner<T: Real>(name: &str, c: &[T], degree: usize) -> String {
        let c: Vec<String> = c.iter().map(|c| hex_literal(c.f64(), T::PRECISION)).collect();
        let mut body = format!("    var acc = {};\n", c[degree]);
        for k in (0..degree).rev() {
            body += &format!("    acc = fma(acc, x, {});\n", c[k]);
        }
        format!("fn {name}(x: real) -> real {{\n{body}    return acc;\n}}\n")
    }
    fn tiers<T: Real>(ss: Option<SmallStrain<T>>) -> String {
        let Some(ss) = ss else {
            return "const SMALL_STRAIN: bool = false;\nconst SS_RADIUS: real = real(0.0);\n\
                    const SS_INNER_RADIUS: real = real(0.0);\n\
                    fn small_strain_p(x: real) -> real { return real(0.0); }\n\
                    fn small_strain_inner_p(x: real) -> real { return real(0.0); }\n"
                .into();
        };
        format!(
            "const SMALL_STRAIN: bool = true;\nconst SS_RADIUS: real = {};\nconst SS_INNER_RADIUS: real = {};\n{}{}",
            hex_literal(ss.radius.f64(), T::PRECISION),
            hex_literal(ss.inner_radius.f64(), T::PRECISION),
            horner::<T>("small_strain_p", &ss.coefficients, degree::<T>()),
            horner::<T>("small_strain_inner_p", &ss.inner_coefficients, inner_degree::<T>()),
        )
    }
    let law =
        if key.twice_p == 3 { ContactLaw::Hertz } else { ContactLaw::HalfInteger { twice_p: key.twice_p } };
    match (key.small_strain, key.precision) {
        (false, _) => tiers::<f64>(None),
        (true, Precision::F32) => tiers(SmallStrain::<f32>::for_law(law)),
        (true, Precision::F64) => tiers(SmallStrain::<f64>::for_law(law)),
    }
}

/// `x` (a value of `precision`) as an exact WGSL hexadecimal float literal.
pub fn hex_literal(x: f64, precision: Precision) -> String {
    let suffix = match precision {
        Precision::F32 => "f",
        Precision::F64 => "lf",
    };
    if x == 0.0 {
        return format!("0.0{suffix}");
    }
    assert!(x.is_normal(), "{x} has no normal literal");
    let bits = x.abs().to_bits();
    let exponent = ((bits >> 52) & 0x7ff) as i64 - 1023;
    let mantissa = bits & ((1u64 << 52) - 1);
    let sign = if x < 0.0 { "-" } else { "" };
    format!("{sign}0x1.{mantissa:013x}p{exponent}{suffix}")
}

/// Parses and validates `wgsl` with naga, with f64 and subgroup operations allowed (the
/// engine builds kernels with subgroup operations only for adapters that have them).
pub fn validate(wgsl: &str) -> Result<naga::Module> {
    reflect(wgsl).map(|(module, _)| module)
}

/// [`validate`], also returning naga's analysis (which globals each entry point uses),
/// for the tests of the host/kernel layout contract.
pub fn reflect(wgsl: &str) -> Result<(naga::Module, naga::valid::ModuleInfo)> {
    let module = naga::front::wgsl::parse_str(wgsl)
        .map_err(|e| Error::Gpu(format!("WGSL does not parse: {}", e.emit_to_string(wgsl))))?;
    let mut validator = naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::FLOAT64 | naga::valid::Capabilities::SUBGROUP,
    );
    let info = validator
        .validate(&module)
        .map_err(|e| Error::Gpu(format!("WGSL does not validate: {}", e.emit_to_string(wgsl))))?;
    Ok((module, info))
}
