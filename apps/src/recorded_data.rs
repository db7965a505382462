//! Recorded needle data: the single-file CSV that `needle simulate` writes and `needle identify
//! --data` fits (`t [s]`, the `input.*` controls, the `state.*`, `camera.*` and `field.*`
//! measurements). Columns are matched by name, their units checked and converted to SI, and
//! every row checked before any work starts (docs/decisions/0016-recorded-data.md).

use std::io::Read;
use std::path::Path;

use nalgebra::{DMatrix, SMatrix, SVector};
use serde::Serialize;
use steer_framework::measurement_log::{MeasurementLog, SensorChannel};
use steer_framework::{Discretized, Gaussian, InputSchedule, Outcome, Plant, Rk4, Signal};
use steer_observers::{
    EmProgress, EmSettings, EstimationProblem, ProcessNoise, SensorModel, StateSpaceModel,
    Structure, identify,
};
use steer_plants::{BicycleNeedle, FieldSensor, FullState, MagneticNeedle, PositionCameraXY};

use super::{InputError, NeedleModelKind, StudyError};

/// The pseudo-sensor that carries the controls in the CSV.
pub const RECORDED_INPUT: &str = "input";

/// What a column measures, and so which units it may be written in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Quantity {
    /// Time, s.
    Time,
    /// A length, m.
    Length,
    /// A speed, m/s.
    Speed,
    /// An angular rate, rad/s.
    AngularRate,
    /// A unit direction (no unit).
    Direction,
    /// The field's direction, written as a direction or as a field in T, mT or µT (then each
    /// row is normalized: the sensor model measures the direction).
    FieldDirection,
}

impl Quantity {
    /// The factor to SI of `unit`, or `None` when this quantity cannot be written in it.
    fn factor(self, unit: &str) -> Option<f64> {
        let u = unit.trim();
        match (self, u) {
            (Self::Time, "s") => Some(1.0),
            (Self::Time, "ms") => Some(1e-3),
            (Self::Length, "m") => Some(1.0),
            (Self::Length, "cm") => Some(1e-2),
            (Self::Length, "mm") => Some(1e-3),
            (Self::Length, "um" | "µm" | "μm") => Some(1e-6),
            (Self::Speed, "m/s") => Some(1.0),
            (Self::Speed, "cm/s") => Some(1e-2),
            (Self::Speed, "mm/s") => Some(1e-3),
            (Self::AngularRate, "rad/s") => Some(1.0),
            (Self::AngularRate, "deg/s" | "°/s") => Some(std::f64::consts::PI / 180.0),
            (Self::Direction | Self::FieldDirection, "" | "1") => Some(1.0),
            (Self::FieldDirection, "T") => Some(1.0),
            (Self::FieldDirection, "mT") => Some(1e-3),
            (Self::FieldDirection, "uT" | "µT" | "μT") => Some(1e-6),
            _ => None,
        }
    }

    fn expected(self) -> &'static str {
        match self {
            Self::Time => "[s] (or ms)",
            Self::Length => "[m] (or cm, mm, µm)",
            Self::Speed => "[m/s] (or cm/s, mm/s)",
            Self::AngularRate => "[rad/s] (or deg/s)",
            Self::Direction => "no unit (a unit vector)",
            Self::FieldDirection => "no unit (the unit field direction), or a field in T, mT or µT",
        }
    }

    fn si(self) -> &'static str {
        match self {
            Self::Time => "s",
            Self::Length => "m",
            Self::Speed => "m/s",
            Self::AngularRate => "rad/s",
            Self::Direction | Self::FieldDirection => "",
        }
    }
}

/// The channels recorded data may hold, their outputs in order, and what each measures.
const SCHEMA: [(&str, &[(&str, Quantity)]); 4] = [
    (
        RECORDED_INPUT,
        &[
            ("v", Quantity::Speed),
            ("wx", Quantity::AngularRate),
            ("wy", Quantity::AngularRate),
            ("wz", Quantity::AngularRate),
        ],
    ),
    (
        "state",
        &[
            ("px", Quantity::Length),
            ("py", Quantity::Length),
            ("pz", Quantity::Length),
            ("hx", Quantity::Direction),
            ("hy", Quantity::Direction),
            ("hz", Quantity::Direction),
            ("Bx", Quantity::Direction),
            ("By", Quantity::Direction),
            ("Bz", Quantity::Direction),
        ],
    ),
    (
        "camera",
        &[("px", Quantity::Length), ("py", Quantity::Length)],
    ),
    (
        "field",
        &[
            ("Bx", Quantity::FieldDirection),
            ("By", Quantity::FieldDirection),
            ("Bz", Quantity::FieldDirection),
        ],
    ),
];

