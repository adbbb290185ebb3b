// Classical fourth-order Runge-Kutta, one workgroup per chain. CPU twin: Rk4::rk4_step
// (src/integrate/rk4.rs), term for term:
//   a1 = A(psi), a2 = A(psi + dt/2 v), a3 = A(psi + dt/2 (v + dt/2 a1)),
//   a4 = A(psi + dt (v + dt/2 a2));
//   psi += dt (v + dt/6 (a1 + a2 + a3)),  v += dt/6 (a1 + 2 (a2 + a3) + a4)
// (the first is the textbook's dt/6 (v + 2 (x2 + x3) + x4) with the stage velocities
// x2 = v + dt/2 a1, x3 = v + dt/2 a2, x4 = v + dt a3 written out; rk4_update),
// each then flushed to zero below TINY (flush_tiny). On the general path
// (Rk4::rk4_general_step: damping, drag, a drive) the stages' forces see their velocities
// v, x2, x3, x4 at t, t + dt/2, t + dt/2, t + dt, and each thread integrates the work its
// grains' dampers and drag take, and its drive's, with the same weights.
// The resident kernels run a dispatch in segments (chain_common.wgsl) and record at
// each one's end, its only step that may be a sample step.

// The step's update of one grain from its stage slopes: (psi, v) at the step's end.
fn rk4_update(psi: real, v: real, a1: real, a2: real, a3: real, a4: real) -> vec2<real> {
    let h = coeffs[0];
    let h6 = coeffs[2];
    let a23 = a2 + a3;
    return vec2<real>(flush_tiny(psi + h * (v + h6 * (a1 + a23))),
                      flush_tiny(fma(h6, a4, v + h6 * (a1 + real(2.0) * a23))));
}

// One step's work from its stages' powers, dt/6 (q1 + 2 (q2 + q3) + q4) as the CPU's
// f64 sums, for the dampers' and drag's and for the drive's.
fn stage_weighted_work(q1: Power, q2: Power, q3: Power, q4: Power) -> Power {
    let h6 = coeffs[2];
    return Power(h6 * (q1.dissipated + real(2.0) * (q2.dissipated + q3.dissipated) + q4.dissipated),
                 h6 * (q1.drive + real(2.0) * (q2.drive + q3.drive) + q4.drive));
}

@compute @workgroup_size(WG)
fn rk4(inv: Invocation) {
    load_chain(inv.wid.x, thread_index(inv));
    var psi: array<real, G>;
    var v: array<real, G>;
    load_state(0u, &psi);
    load_state(1u, &v);
    let h = coeffs[0];
    let h2 = coeffs[1];
    var a1: array<real, G>;
    var a2: array<real, G>;
    var a3: array<real, G>;
    var a4: array<real, G>;
    var sp: array<real, G>;
    if (DAMPING != 0u) {
        var sv: array<real, G>;
        var dissipated = load_thread_value(3u);
        var work = real(0.0);
        if (DRIVE != 0u) {
            work = load_thread_value(5u);
        }
        let segments = segment_count();
        for (var w = 0u; w < segments; w++) {
            let span = segment_steps(w);
            let end = span.y;
            for (var s = span.x; s <= end; s++) {
                let ev = (s - 1u) * EVALUATIONS;
                let q1 = damped_accelerations(&psi, &v, &a1, false, ev);
                for (var i = 0u; i < G; i++) {
                    sp[i] = fma(h2, v[i], psi[i]);
                    sv[i] = fma(h2, a1[i], v[i]);
                }
                let q2 = damped_accelerations(&sp, &sv, &a2, false, ev + 1u);
                for (var i = 0u; i < G; i++) {
                    sp[i] = fma(h2, fma(h2, a1[i], v[i]), psi[i]);
                    sv[i] = fma(h2, a2[i], v[i]);
                }
                let q3 = damped_accelerations(&sp, &sv, &a3, false, ev + 1u);
                for (var i = 0u; i < G; i++) {
                    sp[i] = fma(h, fma(h2, a2[i], v[i]), psi[i]);
                    sv[i] = fma(h, a3[i], v[i]);
                }
                let q4 = damped_accelerations(&sp, &sv, &a4, false, ev + 2u);
                for (var i = 0u; i < G; i++) {
                    let next = rk4_update(psi[i], v[i], a1[i], a2[i], a3[i], a4[i]);
                    psi[i] = next.x;
                    v[i] = next.y;
                }
                let step_work = stage_weighted_work(q1, q2, q3, q4);
                if (DISSIPATED_WORK) {
                    dissipated = dissipated + step_work.dissipated;
                }
                work = work + step_work.drive;
            }
            record(run.first_step + end, &psi, &v);
        }
        store_thread_value(3u, dissipated);
        if (DRIVE != 0u) {
            store_thread_value(5u, work);
        }
        store_state(0u, &psi);
        store_state(1u, &v);
        check_finite(&psi, &v);
        check_layout(inv);
        return;
    }
    let segments = segment_count();
    for (var w = 0u; w < segments; w++) {
        let span = segment_steps(w);
        let end = span.y;
        for (var s = span.x; s <= end; s++) {
            accelerations(&psi, &a1);
            for (var i = 0u; i < G; i++) {
                sp[i] = psi[i] + h2 * v[i];
            }
            accelerations(&sp, &a2);
            for (var i = 0u; i < G; i++) {
                sp[i] = psi[i] + h2 * (v[i] + h2 * a1[i]);
            }
            accelerations(&sp, &a3);
            for (var i = 0u; i < G; i++) {
                sp[i] = psi[i] + h * (v[i] + h2 * a2[i]);
            }
            accelerations(&sp, &a4);
            for (var i = 0u; i < G; i++) {
                let next = rk4_update(psi[i], v[i], a1[i], a2[i], a3[i], a4[i]);
                psi[i] = next.x;
                v[i] = next.y;
            }
        }
        record(run.first_step + end, &psi, &v);
    }
    store_state(0u, &psi);
    store_state(1u, &v);
    check_finite(&psi, &v);
    check_layout(inv);
}

