//! `locate` on synthetic records: a column simulated with a buried block, plus Gaussian
//! noise of 2% of the reflected peak, as the acceptance cases state them (here on
//! a 300-grain column so that the suite stays fast; the 1000-grain cases are in
//! EXPERIMENTS.md). And the clear refusals of bad records and searches.

mod common;

use std::process::Command;

use gchain::backend::Backend;
use gchain::experiment::locate::{Locate, Record};
use gchain::model::{ChainSpec, Damping, DampingLaw, Impurities, Profile};
use gchain::progress::Silent;
use gchain::simulate::Integration;
use gchain::Ensemble;
use rand::{rngs::StdRng, SeedableRng};
use rand_distr::{Distribution, Normal};

const GRAINS: usize = 300;
const PROBE: usize = 30;
const T_END: f64 = 16.0;

fn chain() -> ChainSpec {
    ChainSpec { grains: GRAINS, impulse: 0.1, impurities: Impurities::NONE, ..ChainSpec::default() }
}

/// The probe's velocity in a column with `impurities`, sampled every 0.01 to `T_END`.
fn simulate(impurities: Impurities) -> (Vec<f64>, Vec<f64>) {
    simulate_column(ChainSpec { impurities, ..chain() })
}

/// The probe's velocity in the column `spec`, sampled every 0.01 to `T_END`.
fn simulate_column(spec: ChainSpec) -> (Vec<f64>, Vec<f64>) {
    let r = Ensemble::of_chains(vec![spec])
        .t_end(T_END)
        .probes(&[PROBE])
        .backend(gchain::BackendChoice::Cpu)
        .run()
        .unwrap();
    (r.t.clone(), r.v.series(0, 0).to_vec())
}

fn noisy(v: &[f64], sigma: f64, seed: u64) -> Vec<f64> {
    let mut rng = StdRng::seed_from_u64(seed);
    let normal = Normal::new(0.0, sigma).unwrap();
    v.iter().map(|x| x + normal.sample(&mut rng)).collect()
}

fn search(count: usize) -> Locate {
    Locate {
        chain: chain(),
        probe: PROBE,
        depth_range: (PROBE + 2, GRAINS - 1),
        mass_range: (0.01, 10.0),
        count_range: (count, count),
        integration: Integration::default(),
        coarse_step: 0,
    }
}

/// A record of a block of `count` grains of `mass` at `depth`, and its noise level.
fn record(depth: usize, count: usize, mass: f64, seed: u64) -> (Record, f64) {
    let (t, v) = simulate(Impurities { count, mass, depth });
    let (_, clean) = simulate(Impurities::NONE);
    let peak = v.iter().zip(&clean).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    let sigma = 0.02 * peak;
    (Record::new(t, noisy(&v, sigma, seed)).unwrap(), sigma)
}

#[test]
fn a_light_block_and_a_heavy_grain_are_found_within_two_grains_and_ten_percent_inside_their_intervals() {
    for (depth, count, mass) in [(150, 3, 0.23), (220, 1, 2.5)] {
        let (rec, sigma) = record(depth, count, mass, 7);
        let found = search(count).run(&rec, &Backend::Cpu, &Silent, None).unwrap();
        let case = format!("block of {count} x {mass} at {depth}: {found:?}");
        assert!(found.detected, "{case}");
        assert!(found.depth.abs_diff(depth) <= 2, "{case}");
        assert!((found.mass / mass - 1.0).abs() < 0.1, "{case}");
        assert!(found.depth_interval[0] <= depth && depth <= found.depth_interval[1], "{case}");
        assert!(found.mass_interval[0] <= mass && mass <= found.mass_interval[1], "{case}");
        // The quiet part holds noise alone: its estimate is the noise put in, to the
        // sampling error of a few hundred samples.
        assert!((found.noise / sigma - 1.0).abs() < 0.2, "{case}: noise {} vs {sigma}", found.noise);
        assert!((found.misfit * (found.noise / found.noise_fit).powi(2) - 1.0).abs() < 1e-9);
    }
}