/// Limits on what a recorded file may hold, so that a wrong file fails fast instead of filling
/// the memory.
///
/// # Example
/// ```
/// let l = steer_apps::recorded::RecordedLimits::default();
/// assert_eq!(l.max_rows, 10_000_000);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct RecordedLimits {
    /// Largest file, bytes (default 2 GiB).
    pub max_bytes: u64,
    /// Most data rows (default 10⁷: EM holds about 700 bytes per sample,
    /// [`crate::thesis::EM_BYTES_PER_SAMPLE`]).
    pub max_rows: usize,
}

impl Default for RecordedLimits {
    fn default() -> Self {
        Self {
            max_bytes: 2 << 30,
            max_rows: super::MAX_EM_SAMPLES,
        }
    }
}

/// Fewest measurement rows a fit takes: EM estimates the parameter, three process-noise
/// blocks and a noise per sensor, which fewer rows cannot tell apart.
pub const MIN_MEASUREMENT_ROWS: usize = 10;

/// Closest two samples of one channel may be, s: closer samples mean a time column that is
/// not in seconds (or a broken clock).
pub const MIN_SAMPLE_SPACING_S: f64 = 1e-6;

/// One column whose unit was converted to SI.
///
/// # Example
/// ```
/// let mut csv = String::from("t [s],input.v [mm/s],input.wx [rad/s],input.wy [rad/s],input.wz [rad/s],camera.px [m],camera.py [m]\n");
/// for k in 0..12 { csv += &format!("{},2,0,0,0,{},0\n", k as f64 * 0.5, k as f64 * 1e-3); }
/// let data = steer_apps::recorded::RecordedData::read(csv.as_bytes(), "run.csv", &Default::default())?;
/// let c = &data.conversions[0];
/// assert_eq!((c.column.as_str(), c.factor, c.to.as_str()), ("input.v [mm/s]", 1e-3, "m/s"));
/// assert_eq!(data.conversions.len(), 1); // the other columns were SI already
/// # Ok::<(), steer_apps::StudyError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct UnitConversion {
    /// The column as written, e.g. `camera.px [mm]`.
    pub column: String,
    /// The factor applied to reach SI.
    pub factor: f64,
    /// The SI unit.
    pub to: String,
}

/// A recorded run: the controls and the measurements, in SI units and the schema's column
/// order, checked.
///
/// # Example
/// ```
/// let csv = "t [s],input.v [mm/s],input.wx [rad/s],input.wy [rad/s],input.wz [rad/s],camera.py [mm],camera.px [mm]\n\
///            0,2,0,0,0,,\n0.5,2,0,0,0,0.1,1.0\n";
/// let data = steer_apps::recorded::RecordedData::read(csv.as_bytes(), "run.csv", &Default::default());
/// // two rows cannot be fitted: the error says how many are needed
/// assert!(data.unwrap_err().to_string().contains("at least 10"));
/// ```
#[derive(Debug, Clone)]
pub struct RecordedData {
    /// The controls `[v, ωx, ωy, ωz]` (m/s, rad/s), held from each time to the next.
    pub inputs: InputSchedule<4>,
    /// The measurements (channels `state`, `camera`, `field` as present).
    pub log: MeasurementLog,
    /// The columns converted to SI.
    pub conversions: Vec<UnitConversion>,
    /// Where the data came from.
    pub source: String,
}

/// How one CSV column feeds the data.
#[derive(Debug, Clone, Copy)]
struct ColumnUse {
    /// Index into the present channels.
    channel: usize,
    /// Index of the output within the schema's channel.
    output: usize,
    factor: f64,
}

/// A channel present in the file.
struct Present {
    schema: usize,
    /// Which CSV column holds each output, in the schema's order.
    columns: Vec<usize>,
    /// The field's direction is written as a field (T, mT, µT): each row is normalized.
    as_field: Option<bool>,
}

impl RecordedData {
    /// Reads a recorded CSV file.
    ///
    /// # Errors
    /// [`StudyError::Input`] naming the file, line and column: a missing, unknown, repeated or
    /// misnamed column, a unit that is not the expected one (or a convertible one), a number
    /// that is not finite, a row out of time order, a repeated time, a measurement before the
    /// first control, a partly filled sensor, too few rows, or a file over the limits.
    ///
    /// # Example
    /// ```
    /// use steer_apps::recorded::RecordedData;
    /// let file = std::env::temp_dir().join(format!("steer-doc-recorded-{}.csv", std::process::id()));
    /// let mut csv = String::from("t [s],input.v [m/s],input.wx [rad/s],input.wy [rad/s],input.wz [rad/s],camera.px [m],camera.py [m]\n");
    /// for k in 0..12 { csv += &format!("{},0.002,0,0,0,{},0\n", k as f64 * 0.5, k as f64 * 1e-3); }
    /// std::fs::write(&file, csv)?;
    /// let data = RecordedData::load(&file, &Default::default())?;
    /// assert_eq!((data.log.records().len(), data.source.as_str()), (12, file.display().to_string().as_str()));
    /// assert!(RecordedData::load("no/such/run.csv".as_ref(), &Default::default()).unwrap_err().to_string().contains("no/such/run.csv"));
    /// # std::fs::remove_file(&file)?;
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn load(path: &Path, limits: &RecordedLimits) -> Result<Self, StudyError> {
        let file = std::fs::File::open(path)
            .map_err(|e| InputError::file(&path.display().to_string(), e.to_string()))?;
        Self::read(file, &path.display().to_string(), limits)
    }