// The same scheme on a chain kept in global memory. `scratch` rows, 5 per chain: stage
// displacements, a1, a2, a3 and the contact forces (and on the general path the stage
// velocities).
// Two barriers per force evaluation: one after the forces, one after the grains' updates.
@compute @workgroup_size(WG)
fn rk4_global(inv: Invocation) {
    let n = load_chain_global(inv.wid.x, thread_index(inv));
    if (DAMPING != 0u) {
        rk4_global_general(n);
        check_finite_global(n);
        return;
    }
    let psi0 = chain_id * STATE_ROWS * run.padded;
    let v0 = psi0 + run.padded;
    let sp0 = chain_id * 5u * run.padded;
    let a1 = sp0 + run.padded;
    let a2 = a1 + run.padded;
    let a3 = a2 + run.padded;
    let g0 = a3 + run.padded;
    let h = coeffs[0];
    let h2 = coeffs[1];
    for (var s = 1u; s <= run.steps; s++) {
        global_contact_forces(n, in_state(psi0), g0);
        storageBarrier();
        for (var j = thread; j < n; j += WG) {
            scratch[a1 + j] = global_acceleration(j, g0);
            scratch[sp0 + j] = state[psi0 + j] + h2 * state[v0 + j];
        }
        storageBarrier();
        global_contact_forces(n, in_scratch(sp0), g0);
        storageBarrier();
        for (var j = thread; j < n; j += WG) {
            scratch[a2 + j] = global_acceleration(j, g0);
            scratch[sp0 + j] = state[psi0 + j] + h2 * (state[v0 + j] + h2 * scratch[a1 + j]);
        }
        storageBarrier();
        global_contact_forces(n, in_scratch(sp0), g0);
        storageBarrier();
        for (var j = thread; j < n; j += WG) {
            scratch[a3 + j] = global_acceleration(j, g0);
            scratch[sp0 + j] = state[psi0 + j] + h * (state[v0 + j] + h2 * scratch[a2 + j]);
        }
        storageBarrier();
        global_contact_forces(n, in_scratch(sp0), g0);
        storageBarrier();
        for (var j = thread; j < n; j += WG) {
            let a4 = global_acceleration(j, g0);
            let next = rk4_update(state[psi0 + j], state[v0 + j], scratch[a1 + j], scratch[a2 + j], scratch[a3 + j], a4);
            state[psi0 + j] = next.x;
            state[v0 + j] = next.y;
        }
        storageBarrier();
        record_global(run.first_step + s);
    }
    check_finite_global(n);
}

// Where rk4_global_general keeps its rows: the state's psi and v, and in `scratch` the
// stage displacements and velocities, and the contact forces.
struct RowsRk4General {
    psi0: u32,
    v0: u32,
    sp0: u32,
    sv0: u32,
    g0: u32,
}

