// The halo exchange by subgroup shuffles, for a chain held by one subgroup: no workgroup
// memory and no barrier, since a subgroup's lanes run in lockstep. The engine uses it only
// where every subgroup of the adapter has exactly WG lanes, so the workgroup is one
// subgroup. Grains follow the lane index, so that the lane above holds the grains above.

struct Invocation {
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(subgroup_invocation_id) lane: u32,
}

// The thread's place in its chain, below WG.
fn thread_index(inv: Invocation) -> u32 {
    return inv.lane;
}

// As in halo_workgroup.wgsl. Every lane calls this at the same point of the same step, as
// shuffles need.
fn exchange_edges(first: edge, last: edge) -> Halo {
    let above = subgroupShuffleUp(last, 1u);
    let below = subgroupShuffleDown(first, 1u);
    return Halo(above, select(edge(0.0), below, thread + 1u < WG));
}
