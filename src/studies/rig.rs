//! Running the needle on a rig over OpenIGTLink: the TOML rig file, the rig simulator that
//! `rig-sim` serves (a simulated tip needle behind a tracker and a field/insertion device), and
//! `needle track --rig`, which drives any such rig with the code that would drive hardware.

use std::path::Path as FsPath;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, channel};
use std::time::{Duration, Instant};

use nalgebra::SVector;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};
use steer_adapters::igtl::{
    Extract, IgtlActuator, IgtlConnection, IgtlSensor, IgtlServer, LinkSettings, MM_PER_M, Message,
    SlicerStream, Status, Timestamp, Transform,
};
use steer_adapters::{LatePolicy, LogEntry, Pacing, RunSettings, Runner, SimulatedPlant};
use steer_controllers::paths::Path;
use steer_framework::{Actuator, Plant, Sensor};
use steer_plants::{FullState, TipNeedle, tip_needle::DEFAULT_KAPPA_PER_TESLA};

use super::StudyError;
use super::tracking::{TrackConfig, TrackStep, estimator, lyapunov_law, tracker};

/// The device name under which `rig-sim` also publishes the true tip (simulation only: a real
/// rig has no such device; `needle track --rig` uses it for the error when present).
pub const TRUE_TIP_DEVICE: &str = "TrueTip";

/// The link section of a rig file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigLink {
    /// The rig's OpenIGTLink server (default `127.0.0.1:18944`).
    #[serde(default = "default_address")]
    pub address: String,
}

fn default_address() -> String {
    steer_adapters::igtl::DEFAULT_ADDRESS.into()
}

/// The tracker (camera node) section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigTracker {
    /// Device name of its TRANSFORM messages (position in mm, tool axis = the heading).
    pub device: String,
    /// Frame rate, Hz.
    pub rate_hz: f64,
}

/// The field and insertion device section: it takes SENSOR `[v (m/s), Bx, By, Bz (T)]` and
/// answers STATUS.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigField {
    /// Device name of the commands.
    pub device: String,
    /// Largest field per axis, T.
    pub max_field_t: f64,
    /// Largest insertion speed, m/s.
    pub max_speed_m_per_s: f64,
    /// How long a command may wait for its STATUS, ms.
    #[serde(default = "default_reply_ms")]
    pub reply_timeout_ms: u64,
}

fn default_reply_ms() -> u64 {
    200
}

/// The simulator section (read by `rig-sim`; `speed_up` also paces the client).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigSimulation {
    /// Simulated seconds per wall second (1 on hardware).
    #[serde(default = "default_speed_up")]
    pub speed_up: f64,
    /// Seed of the simulated tracker noise.
    #[serde(default)]
    pub seed: u64,
}

fn default_speed_up() -> f64 {
    1.0
}

/// A rig file: where the devices are, their names, rates and limits.
///
/// ```toml
/// [link]
/// address = "127.0.0.1:18944"
/// [tracker]
/// device = "Tip"
/// rate_hz = 30.0
/// [field]
/// device = "Field"
/// max_field_t = 0.043
/// max_speed_m_per_s = 0.0056
/// [simulation]
/// speed_up = 1.0
/// ```
///
/// # Example
/// ```
/// let rig = steer::studies::RigFile::parse(
///     "[tracker]\ndevice = \"Tip\"\nrate_hz = 30.0\n[field]\ndevice = \"Field\"\nmax_field_t = 0.043\nmax_speed_m_per_s = 0.0056\n",
///     "rig.toml",
/// )?;
/// assert_eq!(rig.link.address, "127.0.0.1:18944");
/// # Ok::<(), steer::studies::StudyError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigFile {
    /// The link.
    #[serde(default = "default_link")]
    pub link: RigLink,
    /// The tracker.
    pub tracker: RigTracker,
    /// The field and insertion device.
    pub field: RigField,
    /// The simulator.
    #[serde(default = "default_simulation")]
    pub simulation: RigSimulation,
}

fn default_link() -> RigLink {
    RigLink {
        address: default_address(),
    }
}

fn default_simulation() -> RigSimulation {
    RigSimulation {
        speed_up: 1.0,
        seed: 0,
    }
}

