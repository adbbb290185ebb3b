//! `gchain reproduce`: the seed paper's measurements, figures and a report, in one folder.
//!
//! Sweeps (full / `--quick`):
//! - d = 100 and d = 200, d_imp = 300..1100 (step 100 / 200), v_i over 0.01..20
//!   (18 / 7 values), twin separation: ratios, fits, Figs. 2, 3, 5;
//! - d = 200, v_i = 4 and 6, d_imp = 600..2000 (step 50 / 100), raw separation: Fig. 6;
//! - d = 100, v_i = 0.1, d_imp = 600, 800, 1000, 1100, twin: Fig. 7;
//! - the default chain with four snapshots: Fig. 1; d_imp = 300, d = 200, v_i = 15: Fig. 4.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::backend::{Backend, BackendChoice, Chosen};
use crate::ensemble::Ensemble;
use crate::error::{Error, Result};
use crate::experiment::figures::{figure, Mark, Panel, Series};
use crate::experiment::files::{write_fits, write_sweep_table};
use crate::experiment::fit::{fit, ratio_of, FitRow, Fits};
use crate::experiment::scatter::{ScatterRow, Separation};
use crate::experiment::sweep::{ScatterTable, Sweep};
use crate::io::Format;
use crate::model::ChainSpec;
use crate::simulate::{Integration, Observation, RunPlan};

/// What to reproduce and how.
#[derive(Clone, Debug)]
pub struct Reproduction {
    pub quick: bool,
    pub integration: Integration,
    pub out: PathBuf,
    /// Of the probe series behind each sweep's rows.
    pub format: Format,
}

impl Reproduction {
    /// Opens the backend for `choice`, checked against the reproduction's longest and
    /// strongest chains.
    pub fn choose_backend(&self, choice: BackendChoice, adapter: Option<&str>) -> Result<Chosen> {
        let hardest = Sweep {
            impulse: vec![20.0],
            probe_distance: vec![100, 200],
            impurity_depth: vec![300, 2000],
            integration: self.integration.clone(),
            ..Sweep::default()
        };
        hardest.choose_backend(choice, adapter)
    }
}

/// Smallest depth of the second set of fits: the paper fits where "d_imp is large enough".
pub const DEEP_FIT_FROM: usize = 600;

fn impulses(quick: bool) -> Vec<f64> {
    if quick {
        vec![0.01, 0.1, 1.0, 3.0, 5.0, 10.0, 15.0]
    } else {
        vec![0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 10.0, 12.0, 15.0, 20.0]
    }
}

fn run_sweep(sweep: &Sweep, backend: &Backend, dir: &Path, format: Format) -> Result<ScatterTable> {
    let out = sweep.run(backend, None)?;
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    write_sweep_table(dir, &out, format)?;
    Ok(out)
}

/// Ratios of `rows` at (d, v_i) against depth in log-log, each with its fitted power law.
pub fn ratio_panel(
    title: &str,
    rows: &[ScatterRow],
    fits: &Fits,
    d: usize,
    v_i: f64,
    ratios: &[(&str, &str)],
) -> Panel {
    let mut panel =
        Panel::new(title, "impurity depth d_imp [grains]", "reflection ratio |v_ref / v_inc|").log_log();
    for &(ratio, name) in ratios {
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| r.d == d && r.v_i == v_i && !r.flags.contains("overlap"))
            .filter_map(|r| ratio_of(r, ratio).map(|y| (r.d_imp as f64, y)))
            .collect();
        panel = panel.with(Series::new(name, pts, Mark::Points));
        if let Some(f) = fits.find(ratio, d, v_i) {
            let a = rows
                .iter()
                .filter(|r| r.d == d && r.v_i == v_i)
                .filter_map(|r| ratio_of(r, ratio).map(|y| y * (r.d_imp as f64).powf(f.beta)))
                .map(f64::ln)
                .sum::<f64>()
                / f.points as f64;
            let line = [f.d_imp_min, f.d_imp_max].iter().map(|&x| (x, a.exp() * x.powf(-f.beta))).collect();
            panel = panel.with(Series::new(
                format!("fit: beta = {:.3} +- {:.3}", f.beta, f.beta_error),
                line,
                Mark::Line,
            ));
        }
    }
    panel
}

