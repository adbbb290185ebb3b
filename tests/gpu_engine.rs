//! The GPU engine against the CPU reference, on whatever adapter wgpu offers (Mesa's
//! lavapipe in CI). Tolerances are stated per test.

mod common;

use common::*;
use gchain::gpu::{GpuRun, HaloExchange};
use gchain::integrate::Method;
use gchain::model::{Bottom, Chain, ChainSpec, Forces, Impurities};
use gchain::progress::UnderWay;
use gchain::simulate::{cpu, ChainRecord, RunPlan};
use gchain::Precision;

fn gpu_run(ctx: &gchain::gpu::GpuContext, chains: &[Chain], plan: &RunPlan) -> Vec<ChainRecord> {
    let mut run = GpuRun::new(ctx);
    run.max_steps_per_dispatch = 70; // several dispatches per run, not a multiple of the sampling
    let records = run.run(chains, plan).expect("GPU run");
    assert!(run.timings.dispatches > 1);
    records
}

/// One chain run by the GPU engine and again by its CPU twin, with the largest deviations
/// of its probe series and of its first snapshot, relative to their peaks.
struct Twin {
    gpu: ChainRecord,
    cpu: ChainRecord,
    dev: f64,
    snap: f64,
}

/// A GPU run of `per_dispatch` steps per dispatch, on the global-memory kernels if
/// `force_global`.
fn gpu_run_of(ctx: &gchain::gpu::GpuContext, per_dispatch: u64, force_global: bool) -> GpuRun<'_> {
    let mut run = GpuRun::new(ctx);
    run.force_global = force_global;
    run.max_steps_per_dispatch = per_dispatch;
    run
}

/// Runs `specs` under `plan` on the GPU with `run`, and each chain again on the CPU.
fn against_cpu_twins(run: &mut GpuRun, specs: &[ChainSpec], plan: &RunPlan) -> Vec<Twin> {
    let chains = cpu::prepare(specs, plan).unwrap();
    let records = run.run(&chains, plan).unwrap();
    chains
        .iter()
        .zip(records)
        .map(|(chain, gpu)| {
            let cpu = cpu::run_chain(chain, plan, gpu.chain);
            let dev = record_deviation(&gpu, &cpu);
            let snap = relative_deviation(&cpu.snapshots[0].1, &gpu.snapshots[0].1);
            Twin { gpu, cpu, dev, snap }
        })
        .collect()
}

/// Every precision and fixed-step method, each on the register and on the global-memory
/// kernels.
fn precisions_methods_and_kernels() -> impl Iterator<Item = (Precision, Method, bool)> {
    [Precision::F64, Precision::F32].into_iter().flat_map(|precision| {
        [Method::Verlet, Method::Rk4]
            .into_iter()
            .flat_map(move |method| [false, true].map(|global| (precision, method, global)))
    })
}

/// Asserts a twin's probe and snapshot deviations within the GPU's bound against the CPU
/// (1e-12 of the peak in f64, 1e-4 in f32), and returns the bound for the test's other
/// checks.
fn assert_within_twin_bound(precision: Precision, method: Method, chain: usize, dev: f64, snap: f64) -> f64 {
    let tolerance = if precision == Precision::F64 { 1e-12 } else { 1e-4 };
    assert!(dev <= tolerance && snap <= tolerance, "{method} chain {chain}: {dev:e} / {snap:e}");
    tolerance
}

fn probes_plan(method: Method, precision: Precision, t_end: f64) -> RunPlan {
    let mut p = with_precision(plan(method, 1e-3, t_end, vec![1, 100, 300, 499, 700], 0.01), precision);
    p.observation.snapshot_times = vec![t_end];
    p
}

#[test]
fn gpu_f64_verlet_and_rk4_match_the_cpu_same_scheme_to_1e_12() {
    let Some(ctx) = gpu() else { return };
    let spec = ChainSpec { impulse: 1.0, ..ChainSpec::default() };
    let chains =
        cpu::prepare(std::slice::from_ref(&spec), &probes_plan(Method::Verlet, Precision::F64, 3.0)).unwrap();
    for method in [Method::Verlet, Method::Rk4] {
        let plan = probes_plan(method, Precision::F64, 3.0);
        let gpu = &gpu_run(&ctx, &chains, &plan)[0];
        let cpu = cpu::run_chain(&chains[0], &plan, 0);
        let dev = record_deviation(gpu, &cpu);
        let snap = relative_deviation(&cpu.snapshots[0].1, &gpu.snapshots[0].1);
        println!("{method} f64, 3000 steps: probe deviation {dev:.2e}, snapshot deviation {snap:.2e}");
        assert!(dev <= 1e-12 && snap <= 1e-12, "{method}: GPU f64 deviates {dev:e} / {snap:e} from the CPU");
    }
}

/// The engine's default layouts: 32 grains a thread on a CPU adapter (lavapipe), for a
/// damped chain as for a conservative one (`CPU_ADAPTER_GRAINS_PER_THREAD`, measured
/// there: BENCHMARKS.md), 8 on a hardware GPU; one run holds both kinds, each in a batch
/// of its own kernel.
#[test]
fn damped_and_conservative_chains_take_the_adapters_default_layout() {
    let Some(ctx) = gpu() else { return };
    use gchain::model::{Damping, DampingLaw};
    let uniform = ChainSpec { impulse: 1.0, ..ChainSpec::default() };
    let damped = ChainSpec {
        damping: Damping { coefficient: 2e-3, law: DampingLaw::Hertz, drag: 0.01 },
        ..uniform.clone()
    };
    let plan = probes_plan(Method::Verlet, Precision::F32, 0.05);
    let chains = cpu::prepare(&[uniform, damped], &plan).unwrap();
    let mut run = GpuRun::new(&ctx);
    run.run(&chains, &plan).unwrap();
    let mut layouts: Vec<(bool, String)> =
        run.batches.iter().map(|(k, _)| (k.damping.is_some(), k.layout_name())).collect();
    layouts.sort();
    let layout =
        if ctx.is_hardware() { resident_layout(&ctx, 128, 8) } else { resident_layout(&ctx, 32, 32) };
    let expected = [(false, layout.clone()), (true, layout)];
    assert_eq!(layouts, expected, "{}", ctx.describe());
}

