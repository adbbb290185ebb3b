// The halo exchange through workgroup memory, for chains held by several subgroups. Each
// force evaluation publishes every thread's first and last displacement, double
// buffered, so one barrier per evaluation suffices. The engine appends this file or
// halo_subgroup.wgsl after chain_common.wgsl.

struct Invocation {
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(local_invocation_id) lid: vec3<u32>,
}

// The thread's place in its chain, below WG.
fn thread_index(inv: Invocation) -> u32 {
    return inv.lid.x;
}

var<workgroup> edge_first: array<array<real, WG>, 2>;
var<workgroup> edge_last: array<array<real, WG>, 2>;

// The displacements of the grain above this thread's first grain and of the grain below
// its last (0 below the chain's last thread; the first thread ignores its `above`).
fn exchange_edges(first: real, last: real) -> vec2<real> {
    let p = exchanges & 1u;
    exchanges += 1u;
    edge_first[p][thread] = first;
    edge_last[p][thread] = last;
    workgroupBarrier();
    let above = edge_last[p][max(thread, 1u) - 1u];
    let below = select(real(0.0), edge_first[p][min(thread + 1u, WG - 1u)], thread + 1u < WG);
    return vec2<real>(above, below);
}
