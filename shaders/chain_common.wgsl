// Shared by every integrator kernel: bindings, the contact force law, the halo exchange,
// the segments of a dispatch and the recording of probes. The engine prepends the constants
//   alias real = f32 | f64;  const G: u32;  const WG: u32;  const TWICE_P: u32;
//   const TINY: real;  const DAMPING: u32;  const STATE_ROWS: u32;  const CONST_ROWS: u32;
//   const DRIVE: u32;  const EVALUATIONS: u32;  const DISSIPATED_WORK: bool;  const SMALL_STRAIN: bool;
//   const SS_RADIUS: real;  const SS_INNER_RADIUS: real;  fn small_strain_p(x: real) -> real;
//   fn small_strain_inner_p(x: real) -> real;  alias edge = real | vec2<real>;
//   fn edge_of(x: real, v: real) -> edge;  fn edge_x(e: edge) -> real;  fn edge_v(e: edge) -> real;
// (G grains per thread, WG threads per chain, p = TWICE_P / 2, DAMPING 0 for the
// conservative path, 1 for the general one with the hertz damping law, 2 with the linear
// one; rows per chain of `state` and `grain_const`; DRIVE 0 for none, 1 top displacement,
// 2 top force, 3 bottom displacement, 4 bottom force; force evaluations per step; whether
// the general path sums its dampers' and drag's work, which only a run recording energy
// reads: without it the powers below are dead code), see src/gpu/shaders.rs.
//
// One workgroup integrates one chain. Thread t owns grains t*G .. t*G+G-1 (0-based) and
// keeps their state and constants in private arrays (registers). Each force evaluation
// exchanges every thread's first and last edge with its neighbours (`exchange_edges`,
// from halo_workgroup.wgsl or halo_subgroup.wgsl, appended after this file); a thread
// recomputes the contact above its first grain itself rather than waiting for its
// neighbour's force. An edge is a displacement, and on the general path, whose dampers
// need the velocities too, a (displacement, velocity) pair: one exchange (one barrier)
// per evaluation on either path.

// The power a thread's grains take by their dampers and drag, and the power its drive gives
// them, at one force evaluation (CPU twin: model::chain::Power).
struct Power {
    dissipated: real,
    drive: real,
}

// What one halo exchange brings a thread: the edge of the grain above its first grain and
// of the grain below its last.
struct Halo {
    above: edge,
    below: edge,
}

struct Dispatch {
    // Steps advanced by this dispatch.
    steps: u32,
    // Global index of the step before the first one of this dispatch.
    first_step: u32,
    // Probes are recorded after every step whose global index is a multiple of this.
    sample_stride: u32,
    // Global index of the first sample this dispatch records (sample s is step s*stride).
    first_sample: u32,
    // Sample slots per (chain, probe) in `samples`.
    sample_capacity: u32,
    // Probe slots per chain.
    probes: u32,
    // Grains per chain in the buffers: WG * G.
    padded: u32,
    // u32 entries per chain in `chain_u32`: 3 + probes.
    chain_u32_stride: u32,
}