#[test]
fn gpu_results_do_not_depend_on_the_kernel_layout() {
    // Each grain's arithmetic is the same whatever the threads per chain and grains per
    // thread. The driver may still fuse multiply-adds differently in differently unrolled
    // loops (SPIR-V from WGSL allows contraction), so layouts are held to the engine's
    // f64 bound against the CPU, 1e-12 relative (measured on lavapipe: Verlet identical,
    // RK4 within 4e-15).
    let Some(ctx) = gpu() else { return };
    let spec = ChainSpec { grains: 700, impulse: 1.0, ..ChainSpec::default() };
    for method in [Method::Verlet, Method::Rk4] {
        let plan = probes_plan(method, Precision::F64, 0.5);
        let chains = cpu::prepare(std::slice::from_ref(&spec), &plan).unwrap();
        let runs: Vec<(String, ChainRecord)> = [3, 8, 16, 32]
            .into_iter()
            .map(|g| {
                let mut run = GpuRun::new(&ctx);
                run.grains_per_thread = Some(g);
                let record = run.run(&chains, &plan).expect("GPU run").remove(0);
                (run.batches[0].0.layout_name(), record)
            })
            .collect();
        let layouts: Vec<&str> = runs.iter().map(|(l, _)| l.as_str()).collect();
        let expected = [(256, 3), (128, 6), (64, 11), (32, 22)].map(|(t, g)| resident_layout(&ctx, t, g));
        assert_eq!(layouts, expected, "{method}");
        for (layout, record) in &runs[1..] {
            let dev = record_deviation(record, &runs[0].1);
            let snap = relative_deviation(&runs[0].1.snapshots[0].1, &record.snapshots[0].1);
            println!("{method} f64, layout {layout} vs {}: probes {dev:.2e}, snapshot {snap:.2e}", runs[0].0);
            assert!(dev <= 1e-12 && snap <= 1e-12, "{method}: layout {layout} deviates {dev:e} / {snap:e}");
        }
    }
}

#[test]
fn gpu_f32_matches_the_cpu_f32_emulation_closely() {
    let Some(ctx) = gpu() else { return };
    let spec = ChainSpec { impulse: 1.0, ..ChainSpec::default() };
    for method in [Method::Verlet, Method::Rk4] {
        let plan = probes_plan(method, Precision::F32, 3.0);
        let chains = cpu::prepare(std::slice::from_ref(&spec), &plan).unwrap();
        let gpu = &gpu_run(&ctx, &chains, &plan)[0];
        let cpu = cpu::run_chain(&chains[0], &plan, 0);
        let dev = record_deviation(gpu, &cpu);
        println!("{method} f32, 3000 steps: GPU vs CPU f32 emulation deviates {dev:.2e} of the probe peak");
        // Same operations in the same order; only contraction into fused multiply-adds by the
        // driver may differ, a few ulps per step.
        assert!(dev <= 1e-4, "{method}: GPU f32 deviates {dev:e} from the CPU f32 emulation");
    }
}

/// Pins a miscompilation: with naga's index clamps on private arrays, lavapipe (Mesa
/// 22.3) computed wrong values at 26 or more grains per thread once the chain had run a
/// few hundred steps (RK4 from about 400 steps, Verlet by 2000), at every workgroup size
/// tried. So the kernels are compiled without those clamps (`GpuContext::compile`). This
/// runs the largest layout the engine may choose, 32 grains per thread, past that point,
/// with gaps opening under the hard kick. Tolerances as in the tests above: the engine's
/// f64 bound, and for f32 a few ulps per step of differently fused multiply-adds.
#[test]
fn resident_kernels_at_the_largest_grains_per_thread_match_the_cpu() {
    let Some(ctx) = gpu() else { return };
    let max = gchain::gpu::engine::MAX_RESIDENT_GRAINS_PER_THREAD;
    let spec = ChainSpec { grains: 32 * max as usize, impulse: 1.0, ..ChainSpec::default() };
    for precision in [Precision::F32, Precision::F64] {
        for method in [Method::Verlet, Method::Rk4] {
            let plan = probes_plan(method, precision, 2.5);
            let chains = cpu::prepare(std::slice::from_ref(&spec), &plan).unwrap();
            let mut run = GpuRun::new(&ctx);
            run.grains_per_thread = Some(max);
            let gpu = run.run(&chains, &plan).unwrap().remove(0);
            assert_eq!(
                run.batches[0].0.layout_name(),
                resident_layout(&ctx, 32, max),
                "{method} {precision}"
            );
            let cpu = cpu::run_chain(&chains[0], &plan, 0);
            let dev = record_deviation(&gpu, &cpu);
            let snap = relative_deviation(&cpu.snapshots[0].1, &gpu.snapshots[0].1);
            println!("{method} {precision}, 32 x {max}, 2500 steps: probes {dev:.2e}, snapshot {snap:.2e}");
            let bound = match precision {
                Precision::F32 => 1e-4,
                Precision::F64 => 1e-12,
            };
            assert!(dev <= bound && snap <= bound, "{method} {precision}: deviates {dev:e} / {snap:e}");
        }
    }
}

/// The lanes of a subgroup exchange halos by shuffles, and only the subgroups' edge lanes
/// through workgroup memory (a chain one subgroup holds touches no workgroup memory and
/// takes no barrier): the same arithmetic, so the same results as the workgroup exchange in the
/// same layout and as the CPU, within the bounds of the tests above, for a chain of one
/// subgroup and one of four. A damped chain's edges carry velocities beside
/// displacements, exchanged the same ways.
#[test]
fn subgroup_halo_exchange_matches_the_workgroup_one_and_the_cpu() {
    let Some(ctx) = gpu() else { return };
    let Some(lanes) = ctx.subgroup_size() else {
        // lavapipe, the CI adapter, has subgroups of 8: there the test must run.
        assert!(ctx.is_hardware(), "{} offers no subgroups of one size", ctx.describe());
        eprintln!("SKIPPED: {} has no subgroups of one size", ctx.describe());
        return;
    };
    use gchain::model::{Damping, DampingLaw, Kick};
    // 25 grains a thread, the threads one subgroup or four.
    for subgroups in [1, 4] {
        let threads = subgroups * lanes;
        let grains = 25 * threads as usize;
        let impurities = Impurities { depth: grains / 2, ..Impurities::default() };
        let uniform = ChainSpec { grains, impulse: 1.0, impurities, ..ChainSpec::default() };
        let damped = ChainSpec {
            kicks: vec![Kick { grain: grains - 10, velocity: -0.5 }],
            damping: Damping { coefficient: 2e-3, law: DampingLaw::Hertz, drag: 0.01 },
            ..uniform.clone()
        };
        for spec in [uniform, damped] {
            subgroup_halo_case(&ctx, &spec, threads);
        }
    }
}

