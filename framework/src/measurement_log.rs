//! Time-stamped measurements from several sensors at different rates.

use std::io::{Read, Write};
use std::path::Path;

use nalgebra::SVector;
use serde::{Deserialize, Serialize};

use crate::csvio::{self, Table};
use crate::signal::Column;
use crate::{DataError, Signal, Stamped};

/// One sensor of a [`MeasurementLog`]: its name and output columns.
///
/// # Example
/// ```
/// use steer_framework::{measurements::SensorChannel, Signal};
/// let cam = SensorChannel::new("camera", &[Signal::new("px", "m"), Signal::new("py", "m")]);
/// assert_eq!(cam.dimension(), 2);
/// ```
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SensorChannel {
    /// Sensor name, e.g. `camera`.
    pub name: String,
    /// Its outputs (name and unit).
    pub outputs: Vec<Column>,
}

impl SensorChannel {
    /// A channel from a name and output signals.
    pub fn new(name: &str, outputs: &[Signal]) -> Self {
        Self {
            name: name.to_string(),
            outputs: outputs.iter().map(|&s| Column::from(s)).collect(),
        }
    }

    /// Number of outputs.
    pub fn dimension(&self) -> usize {
        self.outputs.len()
    }
}

/// One measurement: time, sensor index into [`MeasurementLog::channels`], values.
///
/// # Example
/// ```
/// use steer_framework::measurement_log::MeasurementRecord;
/// let r = MeasurementRecord { t: 0.1, sensor: 0, value: vec![1.0] };
/// assert_eq!(r.value.len(), 1);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeasurementRecord {
    /// Time in seconds.
    pub t: f64,
    /// Index of the sensor channel.
    pub sensor: usize,
    /// The measured values, in the channel's units.
    pub value: Vec<f64>,
}

/// Measurements from several sensors, each at its own times, kept in time order (records at
/// equal times keep their insertion order, which is the order estimators apply them in).
///
/// CSV layout ("wide"): `t [s]`, then for every sensor one column per output named
/// `sensor.output [unit]`. A row holds every sensor sampled at that time; a sensor without a
/// sample there has all its cells empty. A half-filled sensor is an error (never skipped).
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_framework::{measurements::{MeasurementLog, SensorChannel}, Signal};
/// let mut log = MeasurementLog::new(vec![
///     SensorChannel::new("camera", &[Signal::new("px", "m")]),
///     SensorChannel::new("field", &[Signal::new("Bx", "")]),
/// ])?;
/// log.push(0.0, 0, vec![0.001])?;
/// log.push(0.0, 1, vec![1.0])?;
/// log.push(0.05, 1, vec![0.9])?;
/// let mut csv = Vec::new();
/// log.write_csv(&mut csv)?;
/// let text = String::from_utf8(csv.clone()).unwrap();
/// assert!(text.starts_with("t [s],camera.px [m],field.Bx\n"));
/// assert!(text.lines().nth(2).unwrap().contains(",,")); // camera absent at 0.05 s
/// let back = MeasurementLog::read_csv(csv.as_slice())?;
/// assert_eq!(back.records(), log.records());
/// let field: Vec<_> = back.samples::<1>("field")?;
/// assert_eq!(field.len(), 2);
/// # Ok::<(), steer_framework::DataError>(())
/// ```
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "LogFields")]
pub struct MeasurementLog {
    channels: Vec<SensorChannel>,
    records: Vec<MeasurementRecord>,
}

/// A log as read, before [`MeasurementLog::new`] and [`MeasurementLog::push`] check it.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LogFields {
    channels: Vec<SensorChannel>,
    records: Vec<MeasurementRecord>,
}

impl TryFrom<LogFields> for MeasurementLog {
    type Error = DataError;
    fn try_from(f: LogFields) -> Result<Self, DataError> {
        let mut log = Self::new(f.channels)?;
        for (k, r) in f.records.into_iter().enumerate() {
            log.push(r.t, r.sensor, r.value).map_err(|e| match e {
                DataError::Invalid(why) => DataError::Invalid(format!("record {k}: {why}")),
                other => other,
            })?;
        }
        Ok(log)
    }
}