#[test]
fn a_record_without_noise_is_located_to_its_digits_not_lost_to_a_zero_noise() {
    // A simulated record matches the clean column exactly before any reflection, so its
    // quiet part measures no noise; the floor (a billionth of the peak) keeps chi2 finite.
    let (t, v) = simulate(Impurities { count: 3, mass: 0.23, depth: 150 });
    let peak = v.iter().fold(0.0, |m: f64, x| m.max(x.abs()));
    let found = search(3).run(&Record::new(t, v).unwrap(), &Backend::Cpu, &Silent, None).unwrap();
    assert!(found.detected && found.depth == 150 && found.depth_interval == [150, 150], "{found:?}");
    assert!((found.mass / 0.23 - 1.0).abs() < 1e-6, "{found:?}");
    assert!(found.mass_interval[0] <= 0.23 && 0.23 <= found.mass_interval[1], "{found:?}");
    assert_eq!(found.noise, gchain::experiment::locate::NOISE_FLOOR * peak);
    assert!(found.misfit.is_finite() && found.misfit_clean.is_finite(), "{found:?}");
}

#[test]
fn a_clean_column_is_not_reported_as_holding_an_impurity() {
    // The noise of the light block's case, on a column without impurities.
    let (_, sigma) = record(150, 3, 0.23, 7);
    let (t, clean) = simulate(Impurities::NONE);
    for seed in [1, 2, 3] {
        let rec = Record::new(t.clone(), noisy(&clean, sigma, seed)).unwrap();
        let found = search(3).run(&rec, &Backend::Cpu, &Silent, None).unwrap();
        assert!(!found.detected, "seed {seed}: {found:?}");
        assert!(found.delta_chi2 < gchain::experiment::locate::DETECTION_THRESHOLD);
    }
}

fn gchain_locate(dir: &std::path::Path, record: &str, extra: &[&str]) -> std::process::Output {
    std::fs::create_dir_all(dir).unwrap();
    let file = dir.join("record.csv");
    std::fs::write(&file, record).unwrap();
    Command::new(env!("CARGO_BIN_EXE_gchain"))
        .args(["locate", "--backend", "cpu", "--grains", "300", "--measured"])
        .arg(&file)
        .args(extra)
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .unwrap()
}

/// A record file's text: `t,v` rows.
fn record_text(t: &[f64], v: &[f64]) -> String {
    std::iter::once("t,v\n".to_string()).chain(t.iter().zip(v).map(|(t, v)| format!("{t},{v}\n"))).collect()
}

#[test]
fn a_block_in_a_precompressed_damped_tapered_horizontal_column_is_found_from_the_command_line() {
    // The column's general-chain flags describe it to the search as they do to run: no
    // gravity, a precompression F0 = 100 (linear sound speed about 47 grains per unit time),
    // hertz dampers and a slight taper. Noise of 2% of the reflected peak, as above.
    let column = ChainSpec {
        gravity: 0.0,
        precompression: 100.0,
        damping: Damping { coefficient: 1e-4, law: DampingLaw::Hertz, drag: 0.0 },
        profile: Profile { taper: 1e-4, ..Profile::default() },
        ..chain()
    };
    let (depth, count, mass) = (150, 3, 0.23);
    let (t, v) =
        simulate_column(ChainSpec { impurities: Impurities { count, mass, depth }, ..column.clone() });
    let (_, clean) = simulate_column(column);
    let peak = v.iter().zip(&clean).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    let (_guard, dir) = common::scratch("locate-general");
    let flags = "--probe 30 --impurity-count 3 --gravity 0 --precompression 100 --damping 1e-4 --taper 1e-4";
    let args: Vec<&str> = flags.split_whitespace().collect();
    let record = record_text(&t, &noisy(&v, 0.02 * peak, 7));
    let o = gchain_locate(&dir, &record, &args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let found: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("out").join("locate.json")).unwrap()).unwrap();
    let case = format!("block of {count} x {mass} at {depth}: {found}");
    assert_eq!(found["detected"], true, "{case}");
    assert!(found["depth"].as_u64().unwrap().abs_diff(depth as u64) <= 2, "{case}");
    assert!((found["mass"].as_f64().unwrap() / mass - 1.0).abs() < 0.1, "{case}");
    let noise = |found: &serde_json::Value| found["noise"].as_f64().unwrap() / (0.02 * peak);
    assert!((noise(&found) - 1.0).abs() < 0.2, "the clean model is the column's: {case}");
    // The same record read as the paper's column (gravity, no dampers): its clean model
    // misses the incident pulse by more than the pulse's own size, so the record is refused
    // as another column's rather than searched. The flags reached the model.
    let plain = ["--probe", "30", "--impurity-count", "3", "--depth-range", "40:290"];
    let o = gchain_locate(&dir.join("plain"), &record, &plain);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("invalid measured") && err.contains("it is not a record of this column"), "{err}");
    assert!(!dir.join("plain").join("out").join("locate.json").exists());
}

