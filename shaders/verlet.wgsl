// Velocity Verlet, one workgroup per chain. CPU twin: Verlet::verlet_step
// (src/integrate/verlet.rs), operation for operation:
//   v += dt/2 a;  psi = flush_tiny(psi + dt v);  a = F(psi)/m;  v += dt/2 a.

const K: u32 = KSTEPS;
const E: u32 = G + 2u * K;

var<workgroup> halo: array<array<real, WG>, 12u * KSTEPS>;
var<private> xm: array<real, E>;
var<private> xd: array<real, E>;
var<private> xsd: array<real, E>;
var<private> xsf: array<real, E>;
var<private> xcontact: array<bool, E>;

fn load_ext(chain: u32, t: u32) {
    chain_id = chain;
    thread = t;
    first_grain = t * G;
    let info = chain * run.chain_u32_stride;
    last_contact = chain_u32[info + 1u];
    eta = chain_eta[chain];
    let c = chain * 4u * run.padded;
    for (var e = 0u; e < E; e++) {
        let gi = i32(first_grain + e) - i32(K);
        xm[e] = real(0.0);
        xd[e] = real(1.0);
        xsd[e] = real(1.0);
        xsf[e] = real(0.0);
        xcontact[e] = false;
        if (gi >= 0 && gi < i32(run.padded)) {
            let j = u32(gi);
            xm[e] = grain_const[c + j];
            xd[e] = grain_const[c + run.padded + j];
            xsd[e] = grain_const[c + 2u * run.padded + j];
            xsf[e] = grain_const[c + 3u * run.padded + j];
            xcontact[e] = j <= last_contact;
        }
    }
}

@compute @workgroup_size(WG)
fn verlet(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    load_ext(wid.x, lid.x);
    var psi: array<real, E>;
    var v: array<real, E>;
    var acc: array<real, E>;
    for (var e = 0u; e < E; e++) {
        psi[e] = real(0.0);
        v[e] = real(0.0);
        acc[e] = real(0.0);
    }
    let base = chain_id * 3u * run.padded + first_grain;
    for (var i = 0u; i < G; i++) {
        psi[K + i] = state[base + i];
        v[K + i] = state[base + run.padded + i];
        acc[K + i] = state[base + 2u * run.padded + i];
    }
    let dt = coeffs[0];
    let half_dt = coeffs[1];
    var parity = 0u;
    for (var s = 1u; s <= run.steps; s++) {
        if ((s - 1u) % K == 0u) {
            let p = parity * 6u * K;
            parity = 1u - parity;
            for (var k = 0u; k < K; k++) {
                halo[p + 3u * k][thread] = psi[K + k];
                halo[p + 3u * k + 1u][thread] = v[K + k];
                halo[p + 3u * k + 2u][thread] = acc[K + k];
                halo[p + 3u * (K + k)][thread] = psi[G + k];
                halo[p + 3u * (K + k) + 1u][thread] = v[G + k];
                halo[p + 3u * (K + k) + 2u][thread] = acc[G + k];
            }
            workgroupBarrier();
            let up = max(thread, 1u) - 1u;
            let down = min(thread + 1u, WG - 1u);
            for (var k = 0u; k < K; k++) {
                if (thread > 0u) {
                    psi[k] = halo[p + 3u * (K + k)][up];
                    v[k] = halo[p + 3u * (K + k) + 1u][up];
                    acc[k] = halo[p + 3u * (K + k) + 2u][up];
                }
                if (thread + 1u < WG) {
                    psi[G + K + k] = halo[p + 3u * k][down];
                    v[G + K + k] = halo[p + 3u * k + 1u][down];
                    acc[G + K + k] = halo[p + 3u * k + 2u][down];
                }
            }
        }
        for (var e = 0u; e < E; e++) {
            v[e] = v[e] + half_dt * acc[e];
            psi[e] = flush_tiny(psi[e] + dt * v[e]);
        }
        var g_above = real(0.0);
        for (var e = 0u; e < E; e++) {
            var next = real(0.0);
            if (e + 1u < E) {
                next = psi[min(e + 1u, E - 1u)];
            }
            var g = real(0.0);
            if (xcontact[e]) {
                g = contact_force(psi[e] - next, xd[e], xsd[e], xsf[e]);
            }
            acc[e] = (g_above - g) * xm[e];
            v[e] = v[e] + half_dt * acc[e];
            g_above = g;
        }
        let step = run.first_step + s;
        if (step % run.sample_stride == 0u) {
            let sample = step / run.sample_stride - run.first_sample;
            let info = chain_id * run.chain_u32_stride;
            for (var q = 0u; q < run.probes; q++) {
                let j = chain_u32[info + 2u + q];
                if (j >= first_grain && j < first_grain + G) {
                    let out = ((chain_id * run.probes + q) * run.sample_capacity + sample) * 2u;
                    for (var i = 0u; i < G; i++) {
                        if (first_grain + i == j) {
                            samples[out] = v[K + i];
                            samples[out + 1u] = psi[K + i];
                        }
                    }
                }
            }
        }
    }
    for (var i = 0u; i < G; i++) {
        state[base + i] = psi[K + i];
        state[base + run.padded + i] = v[K + i];
        state[base + 2u * run.padded + i] = acc[K + i];
        if (!is_finite(psi[K + i]) || !is_finite(v[K + i])) {
            atomicMin(&status[chain_id], first_grain + i);
        }
    }
}

// The same scheme on a chain kept in global memory (see chain_common.wgsl).
@compute @workgroup_size(WG)
fn verlet_global(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let n = load_chain_global(wid.x, lid.x);
    let psi0 = chain_id * 3u * run.padded;
    let v0 = psi0 + run.padded;
    let a0 = v0 + run.padded;
    let dt = coeffs[0];
    let half_dt = coeffs[1];
    for (var s = 1u; s <= run.steps; s++) {
        for (var j = thread; j < n; j += WG) {
            state[v0 + j] = state[v0 + j] + half_dt * state[a0 + j];
            state[psi0 + j] = flush_tiny(state[psi0 + j] + dt * state[v0 + j]);
        }
        storageBarrier();
        for (var j = thread; j < n; j += WG) {
            let a = global_acceleration(j, n, false, psi0);
            state[a0 + j] = a;
            state[v0 + j] = state[v0 + j] + half_dt * a;
        }
        storageBarrier();
        record_global(run.first_step + s);
    }
    check_finite_global(n);
}
