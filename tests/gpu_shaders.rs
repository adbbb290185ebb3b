//! Every WGSL kernel, in every precision and for the layouts and laws the engine uses,
//! is validated by naga (no GPU needed).

use gchain::gpu::shaders::{self, KernelKey};
use gchain::integrate::Method;
use gchain::Precision;

#[test]
fn every_kernel_variant_validates_with_naga() {
    let mut count = 0;
    for method in [Method::Verlet, Method::Rk4] {
        for precision in [Precision::F32, Precision::F64] {
            for (workgroup_size, grains_per_thread, resident, subgroup_halo) in [
                (32, 1, true, None),
                (128, 8, true, None),
                (1024, 5, true, None),
                (256, 20, true, None),
                (256, 1, false, None),
                // One subgroup, and several (lavapipe's subgroups of 8, NVIDIA's of 32).
                (8, 32, true, Some(8)),
                (32, 32, true, Some(32)),
                (32, 32, true, Some(8)),
                (1024, 5, true, Some(32)),
            ] {
                use gchain::model::{DampingLaw, DriveKind, End};
                // The conservative path with exact and small-strain forces, and the general
                // one (damping, drive): each drive once, with either damping law.
                let (h, l) = (Some(DampingLaw::Hertz), Some(DampingLaw::Linear));
                let general = [
                    (None, None, false),
                    (None, None, true),
                    (h, None, false),
                    (l, None, false),
                    (h, Some((End::Top, DriveKind::Displacement)), false),
                    (l, Some((End::Top, DriveKind::Force)), false),
                    (h, Some((End::Bottom, DriveKind::Displacement)), false),
                    (l, Some((End::Bottom, DriveKind::Force)), false),
                ];
                // The general path with its dampers' work summed and without (alternately).
                for (twice_p, &(damping, drive, small_strain)) in
                    [2, 3, 4, 5].into_iter().flat_map(|p| general.iter().map(move |d| (p, d)))
                {
                    let key = KernelKey {
                        method,
                        precision,
                        grains_per_thread,
                        workgroup_size,
                        twice_p,
                        resident,
                        subgroup_halo,
                        damping,
                        drive,
                        dissipated_work: damping.is_some() && (twice_p + count) % 2 == 0,
                        small_strain,
                    };
                    let src = shaders::source(&key);
                    let module = shaders::validate(&src).unwrap_or_else(|e| panic!("{key:?}: {e}"));
                    assert!(
                        module.entry_points.iter().any(|e| e.name == key.entry_point()),
                        "{key:?} lacks its entry point"
                    );
                    // The engine sizes workgroups by what the host believes the kernel declares.
                    assert_eq!(declared_workgroup_bytes(&module), key.workgroup_bytes(), "{key:?}");
                    count += 1;
                }
            }
        }
    }
    assert_eq!(count, 2 * 2 * 4 * 9 * 8);
    for precision in [Precision::F32, Precision::F64] {
        let src = gchain::gpu::ceiling::source(precision, 8, 128);
        let module = shaders::validate(&src).unwrap_or_else(|e| panic!("ceiling {precision}: {e}"));
        assert!(module.entry_points.iter().any(|e| e.name == gchain::gpu::ceiling::ENTRY_POINT));
    }
}

/// The workgroup memory a module declares, by naga's layout of its types.
fn declared_workgroup_bytes(module: &naga::Module) -> u32 {
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(module.to_ctx()).expect("naga lays out every type of a valid module");
    module
        .global_variables
        .iter()
        .filter(|(_, g)| g.space == naga::AddressSpace::WorkGroup)
        .map(|(_, g)| layouter[g.ty].size)
        .sum()
}