impl MeasurementLog {
    /// An empty log for these sensors.
    ///
    /// # Errors
    /// [`DataError::Invalid`] naming the sensor when one has no name, a name with a `.` (the
    /// CSV header's separator between sensor and output), no outputs, or is listed twice.
    ///
    /// # Example
    /// ```
    /// use steer_framework::{measurements::{MeasurementLog, SensorChannel}, Signal};
    /// let camera = SensorChannel::new("camera", &[Signal::new("px", "m")]);
    /// let log = MeasurementLog::new(vec![camera.clone()])?;
    /// assert_eq!(log.channels()[0].name, "camera");
    /// assert!(MeasurementLog::new(vec![camera.clone(), camera]).is_err()); // listed twice
    /// # Ok::<(), steer_framework::DataError>(())
    /// ```
    pub fn new(channels: Vec<SensorChannel>) -> Result<Self, DataError> {
        for (k, c) in channels.iter().enumerate() {
            if c.name.is_empty() || c.outputs.is_empty() {
                return Err(DataError::Invalid(format!(
                    "sensor {k}: a sensor needs a name and at least one output"
                )));
            }
            if c.name.contains('.') {
                return Err(DataError::Invalid(format!(
                    "sensor `{}`: a sensor name may not contain `.` (it separates sensor and \
                     output in the CSV header)",
                    c.name
                )));
            }
            if channels[..k].iter().any(|o| o.name == c.name) {
                return Err(DataError::Invalid(format!(
                    "sensor `{}` is listed twice",
                    c.name
                )));
            }
        }
        Ok(Self {
            channels,
            records: Vec::new(),
        })
    }

    /// The sensors, in the order their indices refer to.
    pub fn channels(&self) -> &[SensorChannel] {
        &self.channels
    }

    /// The measurements, in non-decreasing time order (equal times in insertion order). Each
    /// record's sensor index is in range and its values are finite and of the sensor's size:
    /// [`MeasurementLog::push`] is the only way in.
    ///
    /// # Example
    /// ```
    /// use steer_framework::{measurements::{MeasurementLog, SensorChannel}, Signal};
    /// let mut log = MeasurementLog::new(vec![SensorChannel::new("camera", &[Signal::new("px", "m")])])?;
    /// log.push(0.5, 0, vec![1e-3])?;
    /// assert_eq!(log.records()[0].t, 0.5);
    /// # Ok::<(), steer_framework::DataError>(())
    /// ```
    pub fn records(&self) -> &[MeasurementRecord] {
        &self.records
    }