    /// Reads recorded CSV text from `reader` (`source` names it in errors).
    ///
    /// # Errors
    /// As [`RecordedData::load`].
    ///
    /// # Example
    /// ```
    /// let mut csv = String::from("t [s],input.v [mm/s],input.wx [deg/s],input.wy [rad/s],input.wz [rad/s],camera.px [mm],camera.py [mm]\n");
    /// for k in 0..12 {
    ///     csv += &format!("{},2,0,0,0,{},0\n", k as f64 * 0.5, k as f64);
    /// }
    /// let data = steer_apps::recorded::RecordedData::read(csv.as_bytes(), "run.csv", &Default::default())?;
    /// assert_eq!(data.inputs.values()[0][0], 0.002); // mm/s → m/s
    /// assert_eq!(data.log.records()[3].value[0], 0.003); // mm → m
    /// assert_eq!(data.conversions.len(), 4);
    /// # Ok::<(), steer_apps::StudyError>(())
    /// ```
    pub fn read<R: Read>(
        reader: R,
        source: &str,
        limits: &RecordedLimits,
    ) -> Result<Self, StudyError> {
        let at = |line: u64, column: usize, why: String| {
            StudyError::Input(InputError::at(
                source,
                line,
                (column != 0).then_some(column),
                why,
            ))
        };
        let mut bounded = Bounded {
            inner: reader,
            left: limits.max_bytes,
            max: limits.max_bytes,
            line: 0,
        };
        let mut csv = csv::ReaderBuilder::new()
            .has_headers(true)
            .flexible(false)
            .trim(csv::Trim::All)
            .comment(Some(b'#'))
            .from_reader(&mut bounded);
        let header: Vec<String> = csv
            .headers()
            .map_err(|e| at(1, 0, e.to_string()))?
            .iter()
            .map(str::to_string)
            .collect();
        let (time_factor, present, uses, conversions) =
            Self::columns(&header).map_err(|(column, why)| at(1, column, why))?;
        let channels: Vec<SensorChannel> = present
            .iter()
            .filter(|p| SCHEMA[p.schema].0 != RECORDED_INPUT)
            .map(|p| {
                let (name, outputs) = SCHEMA[p.schema];
                let signals: Vec<Signal> = outputs
                    .iter()
                    .map(|(o, q)| Signal::new(o, q.si()))
                    .collect();
                SensorChannel::new(name, &signals)
            })
            .collect();
        let input_channel = present
            .iter()
            .position(|p| SCHEMA[p.schema].0 == RECORDED_INPUT);
        let Some(input_channel) = input_channel else {
            return Err(at(
                1,
                0,
                "no `input.*` columns: give input.v [m/s], input.wx, input.wy, input.wz [rad/s]"
                    .into(),
            ));
        };
        let log_index = |channel: usize| {
            // the log's channels are the present ones without the input
            if channel > input_channel {
                channel - 1
            } else {
                channel
            }
        };
        let mut inputs = InputSchedule::new();
        let mut log = MeasurementLog::new(channels).map_err(|e| at(1, 0, e.to_string()))?;
        let mut last_t = f64::NEG_INFINITY;
        let mut last_per_channel = vec![(f64::NEG_INFINITY, 0u64); present.len()];
        let mut rows = 0usize;
        let mut record = csv::StringRecord::new();
        let mut values: Vec<Vec<Option<f64>>> = present
            .iter()
            .map(|p| vec![None; p.columns.len()])
            .collect();
        loop {
            match csv.read_record(&mut record) {
                Ok(true) => {}
                Ok(false) => break,
                Err(e) => {
                    let line = e.position().map_or(0, csv::Position::line);
                    return Err(at(line, 0, e.to_string()));
                }
            }
            let line = record.position().map_or(0, csv::Position::line);
            rows += 1;
            if rows > limits.max_rows {
                return Err(at(
                    line,
                    0,
                    format!(
                        "more than {} rows (RecordedLimits::max_rows)",
                        limits.max_rows
                    ),
                ));
            }
            let number = |column: usize| -> Result<Option<f64>, StudyError> {
                let cell = record.get(column).unwrap_or("");
                if cell.is_empty() {
                    return Ok(None);
                }
                match cell.parse::<f64>() {
                    Ok(v) if v.is_finite() => Ok(Some(v)),
                    Ok(_) => Err(at(line, column + 1, format!("`{cell}` is not finite"))),
                    Err(_) => Err(at(line, column + 1, format!("`{cell}` is not a number"))),
                }
            };
            let t =
                number(0)?.ok_or_else(|| at(line, 1, "the time is empty".into()))? * time_factor;
            if t < last_t {
                return Err(at(
                    line,
                    1,
                    format!(
                        "t = {t} s is before the previous row's {last_t} s: rows must be in time order"
                    ),
                ));
            }
            last_t = t;
            for v in &mut values {
                v.fill(None);
            }
            for (column, u) in uses.iter().enumerate() {
                if let Some(u) = u
                    && let Some(v) = number(column)?
                {
                    values[u.channel][u.output] = Some(v * u.factor);
                }
            }
            let mut filled_any = false;
            for (channel, v) in values.iter().enumerate() {
                let filled = v.iter().filter(|x| x.is_some()).count();
                if filled == 0 {
                    continue;
                }
                let name = SCHEMA[present[channel].schema].0;
                if filled < v.len() {
                    let missing = v.iter().position(Option::is_none).unwrap_or(0);
                    return Err(at(
                        line,
                        present[channel].columns[missing] + 1,
                        format!(
                            "sensor `{name}` is only partly filled: give all its outputs or none"
                        ),
                    ));
                }
                filled_any = true;
                let (previous, previous_line) = last_per_channel[channel];
                if t - previous < MIN_SAMPLE_SPACING_S {
                    return Err(at(
                        line,
                        1,
                        if t.to_bits() == previous.to_bits() {
                            format!("`{name}` has a second row at t = {t} s (line {previous_line})")
                        } else {
                            format!(
                                "`{name}` samples {:.3e} s apart (lines {previous_line} and {line}): closer than {MIN_SAMPLE_SPACING_S} s means the time column is not in seconds",
                                t - previous
                            )
                        },
                    ));
                }
                last_per_channel[channel] = (t, line);
                let mut value: Vec<f64> = v.iter().map(|x| x.unwrap_or(f64::NAN)).collect();
                if present[channel].as_field == Some(true) {
                    // a field in T: the sensor model measures its direction
                    let norm = value.iter().map(|x| x * x).sum::<f64>().sqrt();
                    if norm.is_nan() || norm <= 0.0 {
                        return Err(at(
                            line,
                            0,
                            "the field is zero: its direction is undefined".into(),
                        ));
                    }
                    value.iter_mut().for_each(|x| *x /= norm);
                }
                if channel == input_channel {
                    inputs
                        .push(t, SVector::from_column_slice(&value))
                        .map_err(|e| at(line, 0, e.to_string()))?;
                } else {
                    if inputs.times().is_empty() {
                        return Err(at(
                            line,
                            0,
                            format!(
                                "`{name}` at t = {t} s comes before the first input row: the controls must start first"
                            ),
                        ));
                    }
                    log.push(t, log_index(channel), value)
                        .map_err(|e| at(line, 0, e.to_string()))?;
                }
            }
            if !filled_any {
                return Err(at(line, 0, "the row fills no column".into()));
            }
        }
        if inputs.times().len() < 2 {
            return Err(InputError::file(
                source,
                format!(
                    "{} input rows; at least 2 are needed (the controls from start to end)",
                    inputs.times().len()
                ),
            )
            .into());
        }
        if log.records().len() < MIN_MEASUREMENT_ROWS {
            return Err(InputError::file(
                source,
                format!(
                    "{} measurement rows; a fit needs at least {MIN_MEASUREMENT_ROWS} (it estimates the parameter, Q and R)",
                    log.records().len()
                ),
            )
            .into());
        }
        Ok(Self {
            inputs,
            log,
            conversions,
            source: source.into(),
        })
    }