#[test]
fn models_that_miss_a_record_by_more_than_its_noise_are_warned_of() {
    // A record without noise, searched with f32 models: their rounding, not the record's
    // noise, decides the fit, and the intervals would claim more than the record holds.
    // With noise of 1e-4 (well above that rounding) there is nothing to warn of.
    let (t, v) = simulate(Impurities { count: 3, mass: 0.23, depth: 150 });
    let (_guard, dir) = common::scratch("locate-misfit");
    let flags = ["--probe", "30", "--impurity-count", "3", "--depth-range", "140:160", "--precision", "f32"];
    for (sub, record, warned) in [("exact", v.clone(), true), ("noisy", noisy(&v, 1e-4, 7), false)] {
        let o = gchain_locate(&dir.join(sub), &record_text(&t, &record), &flags);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{err}");
        assert_eq!(err.contains("the models miss the record by more than its noise"), warned, "{sub}: {err}");
    }
}

#[test]
fn bad_records_and_searches_are_refused_with_the_parameter_and_the_fix() {
    let (_guard, dir) = common::scratch("locate-bad");
    let good: String = std::iter::once("t,v\n".to_string())
        .chain((0..=1600).map(|k| format!("{},{}\n", k as f64 * 0.01, if k == 1 { 1e-3 } else { 0.0 })))
        .collect();
    let cases: Vec<(String, Vec<&str>, &str)> = vec![
        (good.replace("t,v", "time,v"), vec!["--probe", "30"], "the header is \"time,v\"; write `t,v`"),
        (good.replace("\n0.5,0\n", "\n0.505,0\n"), vec!["--probe", "30"], "not uniformly spaced"),
        (good.replace("\n0.5,0\n", "\n0.5,NaN\n"), vec!["--probe", "30"], "is not a finite number"),
        (good.replace("\n0.5,0\n", "\n0.5,fast\n"), vec!["--probe", "30"], "\"fast\" is not a number"),
        (good.replacen("0,0\n", "0.1,0\n", 1), vec!["--probe", "30"], "must start at t = 0"),
        (
            good.lines().take(500).map(|l| format!("{l}\n")).collect(),
            vec!["--probe", "30"],
            "before a reflection from depth",
        ),
        (
            good.lines().map(|l| format!("{}\n", l.replace("0.01,0.001", "0.01,0"))).collect(),
            vec!["--probe", "30"],
            "every velocity is zero: the probe never moved",
        ),
        (good.clone(), vec!["--probe", "30"], "it is not a record of this column"),
        (good.clone(), vec!["--probe", "400"], "invalid probe"),
        (
            good.clone(),
            vec!["--probe", "30", "--dt", "0.003"],
            "the record's spacing 0.01 is not a whole multiple of the model step dt = 0.003",
        ),
        (good.clone(), vec!["--probe", "30", "--depth-range", "200:100"], "invalid depth-range"),
        (good.clone(), vec!["--probe", "30", "--mass-range", "1:0.5"], "invalid mass-range"),
        (good.clone(), vec!["--probe", "30", "--count-range", "3:1"], "invalid count-range"),
        (good.clone(), vec!["--probe", "30", "--depth-range", "31:200"], "reaches the probe"),
        (good.clone(), vec!["--probe", "30", "--gravity", "0"], "invalid gravity"),
        (
            good.clone(),
            vec!["--probe", "30", "--damping", "1e-4,2e-4"],
            "locate takes one value of --damping",
        ),
        (good.clone(), vec!["--probe", "30", "--kick", "1:0.1"], "invalid kick"),
        (good.clone(), vec!["--probe", "30", "--impurity-block", "200:1:2"], "invalid impurity-block"),
        (good.clone(), vec!["--probe", "30", "--damping", "-1"], "invalid damping"),
        (good.clone(), vec!["--probe", "30", "--taper", "1.5"], "invalid taper"),
        (
            good.clone(),
            vec!["--probe", "30", "--drive", "top:force:sine:1e-3:100"],
            "a record sampled every 0.01 with model steps of 0.001 cannot resolve; give a record sampled every 5.0e-3 or less",
        ),
    ];
    for (k, (text, extra, needle)) in cases.iter().enumerate() {
        let o = gchain_locate(&dir.join(k.to_string()), text, extra);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "case {k} ({needle}): {err}");
        assert!(err.contains(needle), "case {k}: expected {needle:?} in {err}");
        assert_eq!(err.matches("invalid ").count(), 1, "case {k}: the parameter is named once: {err}");
        assert!(!dir.join(k.to_string()).join("out").join("locate.json").exists());
    }
    let o = Command::new(env!("CARGO_BIN_EXE_gchain"))
        .args(["locate", "--probe", "30", "--measured", "/nonexistent/record.csv"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn a_search_cut_short_continues_from_its_log_to_the_same_answer() {
    let (_guard, dir) = common::scratch("locate-durable");
    let (rec, _) = record(150, 3, 0.23, 7);
    let whole = search(3).run_in(&rec, &Backend::Cpu, &Silent, &dir, false, None).unwrap();
    let log = dir.join("results.jsonl");
    let lines: Vec<String> = std::fs::read_to_string(&log).unwrap().lines().map(String::from).collect();
    assert_eq!(lines.len(), whole.candidates.len());
    // A crash after a third of the candidates, the last line torn.
    let kept = lines.len() / 3;
    let mut cut: String = lines[..kept].iter().map(|l| format!("{l}\n")).collect();
    cut.push_str(&lines[kept][..lines[kept].len() / 2]);
    std::fs::write(&log, cut).unwrap();
    let resumed = search(3).run_in(&rec, &Backend::Cpu, &Silent, &dir, true, None).unwrap();
    assert_eq!(
        (
            resumed.depth,
            resumed.mass,
            resumed.depth_interval,
            resumed.mass_interval,
            resumed.candidates.len()
        ),
        (whole.depth, whole.mass, whole.depth_interval, whole.mass_interval, whole.candidates.len())
    );
    assert_eq!(std::fs::read_to_string(&log).unwrap().lines().count(), lines.len());
    // Another record in the same folder is refused.
    let (other, _) = record(150, 3, 0.23, 8);
    let err = search(3).run_in(&other, &Backend::Cpu, &Silent, &dir, false, None).unwrap_err().to_string();
    assert!(err.contains("another configuration"), "{err}");
}

#[test]
fn a_search_reports_how_far_its_batch_of_candidates_has_come_while_it_runs() {
    // The first round of 612 candidates runs in batches of 256, about a second each.
    let (t, v) = simulate(Impurities { count: 3, mass: 0.3, depth: 150 });
    let reports = common::Reports::default();
    search(3).run(&Record::new(t, v).unwrap(), &Backend::Cpu, &reports, None).unwrap();
    let (rounds, parts) = (reports.starts.into_inner().unwrap(), reports.parts.into_inner().unwrap());
    println!("rounds {rounds:?}, parts {parts:?}");
    assert!(parts.len() >= 2, "batches of a second report while they run: {parts:?}");
    assert!(parts.iter().all(|&(items, share)| items <= 256 && share > 0.0 && share <= 1.0), "{parts:?}");
}
