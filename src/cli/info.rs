//! `gchain info`: the adapters wgpu sees, their features and the limits that matter here.

use gchain::gpu::context::adapter_summaries;

pub fn execute() {
    let adapters = adapter_summaries();
    if adapters.is_empty() {
        println!("no wgpu adapters (install a Vulkan driver; for a software one: apt-get install mesa-vulkan-drivers)");
    }
    for (i, a) in adapters.iter().enumerate() {
        println!("adapter {i}: {}", a.description);
        println!(
            "  hardware GPU: {}",
            if a.hardware { "yes (used by --backend auto)" } else { "no (used by --backend gpu only)" }
        );
        println!(
            "  SHADER_F64: {}   TIMESTAMP_QUERY: {}   SUBGROUP: {} ({}..{} lanes)",
            a.shader_f64, a.timestamp_query, a.subgroup, a.subgroup_sizes.0, a.subgroup_sizes.1
        );
        println!(
            "  max workgroup invocations {}, workgroup memory {} B, storage binding {} B, buffer {} B, workgroups per dimension {}",
            a.max_workgroup_invocations,
            a.workgroup_memory_bytes,
            a.max_storage_binding_bytes,
            a.max_buffer_bytes,
            a.max_workgroups_per_dimension
        );
    }
}