    /// Matches the header to the schema: the time's factor, the present channels, each
    /// column's use, and the conversions. Errors carry the 1-based column.
    #[expect(
        clippy::type_complexity,
        reason = "the header's four findings, used once by `read`"
    )]
    fn columns(
        header: &[String],
    ) -> Result<
        (
            f64,
            Vec<Present>,
            Vec<Option<ColumnUse>>,
            Vec<UnitConversion>,
        ),
        (usize, String),
    > {
        let parse = |cell: &str| -> (String, String) {
            match cell.split_once('[') {
                Some((name, rest)) => (
                    name.trim().to_string(),
                    rest.trim_end().trim_end_matches(']').trim().to_string(),
                ),
                None => (cell.trim().to_string(), String::new()),
            }
        };
        let mut conversions = Vec::new();
        let (name, unit) = parse(header.first().map_or("", String::as_str));
        let time_factor = match (name.as_str(), Quantity::Time.factor(&unit)) {
            ("t", Some(f)) => f,
            ("t", None) => {
                return Err((
                    1,
                    format!("`t [{unit}]`: the time is in {}", Quantity::Time.expected()),
                ));
            }
            _ => return Err((1, "the first column must be `t [s]`".into())),
        };
        if time_factor.to_bits() != 1.0f64.to_bits() {
            conversions.push(UnitConversion {
                column: header[0].clone(),
                factor: time_factor,
                to: "s".into(),
            });
        }
        let mut present: Vec<Present> = Vec::new();
        let mut uses = vec![None; header.len()];
        for (j, cell) in header.iter().enumerate().skip(1) {
            let (name, unit) = parse(cell);
            let Some((sensor, output)) = name.split_once('.') else {
                return Err((
                    j + 1,
                    format!("column `{cell}` must be named `sensor.output [unit]`"),
                ));
            };
            let Some(schema) = SCHEMA.iter().position(|(s, _)| *s == sensor) else {
                return Err((
                    j + 1,
                    format!(
                        "unknown sensor `{sensor}` (column `{cell}`): recorded data holds input, state, camera and field"
                    ),
                ));
            };
            let outputs = SCHEMA[schema].1;
            let Some(k) = outputs.iter().position(|(o, _)| *o == output) else {
                let names: Vec<&str> = outputs.iter().map(|(o, _)| *o).collect();
                return Err((
                    j + 1,
                    format!(
                        "`{sensor}` has no output `{output}`: its outputs are {}",
                        names.join(", ")
                    ),
                ));
            };
            let quantity = outputs[k].1;
            let Some(factor) = quantity.factor(&unit) else {
                return Err((
                    j + 1,
                    format!(
                        "`{cell}`: the unit [{unit}] is not one {sensor}.{output} can be written in; give {}",
                        quantity.expected()
                    ),
                ));
            };
            if factor.to_bits() != 1.0f64.to_bits() {
                conversions.push(UnitConversion {
                    column: cell.clone(),
                    factor,
                    to: quantity.si().into(),
                });
            }
            let channel = match present.iter().position(|p| p.schema == schema) {
                Some(c) => c,
                None => {
                    present.push(Present {
                        schema,
                        columns: vec![usize::MAX; outputs.len()],
                        as_field: None,
                    });
                    present.len() - 1
                }
            };
            if present[channel].columns[k] != usize::MAX {
                return Err((
                    j + 1,
                    format!(
                        "`{sensor}.{output}` appears twice (columns {} and {})",
                        present[channel].columns[k] + 1,
                        j + 1
                    ),
                ));
            }
            present[channel].columns[k] = j;
            if quantity == Quantity::FieldDirection {
                let as_field = !matches!(unit.trim(), "" | "1");
                match present[channel].as_field {
                    Some(other) if other != as_field => {
                        return Err((
                            j + 1,
                            format!(
                                "`{cell}`: write all of `{sensor}`'s columns as a direction or all as a field"
                            ),
                        ));
                    }
                    _ => present[channel].as_field = Some(as_field),
                }
            }
            uses[j] = Some(ColumnUse {
                channel,
                output: k,
                factor,
            });
        }
        for p in &present {
            let (sensor, outputs) = SCHEMA[p.schema];
            if let Some(k) = p.columns.iter().position(|c| *c == usize::MAX) {
                return Err((
                    header.len(),
                    format!(
                        "`{sensor}.{}` is missing: `{sensor}` needs all of its outputs",
                        outputs[k].0
                    ),
                ));
            }
        }
        Ok((time_factor, present, uses, conversions))
    }
}

