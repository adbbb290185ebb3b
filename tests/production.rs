//! Production sweeps: sweep files, durable and resumable output, shards and merge.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use gchain::durable::{Done, Job};

fn gchain() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_gchain"));
    c.env_remove("SLURM_ARRAY_TASK_ID").env_remove("SLURM_ARRAY_TASK_COUNT");
    c
}

fn ok(o: Output) -> Output {
    assert!(o.status.success(), "gchain failed: {}", String::from_utf8_lossy(&o.stderr));
    o
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

const SWEEP: [&str; 4] = ["--impulse", "0.1", "--sample-dt", "0.01"];

fn scatter(out: &Path, extra: &[&str]) -> Command {
    let mut c = gchain();
    c.arg("scatter").args(SWEEP).arg("--out").arg(out).args(extra);
    if !extra.contains(&"--impurity-depth") {
        c.args(["--impurity-depth", "300:1500:100"]);
    }
    if !extra.contains(&"--backend") {
        c.args(["--backend", "cpu"]);
    }
    c
}

fn lines(path: &Path) -> usize {
    std::fs::read_to_string(path).map(|t| t.lines().count()).unwrap_or(0)
}

/// Lines of a results log that a kill left whole: newline-terminated and valid JSON (a
/// kill during an append of several large lines can leave the last one torn).
fn intact_lines(path: &Path) -> usize {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    text.split_inclusive('\n')
        .take_while(|l| l.ends_with('\n') && serde_json::from_str::<serde_json::Value>(l).is_ok())
        .count()
}

#[test]
fn killed_sweep_resumes_to_the_same_results_as_an_uninterrupted_one() {
    let scratch = common::scratch_root();
    let whole = scratch.path().join("whole");
    ok(scatter(&whole, &[]).output().unwrap());
    let total = lines(&whole.join("results.jsonl"));
    assert_eq!(total, 13);

    let killed = scratch.path().join("killed");
    let mut child = scatter(&killed, &[]).stderr(Stdio::null()).spawn().unwrap();
    let start = Instant::now();
    while lines(&killed.join("results.jsonl")) < 2 {
        assert!(start.elapsed() < Duration::from_secs(120), "no results appeared");
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let saved = lines(&killed.join("results.jsonl"));
    assert!(saved < total, "the sweep finished before the kill ({saved} lines); enlarge it");
    // A record torn by the crash must be tolerated.
    std::fs::OpenOptions::new()
        .append(true)
        .open(killed.join("results.jsonl"))
        .and_then(|mut f| std::io::Write::write_all(&mut f, b"{\"index\": 7, \"hash\": \"ab"))
        .unwrap();
    let o = scatter(&killed, &[]).output().unwrap();
    assert!(stderr(&o).contains("already holds results; pass --resume"), "{}", stderr(&o));
    let o = ok(scatter(&killed, &["--resume"]).output().unwrap());
    assert!(stderr(&o).contains(&format!("({saved} resumed)")), "{}", stderr(&o));
    assert_eq!(
        std::fs::read_to_string(killed.join("scatter.csv")).unwrap(),
        std::fs::read_to_string(whole.join("scatter.csv")).unwrap(),
        "resumed results differ from the uninterrupted run"
    );
    assert_eq!(lines(&killed.join("results.jsonl")), total);
}

#[test]
fn resume_against_a_changed_configuration_is_refused() {
    let scratch = common::scratch_root();
    let out = scratch.path().join("changed");
    ok(scatter(&out, &["--impurity-depth", "300,400"]).output().unwrap());
    let o = scatter(&out, &["--impurity-depth", "300,400", "--resume", "--noise", "0.1"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("refusing to resume"), "{}", stderr(&o));
    // It names what changed, from the folder's sweep.toml, so the user knows what to set.
    assert!(stderr(&o).contains("it differs in measure.noise (0.05, now 0.1)"), "{}", stderr(&o));
    // The complete results of the same configuration are reused, not recomputed.
    let o = ok(scatter(&out, &["--impurity-depth", "300,400"]).output().unwrap());
    assert!(stderr(&o).contains("(2 resumed)"), "{}", stderr(&o));
}

#[test]
fn resume_into_a_folder_without_results_says_it_starts_afresh() {
    let scratch = common::scratch_root();
    let out = scratch.path().join("never-run");
    let o = ok(scatter(&out, &["--impurity-depth", "300", "--resume"]).output().unwrap());
    assert!(
        stderr(&o).contains("holds no earlier results, so --resume starts the run afresh"),
        "{}",
        stderr(&o)
    );
    assert_eq!(lines(&out.join("results.jsonl")), 1);
}

#[test]
fn three_shards_merged_equal_the_unsharded_sweep_and_gaps_are_reported() {
    let scratch = common::scratch_root();
    let whole = scratch.path().join("unsharded");
    ok(scatter(&whole, &[]).output().unwrap());
    let shards: Vec<PathBuf> = (0..3).map(|i| scratch.path().join(format!("shard{i}"))).collect();
    let children: Vec<_> = shards
        .iter()
        .enumerate()
        .map(|(i, d)| scatter(d, &["--shard", &format!("{i}/3")]).stderr(Stdio::piped()).spawn().unwrap())
        .collect();
    for c in children {
        ok(c.wait_with_output().unwrap());
    }
    let merged = scratch.path().join("merged");
    let mut m = gchain();
    m.arg("merge").args(&shards).arg("--out").arg(&merged);
    ok(m.output().unwrap());
    assert_eq!(
        std::fs::read_to_string(merged.join("scatter.csv")).unwrap(),
        std::fs::read_to_string(whole.join("scatter.csv")).unwrap()
    );
    let o = gchain()
        .arg("merge")
        .arg(&shards[0])
        .arg(&shards[2])
        .arg("--out")
        .arg(scratch.path().join("gap"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("points are missing") && stderr(&o).contains("1/3"), "{}", stderr(&o));
    let o = gchain()
        .arg("merge")
        .args(&shards)
        .arg(&shards[1])
        .arg("--out")
        .arg(scratch.path().join("dup"))
        .output()
        .unwrap();
    assert!(stderr(&o).contains("duplicated points"), "{}", stderr(&o));
}

#[test]
fn slurm_array_variables_choose_the_shard() {
    let scratch = common::scratch_root();
    let out = scratch.path().join("slurm");
    ok(scatter(&out, &[])
        .env("SLURM_ARRAY_TASK_ID", "2")
        .env("SLURM_ARRAY_TASK_COUNT", "4")
        .output()
        .unwrap());
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["shard"]["index"], 2);
    assert_eq!(manifest["shard"]["count"], 4);
    assert_eq!(lines(&out.join("results.jsonl")), 3, "points 2, 6, 10 of 13");
}

fn config_error(text: &str) -> String {
    let scratch = common::scratch_root();
    let d = scratch.path().join("config");
    std::fs::create_dir_all(&d).unwrap();
    let path = d.join("bad.toml");
    std::fs::write(&path, text).unwrap();
    let o =
        gchain().arg("scatter").arg("--config").arg(&path).arg("--out").arg(d.join("out")).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "accepted: {text}");
    stderr(&o)
}

#[test]
fn malformed_sweep_files_name_the_key_file_and_line() {
    let head = "# a sweep\n[sweep]\nimpurity_depth = [300, 400]\n";
    let e = config_error(&format!("{head}impulse = \"strong\"\n"));
    assert!(e.contains("bad.toml:4") && e.contains("impulse"), "{e}");
    let e = config_error(&format!("{head}[chain]\nwheels = 4\n"));
    assert!(e.contains("bad.toml:5") && e.contains("unknown field `wheels`"), "{e}");
    let e = config_error(&format!("{head}impulse = []\n"));
    assert!(e.contains("invalid impulse") && e.contains("bad.toml:4") && e.contains("empty"), "{e}");
    let e = config_error(&format!("{head}impurity_mass = [0.1, -0.5]\n"));
    assert!(
        e.contains("invalid impurity_mass") && e.contains("bad.toml:4") && e.contains("must be > 0"),
        "{e}"
    );
    let e = config_error(&format!("{head}\n\n[integrator]\ndt = 0\n"));
    assert!(e.contains("invalid dt") && e.contains("bad.toml:7"), "{e}");
    let e = config_error(&format!("{head}zip = [[\"impulse\", \"impurity_depth\"]]\nimpulse = [1, 2, 3]\n"));
    assert!(e.contains("invalid zip") && e.contains("different lengths"), "{e}");
    assert_eq!(e.matches("invalid zip").count(), 1, "said once: {e}");
    // A value the sweep refuses is named as itself, not as the zip that holds its axis.
    let e = config_error(&format!("{head}zip = [[\"impulse\", \"impurity_depth\"]]\nimpulse = [0, 1]\n"));
    assert!(e.contains("invalid impulse") && !e.contains("zip"), "{e}");
}

#[test]
fn command_line_flags_override_the_sweep_file_and_the_resolved_file_is_written() {
    let scratch = common::scratch_root();
    let out = scratch.path().join("override");
    let cfg = out.with_extension("toml");
    std::fs::write(
        &cfg,
        "[sweep]\nimpurity_depth = [300, 400]\nimpulse = 1\n[measure]\nnoise = 0.1\n[integrator]\nforces = \"small-strain\"\n",
    )
    .unwrap();
    ok(gchain()
        .arg("scatter")
        .arg("--config")
        .arg(&cfg)
        .args(["--impulse", "0.2", "--forces", "exact", "--backend", "cpu", "--out"])
        .arg(&out)
        .output()
        .unwrap());
    let resolved = std::fs::read_to_string(out.join("sweep.toml")).unwrap();
    assert!(resolved.contains("impulse = [0.2]"), "{resolved}");
    assert!(resolved.contains("noise = 0.1"), "{resolved}");
    assert!(resolved.contains("forces = \"exact\""), "{resolved}");
    // The resolved file is itself a valid sweep file that reproduces the run.
    let again = scratch.path().join("override-again");
    ok(gchain()
        .arg("scatter")
        .arg("--config")
        .arg(out.join("sweep.toml"))
        .args(["--backend", "cpu", "--out"])
        .arg(&again)
        .output()
        .unwrap());
    assert_eq!(
        std::fs::read_to_string(again.join("scatter.csv")).unwrap(),
        std::fs::read_to_string(out.join("scatter.csv")).unwrap()
    );
}

#[test]
fn every_example_sweep_file_parses() {
    let examples = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples");
    let mut n = 0;
    for entry in std::fs::read_dir(&examples).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            if path.file_name().unwrap().to_string_lossy().starts_with("run_") {
                let (ensemble, _, _) =
                    gchain::config::load_run(&path, Default::default(), Default::default())
                        .unwrap_or_else(|e| panic!("{e}"));
                ensemble.chains().unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            } else {
                let (sweep, _) =
                    gchain::config::load(&path, Default::default()).unwrap_or_else(|e| panic!("{e}"));
                sweep.setups().unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            }
            n += 1;
        }
    }
    assert!(n >= 5, "{n} example files");
}