@group(0) @binding(0) var<uniform> run: Dispatch;
// [dt, dt/2, dt/6]
@group(0) @binding(1) var<storage, read> coeffs: array<real>;
// Per chain: [grains, last active contact (0-based), drive's row in `drive_signal`,
// probe grain 0-based or 0xffffffff ...]
@group(0) @binding(2) var<storage, read> chain_u32: array<u32>;
// [chain][padded]: eta_k of the contact below each grain
@group(0) @binding(3) var<storage, read> contact_eta: array<real>;
// [chain][CONST_ROWS][padded]: 1/m, delta, sqrt(delta), eta delta^p (contact below the
// grain), and with small-strain forces 1/delta, or with damping the chain's damper scale
// (gamma p or c: damp_of) and drag zeta in a row's first two entries, and with a top wall
// driven in displacement its contact's constants in the next (KernelKey::const_rows)
@group(0) @binding(4) var<storage, read> grain_const: array<real>;
// [chain][STATE_ROWS][padded]: psi, v, a, and with damping the dissipated work W so far
// and the power at the last evaluation (by the contacts below the grains and their drag),
// and with a drive its work and power, each thread's at its first grain
// (KernelKey::state_rows, KernelKey::thread_slot)
@group(0) @binding(5) var<storage, read_write> state: array<real>;
// [chain][probe][sample][2]: v, psi
@group(0) @binding(6) var<storage, read_write> samples: array<real>;
// Per chain: smallest 0-based grain whose state is not finite, 0xffffffff when none;
// then the batch's layout word (halo_subgroup.wgsl).
@group(0) @binding(7) var<storage, read_write> status: array<atomic<u32>>;
// Global-memory kernels only: [chain][rows][padded] contact forces and stage values
// (KernelKey::scratch_rows).
@group(0) @binding(8) var<storage, read_write> scratch: array<real>;
// [drive][step of this dispatch][EVALUATIONS][2], the drive's displacement or force and
// its rate at each force evaluation, evaluated on the host in f64 (WGSL has no f64 sin or
// exp).
@group(0) @binding(9) var<storage, read> drive_signal: array<real>;

// dt and dt/2 from `coeffs`, read once by each Verlet thread (load_step_coefficients).
var<private> step_dt: real;
var<private> step_half_dt: real;

var<private> inv_mass: array<real, G>;
var<private> delta: array<real, G>;
var<private> sqrt_delta: array<real, G>;
var<private> static_force: array<real, G>;
var<private> inv_delta: array<real, G>;
var<private> eta: array<real, G>;
// The chain's damper scale (damp_of) and drag zeta.
var<private> damp_scale: real;
var<private> drag: real;
// Constants of the contact above this thread's first grain.
var<private> halo_delta: real;
var<private> halo_sqrt_delta: real;
var<private> halo_static_force: real;
var<private> halo_inv_delta: real;
var<private> halo_eta: real;
// Constants of a top wall's contact, when it is driven in displacement.
var<private> top_eta: real;
var<private> top_delta: real;
var<private> top_sqrt_delta: real;
var<private> top_static_force: real;
var<private> grains: u32;
var<private> chain_id: u32;
var<private> thread: u32;
var<private> first_grain: u32;
var<private> last_contact: u32;
var<private> exchanges: u32;

// Read where the loops over grains used `coeffs[i]`, lavapipe loaded the value lane by
// lane, with a bounds check, at every use (the loops write storage buffers, so the load
// is not hoisted): 9-11% of the general Verlet kernels there. RK4's kernels read their
// coefficients as before: its conservative kernel ran 7-11% slower with these copies
// (BENCHMARKS.md, "Probes recorded by selects").
fn load_step_coefficients() {
    step_dt = coeffs[0];
    step_half_dt = coeffs[1];
}

// Verlet's half kick dt/2 a on the general path, flushed: the velocities, sums of these,
// are never subnormal (verlet.rs's half_kick). Here because damped_accelerations forms
// Verlet's predicted velocities with it.
fn half_kick(a: real) -> real {
    return flush_tiny(step_half_dt * a);
}

// ---- Segments of a dispatch ---------------------------------------------------------
// A resident kernel runs its dispatch's steps 1 ..= run.steps in segments, each ending at
// a step whose state must be whole: a sample step, which `record` stores, or the
// dispatch's last. The steps inside a segment take no test: lavapipe runs an untaken side
// of a test under a mask, so a per-step test ran the whole step's closing kick, the
// recording and the next opening at every step (on lavapipe the resident Verlet kernels
// ran 1.3-1.4x faster in segments, BENCHMARKS.md "Dispatches in segments"). With
// o = first_step mod stride steps since the last sample before the dispatch, segment w
// ends at step (w + 1) stride - o, or the dispatch's last; written so that no
// intermediate value passes o + run.steps (no u32 overflow for any stride).

// How many segments this dispatch has.
fn segment_count() -> u32 {
    let through = run.first_step % run.sample_stride + run.steps;
    return through / run.sample_stride + select(0u, 1u, through % run.sample_stride != 0u);
}