#[test]
fn workgroup_memory_fits_the_smallest_driver_limit() {
    // lavapipe offers 32 KiB of workgroup memory, NVIDIA 48 KiB: the edge arrays of the
    // largest layout must fit either.
    let key = KernelKey {
        method: Method::Rk4,
        precision: Precision::F64,
        grains_per_thread: 5,
        workgroup_size: 1024,
        twice_p: 3,
        resident: true,
        subgroup_halo: None,
        damping: None,
        drive: None,
        dissipated_work: false,
        small_strain: false,
    };
    assert!(key.workgroup_bytes() <= 32 * 1024, "{} bytes", key.workgroup_bytes());
    // The general path's edges carry velocities too: the engine gives its chains half the
    // threads there, so that they fit as well.
    use gchain::gpu::engine::halo_fitting;
    let lavapipe = ((8, 1024), 32 * 1024);
    assert_eq!(halo_fitting(lavapipe.0, lavapipe.1, Precision::F64, 1, 1), (8, 1024));
    let (_, most) = halo_fitting(lavapipe.0, lavapipe.1, Precision::F64, 2, 1);
    assert_eq!(most, 512);
    let general = KernelKey { workgroup_size: most, damping: Some(gchain::model::DampingLaw::Hertz), ..key };
    assert!(general.workgroup_bytes() <= 32 * 1024, "{} bytes", general.workgroup_bytes());
    assert_eq!(halo_fitting(lavapipe.0, lavapipe.1, Precision::F32, 2, 1), (8, 1024));
    // The subgroup halo keeps an edge a subgroup: the general path's f64 chains keep all
    // the threads, within the limit still.
    assert_eq!(halo_fitting(lavapipe.0, lavapipe.1, Precision::F64, 2, 8), (8, 1024));
    let shuffled = KernelKey { workgroup_size: 1024, subgroup_halo: Some(8), ..general };
    assert!(shuffled.workgroup_bytes() <= 32 * 1024, "{} bytes", shuffled.workgroup_bytes());
}

#[test]
fn kernel_flush_threshold_is_exactly_the_cpu_one() {
    use gchain::Real;
    for precision in [Precision::F32, Precision::F64] {
        let key = KernelKey {
            method: Method::Verlet,
            precision,
            grains_per_thread: 8,
            workgroup_size: 128,
            twice_p: 3,
            resident: true,
            subgroup_halo: None,
            damping: None,
            drive: None,
            dissipated_work: false,
            small_strain: false,
        };
        let module = shaders::validate(&shaders::source(&key)).unwrap();
        let (_, tiny) = module.constants.iter().find(|(_, c)| c.name.as_deref() == Some("TINY")).unwrap();
        let value = match module.global_expressions[tiny.init] {
            naga::Expression::Literal(naga::Literal::F32(x)) => x as f64,
            naga::Expression::Literal(naga::Literal::F64(x)) => x,
            ref other => panic!("TINY is {other:?}"),
        };
        let want = match precision {
            Precision::F32 => f32::TINY as f64,
            Precision::F64 => f64::TINY,
        };
        assert_eq!(value, want, "{precision}: the kernels flush below a different threshold");
    }
}

/// The source of every kernel the engine builds, named: the ceiling kernel, and each
/// integrator resident (with either halo exchange) and in global memory, on the
/// conservative path and on the general one with a driven top wall, with p = 5/2 so that
/// every loop is there.
fn every_kernel_source() -> Vec<(String, String)> {
    let mut sources = vec![("ceiling".to_string(), gchain::gpu::ceiling::source(Precision::F64, 8, 128))];
    for method in [Method::Verlet, Method::Rk4] {
        for (resident, subgroup_halo) in [(true, None), (true, Some(32)), (true, Some(8)), (false, None)] {
            let key = KernelKey {
                method,
                precision: Precision::F64,
                grains_per_thread: if resident { 8 } else { 1 },
                workgroup_size: if subgroup_halo == Some(32) { 32 } else { 128 },
                twice_p: 5,
                resident,
                subgroup_halo,
                damping: None,
                drive: None,
                dissipated_work: false,
                small_strain: true,
            };
            sources.push((format!("{key:?}"), shaders::source(&key)));
            let general = KernelKey {
                damping: Some(gchain::model::DampingLaw::Hertz),
                drive: Some((gchain::model::End::Top, gchain::model::DriveKind::Displacement)),
                dissipated_work: true,
                small_strain: false,
                ..key
            };
            sources.push((format!("{general:?}"), shaders::source(&general)));
        }
    }
    sources
}

