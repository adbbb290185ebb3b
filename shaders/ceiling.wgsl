// The card's ceiling for a grain-step: only the work no Hertz contact can avoid, one
// square root and one division, per grain per step, in the integrators' layout (G grains
// per thread in registers, WG threads per workgroup). CPU twin: gpu::ceiling::
// sqrt_div_ceiling (src/gpu/ceiling.rs). The engine prepends
//   alias real = f32 | f64;  const G: u32;  const WG: u32;
//
// Each grain iterates x <- U0 + x / (sqrt(d + x) + sd + 1): the step depends on the one
// before, so nothing can be hoisted out of the loop, and the map contracts to a fixed
// point of order 1e-2, so the values stay normal numbers whatever the step count.

struct Params {
    steps: u32,
}

const U0: real = 1e-3;

@group(0) @binding(0) var<uniform> params: Params;
// d and sd of each grain, interleaved.
@group(0) @binding(1) var<storage, read> consts: array<real>;
@group(0) @binding(2) var<storage, read_write> values: array<real>;

@compute @workgroup_size(WG)
fn sqrt_div_ceiling(@builtin(global_invocation_id) gid: vec3<u32>) {
    let base = gid.x * G;
    var x: array<real, G>;
    var d: array<real, G>;
    var sd: array<real, G>;
    for (var i = 0u; i < G; i++) {
        x[i] = values[base + i];
        d[i] = consts[2u * (base + i)];
        sd[i] = consts[2u * (base + i) + 1u];
    }
    for (var s = 0u; s < params.steps; s++) {
        for (var i = 0u; i < G; i++) {
            x[i] = U0 + x[i] / (sqrt(d[i] + x[i]) + sd[i] + real(1.0));
        }
    }
    for (var i = 0u; i < G; i++) {
        values[base + i] = x[i];
    }
}
