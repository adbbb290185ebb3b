//! Files: every result file is written to a temporary name, synced and renamed into
//! place, so a crash never leaves a half-written file under a final name. CSV files
//! hold one header line, then data in long format; the large tables can be Parquet
//! instead ([`Format`], [`parquet`]). [`run`] writes an ensemble's
//! [`crate::ensemble::Results`]; the experiments write their tables through
//! [`write_rows`].

pub mod parquet;
pub mod run;

use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::Path;

use serde::Serialize;

use crate::error::{Error, Result};

pub use run::write_run;

/// How the large tables (probe series, snapshots, energy) are written.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    /// `NAME.csv`: a header line, then data in long format.
    #[default]
    Csv,
    /// `NAME.parquet`: the same columns, typed ([`parquet`]).
    Parquet,
}

impl Format {
    /// The file `name` (without extension) in this format, in `dir`.
    pub fn path(self, dir: &Path, name: &str) -> std::path::PathBuf {
        dir.join(format!("{name}.{}", self.extension()))
    }

    pub fn extension(self) -> &'static str {
        match self {
            Format::Csv => "csv",
            Format::Parquet => "parquet",
        }
    }
}

/// Checks that `dir` can be created and written, before any work starts.
pub fn prepare_dir(dir: &Path) -> Result<()> {
    if dir.exists() && !dir.is_dir() {
        return Err(Error::invalid(
            "out",
            format!(
                "{} is a file, not a folder; choose another --out (a folder is made if missing)",
                dir.display()
            ),
        ));
    }
    fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let probe = dir.join(".gchain-write-test");
    File::create(&probe).and_then(|mut f| f.write_all(b"ok")).map_err(|e| Error::io(&probe, e))?;
    fs::remove_file(&probe).map_err(|e| Error::io(&probe, e))?;
    Ok(())
}

/// Makes the folder `path` is to be written in, where it is missing (`gchain bench --out
/// new/table.csv`).
fn make_parent(path: &Path) -> Result<()> {
    match path.parent().filter(|d| !d.as_os_str().is_empty()) {
        Some(dir) => fs::create_dir_all(dir).map_err(|e| Error::io(dir, e)),
        None => Ok(()),
    }
}

/// Writes `path` through `fill`, atomically, making its folder where it is missing.
pub fn write_atomically(path: &Path, fill: impl FnOnce(&mut BufWriter<File>) -> Result<()>) -> Result<()> {
    make_parent(path)?;
    let tmp = path.with_extension("tmp");
    let file = File::create(&tmp).map_err(|e| Error::io(&tmp, e))?;
    let mut w = BufWriter::new(file);
    fill(&mut w)?;
    let file = w.into_inner().map_err(|e| Error::io(&tmp, e.into_error()))?;
    file.sync_all().map_err(|e| Error::io(&tmp, e))?;
    fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}

fn csv_err(path: &Path) -> impl Fn(csv::Error) -> Error + '_ {
    move |e| Error::Csv { path: path.to_path_buf(), source: e }
}

/// Writes a CSV file with `header` and the records `rows` writes, atomically.
pub fn write_csv(
    path: &Path,
    header: &[&str],
    rows: impl FnOnce(&mut csv::Writer<&mut BufWriter<File>>) -> csv::Result<()>,
) -> Result<()> {
    write_atomically(path, |w| {
        let mut out = csv::Writer::from_writer(w);
        out.write_record(header).map_err(csv_err(path))?;
        rows(&mut out).map_err(csv_err(path))?;
        out.flush().map_err(|e| Error::io(path, e))
    })
}

