//! Tables as files: the DataFrames of [`crate::data::frames`] (and any other) written as
//! Parquet or CSV, atomically.

use std::path::Path;

use polars::prelude::*;

use super::error::{ReadError, ReadResult};

/// Table file formats [`write()`] can produce.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TableFormat {
    /// Apache Parquet (zstd).
    Parquet,
    /// Comma-separated values with a header row.
    Csv,
}

impl TableFormat {
    /// The format named by `path`'s extension.
    pub fn from_path(path: &Path) -> Option<TableFormat> {
        match path.extension()?.to_str()?.to_ascii_lowercase().as_str() {
            "parquet" | "pq" => Some(TableFormat::Parquet),
            "csv" => Some(TableFormat::Csv),
            _ => None,
        }
    }
}

/// Writes `df` to `path` (format from the extension), atomically.
pub fn write(df: &mut DataFrame, path: &Path) -> ReadResult<()> {
    let fmt = TableFormat::from_path(path).ok_or_else(|| ReadError::Unrecognised {
        path: path.to_path_buf(),
        detail: "unknown table format: use a .parquet or .csv file name".into(),
    })?;
    let tmp = super::tmp_path(path);
    let res = (|| -> Result<(), String> {
        let f = std::fs::File::create(&tmp).map_err(|e| e.to_string())?;
        match fmt {
            TableFormat::Parquet => ParquetWriter::new(f)
                .finish(df)
                .map(|_| ())
                .map_err(|e| e.to_string()),
            TableFormat::Csv => CsvWriter::new(f)
                .include_header(true)
                .finish(df)
                .map_err(|e| e.to_string()),
        }?;
        std::fs::rename(&tmp, path).map_err(|e| e.to_string())
    })();
    res.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        ReadError::Io {
            path: path.to_path_buf(),
            reason: std::io::Error::other(e),
        }
    })
}