/// Longest line of a recorded CSV, bytes.
const MAX_LINE_BYTES: usize = 1 << 16;

/// A reader that fails, instead of ending, once more than `max` bytes would be read or a line
/// grows past [`MAX_LINE_BYTES`].
struct Bounded<R> {
    inner: R,
    left: u64,
    max: u64,
    line: usize,
}

impl<R: Read> Read for Bounded<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        if self.left == 0 {
            // at the limit: the input is over it only if there is more
            let mut probe = [0u8; 1];
            return match self.inner.read(&mut probe)? {
                0 => Ok(0),
                _ => Err(std::io::Error::other(format!(
                    "larger than {} bytes (RecordedLimits::max_bytes)",
                    self.max
                ))),
            };
        }
        let n = buf
            .len()
            .min(usize::try_from(self.left).unwrap_or(usize::MAX));
        let got = self.inner.read(&mut buf[..n])?;
        self.left = self.left.saturating_sub(got as u64);
        // a line (a CSV record) is short: a file without line ends is not a CSV, and the CSV
        // reader would hold all of it as one field
        for b in &buf[..got] {
            if *b == b'\n' {
                self.line = 0;
            } else {
                self.line += 1;
                if self.line > MAX_LINE_BYTES {
                    return Err(std::io::Error::other(format!(
                        "a line longer than {MAX_LINE_BYTES} bytes: not a recorded CSV"
                    )));
                }
            }
        }
        Ok(got)
    }
}