impl RigFile {
    /// Reads and checks a rig file.
    ///
    /// # Errors
    /// [`StudyError::Config`] naming the file and, for a syntax error, its line.
    ///
    /// # Example
    /// See [`RigFile`].
    pub fn load(path: &FsPath) -> Result<Self, StudyError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| StudyError::Config(format!("{}: {e}", path.display())))?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Parses and checks a rig file's text (`name` in errors).
    ///
    /// # Errors
    /// [`StudyError::Config`].
    ///
    /// # Example
    /// See [`RigFile`].
    pub fn parse(text: &str, name: &str) -> Result<Self, StudyError> {
        let rig: Self =
            toml::from_str(text).map_err(|e| StudyError::Config(format!("{name}: {e}")))?;
        let bad = |why: String| Err(StudyError::Config(format!("{name}: {why}")));
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if rig.link.address.parse::<std::net::SocketAddr>().is_err() {
            return bad(format!(
                "link.address \"{}\" is not IP:port",
                rig.link.address
            ));
        }
        if !positive(rig.tracker.rate_hz) {
            return bad(format!(
                "tracker.rate_hz = {} must be > 0",
                rig.tracker.rate_hz
            ));
        }
        if !(positive(rig.field.max_field_t) && positive(rig.field.max_speed_m_per_s)) {
            return bad("field.max_field_t and field.max_speed_m_per_s must be > 0".into());
        }
        if !positive(rig.simulation.speed_up) {
            return bad(format!(
                "simulation.speed_up = {} must be > 0",
                rig.simulation.speed_up
            ));
        }
        for (what, device) in [
            ("tracker", &rig.tracker.device),
            ("field", &rig.field.device),
        ] {
            if device.is_empty() || device.len() > 20 || device == TRUE_TIP_DEVICE {
                return bad(format!(
                    "{what}.device \"{device}\" must be 1–20 bytes and not \"{TRUE_TIP_DEVICE}\""
                ));
            }
        }
        Ok(rig)
    }

    fn address(&self) -> Result<std::net::SocketAddr, StudyError> {
        self.link
            .address
            .parse()
            .map_err(|e| StudyError::Config(format!("link.address: {e}")))
    }
}

/// Faults `rig-sim` injects, to see a client stop safely (all off by default).
///
/// # Example
/// ```
/// let f = steer::studies::RigFaults { stall_at_s: Some(10.0), ..Default::default() };
/// assert_eq!(f.dropout, 0.0);
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct RigFaults {
    /// Probability that a tracker frame is not sent.
    pub dropout: f64,
    /// From this simulated time on, the tracker sends nothing (a stalled camera), s.
    pub stall_at_s: Option<f64>,
    /// After this many applied commands, every command is refused (a device fault).
    pub refuse_after: Option<usize>,
}

/// What a rig simulation did.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct RigSimReport {
    /// Tracker frames published.
    pub frames: usize,
    /// Commands applied.
    pub commands: usize,
    /// Commands refused (outside the limits).
    pub refused: usize,
    /// Whether a client stopped the device (`safe_stop`).
    pub stopped: bool,
    /// Simulated time at the end, s.
    pub t_end: f64,
}