/// The kernels are compiled without naga's injected loop bounds (`GpuContext::kernel`), so
/// every loop must end by construction: each is a `for` over a counter, up to a count fixed
/// before the dispatch, and no loop body assigns its counter. `run.steps` is below
/// u32::MAX (`gpu_supports` refuses longer runs) and `n`, a chain's grains, is far below it.
#[test]
fn loops_in_kernels_are_bounded_by_counts() {
    // `segments` and `end`: a dispatch's segments and a segment's last step
    // (`segment_count`, `segment_steps` in chain_common.wgsl), counts of its steps.
    const BOUNDS: [&str; 8] =
        ["G", "TWICE_P", "run.probes", "run.steps", "n", "params.steps", "segments", "end"];
    for (key, src) in &every_kernel_source() {
        let code: Vec<&str> = src.lines().map(|l| l.split("//").next().unwrap().trim()).collect();
        assert!(
            !code.iter().any(|l| l.starts_with("loop") || l.starts_with("while") || l.contains(" loop {")),
            "{key:?}: only `for` loops are allowed"
        );
        let mut counters = Vec::new();
        let mut loops = 0;
        for line in code.iter().filter(|l| l.starts_with("for (")) {
            let header = &line["for (".len()..line.rfind(')').unwrap()];
            let parts: Vec<&str> = header.split(';').map(str::trim).collect();
            let [init, cond, step] = parts[..] else { panic!("{key:?}: odd loop {line}") };
            let counter = init.strip_prefix("var ").and_then(|r| r.split(" = ").next()).unwrap();
            let bound = cond
                .strip_prefix(&format!("{counter} < "))
                .or_else(|| cond.strip_prefix(&format!("{counter} <= ")))
                .unwrap_or_else(|| panic!("{key:?}: {line}: the condition must compare the counter"));
            assert!(BOUNDS.contains(&bound), "{key:?}: {line}: unbounded by a known count");
            assert!(
                step == format!("{counter}++") || step == format!("{counter} += WG"),
                "{key:?}: {line}: the counter must step up by 1 or WG"
            );
            counters.push(counter.to_string());
            loops += 1;
        }
        assert!(loops >= 3, "{key:?}: the check found only {loops} loops");
        for line in &code {
            for c in &counters {
                for op in [" = ", " += ", " -= "] {
                    assert!(
                        !line.starts_with(&format!("{c}{op}")),
                        "{key:?}: `{line}` assigns the loop counter {c}"
                    );
                }
            }
        }
    }
}