#[test]
fn ctrl_c_stops_after_the_current_group_saves_and_prints_the_resume_command() {
    let scratch = common::scratch_root();
    let whole = scratch.path().join("int-whole");
    ok(scatter(&whole, &[]).output().unwrap());
    let out = scratch.path().join("interrupted");
    let child = scatter(&out, &[]).stderr(Stdio::piped()).spawn().unwrap();
    let start = Instant::now();
    while lines(&out.join("results.jsonl")) < 1 {
        assert!(start.elapsed() < Duration::from_secs(120), "no results appeared");
        std::thread::sleep(Duration::from_millis(5));
    }
    let status = Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    assert!(status.success());
    let o = child.wait_with_output().unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(130), "{err}");
    assert!(err.contains("interrupted:") && err.contains("--resume"), "{err}");
    let saved = lines(&out.join("results.jsonl"));
    assert!((1..13).contains(&saved), "{saved} points saved");
    ok(scatter(&out, &["--resume"]).output().unwrap());
    assert_eq!(
        std::fs::read_to_string(out.join("scatter.csv")).unwrap(),
        std::fs::read_to_string(whole.join("scatter.csv")).unwrap()
    );
}

#[test]
fn gpu_faults_retry_smaller_then_fall_back_to_the_cpu_without_losing_results() {
    let scratch = common::scratch_root();
    let o = gchain().arg("info").output().unwrap();
    if !String::from_utf8_lossy(&o.stdout).contains("adapter 0:") {
        assert!(std::env::var_os("GCHAIN_REQUIRE_GPU").is_none(), "GCHAIN_REQUIRE_GPU is set but no adapter");
        eprintln!("SKIPPED: no wgpu adapter");
        return;
    }
    // Exact forces on both: lavapipe's kernels keep them by default, the CPU's would take
    // the small-strain polynomial (the same results to rounding, not bit for bit).
    let cpu = scratch.path().join("fault-cpu");
    ok(scatter(&cpu, &["--impurity-depth", "300,500", "--forces", "exact"]).output().unwrap());
    for (faults, expect) in
        [("1", "retrying with at most"), ("99", "all further chains on the native CPU integrators")]
    {
        let out = scratch.path().join(format!("fault-{faults}"));
        let o = ok(scatter(&out, &["--impurity-depth", "300,500", "--backend", "gpu", "--forces", "exact"])
            .env("GCHAIN_INJECT_GPU_FAULTS", faults)
            .output()
            .unwrap());
        assert!(stderr(&o).contains(expect), "{}", stderr(&o));
        let rows = |d: &Path| -> Vec<String> {
            std::fs::read_to_string(d.join("scatter.csv"))
                .unwrap()
                .lines()
                .map(|l| l.split(',').take(21).collect::<Vec<_>>().join(","))
                .collect()
        };
        assert_eq!(rows(&out), rows(&cpu), "results after {faults} injected fault(s)");
    }
}

