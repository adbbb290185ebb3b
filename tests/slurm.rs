//! A sharded sweep on a real Slurm cluster: an `sbatch --array` job whose tasks take their
//! shard from Slurm's variables, merged and compared with the unsharded run. CI starts a
//! single-node cluster (.ci/slurm-up) and sets GCHAIN_REQUIRE_SLURM; elsewhere the test is
//! skipped with its reason when no cluster answers.

mod common;

use std::process::Command;

fn cluster_up() -> Result<(), String> {
    let o = Command::new("sinfo").args(["-h", "-o", "%T"]).output().map_err(|e| format!("sinfo: {e}"))?;
    let states = String::from_utf8_lossy(&o.stdout);
    if o.status.success() && states.lines().any(|s| matches!(s.trim(), "idle" | "mixed" | "allocated")) {
        Ok(())
    } else {
        Err(format!(
            "no usable Slurm node (sinfo: {:?} {})",
            states.trim(),
            String::from_utf8_lossy(&o.stderr).trim()
        ))
    }
}

#[test]
fn slurm_array_job_shards_merge_to_the_unsharded_sweep() {
    if let Err(why) = cluster_up() {
        assert!(std::env::var_os("GCHAIN_REQUIRE_SLURM").is_none(), "GCHAIN_REQUIRE_SLURM is set but {why}");
        eprintln!("SKIPPED: {why}; start one with .ci/slurm-up");
        return;
    }
    let gchain = env!("CARGO_BIN_EXE_gchain");
    let scratch = common::scratch_root();
    let dir = scratch.path();
    let sweep = "--impulse 0.1 --impurity-depth 300:1200:100 --sample-dt 0.01 --backend cpu";
    let whole = dir.join("whole");
    let o = Command::new("sh")
        .arg("-c")
        .arg(format!("{gchain} scatter {sweep} --out {}", whole.display()))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let script = dir.join("sweep.sbatch");
    std::fs::write(
        &script,
        format!("#!/bin/sh\n#SBATCH --job-name=gchain-test\nexec {gchain} -q scatter {sweep} --out {}/shard-$SLURM_ARRAY_TASK_ID\n", dir.display()),
    )
    .unwrap();
    let o = Command::new("timeout")
        .args(["600", "sbatch", "--wait", "--array=0-2", "-o"])
        .arg(dir.join("slurm-%a.out"))
        .arg("-D")
        .arg(dir)
        .arg(&script)
        .output()
        .unwrap();
    let logs: String = (0..3)
        .map(|i| std::fs::read_to_string(dir.join(format!("slurm-{i}.out"))).unwrap_or_default())
        .collect();
    assert!(
        o.status.success(),
        "sbatch: {} {}\n{logs}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    for i in 0..3 {
        let m: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join(format!("shard-{i}/manifest.json"))).unwrap(),
        )
        .unwrap();
        assert_eq!(
            (m["shard"]["index"].as_u64(), m["shard"]["count"].as_u64()),
            (Some(i), Some(3)),
            "{logs}"
        );
    }
    let merged = dir.join("merged");
    let o = Command::new(gchain)
        .arg("merge")
        .args((0..3).map(|i| dir.join(format!("shard-{i}"))))
        .arg("--out")
        .arg(&merged)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        std::fs::read_to_string(merged.join("scatter.csv")).unwrap(),
        std::fs::read_to_string(whole.join("scatter.csv")).unwrap()
    );
}