/// How `needle identify --data` fits recorded data.
///
/// # Example
/// ```
/// let s = steer_apps::recorded::RecordedFitSettings::default();
/// assert_eq!((s.parameter_guess, s.max_iterations), (15.0, 100));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RecordedFitSettings {
    /// The model to fit.
    pub model: NeedleModelKind,
    /// Initial guess of the parameter (κ or 1/ℓ), 1/m: within [1e-6, 1e6].
    pub parameter_guess: f64,
    /// EM iteration limit.
    pub max_iterations: usize,
    /// EM tolerance: largest relative change of the parameter, Q and R between iterations.
    pub tolerance: f64,
    /// E-step: stop the IEKS when x₀ moves less than this many prior standard deviations.
    pub ieks_tolerance: f64,
    /// E-step: at most this many EKS passes per EM iteration (1 = plain EM).
    pub ieks_passes: usize,
}

impl Default for RecordedFitSettings {
    fn default() -> Self {
        Self {
            model: NeedleModelKind::Mnm,
            parameter_guess: 15.0,
            max_iterations: 100,
            tolerance: 1e-3,
            ieks_tolerance: 1e-2,
            ieks_passes: 20,
        }
    }
}

impl RecordedFitSettings {
    /// Checks every setting, naming the option.
    ///
    /// # Errors
    /// [`StudyError::Config`].
    ///
    /// # Example
    /// ```
    /// let s = steer_apps::recorded::RecordedFitSettings { parameter_guess: 0.0, ..Default::default() };
    /// assert!(s.validate().unwrap_err().to_string().contains("guess"));
    /// ```
    pub fn validate(&self) -> Result<(), StudyError> {
        let bad = |why: String| Err(StudyError::Config(why));
        let g = self.parameter_guess;
        if !(g.is_finite() && (1e-6..=1e6).contains(&g)) {
            return bad(format!(
                "the parameter guess {g:?} 1/m must lie in [1e-6, 1e6] 1/m"
            ));
        }
        if self.max_iterations == 0 || self.ieks_passes == 0 {
            return bad("the EM iterations and the IEKS passes must be at least 1".into());
        }
        for (name, v) in [
            ("tolerance", self.tolerance),
            ("ieks tolerance", self.ieks_tolerance),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("the {name} {v:?} must be finite and > 0"));
            }
        }
        Ok(())
    }
}

/// One sensor's identified noise.
///
/// # Example
/// ```
/// # use steer_apps::recorded::{fit_recorded, RecordedData, RecordedFitSettings};
/// # let mut csv = String::from("t [s],input.v [m/s],input.wx [rad/s],input.wy [rad/s],input.wz [rad/s],camera.px [m],camera.py [m]\n");
/// # for k in 0..12 { csv += &format!("{},0.002,0,0,0,{},{}\n", k as f64 * 0.5, k as f64 * 1e-3, if k % 2 == 0 { 5e-5 } else { -5e-5 }); }
/// # let data = RecordedData::read(csv.as_bytes(), "run.csv", &Default::default())?;
/// let fit = fit_recorded(&data, &RecordedFitSettings { max_iterations: 2, ..Default::default() })?;
/// let camera = fit.r.iter().find(|n| n.sensor == "camera").expect("the camera's noise");
/// let trace: f64 = (0..camera.matrix.len()).map(|i| camera.matrix[i][i]).sum();
/// assert!((camera.trace_over_n - trace / camera.matrix.len() as f64).abs() <= 1e-12 * trace);
/// assert!(camera.trace_over_n >= 2.5e-9); // never below the camera's floor
/// # Ok::<(), steer_apps::StudyError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecordedNoise {
    /// The sensor.
    pub sensor: String,
    /// R, rows (SI units squared).
    pub matrix: Vec<Vec<f64>>,
    /// tr(R)/n.
    pub trace_over_n: f64,
}

/// What EM found in recorded data (the keys of `needle identify --data`'s JSON).
///
/// # Example
/// ```no_run
/// use steer_apps::recorded::{fit_recorded, RecordedData, RecordedFitSettings};
/// let data = RecordedData::load("run.csv".as_ref(), &Default::default())?;
/// let fit = fit_recorded(&data, &RecordedFitSettings::default())?;
/// println!("κ = {} 1/m after {} iterations", fit.parameter, fit.iterations);
/// # Ok::<(), steer_apps::StudyError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecordedFit {
    /// κ̂ or 1/ℓ̂, 1/m.
    pub parameter: f64,
    /// Its name.
    pub parameter_name: String,
    /// Q per second, 9×9, rows.
    pub q_per_second: Vec<Vec<f64>>,
    /// tr/3 of Q's p, h and B blocks.
    pub q_block_traces: [f64; 3],
    /// R per sensor.
    pub r: Vec<RecordedNoise>,
    /// How EM ended.
    pub status: Outcome,
    /// EM iterations.
    pub iterations: usize,
    /// Log-likelihood per iteration.
    pub log_likelihood: Vec<f64>,
    /// The parameter per iteration.
    pub parameter_history: Vec<f64>,
    /// How often an R floor was applied.
    pub floors_applied: usize,
    /// The columns converted to SI.
    pub units_converted: Vec<UnitConversion>,
}