/// One chain of [`subgroup_halo_exchange_matches_the_workgroup_one_and_the_cpu`], held by
/// `threads` threads of 25 grains, in both schemes and precisions.
fn subgroup_halo_case(ctx: &gchain::gpu::GpuContext, spec: &ChainSpec, threads: u32) {
    let grains = spec.grains;
    for (precision, method) in [Precision::F32, Precision::F64]
        .into_iter()
        .flat_map(|p| [Method::Verlet, Method::Rk4].into_iter().map(move |m| (p, m)))
    {
        let probes = vec![1, grains / 4, grains / 2, grains];
        let mut plan = with_precision(plan(method, 1e-3, 2.5, probes, 0.01), precision);
        plan.observation.snapshot_times = vec![2.5];
        let chains = cpu::prepare(std::slice::from_ref(spec), &plan).unwrap();
        let run_with = |halo: HaloExchange| {
            let mut run = GpuRun::new(ctx);
            run.grains_per_thread = Some(32);
            run.halo = halo;
            let record = run.run(&chains, &plan).unwrap().remove(0);
            (run.batches[0].0.layout_name(), record)
        };
        let (layout, shuffled) = run_with(HaloExchange::Auto);
        let (workgroup_layout, exchanged) = run_with(HaloExchange::Workgroup);
        assert_eq!(
            (layout.as_str(), workgroup_layout),
            (format!("{threads}x25/sg").as_str(), format!("{threads}x25"))
        );
        let cpu = cpu::run_chain(&chains[0], &plan, 0);
        let bound = match precision {
            Precision::F32 => 1e-4,
            Precision::F64 => 1e-12,
        };
        for (against, other) in [("workgroup exchange", &exchanged), ("CPU", &cpu)] {
            let dev = record_deviation(&shuffled, other);
            let snap = relative_deviation(&other.snapshots[0].1, &shuffled.snapshots[0].1);
            let what = if spec.damping.is_none() { "uniform" } else { "damped" };
            println!(
                "{what} {method} {precision}, {layout} against the {against}: probes {dev:.2e}, snapshot {snap:.2e}"
            );
            assert!(
                dev <= bound && snap <= bound,
                "{what} {method} {precision} vs {against}: {dev:e} / {snap:e}"
            );
        }
    }
}

/// A kernel of the subgroup halo run in subgroups other than those it assumes (the
/// adapter's lanes halved or doubled, as `HaloExchange::Subgroups` may guess wrong on an
/// adapter that reports a range) fails the run with a GPU error naming the assumption,
/// and returns no result; the adapter's own size runs and matches the CPU.
#[test]
fn kernels_run_in_subgroups_their_halo_does_not_assume_fail_and_return_no_result() {
    let Some(ctx) = gpu() else { return };
    let Some(lanes) = ctx.subgroup_size() else { return };
    // Four subgroups of 32 grains a thread.
    let grains = 32 * 4 * lanes as usize - 50;
    let spec = ChainSpec { grains, impulse: 1.0, ..ChainSpec::default() };
    for method in [Method::Verlet, Method::Rk4] {
        let plan = with_precision(plan(method, 1e-3, 0.5, vec![1, grains / 2], 0.01), Precision::F32);
        let chains = cpu::prepare(std::slice::from_ref(&spec), &plan).unwrap();
        let run_assuming = |assumed: u32| {
            let mut run = GpuRun::new(&ctx);
            run.grains_per_thread = Some(32);
            run.halo = HaloExchange::Subgroups(assumed);
            run.run(&chains, &plan)
        };
        for assumed in [lanes / 2, lanes * 2].into_iter().filter(|&l| l > 0) {
            match run_assuming(assumed) {
                Err(gchain::Error::Gpu(message)) => {
                    println!("{method}, {assumed} lanes assumed: {message}");
                    assert!(message.contains(&format!("full ones of {assumed} lanes")), "{message}");
                }
                Err(e) => panic!("{method}, {assumed} lanes assumed: another error: {e}"),
                Ok(_) => panic!("{method}, {assumed} lanes assumed where the adapter has {lanes}: it ran"),
            }
        }
        let gpu = run_assuming(lanes).unwrap().remove(0);
        let dev = record_deviation(&gpu, &cpu::run_chain(&chains[0], &plan, 0));
        assert!(gpu.is_complete() && dev <= 1e-4, "{method}: {dev:e}");
    }
}

#[test]
fn gpu_f32_verlet_agrees_with_bulirsch_stoer_within_its_truncation_error() {
    let Some(ctx) = gpu() else { return };
    // Probes the pulse has reached by t = 10 (grain 700 sees only its precursor).
    let spec = ChainSpec::default();
    let mut verlet = probes_plan(Method::Verlet, Precision::F32, 10.0);
    verlet.observation.probes = vec![1, 100, 300, 499];
    let mut bs = verlet.clone();
    bs.integration.method = Method::Bs;
    bs.integration.precision = Precision::F64;
    bs.integration.rtol = 1e-11;
    let chains = cpu::prepare(std::slice::from_ref(&spec), &verlet).unwrap();
    let gpu = &gpu_run(&ctx, &chains, &verlet)[0];
    let reference = cpu::run_chain(&chains[0], &bs, 0);
    let scheme = cpu::run_chain(&chains[0], &with_precision(verlet.clone(), Precision::F64), 0);
    let truncation = record_deviation(&scheme, &reference);
    let dev = record_deviation(gpu, &reference);
    println!(
        "GPU f32 Verlet vs BS: {dev:.3e}; Verlet's own truncation error (CPU f64 vs BS): {truncation:.3e}"
    );
    assert!(dev <= 1.5 * truncation, "GPU deviates {dev:e}, truncation error alone is {truncation:e}");
}