/// Serves a simulated tip needle from `x0` on the rig's address: TRANSFORM frames of the
/// tracker (and of [`TRUE_TIP_DEVICE`]) at the tracker's rate to every client, commands of the
/// field device applied (zero-order hold from their arrival) or refused outside the limits, each
/// answered with STATUS; `STOP` stops it. Its clock starts when the first client connects and
/// runs `speed_up` times faster than real time until `duration_s` of simulated time, until
/// every client has left, or until `stop` is set. `ready` gets the bound address.
///
/// # Errors
/// [`StudyError::Config`] for an address that cannot be bound or a failed simulation.
///
/// # Example
/// See `rig-sim --help` and the rig tests.
pub fn serve_rig(
    rig: &RigFile,
    x0: SVector<f64, 6>,
    duration_s: f64,
    faults: RigFaults,
    stop: &AtomicBool,
    ready: Option<std::sync::mpsc::Sender<std::net::SocketAddr>>,
) -> Result<RigSimReport, StudyError> {
    let config = |e: &dyn std::fmt::Display| StudyError::Config(format!("rig-sim: {e}"));
    if !(0.0..=1.0).contains(&faults.dropout) {
        return Err(config(&format!(
            "dropout {} must lie in [0, 1]",
            faults.dropout
        )));
    }
    let mut rng = StdRng::seed_from_u64(rig.simulation.seed);
    let server = IgtlServer::bind(rig.address()?).map_err(|e| config(&e))?;
    server.set_nonblocking(true).map_err(|e| config(&e))?;
    if let Some(tx) = ready {
        let _ = tx.send(server.local_addr().map_err(|e| config(&e))?);
    }
    let plant = TipNeedle::default();
    let mut sim = SimulatedPlant::<_, _, 6, 4, 1, 6>::new(
        plant,
        FullState::new(plant.states()),
        x0,
        SVector::from([DEFAULT_KAPPA_PER_TESLA]),
        rig.tracker.rate_hz,
        rig.simulation.seed,
    )
    .map_err(|e| config(&e))?;
    let (tx, commands) = channel::<(usize, Message)>();
    let mut clients: Vec<Option<IgtlConnection>> = Vec::new();
    let mut report = RigSimReport::default();
    // the simulated clock starts with the first client, so its stamps start with the run
    let mut start: Option<Instant> = None;
    let mut had_client = false;
    loop {
        let t = start.map_or(0.0, |s| s.elapsed().as_secs_f64() * rig.simulation.speed_up);
        report.t_end = t;
        if t > duration_s || stop.load(Ordering::Relaxed) {
            break;
        }
        if had_client && clients.iter().all(Option::is_none) {
            break;
        }
        match server.accept() {
            Ok(conn) => {
                let reader = conn.try_clone().map_err(|e| config(&e))?;
                spawn_reader(reader, clients.len(), tx.clone());
                clients.push(Some(conn));
                had_client = true;
                start.get_or_insert_with(Instant::now);
            }
            Err(e) if e.is_timeout() => {}
            Err(e) => return Err(config(&e)),
        }
        while sim.next_stamp().is_some_and(|s| s <= t) {
            let r = sim.read().map_err(|e| config(&e))?;
            let stalled = faults.stall_at_s.is_some_and(|at| r.t >= at);
            if stalled || (faults.dropout > 0.0 && rng.random::<f64>() < faults.dropout) {
                continue;
            }
            let x = sim.state();
            let pose = |v: &SVector<f64, 6>| {
                Message::Transform(Transform::from_position_axis(
                    [v[0] * MM_PER_M, v[1] * MM_PER_M, v[2] * MM_PER_M],
                    [v[3], v[4], v[5]],
                ))
            };
            let (seen, truth) = (pose(&r.value), pose(x));
            for slot in &mut clients {
                if let Some(c) = slot {
                    let stamp = Timestamp::from_seconds(r.t);
                    if c.send(&rig.tracker.device, stamp, &seen).is_err()
                        || c.send(TRUE_TIP_DEVICE, stamp, &truth).is_err()
                    {
                        *slot = None;
                    }
                }
            }
            report.frames += 1;
        }
        serve_commands(
            rig,
            faults,
            &commands,
            &mut clients,
            &mut sim,
            t,
            &mut report,
        );
        std::thread::sleep(Duration::from_micros(200));
    }
    Ok(report)
}

/// A client's receiving half: every message goes to the simulator's loop, tagged with the
/// client; a closed link ends the thread.
fn spawn_reader(
    mut conn: IgtlConnection,
    client: usize,
    tx: std::sync::mpsc::Sender<(usize, Message)>,
) {
    std::thread::spawn(move || {
        loop {
            match conn.receive() {
                Ok(r) => {
                    if tx.send((client, r.message)).is_err() {
                        return;
                    }
                }
                Err(e) if e.is_refused_frame() => {}
                Err(_) => return,
            }
        }
    });
}