impl RecordedFit {
    /// `needle identify --data --json`'s object: the fit's fields (checked finite), the wall
    /// time, the model and the data file.
    ///
    /// # Errors
    /// As [`super::report_json`].
    ///
    /// # Example
    /// ```
    /// # use steer_apps::recorded::{fit_recorded, RecordedData, RecordedFitSettings};
    /// # let mut csv = String::from("t [s],input.v [m/s],input.wx [rad/s],input.wy [rad/s],input.wz [rad/s],camera.px [m],camera.py [m]\n");
    /// # for k in 0..12 { csv += &format!("{},0.002,0,0,0,{},0\n", k as f64 * 0.5, k as f64 * 1e-3); }
    /// # let data = RecordedData::read(csv.as_bytes(), "run.csv", &Default::default())?;
    /// use steer_apps::thesis::NeedleModelKind;
    /// let fit = fit_recorded(&data, &RecordedFitSettings { max_iterations: 2, ..Default::default() })?;
    /// let json = fit.to_json(NeedleModelKind::Mnm, "run.csv".as_ref(), 1.5)?;
    /// assert_eq!((json["wall_seconds"].as_f64(), json["data"].as_str()), (Some(1.5), Some("run.csv")));
    /// assert_eq!(json["parameter"].as_f64(), Some(fit.parameter));
    /// # Ok::<(), steer_apps::StudyError>(())
    /// ```
    pub fn to_json(
        &self,
        model: NeedleModelKind,
        data: &Path,
        wall_seconds: f64,
    ) -> Result<serde_json::Value, StudyError> {
        let mut report = super::report_json(self)?;
        report["wall_seconds"] = serde_json::json!(wall_seconds);
        report["model"] = serde_json::json!(model);
        report["data"] = serde_json::json!(data);
        Ok(report)
    }
}

/// Fits the needle model of `settings` to recorded data by EM: κ (or 1/ℓ), Q (block-scalar
/// over p, h, B) and R per sensor (scalar; the camera's floored at 2.5e-9 m² as in the thesis),
/// from a prior at the first measurements.
///
/// # Errors
/// [`StudyError::Config`] for invalid settings or a sensor the models do not have; otherwise
/// as EM ([`StudyError::Estimation`]).
///
/// # Example
/// A straight insertion at 2 mm/s seen by the camera for 5.5 s:
/// ```
/// use steer_apps::recorded::{fit_recorded, RecordedData, RecordedFitSettings};
/// let mut csv = String::from("t [s],input.v [m/s],input.wx [rad/s],input.wy [rad/s],input.wz [rad/s],camera.px [m],camera.py [m]\n");
/// for k in 0..12 { csv += &format!("{},0.002,0,0,0,{},0\n", k as f64 * 0.5, k as f64 * 1e-3); }
/// let data = RecordedData::read(csv.as_bytes(), "run.csv", &Default::default())?;
/// let fit = fit_recorded(&data, &RecordedFitSettings { max_iterations: 2, ..Default::default() })?;
/// assert!(fit.iterations <= 2 && fit.log_likelihood.len() == fit.iterations);
/// assert!(fit.parameter.is_finite() && fit.parameter_history.len() == fit.iterations);
/// # Ok::<(), steer_apps::StudyError>(())
/// ```
pub fn fit_recorded(
    data: &RecordedData,
    settings: &RecordedFitSettings,
) -> Result<RecordedFit, StudyError> {
    fit_recorded_with_progress(data, settings, &EmProgress::default())
}

/// [`fit_recorded`], with `progress` called after every EM iteration.
///
/// # Errors
/// As [`fit_recorded`].
///
/// # Example
/// The hook sees every iteration:
/// ```
/// use std::sync::{Arc, atomic::{AtomicUsize, Ordering}};
/// use steer_apps::recorded::{fit_recorded_with_progress, RecordedData, RecordedFitSettings};
/// use steer_observers::EmProgress;
/// let mut csv = String::from("t [s],input.v [m/s],input.wx [rad/s],input.wy [rad/s],input.wz [rad/s],camera.px [m],camera.py [m]\n");
/// for k in 0..12 { csv += &format!("{},0.002,0,0,0,{},0\n", k as f64 * 0.5, k as f64 * 1e-3); }
/// let data = RecordedData::read(csv.as_bytes(), "run.csv", &Default::default())?;
/// let seen = Arc::new(AtomicUsize::new(0));
/// let counter = Arc::clone(&seen);
/// let progress = EmProgress::new(move |_, _| { counter.fetch_add(1, Ordering::Relaxed); });
/// let fit = fit_recorded_with_progress(&data, &RecordedFitSettings { max_iterations: 2, ..Default::default() }, &progress)?;
/// assert_eq!(seen.load(Ordering::Relaxed), fit.iterations);
/// # Ok::<(), steer_apps::StudyError>(())
/// ```
pub fn fit_recorded_with_progress(
    data: &RecordedData,
    settings: &RecordedFitSettings,
    progress: &EmProgress,
) -> Result<RecordedFit, StudyError> {
    settings.validate()?;
    match settings.model {
        NeedleModelKind::Mnm => fit_with(MagneticNeedle::default(), data, settings, progress),
        NeedleModelKind::Binm => fit_with(BicycleNeedle::default(), data, settings, progress),
    }
}

