//! A recorded run as a sensor and an actuator: the readings of a JSON-lines log
//! ([`crate::JsonLinesLog`] with `Safety::log_readings`) come back at their stamps, and the
//! commands a new controller sends are kept beside the recorded ones, so a law can be judged
//! offline on old data.

use std::path::{Path, PathBuf};

use nalgebra::SVector;
use serde::Serialize;
use steer_framework::{Actuator, IoError, Sensor, Stamped};

/// A recording that cannot be used.
///
/// # Example
/// ```
/// let e = steer_runner::Recording::parse("{\"kind\":", "run.jsonl").unwrap_err();
/// assert!(e.to_string().contains("run.jsonl:1"));
/// ```
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReplayError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A line is not a log entry the replay understands.
    #[error("{path}:{line}: {why}")]
    Line {
        /// The file.
        path: String,
        /// 1-based line.
        line: usize,
        /// What is wrong.
        why: String,
    },
    /// No reading of that sensor, or readings of the wrong size.
    #[error("{path}: {why}")]
    Sensor {
        /// The file.
        path: String,
        /// What is wrong.
        why: String,
    },
}

/// One recorded reading.
#[derive(Debug, Clone, PartialEq)]
struct RecordedReading {
    sensor: String,
    t: f64,
    values: Vec<f64>,
}

/// One recorded control step: its time and the command sent.
///
/// # Example
/// ```
/// let log = "{\"kind\":\"step\",\"t\":0.0,\"scheduled_t\":0.0,\"command\":[1.0, 2.0],\"record\":null}\n";
/// let r = steer_runner::Recording::parse(log, "run.jsonl")?;
/// assert_eq!(r.steps()[0], steer_runner::RecordedStep { t: 0.0, command: vec![1.0, 2.0] });
/// # Ok::<(), steer_runner::ReplayError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecordedStep {
    /// Time, s.
    pub t: f64,
    /// The command, SI units.
    pub command: Vec<f64>,
}

/// A parsed JSON-lines run log: its readings (in order) and its control steps.
///
/// # Example
/// ```
/// let log = "{\"kind\":\"step\",\"t\":0.0,\"scheduled_t\":0.0,\"command\":[1.0],\"record\":null}\n\
///            {\"kind\":\"reading\",\"t\":0.1,\"sensor\":\"camera\",\"values\":[0.5]}\n\
///            {\"kind\":\"step\",\"t\":0.2,\"scheduled_t\":0.2,\"command\":[0.5],\"record\":null}\n";
/// let r = steer_runner::Recording::parse(log, "run.jsonl")?;
/// assert_eq!(r.steps().len(), 2);
/// assert_eq!(r.control_period(), Some(0.2));
/// let camera = r.sensor::<1>("camera")?;
/// assert_eq!(steer_framework::Sensor::next_stamp(&camera), Some(0.1));
/// # Ok::<(), steer_runner::ReplayError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    source: String,
    readings: Vec<RecordedReading>,
    steps: Vec<RecordedStep>,
}

fn field<'a>(
    v: &'a serde_json::Value,
    key: &str,
    source: &str,
    line: usize,
) -> Result<&'a serde_json::Value, ReplayError> {
    v.get(key).ok_or_else(|| ReplayError::Line {
        path: source.into(),
        line,
        why: format!("no \"{key}\""),
    })
}

fn number(
    v: &serde_json::Value,
    what: &str,
    source: &str,
    line: usize,
) -> Result<f64, ReplayError> {
    v.as_f64().ok_or_else(|| ReplayError::Line {
        path: source.into(),
        line,
        why: format!("\"{what}\" is not a number"),
    })
}

fn numbers(
    v: &serde_json::Value,
    what: &str,
    source: &str,
    line: usize,
) -> Result<Vec<f64>, ReplayError> {
    v.as_array()
        .ok_or_else(|| ReplayError::Line {
            path: source.into(),
            line,
            why: format!("\"{what}\" is not a list"),
        })?
        .iter()
        .map(|x| number(x, what, source, line))
        .collect()
}

