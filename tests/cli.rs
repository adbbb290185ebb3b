//! The `gchain` command line as a user meets it: defaults, output files, and a clear
//! message with exit code 2 for each kind of bad input.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use gchain::integrate::Method;
use gchain::model::Forces;
use gchain::real::Precision;

fn gchain(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gchain")).args(args).output().expect("gchain runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn assert_rejected(args: &[&str], needle: &str) {
    let (_guard, dir) = common::scratch("bad");
    let mut full = vec!["run", "--out", dir.to_str().unwrap()];
    if !args.contains(&"--t-end") {
        full.extend_from_slice(&["--t-end", "0.1"]);
    }
    full.extend_from_slice(args);
    let o = gchain(&full);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{args:?} should be rejected with exit 2, stderr: {err}");
    assert!(err.contains(needle), "{args:?}: expected {needle:?} in: {err}");
}

#[test]
fn bad_inputs_each_get_their_message() {
    assert_rejected(&["--grains", "1"], "invalid grains: a chain needs at least 2 grains");
    assert_rejected(&["--exponent", "0.5"], "invalid exponent: the contact exponent p must be >= 1");
    assert_rejected(&["--eta", "-3"], "invalid eta: must be a finite number > 0");
    assert_rejected(&["--eta", "0"], "invalid eta");
    assert_rejected(&["--dt", "0"], "invalid dt: must be a finite number > 0");
    assert_rejected(&["--t-end", "-1"], "invalid t-end");
    assert_rejected(&["--grain-mass", "0"], "invalid grain-mass");
    assert_rejected(&["--impurity-mass", "-0.1"], "invalid impurity-mass");
    assert_rejected(
        &["--impurity-depth", "999"],
        "invalid impurity-depth: 5 impurities around depth 999 occupy grains 997..1001",
    );
    // A short chain meets the default block unasked: the message says it is the default.
    assert_rejected(
        &["--grains", "100"],
        "choose a depth between 3 and 98 (the default is 500), a longer chain, or --impurity-count 0",
    );
    assert_rejected(&["--probe", "1001"], "invalid probe: grain 1001 is outside the chain 1..1000");
    assert_rejected(&["--probe", "0"], "invalid probe: grain 0 is outside the chain");
    assert_rejected(&["--gravity", "-1"], "invalid gravity: must be >= 0");
    assert_rejected(
        &["--bottom", "free"],
        "invalid bottom: a chain with a free bottom under gravity has no static equilibrium",
    );
    assert_rejected(
        &["--dt", "0.01", "--sample-dt", "0.01"],
        "invalid dt: 0.01 exceeds the estimated stability limit",
    );
    assert_rejected(&["--sample-dt", "0.0015"], "invalid sample-dt: 0.0015 is not a whole multiple of dt");
    assert_rejected(&["--energy-dt", "-1"], "invalid energy-dt: must be a finite number > 0, got -1");
    assert_rejected(&["--energy-dt", "0"], "invalid energy-dt: must be a finite number > 0, got 0");
    assert_rejected(&["--snapshot-at", "5"], "invalid snapshot-at: time 5 is outside the run");
    assert_rejected(&["--method", "bs", "--rtol", "2"], "invalid rtol");
    // Below ten rounding units the step size would crawl at the time's resolution.
    assert_rejected(
        &["--method", "bs", "--rtol", "1e-20"],
        "invalid rtol: 1e-20 is below what f64 can resolve",
    );
    assert_rejected(&["--impulse", "nan"], "invalid impulse: must be finite");
    // Refused before any allocation, rather than exhausting memory.
    assert_rejected(
        &["--grains", "3000000000"],
        "invalid grains: 3000000000 grains would take at least 450 GB",
    );
    assert_rejected(&["--grains", "4"], "the block is longer than the chain: use --grains 5 or more");
    assert_rejected(
        &["--sample-dt", "1.5e-9"],
        "invalid sample-dt: 1.5e-9 is not a whole multiple of dt = 0.001",
    );
}

#[test]
fn default_run_writes_every_file_with_its_header() {
    let (_guard, dir) = common::scratch("default");
    let o = gchain(&["run", "--out", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let header = |f: &str| {
        std::fs::read_to_string(dir.join(f)).unwrap().lines().next().unwrap_or_default().to_string()
    };
    assert_eq!(header("probes.csv"), "chain,grain,t,v,psi");
    assert_eq!(header("snapshots.csv"), "chain,t,grain,v");
    assert_eq!(header("energy.csv"), "chain,t,energy,dissipated");
    let probes = std::fs::read_to_string(dir.join("probes.csv")).unwrap();
    assert_eq!(probes.lines().count(), 1 + 2001, "one row per sample of probe 300 up to t = 20");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("run.json")).unwrap()).unwrap();
    assert_eq!(json["complete"], true);
    assert_eq!(json["chains"][0]["grains"], 1000);
    assert_eq!(json["chains"][0]["impurities"]["depth"], 500);
    assert_eq!(json["results"][0]["stats"]["steps"], 20000);
    let err = stderr(&o);
    assert!(err.contains("wrote") && err.contains("probes.csv"), "{err}");
    let snapshots = std::fs::read_to_string(dir.join("snapshots.csv")).unwrap();
    assert_eq!(snapshots.lines().count(), 1 + 4 * 1000, "Fig. 1's four snapshots of 1000 grains");
}

#[test]
fn no_energy_records_no_series_and_the_same_probes_and_snapshots() {
    // `--no-energy` (or `energy = false` in a run file's [observe]) records no energy
    // series, and damped chains then step without summing their dissipated work: their
    // probes and snapshots must be those of the run that records it, byte for byte.
    let root = common::scratch_root();
    let run = |name: &str, extra: &[&str]| {
        let dir = root.path().join(name);
        let mut args = vec!["run", "--backend", "cpu", "--grains", "200", "--impurity-depth", "100"];
        args.extend_from_slice(&[
            "--probe",
            "50",
            "--t-end",
            "1",
            "--damping",
            "1e-3",
            "--drag",
            "1e-3",
            "-q",
        ]);
        args.extend_from_slice(&["--out", dir.to_str().unwrap()]);
        args.extend_from_slice(extra);
        let o = gchain(&args);
        assert!(o.status.success(), "{extra:?}: {}", stderr(&o));
        move |file: &str| std::fs::read_to_string(dir.join(file)).unwrap()
    };
    let with = run("with", &[]);
    let without = run("without", &["--no-energy"]);
    assert_eq!(without("energy.csv"), "chain,t,energy,dissipated\n", "the header only");
    assert!(with("energy.csv").lines().count() > 10);
    for file in ["probes.csv", "snapshots.csv"] {
        assert!(with(file) == without(file), "{file} differs without the energy");
    }
    let file = root.path().join("no_energy.toml");
    std::fs::write(&file, "[observe]\nenergy = false\n").unwrap();
    let from_file = run("file", &["--config", file.to_str().unwrap()]);
    assert_eq!(from_file("energy.csv"), without("energy.csv"));
    assert_rejected(&["--no-energy", "--energy-dt", "0.2"], "cannot be used with");
    std::fs::write(&file, "[observe]\nenergy = false\nenergy_dt = 0.2\n").unwrap();
    assert_rejected(&["--config", file.to_str().unwrap()], "invalid energy: ");
}

#[test]
fn blow_up_stops_the_run_names_chain_time_and_grain_and_keeps_what_was_written() {
    let (_guard, dir) = common::scratch("nan");
    let o = gchain(&[
        "run",
        "--out",
        dir.to_str().unwrap(),
        "--dt",
        "0.05",
        "--sample-dt",
        "0.05",
        "--impulse",
        "5",
        "--allow-unstable",
        "--snapshot-at",
        "0",
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("integration blew up in chain 0 at t = "), "{err}");
    assert!(err.contains("(grain "), "{err}");
    assert!(err.contains("reduce --dt or check the parameters"), "the cure of a blow-up: {err}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("run.json")).unwrap()).unwrap();
    assert_eq!(json["complete"], false);
    assert!(json["results"][0]["failure"]["time"].as_f64().unwrap() > 0.0);
    let probes = std::fs::read_to_string(dir.join("probes.csv")).unwrap();
    assert!(probes.lines().count() > 1, "samples before the blow-up are kept");
    assert!(Path::new(&dir.join("snapshots.csv")).exists());
}

#[test]
fn bulirsch_stoer_tolerance_it_cannot_meet_names_rtol_and_atol_not_the_step() {
    let (_guard, dir) = common::scratch("underflow");
    let flags = "--backend cpu --method bs --rtol 1e-14 --atol 1e-300 --grains 50 --impurity-count 0 \
                 --probe 1,20 --t-end 1";
    let mut args = vec!["run", "--out", dir.to_str().unwrap()];
    args.extend(flags.split_whitespace());
    let o = gchain(&args);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("step size underflow") && err.contains("loosen --rtol or --atol"), "{err}");
    assert!(!err.contains("--dt") && !err.contains("(grain "), "advice that does not apply: {err}");
    // -q silences the summaries, not the reason for exit status 1 (a batch job's log).
    let (_quiet_guard, quiet_dir) = common::scratch("underflow-quiet");
    let mut args = vec!["-q", "run", "--out", quiet_dir.to_str().unwrap()];
    args.extend(flags.split_whitespace());
    let o = gchain(&args);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("gchain: error: integration blew up in chain 0") && err.contains("step size underflow"),
        "{err}"
    );
}

/// A mistyped end time once made a run that grew its record until the system ended it,
/// minutes in, with only the header printed; now it is refused before anything is written.
#[test]
fn a_run_whose_record_exceeds_the_machine_is_refused_before_anything_is_written() {
    let (_guard, dir) = common::scratch("too-long");
    let out = dir.join("never");
    let o = gchain(&["run", "--backend", "cpu", "--t-end", "1e12", "--out", out.to_str().unwrap()]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("invalid sample-dt: the run would hold") && err.contains("1e14 samples"), "{err}");
    assert!(err.contains("raise --sample-dt") && err.contains("--t-end"), "{err}");
    assert!(!out.exists(), "nothing written");
}

#[test]
fn unwritable_output_folder_is_refused_before_work_starts() {
    let o = gchain(&["run", "--out", "/proc/gchain-cannot-write-here", "--t-end", "0.1"]);
    assert_ne!(o.status.code(), Some(0));
    assert!(stderr(&o).contains("/proc/gchain-cannot-write-here"), "{}", stderr(&o));
}

#[test]
fn an_output_path_that_is_a_file_is_refused_naming_out() {
    let root = common::scratch_root();
    let file = root.path().join("results");
    std::fs::write(&file, "not a folder").unwrap();
    for command in ["run", "scatter"] {
        let mut args = vec![command, "--out", file.to_str().unwrap(), "--t-end", "0.1", "--backend", "cpu"];
        if command == "scatter" {
            args.extend(["--impurity-depth", "300"]);
        }
        let o = gchain(&args);
        assert_eq!(o.status.code(), Some(2), "{command}: {}", stderr(&o));
        assert!(
            stderr(&o).contains("invalid out:") && stderr(&o).contains("is a file, not a folder"),
            "{}",
            stderr(&o)
        );
    }
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "not a folder", "the file is left as it was");
}