/// Mounts a tmpfs with `options`; `None` (with the reason printed) where mounting is not
/// allowed. The guard unmounts it, then removes its mount point.
fn tmpfs(name: &str, options: &str) -> Option<(PathBuf, impl Drop)> {
    struct Unmount {
        point: PathBuf,
        _scratch: tempfile::TempDir,
    }
    impl Drop for Unmount {
        fn drop(&mut self) {
            let _ = Command::new("umount").arg(&self.point).status();
        }
    }
    let scratch = common::scratch_root();
    let d = scratch.path().join(name);
    std::fs::create_dir_all(&d).unwrap();
    let o = Command::new("mount").args(["-t", "tmpfs", "-o", options, "tmpfs"]).arg(&d).output();
    match o {
        Ok(o) if o.status.success() => Some((d.clone(), Unmount { point: d, _scratch: scratch })),
        other => {
            eprintln!(
                "SKIPPED: cannot mount a tmpfs here ({other:?}); this test needs root in a mount namespace"
            );
            None
        }
    }
}

#[test]
fn read_only_output_folder_is_refused_before_work_starts() {
    let Some((d, _guard)) = tmpfs("readonly", "ro") else { return };
    let start = Instant::now();
    let o = scatter(&d.join("out"), &[]).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "the user must choose another folder: {}", stderr(&o));
    assert!(stderr(&o).contains("Read-only file system") && stderr(&o).contains("out"), "{}", stderr(&o));
    assert!(stderr(&o).contains("choose an output folder on a writable disk"), "the fix: {}", stderr(&o));
    assert!(start.elapsed() < Duration::from_secs(5), "work started before the check");
}

