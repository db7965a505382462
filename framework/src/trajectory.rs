//! State trajectories: time-stamped states with CSV and JSON round trips.

use std::io::{Read, Write};
use std::path::Path;

use nalgebra::SVector;
use serde::{Deserialize, Serialize};

use crate::csvio::{self, Table};
use crate::{DataError, Signal};

/// A time-stamped value (time in seconds).
///
/// # Example
/// ```
/// use steer_framework::Stamped;
/// let s = Stamped { t: 0.5, value: 3.0 };
/// assert_eq!(s.t, 0.5);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Stamped<T> {
    /// Time in seconds.
    pub t: f64,
    /// The value.
    pub value: T,
}

/// States `x(t_k)` at strictly increasing times `t_k` (seconds).
///
/// CSV layout: a `t [s]` column, then one column per state named `name [unit]`.
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_framework::{Signal, Trajectory};
/// let names = [Signal::new("x", "m")];
/// let mut traj = Trajectory::<1>::new();
/// traj.push(0.0, SVector::from([1.0]))?;
/// traj.push(0.5, SVector::from([2.0]))?;
/// let mut csv = Vec::new();
/// traj.write_csv(&mut csv, &names)?;
/// assert!(String::from_utf8(csv.clone()).unwrap().starts_with("t [s],x [m]"));
/// let back = Trajectory::<1>::read_csv(csv.as_slice(), &names)?;
/// assert_eq!(back, traj);
/// # Ok::<(), steer_framework::DataError>(())
/// ```
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "TrajectoryFields<NX>")]
pub struct Trajectory<const NX: usize> {
    /// Times in seconds, strictly increasing.
    pub times: Vec<f64>,
    /// The state at each time.
    pub states: Vec<SVector<f64, NX>>,
}

/// A trajectory as read, before [`Trajectory::push`] checks each sample.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TrajectoryFields<const NX: usize> {
    times: Vec<f64>,
    states: Vec<SVector<f64, NX>>,
}

impl<const NX: usize> TryFrom<TrajectoryFields<NX>> for Trajectory<NX> {
    type Error = DataError;
    fn try_from(f: TrajectoryFields<NX>) -> Result<Self, DataError> {
        let mut tr = Self::new();
        rebuild(("trajectory", "states"), f.times, f.states, |t, x| {
            tr.push(t, x)
        })?;
        Ok(tr)
    }
}

/// Feeds a series read from a file to its checked `push`, sample by sample, after checking
/// that there are as many values as times (`what`: the series' name and its values' noun).
pub(crate) fn rebuild<V>(
    (what, values_noun): (&str, &str),
    times: Vec<f64>,
    values: Vec<V>,
    mut push: impl FnMut(f64, V) -> Result<(), DataError>,
) -> Result<(), DataError> {
    if times.len() != values.len() {
        return Err(DataError::Invalid(format!(
            "{what}: {} times and {} {values_noun}",
            times.len(),
            values.len()
        )));
    }
    times
        .into_iter()
        .zip(values)
        .try_for_each(|(t, v)| push(t, v))
}

impl<const NX: usize> Trajectory<NX> {
    /// An empty trajectory.
    ///
    /// # Example
    /// ```
    /// assert!(steer_framework::Trajectory::<3>::new().is_empty());
    /// ```
    pub fn new() -> Self {
        Self {
            times: Vec::new(),
            states: Vec::new(),
        }
    }

    /// Appends a state; times must be finite and strictly increasing, states finite.
    ///
    /// # Errors
    /// [`DataError::Invalid`] naming the sample index.
    ///
    /// # Example
    /// ```
    /// use nalgebra::SVector;
    /// let mut tr = steer_framework::Trajectory::<1>::new();
    /// tr.push(1.0, SVector::from([0.0]))?;
    /// assert!(tr.push(1.0, SVector::from([0.0])).is_err()); // not increasing
    /// # Ok::<(), steer_framework::DataError>(())
    /// ```
    pub fn push(&mut self, t: f64, x: SVector<f64, NX>) -> Result<(), DataError> {
        check_next_sample(("sample", "state component"), &self.times, t, &x)?;
        self.times.push(t);
        self.states.push(x);
        Ok(())
    }

    /// Number of samples.
    ///
    /// # Example
    /// ```
    /// assert_eq!(steer_framework::Trajectory::<2>::new().len(), 0);
    /// ```
    pub fn len(&self) -> usize {
        self.times.len()
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.times.is_empty()
    }

    /// Writes CSV with a header built from `names`.
    ///
    /// # Errors
    /// [`DataError::Io`] when writing fails.
    pub fn write_csv<W: Write>(&self, writer: W, names: &[Signal; NX]) -> Result<(), DataError> {
        self.write_csv_to(writer, names, Path::new("<memory>"))
    }

    fn write_csv_to<W: Write>(
        &self,
        writer: W,
        names: &[Signal; NX],
        file: &Path,
    ) -> Result<(), DataError> {
        write_series(writer, file, names, &self.times, &self.states)
    }