#[test]
fn heterogeneous_ensemble_chains_each_equal_their_single_chain_cpu_run() {
    let Some(ctx) = gpu() else { return };
    let mut specs = Vec::new();
    for (i, grains) in [120usize, 500, 1000, 1300].into_iter().enumerate() {
        for impulse in [0.01, 0.3, 2.0, 8.0] {
            for (count, mass) in [(0usize, 1.0), (1, 0.1), (5, 0.1), (3, 2.5)] {
                specs.push(ChainSpec {
                    grains,
                    impulse,
                    impurities: Impurities { count, mass, depth: grains / 2 + i },
                    ..ChainSpec::default()
                });
            }
        }
    }
    specs.push(ChainSpec {
        grains: 300,
        gravity: 0.0,
        impulse: 1.0,
        impurities: Impurities::NONE,
        ..ChainSpec::default()
    });
    specs.push(ChainSpec {
        grains: 250,
        gravity: 0.0,
        impulse: 0.5,
        bottom: Bottom::Free,
        ..ChainSpec::default_small()
    });
    specs.push(ChainSpec {
        grains: 400,
        gravity: 2.0,
        exponent: 2.0,
        impulse: 0.5,
        ..ChainSpec::default_small()
    });
    assert!(specs.len() >= 64);
    let mut plan = with_precision(plan(Method::Verlet, 5e-4, 1.0, vec![1, 50, 100], 0.005), Precision::F64);
    plan.observation.snapshot_times = vec![0.5];
    let chains = cpu::prepare(&specs, &plan).unwrap();
    let mut run = GpuRun::new(&ctx);
    run.max_chains_per_batch = Some(12);
    let under_way = UnderWay::default();
    run.watch.under_way = Some(&under_way);
    let records = run.run(&chains, &plan).unwrap();
    assert!(run.timings.batches >= 5, "expected several batches, got {}", run.timings.batches);
    assert_eq!(under_way.share(chains.len()), 1.0, "every chain of every batch counted to its end");
    // Within each kernel's group of chains, batches are as equal as they can be: the
    // groups of 16 chains run as 8 + 8, not 12 + 4.
    for (key, _) in &run.batches {
        let sizes: Vec<usize> = run.batches.iter().filter(|(k, _)| k == key).map(|&(_, n)| n).collect();
        let (min, max) = (sizes.iter().min().unwrap(), sizes.iter().max().unwrap());
        println!("{}: batches of {sizes:?}", key.layout_name());
        assert!(max <= &12 && max - min <= 1, "{key:?}: batches of {sizes:?} chains");
    }
    for (chain, gpu) in chains.iter().zip(&records) {
        let cpu = cpu::run_chain(chain, &plan, gpu.chain);
        let dev = record_deviation(gpu, &cpu);
        let snap = relative_deviation(&cpu.snapshots[0].1, &gpu.snapshots[0].1);
        assert!(
            dev <= 1e-12 && snap <= 1e-12,
            "chain {} ({:?}): deviation {dev:e} / {snap:e}",
            gpu.chain,
            chain.spec
        );
    }
}

#[test]
fn ensemble_of_4096_chains_of_1000_grains_completes_batched() {
    let Some(ctx) = gpu() else { return };
    let specs: Vec<ChainSpec> =
        (0..4096).map(|i| ChainSpec { impulse: 0.1 + 0.001 * i as f64, ..ChainSpec::default() }).collect();
    let plan = with_precision(plan(Method::Verlet, 1e-3, 0.05, vec![1, 10], 0.01), Precision::F64);
    let chains = cpu::prepare(&specs, &plan).unwrap();
    let mut run = GpuRun::new(&ctx);
    let records = run.run(&chains, &plan).unwrap();
    println!("4096 chains x 1000 grains, f64: {} batches, {:?}", run.timings.batches, run.timings);
    assert_eq!(records.len(), 4096);
    // Each chain's constants take rows x 1024 padded grains x 8 bytes (4 rows, 5 with
    // the small-strain kernels' 1/delta); a batch holds what the device's largest storage
    // binding allows.
    let limits = ctx.device.limits();
    let binding = limits.max_storage_buffer_binding_size.min(limits.max_buffer_size);
    let chain_bytes = u64::from(run.batches[0].0.const_rows()) * 1024 * 8;
    let expected = (4096 * chain_bytes).div_ceil(binding / chain_bytes * chain_bytes);
    assert_eq!(run.timings.batches, expected, "batches for a {binding}-byte binding");
    for i in [0, 1234, 4095] {
        let cpu = cpu::run_chain(&chains[i], &plan, i);
        assert!(record_deviation(&records[i], &cpu) <= 1e-12, "chain {i}");
    }
}

#[test]
fn rest_state_stays_exactly_at_rest_on_the_gpu() {
    let Some(ctx) = gpu() else { return };
    for precision in [Precision::F32, Precision::F64] {
        for method in [Method::Verlet, Method::Rk4] {
            let spec = ChainSpec { impulse: 0.0, ..ChainSpec::default() };
            let mut plan = with_precision(plan(method, 1e-3, 2.0, vec![1, 300, 500, 1000], 0.1), precision);
            plan.observation.snapshot_times = vec![2.0];
            let chains = cpu::prepare(&[spec], &plan).unwrap();
            let r = &gpu_run(&ctx, &chains, &plan)[0];
            assert!(
                r.probe_v.iter().chain(&r.probe_psi).flatten().all(|&x| x == 0.0),
                "{method} {precision}"
            );
            assert!(r.snapshots[0].1.iter().all(|&x| x == 0.0), "{method} {precision}");
        }
    }
}

#[test]
fn non_finite_chain_is_reported_alone_and_does_not_poison_the_others() {
    let Some(ctx) = gpu() else { return };
    let specs = vec![
        ChainSpec { impulse: 0.5, ..ChainSpec::default() },
        ChainSpec { impulse: 1e30, ..ChainSpec::default() },
        ChainSpec { impulse: 2.0, ..ChainSpec::default() },
    ];
    let mut plan = with_precision(plan(Method::Verlet, 1e-3, 1.0, vec![1, 200], 0.01), Precision::F32);
    plan.integration.allow_unstable = true;
    let chains = cpu::prepare(&specs, &plan).unwrap();
    let records = gpu_run(&ctx, &chains, &plan);
    let bad = records[1].failure.as_ref().expect("the 1e30 kick overflows");
    println!("chain 1 failure: {bad:?}");
    assert!(bad.grain >= 1 && bad.time > 0.0 && bad.time <= 1.0);
    for i in [0, 2] {
        assert!(records[i].is_complete(), "chain {i} was poisoned");
        let cpu = cpu::run_chain(&chains[i], &plan, i);
        assert!(record_deviation(&records[i], &cpu) <= 1e-4, "chain {i}");
    }
}

#[test]
fn chains_of_5000_grains_run_resident_in_f32_and_f64() {
    let Some(ctx) = gpu() else { return };
    let spec = ChainSpec {
        grains: 5000,
        impulse: 5.0,
        impurities: Impurities { depth: 60, ..Impurities::default() },
        ..ChainSpec::default()
    };
    for (precision, tolerance) in [(Precision::F64, 1e-12), (Precision::F32, 1e-4)] {
        let mut plan =
            with_precision(plan(Method::Verlet, 1e-3, 0.3, vec![1, 20, 60, 4999], 0.01), precision);
        plan.observation.snapshot_times = vec![0.3];
        let chains = cpu::prepare(std::slice::from_ref(&spec), &plan).unwrap();
        let gpu = &gpu_run(&ctx, &chains, &plan)[0];
        let cpu = cpu::run_chain(&chains[0], &plan, 0);
        let dev = relative_deviation(&cpu.snapshots[0].1, &gpu.snapshots[0].1);
        println!("5000 grains {precision}: snapshot deviation {dev:.2e}");
        assert!(dev <= tolerance, "{precision}: {dev:e}");
    }
}