fn beta_panel(title: &str, fits: &Fits, deep_fits: &Fits, ratio: &str, ds: &[usize], symbol: &str) -> Panel {
    let mut panel =
        Panel::new(title, "impulse v_i [program velocity units] (log)", format!("exponent {symbol}"));
    panel.log_x = true;
    panel.legend_upper_left = true;
    for &d in ds {
        for (table, range) in
            [(fits, "300 <= d_imp <= 1100".to_string()), (deep_fits, format!("d_imp >= {DEEP_FIT_FROM}"))]
        {
            let pts: Vec<(f64, f64)> =
                table.rows.iter().filter(|f| f.ratio == ratio && f.d == d).map(|f| (f.v_i, f.beta)).collect();
            panel = panel.with(Series::new(format!("d = {d}, fit over {range}"), pts, Mark::LineAndPoints));
        }
    }
    panel
}

fn series_panel(title: &str, out: &ScatterTable, i: usize, show_twin: bool) -> Panel {
    let s = &out.series[i];
    let mut panel = Panel::new(title, "time t [program time units]", "probe velocity v_n [program units]");
    panel.legend_upper_left = true;
    if let (true, Some(tw)) = (show_twin, &s.twin) {
        panel = panel.with(Series::new(
            "impurity-free twin (incident alone)",
            s.times.iter().cloned().zip(tw.iter().cloned()).collect(),
            Mark::Line,
        ));
    }
    panel.with(Series::new(
        "with impurities",
        s.times.iter().cloned().zip(s.with_impurities.iter().cloned()).collect(),
        Mark::Line,
    ))
}

/// Runs everything into `r.out`; returns the files written.
pub fn reproduce(r: &Reproduction, backend: &Backend) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(&r.out).map_err(|e| Error::io(&r.out, e))?;
    let measured = measure(r, backend)?;
    let mut files = draw(r, &measured)?;
    let path = r.out.join("report.md");
    std::fs::write(&path, report(r, &measured)).map_err(|e| Error::io(&path, e))?;
    files.push(path);
    Ok(files)
}

/// Runs every sweep of the reproduction into its folder, and the Fig. 1 chain.
fn measure(r: &Reproduction, backend: &Backend) -> Result<Measured> {
    let dir = &r.out;
    let base = Sweep { integration: r.integration.clone(), ..Sweep::default() };
    let step = if r.quick { 200 } else { 100 };

    // Figs. 2, 3, 5: twin sweeps at d = 100 and 200.
    let main_sweep = Sweep {
        impurity_depth: (300..=1100).step_by(step).collect(),
        probe_distance: vec![100, 200],
        impulse: impulses(r.quick),
        ..base.clone()
    };
    let main = run_sweep(&main_sweep, backend, &dir.join("sweep-ratios"), r.format)?;
    let fits = fit(&main, 0);
    write_fits(&dir.join("sweep-ratios").join("fit.csv"), &fits)?;
    let deep_fits = fit(&main, DEEP_FIT_FROM);
    write_fits(&dir.join("sweep-ratios").join(format!("fit-from-{DEEP_FIT_FROM}.csv")), &deep_fits)?;

    // Fig. 6: raw method at large depth.
    let raw_step = if r.quick { 100 } else { 50 };
    let raw_sweep = Sweep {
        impurity_depth: (600..=2000).step_by(raw_step).collect(),
        probe_distance: vec![200],
        impulse: vec![4.0, 6.0],
        separation: Separation::Raw,
        ..base.clone()
    };
    let raw = run_sweep(&raw_sweep, backend, &dir.join("sweep-raw"), r.format)?;
    let raw_twin_sweep = Sweep { separation: Separation::Twin, ..raw_sweep.clone() };
    let raw_twin = run_sweep(&raw_twin_sweep, backend, &dir.join("sweep-raw-twin"), r.format)?;

    // Fig. 7: overlapping incident tail and reflection at d = 100.
    let fig7_depths = vec![600, 800, 1000, 1100];
    let fig7_sweep = Sweep {
        impurity_depth: fig7_depths.clone(),
        probe_distance: vec![100],
        impulse: vec![0.1],
        ..base.clone()
    };
    let fig7 = run_sweep(&fig7_sweep, backend, &dir.join("sweep-fig7"), r.format)?;

    // Fig. 4: a strong impulse.
    let fig4_sweep =
        Sweep { impurity_depth: vec![300], probe_distance: vec![200], impulse: vec![15.0], ..base.clone() };
    let fig4 = run_sweep(&fig4_sweep, backend, &dir.join("sweep-fig4"), r.format)?;

    // Fig. 1: snapshots of the default chain.
    let plan = RunPlan {
        integration: Integration { t_end: 16.0, ..r.integration.clone() },
        observation: Observation {
            probes: vec![300],
            sample_dt: 0.01,
            snapshot_times: vec![6.0, 10.0, 13.0, 16.0],
            energy_dt: None,
        },
    };
    let mut fig1 = Ensemble::of_chains(vec![ChainSpec::default()]).plan(plan).run_on(backend)?;
    let snapshots = fig1.chains.remove(0).snapshots;
    Ok(Measured { main, fits, deep_fits, raw, raw_twin, fig4, fig7, fig7_depths, snapshots })
}