impl Recording {
    /// Reads a JSON-lines log.
    ///
    /// # Errors
    /// [`ReplayError::Io`]; [`ReplayError::Line`] naming the line.
    ///
    /// # Example
    /// ```
    /// let file = std::env::temp_dir().join(format!("steer-doc-run-{}.jsonl", std::process::id()));
    /// std::fs::write(&file, "{\"kind\":\"step\",\"t\":0.0,\"scheduled_t\":0.0,\"command\":[1.0],\"record\":null}\n")?;
    /// assert_eq!(steer_runner::Recording::load(&file)?.steps().len(), 1);
    /// let missing = steer_runner::Recording::load("no/such/run.jsonl".as_ref()).unwrap_err();
    /// assert!(missing.to_string().starts_with("no/such/run.jsonl"));
    /// # std::fs::remove_file(&file)?;
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn load(path: &Path) -> Result<Self, ReplayError> {
        let text =
            steer_framework::files::read_capped(path, steer_framework::files::DATA_FILE_LIMIT)
                .map_err(|source| ReplayError::Io {
                    path: path.into(),
                    source,
                })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Parses a JSON-lines log read from `source` (named in errors). `step` and `reading`
    /// entries are kept, other kinds skipped; a reading with a non-finite stamp or value is
    /// kept as recorded (the runner rejects it on replay, as it did live).
    ///
    /// # Errors
    /// [`ReplayError::Line`] for a line that is not JSON or an entry without its fields.
    pub fn parse(text: &str, source: &str) -> Result<Self, ReplayError> {
        let mut readings = Vec::new();
        let mut steps = Vec::new();
        for (i, raw) in text.lines().enumerate() {
            let line = i + 1;
            if raw.trim().is_empty() {
                continue;
            }
            let v: serde_json::Value =
                serde_json::from_str(raw).map_err(|e| ReplayError::Line {
                    path: source.into(),
                    line,
                    why: format!("not JSON: {e}"),
                })?;
            match field(&v, "kind", source, line)?.as_str() {
                Some("step") => steps.push(RecordedStep {
                    t: number(field(&v, "t", source, line)?, "t", source, line)?,
                    command: numbers(field(&v, "command", source, line)?, "command", source, line)?,
                }),
                Some("reading") => readings.push(RecordedReading {
                    sensor: field(&v, "sensor", source, line)?
                        .as_str()
                        .unwrap_or_default()
                        .to_string(),
                    // a NaN stamp is written as null: keep it NaN
                    t: field(&v, "t", source, line)?.as_f64().unwrap_or(f64::NAN),
                    values: field(&v, "values", source, line)?
                        .as_array()
                        .map(|a| a.iter().map(|x| x.as_f64().unwrap_or(f64::NAN)).collect())
                        .unwrap_or_default(),
                }),
                _ => {}
            }
        }
        Ok(Self {
            source: source.into(),
            readings,
            steps,
        })
    }

    /// The recorded control steps.
    pub fn steps(&self) -> &[RecordedStep] {
        &self.steps
    }

    /// The control period: the time between the first two steps.
    pub fn control_period(&self) -> Option<f64> {
        match self.steps.as_slice() {
            [a, b, ..] => Some(b.t - a.t),
            _ => None,
        }
    }

    /// The last step's time, s.
    ///
    /// # Example
    /// ```
    /// let log = "{\"kind\":\"step\",\"t\":0.0,\"scheduled_t\":0.0,\"command\":[1.0],\"record\":null}\n\
    ///            {\"kind\":\"step\",\"t\":0.2,\"scheduled_t\":0.2,\"command\":[0.5],\"record\":null}\n";
    /// assert_eq!(steer_runner::Recording::parse(log, "run.jsonl")?.duration(), Some(0.2));
    /// assert_eq!(steer_runner::Recording::parse("", "empty.jsonl")?.duration(), None);
    /// # Ok::<(), steer_runner::ReplayError>(())
    /// ```
    pub fn duration(&self) -> Option<f64> {
        self.steps.last().map(|s| s.t)
    }

    /// The readings of `sensor` as a replayed sensor.
    ///
    /// # Errors
    /// [`ReplayError::Sensor`] when the log has no reading of it or one of another size.
    pub fn sensor<const NY: usize>(&self, sensor: &str) -> Result<ReplaySensor<NY>, ReplayError> {
        let mut readings = Vec::new();
        for r in self.readings.iter().filter(|r| r.sensor == sensor) {
            if r.values.len() != NY {
                return Err(ReplayError::Sensor {
                    path: self.source.clone(),
                    why: format!(
                        "a {sensor} reading at t = {} s has {} values, the replay expects {NY}",
                        r.t,
                        r.values.len()
                    ),
                });
            }
            readings.push(Stamped {
                t: r.t,
                value: SVector::from_column_slice(&r.values),
            });
        }
        if readings.is_empty() {
            let mut names: Vec<&str> = self.readings.iter().map(|r| r.sensor.as_str()).collect();
            names.dedup();
            return Err(ReplayError::Sensor {
                path: self.source.clone(),
                why: format!(
                    "no reading of \"{sensor}\" (the log has {}); write the log with \
                     Safety::log_readings",
                    if names.is_empty() {
                        "none".to_string()
                    } else {
                        names.join(", ")
                    }
                ),
            });
        }
        Ok(ReplaySensor {
            name: sensor.into(),
            readings,
            next: 0,
        })
    }
}

/// Recorded readings as a [`Sensor`]: each comes back at its stamp (simulated time: as fast as
/// possible; wall clock: in real time), then [`IoError::EndOfData`] ends the run.
///
/// # Example
/// A recorded reading comes back at its stamp, then the data ends:
/// ```
/// use steer_framework::{IoError, Sensor};
/// let log = "{\"kind\":\"reading\",\"t\":0.1,\"sensor\":\"camera\",\"values\":[0.5, 0.25]}\n";
/// let mut camera = steer_runner::Recording::parse(log, "run.jsonl")?.sensor::<2>("camera")?;
/// assert!(camera.poll(0.05)?.is_none()); // not yet
/// assert_eq!(camera.poll(0.1)?.map(|r| r.value[1]), Some(0.25));
/// assert!(matches!(camera.poll(0.2), Err(IoError::EndOfData { .. })));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct ReplaySensor<const NY: usize> {
    name: String,
    readings: Vec<Stamped<SVector<f64, NY>>>,
    next: usize,
}

