// The halo exchange through workgroup memory, for chains held by several subgroups. Each
// force evaluation publishes every thread's first and last edge (its displacement, and on
// the general path its velocity too), double buffered, so one barrier per evaluation
// suffices. The engine appends this file or halo_subgroup.wgsl after chain_common.wgsl.

struct Invocation {
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(local_invocation_id) lid: vec3<u32>,
}

// The thread's place in its chain, below WG.
fn thread_index(inv: Invocation) -> u32 {
    return inv.lid.x;
}

// The exchange assumes nothing of subgroups (halo_subgroup.wgsl checks its own).
fn check_layout(inv: Invocation) {}

var<workgroup> edge_first: array<array<edge, WG>, 2>;
var<workgroup> edge_last: array<array<edge, WG>, 2>;

// The edges of the grain above this thread's first grain and of the grain below its last
// (0 below the chain's last thread; the first thread ignores its `above`).
fn exchange_edges(first: edge, last: edge) -> Halo {
    let p = exchanges & 1u;
    exchanges += 1u;
    edge_first[p][thread] = first;
    edge_last[p][thread] = last;
    workgroupBarrier();
    let above = edge_last[p][max(thread, 1u) - 1u];
    let below = select(edge(0.0), edge_first[p][min(thread + 1u, WG - 1u)], thread + 1u < WG);
    return Halo(above, below);
}