/// Panel labels, in order.
const LABELS: [&str; 4] = ["(a)", "(b)", "(c)", "(d)"];

/// Draws the paper's figures from the measurements.
fn draw(r: &Reproduction, m: &Measured) -> Result<Vec<PathBuf>> {
    let figures = [
        ("fig1_snapshots", snapshot_panels(m)),
        (
            "fig2_ratios",
            vec![
                ratio_panel(
                    "Fig. 2(a): d = 200, v_i = 1",
                    &m.main.rows,
                    &m.fits,
                    200,
                    1.0,
                    &[("r11", "v_ref1/v_inc1"), ("r22", "v_ref2/v_inc2")],
                ),
                ratio_panel(
                    "Fig. 2(b): d = 200, v_i = 5",
                    &m.main.rows,
                    &m.fits,
                    200,
                    5.0,
                    &[("r21", "v_ref2/v_inc1")],
                ),
            ],
        ),
        (
            "fig3_beta",
            vec![beta_panel(
                "Fig. 3: exponent of v_ref2/v_inc2 vs v_i",
                &m.fits,
                &m.deep_fits,
                "r22",
                &[100, 200],
                "beta",
            )],
        ),
        (
            "fig5_beta_prime",
            vec![beta_panel(
                "Fig. 5: exponent of v_ref2/v_inc1 vs v_i",
                &m.fits,
                &m.deep_fits,
                "r21",
                &[200],
                "beta'",
            )],
        ),
        (
            "fig4_strong_impulse",
            vec![series_panel("Fig. 4: d_imp = 300, n = 100, v_i = 15", &m.fig4, 0, true)],
        ),
        ("fig6_raw_large_depth", raw_depth_panels(m)),
        ("fig7_overlap", overlap_panels(m)),
    ];
    let mut files = Vec::new();
    for (name, panels) in figures {
        files.extend(figure(&r.out.join(name), &panels)?);
    }
    Ok(files)
}

/// Fig. 1: the default chain's velocities at the snapshot times.
fn snapshot_panels(m: &Measured) -> Vec<Panel> {
    m.snapshots
        .iter()
        .zip(LABELS)
        .map(|((t, v), l)| {
            Panel::new(
                format!("Fig. 1{l}: t = {t}, impurities at 498-502, v_i = 0.1"),
                "grain number (depth)",
                "velocity v [program units]",
            )
            .with(Series::new(
                "",
                v.iter().enumerate().map(|(j, &x)| ((j + 1) as f64, x)).collect(),
                Mark::Line,
            ))
        })
        .collect()
}