/// The kernels are also compiled without naga's index clamps (`GpuContext::compile`), so an
/// index past the end of a private, function or workgroup array would be undefined
/// behaviour. Every such index must be in bounds by construction: a counter of a loop up to
/// the array's length (`i < G`), a constant, or clamped in the source itself. Buffer
/// accesses are not checked here: the driver's robust buffer access bounds those.
#[test]
fn array_indices_in_kernels_are_in_bounds_by_construction() {
    // Arrays of G values, and the edge arrays of the halo exchanges: [2][WG] through
    // workgroup memory, [2][NSG] by subgroups.
    const G_INDICES: [&str; 4] = ["i", "0", "G - 1u", "min(i + 1u, G - 1u)"];
    const PARITY_INDICES: [&str; 1] = ["p"];
    const THREAD_INDICES: [&str; 3] = ["thread", "max(thread, 1u) - 1u", "min(thread + 1u, WG - 1u)"];
    const SUBGROUP_INDICES: [&str; 3] =
        ["subgroup_index", "max(subgroup_index, 1u) - 1u", "min(subgroup_index + 1u, NSG - 1u)"];
    for (key, src) in &every_kernel_source() {
        let code: Vec<&str> = src.lines().map(|l| l.split("//").next().unwrap().trim()).collect();
        // Non-buffer arrays: module-scope private and workgroup ones, function locals, and
        // pointer parameters to function arrays (indexed as `(*name)[..]`).
        let mut arrays: Vec<(String, Vec<&[&str]>)> = Vec::new();
        for line in code.iter().filter(|l| !l.contains("var<storage") && !l.contains("var<uniform")) {
            for (at, _) in line.match_indices(": ") {
                let name_start =
                    line[..at].rfind(|c: char| !(c.is_ascii_alphanumeric() || c == '_')).map_or(0, |i| i + 1);
                let (name, ty) = (&line[name_start..at], &line[at + 2..]);
                if ty.starts_with("array<real, G>") {
                    arrays.push((name.to_string(), vec![&G_INDICES]));
                } else if ty.starts_with("array<array<edge, WG>, 2>") {
                    arrays.push((name.to_string(), vec![&PARITY_INDICES, &THREAD_INDICES]));
                } else if ty.starts_with("array<array<edge, NSG>, 2>") {
                    arrays.push((name.to_string(), vec![&PARITY_INDICES, &SUBGROUP_INDICES]));
                } else if ty.starts_with("ptr<function, array<real, G>>") {
                    arrays.push((format!("(*{name})"), vec![&G_INDICES]));
                } else {
                    assert!(
                        !ty.starts_with("array<") && !ty.starts_with("ptr<function, array<"),
                        "{key}: `{line}`: an array the check does not know"
                    );
                }
            }
        }
        assert!(arrays.len() >= 3, "{key}: the check found only {} arrays", arrays.len());
        // The indices it allows are in bounds because `i` counts only up to G, `p` is a
        // parity, `thread` is below WG (the local invocation index, or a subgroup below
        // NSG times SG plus a lane below SG) and `subgroup_index` is clamped below NSG.
        for line in &code {
            if let Some(counter) = line.strip_prefix("for (var ") {
                let name = counter.split(" = ").next().unwrap();
                assert!(
                    name != "i" || counter.contains("i < G; i++"),
                    "{key}: `{line}`: the counter i must run up to G"
                );
            }
            assert!(!line.starts_with("i = ") && !line.contains("let i ") && !line.contains("var i:"));
            for (name, value) in
                [("p", "exchanges & 1u"), ("thread", "t"), ("subgroup_index", "min(inv.subgroup, NSG - 1u)")]
            {
                if let Some(rest) = line.strip_prefix(&format!("let {name} = ")) {
                    assert_eq!(rest, format!("{value};"), "{key}: `{line}`");
                }
                if let Some(rest) = line.strip_prefix(&format!("{name} = ")) {
                    assert_eq!(rest, format!("{value};"), "{key}: `{line}`");
                }
            }
        }
        // thread_index's body: the local invocation id, or a subgroup's lane (the lane
        // below SG by the subgroup builtins, the subgroup clamped above).
        let body: Vec<&str> = code
            .iter()
            .skip_while(|l| !l.starts_with("fn thread_index("))
            .skip(1)
            .take_while(|l| **l != "}")
            .copied()
            .collect();
        let by_subgroup = [
            "subgroup_index = min(inv.subgroup, NSG - 1u);",
            "lane_index = inv.lane;",
            "return subgroup_index * SG + lane_index;",
        ];
        let uses_thread = code.iter().any(|l| l.contains("thread"));
        assert!(
            !uses_thread
                || (body == ["return inv.lid.x;"] || body == by_subgroup)
                    && code
                        .iter()
                        .filter(|l| l.contains("load_chain"))
                        .all(|l| l.starts_with("fn ") || l.contains("(inv.wid.x, thread_index(inv))")),
            "{key}: `thread` must be the local invocation id, or a subgroup's lane: {body:?}"
        );
        assert!(
            !code.iter().any(|l| l.starts_with("lane_index = ")) || body == by_subgroup,
            "{key}: lane_index is set only by thread_index"
        );
        let mut checked = 0;
        for line in &code {
            for (name, dims) in &arrays {
                let mut rest = *line;
                while let Some(at) = rest.find(&format!("{name}[")) {
                    let before = rest[..at].chars().last();
                    rest = &rest[at + name.len()..];
                    if before.is_some_and(|c| c.is_ascii_alphanumeric() || c == '_' || c == '.') {
                        continue;
                    }
                    for allowed in dims {
                        let close = matching_bracket(rest).unwrap_or_else(|| panic!("{key}: `{line}`"));
                        let index = &rest[1..close];
                        assert!(
                            allowed.contains(&index),
                            "{key}: `{line}`: index `{index}` into {name} is not in bounds by construction"
                        );
                        rest = &rest[close + 1..];
                        checked += 1;
                    }
                }
            }
        }
        assert!(checked >= 5, "{key}: the check found only {checked} indices");
    }
}

/// Offset of the `]` closing the `[` that `s` starts with.
fn matching_bracket(s: &str) -> Option<usize> {
    let mut depth = 0;
    for (at, c) in s.char_indices() {
        match c {
            '[' => depth += 1,
            ']' => {
                depth -= 1;
                if depth == 0 {
                    return Some(at);
                }
            }
            _ => {}
        }
    }
    None
}

