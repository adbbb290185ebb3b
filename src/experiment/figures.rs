//! Figures drawn by the tool itself (plotters, PNG and SVG), with DejaVu Sans embedded in
//! the binary so no system fonts are needed.

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::error::{Error, Result};

/// Width and height of every PNG, in pixels.
pub const PNG_SIZE: (u32, u32) = (1000, 700);

static FONT: Once = Once::new();

fn register_font() {
    FONT.call_once(|| {
        for style in [FontStyle::Normal, FontStyle::Bold, FontStyle::Italic, FontStyle::Oblique] {
            plotters::style::register_font("sans-serif", style, dejavu::sans::regular())
                .unwrap_or_else(|_| panic!("the embedded DejaVu font is valid"));
        }
    });
}

/// How a series is drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Mark {
    Line,
    Points,
    LineAndPoints,
}

/// One curve of a panel.
#[derive(Clone, Debug)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub mark: Mark,
}

impl Series {
    pub fn new(label: impl Into<String>, points: Vec<(f64, f64)>, mark: Mark) -> Series {
        Series { label: label.into(), points, mark }
    }
}

/// One set of axes.
#[derive(Clone, Debug)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub log_x: bool,
    pub log_y: bool,
    /// Where the legend goes: upper left suits time series (quiet before the pulse).
    pub legend_upper_left: bool,
    pub series: Vec<Series>,
}

impl Panel {
    pub fn new(title: impl Into<String>, x_label: impl Into<String>, y_label: impl Into<String>) -> Panel {
        Panel {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            log_x: false,
            log_y: false,
            legend_upper_left: false,
            series: vec![],
        }
    }

    pub fn log_log(mut self) -> Panel {
        self.log_x = true;
        self.log_y = true;
        self
    }

    pub fn with(mut self, s: Series) -> Panel {
        self.series.push(s);
        self
    }

    /// `series`'s points in the panel's coordinates: log10 on a log axis, where only
    /// positive values can be drawn; non-finite points are left out.
    fn plotted(&self, series: &Series) -> Vec<(f64, f64)> {
        series
            .points
            .iter()
            .filter(|p| {
                p.0.is_finite() && p.1.is_finite() && (!self.log_x || p.0 > 0.0) && (!self.log_y || p.1 > 0.0)
            })
            .map(|&(x, y)| (if self.log_x { x.log10() } else { x }, if self.log_y { y.log10() } else { y }))
            .collect()
    }

    fn range(&self, axis: usize, log: bool) -> (f64, f64) {
        let vals =
            self.series.iter().flat_map(|s| s.points.iter().map(move |p| if axis == 0 { p.0 } else { p.1 }));
        let vals: Vec<f64> = vals.filter(|v| v.is_finite() && (!log || *v > 0.0)).collect();
        let lo = vals.iter().cloned().fold(f64::INFINITY, f64::min);
        let hi = vals.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        if !lo.is_finite() {
            return (0.1, 1.0);
        }
        if log {
            // Log axes are drawn as linear axes over log10 of the data.
            let (lo, hi) = (lo.log10(), hi.log10());
            let pad = if hi > lo { 0.05 * (hi - lo) } else { 0.1 };
            (lo - pad, hi + pad)
        } else {
            let pad = if hi > lo { 0.05 * (hi - lo) } else { lo.abs().max(1e-12) };
            (lo - pad, hi + pad)
        }
    }
}

/// A tick label: up to four significant digits, no trailing zeros.
fn tick(v: f64) -> String {
    if v.abs() < 1e-9 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        return format!("{v:.1e}");
    }
    let decimals = (3 - a.log10().floor() as i32).max(0) as usize;
    let s = format!("{v:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
) -> std::result::Result<(), String> {
    let (x0, x1) = panel.range(0, panel.log_x);
    let (y0, y1) = panel.range(1, panel.log_y);
    let mut builder = ChartBuilder::on(area);
    builder.caption(&panel.title, ("sans-serif", 22)).margin(12).x_label_area_size(48).y_label_area_size(80);
    let mut chart = builder.build_cartesian_2d(x0..x1, y0..y1).map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc(panel.x_label.as_str())
        .y_desc(panel.y_label.as_str())
        .label_style(("sans-serif", 15))
        .x_labels(10)
        .y_labels(8)
        .x_label_formatter(&|v| tick(if panel.log_x { 10f64.powf(*v) } else { *v }))
        .y_label_formatter(&|v| tick(if panel.log_y { 10f64.powf(*v) } else { *v }))
        .axis_desc_style(("sans-serif", 17))
        .draw()
        .map_err(|e| e.to_string())?;
    for (i, s) in panel.series.iter().enumerate() {
        let color = COLORS[i % COLORS.len()];
        let pts = panel.plotted(s);
        if matches!(s.mark, Mark::Line | Mark::LineAndPoints) {
            chart
                .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
                .map_err(|e| e.to_string())?
                .label(s.label.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
        }
        if matches!(s.mark, Mark::Points | Mark::LineAndPoints) {
            let series = chart
                .draw_series(pts.iter().map(|&p| Circle::new(p, 4, color.filled())))
                .map_err(|e| e.to_string())?;
            if s.mark == Mark::Points {
                series
                    .label(s.label.as_str())
                    .legend(move |(x, y)| Circle::new((x + 10, y), 4, color.filled()));
            }
        }
    }
    if panel.series.iter().any(|s| !s.label.is_empty()) {
        chart
            .configure_series_labels()
            .position(if panel.legend_upper_left {
                SeriesLabelPosition::UpperLeft
            } else {
                SeriesLabelPosition::UpperRight
            })
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 15))
            .draw()
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

fn draw_all<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    panels: &[Panel],
) -> std::result::Result<(), String> {
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let areas = root.split_evenly((panels.len(), 1));
    for (area, panel) in areas.iter().zip(panels) {
        draw_panel(area, panel)?;
    }
    root.present().map_err(|e| e.to_string())
}

/// Draws `panels` stacked vertically into `stem.png` and `stem.svg`; returns both paths.
pub fn figure(stem: &Path, panels: &[Panel]) -> Result<Vec<PathBuf>> {
    register_font();
    let (w, h) = PNG_SIZE;
    let height = if panels.len() > 1 { (h * panels.len() as u32 * 3 / 5).max(h) } else { h };
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    let fail = |path: &Path, e: String| Error::io(path, std::io::Error::other(e));
    draw_all(BitMapBackend::new(&png, (w, height)).into_drawing_area(), panels).map_err(|e| fail(&png, e))?;
    draw_all(SVGBackend::new(&svg, (w, height)).into_drawing_area(), panels).map_err(|e| fail(&svg, e))?;
    Ok(vec![png, svg])
}