/// Fig. 6: v_ref1/v_inc1 against the impurity depth, by the paper's raw method and the
/// twin's.
fn raw_depth_panels(m: &Measured) -> Vec<Panel> {
    [6.0, 4.0]
        .iter()
        .zip(["(a)", "(b)"])
        .map(|(&vi, l)| {
            let pts = |rows: &[ScatterRow]| -> Vec<(f64, f64)> {
                rows.iter()
                    .filter(|r| r.v_i == vi)
                    .filter_map(|r| r.r11.map(|y| (r.d_imp as f64, y)))
                    .collect()
            };
            Panel::new(
                format!("Fig. 6{l}: v_ref1/v_inc1, d = 200, v_i = {vi}"),
                "impurity depth d_imp [grains]",
                "v_ref1 / v_inc1",
            )
            .log_log()
            .with(Series::new("raw (paper's method)", pts(&m.raw.rows), Mark::LineAndPoints))
            .with(Series::new("twin", pts(&m.raw_twin.rows), Mark::LineAndPoints))
        })
        .collect()
}

/// Fig. 7: the probe records of the four overlap depths.
fn overlap_panels(m: &Measured) -> Vec<Panel> {
    (0..4)
        .map(|i| {
            series_panel(
                &format!("Fig. 7{}: d_imp = {}, n = d_imp - 100, v_i = 0.1", LABELS[i], m.fig7_depths[i]),
                &m.fig7,
                i,
                true,
            )
        })
        .collect()
}

fn fmt_fit(f: Option<&FitRow>) -> String {
    f.map(|f| format!("{:.3} +- {:.3}", f.beta, f.beta_error)).unwrap_or_else(|| "-".into())
}

/// Everything the figures and the report draw on.
struct Measured {
    main: ScatterTable,
    fits: Fits,
    deep_fits: Fits,
    raw: ScatterTable,
    raw_twin: ScatterTable,
    fig4: ScatterTable,
    fig7: ScatterTable,
    fig7_depths: Vec<usize>,
    /// `(time, v of every grain)` of the default chain.
    snapshots: Vec<(f64, Vec<f64>)>,
}

/// The report: the exponents and the ratios (Figs. 2, 3, 5), the strong impulse (Fig. 4),
/// the raw windows at large depth (Figs. 6, 7), then the snapshots (Fig. 1).
fn report(r: &Reproduction, m: &Measured) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# gchain reproduction of Xu, impulse scattering off light impurities\n");
    let _ = writeln!(
        s,
        "{} run, {} {} at dt = {}. Peaks: first and second extrema above 5% of the window's largest magnitude. \
         Ratios with the twin method unless stated. Every number here was measured by this run.\n",
        if r.quick { "Quick (`--quick`)" } else { "Full" },
        r.integration.method,
        r.integration.precision,
        r.integration.dt
    );
    report_exponents(&mut s, r, m);
    let _ = writeln!(s, "## Fig. 2: ratios against depth\n\n![Fig. 2](fig2_ratios.png)\n");
    report_strong_impulse(&mut s, &m.fig4);
    report_raw_windows(&mut s, m);
    let _ = writeln!(s, "\n## Fig. 1: snapshots\n\n![Fig. 1](fig1_snapshots.png)");
    s
}

/// Figs. 3 and 5: the fitted exponents over all depths and the deep ones, beside the
/// paper's, and the rows without a usable peak.
fn report_exponents(s: &mut String, r: &Reproduction, m: &Measured) {
    let _ = writeln!(s, "## Exponents (Figs. 3 and 5)\n");
    let _ = writeln!(s, "Paper: beta = 0.19 +- 0.01 (d = 100) and 0.23 +- 0.01 (d = 200) for small v_i; beta' ~ 0.2; beta peaks near v_i = 5 (d = 100) and 10 (d = 200).\n");
    for (table, range) in
        [(&m.fits, "all depths 300-1100".to_string()), (&m.deep_fits, format!("d_imp >= {DEEP_FIT_FROM}"))]
    {
        let _ = writeln!(s, "Fits over {range}:\n");
        let _ = writeln!(s, "| v_i | beta (r22), d = 100 | beta (r22), d = 200 | beta' (r21), d = 200 | beta (r11), d = 200 |");
        let _ = writeln!(s, "| --- | --- | --- | --- | --- |");
        for &v in &impulses(r.quick) {
            let _ = writeln!(
                s,
                "| {v} | {} | {} | {} | {} |",
                fmt_fit(table.find("r22", 100, v)),
                fmt_fit(table.find("r22", 200, v)),
                fmt_fit(table.find("r21", 200, v)),
                fmt_fit(table.find("r11", 200, v))
            );
        }
        let _ = writeln!(s);
    }
    let flagged: Vec<String> = m
        .main
        .rows
        .iter()
        .filter(|r| !r.flags.is_empty())
        .map(|r| format!("d = {}, v_i = {}, d_imp = {}: {}", r.d, r.v_i, r.d_imp, r.flags))
        .collect();
    let _ = writeln!(
        s,
        "\nRows without a usable peak ({}): {}\n",
        flagged.len(),
        if flagged.is_empty() { "none".into() } else { flagged.join("; ") }
    );
    let _ = writeln!(s, "![Fig. 3](fig3_beta.png) ![Fig. 5](fig5_beta_prime.png)\n");
}