// Stage 2 or 3 of rk4_global_general: the accelerations into row `a_out`, then the next
// stage's displacements and velocities at `dt_next` (dt/2 after stage 2, dt after stage
// 3, with the previous stage's slopes in row `a_prev`); returns the power this thread's
// grains take and its drive gives.
fn rk4_global_general_middle(n: u32, rows: RowsRk4General, a_out: u32, a_prev: u32, dt_next: real,
                             signal: vec2<real>) -> Power {
    let sp0 = rows.sp0;
    let sv0 = rows.sv0;
    var power = Power(global_damped_contact_forces(n, in_scratch(sp0), in_scratch(sv0), rows.g0, signal), real(0.0));
    storageBarrier();
    for (var j = thread; j < n; j += WG) {
        let r = global_damped_acceleration(j, rows.g0, scratch[sp0 + j], scratch[sv0 + j], signal);
        power.dissipated = power.dissipated + r.y;
        power.drive = power.drive + r.z;
        scratch[a_out + j] = r.x;
        let psi = state[rows.psi0 + j];
        let v = state[rows.v0 + j];
        scratch[sp0 + j] = fma(dt_next, fma(coeffs[1], scratch[a_prev + j], v), psi);
        scratch[sv0 + j] = fma(dt_next, r.x, v);
    }
    storageBarrier();
    return power;
}

// The general path (damping, drag, a drive) in global memory, stage for stage as the
// register kernel's; each thread sums the work of its grains' dampers, drag and drive.
fn rk4_global_general(n: u32) {
    let psi0 = chain_id * STATE_ROWS * run.padded;
    let v0 = psi0 + run.padded;
    let sp0 = chain_id * 6u * run.padded;
    let a1 = sp0 + run.padded;
    let a2 = a1 + run.padded;
    let a3 = a2 + run.padded;
    let g0 = a3 + run.padded;
    let sv0 = g0 + run.padded;
    let h = coeffs[0];
    let h2 = coeffs[1];
    var dissipated = load_thread_value(3u);
    var work = real(0.0);
    if (DRIVE != 0u) {
        work = load_thread_value(5u);
    }
    let rows = RowsRk4General(psi0, v0, sp0, sv0, g0);
    var signal = vec2<real>(real(0.0), real(0.0));
    for (var s = 1u; s <= run.steps; s++) {
        let ev = (s - 1u) * EVALUATIONS;
        if (DRIVE != 0u) {
            signal = drive_at(ev);
        }
        var q1 = Power(global_damped_contact_forces(n, in_state(psi0), in_state(v0), g0, signal), real(0.0));
        storageBarrier();
        for (var j = thread; j < n; j += WG) {
            let r = global_damped_acceleration(j, g0, state[psi0 + j], state[v0 + j], signal);
            q1.dissipated = q1.dissipated + r.y;
            q1.drive = q1.drive + r.z;
            scratch[a1 + j] = r.x;
            scratch[sp0 + j] = fma(h2, state[v0 + j], state[psi0 + j]);
            scratch[sv0 + j] = fma(h2, r.x, state[v0 + j]);
        }
        storageBarrier();
        if (DRIVE != 0u) {
            signal = drive_at(ev + 1u);
        }
        let q2 = rk4_global_general_middle(n, rows, a2, a1, h2, signal);
        let q3 = rk4_global_general_middle(n, rows, a3, a2, h, signal);
        if (DRIVE != 0u) {
            signal = drive_at(ev + 2u);
        }
        var q4 = Power(global_damped_contact_forces(n, in_scratch(sp0), in_scratch(sv0), g0, signal), real(0.0));
        storageBarrier();
        for (var j = thread; j < n; j += WG) {
            let r = global_damped_acceleration(j, g0, scratch[sp0 + j], scratch[sv0 + j], signal);
            q4.dissipated = q4.dissipated + r.y;
            q4.drive = q4.drive + r.z;
            let next = rk4_update(state[psi0 + j], state[v0 + j], scratch[a1 + j], scratch[a2 + j], scratch[a3 + j],
                                  r.x);
            state[psi0 + j] = next.x;
            state[v0 + j] = next.y;
        }
        let step_work = stage_weighted_work(q1, q2, q3, q4);
        if (DISSIPATED_WORK) {
            dissipated = dissipated + step_work.dissipated;
        }
        work = work + step_work.drive;
        storageBarrier();
        record_global(run.first_step + s);
    }
    store_thread_value(3u, dissipated);
    if (DRIVE != 0u) {
        store_thread_value(5u, work);
    }
}
