//! Files of the experiments: `scatter.csv` (one row per parameter set),
//! `series/point-<index>.csv` (`t,v,v_twin`: the probe series behind each row) and
//! `fit.csv`, written the same way by `scatter`, `merge` and `reproduce`; and a
//! scatter.csv read back for `gchain fit`.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::experiment::fit::Fits;
use crate::experiment::scatter::ScatterRow;
use crate::experiment::sweep::{PointSeries, ScatterTable};
use crate::io::{read_rows, write_atomically, write_rows};

/// Writes scatter.csv from rows in point order.
pub fn write_scatter<'a>(path: &Path, rows: impl Iterator<Item = &'a ScatterRow>) -> Result<()> {
    write_rows(path, &rows.collect::<Vec<_>>())
}

/// Writes `dir/point-<index>.csv` with the series behind one row.
pub fn write_point_series(dir: &Path, index: usize, s: &PointSeries) -> Result<()> {
    let path = dir.join(format!("point-{index}.csv"));
    write_atomically(&path, |w| {
        writeln!(w, "t,v,v_twin").map_err(|e| Error::io(&path, e))?;
        for (k, t) in s.times.iter().enumerate() {
            let twin = s.twin.as_ref().map(|tw| tw[k].to_string()).unwrap_or_default();
            writeln!(w, "{t},{},{twin}", s.with_impurities[k]).map_err(|e| Error::io(&path, e))?;
        }
        Ok(())
    })
}

/// scatter.csv and series/ of a whole table into `dir`.
pub fn write_table(dir: &Path, table: &ScatterTable) -> Result<Vec<PathBuf>> {
    let series = dir.join("series");
    std::fs::create_dir_all(&series).map_err(|e| Error::io(&series, e))?;
    let scatter = dir.join("scatter.csv");
    write_scatter(&scatter, table.rows.iter())?;
    for (i, s) in table.series.iter().enumerate() {
        write_point_series(&series, i, s)?;
    }
    Ok(vec![scatter, series])
}

/// Reads a scatter.csv written by `gchain scatter` (rows only, no series).
pub fn read_scatter(path: &Path) -> Result<ScatterTable> {
    Ok(ScatterTable { rows: read_rows(path)?, series: Vec::new() })
}

pub fn write_fits(path: &Path, fits: &Fits) -> Result<()> {
    write_rows(path, &fits.rows)
}
