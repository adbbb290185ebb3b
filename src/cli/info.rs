//! `gchain info`: the adapters wgpu sees, their features and the limits that matter here.

use gchain::gpu::context::{all_adapters, describe, is_hardware};

pub fn execute() {
    let adapters = all_adapters();
    if adapters.is_empty() {
        println!("no wgpu adapters (install a Vulkan driver; for a software one: apt-get install mesa-vulkan-drivers)");
    }
    for (i, a) in adapters.iter().enumerate() {
        let info = a.get_info();
        let f = a.features();
        let l = a.limits();
        println!("adapter {i}: {}", describe(&info));
        println!(
            "  hardware GPU: {}",
            if is_hardware(&info) {
                "yes (used by --backend auto)"
            } else {
                "no (used by --backend gpu only)"
            }
        );
        println!(
            "  SHADER_F64: {}   TIMESTAMP_QUERY: {}   SUBGROUP: {} ({}..{} lanes)",
            f.contains(wgpu::Features::SHADER_F64),
            f.contains(wgpu::Features::TIMESTAMP_QUERY),
            f.contains(wgpu::Features::SUBGROUP),
            info.subgroup_min_size,
            info.subgroup_max_size
        );
        println!(
            "  max workgroup invocations {}, workgroup memory {} B, storage binding {} B, buffer {} B, workgroups per dimension {}",
            l.max_compute_invocations_per_workgroup,
            l.max_compute_workgroup_storage_size,
            l.max_storage_buffer_binding_size,
            l.max_buffer_size,
            l.max_compute_workgroups_per_dimension
        );
    }
}