fn serve_commands(
    rig: &RigFile,
    faults: RigFaults,
    commands: &Receiver<(usize, Message)>,
    clients: &mut [Option<IgtlConnection>],
    sim: &mut SimulatedPlant<TipNeedle, FullState<6>, 6, 4, 1, 6>,
    t: f64,
    report: &mut RigSimReport,
) {
    while let Ok((client, message)) = commands.try_recv() {
        let reply = match message {
            Message::Sensor(s) if s.data.len() == 4 => {
                let (v, b) = (s.data[0], &s.data[1..]);
                // limits to rounding (1e-9 relative): a saturated law lands on them
                let (v_max, b_max) = (
                    rig.field.max_speed_m_per_s * (1.0 + 1e-9),
                    rig.field.max_field_t * (1.0 + 1e-9),
                );
                if faults.refuse_after.is_some_and(|n| report.commands >= n) {
                    report.refused += 1;
                    Status {
                        code: 2,
                        subcode: 2,
                        error_name: "Fault".into(),
                        message: "injected device fault".into(),
                    }
                } else if !(v.is_finite() && (-1e-15..=v_max).contains(&v))
                    || b.iter().any(|c| !c.is_finite() || c.abs() > b_max)
                {
                    report.refused += 1;
                    Status {
                        code: 10,
                        subcode: 1,
                        error_name: "Limit".into(),
                        message: format!("command {:?} outside the rig's limits", s.data),
                    }
                } else {
                    match sim.command_at(t, &SVector::from_column_slice(&s.data)) {
                        Ok(()) => {
                            report.commands += 1;
                            Status::ok("applied")
                        }
                        Err(e) => Status {
                            code: 2,
                            subcode: 0,
                            error_name: "Error".into(),
                            message: e.to_string(),
                        },
                    }
                }
            }
            Message::Sensor(s) => Status {
                code: 12,
                subcode: 0,
                error_name: "Unknown".into(),
                message: format!("{} values, the rig takes [v, Bx, By, Bz]", s.data.len()),
            },
            Message::String { text, .. } if text == "STOP" => {
                report.stopped = true;
                let _ = sim.safe_stop();
                Status::ok("stopped")
            }
            _ => continue,
        };
        if let Some(Some(c)) = clients.get_mut(client)
            && c.send(
                &rig.field.device,
                Timestamp::from_seconds(t),
                &Message::Status(reply),
            )
            .is_err()
        {
            clients[client] = None;
        }
    }
}

/// `needle track --rig`: the tracking loop (EKF and Lyapunov law) over OpenIGTLink against the
/// rig of `rig`, on the wall clock (times the rig's `speed_up`). Each step's record carries the
/// true tip when the rig publishes [`TRUE_TIP_DEVICE`] (a simulator does). With `slicer`, the
/// planned path goes to 3D Slicer's OpenIGTLinkIF server at that address once, then the
/// estimated tip and the target at every step ([`SlicerStream`]).
///
/// # Errors
/// [`StudyError::Config`] when the rig cannot be reached or the run fails (the devices are
/// stopped first).
///
/// # Example
/// See the rig tests and `needle track --rig`.
pub fn run_track_rig(
    cfg: &TrackConfig,
    path: &dyn Path,
    x0: SVector<f64, 6>,
    rig: &RigFile,
    slicer: Option<std::net::SocketAddr>,
) -> Result<RigTrackReport, StudyError> {
    let config = |e: &dyn std::fmt::Display| StudyError::Config(format!("rig: {e}"));
    let address = rig.address()?;
    let settings = |device: &str| {
        let mut s = LinkSettings::new(address, device);
        s.timeout = Duration::from_millis(rig.field.reply_timeout_ms);
        s
    };
    let camera = IgtlSensor::<6>::connect(settings(&rig.tracker.device), Extract::Pose)
        .map_err(|e| config(&e))?;
    let truth = IgtlSensor::<6>::connect(settings(TRUE_TIP_DEVICE), Extract::Pose)
        .map_err(|e| config(&e))?;
    let field = IgtlActuator::<4>::connect(settings(&rig.field.device)).map_err(|e| config(&e))?;
    let duration = path.length() / cfg.speed;
    let (model, prior) = estimator(cfg, x0)?;
    let mut law = lyapunov_law(cfg, path)?;
    let app = tracker(&model, prior, &mut law, path, cfg)?;
    let mut view = match slicer {
        Some(addr) => {
            let mut s = SlicerStream::connect(addr).map_err(|e| config(&e))?;
            let n = 200;
            let points: Vec<[f64; 3]> = (0..=n)
                .map(|k| {
                    let p = path.at(path.length() * f64::from(k) / f64::from(n)).p;
                    [p[0], p[1], p[2]]
                })
                .collect();
            s.path(0.0, &points).map_err(|e| config(&e))?;
            Some(s)
        }
        None => None,
    };
    let mut app = WithTruth {
        inner: app,
        truth: None,
    };
    let mut run = RunSettings::wall_clock(cfg.control_period, duration);
    run.pacing = Pacing::WallClock {
        late_policy: LatePolicy::Hold,
        late_tolerance_s: cfg.control_period / 2.0,
        poll_interval_s: 5e-4,
        speed_up: rig.simulation.speed_up,
    };
    // a second of wall time without a frame, in run seconds
    run.safety.sensor_timeout_s = rig.simulation.speed_up.max(1.0);
    let mut steps = Vec::new();
    let mut slicer_failures = 0usize;
    let wall = Instant::now();
    let summary = Runner::<4>::new(run)
        .map_err(|e| config(&e))?
        .with_sensor(camera)
        .with_sensor(truth)
        .with_actuator(field)
        .run(&mut app, &mut |e: &LogEntry<
            '_,
            (TrackStep, Option<[f64; 3]>),
        >| {
            if let LogEntry::Step { t, record, .. } = e {
                steps.push((*t, record.0, record.1));
                // the display is not part of the loop: a failed frame is counted, not fatal
                if let Some(s) = view.as_mut() {
                    let step = &record.0;
                    if s.tip(*t, step.estimate, step.estimate_heading).is_err()
                        || s.target(*t, step.target).is_err()
                    {
                        slicer_failures += 1;
                    }
                }
            }
            Ok(())
        })
        .map_err(|e| config(&e))?;
    let errors: Vec<f64> = steps
        .iter()
        .filter_map(|(_, s, truth)| {
            let p = (*truth)?;
            Some(
                ((p[0] - s.target[0]).powi(2)
                    + (p[1] - s.target[1]).powi(2)
                    + (p[2] - s.target[2]).powi(2))
                .sqrt()
                    * 1e3,
            )
        })
        .collect();
    let stats = super::tracking::ErrorStats::of(&errors);
    Ok(RigTrackReport {
        control_steps: summary.control_steps,
        late_steps: summary.late_steps,
        camera_readings: summary.sensors[0].accepted,
        rejected_readings: summary.sensors[0].rejected(),
        avg_error_mm: stats.avg,
        final_error_mm: stats.final_error,
        errors_mm: errors,
        slicer_failures,
        wall_seconds: wall.elapsed().as_secs_f64(),
    })
}

