// The halo exchange by subgroup shuffles, for an adapter whose subgroups all have SG lanes
// (8 on lavapipe, 32 on NVIDIA) and a chain held by NSG = WG / SG of them: within a
// subgroup the lanes exchange their edges by shuffles; only each subgroup's first and
// last lanes reach the next subgroup's, through workgroup memory, double buffered, with
// one barrier per exchange. A chain one subgroup holds takes neither (its one-entry arrays
// are declared, never touched). Grains follow the subgroup and lane indices, so that the
// lane above holds the grains above. The engine appends this file or halo_workgroup.wgsl
// after chain_common.wgsl.
//
// The loads across subgroups sit under their lane's test, not selected: lavapipe loads
// workgroup memory at a lane-dependent address one lane at a time, each lane's value
// passed through the stack into the vector, and under the test it loads for the one lane
// that takes it instead of for all eight (at 32 threads of 1000-grain chains the Verlet
// kernels ran 1.10-1.29x faster so than through halo_workgroup.wgsl, BENCHMARKS.md "Halos
// by subgroup shuffles"). On a GPU the test costs the subgroup one short divergent load.

struct Invocation {
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(subgroup_id) subgroup: u32,
    @builtin(subgroup_invocation_id) lane: u32,
    @builtin(subgroup_size) lanes: u32,
}

const NSG: u32 = WG / SG;

// This thread's subgroup in the workgroup and lane in the subgroup.
var<private> subgroup_index: u32;
var<private> lane_index: u32;

// The thread's place in its chain, below WG: the lane is below SG, and the subgroup is
// clamped below NSG so that no index into the edge arrays can pass their end (the kernels
// run without naga's bounds checks); a workgroup of NSG full subgroups never needs it.
fn thread_index(inv: Invocation) -> u32 {
    subgroup_index = min(inv.subgroup, NSG - 1u);
    lane_index = inv.lane;
    return subgroup_index * SG + lane_index;
}

// Where the workgroup ran in subgroups other than NSG full ones of SG lanes (another
// size, or partial ones, which number more than NSG), the shuffles passed the wrong
// edges: the thread marks the batch's layout word, the last of `status`, and the host
// discards the batch. Called once the steps are done (called first, the check slowed
// lavapipe's uniform f32 Verlet kernel by 4%).
fn check_layout(inv: Invocation) {
    if (inv.subgroup >= NSG || inv.lanes != SG) {
        atomicMin(&status[arrayLength(&status) - 1u], LAYOUT_FAULT);
    }
}

var<workgroup> edge_first: array<array<edge, NSG>, 2>;
var<workgroup> edge_last: array<array<edge, NSG>, 2>;

// As in halo_workgroup.wgsl. Every lane calls this at the same point of the same step, as
// shuffles and the barrier need.
fn exchange_edges(first: edge, last: edge) -> Halo {
    var above = subgroupShuffleUp(last, 1u);
    var below = subgroupShuffleDown(first, 1u);
    if (NSG > 1u) {
        let p = exchanges & 1u;
        exchanges += 1u;
        if (lane_index == 0u) {
            edge_first[p][subgroup_index] = first;
        }
        if (lane_index == SG - 1u) {
            edge_last[p][subgroup_index] = last;
        }
        workgroupBarrier();
        if (lane_index == 0u) {
            above = edge_last[p][max(subgroup_index, 1u) - 1u];
        }
        if (lane_index == SG - 1u) {
            below = edge_first[p][min(subgroup_index + 1u, NSG - 1u)];
        }
    }
    return Halo(above, select(edge(0.0), below, thread + 1u < WG));
}
