//! Scattering experiments: the paper's measurements come out of `gchain scatter`.

mod common;

use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use gchain::backend::Backend;
use gchain::experiment::arrival::Arrivals;
use gchain::experiment::peaks::leading_peak;
use gchain::experiment::scatter::Separation;
use gchain::experiment::sweep::{ScatterTable, Sweep};
use gchain::model::general::Listed;
use gchain::model::{ChainSpec, Impurities, Profile};
use gchain::progress::{UnderWay, Watch};

#[test]
fn ratios_are_independent_of_impulse_in_the_linear_regime() {
    let sweep = |v: f64| {
        Sweep { impurity_depth: vec![300, 600], impulse: vec![v], ..Sweep::default() }
            .run(&Backend::Cpu, None)
            .unwrap()
    };
    let (a, b, c) = (sweep(0.1), sweep(0.01), sweep(0.001));
    let worst = |x: &ScatterTable, y: &ScatterTable| {
        let mut worst: f64 = 0.0;
        for (p, q) in x.rows.iter().zip(&y.rows) {
            for (u, w) in [(p.r11, q.r11), (p.r22, q.r22), (p.r21, q.r21)] {
                worst = worst.max((u.unwrap() / w.unwrap() - 1.0).abs());
            }
        }
        worst
    };
    let (coarse, fine) = (worst(&a, &b), worst(&b, &c));
    println!("largest relative ratio change: v_i 0.1 vs 0.01: {coarse:.4}, 0.01 vs 0.001: {fine:.5}");
    // Nonlinear corrections are O(u/delta) = O(v_i), largest at the top where delta is
    // smallest (the top contact opens at v_i = 0.1): a few per cent at 0.1, ten times less
    // at 0.01. The ratios converge to impulse-independent values as v_i -> 0.
    assert!(coarse < 0.05, "v_i = 0.1 vs 0.01: {coarse}");
    assert!(fine < 0.006, "v_i = 0.01 vs 0.001: {fine}");
    assert!(fine < 0.2 * coarse, "no convergence: {coarse} then {fine}");
}

#[test]
fn paper_fig4_timing_incident_near_2_reflected_within_9_and_10() {
    let out = Sweep {
        impurity_depth: vec![300],
        probe_distance: vec![200],
        impulse: vec![15.0],
        ..Sweep::default()
    }
    .run(&Backend::Cpu, None)
    .unwrap();
    let r = &out.rows[0];
    println!("{r:?}");
    assert_eq!(r.probe, 100);
    let inc = r.inc1_t.unwrap();
    assert!((1.8..2.2).contains(&inc), "incident peak at t = {inc}");
    for t in [r.ref1_t.unwrap(), r.ref2_t.unwrap()] {
        assert!((9.0..10.0).contains(&t), "reflected peak at t = {t}");
    }
    assert!(r.flags.contains("no-inc2"), "a quasisolitary pulse has no evident second peak: {}", r.flags);
}

#[test]
fn raw_method_flags_overlapping_windows_that_the_twin_method_resolves() {
    // The paper's Fig. 7: d = 100 and deep impurities, the incident tail still rings when
    // the reflection arrives.
    let base = Sweep {
        impurity_depth: vec![400, 1100],
        probe_distance: vec![100],
        impulse: vec![0.1],
        ..Sweep::default()
    };
    let raw = Sweep { separation: Separation::Raw, ..base.clone() }.run(&Backend::Cpu, None).unwrap();
    let twin = base.run(&Backend::Cpu, None).unwrap();
    assert_eq!(raw.rows[0].flags, "", "shallow impurities separate cleanly");
    assert!(raw.rows[1].flags.contains("overlap"), "raw at d_imp 1100: {:?}", raw.rows[1]);
    assert_eq!(twin.rows[1].flags, "", "twin at d_imp 1100: {:?}", twin.rows[1]);
    // Where the raw windows are clean both methods agree.
    let (a, b) = (raw.rows[0].r22.unwrap(), twin.rows[0].r22.unwrap());
    assert!((a / b - 1.0).abs() < 0.02, "raw {a} vs twin {b}");
    // The twin measurement at d_imp = 1100 continues the trend from shallower depths.
    let deep = twin.rows[1].r22.unwrap();
    assert!(deep < b && deep > 0.5 * b, "twin r22 at 1100 = {deep}, at 400 = {b}");
}

