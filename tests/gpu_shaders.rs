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
            for (workgroup_size, grains_per_thread, resident) in
                [(32, 1, true), (128, 8, true), (1024, 5, true), (256, 20, true), (256, 1, false)]
            {
                for twice_p in [2, 3, 4, 5] {
                    let key =
                        KernelKey { method, precision, grains_per_thread, workgroup_size, twice_p, resident };
                    let src = shaders::source(&key);
                    let module = shaders::validate(&src).unwrap_or_else(|e| panic!("{key:?}: {e}"));
                    assert!(
                        module.entry_points.iter().any(|e| e.name == key.entry_point()),
                        "{key:?} lacks its entry point"
                    );
                    count += 1;
                }
            }
        }
    }
    assert_eq!(count, 80);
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
    };
    assert!(key.workgroup_bytes() <= 32 * 1024, "{} bytes", key.workgroup_bytes());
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