// The first and the last step of segment w, 1-based within the dispatch.
fn segment_steps(w: u32) -> vec2<u32> {
    let o = run.first_step % run.sample_stride;
    let base = w * run.sample_stride;
    let through = o + run.steps;
    return vec2<u32>(max(base, o) - o + 1u, base + min(run.sample_stride, through - base) - o);
}

// Dynamic force eta [(delta+u)_+^p - delta^p] without cancellation, as in
// src/model/forces.rs (hertz_force, half_integer_force): with s = sqrt(delta+u),
// t = sqrt(delta): s^k - t^k = u / (s + t) * sum_{i<k} s^i t^(k-1-i), k = 2p.
fn contact_force(u: real, d: real, sd: real, sf: real, e: real) -> real {
    return contact_force_at(u, sqrt(max(d + u, real(0.0))), d, sd, sf, e);
}

// contact_force given s = sqrt(max(0, d + u)).
fn contact_force_at(u: real, s: real, d: real, sd: real, sf: real, e: real) -> real {
    let a = d + u;
    var increment: real;
    if (TWICE_P == 3u) {
        increment = e * u * (a + s * sd + d) / (s + sd);
    } else {
        var sum = real(1.0);
        var s_pow = s;
        for (var m = 1u; m < TWICE_P; m++) {
            sum = s_pow + sd * sum;
            s_pow = s_pow * s;
        }
        increment = e * u * sum / (s + sd);
    }
    return select(-sf, increment, a > real(0.0));
}

// The conservative path's force: with small-strain forces the polynomial L x P(x),
// x = u / delta, of the inner tier where |x| <= SS_INNER_RADIUS, of the outer one where
// |x| <= SS_RADIUS, else the exact form; each contact by its own x, as
// SmallStrain::force_or (src/model/small_strain.rs).
fn conservative_force(u: real, d: real, sd: real, sf: real, e: real, inv_d: real) -> real {
    if (SMALL_STRAIN) {
        let x = u * inv_d;
        if (abs(x) <= SS_INNER_RADIUS) {
            return inner_tier_force(x, sf);
        }
        if (abs(x) <= SS_RADIUS) {
            return sf * (x * small_strain_p(x));
        }
    }
    return contact_force(u, d, sd, sf, e);
}

// The inner tier's L x P(x), x = u / delta.
fn inner_tier_force(x: real, sf: real) -> real {
    return sf * (x * small_strain_inner_p(x));
}

// Zero for |x| < TINY, the square root of the smallest normal number, as
// Real::flush_tiny on the CPU: keeps the precursor's tail out of subnormal range.
fn flush_tiny(x: real) -> real {
    return select(x, real(0.0), abs(x) < TINY);
}

fn is_finite(x: real) -> bool {
    // WGSL lets compilers assume finite math, so test the exponent bits.
    return (bitcast<u32>(f32(x)) & 0x7f800000u) != 0x7f800000u;
}

// The general path's chain constants, row 4 of `grain_const`: the damper scale and the
// drag; and a driven top wall's contact, row 5: eta, delta, sqrt(delta), static force.
fn load_general_constants() {
    if (DAMPING != 0u) {
        let row = (chain_id * CONST_ROWS + 4u) * run.padded;
        damp_scale = grain_const[row];
        drag = grain_const[row + 1u];
    }
    if (DRIVE == 1u) {
        let top = (chain_id * CONST_ROWS + 5u) * run.padded;
        top_eta = grain_const[top];
        top_delta = grain_const[top + 1u];
        top_sqrt_delta = grain_const[top + 2u];
        top_static_force = grain_const[top + 3u];
    }
}

// The damper coefficient of a contact of eta e: the chain's scale gamma p times e under
// the hertz law, the scale c itself under the linear one (chain.rs's damper_coefficient,
// whose values these are bit for bit).
fn damp_of(e: real) -> real {
    if (DAMPING == 1u) {
        return damp_scale * e;
    }
    return damp_scale;
}