#[test]
fn arrival_estimates_match_simulated_leading_peaks() {
    // Under gravity, under a precompression that dominates the weight of 500 grains above,
    // on a horizontal chain held by its precompression alone, and along chains whose
    // radii shrink (to 37% at grain 1000; by the flag and from a file) or alternate.
    let chain =
        ChainSpec { grains: 1500, impulse: 1e-3, impurities: Impurities::NONE, ..ChainSpec::default() };
    let precompressed = ChainSpec { precompression: 500.0, ..chain.clone() };
    let horizontal = ChainSpec { gravity: 0.0, precompression: 500.0, ..chain.clone() };
    let tapered = ChainSpec { profile: Profile { taper: 1e-3, ..Profile::default() }, ..chain.clone() };
    let decorated = ChainSpec { profile: Profile { decoration: 0.7, ..Profile::default() }, ..chain.clone() };
    // The taper's radii as a profile file gives them, with masses of their own (R^3 again).
    let radius = gchain::model::general::radii(&tapered.profile, 1500, chain.diameter);
    let mass = radius.iter().map(|r| (r / radius[0]).powi(3)).collect();
    let listed = Listed { source: "tapered.csv".into(), radius, mass };
    let listed =
        ChainSpec { profile: Profile { listed: Some(listed), ..Profile::default() }, ..chain.clone() };
    let probes = vec![100, 400, 1000];
    for (name, spec) in [
        ("gravity", chain),
        ("F0", precompressed),
        ("F0, g = 0", horizontal),
        ("taper", tapered),
        ("decorated", decorated),
        ("profile file", listed),
    ] {
        let mut plan = common::plan(gchain::integrate::Method::Verlet, 1e-3, 20.0, probes.clone(), 0.005);
        plan.observation.snapshot_times.clear();
        let r = common::run(&spec, &plan);
        let arrivals = Arrivals::new(&spec, 1500);
        for (i, &p) in probes.iter().enumerate() {
            let v = &r.probe_v[i];
            let peak = leading_peak(&r.times, v, 0.1 * v.iter().fold(0.0f64, |m, x| m.max(x.abs()))).unwrap();
            let est = arrivals.incident(p);
            println!("{name}, grain {p}: leading peak at {:.3}, estimate {est:.3}", peak.time);
            assert!((peak.time / est - 1.0).abs() < 0.03, "{name}, grain {p}: {} vs {est}", peak.time);
        }
    }
}

fn png_size(path: &std::path::Path) -> (u32, u32) {
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{} is not a PNG", path.display());
    assert_eq!(&bytes[12..16], b"IHDR");
    let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    (be(&bytes[16..20]), be(&bytes[20..24]))
}

