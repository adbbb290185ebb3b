//! Parquet tables: the same columns as the CSV files, with typed values (whole numbers as
//! UInt64, reals as Float64 with nulls where a value was not measured, names as Utf8),
//! Snappy-compressed, written atomically. pandas, polars and pyarrow read them as they are.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::{ArrayRef, BooleanArray, Float64Array, RecordBatch, StringArray, UInt64Array};
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;

use crate::error::{Error, Result};
use crate::io::{write_atomically, write_csv, Format};

/// One named column of a table.
pub enum Column {
    Whole(&'static str, Vec<u64>),
    Real(&'static str, Vec<f64>),
    /// Reals that may be missing (null).
    MaybeReal(&'static str, Vec<Option<f64>>),
    Text(&'static str, Vec<String>),
    Flag(&'static str, Vec<bool>),
}

impl Column {
    fn named(self) -> (&'static str, ArrayRef) {
        match self {
            Column::Whole(n, v) => (n, Arc::new(UInt64Array::from(v))),
            Column::Real(n, v) => (n, Arc::new(Float64Array::from(v))),
            Column::MaybeReal(n, v) => (n, Arc::new(Float64Array::from(v))),
            Column::Text(n, v) => (n, Arc::new(StringArray::from(v))),
            Column::Flag(n, v) => (n, Arc::new(BooleanArray::from(v))),
        }
    }
}

impl Column {
    pub fn name(&self) -> &'static str {
        match self {
            Column::Whole(n, _)
            | Column::Real(n, _)
            | Column::MaybeReal(n, _)
            | Column::Text(n, _)
            | Column::Flag(n, _) => n,
        }
    }

    pub fn len(&self) -> usize {
        match self {
            Column::Whole(_, v) => v.len(),
            Column::Real(_, v) => v.len(),
            Column::MaybeReal(_, v) => v.len(),
            Column::Text(_, v) => v.len(),
            Column::Flag(_, v) => v.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Writes row `i`'s cell as one CSV field: reals as their shortest round-trip text
    /// (zmij, as serde_json writes the durable log; an exponent below 1e-5 and from 1e16
    /// on), empty for a null. Formatted on the stack: a string per cell, from `Display`,
    /// took 8.5% of a weak-pulse run (perf).
    fn write_cell<W: std::io::Write>(&self, w: &mut csv::Writer<W>, i: usize) -> csv::Result<()> {
        match self {
            Column::Whole(_, v) => w.write_field(itoa::Buffer::new().format(v[i])),
            Column::Real(_, v) => w.write_field(zmij::Buffer::new().format(v[i])),
            Column::MaybeReal(_, v) => match v[i] {
                Some(x) => w.write_field(zmij::Buffer::new().format(x)),
                None => w.write_field(""),
            },
            Column::Text(_, v) => w.write_field(&v[i]),
            Column::Flag(_, v) => w.write_field(if v[i] { "true" } else { "false" }),
        }
    }
}

/// Writes a table as `name.csv` or `name.parquet` in `dir`, its rows given in parts (each
/// the same columns, of any length), each written as it comes: a run's probe table is
/// several times the size of the series it is made from, and is never whole in memory.
/// Returns the path.
pub fn write_table(
    dir: &Path,
    name: &str,
    parts: impl IntoIterator<Item = Vec<Column>>,
    format: Format,
) -> Result<PathBuf> {
    let path = format.path(dir, name);
    let mut parts = parts.into_iter();
    let first = parts.next().unwrap_or_default();
    match format {
        Format::Csv => {
            let header: Vec<&str> = first.iter().map(Column::name).collect();
            write_csv(&path, &header, |w| {
                for part in std::iter::once(first).chain(parts) {
                    for i in 0..part.first().map_or(0, Column::len) {
                        for c in &part {
                            c.write_cell(w, i)?;
                        }
                        w.write_record(None::<&[u8]>)?;
                    }
                }
                Ok(())
            })?;
        }
        Format::Parquet => write_parquet(&path, first, parts)?,
    }
    Ok(path)
}

/// Writes the parts of a table (`first`, then `rest`) as one Parquet file, atomically. The
/// writer gathers them into row groups of its own size, whatever the parts' sizes.
fn write_parquet(path: &Path, first: Vec<Column>, rest: impl Iterator<Item = Vec<Column>>) -> Result<()> {
    let parquet_err = |e: parquet::errors::ParquetError| Error::io(path, std::io::Error::other(e));
    let batch = |columns: Vec<Column>| {
        RecordBatch::try_from_iter(columns.into_iter().map(Column::named))
            .map_err(|e| Error::io(path, std::io::Error::other(e)))
    };
    let first = batch(first)?;
    let props = WriterProperties::builder().set_compression(Compression::SNAPPY).build();
    write_atomically(path, |w| {
        let mut writer = ArrowWriter::try_new(w, first.schema(), Some(props)).map_err(parquet_err)?;
        writer.write(&first).map_err(parquet_err)?;
        for part in rest {
            writer.write(&batch(part)?).map_err(parquet_err)?;
        }
        writer.close().map_err(parquet_err)?;
        Ok(())
    })
}