fn load_chain(chain: u32, t: u32) {
    chain_id = chain;
    thread = t;
    first_grain = t * G;
    let info = chain * run.chain_u32_stride;
    grains = chain_u32[info];
    last_contact = chain_u32[info + 1u];
    exchanges = 0u;
    let c = chain * CONST_ROWS * run.padded;
    load_general_constants();
    for (var i = 0u; i < G; i++) {
        let j = first_grain + i;
        inv_mass[i] = grain_const[c + j];
        delta[i] = grain_const[c + run.padded + j];
        sqrt_delta[i] = grain_const[c + 2u * run.padded + j];
        static_force[i] = grain_const[c + 3u * run.padded + j];
        eta[i] = contact_eta[chain * run.padded + j];
        if (SMALL_STRAIN) {
            inv_delta[i] = grain_const[c + 4u * run.padded + j];
        }
    }
    halo_delta = real(0.0);
    halo_sqrt_delta = real(0.0);
    halo_static_force = real(0.0);
    halo_eta = real(0.0);
    halo_inv_delta = real(0.0);
    if (t > 0u) {
        let j = first_grain - 1u;
        halo_delta = grain_const[c + run.padded + j];
        halo_sqrt_delta = grain_const[c + 2u * run.padded + j];
        halo_static_force = grain_const[c + 3u * run.padded + j];
        halo_eta = contact_eta[chain * run.padded + j];
        if (SMALL_STRAIN) {
            halo_inv_delta = grain_const[c + 4u * run.padded + j];
        }
    }
}

// Accelerations of this thread's grains for displacements `psi`; one halo exchange.
fn accelerations(psi: ptr<function, array<real, G>>, acc: ptr<function, array<real, G>>) {
    let halo = exchange_edges(edge_of((*psi)[0], real(0.0)), edge_of((*psi)[G - 1u], real(0.0)));
    let above = edge_x(halo.above);
    let below = edge_x(halo.below);
    var g_above = real(0.0);
    if (thread > 0u && first_grain - 1u <= last_contact) {
        g_above = conservative_force(above - (*psi)[0], halo_delta, halo_sqrt_delta, halo_static_force, halo_eta,
                                     halo_inv_delta);
    }
    if (SMALL_STRAIN && all_inner(psi, below)) {
        // x again rather than kept from all_inner: a private array of G would cost
        // registers for one subtraction and one multiplication a grain.
        for (var i = 0u; i < G; i++) {
            let x = ((*psi)[i] - next_displacement(psi, below, i)) * inv_delta[i];
            let g = select(real(0.0), inner_tier_force(x, static_force[i]), first_grain + i <= last_contact);
            (*acc)[i] = (g_above - g) * inv_mass[i];
            g_above = g;
        }
        return;
    }
    for (var i = 0u; i < G; i++) {
        let next = next_displacement(psi, below, i);
        let force = conservative_force((*psi)[i] - next, delta[i], sqrt_delta[i], static_force[i], eta[i], inv_delta[i]);
        // A select, not a branch: lanes run in lockstep, so evaluating the padded grains'
        // contacts and dropping them costs nothing, where a branch costs lavapipe a mask.
        let g = select(real(0.0), force, first_grain + i <= last_contact);
        (*acc)[i] = (g_above - g) * inv_mass[i];
        g_above = g;
    }
}

// The displacement (or, given velocities, the velocity) of the grain below this thread's
// grain i: `below` is the next thread's first.
fn next_displacement(x: ptr<function, array<real, G>>, below: real, i: u32) -> real {
    return select(below, (*x)[min(i + 1u, G - 1u)], i + 1u < G);
}

// Whether every active contact below this thread's grains is within the inner tier,
// where conservative_force takes the inner polynomial: one test for the thread, so that
// where all lanes of a subgroup (a warp) pass, the loop that tests each contact and
// holds the exact form is skipped as a whole, by a uniform branch. The forces are the
// same either way.
fn all_inner(psi: ptr<function, array<real, G>>, below: real) -> bool {
    var inner = true;
    for (var i = 0u; i < G; i++) {
        let x = ((*psi)[i] - next_displacement(psi, below, i)) * inv_delta[i];
        inner = inner && (abs(x) <= SS_INNER_RADIUS || first_grain + i > last_contact);
    }
    return inner;
}