#[test]
fn scatter_fit_and_figures_end_to_end_on_a_tiny_sweep() {
    let (_guard, dir) = common::scratch("scatter");
    let gchain = env!("CARGO_BIN_EXE_gchain");
    let o = Command::new(gchain)
        .args(["scatter", "--impurity-depth", "300:500:100", "--impulse", "0.1", "--backend", "cpu", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "scatter.csv",
        "series/point-0.csv",
        "results.jsonl",
        "sweep.toml",
        "manifest.json",
        "run.json",
        "fit.csv",
        "ratios.png",
        "ratios.svg",
    ] {
        assert!(dir.join(f).metadata().map(|m| m.len() > 0).unwrap_or(false), "{f} missing or empty");
    }
    let header = std::fs::read_to_string(dir.join("scatter.csv")).unwrap();
    assert!(header.starts_with(
        "d_imp,d,v_i,m_imp,n_imp,exponent,grains,t_end,method,inc1,inc1_t,inc2,inc2_t,ref1,ref1_t,ref2,ref2_t,r11,r22,r21,flags"
    ));
    assert_eq!(header.lines().count(), 4);
    assert_eq!(png_size(&dir.join("ratios.png")), gchain::experiment::figures::PNG_SIZE);
    assert!(std::fs::read_to_string(dir.join("ratios.svg")).unwrap().contains("<svg"));
    let o = Command::new(gchain)
        .arg("fit")
        .arg(dir.join("scatter.csv"))
        .arg("--out")
        .arg(dir.join("refit.csv"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(table.lines().filter(|l| l.starts_with("r")).count() >= 3, "{table}");
    assert_eq!(std::fs::read_to_string(dir.join("refit.csv")).unwrap().lines().count(), 1 + 3);
    // Two depths left fit nothing: said on stderr, and fit.csv keeps its header.
    let o = Command::new(gchain)
        .arg("fit")
        .arg(dir.join("scatter.csv"))
        .args(["--min-depth", "400", "--out"])
        .arg(dir.join("none.csv"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr)
        .contains("no power law fitted: a fit takes 3 or more impurity depths"));
    let refit = std::fs::read_to_string(dir.join("refit.csv")).unwrap();
    assert_eq!(
        std::fs::read_to_string(dir.join("none.csv")).unwrap(),
        refit.lines().next().unwrap().to_string() + "\n"
    );
}

#[test]
fn a_pulse_that_has_not_reached_the_probe_by_t_end_is_flagged_not_measured() {
    // By t = 3 the pulse has passed grain 100 (depth 300, d = 200) but not grains 200 and
    // 300: their series end on the precursor, still rising, which is no incident peak.
    let (_guard, dir) = common::scratch("scatter-short");
    let o = Command::new(env!("CARGO_BIN_EXE_gchain"))
        .args(["scatter", "--impurity-depth", "300:500:100", "--impulse", "0.1", "--t-end", "3"])
        .args(["--backend", "cpu", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let table = gchain::experiment::files::read_scatter(&dir.join("scatter.csv")).unwrap();
    let flags: Vec<(usize, &str, bool)> =
        table.rows.iter().map(|r| (r.d_imp, r.flags.as_str(), r.inc1.is_some())).collect();
    assert_eq!(flags[0], (300, "no-ref1;no-ref2", true), "{flags:?}");
    for row in &flags[1..] {
        assert_eq!((row.1, row.2), ("no-inc1;no-inc2;no-ref1;no-ref2", false), "{flags:?}");
    }
}

#[test]
fn reproduce_quick_writes_every_figure_and_the_report() {
    let (_guard, dir) = common::scratch("reproduce");
    let o = Command::new(env!("CARGO_BIN_EXE_gchain"))
        .args(["reproduce", "--quick", "--backend", "cpu", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for stem in [
        "fig1_snapshots",
        "fig2_ratios",
        "fig3_beta",
        "fig4_strong_impulse",
        "fig5_beta_prime",
        "fig6_raw_large_depth",
        "fig7_overlap",
    ] {
        let (w, h) = png_size(&dir.join(format!("{stem}.png")));
        assert_eq!(w, gchain::experiment::figures::PNG_SIZE.0, "{stem}");
        assert!(h >= gchain::experiment::figures::PNG_SIZE.1, "{stem}");
        assert!(dir.join(format!("{stem}.svg")).exists(), "{stem}.svg");
    }
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    for needle in ["## Exponents (Figs. 3 and 5)", "## Fig. 4", "![Fig. 7](fig7_overlap.png)"] {
        assert!(report.contains(needle), "report lacks {needle}");
    }
}

#[test]
fn scatter_runs_horizontal_chains_of_other_grains_and_refuses_an_unloaded_one() {
    let gchain = env!("CARGO_BIN_EXE_gchain");
    let scatter = |dir: &std::path::Path, extra: &[&str]| {
        Command::new(gchain)
            .args(["scatter", "--impurity-depth", "300", "--impulse", "0.01", "--backend", "cpu"])
            .args(extra)
            .arg("--out")
            .arg(dir)
            .output()
            .unwrap()
    };
    // A horizontal chain under F0 = 100, of heavier grains and stiffer contacts: the sweep
    // keeps the flags, and the reflection arrives when its own sound speed says (its
    // c = sqrt(p eta delta^(1/2) / m) = 33.9 grains per time unit, against 47-56 for the
    // paper's column at depths 100-300), not when the paper's column would return it.
    let (_guard, dir) = common::scratch("scatter-horizontal");
    let o =
        scatter(&dir, &["--gravity", "0", "--precompression", "100", "--eta", "6000", "--grain-mass", "2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let resolved = std::fs::read_to_string(dir.join("sweep.toml")).unwrap();
    for line in ["eta = 6000.0", "gravity = 0.0", "grain_mass = 2.0", "precompression = 100.0"] {
        assert!(resolved.lines().any(|l| l == line), "{line} not in\n{resolved}");
    }
    let table = gchain::experiment::files::read_scatter(&dir.join("scatter.csv")).unwrap();
    let row = &table.rows[0];
    let (measured, estimate) = (row.ref1_t.unwrap(), row.t_ref_estimate);
    assert!((measured / estimate - 1.0).abs() < 0.02, "reflection at {measured}, estimated {estimate}");
    assert!(estimate > 13.0, "{estimate}: the paper's column reflects near 10");

    // Unloaded, it has no linear waves to time the windows by: refused, nothing written.
    let (_guard, dir) = common::scratch("scatter-unloaded");
    let out = dir.join("out");
    let o = scatter(&out, &["--gravity", "0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("invalid precompression"));
    assert!(!out.exists());
}

#[test]
fn a_durable_sweeps_group_reports_its_share_done_while_it_runs_each_point_with_its_twin() {
    let dir = tempfile::tempdir().unwrap();
    let reports = common::Reports::default();
    let durable = common::durable(dir.path(), &reports);
    // One point, its chain and twin one group: about 0.35 s on dev-zen5's 2 cores, many
    // of the test receiver's 10 ms periods.
    let sweep = Sweep { impurity_depth: vec![10_000], impulse: vec![1.0], ..Sweep::default() };
    let finished = gchain::experiment::production::run(&sweep, &durable, &Backend::Cpu).unwrap();
    assert_eq!(finished.items.len(), 1);
    let parts = reports.parts.into_inner().unwrap();
    println!("{parts:?}");
    assert!(parts.len() >= 2, "a group of seconds reports while it runs: {parts:?}");
    assert!(parts.iter().all(|&(items, share)| items == 1 && share > 0.0 && share <= 1.0), "{parts:?}");
    assert!(parts.windows(2).all(|w| w[0].1 <= w[1].1), "{parts:?}");
    // Counted as one chain a point, the twin's progress would fill the share by half the
    // point's steps, and most reports would be at the cap.
    let full = parts.iter().filter(|p| p.1 >= 0.95).count();
    assert!(4 * full < parts.len(), "the share is of both chains of the point: {parts:?}");
}

#[test]
fn a_sweep_in_memory_ends_soon_once_its_stop_flag_is_set() {
    // Uninterrupted, this point takes about 6 s on 2 cores. The flag goes up once its
    // chains are stepping (their progress counted), so that what is timed is the flag to
    // the end: set at a fixed time, it could land in the sweep's setup, which the tests
    // running beside this one stretched past a second (1.02 s measured on dev-epyc).
    let sweep = Sweep { impurity_depth: vec![20_000], impulse: vec![1.0], ..Sweep::default() };
    let setups = sweep.setups().unwrap();
    let (stop, done, under_way) = (AtomicBool::new(false), AtomicBool::new(false), UnderWay::default());
    let (result, stopped_for) = std::thread::scope(|s| {
        let flagged = s.spawn(|| {
            while under_way.share(1) == 0.0 && !done.load(Ordering::SeqCst) {
                std::thread::sleep(Duration::from_millis(1));
            }
            stop.store(true, Ordering::SeqCst);
            Instant::now()
        });
        let watch = Watch { stop: Some(&stop), under_way: Some(&under_way) };
        let result = sweep.run_group(&Backend::Cpu, &setups, &[0], watch);
        let ended = Instant::now();
        done.store(true, Ordering::SeqCst);
        (result, ended.duration_since(flagged.join().unwrap()).as_secs_f64())
    });
    assert!(matches!(result, Err(gchain::Error::Interrupted)), "{:?}", result.map(|m| m.len()));
    println!("{stopped_for:.3} s from the flag to the end of the sweep");
    assert!(stopped_for < 1.0, "{stopped_for:.2} s from the flag to the end of the sweep");
    // The whole sweep takes the same flag: already up, it ends the sweep at its first event.
    assert!(matches!(sweep.run(&Backend::Cpu, Some(&stop)), Err(gchain::Error::Interrupted)));
}

#[test]
fn sweeps_refuse_points_without_a_pulse_or_room_for_the_probe_naming_the_parameter() {
    let refused = |sweep: Sweep| sweep.setups().err().map(|e| e.to_string()).unwrap_or_default();
    // Grain 1 at rest or kicked up sends no pulse down the column (PHYSICS.md: grain 1
    // gets v_i into the chain).
    for v in [0.0, -1.0, f64::NAN] {
        let e = refused(Sweep { impulse: vec![1.0, v], ..Sweep::default() });
        assert!(e.contains("invalid impulse") && e.contains("v_i > 0"), "v_i = {v}: {e}");
    }
    // A block of 5 around grain 2 would start at grain 0, with no grain above it.
    let e = refused(Sweep { impurity_depth: vec![2], probe_distance: vec![1], ..Sweep::default() });
    assert!(e.contains("invalid impurity-depth") && e.contains("at least 4"), "{e}");
    // Around grain 300 the block starts at 298: the probe is grain 1 to 297.
    for d in [0, 2, 300] {
        let e = refused(Sweep { impurity_depth: vec![300], probe_distance: vec![d], ..Sweep::default() });
        assert!(e.contains("invalid probe-distance") && e.contains("choose 3 <= d <= 299"), "d = {d}: {e}");
    }
    for d in [3, 299] {
        let sweep = Sweep { impurity_depth: vec![300], probe_distance: vec![d], ..Sweep::default() };
        assert!(sweep.setups().is_ok(), "d = {d}: the advice's bounds are allowed");
    }
}

#[test]
fn fit_refuses_a_file_that_is_not_a_scatter_table_naming_its_columns_or_the_cell() {
    let (_guard, dir) = common::scratch("fit-bad");
    std::fs::create_dir_all(&dir).unwrap();
    let fit = |name: &str, text: &str| {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        let out = dir.join(format!("{name}.fit.csv"));
        let o = Command::new(env!("CARGO_BIN_EXE_gchain"))
            .arg("fit")
            .arg(&path)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{name}: {}", String::from_utf8_lossy(&o.stderr));
        assert!(!out.exists(), "{name}: nothing written");
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    // Another table (no rows): refused by its header, not fitted as an empty sweep.
    let e = fit("other.csv", "t,v\n");
    assert!(e.contains("invalid scatter") && e.contains("lacks the column(s) d_imp, d, v_i"), "{e}");
    assert!(e.contains("give a file that `gchain scatter` wrote"), "{e}");
    // A row with a cell that is no number: its line and column.
    let header = "d_imp,d,v_i,m_imp,n_imp,exponent,grains,t_end,method,inc1,inc1_t,inc2,inc2_t,ref1,ref1_t,\
                  ref2,ref2_t,r11,r22,r21,flags,probe,t_ref_estimate,t_split";
    let e = fit(
        "cell.csv",
        &format!("{header}\n300,200,fast,0.1,5,1.5,600,16.6,twin,,,,,,,,,,,,,100,10.1,8.9\n"),
    );
    assert!(e.contains("invalid scatter") && e.contains("line 2, column v_i"), "{e}");
}
