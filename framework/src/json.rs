//! JSON read and write for any serde type, with file, line and column in errors.

use std::path::Path;

use serde::{Serialize, de::DeserializeOwned};

use crate::DataError;
use crate::csvio;

fn parse_error(file: &Path, e: &serde_json::Error) -> DataError {
    DataError::Parse {
        file: file.to_path_buf(),
        line: e.line() as u64,
        column: e.column() as u64,
        message: e.to_string(),
    }
}

/// Parses JSON text (errors name `<memory>` and the line and column).
///
/// Fixed-size nalgebra matrices are flat arrays in column-major order (nalgebra's serde layout).
///
/// # Errors
/// [`DataError::Parse`] for malformed JSON or a value of the wrong shape.
///
/// # Example
/// ```
/// use steer_framework::{json, Gaussian};
/// let g: Gaussian<1> = json::from_str(r#"{"mean": [1.0], "cov": [4.0]}"#)?;
/// assert_eq!(g.cov[(0, 0)], 4.0);
/// let err = json::from_str::<Gaussian<1>>("{\"mean\": [1.0],\n \"cov\": oops}").unwrap_err();
/// assert!(err.to_string().starts_with("<memory>:2:"), "{err}");
/// # Ok::<(), steer_framework::DataError>(())
/// ```
pub fn from_str<T: DeserializeOwned>(text: &str) -> Result<T, DataError> {
    serde_json::from_str(text).map_err(|e| parse_error(Path::new("<memory>"), &e))
}

/// Reads and parses a JSON file.
///
/// # Errors
/// [`DataError::Io`] when the file cannot be read, [`DataError::Parse`] with line and column.
///
/// # Example
/// ```
/// use steer_framework::json;
/// let path = std::env::temp_dir().join("steer_doc.json");
/// json::save(&path, &vec![1.0, 2.0])?;
/// let v: Vec<f64> = json::load(&path)?;
/// assert_eq!(v, [1.0, 2.0]);
/// # Ok::<(), steer_framework::DataError>(())
/// ```
pub fn load<T: DeserializeOwned>(path: &Path) -> Result<T, DataError> {
    let text =
        crate::files::read_capped(path, crate::files::DATA_FILE_LIMIT).map_err(|source| {
            DataError::Io {
                file: path.to_path_buf(),
                source,
            }
        })?;
    serde_json::from_str(&text).map_err(|e| parse_error(path, &e))
}

/// Writes a value as pretty-printed JSON (creating parent folders).
///
/// # Errors
/// [`DataError::Io`] naming the file.
pub fn save<T: Serialize>(path: &Path, value: &T) -> Result<(), DataError> {
    // JSON would write NaN and infinities as null, which reads back as "absent"
    crate::finite::check_finite(value)
        .map_err(|e| DataError::Invalid(format!("{}: not written: {e}", path.display())))?;
    let file = csvio::create(path)?;
    serde_json::to_writer_pretty(std::io::BufWriter::new(file), value).map_err(|e| DataError::Io {
        file: path.to_path_buf(),
        source: std::io::Error::other(e.to_string()),
    })
}
