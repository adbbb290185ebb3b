//! Files of the experiments: `scatter.csv` (one row per parameter set), `series.csv`
//! (`point,t,v,v_twin`: the probe series behind each row), `fit.csv`, and reading a
//! scatter.csv back for `gchain fit`.

use std::io::Write;
use std::path::Path;

use serde::Serialize;

use crate::error::{Error, Result};
use crate::experiment::fit::FitRow;
use crate::experiment::scatter::ScatterRow;
use crate::experiment::sweep::SweepOutput;
use crate::output::write_atomically;

fn csv_err(path: &Path) -> impl Fn(csv::Error) -> Error + '_ {
    move |e| Error::Csv { path: path.to_path_buf(), source: e }
}

/// Writes `rows` (any serde rows) as CSV with a header, atomically.
pub fn write_rows<R: Serialize>(path: &Path, rows: &[R]) -> Result<()> {
    write_atomically(path, |w| {
        let mut out = csv::Writer::from_writer(w);
        for r in rows {
            out.serialize(r).map_err(csv_err(path))?;
        }
        out.flush().map_err(|e| Error::io(path, e))
    })
}

/// scatter.csv and series.csv of a sweep.
pub fn write_sweep(dir: &Path, out: &SweepOutput) -> Result<Vec<std::path::PathBuf>> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let scatter = dir.join("scatter.csv");
    write_rows(&scatter, &out.rows)?;
    let series = dir.join("series.csv");
    write_atomically(&series, |w| {
        writeln!(w, "point,t,v,v_twin").map_err(|e| Error::io(&series, e))?;
        for (i, s) in out.series.iter().enumerate() {
            for (k, t) in s.times.iter().enumerate() {
                let twin = s.twin.as_ref().map(|tw| tw[k].to_string()).unwrap_or_default();
                writeln!(w, "{i},{t},{},{twin}", s.with_impurities[k]).map_err(|e| Error::io(&series, e))?;
            }
        }
        Ok(())
    })?;
    Ok(vec![scatter, series])
}

/// Reads a scatter.csv written by `gchain scatter`.
pub fn read_scatter(path: &Path) -> Result<Vec<ScatterRow>> {
    let mut reader = csv::Reader::from_path(path).map_err(csv_err(path))?;
    reader.deserialize().collect::<std::result::Result<Vec<ScatterRow>, _>>().map_err(csv_err(path))
}

pub fn write_fits(path: &Path, fits: &[FitRow]) -> Result<()> {
    write_rows(path, fits)
}