// The total dynamic force of a damped contact and the power its damper takes, as
// damped_force and ChainConstants::for_each_general_acceleration (src/model/chain.rs):
// the elastic force plus c scale du while closed, never below -sf (never attractive). As
// there, an open contact's damper coefficient is zero, which makes its force the elastic
// -sf for any finite du: with the hertz law and p > 1 the scale a^(p-1) is zero there
// already, and no select is needed. The floor is a compare and a select, not `max`,
// whose NaN rule cost lavapipe two instructions a contact; a NaN force stays NaN. The CPU
// adds the damper's force, and the drag's force and power, with fused multiply-adds;
// written unfused here, they are the driver's to contract (SPIR-V allows it), so the
// twins agree to rounding, within the tests' bounds.
fn damped_contact_force(u: real, du: real, d: real, sd: real, sf: real, e: real, c: real) -> vec2<real> {
    let a = d + u;
    let s = sqrt(max(a, real(0.0)));
    let elastic = contact_force_at(u, s, d, sd, sf, e);
    var coefficient = c;
    if (DAMPING == 1u) {
        // a^(p-1) = s^(2p-2).
        var scale = s;
        if (TWICE_P != 3u) {
            scale = real(1.0);
            for (var m = 2u; m < TWICE_P; m++) {
                scale = scale * s;
            }
        }
        coefficient = c * scale;
    }
    if (DAMPING != 1u || TWICE_P <= 2u) {
        coefficient = select(real(0.0), coefficient, a > real(0.0));
    }
    let damped = elastic + coefficient * du;
    let g = select(damped, -sf, damped < -sf);
    return vec2<real>(g, (g - elastic) * du);
}

// The drive's displacement or force and its rate at force evaluation `ev` of this
// dispatch ((step - 1) * EVALUATIONS + stage).
fn drive_at(ev: u32) -> vec2<real> {
    let row = chain_u32[chain_id * run.chain_u32_stride + 2u];
    let at = (row * run.steps * EVALUATIONS + ev) * 2u;
    return vec2<real>(drive_signal[at], drive_signal[at + 1u]);
}

// The velocity the forces see at this thread's grain i (0, G - 1 or below G): `vel`'s, or
// with `predict` (Verlet's general path) the predicted v + dt/2 a from the half-step
// velocities `vel` and the last accelerations `acc`, formed where the forces read it and
// before they overwrite acc[i]: Verlet keeps no private array of predicted velocities,
// whose stores cost lavapipe a load and a blend each (BENCHMARKS.md, "Dispatches in
// segments"). The same values either way.
fn seen_velocity(vel: ptr<function, array<real, G>>, acc: ptr<function, array<real, G>>, i: u32,
                 predict: bool) -> real {
    if (predict) {
        return (*vel)[i] + half_kick((*acc)[i]);
    }
    return (*vel)[i];
}