/// Appends the records `rows` writes to the CSV file `path`, with `header` first when the
/// file is new, and syncs them: for logs of measurements that grow over sessions. Makes
/// the folder where it is missing, as [`write_atomically`] does.
pub fn append_csv(
    path: &Path,
    header: &[&str],
    rows: impl FnOnce(&mut csv::Writer<&mut File>) -> csv::Result<()>,
) -> Result<()> {
    make_parent(path)?;
    let new = !path.exists();
    let mut file =
        fs::OpenOptions::new().create(true).append(true).open(path).map_err(|e| Error::io(path, e))?;
    {
        let mut out = csv::WriterBuilder::new().has_headers(false).from_writer(&mut file);
        if new {
            out.write_record(header).map_err(csv_err(path))?;
        }
        rows(&mut out).map_err(csv_err(path))?;
        out.flush().map_err(|e| Error::io(path, e))?;
    }
    file.sync_data().map_err(|e| Error::io(path, e))
}

/// Writes serde rows as CSV, the header from their field names, atomically.
pub fn write_rows<'a, R: Serialize + Default + 'a>(
    path: &Path,
    rows: impl IntoIterator<Item = &'a R>,
) -> Result<()> {
    write_atomically(path, |w| {
        let mut out = csv::Writer::from_writer(w);
        let mut empty = true;
        for r in rows {
            out.serialize(r).map_err(csv_err(path))?;
            empty = false;
        }
        if empty {
            // The writer takes the header from the first row; a table of none still has one.
            out.write_record(&header_of::<R>()?).map_err(csv_err(path))?;
        }
        out.flush().map_err(|e| Error::io(path, e))
    })
}

/// The CSV header serde gives rows of `R` (their field names), as [`write_rows`] writes
/// it and [`read_rows`] expects it.
pub fn header_of<R: Serialize + Default>() -> Result<csv::StringRecord> {
    let in_memory = Path::new("(in memory)");
    let mut w = csv::Writer::from_writer(Vec::new());
    w.serialize(R::default()).map_err(csv_err(in_memory))?;
    let text = w.into_inner().map_err(|e| Error::io(in_memory, e.into_error()))?;
    csv::Reader::from_reader(text.as_slice()).headers().cloned().map_err(csv_err(in_memory))
}

/// Reads serde rows from a CSV file with a header, the table that [`write_rows`] writes
/// for rows of `R` and that `writer` (the command, for the message) makes. A file that
/// cannot be read is an I/O error; one without the table's columns, or with a cell that
/// is not its column's, is invalid input `key`.
pub fn read_rows<R: serde::de::DeserializeOwned + Serialize + Default>(
    path: &Path,
    key: &str,
    writer: &str,
) -> Result<Vec<R>> {
    let mut reader = csv::Reader::from_path(path).map_err(csv_err(path))?;
    let header = reader.headers().map_err(csv_err(path))?.clone();
    let missing: Vec<String> = header_of::<R>()?
        .iter()
        .filter(|name| !header.iter().any(|h| h == *name))
        .map(String::from)
        .collect();
    if !missing.is_empty() {
        return Err(Error::invalid(
            key,
            format!(
                "{} is not a table of {writer}: it lacks the column(s) {}; give a file that {writer} wrote",
                path.display(),
                missing.join(", ")
            ),
        ));
    }
    reader.deserialize().collect::<std::result::Result<Vec<R>, _>>().map_err(|e| {
        // A cell that is not its column's, named by line and column.
        let cell = match e.kind() {
            csv::ErrorKind::Deserialize { pos, err } => {
                let column = err.field().and_then(|i| header.get(i as usize)).unwrap_or("?");
                let line = pos.as_ref().map_or(0, csv::Position::line);
                Some(format!("line {line}, column {column}: {}", err.kind()))
            }
            _ => None,
        };
        Error::invalid(key, format!("{}: {}", path.display(), cell.unwrap_or_else(|| e.to_string())))
    })
}

/// Writes `value` as pretty JSON with a final newline, atomically.
pub fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    write_atomically(path, |w| {
        serde_json::to_writer_pretty(&mut *w, value).map_err(|e| Error::io(path, e.into()))?;
        w.write_all(b"\n").map_err(|e| Error::io(path, e))
    })
}
