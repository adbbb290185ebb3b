// Velocity Verlet, one workgroup per chain. CPU twin: Verlet::verlet_step
// (src/integrate/verlet.rs), operation for operation:
//   v += dt/2 a;  psi = flush_tiny(psi + dt v);  a = F(psi)/m;  v += dt/2 a.
// On the general path (Verlet::run_general: damping, drag, a drive) the forces see the
// predicted velocity v + dt/2 a at t + dt (the half kicks dt/2 a flushed, as there:
// half_kick, and the displacements not: path_drift), and each thread sums the work its
// grains' dampers and drag take by the trapezoidal rule, W += dt/2 (P_old + P_new), and
// its drive's likewise.
// On that path the CPU drifts with a fused multiply-add; the driver may or may not
// contract this drift into one.
//
// The resident kernels run a dispatch in segments (chain_common.wgsl): inside one, the
// closing half kick of a step and the opening half kick and drift of the next share one
// loop; its last step closes alone, leaving the state whole to record or to store. The
// same arithmetic as step by step.

// A thread's work ledger on the general path: the work its grains' dampers and drag have
// taken and its drive has given so far, and their powers at the last evaluation (the
// trapezoidal rule's other end); in `state` rows 3 to 6 between dispatches.
struct Ledger {
    dissipated: real,
    work: real,
    last: Power,
}

fn load_ledger() -> Ledger {
    var ledger = Ledger(load_thread_value(3u), real(0.0), Power(load_thread_value(4u), real(0.0)));
    if (DRIVE != 0u) {
        ledger.work = load_thread_value(5u);
        ledger.last.drive = load_thread_value(6u);
    }
    return ledger;
}

// One step's work by the trapezoidal rule, W += dt/2 (P_old + P_new), for the dampers'
// (where the kernel sums it: DISSIPATED_WORK) and the drive's, ending at the evaluation's
// `power`.
fn add_to_ledger(ledger: ptr<function, Ledger>, power: Power) {
    if (DISSIPATED_WORK) {
        (*ledger).dissipated = (*ledger).dissipated + step_half_dt * ((*ledger).last.dissipated + power.dissipated);
        (*ledger).last.dissipated = power.dissipated;
    }
    (*ledger).work = (*ledger).work + step_half_dt * ((*ledger).last.drive + power.drive);
    (*ledger).last.drive = power.drive;
}

fn store_ledger(ledger: Ledger) {
    store_thread_value(3u, ledger.dissipated);
    store_thread_value(4u, ledger.last.dissipated);
    if (DRIVE != 0u) {
        store_thread_value(5u, ledger.work);
        store_thread_value(6u, ledger.last.drive);
    }
}

// A half kick dt/2 a of this kernel's path: flushed on the general one (half_kick).
fn path_half_kick(a: real) -> real {
    if (DAMPING != 0u) {
        return half_kick(a);
    }
    return step_half_dt * a;
}

// A drift psi + dt v of this kernel's path: flushed on the conservative one only. On the
// general one the velocities are sums of flushed half kicks, which keeps the
// displacements out of subnormal range without a flush (verlet.rs's drift_and_predict).
fn path_drift(psi: real, v: real) -> real {
    if (DAMPING != 0u) {
        return psi + step_dt * v;
    }
    return flush_tiny(psi + step_dt * v);
}

// The opening of a step for this thread's grains, from their accelerations: the half
// kick and the drift (global_open's twin; on the general path the velocity the forces see
// is formed by damped_accelerations).
fn open_step(psi: ptr<function, array<real, G>>, v: ptr<function, array<real, G>>,
             acc: ptr<function, array<real, G>>) {
    for (var i = 0u; i < G; i++) {
        (*v)[i] = (*v)[i] + path_half_kick((*acc)[i]);
        (*psi)[i] = path_drift((*psi)[i], (*v)[i]);
    }
}

// The closing half kick of a step, which leaves the state whole.
fn close_step(v: ptr<function, array<real, G>>, acc: ptr<function, array<real, G>>) {
    for (var i = 0u; i < G; i++) {
        (*v)[i] = (*v)[i] + path_half_kick((*acc)[i]);
    }
}

@compute @workgroup_size(WG)
fn verlet(inv: Invocation) {
    load_step_coefficients();
    load_chain(inv.wid.x, thread_index(inv));
    var psi: array<real, G>;
    var v: array<real, G>;
    var acc: array<real, G>;
    load_state(0u, &psi);
    load_state(1u, &v);
    load_state(2u, &acc);
    let dt = step_dt;
    let half_dt = step_half_dt;
    var ledger: Ledger;
    if (DAMPING != 0u) {
        ledger = load_ledger();
    }
    open_step(&psi, &v, &acc);
    let segments = segment_count();
    for (var w = 0u; w < segments; w++) {
        let span = segment_steps(w);
        let end = span.y;
        for (var s = span.x; s < end; s++) {
            if (DAMPING != 0u) {
                add_to_ledger(&ledger, damped_accelerations(&psi, &v, &acc, true, s - 1u));
                for (var i = 0u; i < G; i++) {
                    let kick = half_kick(acc[i]);
                    v[i] = v[i] + kick + kick;
                    psi[i] = psi[i] + dt * v[i];
                }
            } else {
                accelerations(&psi, &acc);
                for (var i = 0u; i < G; i++) {
                    let closed = v[i] + half_dt * acc[i];
                    v[i] = closed + half_dt * acc[i];
                    psi[i] = flush_tiny(psi[i] + dt * v[i]);
                }
            }
        }
        if (DAMPING != 0u) {
            add_to_ledger(&ledger, damped_accelerations(&psi, &v, &acc, true, end - 1u));
        } else {
            accelerations(&psi, &acc);
        }
        close_step(&v, &acc);
        record(run.first_step + end, &psi, &v);
        if (w + 1u < segments) {
            open_step(&psi, &v, &acc);
        }
    }
    if (DAMPING != 0u) {
        store_ledger(ledger);
    }
    store_state(0u, &psi);
    store_state(1u, &v);
    store_state(2u, &acc);
    check_finite(&psi, &v);
    check_layout(inv);
}

