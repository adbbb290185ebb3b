//! Files of the experiments: `scatter.csv` (one row per parameter set),
//! `series/point-<index>.csv` or `.parquet` (`t,v,v_twin`: the probe series behind each row) and
//! `fit.csv`, written the same way by `scatter`, `merge` and `reproduce`; and a
//! scatter.csv read back for `gchain fit`.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::experiment::fit::Fits;
use crate::experiment::scatter::ScatterRow;
use crate::experiment::sweep::{PointSeries, ScatterTable};
use crate::io::parquet::{write_table, Column};
use crate::io::{read_rows, write_rows, Format};

/// Writes scatter.csv from rows in point order.
pub fn write_scatter<'a>(path: &Path, rows: impl Iterator<Item = &'a ScatterRow>) -> Result<()> {
    write_rows(path, rows)
}

/// Writes `dir/point-<index>.csv` (or `.parquet`) with the series behind one row.
pub fn write_point_series(dir: &Path, index: usize, s: &PointSeries, format: Format) -> Result<PathBuf> {
    let twin = match &s.twin {
        Some(tw) => tw.iter().map(|&x| Some(x)).collect(),
        None => vec![None; s.times.len()],
    };
    let columns = vec![
        Column::Real("t", s.times.clone()),
        Column::Real("v", s.with_impurities.clone()),
        Column::MaybeReal("v_twin", twin),
    ];
    write_table(dir, &format!("point-{index}"), [columns], format)
}

/// scatter.csv and series/ (in `format`) of a whole table into `dir`.
pub fn write_sweep_table(dir: &Path, table: &ScatterTable, format: Format) -> Result<Vec<PathBuf>> {
    let series = dir.join("series");
    std::fs::create_dir_all(&series).map_err(|e| Error::io(&series, e))?;
    let scatter = dir.join("scatter.csv");
    write_scatter(&scatter, table.rows.iter())?;
    for (i, s) in table.series.iter().enumerate() {
        write_point_series(&series, i, s, format)?;
    }
    Ok(vec![scatter, series])
}

/// Reads a scatter.csv written by `gchain scatter` (rows only, no series).
pub fn read_scatter(path: &Path) -> Result<ScatterTable> {
    Ok(ScatterTable { rows: read_rows(path, "scatter", "`gchain scatter`")?, series: Vec::new() })
}

pub fn write_fits(path: &Path, fits: &Fits) -> Result<()> {
    write_rows(path, &fits.rows)
}