#[test]
fn global_memory_kernels_match_the_cpu_like_the_resident_ones() {
    let Some(ctx) = gpu() else { return };
    let specs = vec![
        ChainSpec { grains: 700, impulse: 2.0, ..ChainSpec::default() },
        ChainSpec {
            grains: 1000,
            impulse: 0.3,
            bottom: Bottom::Free,
            gravity: 0.0,
            ..ChainSpec::default_small()
        },
    ];
    // Dispatches of 300 and of 301 steps, so that dispatch boundaries fall on both even
    // and odd steps (a kernel that alternates buffers per step must end either way with
    // the state in place).
    for (method, per_dispatch) in [(Method::Verlet, 300), (Method::Verlet, 301), (Method::Rk4, 300)] {
        let mut plan = with_precision(plan(method, 1e-3, 1.0, vec![1, 50, 333], 0.01), Precision::F64);
        plan.observation.snapshot_times = vec![1.0];
        for Twin { gpu, dev, snap, .. } in
            against_cpu_twins(&mut gpu_run_of(&ctx, per_dispatch, true), &specs, &plan)
        {
            println!(
                "{method} global, {per_dispatch} steps per dispatch, chain {}: {dev:.2e} / {snap:.2e}",
                gpu.chain
            );
            assert!(dev <= 1e-12 && snap <= 1e-12, "{method} chain {}: {dev:e} / {snap:e}", gpu.chain);
        }
    }
}

#[test]
fn chains_too_long_for_registers_run_on_the_global_memory_kernel() {
    let Some(ctx) = gpu() else { return };
    let limits = ctx.device.limits();
    let threads = limits.max_compute_invocations_per_workgroup.min(limits.max_compute_workgroup_size_x);
    let grains = (threads * gchain::gpu::engine::MAX_RESIDENT_GRAINS_PER_THREAD) as usize + 100;
    let spec = ChainSpec {
        grains,
        impulse: 1.0,
        impurities: Impurities { depth: 30, ..Impurities::default() },
        ..ChainSpec::default()
    };
    let mut plan = with_precision(plan(Method::Verlet, 1e-3, 0.2, vec![1, 30, grains], 0.01), Precision::F32);
    plan.observation.snapshot_times = vec![0.2];
    let chains = cpu::prepare(std::slice::from_ref(&spec), &plan).unwrap();
    let gpu = &GpuRun::new(&ctx).run(&chains, &plan).unwrap()[0];
    let cpu = cpu::run_chain(&chains[0], &plan, 0);
    let dev = relative_deviation(&cpu.snapshots[0].1, &gpu.snapshots[0].1);
    println!("{grains} grains on the global-memory kernel, f32: snapshot deviation {dev:.2e}");
    assert!(dev <= 1e-4, "{dev:e}");
}

#[test]
fn long_damped_f64_chains_keep_the_threads_the_subgroup_halo_fits_and_match_the_cpu() {
    // The per-thread halo of a damped f64 chain needs 32 bytes a thread, so lavapipe's 32
    // KiB fit 512 threads (16384 grains resident); the subgroup halo needs that a
    // subgroup, and a chain of 20000 grains keeps 1024 threads in registers.
    let Some(ctx) = gpu() else { return };
    let Some(lanes) = ctx.subgroup_size() else { return };
    use gchain::model::{Damping, DampingLaw};
    let limits = ctx.device.limits();
    let most = limits.max_compute_invocations_per_workgroup.min(limits.max_compute_workgroup_size_x);
    let grains = 20_000;
    let spec = ChainSpec {
        grains,
        impulse: 1.0,
        damping: Damping { coefficient: 2e-3, law: DampingLaw::Hertz, drag: 0.01 },
        ..ChainSpec::default()
    };
    let mut plan = with_precision(plan(Method::Verlet, 1e-3, 0.2, vec![1, 30, grains], 0.01), Precision::F64);
    plan.observation.snapshot_times = vec![0.2];
    let chains = cpu::prepare(std::slice::from_ref(&spec), &plan).unwrap();
    let mut run = GpuRun::new(&ctx);
    let gpu = run.run(&chains, &plan).unwrap().remove(0);
    let (key, _) = run.batches[0];
    let threads =
        (grains as u32).div_ceil(gchain::gpu::engine::MAX_RESIDENT_GRAINS_PER_THREAD).next_power_of_two();
    if threads <= most && threads.is_multiple_of(lanes) {
        assert!(key.resident && key.subgroup_halo == Some(lanes) && key.workgroup_size >= threads, "{key:?}");
        assert!(key.workgroup_bytes() <= limits.max_compute_workgroup_storage_size, "{key:?}");
    }
    let cpu = cpu::run_chain(&chains[0], &plan, 0);
    let (dev, snap) =
        (record_deviation(&gpu, &cpu), relative_deviation(&cpu.snapshots[0].1, &gpu.snapshots[0].1));
    println!("{grains} damped grains, f64, {key:?}: deviation {dev:.2e} / {snap:.2e}");
    assert!(dev <= 1e-12 && snap <= 1e-12, "{dev:e} / {snap:e}");
}

/// The ceiling kernel of `gchain bench --compare` must do the work it is timed for: every
/// grain's value after its steps is the CPU twin's, and far from where it started. Vulkan
/// lets a division and a square root each be off by 2.5 ulp, and the map's slope is at
/// most 1 / (1 + 2 sqrt(1e-3)) = 0.94, so rounding errors add up to at most 17 x 5 ulp:
/// the bounds are 6e-6 (f32) and 1e-14 (f64), relative.
#[test]
fn ceiling_kernel_does_the_work_of_its_cpu_twin() {
    use gchain::gpu::ceiling::{grain_inputs, measure, sqrt_div_ceiling};
    let Some(ctx) = gpu() else { return };
    for (precision, bound) in [(Precision::F32, 6e-6), (Precision::F64, 1e-14)] {
        if precision == Precision::F64 && !ctx.supports_f64() {
            continue;
        }
        let (workgroups, threads, g, steps) = (3, 32, 5, 40);
        let run = measure(&ctx, precision, workgroups, (threads, g), steps).unwrap();
        assert_eq!(run.grains, (workgroups * threads * g) as usize);
        let mut worst: f64 = 0.0;
        for (k, &gpu) in run.values.iter().enumerate() {
            let (x, d, sd) = grain_inputs(k);
            let cpu = match precision {
                Precision::F32 => sqrt_div_ceiling(x as f32, d as f32, sd as f32, steps) as f64,
                Precision::F64 => sqrt_div_ceiling(x, d, sd, steps),
            };
            assert!(cpu > 100.0 * x, "grain {k}: {x} -> {cpu} moved too little to tell");
            worst = worst.max((gpu - cpu).abs() / cpu);
        }
        println!("{precision}: ceiling kernel against its CPU twin, worst {worst:.1e}");
        assert!(worst <= bound, "{precision}: the ceiling kernel deviates {worst:e} from its twin");
    }
}