    /// Writes CSV to a file (creating parent folders).
    ///
    /// # Errors
    /// [`DataError::Io`] naming the file.
    ///
    /// # Example
    /// ```
    /// use nalgebra::SVector;
    /// use steer_framework::{Signal, Trajectory};
    /// let mut tr = Trajectory::<1>::new();
    /// tr.push(0.0, SVector::from([1.0]))?;
    /// let path = std::env::temp_dir().join("steer_doc_traj.csv");
    /// tr.save_csv(&path, &[Signal::new("x", "m")])?;
    /// assert_eq!(Trajectory::<1>::load_csv(&path, &[Signal::new("x", "m")])?, tr);
    /// # Ok::<(), steer_framework::DataError>(())
    /// ```
    pub fn save_csv(&self, path: &Path, names: &[Signal; NX]) -> Result<(), DataError> {
        self.write_csv_to(csvio::create(path)?, names, path)
    }

    /// Reads CSV written by [`Trajectory::write_csv`]; the header must name `t` and then the
    /// states in order (units must match where given).
    ///
    /// # Errors
    /// [`DataError::Parse`] with line and column for a wrong header, a bad number, a non-finite
    /// value or a time that does not increase.
    ///
    /// # Example
    /// ```
    /// use steer_framework::{DataError, Signal, Trajectory};
    /// let bad = "t [s],x [m]\n0.0,1.0\n0.5,oops\n";
    /// let err = Trajectory::<1>::read_csv(bad.as_bytes(), &[Signal::new("x", "m")]).unwrap_err();
    /// assert!(err.to_string().starts_with("<memory>:3:2:"), "{err}");
    /// ```
    pub fn read_csv<R: Read>(reader: R, names: &[Signal; NX]) -> Result<Self, DataError> {
        Self::parse(Table::read(reader, csvio::source_name(None))?, names)
    }

    /// Reads CSV from a file.
    ///
    /// # Errors
    /// As [`Trajectory::read_csv`], naming the file.
    pub fn load_csv(path: &Path, names: &[Signal; NX]) -> Result<Self, DataError> {
        Self::parse(Table::read(csvio::open(path)?, path.to_path_buf())?, names)
    }

    fn parse(table: Table, names: &[Signal; NX]) -> Result<Self, DataError> {
        let mut out = Self::new();
        read_series(&table, names, |t, x| out.push(t, x))?;
        Ok(out)
    }
}

/// Validates the next sample of a time series: a finite time after the last one, finite values.
/// `(sample, component)` name them in the messages (e.g. `("input", "component")`).
pub(crate) fn check_next_sample<const N: usize>(
    (sample, component): (&str, &str),
    times: &[f64],
    t: f64,
    values: &SVector<f64, N>,
) -> Result<(), DataError> {
    let k = times.len();
    if !t.is_finite() {
        return Err(DataError::Invalid(format!(
            "{sample} {k}: time {t} is not finite"
        )));
    }
    if let Some(&last) = times.last()
        && t <= last
    {
        return Err(DataError::Invalid(format!(
            "{sample} {k}: time {t} s does not follow {last} s"
        )));
    }
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(DataError::Invalid(format!(
            "{sample} {k} (t = {t} s): {component} {i} is not finite"
        )));
    }
    Ok(())
}

/// Writes a time series as CSV: `t [s]`, then one `name [unit]` column per component.
pub(crate) fn write_series<W: Write, const N: usize>(
    writer: W,
    file: &Path,
    names: &[Signal; N],
    times: &[f64],
    values: &[SVector<f64, N>],
) -> Result<(), DataError> {
    if times.len() != values.len() {
        return Err(DataError::Invalid(format!(
            "{}: {} times and {} values: nothing written",
            file.display(),
            times.len(),
            values.len()
        )));
    }
    let mut header = vec![String::from("t [s]")];
    header.extend(names.iter().map(Signal::header));
    let rows = times.iter().zip(values).map(|(t, v)| {
        let mut row = vec![Some(*t)];
        row.extend(v.iter().map(|c| Some(*c)));
        row
    });
    csvio::write_rows(writer, file, &header, rows)
}

/// Reads a time series written by [`write_series`], handing each row to `push`; a rejected row is
/// reported at its line.
pub(crate) fn read_series<const N: usize>(
    table: &Table,
    names: &[Signal; N],
    mut push: impl FnMut(f64, SVector<f64, N>) -> Result<(), DataError>,
) -> Result<(), DataError> {
    let expected: Vec<Signal> = std::iter::once(Signal::new("t", "s"))
        .chain(names.iter().copied())
        .collect();
    check_header(table, &expected)?;
    for (line, row) in &table.rows {
        let t = table.number(*line, 0, &row[0])?;
        let mut v = SVector::<f64, N>::zeros();
        for i in 0..N {
            v[i] = table.number(*line, i + 1, &row[i + 1])?;
        }
        push(t, v).map_err(|e| table.error(*line, 0, e.to_string()))?;
    }
    Ok(())
}

/// Checks that the header matches `expected` names (and units, where the file gives one).
pub(crate) fn check_header(table: &Table, expected: &[Signal]) -> Result<(), DataError> {
    if table.header.len() != expected.len() {
        return Err(table.error(
            1,
            table.header.len().min(expected.len()),
            format!(
                "expected {} columns ({}), found {}",
                expected.len(),
                expected
                    .iter()
                    .map(Signal::header)
                    .collect::<Vec<_>>()
                    .join(", "),
                table.header.len()
            ),
        ));
    }
    for (j, (cell, want)) in table.header.iter().zip(expected).enumerate() {
        let col = crate::signal::Column::parse(cell);
        if col.name != want.name || (!col.unit.is_empty() && col.unit != want.unit) {
            return Err(table.error(
                1,
                j,
                format!("column `{cell}` should be `{}`", want.header()),
            ));
        }
    }
    Ok(())
}