// The same scheme on a chain kept in global memory (see chain_common.wgsl), with its
// contact forces in `scratch` row `chain`. Two barriers per step: one after the forces,
// one after the kicks. The closing half kick of a step and the opening half kick and
// drift of the next run in one pass, except at sample steps and the dispatch's last
// step, where the state must be whole.

// The opening half kick and drift of a step, from the accelerations in `state`.
fn global_open(n: u32, psi0: u32, v0: u32, a0: u32) {
    for (var j = thread; j < n; j += WG) {
        let v = state[v0 + j] + step_half_dt * state[a0 + j];
        state[v0 + j] = v;
        state[psi0 + j] = flush_tiny(state[psi0 + j] + step_dt * v);
    }
}

// The opening half kick and drift of a step on the general path, and the velocity
// v + dt/2 a its forces see, into scratch[pr0 ..].
fn global_open_general(n: u32, psi0: u32, v0: u32, a0: u32, pr0: u32) {
    for (var j = thread; j < n; j += WG) {
        let kick = half_kick(state[a0 + j]);
        let v = state[v0 + j] + kick;
        state[v0 + j] = v;
        state[psi0 + j] = state[psi0 + j] + step_dt * v;
        scratch[pr0 + j] = v + kick;
    }
}

// The general path (damping, drag, a drive) in global memory, as the register kernel's:
// `scratch` rows per chain: contact forces, predicted velocities. Each thread sums the
// work of its grains' dampers, drag and drive, as there.
fn verlet_global_general(n: u32) {
    let psi0 = chain_id * STATE_ROWS * run.padded;
    let v0 = psi0 + run.padded;
    let a0 = v0 + run.padded;
    let g0 = chain_id * 2u * run.padded;
    let pr0 = g0 + run.padded;
    let dt = step_dt;
    var ledger = load_ledger();
    global_open_general(n, psi0, v0, a0, pr0);
    storageBarrier();
    for (var s = 1u; s <= run.steps; s++) {
        var signal = vec2<real>(real(0.0), real(0.0));
        if (DRIVE != 0u) {
            signal = drive_at(s - 1u);
        }
        var power = Power(global_damped_contact_forces(n, in_state(psi0), in_scratch(pr0), g0, signal), real(0.0));
        storageBarrier();
        let step = run.first_step + s;
        let whole = step % run.sample_stride == 0u || s == run.steps;
        for (var j = thread; j < n; j += WG) {
            let r = global_damped_acceleration(j, g0, state[psi0 + j], scratch[pr0 + j], signal);
            let a = r.x;
            let kick = half_kick(a);
            let v = state[v0 + j] + kick;
            power.dissipated = power.dissipated + r.y;
            power.drive = power.drive + r.z;
            if (whole) {
                state[v0 + j] = v;
                state[a0 + j] = a;
            } else {
                let v_next = v + kick;
                state[v0 + j] = v_next;
                state[psi0 + j] = state[psi0 + j] + dt * v_next;
                scratch[pr0 + j] = v_next + kick;
            }
        }
        add_to_ledger(&ledger, power);
        if (whole) {
            record_global(step);
            if (s < run.steps) {
                global_open_general(n, psi0, v0, a0, pr0);
            }
        }
        storageBarrier();
    }
    store_ledger(ledger);
}

@compute @workgroup_size(WG)
fn verlet_global(inv: Invocation) {
    load_step_coefficients();
    let n = load_chain_global(inv.wid.x, thread_index(inv));
    if (DAMPING != 0u) {
        verlet_global_general(n);
        check_finite_global(n);
        return;
    }
    let psi0 = chain_id * STATE_ROWS * run.padded;
    let v0 = psi0 + run.padded;
    let a0 = v0 + run.padded;
    let g0 = chain_id * run.padded;
    let dt = step_dt;
    let half_dt = step_half_dt;
    global_open(n, psi0, v0, a0);
    storageBarrier();
    for (var s = 1u; s <= run.steps; s++) {
        global_contact_forces(n, in_state(psi0), g0);
        storageBarrier();
        let step = run.first_step + s;
        let whole = step % run.sample_stride == 0u || s == run.steps;
        for (var j = thread; j < n; j += WG) {
            let a = global_acceleration(j, g0);
            let v = state[v0 + j] + half_dt * a;
            if (whole) {
                state[v0 + j] = v;
                state[a0 + j] = a;
            } else {
                let v_next = v + half_dt * a;
                state[v0 + j] = v_next;
                state[psi0 + j] = flush_tiny(state[psi0 + j] + dt * v_next);
            }
        }
        if (whole) {
            record_global(step);
            if (s < run.steps) {
                global_open(n, psi0, v0, a0);
            }
        }
        storageBarrier();
    }
    check_finite_global(n);
}