#[test]
fn general_chains_per_grain_constants_kicks_and_precompression_match_the_cpu_on_both_kernels() {
    // Tapered, decorated and disordered radii (per-contact eta_k), several blocks light
    // and heavy, a precompression, two kicks: the kernels read every constant per grain.
    let Some(ctx) = gpu() else { return };
    use gchain::model::general::Disorder;
    use gchain::model::{Kick, Profile};
    let specs = vec![
        ChainSpec {
            grains: 400,
            impulse: 0.5,
            precompression: 3.0,
            kicks: vec![Kick { grain: 250, velocity: -0.2 }],
            profile: Profile { taper: 0.001, decoration: 0.7, ..Profile::default() },
            impurities: Impurities { depth: 120, count: 3, mass: 0.1 },
            blocks: vec![Impurities { depth: 300, count: 2, mass: 6.0 }],
            ..ChainSpec::default()
        },
        ChainSpec {
            grains: 300,
            gravity: 0.0,
            impulse: 1.0,
            kicks: vec![Kick { grain: 300, velocity: -1.0 }],
            bottom: Bottom::Free,
            profile: Profile {
                disorder: Disorder {
                    spread: 0.3,
                    seed: 11,
                    of: gchain::model::general::DisorderOf::Radius,
                    ..Disorder::default()
                },
                ..Profile::default()
            },
            ..ChainSpec::default_small()
        },
    ];
    for force_global in [false, true] {
        for method in [Method::Verlet, Method::Rk4] {
            let mut plan =
                with_precision(plan(method, 1e-3, 1.5, vec![1, 100, 250, 299], 0.01), Precision::F64);
            plan.observation.snapshot_times = vec![1.5];
            for Twin { gpu, dev, snap, .. } in
                against_cpu_twins(&mut gpu_run_of(&ctx, 400, force_global), &specs, &plan)
            {
                println!("{method} global={force_global} chain {}: {dev:.2e} / {snap:.2e}", gpu.chain);
                assert!(dev <= 1e-12 && snap <= 1e-12, "{method} chain {}: {dev:e} / {snap:e}", gpu.chain);
            }
        }
    }
}

#[test]
fn damped_chains_with_drag_match_their_cpu_twins_and_balance_energy() {
    // Every new term on the kernels: hertz and linear damping, drag, with per-grain
    // constants and kicks; f64 against the CPU's general paths, which they copy.
    let Some(ctx) = gpu() else { return };
    use gchain::model::{Damping, DampingLaw, Kick, Profile};
    let damped = |law, coefficient, exponent| ChainSpec {
        grains: 200,
        exponent,
        impulse: 0.5,
        kicks: vec![Kick { grain: 150, velocity: -0.3 }],
        precompression: 1.0,
        profile: Profile { taper: 5e-4, ..Profile::default() },
        impurities: Impurities { depth: 100, count: 3, mass: 0.2 },
        damping: Damping { coefficient, law, drag: 0.01 },
        ..ChainSpec::default()
    };
    let specs = vec![
        damped(DampingLaw::Hertz, 2e-3, 1.5),
        damped(DampingLaw::Linear, 5.0, 1.5),
        damped(DampingLaw::Hertz, 2e-3, 2.5),
        ChainSpec {
            grains: 200,
            impurities: Impurities { depth: 150, count: 5, mass: 0.1 },
            ..ChainSpec::default()
        },
        // Horizontal with a free bottom: the last grain has no contact below it.
        ChainSpec {
            grains: 200,
            gravity: 0.0,
            impulse: 0.5,
            bottom: Bottom::Free,
            impurities: Impurities { depth: 100, count: 3, mass: 0.3 },
            damping: Damping { coefficient: 2e-3, law: DampingLaw::Hertz, drag: 0.05 },
            ..ChainSpec::default()
        },
    ];
    for (precision, method, force_global) in precisions_methods_and_kernels() {
        let mut plan = with_precision(plan(method, 1e-3, 1.0, vec![1, 100, 170, 200], 0.01), precision);
        plan.observation.snapshot_times = vec![1.0];
        plan.observation.energy_dt = Some(0.5);
        for Twin { gpu, cpu, dev, snap } in
            against_cpu_twins(&mut gpu_run_of(&ctx, 333, force_global), &specs, &plan)
        {
            let last = cpu.energy.len() - 1;
            let work = (gpu.dissipated[last] - cpu.dissipated[last]).abs() / cpu.energy[0];
            println!(
                "{method} {precision:?} global {force_global} chain {}: {dev:.2e} / {snap:.2e}, work \
                 {work:.2e}",
                gpu.chain
            );
            let tolerance = assert_within_twin_bound(precision, method, gpu.chain, dev, snap);
            assert!(
                work <= tolerance,
                "{method} chain {}: dissipated work off by {work:e} of E(0)",
                gpu.chain
            );
            if specs[gpu.chain].damping.is_none() {
                assert_eq!(gpu.dissipated[last], 0.0);
            } else {
                assert!(gpu.dissipated[last] > 0.01 * gpu.energy[0], "the dampers took their share");
            }
        }
    }
}