impl<const NY: usize> Sensor<NY> for ReplaySensor<NY> {
    fn read(&mut self) -> Result<Stamped<SVector<f64, NY>>, IoError> {
        let r = self
            .readings
            .get(self.next)
            .copied()
            .ok_or_else(|| IoError::EndOfData {
                device: self.name.clone(),
            })?;
        self.next += 1;
        Ok(r)
    }

    fn name(&self) -> &str {
        &self.name
    }

    fn next_stamp(&self) -> Option<f64> {
        self.readings.get(self.next).map(|r| r.t)
    }

    fn poll(&mut self, now: f64) -> Result<Option<Stamped<SVector<f64, NY>>>, IoError> {
        match self.readings.get(self.next) {
            None => Err(IoError::EndOfData {
                device: self.name.clone(),
            }),
            Some(r) if r.t.is_finite() && r.t > now => Ok(None),
            Some(_) => self.read().map(Some),
        }
    }
}

/// A command the replayed controller sent, with the one recorded at that slot.
///
/// # Example
/// A command at a slot the log has, and one at a time it does not:
/// ```
/// use nalgebra::SVector;
/// use steer_runner::{CommandPair, Recording, ReplayActuator};
/// use steer_framework::Actuator;
/// let log = "{\"kind\":\"step\",\"t\":0.0,\"scheduled_t\":0.0,\"command\":[1.0],\"record\":null}\n";
/// let mut a = ReplayActuator::<1>::new(&Recording::parse(log, "run.jsonl")?);
/// a.command_at(0.0, &SVector::from([0.75]))?;
/// a.command_at(0.5, &SVector::from([0.25]))?;
/// assert_eq!(a.pairs()[0], CommandPair { t: 0.0, new: vec![0.75], recorded: Some(vec![1.0]) });
/// assert_eq!(a.pairs()[1].recorded, None);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CommandPair {
    /// Time, s.
    pub t: f64,
    /// The new controller's command.
    pub new: Vec<f64>,
    /// The recorded command at the same time (within 1 µs), if there was one.
    pub recorded: Option<Vec<f64>>,
}

/// The actuator of a replay: it applies nothing, and keeps each command beside the recorded
/// one of the same slot.
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_runner::{Recording, ReplayActuator};
/// use steer_framework::Actuator;
/// let log = "{\"kind\":\"step\",\"t\":0.0,\"scheduled_t\":0.0,\"command\":[1.0],\"record\":null}\n";
/// let mut a = ReplayActuator::<1>::new(&Recording::parse(log, "run.jsonl")?);
/// a.command_at(0.0, &SVector::from([0.75]))?;
/// assert_eq!(a.pairs()[0].recorded, Some(vec![1.0]));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct ReplayActuator<const NU: usize> {
    recorded: Vec<RecordedStep>,
    next: usize,
    pairs: Vec<CommandPair>,
}

impl<const NU: usize> ReplayActuator<NU> {
    /// An actuator for `recording`'s steps.
    pub fn new(recording: &Recording) -> Self {
        Self {
            recorded: recording.steps.clone(),
            next: 0,
            pairs: Vec::new(),
        }
    }

    /// Every command so far, with its recorded counterpart.
    pub fn pairs(&self) -> &[CommandPair] {
        &self.pairs
    }
}

impl<const NU: usize> Actuator<NU> for ReplayActuator<NU> {
    fn command(&mut self, u: &SVector<f64, NU>) -> Result<(), IoError> {
        let t = self.recorded.get(self.next).map_or(f64::NAN, |s| s.t);
        self.command_at(t, u)
    }

    fn command_at(&mut self, t: f64, u: &SVector<f64, NU>) -> Result<(), IoError> {
        while self.recorded.get(self.next).is_some_and(|s| s.t < t - 1e-6) {
            self.next += 1;
        }
        let recorded = self
            .recorded
            .get(self.next)
            .filter(|s| (s.t - t).abs() <= 1e-6)
            .map(|s| s.command.clone());
        if recorded.is_some() {
            self.next += 1;
        }
        self.pairs.push(CommandPair {
            t,
            new: u.iter().copied().collect(),
            recorded,
        });
        Ok(())
    }

    fn safe_stop(&mut self) -> Result<(), IoError> {
        Ok(())
    }

    fn name(&self) -> &str {
        "replay"
    }
}