fn run_json(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("run.json")).unwrap()).unwrap()
}

fn has_adapter() -> bool {
    let o = gchain(&["info"]);
    let listed = String::from_utf8_lossy(&o.stdout).contains("adapter 0:");
    if !listed {
        assert!(
            std::env::var_os("GCHAIN_REQUIRE_GPU").is_none(),
            "GCHAIN_REQUIRE_GPU is set but `gchain info` lists no adapter"
        );
        eprintln!("SKIPPED: no wgpu adapter");
    }
    listed
}

#[test]
fn list_valued_parameters_run_their_cartesian_product() {
    let (_guard, dir) = common::scratch("ensemble");
    let o = gchain(&[
        "run",
        "--out",
        dir.to_str().unwrap(),
        "--backend",
        "cpu",
        "--impulse",
        "0.1,1",
        "--impurity-depth",
        "300,500,700",
        "--t-end",
        "0.5",
        "--probe",
        "100,250",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let chains = std::fs::read_to_string(dir.join("chains.csv")).unwrap();
    assert_eq!(chains.lines().count(), 1 + 6);
    assert!(chains.lines().nth(6).unwrap().starts_with("5,1000,1.5,5657,1,1,5,0.1,700,wall,1,1"), "{chains}");
    let probes = std::fs::read_to_string(dir.join("probes.csv")).unwrap();
    assert_eq!(probes.lines().count(), 1 + 6 * 2 * 51, "6 chains x 2 probes x 51 samples");
}

#[test]
fn info_names_the_forces_auto_takes_on_this_processor() {
    let o = gchain(&["info"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let taken = |p| gchain::simulate::cpu::forces_taken(Method::Verlet, p, Forces::Auto).name();
    let line = format!(
        "--forces auto takes the {} forces in f64, the {} in f32",
        taken(Precision::F64),
        taken(Precision::F32)
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains(&line), "no {line:?} in {stdout}");
    // And each adapter's: the GPU kernels' choice (gpu::context::skips_untaken_branches).
    let kernels: Vec<&str> = stdout.lines().filter(|l| l.starts_with("  --forces auto takes the")).collect();
    let adapters = gchain::gpu::context::adapter_summaries();
    assert_eq!(kernels.len(), adapters.len(), "{stdout}");
    for (line, a) in kernels.iter().zip(&adapters) {
        let taken = if a.small_strain_kernels { "small-strain" } else { "exact" };
        assert!(line.contains(&format!("takes the {taken} kernels")), "{line}");
    }
}

#[test]
fn auto_backend_without_a_hardware_gpu_says_so_and_uses_the_cpu() {
    let o = gchain(&["info"]);
    if String::from_utf8_lossy(&o.stdout).contains("hardware GPU: yes") {
        eprintln!("SKIPPED: this machine has a hardware GPU, auto picks it");
        return;
    }
    let (_guard, dir) = common::scratch("auto");
    let o = gchain(&["run", "--out", dir.to_str().unwrap(), "--t-end", "0.2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("no hardware GPU adapter; using the native CPU integrators"),
        "{}",
        stderr(&o)
    );
    assert_eq!(run_json(&dir)["backend"]["backend"], "cpu");
    // And which contact forces "auto" took on this processor.
    let taken = gchain::simulate::cpu::forces_taken(Method::Verlet, Precision::F64, Forces::Auto);
    assert_eq!(run_json(&dir)["backend"]["forces"], taken.name());
}

#[test]
fn gpu_backend_runs_on_any_adapter_and_records_it() {
    if !has_adapter() {
        return;
    }
    let (_guard, dir) = common::scratch("gpu");
    let o = gchain(&[
        "run",
        "--out",
        dir.to_str().unwrap(),
        "--backend",
        "gpu",
        "--t-end",
        "0.5",
        "--impulse",
        "1,2",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let json = run_json(&dir);
    assert_eq!(json["backend"]["backend"], "gpu");
    let device = json["backend"]["device"].as_str().unwrap().to_string();
    assert!(stderr(&o).contains(&device), "the adapter is printed to stderr: {}", stderr(&o));
}

#[test]
fn gpu_backend_refuses_what_the_kernels_cannot_do() {
    if !has_adapter() {
        return;
    }
    assert_rejected(
        &["--backend", "gpu", "--method", "bs"],
        "invalid method: Bulirsch-Stoer is adaptive and runs on the CPU only",
    );
    assert_rejected(
        &["--backend", "gpu", "--exponent", "1.7"],
        "invalid exponent: the GPU kernels need p = k/2",
    );
    assert_rejected(
        &[
            "--backend",
            "gpu",
            "--t-end",
            "5e6",
            "--sample-dt",
            "1e5",
            "--energy-dt",
            "1e5",
            "--snapshot-at",
            "0",
        ],
        "invalid t-end: t-end / dt = 5000000000 steps, and the GPU kernels number steps in 32 bits",
    );
}

#[test]
fn verify_compares_with_bulirsch_stoer_and_passes_on_correct_results() {
    if !has_adapter() {
        return;
    }
    let (_guard, dir) = common::scratch("verify");
    let o = gchain(&[
        "verify",
        "--chains",
        "2",
        "--out",
        dir.to_str().unwrap(),
        "--backend",
        "gpu",
        "--precision",
        "f32",
        "--t-end",
        "8",
        "--probe",
        "100,300",
        "--impulse",
        "0.1,3",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = std::fs::read_to_string(dir.join("verify.csv")).unwrap();
    assert_eq!(table.lines().count(), 3, "{table}");
    assert!(table.lines().skip(1).all(|l| l.ends_with(",true")), "{table}");
}

#[test]
fn bench_reports_each_measurement_with_its_dispatches_and_overhead() {
    let Some(ctx) = common::gpu() else { return };
    let (_guard, dir) = common::scratch("bench");
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("bench.csv");
    let o = gchain(&[
        "bench",
        "--backend",
        "cpu,gpu",
        "--precision",
        "f32",
        "--method",
        "verlet,rk4",
        "--chains",
        "4",
        "--grains",
        "600",
        "--budget",
        "6e5",
        "--steps-per-dispatch",
        "100",
        "--grains-per-thread",
        "3,5",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (rows, col) = read_table(&out);
    assert_eq!(rows.len(), 6, "cpu, and gpu in two layouts, for verlet and rk4");
    let layouts: Vec<&str> = rows.iter().map(|r| &r[col("layout")]).collect();
    // 600 grains at about 3 and 5 per thread: 256 and 128 threads (powers of two).
    let (a, b) = (common::resident_layout(&ctx, 256, 3), common::resident_layout(&ctx, 128, 5));
    assert_eq!(layouts, ["", "", &a, &b, &a, &b]);
    for row in &rows {
        assert_eq!(&row[col("steps")], "250", "6e5 grain-steps over 4 x 600 grains");
        let rate: f64 = row[col("grain_steps_per_s")].parse().unwrap();
        assert!(rate.is_finite() && rate > 0.0);
        let (dispatches, overhead) = (&row[col("dispatches")], &row[col("overhead")]);
        if &row[col("backend")] == "gpu" {
            assert_eq!(dispatches, "3", "250 steps in dispatches of at most 100");
            if !row[col("device_s")].is_empty() {
                let overhead: f64 = overhead.parse().unwrap();
                assert!((0.0..1.0).contains(&overhead), "overhead {overhead}");
            }
        } else {
            assert_eq!((dispatches, overhead), ("0", ""), "the CPU has no dispatches");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bench_general_measures_the_general_chain_on_each_backend() {
    let (_guard, dir) = common::scratch("bench-general");
    let out = dir.join("bench.csv");
    let backends = if common::gpu().is_some() { "cpu,gpu" } else { "cpu" };
    let args = ["bench", "--general", "--backend", backends, "--precision", "f32", "--method", "verlet,rk4"];
    let size = ["--chains", "2", "--grains", "300", "--budget", "6e4", "--out", out.to_str().unwrap()];
    let o = gchain(&[&args[..], &size[..]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let (rows, col) = read_table(&out);
    let expected: Vec<String> =
        backends.split(',').flat_map(|b| [format!("{b}-general"), format!("{b}-general")]).collect();
    assert_eq!(rows.iter().map(|r| r[col("backend")].to_string()).collect::<Vec<_>>(), expected);
    for row in &rows {
        let rate: f64 = row[col("grain_steps_per_s")].parse().unwrap();
        assert!(rate.is_finite() && rate > 0.0, "{row:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn quiet_leaves_stderr_empty_on_success_but_still_reports_errors() {
    let (_guard, dir) = common::scratch("quiet");
    std::fs::create_dir_all(&dir).unwrap();
    let (run_out, bench_out) = (dir.join("run"), dir.join("bench.csv"));
    let (run_out, bench_out) = (run_out.to_str().unwrap(), bench_out.to_str().unwrap());
    let run: &[&str] = &[
        "-q",
        "run",
        "--backend",
        "cpu",
        "--grains",
        "60",
        "--impurity-depth",
        "30",
        "--probe",
        "10",
        "--t-end",
        "0.5",
        "--verify",
        "1",
        "--out",
        run_out,
    ];
    let bench: &[&str] = &[
        "-q",
        "bench",
        "--backend",
        "cpu",
        "--precision",
        "f32",
        "--method",
        "verlet",
        "--chains",
        "1",
        "--grains",
        "100",
        "--budget",
        "1e5",
        "--out",
        bench_out,
    ];
    for args in [run, bench] {
        let o = gchain(args);
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
        assert_eq!(stderr(&o), "", "{args:?} under --quiet");
    }
    assert!(Path::new(run_out).join("verify.csv").exists() && Path::new(bench_out).exists());
    let o = gchain(&["-q", "run", "--grains", "1", "--out", run_out]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("invalid grains"), "{}", stderr(&o));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn compare_takes_the_precision_and_leaves_the_gpu_out_for_backend_cpu() {
    let (_guard, dir) = common::scratch("compare-cpu");
    let results = dir.join("results.csv");
    let o = gchain(&[
        "bench",
        "--compare",
        "--precision",
        "f64",
        "--backend",
        "cpu",
        "--budget",
        "1e6",
        "--results",
        results.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (rows, col) = read_table(&results);
    assert!(rows.iter().all(|r| &r[col("precision")] == "f64"), "only f64 rows");
    assert!(rows.iter().all(|r| !r[col("path")].starts_with("gpu")), "no GPU rows");
    assert!(rows.iter().any(|r| &r[col("path")] == "cpu-exact"), "the CPU rows are there");
    assert!(rows.iter().any(|r| &r[col("path")] == "cpu-general"), "the general chain's row is there");
    let table = String::from_utf8_lossy(&o.stdout);
    let general =
        table.lines().find(|l| l.starts_with("f64: verlet: the general chain")).expect("the general line");
    assert!(general.contains("x on one CPU thread") && !general.contains("kernels"), "{general}");
}

#[test]
fn an_output_folder_that_cannot_be_made_is_reported_with_its_cause_once() {
    let (_guard, dir) = common::scratch("unwritable");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("a-file");
    std::fs::write(&file, "not a folder").unwrap();
    let out = file.join("run");
    let args = ["run", "--grains", "20", "--probe", "10", "--impurity-depth", "10", "--t-end", "0.1"];
    let o = gchain(&[&args[..], &["--out", out.to_str().unwrap()]].concat());
    assert_eq!(o.status.code(), Some(2), "the user must choose another folder: {}", stderr(&o));
    let err = stderr(&o);
    let line = err.lines().find(|l| l.starts_with("gchain: error:")).expect("an error line");
    assert!(line.contains(file.to_str().unwrap()), "the path is named: {line}");
    assert_eq!(line.matches("os error").count(), 1, "the cause once: {line}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_named_gpu_that_does_not_open_fails_bench_and_compare_alike() {
    // No adapter's name contains this, so the GPU asked for cannot open on any machine: a
    // failure the user must act on (exit 2, as `run --backend gpu` gives: name another
    // adapter or backend), not a silent CPU-only table.
    let (_guard, dir) = common::scratch("bench-no-gpu");
    let (table, results) = (dir.join("table.csv"), dir.join("results.csv"));
    let common = ["bench", "--backend", "gpu", "--adapter", "no-such-adapter-gchain", "--budget", "1e6"];
    for extra in
        [vec!["--out", table.to_str().unwrap()], vec!["--compare", "--results", results.to_str().unwrap()]]
    {
        let o = gchain(&[&common[..], &extra[..]].concat());
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {}", stderr(&o));
        assert!(stderr(&o).contains("no-such-adapter-gchain"), "{extra:?}: {}", stderr(&o));
        assert!(stderr(&o).contains("or use --backend cpu"), "the fix: {extra:?}: {}", stderr(&o));
    }
    assert!(!table.exists() && !results.exists(), "nothing written");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn compare_measures_every_path_side_by_side_and_appends_them_with_provenance() {
    let Some(ctx) = common::gpu() else { return };
    let (_guard, dir) = common::scratch("compare");
    let results = dir.join("nested").join("results.csv");
    let o = gchain(&["bench", "--compare", "--budget", "1e6", "--results", results.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = String::from_utf8_lossy(&o.stdout);
    for line in [
        "f32: native Verlet on one thread, exact forces, reaches",
        "f32: native CPU runs keep the exact forms",
        "f32: the exact-force Verlet kernel at 4096 x 2000 reaches",
        "f64: native Verlet on one thread, exact forces, reaches",
        "f64: native Verlet on one thread, small-strain forces, reaches",
        "f64: native CPU runs on this processor take the",
    ] {
        assert!(table.contains(line), "no {line:?} in:\n{table}");
    }
    assert!(!table.contains("f32: native CPU runs on this processor take the"), "said once:\n{table}");
    // The general chain's price beside the uniform one's, on each path, per scheme.
    for precision in ["f32", "f64"].into_iter().filter(|&p| p == "f32" || ctx.supports_f64()) {
        for method in ["verlet", "rk4"] {
            let line = format!(
                "{precision}: {method}: the general chain (damping, drag, taper, precompression) against the uniform one"
            );
            let line = table
                .lines()
                .find(|l| l.starts_with(&line))
                .unwrap_or_else(|| panic!("no {line:?} in:\n{table}"));
            for part in ["x on one CPU thread", "x on the kernels at 256 chains"] {
                assert!(line.contains(part), "no {part:?} in {line:?}");
            }
        }
    }
    let (rows, col) = read_table(&results);
    let paths = |precision: &str| -> Vec<String> {
        rows.iter()
            .filter(|r| &r[col("precision")] == precision)
            .map(|r| r[col("path")].to_string())
            .collect()
    };
    // Each path with the exact forces beside the small-strain ones, but for the CPU in
    // f32, whose loops no processor measured faster with the polynomial (and so no FMA
    // ceiling either).
    let expected = |small_strain_cpu: bool| {
        let mut expected: Vec<&str> = vec!["plain-noflush", "plain-loop", "ceiling"];
        if small_strain_cpu {
            expected.push("fma-ceiling");
        }
        for _ in ["verlet", "rk4"] {
            let cpu: &[&str] = if small_strain_cpu {
                &["cpu-exact", "cpu-exact", "cpu-small-strain", "cpu-small-strain"]
            } else {
                &["cpu-exact", "cpu-exact"]
            };
            expected.extend(cpu);
            expected.push("cpu-general");
            expected.extend([
                "gpu-exact",
                "gpu-small-strain",
                "gpu-exact",
                "gpu-small-strain",
                "gpu-general",
            ]);
        }
        expected.push("gpu-ceiling");
        expected
    };
    assert_eq!(paths("f32"), expected(false));
    if ctx.supports_f64() {
        assert_eq!(paths("f64"), expected(true));
    }
    for row in &rows {
        assert_eq!(&row[col("card")], ctx.describe(), "every row names the card");
        assert!(!row[col("commit")].is_empty() && !row[col("date")].is_empty());
        let rate: f64 = row[col("grain_steps_per_s")].parse().unwrap();
        assert!(rate.is_finite() && rate > 0.0, "{row:?}");
    }
    let ceiling = rows.iter().find(|r| &r[col("path")] == "gpu-ceiling").unwrap();
    assert_eq!((&ceiling[col("chains")], &ceiling[col("grains")]), ("4096", "2048"), "4096 chains, padded");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn cpu_only_runs_open_no_gpu_adapter_and_quiet_runs_say_nothing() {
    // Bulirsch-Stoer runs on the CPU only, so `auto` opens no adapter for it, and neither
    // does `--backend cpu`: no adapter probe means none of Mesa's or wgpu's lines, and
    // `-q` leaves stderr empty (the backend's notes are the CLI's to print, not the library's).
    for backend in ["auto", "cpu"] {
        let (_guard, dir) = common::scratch(&format!("cpu-only-{backend}"));
        let o = Command::new(env!("CARGO_BIN_EXE_gchain"))
            .args([
                "-q",
                "run",
                "--method",
                "bs",
                "--backend",
                backend,
                "--grains",
                "60",
                "--impurity-depth",
                "30",
            ])
            .args(["--probe", "10", "--t-end", "1", "--out"])
            .arg(&dir)
            .env_remove("XDG_RUNTIME_DIR")
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        assert_eq!(stderr(&o), "", "--backend {backend}: a quiet CPU-only run printed");
        assert_eq!(run_json(&dir)["backend"]["backend"], "cpu");
    }
}

#[test]
fn adapter_scans_without_a_display_session_print_no_display_errors() {
    // Mesa's device-selection layer probes the display server on every adapter scan and,
    // with no session, libwayland prints an error line per probe on stderr; gchain turns
    // the layer off there (main.rs), so `info`, which scans every adapter, prints only its
    // own lines. Where no Vulkan driver is installed there is nothing to probe either.
    let o = Command::new(env!("CARGO_BIN_EXE_gchain"))
        .arg("info")
        .env_remove("XDG_RUNTIME_DIR")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let all = format!("{}{}", String::from_utf8_lossy(&o.stdout), stderr(&o));
    assert!(!all.contains("XDG_RUNTIME_DIR"), "a display probe printed:\n{all}");
}

/// The columns of a Parquet file as text cells (Rust's shortest round-trip form, as the
/// CSV writer prints them) with the schema's types.
fn parquet_cells(path: &Path) -> (Vec<(String, String)>, Vec<Vec<String>>) {
    use arrow_array::{Array, Float64Array, UInt64Array};
    let file = std::fs::File::open(path).unwrap();
    let builder = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file).unwrap();
    let schema: Vec<(String, String)> =
        builder.schema().fields().iter().map(|f| (f.name().clone(), f.data_type().to_string())).collect();
    let mut rows = Vec::new();
    for batch in builder.build().unwrap() {
        let batch = batch.unwrap();
        for i in 0..batch.num_rows() {
            rows.push(
                batch
                    .columns()
                    .iter()
                    .map(|c| {
                        if let Some(a) = c.as_any().downcast_ref::<UInt64Array>() {
                            a.value(i).to_string()
                        } else {
                            let a = c.as_any().downcast_ref::<Float64Array>().unwrap();
                            if a.is_null(i) {
                                String::new()
                            } else {
                                a.value(i).to_string()
                            }
                        }
                    })
                    .collect(),
            );
        }
    }
    (schema, rows)
}

/// A CSV file's rows, and the index of each named column (a missing one fails the test).
fn read_table(path: &Path) -> (Vec<csv::StringRecord>, impl Fn(&str) -> usize) {
    let mut reader = csv::Reader::from_path(path).unwrap();
    let header = reader.headers().unwrap().clone();
    let rows = reader.records().map(|r| r.unwrap()).collect();
    let col =
        move |name: &str| header.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name}"));
    (rows, col)
}

/// A CSV file's cells, each number as the value it reads back as (in the notation
/// [`parquet_cells`] gives it), so that the two files are compared value by value.
fn csv_cells(path: &Path) -> Vec<Vec<String>> {
    let mut r = csv::Reader::from_path(path).unwrap();
    let value = |cell: &str| cell.parse::<f64>().map_or_else(|_| cell.to_string(), |x| x.to_string());
    r.records().map(|rec| rec.unwrap().iter().map(value).collect()).collect()
}

/// `gchain` with `args` into a scratch folder in each format, CSV first, each run checked
/// to succeed.
fn run_in_both_formats(tag: &str, args: &[&str]) -> Scratch2 {
    let (csv, parquet) = (common::scratch(&format!("{tag}-csv")), common::scratch(&format!("{tag}-parquet")));
    for ((_, dir), format) in [(&csv, "csv"), (&parquet, "parquet")] {
        let o = gchain(&[args, &["--format", format, "--out", dir.to_str().unwrap()]].concat());
        assert!(o.status.success(), "{}", stderr(&o));
    }
    (csv, parquet)
}

/// Two scratch folders, each with the guard that removes it.
type Scratch2 = ((tempfile::TempDir, PathBuf), (tempfile::TempDir, PathBuf));

#[test]
fn parquet_files_hold_the_csv_values_typed() {
    let run = ["run", "--backend", "cpu", "--grains", "200", "--impurity-depth", "100", "--probe", "30,90"];
    let run = [&run[..], &["--t-end", "2", "--impulse", "0.1,3", "--snapshot-at", "1,2"]].concat();
    let ((_csv, csv_dir), (_pq, pq_dir)) = run_in_both_formats("format", &run);
    for (table, types) in [
        ("probes", vec!["UInt64", "UInt64", "Float64", "Float64", "Float64"]),
        ("snapshots", vec!["UInt64", "Float64", "UInt64", "Float64"]),
        ("energy", vec!["UInt64", "Float64", "Float64", "Float64"]),
    ] {
        let (schema, rows) = parquet_cells(&pq_dir.join(format!("{table}.parquet")));
        let header: Vec<String> = csv::Reader::from_path(csv_dir.join(format!("{table}.csv")))
            .unwrap()
            .headers()
            .unwrap()
            .iter()
            .map(String::from)
            .collect();
        assert_eq!(schema.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>(), header, "{table}: columns");
        assert_eq!(schema.iter().map(|(_, t)| t.as_str()).collect::<Vec<_>>(), types, "{table}: types");
        assert_eq!(rows, csv_cells(&csv_dir.join(format!("{table}.csv"))), "{table}: values");
        assert!(!pq_dir.join(format!("{table}.csv")).exists());
    }
    assert_eq!(
        std::fs::read(pq_dir.join("chains.csv")).unwrap(),
        std::fs::read(csv_dir.join("chains.csv")).unwrap()
    );

    let ((_csv, csv_sweep), (_pq, pq_sweep)) =
        (common::scratch("format-sweep-csv"), common::scratch("format-sweep-parquet"));
    for (dir, format) in [(&csv_sweep, "csv"), (&pq_sweep, "parquet")] {
        let o = gchain(&[
            "scatter",
            "--impurity-depth",
            "300",
            "--impulse",
            "0.1",
            "--backend",
            "cpu",
            "--format",
            format,
            "--out",
            dir.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let (schema, rows) = parquet_cells(&pq_sweep.join("series/point-0.parquet"));
    assert_eq!(
        schema,
        [("t", "Float64"), ("v", "Float64"), ("v_twin", "Float64")].map(|(a, b)| (a.into(), b.into()))
    );
    assert_eq!(rows, csv_cells(&csv_sweep.join("series/point-0.csv")));
    assert_eq!(
        std::fs::read(pq_sweep.join("scatter.csv")).unwrap(),
        std::fs::read(csv_sweep.join("scatter.csv")).unwrap()
    );
}

/// A run's tables are written in parts of about 65536 rows (`src/io/run.rs`); a series
/// longer than that is split within itself. The files still hold every sample once and
/// in order, and the Parquet file the CSV's values.
#[test]
fn tables_written_in_parts_hold_every_sample_once_in_order() {
    let run = ["run", "--backend", "cpu", "--grains", "20", "--impurity-depth", "10", "--probe", "10"];
    let run = [&run[..], &["--t-end", "700", "--impulse", "0.1,3", "--energy-dt", "0.01"]].concat();
    let ((_csv, csv_dir), (_pq, pq_dir)) = run_in_both_formats("parts", &run);
    let samples = 70_001;
    for table in ["probes", "energy"] {
        let (rows, col) = read_table(&csv_dir.join(format!("{table}.csv")));
        assert_eq!(rows.len(), 2 * samples, "{table}: one row per sample of each chain");
        for (chain, rows) in rows.chunks(samples).enumerate() {
            for (i, row) in rows.iter().enumerate() {
                assert_eq!(row[col("chain")], chain.to_string(), "{table}: row {i} of chain {chain}");
                let t: f64 = row[col("t")].parse().unwrap();
                assert!((t - i as f64 * 0.01).abs() < 1e-9, "{table}: chain {chain}'s row {i} is at t = {t}");
            }
        }
        let (_, cells) = parquet_cells(&pq_dir.join(format!("{table}.parquet")));
        assert!(cells == csv_cells(&csv_dir.join(format!("{table}.csv"))), "{table}: Parquet and CSV differ");
    }
}

#[test]
fn bench_refuses_empty_ensembles_and_impossible_budgets() {
    for (args, needle) in [
        (["--chains", "0"], "invalid chains"),
        (["--grains", "1"], "invalid grains"),
        (["--budget", "nan"], "invalid budget"),
        (["--budget", "0"], "invalid budget"),
    ] {
        let o = gchain(&[&["bench", "--backend", "cpu"][..], &args[..]].concat());
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(needle), "{args:?}: {}", stderr(&o));
    }
}

#[test]
fn bad_general_chain_inputs_name_the_parameter_exit_2_and_write_nothing() {
    let (_guard, files) = common::scratch("general-files");
    std::fs::create_dir_all(&files).unwrap();
    let file = |name: &str, text: &str| {
        let p = files.join(name);
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_string()
    };
    let zero_radius = file("zero.csv", "grain,radius\n1,50\n2,0\n3,50\n");
    let missing_grain = file("missing.csv", "grain,radius\n1,50\n3,50\n4,50\n");
    let repeated = file("repeated.csv", "grain,radius\n1,50\n1,50\n2,50\n");
    let cell = file("cell.csv", "grain,radius,mass\n1,50,1\n2,fifty,1\n");
    let gone = files.join("gone.csv").to_str().unwrap().to_string();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["--profile", &zero_radius, "--grains", "3"], "invalid profile"),
        (vec!["--profile", &missing_grain, "--grains", "3"], "grain 4 is not one of 1..3"),
        (vec!["--profile", &repeated, "--grains", "3"], "grain 1 is given twice"),
        (vec!["--profile", &cell, "--grains", "2"], "column radius: \"fifty\" is not a finite number"),
        (vec!["--profile", &gone], "invalid profile: cannot read"),
        (
            vec!["--taper", "1"],
            "invalid taper: Q must be a finite number < 1 (radii shrink by 1 - Q per grain), got 1",
        ),
        (vec!["--taper", "1.5"], "invalid taper: Q must be a finite number < 1"),
        (vec!["--diameter", "nan"], "invalid diameter"),
        (vec!["--kick", "1:1,1001:1"], "invalid kick: grain 1001 is outside the chain 1..1000"),
        // A lone --kick becomes the impulse and its grain; its errors still name --kick.
        (vec!["--kick", "2000:1"], "invalid kick: grain 2000 is outside the chain 1..1000"),
        (vec!["--kick", "0:1"], "invalid kick: \"0:1\": grains are numbered from 1"),
        (vec!["--kick", "1:nan"], "invalid kick: \"1:nan\": the velocity must be a finite number"),
        (vec!["--impulse-grain", "1001"], "invalid impulse-grain: grain 1001 is outside the chain 1..1000"),
        (vec!["--kick", "1:1", "--impulse", "0.5"], "invalid kick: --kick replaces --impulse"),
        (vec!["--kick", "1-1"], "invalid kick"),
        (vec!["--precompression", "5", "--bottom", "free", "--gravity", "0"], "invalid bottom"),
        (vec!["--damping", "-1"], "invalid damping: must be a finite number >= 0"),
        (vec!["--drag", "-0.1"], "invalid drag"),
        (vec!["--drive", "bottom:force:sine:1:100", "--sample-dt", "0.01"], "invalid drive"),
        (
            vec!["--drive", "bottom:displacement:sine:1:1", "--bottom", "free", "--gravity", "0"],
            "invalid drive",
        ),
        (vec!["--drive", "side:force:sine:1:1"], "invalid drive"),
        (vec!["--impurity-block", "500:3:2"], "invalid impurity-block: blocks overlap"),
        (vec!["--impurity-block", "2000:3:2"], "invalid impurity-block"),
        (vec!["--impurity-block", "300:3"], "invalid impurity-block"),
        (vec!["--disorder", "1.5"], "invalid disorder"),
    ];
    for (args, needle) in cases {
        let (_guard, dir) = common::scratch("general-bad");
        let mut full = vec!["run", "--out", dir.to_str().unwrap(), "--t-end", "0.1", "--backend", "cpu"];
        if !args.contains(&"--impurity-block") {
            full.extend_from_slice(&["--impurity-count", "0", "--probe", "1"]);
        }
        full.extend_from_slice(&args);
        let o = gchain(&full);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?} should be rejected with exit 2, stderr: {err}");
        assert!(err.contains(needle), "{args:?}: expected {needle:?} in: {err}");
        assert!(!dir.exists(), "{args:?}: a rejected run wrote {}", dir.display());
    }
}

#[test]
fn a_general_chain_runs_from_flags_and_its_run_toml_resumes_it() {
    let (_guard, dir) = common::scratch("general-run");
    let args = [
        "run",
        "--out",
        dir.to_str().unwrap(),
        "--grains",
        "120",
        "--impurity-count",
        "0",
        "--kick",
        "1:0.2,120:-0.1",
        "--taper",
        "0.001",
        "--impurity-block",
        "60:3:4",
        "--precompression",
        "0,2",
        "--damping",
        "1e-3",
        "--drive",
        "bottom:displacement:gaussian:1e-4:0.5:0.1",
        "--t-end",
        "1",
        "--probe",
        "30",
        "--backend",
        "cpu",
        "--method",
        "rk4",
    ];
    let o = gchain(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let energy = std::fs::read_to_string(dir.join("energy.csv")).unwrap();
    assert!(energy.starts_with("chain,t,energy,dissipated,work\n"));
    assert_eq!(energy.lines().filter(|l| l.starts_with("1,")).count(), 11, "two chains, the F0 axis");
    // chains.csv tells the chains apart by their general parameters.
    let chains = std::fs::read_to_string(dir.join("chains.csv")).unwrap();
    let mut rows = chains.lines();
    let header: Vec<&str> = rows.next().unwrap().split(',').collect();
    let column = |name: &str| header.iter().position(|&h| h == name).unwrap_or_else(|| panic!("no {name}"));
    let rows: Vec<csv::StringRecord> =
        csv::Reader::from_reader(chains.as_bytes()).records().map(Result::unwrap).collect();
    assert_eq!(rows.len(), 2);
    assert_eq!((&rows[0][column("precompression")], &rows[1][column("precompression")]), ("0", "2"));
    assert_eq!(&rows[0][column("kicks")], "120:-0.1", "the first kick is the impulse");
    assert_eq!(&rows[1][column("impurity_blocks")], "60:3:4");
    assert_eq!(&rows[1][column("taper")], "0.001");
    assert_eq!(&rows[1][column("drive")], "bottom:displacement:gaussian:0.0001:0.5:0.1");
    let err = stderr(&o);
    assert!(err.contains("max |E+W-work-E(0)|/max(E(0), |work|)"), "{err}");
    let again = gchain(&[&args[..], &["--resume"]].concat());
    assert!(again.status.success(), "{}", stderr(&again));
}

#[test]
fn general_sections_of_run_and_sweep_files_reach_the_chains_and_round_trip() {
    let (_guard, dir) = common::scratch("general-files-run");
    std::fs::create_dir_all(&dir).unwrap();
    let run_file = dir.join("run.toml");
    std::fs::write(
        &run_file,
        "[sweep]\ngrains = 100\nimpurity_count = 0\n[general]\nkick = [\"100:-0.1\"]\nprecompression = [0, 5]\n\
         damping = 1e-3\ndrive = \"top:force:gaussian:2:0.5:0.1\"\n",
    )
    .unwrap();
    let out = dir.join("out");
    let o = gchain(&[
        "run",
        "--config",
        run_file.to_str().unwrap(),
        "--t-end",
        "1",
        "--probe",
        "50",
        "--backend",
        "cpu",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let chains = std::fs::read_to_string(out.join("run.toml")).unwrap();
    assert!(
        chains.contains("precompression = [0.0, 5.0]") && chains.contains("shape = \"gaussian\""),
        "{chains}"
    );
    // A sweep's resolved [general] parses back into the same sweep.
    let first = dir.join("s1");
    let o = gchain(&[
        "scatter",
        "--impurity-depth",
        "300",
        "--probe-distance",
        "100",
        "--grains",
        "600",
        "--damping",
        "1e-4",
        "--taper",
        "2e-4",
        "--impurity-block",
        "500:2:3",
        "--backend",
        "cpu",
        "--out",
        first.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let resolved = std::fs::read_to_string(first.join("sweep.toml")).unwrap();
    assert!(
        resolved.contains("[general]") && resolved.contains("impurity_block = [\"500:2:3\"]"),
        "{resolved}"
    );
    let second = dir.join("s2");
    let o = gchain(&[
        "scatter",
        "--config",
        first.join("sweep.toml").to_str().unwrap(),
        "--backend",
        "cpu",
        "--out",
        second.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        std::fs::read_to_string(first.join("scatter.csv")).unwrap(),
        std::fs::read_to_string(second.join("scatter.csv")).unwrap()
    );
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[general]\ndamping = [1e-3, 2e-3]\n").unwrap();
    let o =
        gchain(&["scatter", "--config", bad.to_str().unwrap(), "--out", dir.join("s3").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("invalid damping") && stderr(&o).contains("bad.toml:2"), "{}", stderr(&o));
}

/// `gchain ARGS` interrupted (SIGINT) `after` into its run: its output, and the seconds
/// from the signal to its end.
fn interrupted(args: &[&str], after: std::time::Duration) -> (Output, f64) {
    let child = Command::new(env!("CARGO_BIN_EXE_gchain"))
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("gchain runs");
    std::thread::sleep(after);
    let sent = std::time::Instant::now();
    let status = Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    assert!(status.success());
    let o = child.wait_with_output().unwrap();
    (o, sent.elapsed().as_secs_f64())
}

#[test]
fn ctrl_c_ends_a_command_with_no_folder_to_resume_at_once() {
    // The paper's whole reproduction, minutes long; it keeps nothing a stop could save.
    let (_guard, dir) = common::scratch("reproduce");
    let (o, took) =
        interrupted(&["reproduce", "--out", dir.to_str().unwrap()], std::time::Duration::from_millis(500));
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
    assert!(!stderr(&o).contains("stopping after"), "{}", stderr(&o));
    assert!(took < 1.0, "{took:.2} s from Ctrl-C to the end");
}

#[test]
fn ctrl_c_stops_bench_after_the_measurement_in_flight_and_writes_those_done() {
    // Thirty measurements of about 0.15 s each.
    let (_guard, dir) = common::scratch("bench");
    let csv = dir.with_extension("csv");
    let grains = vec!["1000"; 30].join(",");
    let args = ["bench", "--backend", "cpu", "--chains", "1", "--grains", &grains, "--precision", "f64"];
    let args = [&args[..], &["--method", "rk4", "--out", csv.to_str().unwrap()]].concat();
    let (o, took) = interrupted(&args, std::time::Duration::from_millis(1000));
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(130), "{err}");
    assert!(
        err.contains("stopping after the current measurement") && err.contains("interrupted after"),
        "{err}"
    );
    assert!(took < 2.0, "{took:.2} s from Ctrl-C to the end");
    let rows = std::fs::read_to_string(&csv).unwrap().lines().count() - 1;
    let printed = String::from_utf8_lossy(&o.stdout).lines().filter(|l| l.starts_with("cpu")).count();
    assert!((1..30).contains(&rows), "{rows} measurements written");
    assert_eq!(rows, printed, "the file holds the measurements printed");
}
