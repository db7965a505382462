//! Input schedules under zero-order hold.

use std::io::{Read, Write};
use std::path::Path;

use nalgebra::SVector;
use serde::{Deserialize, Serialize};

use crate::csvio::{self, Table};
use crate::trajectory::{check_next_sample, read_series, write_series};
use crate::{DataError, Signal};

/// Piecewise-constant inputs: `u(t) = values[k]` for `times[k] ≤ t < times[k+1]`; the last value
/// holds from `times[last]` on. Times are seconds, strictly increasing.
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_framework::InputSchedule;
/// let mut s = InputSchedule::<1>::new();
/// s.push(0.0, SVector::from([1.0]))?;
/// s.push(2.0, SVector::from([5.0]))?;
/// assert_eq!(s.at(1.999)?[0], 1.0);
/// assert_eq!(s.at(2.0)?[0], 5.0);
/// assert!(s.at(-0.1).is_err()); // before the schedule starts: an error, not a guess
/// # Ok::<(), steer_framework::DataError>(())
/// ```
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "ScheduleFields<NU>")]
pub struct InputSchedule<const NU: usize> {
    times: Vec<f64>,
    values: Vec<SVector<f64, NU>>,
}

/// A schedule as read, before [`InputSchedule::push`] checks each entry.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ScheduleFields<const NU: usize> {
    times: Vec<f64>,
    values: Vec<SVector<f64, NU>>,
}

impl<const NU: usize> TryFrom<ScheduleFields<NU>> for InputSchedule<NU> {
    type Error = DataError;
    fn try_from(f: ScheduleFields<NU>) -> Result<Self, DataError> {
        let mut s = Self::new();
        crate::trajectory::rebuild(("input schedule", "values"), f.times, f.values, |t, u| {
            s.push(t, u)
        })?;
        Ok(s)
    }
}

impl<const NU: usize> InputSchedule<NU> {
    /// An empty schedule.
    ///
    /// # Example
    /// ```
    /// assert!(steer_framework::InputSchedule::<2>::new().is_empty());
    /// ```
    pub fn new() -> Self {
        Self {
            times: Vec::new(),
            values: Vec::new(),
        }
    }

    /// The switching times in seconds, strictly increasing.
    ///
    /// # Example
    /// ```
    /// use nalgebra::SVector;
    /// let mut s = steer_framework::InputSchedule::<1>::new();
    /// s.push(0.0, SVector::from([0.0]))?;
    /// s.push(0.5, SVector::from([1.0]))?;
    /// assert_eq!(s.times(), &[0.0, 0.5]);
    /// assert_eq!(s.values()[1][0], 1.0);
    /// assert_eq!(s.len(), 2);
    /// # Ok::<(), steer_framework::DataError>(())
    /// ```
    pub fn times(&self) -> &[f64] {
        &self.times
    }

    /// The input held from each switching time, one per entry of [`InputSchedule::times`].
    pub fn values(&self) -> &[SVector<f64, NU>] {
        &self.values
    }

    /// The number of switching times.
    pub fn len(&self) -> usize {
        self.times.len()
    }

    /// Whether the schedule has no switching time yet.
    pub fn is_empty(&self) -> bool {
        self.times.is_empty()
    }

    /// Appends a switching time and the value held from it.
    ///
    /// # Errors
    /// [`DataError::Invalid`] when `t` does not increase or a value is not finite.
    pub fn push(&mut self, t: f64, u: SVector<f64, NU>) -> Result<(), DataError> {
        check_next_sample(("input", "component"), &self.times, t, &u)?;
        self.times.push(t);
        self.values.push(u);
        Ok(())
    }

    /// The index of the interval holding `t`.
    ///
    /// # Errors
    /// [`DataError::Invalid`] when the schedule is empty, `t` is not finite or precedes it.
    ///
    /// # Example
    /// ```
    /// use nalgebra::SVector;
    /// let mut s = steer_framework::InputSchedule::<1>::new();
    /// s.push(0.0, SVector::from([0.0]))?;
    /// s.push(1.0, SVector::from([1.0]))?;
    /// assert_eq!(s.index_at(0.5)?, 0);
    /// assert_eq!(s.index_at(7.0)?, 1);
    /// # Ok::<(), steer_framework::DataError>(())
    /// ```
    pub fn index_at(&self, t: f64) -> Result<usize, DataError> {
        let first = *self
            .times
            .first()
            .ok_or_else(|| DataError::Invalid(String::from("the input schedule is empty")))?;
        if !t.is_finite() || t < first {
            return Err(DataError::Invalid(format!(
                "no input at t = {t} s: the schedule starts at {first} s"
            )));
        }
        Ok(self.times.partition_point(|&tk| tk <= t) - 1)
    }

    /// The input at time `t` (zero-order hold).
    ///
    /// # Errors
    /// As [`InputSchedule::index_at`].
    pub fn at(&self, t: f64) -> Result<SVector<f64, NU>, DataError> {
        let k = self.index_at(t)?;
        // `push` keeps one value per time; `get` keeps even a broken invariant an error
        self.values.get(k).copied().ok_or_else(|| {
            DataError::Invalid(format!(
                "the input schedule has {} times and {} values",
                self.times.len(),
                self.values.len()
            ))
        })
    }

    /// Writes CSV: `t [s]` then one column per input.
    ///
    /// # Errors
    /// [`DataError::Io`] when writing fails.
    ///
    /// # Example
    /// ```
    /// use nalgebra::SVector;
    /// use steer_framework::{InputSchedule, Signal};
    /// let names = [Signal::new("v", "m/s")];
    /// let mut s = InputSchedule::<1>::new();
    /// s.push(0.0, SVector::from([0.002]))?;
    /// let mut buf = Vec::new();
    /// s.write_csv(&mut buf, &names)?;
    /// assert_eq!(InputSchedule::<1>::read_csv(buf.as_slice(), &names)?, s);
    /// # Ok::<(), steer_framework::DataError>(())
    /// ```
    pub fn write_csv<W: Write>(&self, writer: W, names: &[Signal; NU]) -> Result<(), DataError> {
        write_series(
            writer,
            Path::new("<memory>"),
            names,
            &self.times,
            &self.values,
        )
    }

    /// Reads CSV written by [`InputSchedule::write_csv`].
    ///
    /// # Errors
    /// [`DataError::Parse`] with line and column.
    pub fn read_csv<R: Read>(reader: R, names: &[Signal; NU]) -> Result<Self, DataError> {
        let table = Table::read(reader, csvio::source_name(None))?;
        let mut out = Self::new();
        read_series(&table, names, |t, u| out.push(t, u))?;
        Ok(out)
    }
}