#[test]
fn full_disk_fails_clearly_leaves_no_corrupt_results_and_resumes_once_there_is_room() {
    let Some((d, _guard)) = tmpfs("full", "size=400k") else { return };
    let out = d.join("out");
    let o = scatter(&out, &[]).output().unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "a 400 KiB disk cannot hold this sweep: {err}");
    assert!(err.contains("No space left on device"), "{err}");
    assert!(err.contains("free space on that disk or choose another output folder"), "the fix: {err}");
    assert!(err.contains("once there is room, continue with:") && err.contains("--resume"), "{err}");
    // Whatever was written is whole: scatter.csv parses, every intact results line too.
    if let Ok(text) = std::fs::read_to_string(out.join("scatter.csv")) {
        let mut r = csv::Reader::from_reader(text.as_bytes());
        for row in r.records() {
            assert_eq!(row.unwrap().len(), 24, "a torn row in scatter.csv");
        }
    }
    let results = std::fs::read_to_string(out.join("results.jsonl")).unwrap_or_default();
    let complete_lines = results.split_inclusive('\n').filter(|l| l.ends_with('\n'));
    for line in complete_lines {
        serde_json::from_str::<serde_json::Value>(line).expect("an intact results line parses");
    }
    // With room again, the printed continuation finishes the sweep as one run would have.
    let grown = Command::new("mount").args(["-o", "remount,size=64m"]).arg(&d).status().unwrap();
    assert!(grown.success(), "remounting the tmpfs larger");
    let o = scatter(&out, &["--resume"]).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let whole = d.join("whole");
    assert!(scatter(&whole, &[]).output().unwrap().status.success());
    let table = |dir: &Path| std::fs::read_to_string(dir.join("scatter.csv")).unwrap();
    assert_eq!(table(&out), table(&whole), "the resumed sweep's table");
}