#[test]
fn driven_chains_match_their_cpu_twins_with_the_drives_work() {
    // Each drive the kernels take (a top wall or piston, a bottom wall or piston), with
    // and without damping, f64 and f32, Verlet and RK4, against the CPU's general paths:
    // the host evaluates the signal at the times those evaluate it.
    let Some(ctx) = gpu() else { return };
    use gchain::model::{Damping, DampingLaw, Drive, DriveKind, End, Signal};
    let driven = |end, kind, signal, damping| ChainSpec {
        grains: 150,
        impulse: 0.3,
        precompression: 1.0,
        impurities: Impurities { depth: 60, count: 3, mass: 0.3 },
        damping,
        drive: Some(Drive { end, kind, signal }),
        ..ChainSpec::default()
    };
    let gauss = |amplitude| Signal::Gaussian { amplitude, center: 0.4, width: 0.1 };
    let hertz = Damping { coefficient: 2e-3, law: DampingLaw::Hertz, drag: 0.0 };
    let linear = Damping { coefficient: 5.0, law: DampingLaw::Linear, drag: 0.01 };
    let specs = vec![
        driven(End::Top, DriveKind::Displacement, gauss(1e-3), hertz),
        driven(
            End::Top,
            DriveKind::Force,
            Signal::HalfSine { amplitude: 5.0, duration: 0.3 },
            Damping::default(),
        ),
        driven(
            End::Bottom,
            DriveKind::Displacement,
            Signal::Sine { amplitude: 2e-4, frequency: 3.0 },
            linear,
        ),
        driven(End::Bottom, DriveKind::Force, gauss(2.0), Damping::default()),
        // Two chains sharing the first one's kind with another signal: a second table row.
        driven(End::Top, DriveKind::Displacement, gauss(5e-4), Damping::default()),
    ];
    for (precision, method, force_global) in precisions_methods_and_kernels() {
        let mut plan = with_precision(plan(method, 1e-3, 0.8, vec![1, 75, 150], 0.01), precision);
        plan.observation.snapshot_times = vec![0.8];
        plan.observation.energy_dt = Some(0.2);
        for Twin { gpu, cpu, dev, snap } in
            against_cpu_twins(&mut gpu_run_of(&ctx, 333, force_global), &specs, &plan)
        {
            let last = cpu.energy.len() - 1;
            // Both works against the chain's energy scale: the kick's or the drive's.
            let scale = cpu.energy[0].max(cpu.work[last].abs());
            let work = (gpu.work[last] - cpu.work[last]).abs() / scale;
            let dissipated = (gpu.dissipated[last] - cpu.dissipated[last]).abs() / scale;
            println!(
                "{method} {precision:?} global {force_global} chain {}: {dev:.2e} / {snap:.2e}, work \
                 {work:.2e}, dissipated {dissipated:.2e}",
                gpu.chain
            );
            let tolerance = assert_within_twin_bound(precision, method, gpu.chain, dev, snap);
            assert!(cpu.work[last] != 0.0, "chain {}: the drive did work", gpu.chain);
            assert!(
                work <= tolerance && dissipated <= tolerance,
                "{method} chain {}: drive's work off by {work:e}, dissipated by {dissipated:e}",
                gpu.chain
            );
        }
    }
}

/// The resident kernels run a dispatch in segments that end at its sample steps and at its
/// last step (`segment_steps` in chain_common.wgsl): whatever the dispatch length against
/// the sampling stride (7 steps here: dispatches of 1 step, of 5, shorter than the stride,
/// of 13, which starts each dispatch at another phase of it, and of the whole run), every
/// sample is recorded at its step and the chain ends where its CPU twin does, on the
/// conservative and on the general path.
#[test]
fn resident_kernels_record_every_sample_whatever_the_dispatch_length() {
    let Some(ctx) = gpu() else { return };
    use gchain::model::{Damping, DampingLaw};
    let conservative = ChainSpec {
        grains: 120,
        impulse: 1.0,
        impurities: Impurities { depth: 60, ..Impurities::default() },
        ..ChainSpec::default()
    };
    let damped = ChainSpec {
        damping: Damping { coefficient: 2e-3, law: DampingLaw::Hertz, drag: 0.01 },
        ..conservative.clone()
    };
    let specs = [conservative, damped];
    for method in [Method::Verlet, Method::Rk4] {
        let mut plan = plan(method, 1e-3, 0.2, vec![1, 60, 120], 0.007);
        plan.observation.snapshot_times = vec![0.2];
        for per_dispatch in [1, 5, 13, 200] {
            let twins = against_cpu_twins(&mut gpu_run_of(&ctx, per_dispatch, false), &specs, &plan);
            for Twin { gpu, cpu, dev, snap } in &twins {
                println!(
                    "{method} {per_dispatch} steps a dispatch, chain {}: {dev:.2e} / {snap:.2e}",
                    gpu.chain
                );
                assert_eq!(gpu.times, cpu.times, "{method} {per_dispatch}: samples at other times");
                assert_within_twin_bound(Precision::F64, method, gpu.chain, *dev, *snap);
            }
        }
    }
}

#[test]
fn kernels_without_the_dissipated_work_step_the_same_chains_as_with_it() {
    // A run that records no energy takes kernels that leave the dampers' and drag's power
    // out (`KernelKey::dissipated_work`), as the CPU schemes do: on both kinds of kernel
    // its probes and snapshots are the run with energy's, and its CPU twin's within the
    // twin bound.
    let Some(ctx) = gpu() else { return };
    use gchain::model::{Damping, DampingLaw, Drive, DriveKind, End, Signal};
    let damped = ChainSpec {
        grains: 200,
        impulse: 0.5,
        precompression: 1.0,
        impurities: Impurities { depth: 100, count: 3, mass: 0.2 },
        damping: Damping { coefficient: 2e-3, law: DampingLaw::Hertz, drag: 0.01 },
        ..ChainSpec::default()
    };
    let driven = ChainSpec {
        damping: Damping { coefficient: 5.0, law: DampingLaw::Linear, drag: 0.01 },
        drive: Some(Drive {
            end: End::Bottom,
            kind: DriveKind::Displacement,
            signal: Signal::Sine { amplitude: 2e-4, frequency: 3.0 },
        }),
        ..damped.clone()
    };
    let specs = [damped, driven];
    for (precision, method, force_global) in precisions_methods_and_kernels() {
        let mut plan = with_precision(plan(method, 1e-3, 0.8, vec![1, 100, 200], 0.01), precision);
        plan.observation.snapshot_times = vec![0.8];
        let mut with_energy = plan.clone();
        with_energy.observation.energy_dt = Some(0.4);
        let chains = cpu::prepare(&specs, &with_energy).unwrap();
        let mut run = gpu_run_of(&ctx, 333, force_global);
        let tallied = run.run(&chains, &with_energy).unwrap();
        assert!(run.batches.iter().all(|(key, _)| key.dissipated_work), "{:?}", run.batches);
        let mut run = gpu_run_of(&ctx, 333, force_global);
        let twins = against_cpu_twins(&mut run, &specs, &plan);
        assert!(run.batches.iter().all(|(key, _)| !key.dissipated_work), "{:?}", run.batches);
        for (Twin { gpu, dev, snap, .. }, with) in twins.iter().zip(&tallied) {
            assert_within_twin_bound(precision, method, gpu.chain, *dev, *snap);
            let same = record_deviation(gpu, with)
                .max(relative_deviation(&with.snapshots[0].1, &gpu.snapshots[0].1));
            println!(
                "{method} {precision:?} global {force_global} chain {}: {dev:.2e} / {snap:.2e} from the CPU, \
                 {same:.2e} from the run with energy",
                gpu.chain
            );
            assert!(same <= 1e-12, "chain {}: {same:e} from the run with energy", gpu.chain);
            assert!(gpu.dissipated.is_empty() && !with.dissipated.is_empty());
        }
    }
}