// Accelerations of this thread's grains for displacements `psi` and the velocities
// seen_velocity(vel, acc, ., predict) at force evaluation `ev`, with damping, drag and
// drive, into `acc`; returns the power taken by their contacts below and their drag (and
// by a driven top wall's damper) and the power the drive gives them, summed per thread:
// only the chain's total is reported, and per-grain powers would cost a private array of
// them. One halo exchange of (displacement, velocity) edges. CPU twin:
// ChainConstants::for_each_general_acceleration.
fn damped_accelerations(
    psi: ptr<function, array<real, G>>,
    vel: ptr<function, array<real, G>>,
    acc: ptr<function, array<real, G>>,
    predict: bool,
    ev: u32,
) -> Power {
    // The velocity of grain i, carried from one grain to the next.
    var v_here = seen_velocity(vel, acc, 0u, predict);
    let halo = exchange_edges(edge_of((*psi)[0], v_here),
                              edge_of((*psi)[G - 1u], seen_velocity(vel, acc, G - 1u, predict)));
    let above = vec2<real>(edge_x(halo.above), edge_v(halo.above));
    let below = vec2<real>(edge_x(halo.below), edge_v(halo.below));
    var signal = vec2<real>(real(0.0), real(0.0));
    if (DRIVE != 0u) {
        signal = drive_at(ev);
    }
    var drive_power = real(0.0);
    var top_power = real(0.0);
    var dissipated = real(0.0);
    var g_above = real(0.0);
    if (thread > 0u && first_grain - 1u <= last_contact) {
        g_above = damped_contact_force(above.x - (*psi)[0], above.y - v_here, halo_delta, halo_sqrt_delta,
                                       halo_static_force, halo_eta, damp_of(halo_eta)).x;
    }
    if (thread == 0u && DRIVE == 1u) {
        let f = damped_contact_force(signal.x - (*psi)[0], signal.y - v_here, top_delta, top_sqrt_delta,
                                     top_static_force, top_eta, damp_of(top_eta));
        g_above = f.x;
        top_power = f.y;
        drive_power = f.x * signal.y;
    }
    if (thread == 0u && DRIVE == 2u) {
        g_above = signal.x;
        drive_power = signal.x * v_here;
    }
    for (var i = 0u; i < G; i++) {
        var next = next_displacement(psi, below.x, i);
        let v_below = select(below.y, seen_velocity(vel, acc, min(i + 1u, G - 1u), predict), i + 1u < G);
        var vnext = v_below;
        let bottom = first_grain + i + 1u == grains;
        if (DRIVE == 3u && bottom) {
            // The wall at -s below the last grain: u = psi + s, du = v + rate.
            next = -signal.x;
            vnext = -signal.y;
        }
        // A select, not a branch, as in accelerations: the padded grains' contacts are
        // evaluated and dropped.
        var f = select(vec2<real>(real(0.0), real(0.0)),
                       damped_contact_force((*psi)[i] - next, v_here - vnext, delta[i], sqrt_delta[i],
                                            static_force[i], eta[i], damp_of(eta[i])),
                       first_grain + i <= last_contact);
        if (DRIVE == 3u && bottom) {
            drive_power = f.x * signal.y;
        }
        if (DRIVE == 4u && bottom) {
            f = vec2<real>(signal.x, real(0.0));
            drive_power = -(signal.x * v_here);
        }
        let d = drag * v_here;
        dissipated = dissipated + (f.y + d * v_here);
        (*acc)[i] = (g_above - f.x - d) * inv_mass[i];
        g_above = f.x;
        v_here = v_below;
    }
    return Power(dissipated + top_power, drive_power);
}

// One real per thread in `state` row `row`, at the thread's first grain.
fn load_thread_value(row: u32) -> real {
    return state[(chain_id * STATE_ROWS + row) * run.padded + first_grain];
}

fn store_thread_value(row: u32, x: real) {
    state[(chain_id * STATE_ROWS + row) * run.padded + first_grain] = x;
}

// Records the probes this thread owns if global step `step` is a sample step.
fn record(step: u32, psi: ptr<function, array<real, G>>, v: ptr<function, array<real, G>>) {
    if (step % run.sample_stride != 0u) {
        return;
    }
    let sample = step / run.sample_stride - run.first_sample;
    let info = chain_id * run.chain_u32_stride;
    for (var q = 0u; q < run.probes; q++) {
        let j = chain_u32[info + 3u + q];
        if (j >= first_grain && j < first_grain + G) {
            // The probe's grain by selects, then one store of each. A store under each
            // grain's test cost lavapipe, which runs a test's body under a mask even
            // where no lane takes it (and so at every step, sample or not), a loop over
            // its lanes per grain and value (BENCHMARKS.md, "Probes recorded by
            // selects"). Constant indices keep the arrays in registers on a GPU.
            var probe_v = real(0.0);
            var probe_psi = real(0.0);
            for (var i = 0u; i < G; i++) {
                let here = first_grain + i == j;
                probe_v = select(probe_v, (*v)[i], here);
                probe_psi = select(probe_psi, (*psi)[i], here);
            }
            let out = ((chain_id * run.probes + q) * run.sample_capacity + sample) * 2u;
            samples[out] = probe_v;
            samples[out + 1u] = probe_psi;
        }
    }
}