/// The tracking loop's outcome on a rig.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RigTrackReport {
    /// Control steps.
    pub control_steps: usize,
    /// Steps that started late.
    pub late_steps: usize,
    /// Camera readings accepted.
    pub camera_readings: usize,
    /// Camera readings rejected.
    pub rejected_readings: usize,
    /// Mean error of the true tip against the target, mm (NaN without a true tip).
    pub avg_error_mm: f64,
    /// Error at the end, mm.
    pub final_error_mm: f64,
    /// Error per control step, mm.
    pub errors_mm: Vec<f64>,
    /// Steps whose frames to 3D Slicer could not be sent (the run went on).
    pub slicer_failures: usize,
    /// Wall time, s.
    pub wall_seconds: f64,
}

/// The tracking application, with the simulator's true tip (sensor 1) kept for the record.
struct WithTruth<'m> {
    inner: super::tracking::Tracker<'m>,
    truth: Option<[f64; 3]>,
}

impl steer_adapters::ClosedLoop<4> for WithTruth<'_> {
    type Record = (TrackStep, Option<[f64; 3]>);

    fn measure(
        &mut self,
        sensor: usize,
        reading: &steer_framework::Stamped<&[f64]>,
    ) -> Result<(), steer_adapters::BoxError> {
        if sensor == 1 {
            let v = reading.value;
            self.truth = Some([v[0], v[1], v[2]]);
            return Ok(());
        }
        self.inner.measure(sensor, reading)
    }

    fn control(
        &mut self,
        t: f64,
    ) -> Result<(SVector<f64, 4>, Self::Record), steer_adapters::BoxError> {
        let (u, step) = self.inner.control(t)?;
        Ok((u, (step, self.truth)))
    }
}

/// Runs [`serve_rig`] on a thread (for tests and examples) and returns its address, its stop
/// flag and its handle.
///
/// # Errors
/// As [`serve_rig`], when it cannot bind.
///
/// # Example
/// See the rig tests.
#[expect(
    clippy::type_complexity,
    reason = "a thread's handle, its flag and its address"
)]
pub fn spawn_rig(
    rig: &RigFile,
    x0: SVector<f64, 6>,
    duration_s: f64,
    faults: RigFaults,
) -> Result<
    (
        std::net::SocketAddr,
        Arc<AtomicBool>,
        std::thread::JoinHandle<Result<RigSimReport, StudyError>>,
    ),
    StudyError,
> {
    let (tx, rx) = channel();
    let stop = Arc::new(AtomicBool::new(false));
    let (rig, flag) = (rig.clone(), Arc::clone(&stop));
    let handle =
        std::thread::spawn(move || serve_rig(&rig, x0, duration_s, faults, &flag, Some(tx)));
    let addr = rx
        .recv_timeout(Duration::from_secs(5))
        .map_err(|_| StudyError::Config("rig-sim did not start".into()))?;
    Ok((addr, stop, handle))
}
