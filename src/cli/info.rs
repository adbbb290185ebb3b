//! `gchain info`: the processor and what `--forces auto` takes on it, the adapters wgpu
//! sees, their features and the limits that matter here.

use gchain::gpu::context::adapter_summaries;
use gchain::integrate::{has_512_bit_vectors, has_full_width_512_bit_divider, Method};
use gchain::model::Forces;
use gchain::simulate::cpu::forces_taken;
use gchain::Precision;

pub fn execute() {
    let auto = |p: Precision| forces_taken(Method::Verlet, p, Forces::Auto).name();
    println!(
        "cpu: {}, {} threads, 512-bit vectors: {}; --forces auto takes the {} forces in f64, the {} in f32",
        crate::cli::cpu_model(),
        rayon::current_num_threads(),
        match (has_512_bit_vectors(), has_full_width_512_bit_divider()) {
            (true, true) => "yes, with a full-width divider (f64 exact loops at 512 bits)",
            (true, false) => "yes",
            (false, _) => "no",
        },
        auto(Precision::F64),
        auto(Precision::F32)
    );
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
        let (kernels, why) = if a.small_strain_kernels {
            ("small-strain", "the adapter skips a branch side no lane takes")
        } else {
            ("exact", "this adapter is not known to skip a branch side no lane takes")
        };
        println!("  --forces auto takes the {kernels} kernels ({why})");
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