fn load_state(row: u32, out: ptr<function, array<real, G>>) {
    let s = (chain_id * STATE_ROWS + row) * run.padded + first_grain;
    for (var i = 0u; i < G; i++) {
        (*out)[i] = state[s + i];
    }
}

fn store_state(row: u32, x: ptr<function, array<real, G>>) {
    let s = (chain_id * STATE_ROWS + row) * run.padded + first_grain;
    for (var i = 0u; i < G; i++) {
        state[s + i] = (*x)[i];
    }
}

fn check_finite(psi: ptr<function, array<real, G>>, v: ptr<function, array<real, G>>) {
    for (var i = 0u; i < G; i++) {
        if (!is_finite((*psi)[i]) || !is_finite((*v)[i])) {
            atomicMin(&status[chain_id], first_grain + i);
        }
    }
}

// ---- Global-memory variant -------------------------------------------------------
// For chains too long to keep in registers: the state stays in `state`, thread t handles
// grains and contacts t, t + WG, t + 2 WG, ..., and storageBarrier() orders the
// workgroup's accesses between phases. Each contact force is computed once, into a
// `scratch` row, and read by both of its grains. The values are identical to the CPU's.

// A row of values per chain in `state` or in `scratch` (stage values live in the one,
// the state in the other, and WGSL passes no pointers to storage buffers): .x 1 for
// `scratch`, .y the row's first index.
fn in_state(at: u32) -> vec2<u32> {
    return vec2<u32>(0u, at);
}

fn in_scratch(at: u32) -> vec2<u32> {
    return vec2<u32>(1u, at);
}

fn global_value(row: vec2<u32>, k: u32) -> real {
    if (row.x == 1u) {
        return scratch[row.y + k];
    }
    return state[row.y + k];
}

// Contact forces of the current chain for displacements in row `x`, into
// scratch[g0 + k].
fn global_contact_forces(n: u32, x: vec2<u32>, g0: u32) {
    let c = chain_id * CONST_ROWS * run.padded;
    for (var k = thread; k < n; k += WG) {
        var g = real(0.0);
        if (k <= last_contact) {
            var below = real(0.0);
            if (k + 1u < n) {
                below = global_value(x, k + 1u);
            }
            var inv_d = real(0.0);
            if (SMALL_STRAIN) {
                inv_d = grain_const[c + 4u * run.padded + k];
            }
            g = conservative_force(global_value(x, k) - below, grain_const[c + run.padded + k],
                                   grain_const[c + 2u * run.padded + k], grain_const[c + 3u * run.padded + k],
                                   contact_eta[chain_id * run.padded + k], inv_d);
        }
        scratch[g0 + k] = g;
    }
}

// Acceleration of grain j of the current chain from the contact forces at scratch[g0 ..].
fn global_acceleration(j: u32, g0: u32) -> real {
    var g_above = real(0.0);
    if (j > 0u) {
        g_above = scratch[g0 + j - 1u];
    }
    return (g_above - scratch[g0 + j]) * grain_const[chain_id * CONST_ROWS * run.padded + j];
}

fn load_chain_global(chain: u32, t: u32) -> u32 {
    chain_id = chain;
    thread = t;
    // Thread t's grains are t, t + WG, ...: its per-thread values sit at grain t.
    first_grain = t;
    let info = chain * run.chain_u32_stride;
    last_contact = chain_u32[info + 1u];
    grains = chain_u32[info];
    load_general_constants();
    return grains;
}

// ---- The general path in global memory ---------------------------------------------
// Damping, drag and a drive on chains kept in global memory, with the arithmetic of
// damped_accelerations (and so of the CPU's general pass), split in two phases: each
// contact's total force into `scratch`, then each grain's acceleration from them. Each
// thread sums the powers its grains' dampers, drag and drive take or give and integrates
// their work, as a register kernel's thread does (`state` rows 3 to 6 at its slot).