// ---- run ensembles -----------------------------------------------------------------

fn run_ensemble(out: &Path, extra: &[&str]) -> Command {
    let mut c = gchain();
    c.args([
        "run",
        "--backend",
        "cpu",
        "--impulse",
        "0.1,0.5,1,2",
        "--impurity-depth",
        "200,300,400",
        "--t-end",
        "4",
    ])
    .args(["--probe", "50,150", "--batch", "2", "--out"])
    .arg(out)
    .args(extra);
    c
}

const RUN_FILES: [&str; 4] = ["probes.csv", "snapshots.csv", "energy.csv", "chains.csv"];

fn same_run_files(a: &Path, b: &Path) {
    for f in RUN_FILES {
        assert_eq!(
            std::fs::read_to_string(a.join(f)).unwrap(),
            std::fs::read_to_string(b.join(f)).unwrap(),
            "{f} differs"
        );
    }
}

#[test]
fn killed_run_ensemble_resumes_to_the_same_files() {
    let scratch = common::scratch_root();
    let whole = scratch.path().join("run-whole");
    ok(run_ensemble(&whole, &[]).output().unwrap());
    assert_eq!(lines(&whole.join("results.jsonl")), 12);
    let killed = scratch.path().join("run-killed");
    let mut child = run_ensemble(&killed, &[]).stderr(Stdio::null()).spawn().unwrap();
    let start = Instant::now();
    while lines(&killed.join("results.jsonl")) < 2 {
        assert!(start.elapsed() < Duration::from_secs(120), "no results appeared");
        std::thread::sleep(Duration::from_millis(2));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let saved = intact_lines(&killed.join("results.jsonl"));
    assert!(saved < 12, "the run finished before the kill; enlarge it");
    let o = ok(run_ensemble(&killed, &["--resume"]).output().unwrap());
    assert!(stderr(&o).contains(&format!("{saved} chain(s) were already finished")), "{}", stderr(&o));
    same_run_files(&killed, &whole);
}

#[test]
fn run_ensemble_shards_merge_to_the_unsharded_run() {
    let scratch = common::scratch_root();
    let whole = scratch.path().join("run-unsharded");
    ok(run_ensemble(&whole, &[]).output().unwrap());
    let shards: Vec<PathBuf> = (0..3).map(|i| scratch.path().join(format!("run-shard{i}"))).collect();
    for (i, d) in shards.iter().enumerate() {
        ok(run_ensemble(d, &["--shard", &format!("{i}/3")]).output().unwrap());
    }
    let merged = scratch.path().join("run-merged");
    ok(gchain().arg("merge").args(&shards).arg("--out").arg(&merged).output().unwrap());
    same_run_files(&merged, &whole);
    let o = gchain()
        .arg("merge")
        .arg(&shards[1])
        .arg("--out")
        .arg(scratch.path().join("run-gap"))
        .output()
        .unwrap();
    assert!(stderr(&o).contains("points are missing"), "{}", stderr(&o));
}

#[test]
fn run_files_set_the_ensemble_and_name_bad_keys_with_their_line() {
    let scratch = common::scratch_root();
    let d = scratch.path().join("runfile");
    std::fs::create_dir_all(&d).unwrap();
    let good = d.join("good.toml");
    std::fs::write(&good, "[sweep]\nimpulse = [0.1, 1]\ngrains = 300\nimpurity_depth = 100\n[integrator]\nt_end = 1\nforces = \"small-strain\"\n[observe]\nprobe = [20]\nsnapshot_at = []\n").unwrap();
    let out = d.join("out");
    ok(gchain()
        .args(["run", "--backend", "cpu", "--config"])
        .arg(&good)
        .arg("--out")
        .arg(&out)
        .arg("--impulse")
        .arg("0.3,0.4,0.5")
        .output()
        .unwrap());
    let chains = std::fs::read_to_string(out.join("chains.csv")).unwrap();
    assert_eq!(chains.lines().count(), 4, "the --impulse flag overrides the file's list: {chains}");
    assert!(chains.lines().nth(1).unwrap().starts_with("0,300,"), "{chains}");
    let forces_of = |dir: &Path| -> String {
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("run.json")).unwrap()).unwrap();
        json["backend"]["forces"].as_str().unwrap().to_string()
    };
    assert_eq!(forces_of(&out), "small-strain", "the file's forces are taken");
    // And a flag overrides the file's forces as any other key (it was once ignored).
    let exact = d.join("exact");
    ok(gchain()
        .args(["run", "--backend", "cpu", "--forces", "exact", "--config"])
        .arg(&good)
        .arg("--out")
        .arg(&exact)
        .output()
        .unwrap());
    assert_eq!(forces_of(&exact), "exact");
    let bad = d.join("bad.toml");
    for (text, needle) in [
        ("[sweep]\nimpulse = [0.1]\nimpurity_mass = -1\n", "bad.toml:3"),
        ("[observe]\n\nprobe = \"top\"\n", "bad.toml:3"),
        ("[integrator]\nsteps = 4\n", "unknown field `steps`"),
        ("[integrator]\nforces = \"fast\"\n", "bad.toml:2"),
        ("[sweep]\ngrains = []\n", "invalid grains"),
    ] {
        std::fs::write(&bad, text).unwrap();
        let o = gchain()
            .args(["run", "--config"])
            .arg(&bad)
            .arg("--out")
            .arg(d.join("bad-out"))
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{text}");
        assert!(stderr(&o).contains(needle), "{text}: {}", stderr(&o));
    }
}