/// Fig. 4: the peaks of the strong impulse against the paper's description.
fn report_strong_impulse(s: &mut String, fig4: &ScatterTable) {
    let Some(f4) = fig4.rows.first() else { return };
    let _ = writeln!(s, "## Fig. 4: a strong impulse (d_imp = 300, n = 100, v_i = 15)\n");
    let _ = writeln!(
        s,
        "Paper: incident peak near t = 2, reflected impulse within 9 < t < 10. gchain: incident leading peak {:.3} at t = {:.3}; \
         reflected first peak {:+.3} at t = {:.3}, second {:+.3} at t = {:.3}; incident second peak: {}.\n",
        f4.inc1.unwrap_or(f64::NAN),
        f4.inc1_t.unwrap_or(f64::NAN),
        f4.ref1.unwrap_or(f64::NAN),
        f4.ref1_t.unwrap_or(f64::NAN),
        f4.ref2.unwrap_or(f64::NAN),
        f4.ref2_t.unwrap_or(f64::NAN),
        f4.inc2.map(|v| format!("{v:+.3}")).unwrap_or_else(|| "below the noise threshold (the paper: no evident second peak)".into())
    );
    let _ = writeln!(s, "![Fig. 4](fig4_strong_impulse.png)\n");
}

/// Figs. 6 and 7: the raw method's windows at large depth against the twin's, and the
/// overlap series.
fn report_raw_windows(s: &mut String, m: &Measured) {
    let Measured { raw, raw_twin, fig7, .. } = m;
    let _ = writeln!(s, "## Figs. 6 and 7: raw windows at large depth\n");
    let overlaps = raw.rows.iter().filter(|r| r.flags.contains("overlap")).count();
    let _ = writeln!(
        s,
        "Raw method, d = 200, v_i = 4 and 6, d_imp = 600..2000: {overlaps} of {} rows flagged `overlap` (incident tail still \
         above the noise threshold where the reflection arrives). The twin method measures all {} of them; ratio r11 by \
         both methods is in Fig. 6.\n",
        raw.rows.len(),
        raw_twin.rows.iter().filter(|r| r.r11.is_some()).count()
    );
    let _ = writeln!(s, "| d_imp | v_i | raw r11 | raw flags | twin r11 |\n| --- | --- | --- | --- | --- |");
    for (a, b) in raw.rows.iter().zip(&raw_twin.rows) {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} |",
            a.d_imp,
            a.v_i,
            a.r11.map(|x| format!("{x:.4}")).unwrap_or("-".into()),
            a.flags,
            b.r11.map(|x| format!("{x:.4}")).unwrap_or("-".into())
        );
    }
    let _ = writeln!(s, "\n![Fig. 6](fig6_raw_large_depth.png)\n");
    let _ = writeln!(s, "Fig. 7 (d = 100, v_i = 0.1): probe series with and without impurities; where the twin's tail is still ringing when the reflection arrives, the paper's raw windows overlap.\n");
    for r in &fig7.rows {
        let _ = writeln!(
            s,
            "- d_imp = {}: reflected first peak {:+.3e} at t = {:.2} (estimated arrival {:.2}), r11 = {:.4}",
            r.d_imp,
            r.ref1.unwrap_or(f64::NAN),
            r.ref1_t.unwrap_or(f64::NAN),
            r.t_ref_estimate,
            r.r11.unwrap_or(f64::NAN)
        );
    }
    let _ = writeln!(s, "\n![Fig. 7](fig7_overlap.png)");
}