// The damped contact forces of the current chain for displacements in row `x` and
// velocities in row `v`, with the drive's `signal` at a driven bottom wall or piston,
// into scratch[g0 + k]; returns the power this thread's contacts' dampers take (contact
// k's is grain k's, and grain k is this thread's where contact k is).
fn global_damped_contact_forces(n: u32, x: vec2<u32>, v: vec2<u32>, g0: u32, signal: vec2<real>) -> real {
    let c = chain_id * CONST_ROWS * run.padded;
    var power = real(0.0);
    for (var k = thread; k < n; k += WG) {
        var f = vec2<real>(real(0.0), real(0.0));
        if (k <= last_contact) {
            var below = real(0.0);
            var v_below = real(0.0);
            if (k + 1u < n) {
                below = global_value(x, k + 1u);
                v_below = global_value(v, k + 1u);
            } else if (DRIVE == 3u) {
                // The wall at -s below the last grain: u = psi + s, du = v + rate.
                below = -signal.x;
                v_below = -signal.y;
            }
            let e = contact_eta[chain_id * run.padded + k];
            f = damped_contact_force(global_value(x, k) - below, global_value(v, k) - v_below,
                                     grain_const[c + run.padded + k], grain_const[c + 2u * run.padded + k],
                                     grain_const[c + 3u * run.padded + k], e, damp_of(e));
        }
        if (DRIVE == 4u && k + 1u == n) {
            f = vec2<real>(signal.x, real(0.0));
        }
        scratch[g0 + k] = f.x;
        power = power + f.y;
    }
    return power;
}

// Grain j's acceleration, the power taken at it beside its contact's damper (its drag, and
// at the first grain a driven top wall's damper) and the power the drive gives it, from
// the forces at scratch[g0 ..], for its displacement `x` and velocity `vel`.
fn global_damped_acceleration(j: u32, g0: u32, x: real, vel: real, signal: vec2<real>) -> vec3<real> {
    let c = chain_id * CONST_ROWS * run.padded;
    var g_above = real(0.0);
    var top_power = real(0.0);
    var drive_power = real(0.0);
    if (j > 0u) {
        g_above = scratch[g0 + j - 1u];
    } else if (DRIVE == 1u) {
        let f = damped_contact_force(signal.x - x, signal.y - vel, top_delta, top_sqrt_delta, top_static_force,
                                     top_eta, damp_of(top_eta));
        g_above = f.x;
        top_power = f.y;
        drive_power = f.x * signal.y;
    } else if (DRIVE == 2u) {
        g_above = signal.x;
        drive_power = signal.x * vel;
    }
    let g = scratch[g0 + j];
    if (j + 1u == grains) {
        if (DRIVE == 3u) {
            drive_power = g * signal.y;
        }
        if (DRIVE == 4u) {
            drive_power = -(signal.x * vel);
        }
    }
    let d = drag * vel;
    var power = d * vel;
    if (j == 0u) {
        power = power + top_power;
    }
    return vec3<real>((g_above - g - d) * grain_const[c + j], power, drive_power);
}

// Records probes owned by this thread (grain j with j % WG == thread) at sample steps.
fn record_global(step: u32) {
    if (step % run.sample_stride != 0u) {
        return;
    }
    let sample = step / run.sample_stride - run.first_sample;
    let info = chain_id * run.chain_u32_stride;
    let psi0 = chain_id * STATE_ROWS * run.padded;
    for (var q = 0u; q < run.probes; q++) {
        let j = chain_u32[info + 3u + q];
        if (j != 0xffffffffu && j % WG == thread) {
            let out = ((chain_id * run.probes + q) * run.sample_capacity + sample) * 2u;
            samples[out] = state[psi0 + run.padded + j];
            samples[out + 1u] = state[psi0 + j];
        }
    }
}

fn check_finite_global(n: u32) {
    let psi0 = chain_id * STATE_ROWS * run.padded;
    for (var j = thread; j < n; j += WG) {
        if (!is_finite(state[psi0 + j]) || !is_finite(state[psi0 + run.padded + j])) {
            atomicMin(&status[chain_id], j);
        }
    }
}