#[test]
fn a_runs_own_record_runs_again_as_a_run_file_and_flags_vary_it() {
    let scratch = common::scratch_root();
    let d = scratch.path().join("record");
    let first = d.join("first");
    // A general chain, so that the record carries more than the uniform defaults.
    ok(gchain()
        .args(["run", "--backend", "cpu", "--grains", "300", "--impurity-depth", "100", "--t-end", "1"])
        .args(["--kick", "1:0.5,300:-0.2", "--taper", "1e-3", "--damping", "0,1e-3", "--probe", "50"])
        .arg("--out")
        .arg(&first)
        .output()
        .unwrap());
    let again = d.join("again");
    ok(gchain()
        .args(["run", "--backend", "cpu", "--config"])
        .arg(first.join("run.toml"))
        .arg("--out")
        .arg(&again)
        .output()
        .unwrap());
    assert_eq!(
        std::fs::read_to_string(first.join("run.toml")).unwrap(),
        std::fs::read_to_string(again.join("run.toml")).unwrap(),
        "the record resolves to itself"
    );
    same_run_files(&first, &again);
    let varied = d.join("varied");
    ok(gchain()
        .args(["run", "--backend", "cpu", "--damping", "2e-3", "--config"])
        .arg(first.join("run.toml"))
        .arg("--out")
        .arg(&varied)
        .output()
        .unwrap());
    let chains = std::fs::read_to_string(varied.join("chains.csv")).unwrap();
    assert_eq!(chains.lines().count(), 2, "--damping replaces the record's two values: {chains}");
    let record = std::fs::read_to_string(varied.join("run.toml")).unwrap();
    assert!(record.contains("damping = [0.002]") && record.contains("taper = [0.001]"), "{record}");
}

#[test]
fn a_durable_unit_of_work_reports_its_share_done_while_it_runs() {
    let dir = tempfile::tempdir().unwrap();
    let reports = common::Reports::default();
    let durable = common::durable(dir.path(), &reports);
    let job = Job { kind: "run", config_file: "run.toml", config: "x = 1\n", items: 2 };
    let finished = durable
        .drive(
            &job,
            "chains",
            |i| i.to_string(),
            |todo| vec![todo.to_vec()],
            |unit, under_way| {
                // Both chains a quarter further every 50 ms, 0.2 s in all.
                for quarter in 0..4 {
                    std::thread::sleep(Duration::from_millis(50));
                    under_way.advanced(unit.len(), quarter as f64 / 4.0, (quarter + 1) as f64 / 4.0);
                }
                Ok(Done { items: unit.iter().map(|&i| (i, i as u64)).collect(), grain_steps: 0.0 })
            },
            |_| Ok(()),
        )
        .unwrap();
    assert_eq!(finished.items.len(), 2);
    let parts = reports.parts.into_inner().unwrap();
    assert!(parts.len() >= 2, "a unit of 0.2 s reports while it runs: {parts:?}");
    assert!(parts.iter().all(|&(items, share)| items == 2 && share > 0.0 && share <= 1.0), "{parts:?}");
    assert!(parts.windows(2).all(|w| w[0].1 <= w[1].1), "{parts:?}");
}
