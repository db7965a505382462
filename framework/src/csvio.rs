//! Shared CSV plumbing: readers and writers that report file, line and column.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use crate::DataError;

/// Where data come from, for error messages.
pub(crate) fn source_name(path: Option<&Path>) -> PathBuf {
    path.map_or_else(|| PathBuf::from("<memory>"), Path::to_path_buf)
}

pub(crate) fn open(path: &Path) -> Result<std::fs::File, DataError> {
    std::fs::File::open(path).map_err(|source| DataError::Io {
        file: path.to_path_buf(),
        source,
    })
}

pub(crate) fn create(path: &Path) -> Result<std::fs::File, DataError> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| DataError::Io {
            file: dir.to_path_buf(),
            source,
        })?;
    }
    std::fs::File::create(path).map_err(|source| DataError::Io {
        file: path.to_path_buf(),
        source,
    })
}

/// A parsed CSV file: header cells and rows with their 1-based line numbers.
pub(crate) struct Table {
    pub file: PathBuf,
    pub header: Vec<String>,
    pub rows: Vec<(u64, Vec<String>)>,
}

impl Table {
    pub(crate) fn read<R: Read>(reader: R, file: PathBuf) -> Result<Self, DataError> {
        let mut rdr = csv::ReaderBuilder::new()
            .has_headers(true)
            .flexible(false)
            .trim(csv::Trim::All)
            .comment(Some(b'#'))
            .from_reader(reader);
        let header = rdr
            .headers()
            .map_err(|e| csv_error(&file, &e))?
            .iter()
            .map(str::to_string)
            .collect::<Vec<_>>();
        let mut rows = Vec::new();
        for record in rdr.records() {
            let record = record.map_err(|e| csv_error(&file, &e))?;
            let line = record.position().map_or(0, csv::Position::line);
            rows.push((line, record.iter().map(str::to_string).collect()));
        }
        Ok(Self { file, header, rows })
    }

    pub(crate) fn error(&self, line: u64, column: usize, message: impl Into<String>) -> DataError {
        DataError::Parse {
            file: self.file.clone(),
            line,
            column: column as u64 + 1,
            message: message.into(),
        }
    }

    /// Parses a required finite number.
    pub(crate) fn number(&self, line: u64, column: usize, cell: &str) -> Result<f64, DataError> {
        let v: f64 = cell
            .parse()
            .map_err(|_| self.error(line, column, format!("`{cell}` is not a number")))?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.error(line, column, format!("`{cell}` is not finite")))
        }
    }
}

fn csv_error(file: &Path, e: &csv::Error) -> DataError {
    let line = e.position().map_or(0, csv::Position::line);
    DataError::Parse {
        file: file.to_path_buf(),
        line,
        column: 0,
        message: e.to_string(),
    }
}

/// Writes a header and rows of numbers (`None` = empty cell).
pub(crate) fn write_rows<W: Write>(
    writer: W,
    file: &Path,
    header: &[String],
    rows: impl Iterator<Item = Vec<Option<f64>>>,
) -> Result<(), DataError> {
    let io = |e: csv::Error| DataError::Io {
        file: file.to_path_buf(),
        source: std::io::Error::other(e.to_string()),
    };
    let mut w = csv::Writer::from_writer(writer);
    w.write_record(header).map_err(io)?;
    for row in rows {
        let cells: Vec<String> = row
            .iter()
            .map(|c| c.map_or_else(String::new, |v| format!("{v:e}")))
            .collect();
        w.write_record(&cells).map_err(io)?;
    }
    w.flush().map_err(|source| DataError::Io {
        file: file.to_path_buf(),
        source,
    })
}