    /// The index of the sensor called `name`.
    ///
    /// # Errors
    /// [`DataError::Invalid`] listing the known sensors.
    ///
    /// # Example
    /// ```
    /// use steer_framework::{measurements::{MeasurementLog, SensorChannel}, Signal};
    /// let log = MeasurementLog::new(vec![SensorChannel::new("camera", &[Signal::new("px", "m")])])?;
    /// assert_eq!(log.sensor_index("camera")?, 0);
    /// assert!(log.sensor_index("lidar").is_err());
    /// # Ok::<(), steer_framework::DataError>(())
    /// ```
    pub fn sensor_index(&self, name: &str) -> Result<usize, DataError> {
        self.channels
            .iter()
            .position(|c| c.name == name)
            .ok_or_else(|| {
                DataError::Invalid(format!(
                    "no sensor `{name}` (known: {})",
                    self.channels
                        .iter()
                        .map(|c| c.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ))
            })
    }

    /// Appends a measurement; time must not go backwards, the size must match the sensor.
    ///
    /// # Errors
    /// [`DataError::Invalid`] naming the sensor and the problem.
    pub fn push(&mut self, t: f64, sensor: usize, value: Vec<f64>) -> Result<(), DataError> {
        let channel = self.channels.get(sensor).ok_or_else(|| {
            DataError::Invalid(format!(
                "sensor index {sensor} out of range ({} sensors)",
                self.channels.len()
            ))
        })?;
        if !t.is_finite() {
            return Err(DataError::Invalid(format!(
                "{}: time {t} is not finite",
                channel.name
            )));
        }
        if let Some(last) = self.records.last()
            && t < last.t
        {
            return Err(DataError::Invalid(format!(
                "{}: time {t} s precedes the previous measurement at {} s",
                channel.name, last.t
            )));
        }
        if value.len() != channel.dimension() {
            return Err(DataError::Invalid(format!(
                "{}: {} values given, the sensor has {} outputs",
                channel.name,
                value.len(),
                channel.dimension()
            )));
        }
        if let Some(i) = value.iter().position(|v| !v.is_finite()) {
            return Err(DataError::Invalid(format!(
                "{} at t = {t} s: output `{}` is not finite (leave the sample out instead)",
                channel.name, channel.outputs[i].name
            )));
        }
        self.records.push(MeasurementRecord { t, sensor, value });
        Ok(())
    }

    /// All samples of one sensor as fixed-size vectors.
    ///
    /// # Errors
    /// [`DataError::Invalid`] for an unknown sensor or when `NY` differs from its dimension.
    pub fn samples<const NY: usize>(
        &self,
        sensor: &str,
    ) -> Result<Vec<Stamped<SVector<f64, NY>>>, DataError> {
        let idx = self.sensor_index(sensor)?;
        let dim = self.channels[idx].dimension();
        if dim != NY {
            return Err(DataError::Invalid(format!(
                "sensor `{sensor}` has {dim} outputs, {NY} were requested"
            )));
        }
        Ok(self
            .records
            .iter()
            .filter(|r| r.sensor == idx)
            .map(|r| Stamped {
                t: r.t,
                value: SVector::<f64, NY>::from_iterator(r.value.iter().copied()),
            })
            .collect())
    }

    /// Writes the wide CSV layout described in [`MeasurementLog`].
    ///
    /// # Errors
    /// [`DataError::Io`] when writing fails.
    pub fn write_csv<W: Write>(&self, writer: W) -> Result<(), DataError> {
        self.write_csv_to(writer, Path::new("<memory>"))
    }

    /// Writes the CSV to a file (creating parent folders).
    ///
    /// # Errors
    /// [`DataError::Io`] naming the file.
    ///
    /// # Example
    /// ```
    /// use steer_framework::{measurements::{MeasurementLog, SensorChannel}, Signal};
    /// let mut log = MeasurementLog::new(vec![SensorChannel::new("camera", &[Signal::new("px", "m")])])?;
    /// log.push(0.0, 0, vec![1e-3])?;
    /// let path = std::env::temp_dir().join("steer_doc_meas.csv");
    /// log.save_csv(&path)?;
    /// assert_eq!(MeasurementLog::load_csv(&path)?.records(), log.records());
    /// # Ok::<(), steer_framework::DataError>(())
    /// ```
    pub fn save_csv(&self, path: &Path) -> Result<(), DataError> {
        self.write_csv_to(csvio::create(path)?, path)
    }

    fn write_csv_to<W: Write>(&self, writer: W, file: &Path) -> Result<(), DataError> {
        let mut header = vec![String::from("t [s]")];
        let mut offsets = Vec::with_capacity(self.channels.len());
        for c in &self.channels {
            offsets.push(header.len());
            for o in &c.outputs {
                header.push(
                    Column {
                        name: format!("{}.{}", c.name, o.name),
                        unit: o.unit.clone(),
                    }
                    .header(),
                );
            }
        }
        let width = header.len();
        let mut rows: Vec<Vec<Option<f64>>> = Vec::new();
        for r in &self.records {
            let start = offsets[r.sensor];
            let reuse = rows.last().is_some_and(|row| {
                row[0].is_some_and(|t| t.to_bits() == r.t.to_bits()) && row[start].is_none()
            });
            if !reuse {
                let mut row = vec![None; width];
                row[0] = Some(r.t);
                rows.push(row);
            }
            if let Some(row) = rows.last_mut() {
                for (i, v) in r.value.iter().enumerate() {
                    row[start + i] = Some(*v);
                }
            }
        }
        csvio::write_rows(writer, file, &header, rows.into_iter())
    }

    /// Reads the wide CSV layout; sensors and units come from the header (`sensor.output [unit]`).
    ///
    /// # Errors
    /// [`DataError::Parse`] with line and column for a malformed header, a bad or non-finite
    /// number, a half-filled sensor, or time going backwards.
    ///
    /// # Example
    /// ```
    /// use steer_framework::measurement_log::MeasurementLog;
    /// let text = "t [s],camera.px [m],camera.py [m]\n0.0,1e-3,\n";
    /// let err = MeasurementLog::read_csv(text.as_bytes()).unwrap_err();
    /// assert!(err.to_string().contains("<memory>:2:3"), "{err}");
    /// ```
    pub fn read_csv<R: Read>(reader: R) -> Result<Self, DataError> {
        Self::parse(&Table::read(reader, csvio::source_name(None))?)
    }

    /// Reads the CSV from a file.
    ///
    /// # Errors
    /// As [`MeasurementLog::read_csv`], naming the file.
    pub fn load_csv(path: &Path) -> Result<Self, DataError> {
        Self::parse(&Table::read(csvio::open(path)?, path.to_path_buf())?)
    }

    fn parse(table: &Table) -> Result<Self, DataError> {
        let first = table.header.first().map(|h| Column::parse(h));
        if first
            .as_ref()
            .is_none_or(|c| c.name != "t" || !(c.unit.is_empty() || c.unit == "s"))
        {
            return Err(table.error(1, 0, "the first column must be `t [s]`"));
        }
        let mut channels: Vec<SensorChannel> = Vec::new();
        let mut column_channel = vec![0usize; table.header.len()];
        for (j, cell) in table.header.iter().enumerate().skip(1) {
            let col = Column::parse(cell);
            let Some((sensor, output)) = col.name.split_once('.') else {
                return Err(table.error(
                    1,
                    j,
                    format!("column `{cell}` must be named `sensor.output [unit]`"),
                ));
            };
            let output = Column {
                name: output.to_string(),
                unit: col.unit.clone(),
            };
            match channels.last_mut() {
                Some(c) if c.name == sensor => c.outputs.push(output),
                _ => {
                    if channels.iter().any(|c| c.name == sensor) {
                        return Err(table.error(
                            1,
                            j,
                            format!("the columns of sensor `{sensor}` must be adjacent"),
                        ));
                    }
                    channels.push(SensorChannel {
                        name: sensor.to_string(),
                        outputs: vec![output],
                    });
                }
            }
            column_channel[j] = channels.len() - 1;
        }
        let mut log = Self::new(channels).map_err(|e| table.error(1, 0, e.to_string()))?;
        for (line, row) in &table.rows {
            let t = table.number(*line, 0, &row[0])?;
            let mut j = 1;
            for (s, c) in log.channels.clone().iter().enumerate() {
                let cells = &row[j..j + c.dimension()];
                let filled = cells.iter().filter(|v| !v.is_empty()).count();
                if filled == c.dimension() {
                    let mut value = Vec::with_capacity(filled);
                    for (i, cell) in cells.iter().enumerate() {
                        value.push(table.number(*line, j + i, cell)?);
                    }
                    log.push(t, s, value)
                        .map_err(|e| table.error(*line, 0, e.to_string()))?;
                } else if filled > 0 {
                    let missing = cells.iter().position(String::is_empty).unwrap_or(0);
                    return Err(table.error(
                        *line,
                        j + missing,
                        format!(
                            "sensor `{}` is only partly filled: give all its outputs or none",
                            c.name
                        ),
                    ));
                }
                debug_assert!(column_channel[j] == s);
                j += c.dimension();
            }
        }
        Ok(log)
    }
}