#[test]
fn damped_driven_chains_too_long_for_registers_run_on_the_global_memory_kernel() {
    // Past what the register kernels hold the engine takes the global-memory kernels, on
    // the general path too (each of its terms is pinned against the CPU by the twin tests
    // above with `force_global`).
    let Some(ctx) = gpu() else { return };
    use gchain::model::{Damping, DampingLaw, Drive, DriveKind, End, Signal};
    let limits = ctx.device.limits();
    let threads = limits.max_compute_invocations_per_workgroup.min(limits.max_compute_workgroup_size_x);
    let grains = (threads * gchain::gpu::engine::MAX_RESIDENT_GRAINS_PER_THREAD) as usize + 100;
    let spec = ChainSpec {
        grains,
        impulse: 1.0,
        damping: Damping { coefficient: 2e-3, law: DampingLaw::Hertz, drag: 0.01 },
        drive: Some(Drive {
            end: End::Top,
            kind: DriveKind::Force,
            signal: Signal::HalfSine { amplitude: 1.0, duration: 0.1 },
        }),
        ..ChainSpec::default()
    };
    let mut plan = with_precision(plan(Method::Verlet, 1e-3, 0.2, vec![1, 30, grains], 0.01), Precision::F32);
    plan.observation.snapshot_times = vec![0.2];
    plan.observation.energy_dt = Some(0.1);
    let chains = cpu::prepare(std::slice::from_ref(&spec), &plan).unwrap();
    let mut run = GpuRun::new(&ctx);
    let gpu = run.run(&chains, &plan).unwrap().remove(0);
    assert!(run.batches.iter().all(|(key, _)| !key.resident && key.damping.is_some()), "{:?}", run.batches);
    let cpu = cpu::run_chain(&chains[0], &plan, 0);
    let dev = relative_deviation(&cpu.snapshots[0].1, &gpu.snapshots[0].1);
    // Each thread sums the powers of many grains here (t, t + WG, ...): the chain's work
    // is the CPU's to the f32 rounding of those sums.
    let last = cpu.energy.len() - 1;
    let scale = cpu.energy[0].max(cpu.work[last].abs());
    let work = (gpu.work[last] - cpu.work[last]).abs() / scale;
    let dissipated = (gpu.dissipated[last] - cpu.dissipated[last]).abs() / scale;
    println!(
        "{grains} damped, driven grains on the global-memory kernel, f32: snapshot deviation {dev:.2e}, \
         drive's work {work:.2e}, dissipated {dissipated:.2e}"
    );
    assert!(dev <= 1e-4, "{dev:e}");
    assert!(cpu.work[last] != 0.0 && cpu.dissipated[last] > 0.0, "the drive and the dampers did work");
    assert!(work <= 1e-6 && dissipated <= 1e-6, "drive's work off by {work:e}, dissipated by {dissipated:e}");
}

#[test]
fn small_strain_kernels_match_their_cpu_twins_and_the_exact_forces() {
    // The kernels evaluate the small-strain polynomials (both tiers) contact by contact
    // like the CPU (SmallStrain::force_or), a thread whose contacts are all within the
    // inner tier without testing each (the same forces; here the top threads hold the
    // pulse and test, the deeper ones do not), their coefficients compiled in as exact
    // literals: GPU and CPU twins agree to the f64 bound (measured on lavapipe: identical
    // probe series, snapshots within 3e-18), and the GPU's small-strain run equals its
    // exact-force run to rounding. Weak and strong pulses, register and global-memory
    // kernels; asked for by name, so taken on any adapter (left to the engine, where
    // the adapter skips untaken branch sides).
    let Some(ctx) = gpu() else { return };
    let specs = vec![
        ChainSpec { grains: 700, impulse: 0.05, ..ChainSpec::default() },
        ChainSpec { grains: 700, impulse: 5.0, ..ChainSpec::default() },
    ];
    for method in [Method::Verlet, Method::Rk4] {
        for force_global in [false, true] {
            let mut plan = with_precision(plan(method, 1e-3, 1.0, vec![1, 50, 333], 0.01), Precision::F64);
            plan.observation.snapshot_times = vec![1.0];
            plan.integration.forces = gchain::model::Forces::SmallStrain;
            let mut run = gpu_run_of(&ctx, 300, force_global);
            let small = against_cpu_twins(&mut run, &specs, &plan);
            assert!(
                run.batches.iter().all(|(key, _)| key.small_strain),
                "{method}: the kernels took exact forces"
            );
            for Twin { gpu, dev, snap, .. } in &small {
                println!(
                    "{method} small-strain, global {force_global}, chain {}: {dev:.2e} / {snap:.2e}",
                    gpu.chain
                );
                assert!(*dev <= 1e-12 && *snap <= 1e-12, "{method} chain {}: {dev:e} / {snap:e}", gpu.chain);
            }
            // Exact forces asked for, even where the engine would choose the polynomial.
            plan.integration.forces = gchain::model::Forces::Exact;
            let mut run = gpu_run_of(&ctx, 300, force_global);
            run.small_strain_kernels = true;
            let exact = run.run(&cpu::prepare(&specs, &plan).unwrap(), &plan).unwrap();
            assert!(run.batches.iter().all(|(key, _)| !key.small_strain), "{method}: exact forces asked for");
            for (s, e) in small.iter().zip(&exact) {
                let dev = record_deviation(&s.gpu, e);
                println!("{method} GPU small-strain against exact, chain {}: {dev:.2e}", e.chain);
                assert!(dev <= 1e-12, "{method} chain {}: {dev:e}", e.chain);
            }
        }
    }
}

#[test]
fn auto_forces_take_the_small_strain_kernels_only_where_untaken_branches_are_skipped() {
    // Hardware GPUs and lavapipe from Mesa 25 (gpu::context::skips_untaken_branches);
    // Debian 12's lavapipe (Mesa 22.3, as CI has it) keeps the exact kernels.
    let Some(ctx) = gpu() else { return };
    let run = GpuRun::new(&ctx);
    assert_eq!(run.small_strain_kernels, ctx.skips_untaken_branches());
    let auto = if ctx.skips_untaken_branches() { Forces::SmallStrain } else { Forces::Exact };
    assert_eq!(run.forces_taken(Forces::Auto), auto);
    // What run.json records of the GPU backend's forces is the engine's default choice.
    assert_eq!(gchain::gpu::engine::forces_taken(&ctx, Forces::Auto), auto);
    for named in [Forces::SmallStrain, Forces::Exact] {
        assert_eq!(run.forces_taken(named), named);
        assert_eq!(gchain::gpu::engine::forces_taken(&ctx, named), named);
    }
}