/// The kernel variants whose layout contract with the host is checked.
fn contract_keys() -> Vec<KernelKey> {
    let mut keys = Vec::new();
    for method in [Method::Verlet, Method::Rk4] {
        for precision in [Precision::F32, Precision::F64] {
            for (workgroup_size, grains_per_thread, resident, subgroup_halo) in [
                (128, 8, true, None),
                (8, 32, true, Some(8)),
                (128, 8, true, Some(32)),
                (256, 1, false, None),
            ] {
                keys.push(KernelKey {
                    method,
                    precision,
                    grains_per_thread,
                    workgroup_size,
                    twice_p: 3,
                    resident,
                    subgroup_halo,
                    damping: None,
                    drive: None,
                    dissipated_work: false,
                    small_strain: true,
                });
                // The general path with a driven top wall (every row and binding in use),
                // and without a drive.
                let conservative = *keys.last().expect("just pushed");
                for drive in [Some((gchain::model::End::Top, gchain::model::DriveKind::Displacement)), None] {
                    keys.push(KernelKey {
                        damping: Some(gchain::model::DampingLaw::Hertz),
                        drive,
                        dissipated_work: true,
                        small_strain: false,
                        ..conservative
                    });
                }
            }
        }
    }
    keys
}

#[test]
fn host_dispatch_params_match_the_kernels_struct_dispatch_as_naga_reflects_it() {
    use gchain::gpu::engine::{DispatchParams, DISPATCH_LAYOUT};
    for key in contract_keys() {
        let module = shaders::validate(&shaders::source(&key)).unwrap();
        let (_, ty) = module
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some("Dispatch"))
            .unwrap_or_else(|| panic!("{key:?}: no struct Dispatch"));
        let naga::TypeInner::Struct { members, span } = &ty.inner else { panic!("Dispatch is not a struct") };
        let kernel: Vec<(String, usize)> =
            members.iter().map(|m| (m.name.clone().unwrap_or_default(), m.offset as usize)).collect();
        let host: Vec<(String, usize)> = DISPATCH_LAYOUT.iter().map(|(n, o)| (n.to_string(), *o)).collect();
        assert_eq!(kernel, host, "{key:?}: struct Dispatch and DispatchParams differ");
        assert_eq!(*span as usize, std::mem::size_of::<DispatchParams>(), "{key:?}: sizes differ");
    }
}

#[test]
fn host_bindings_match_the_kernels_bindings_as_naga_reflects_them() {
    use gchain::gpu::engine::{bindings_for, BINDINGS};
    for key in contract_keys() {
        let (module, info) = shaders::reflect(&shaders::source(&key)).unwrap();
        // Every binding of the host's table is declared by the kernel, with its number and access.
        for b in BINDINGS {
            let (_, var) = module
                .global_variables
                .iter()
                .find(|(_, v)| v.name.as_deref() == Some(b.name))
                .unwrap_or_else(|| panic!("{key:?}: the kernel declares no `{}`", b.name));
            let rb = var.binding.as_ref().unwrap_or_else(|| panic!("`{}` has no binding", b.name));
            assert_eq!((rb.group, rb.binding), (0, b.number), "{key:?}: `{}`", b.name);
            let written = match var.space {
                naga::AddressSpace::Uniform => false,
                naga::AddressSpace::Storage { access } => access.contains(naga::StorageAccess::STORE),
                other => panic!("{key:?}: `{}` is in {other:?}", b.name),
            };
            assert_eq!(written, b.written, "{key:?}: `{}` read_write", b.name);
        }
        // The entry point uses exactly the bindings the host binds for this kernel.
        let index = module.entry_points.iter().position(|e| e.name == key.entry_point()).unwrap();
        let uses = info.get_entry_point(index);
        let mut used: Vec<u32> = module
            .global_variables
            .iter()
            .filter(|(h, v)| v.binding.is_some() && !uses[*h].is_empty())
            .map(|(_, v)| v.binding.as_ref().unwrap().binding)
            .collect();
        used.sort();
        let bound: Vec<u32> = bindings_for(&key).map(|b| b.number).collect();
        assert_eq!(used, bound, "{key:?}: bindings used by the kernel vs bound by the host");
    }
}