fn rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
        .collect()
}

fn fit_with<P>(
    plant: P,
    data: &RecordedData,
    s: &RecordedFitSettings,
    progress: &EmProgress,
) -> Result<RecordedFit, StudyError>
where
    P: Plant<9, 4, 1> + Copy + Send + Sync + 'static,
{
    let log = &data.log;
    let guess = s.parameter_guess;
    let q_guess = SMatrix::<f64, 9, 9>::from_diagonal(&SVector::from([
        1e-6, 1e-6, 1e-6, 1e-4, 1e-4, 1e-4, 1e-7, 1e-7, 1e-7,
    ]));
    let mut model = StateSpaceModel::new(
        Discretized::new(plant, Rk4),
        SVector::from([guess]),
        ProcessNoise::PerSecond(q_guess),
    )?;
    let mut em = EmSettings {
        max_iterations: s.max_iterations,
        tolerance: s.tolerance,
        q_structure: Structure::BlockScalar(3),
        r_structure: Structure::Scalar,
        progress: progress.clone(),
        ..EmSettings::default()
    };
    em.initial_condition.tolerance = s.ieks_tolerance;
    em.initial_condition.max_passes = s.ieks_passes;
    let first = |name: &str| {
        log.sensor_index(name)
            .ok()
            .and_then(|j| log.records().iter().find(|r| r.sensor == j))
    };
    let mut x0 = SVector::from([0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, -1.0, 0.0]);
    for c in log.channels() {
        model = match c.name.as_str() {
            "state" => model.with_sensor(
                SensorModel::<_, 9>::new(
                    "state",
                    FullState::new(MagneticNeedle::default().states()),
                ),
                DMatrix::identity(9, 9) * 1e-6,
            )?,
            "camera" => {
                em = em.with_r_floor("camera", 2.5e-9);
                model.with_sensor(
                    SensorModel::<_, 2>::new("camera", PositionCameraXY),
                    DMatrix::identity(2, 2) * 1e-8,
                )?
            }
            "field" => model.with_sensor(
                SensorModel::<_, 3>::new("field", FieldSensor),
                DMatrix::identity(3, 3) * 1e-10,
            )?,
            other => {
                return Err(StudyError::Config(format!(
                    "{}: sensor `{other}` is not one the needle models have",
                    data.source
                )));
            }
        };
    }
    if let Some(r) = first("state") {
        x0 = SVector::from_iterator(r.value.iter().copied());
    } else {
        if let Some(r) = first("camera") {
            x0[0] = r.value[0];
            x0[1] = r.value[1];
        }
        if let Some(r) = first("field") {
            // the tip starts aligned with the field (no steering torque at insertion)
            for i in 0..3 {
                x0[3 + i] = r.value[i];
                x0[6 + i] = r.value[i];
            }
        }
    }
    let prior = Gaussian::new(x0, SMatrix::<f64, 9, 9>::identity() * 1e-6)
        .map_err(|e| StudyError::Config(format!("{}: prior: {e}", data.source)))?;
    let t0 = data.inputs.times().first().copied().unwrap_or(0.0);
    let problem = EstimationProblem::new(&model, prior, t0, &data.inputs, log)?
        .with_parameter_prior(SMatrix::<f64, 1, 1>::new(guess * guess))?;
    let result = identify(&problem, &em)?;
    let q = DMatrix::from_column_slice(9, 9, result.q.as_slice());
    let block = |k: usize| (3 * k..3 * k + 3).map(|i| q[(i, i)]).sum::<f64>() / 3.0;
    let fit = RecordedFit {
        parameter: result.params[0],
        parameter_name: s.model.parameter_name().into(),
        q_per_second: rows(&q),
        q_block_traces: [block(0), block(1), block(2)],
        r: result
            .r
            .iter()
            .map(|(n, m)| RecordedNoise {
                sensor: n.clone(),
                matrix: rows(m),
                trace_over_n: m.trace() / m.nrows().max(1) as f64,
            })
            .collect(),
        status: result.outcome,
        iterations: result.history.len(),
        log_likelihood: result.history.iter().map(|h| h.log_likelihood).collect(),
        parameter_history: result.history.iter().map(|h| h.params[0]).collect(),
        floors_applied: result.floors_applied,
        units_converted: data.conversions.clone(),
    };
    let finite = fit.parameter.is_finite()
        && fit.q_per_second.iter().flatten().all(|v| v.is_finite())
        && fit
            .r
            .iter()
            .all(|r| r.matrix.iter().flatten().all(|v| v.is_finite()));
    if !finite {
        return Err(StudyError::Config(format!(
            "{}: EM ended with non-finite estimates (status {:?})",
            data.source, fit.status
        )));
    }
    Ok(fit)
}
