//! The rig simulator that `rig-sim` serves: a simulated needle or catheter, through a uniform
//! field or the coils of an eMNS, behind a tracker, a field/insertion device and optionally two
//! cameras, over OpenIGTLink.

use std::cell::{Cell, RefCell};
use std::collections::VecDeque;
use std::rc::Rc;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Sender, channel};
use std::time::{Duration, Instant};

use nalgebra::{SVector, Vector3};
use serde::Serialize;
use steer_cameras::{GreyImage, PinholeCamera, RenderSettings, render_needle};
use steer_framework::{Actuator, IoError, Plant, Sensor, Stamped};
use steer_igtl::{
    CLOCK_DEVICE, IgtlServer, Image, MM_PER_M, Message, Status, Timestamp, Transform,
    lock_step_mark,
};
use steer_plants::{FullState, TipNeedle, tip_needle::DEFAULT_KAPPA_PER_TESLA};
use steer_runner::{FaultySensor, SensorFaults, SimulatedPlant};

use super::server::{Clients, Incoming, encode};
use super::{RigFile, RigPlant, TRUE_TIP_DEVICE, catheter_rig_config};
use crate::catheter_emns::emns_truth;
use crate::catheter_track::{CatheterRig, CatheterTruth, UniformTruth};
use crate::emns_track::emns_device;
use crate::tracking::TrackedDevice;
use crate::{CatheterEmnsSettings, EmnsSettings, StudyError, TrackSettings, TrackTrajectory};

/// Faults `rig-sim` injects, to see a client cope or stop safely (all off by default).
///
/// # Example
/// ```
/// use steer_runner::SensorFaults;
/// let f = steer_apps::rig::RigFaults {
///     tracker: SensorFaults { disconnect_at: Some(10.0), ..Default::default() },
///     ..Default::default()
/// };
/// assert_eq!((f.refuse_after, f.refuse_stop, f.hide_true_tip), (None, false, false));
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RigFaults {
    /// What happens to the tracker's frames on their way to the wire: dropout, delay, jitter,
    /// reordering, a stuck value or clock, NaN, a stamp jump, and `disconnect_at` (the tracker
    /// sends nothing from then on: a stalled camera). Times are the frames' stamps, s.
    pub tracker: SensorFaults,
    /// After this many applied commands, every command is refused (a device fault).
    pub refuse_after: Option<usize>,
    /// The device refuses `STOP` (a failing safe stop).
    pub refuse_stop: bool,
    /// Publish no true tip, as a real rig (whose tip only the tracker sees).
    pub hide_true_tip: bool,
    /// `(from, offset)`: from this time on (s) the tracker's positions are off by `offset` (m),
    /// a tracker that jumps (a lost marker, a swapped tool).
    pub tracker_offset: Option<(f64, [f64; 3])>,
    /// From this time on (s) the tracker reports its x axis reversed (a calibration error).
    pub tracker_mirror_x: Option<f64>,
}

/// What a rig simulation did.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct RigSimReport {
    /// Tracker frames published.
    pub frames: usize,
    /// Camera frame pairs published (with a `[cameras]` section).
    pub camera_frames: usize,
    /// Commands applied.
    pub commands: usize,
    /// Commands refused (outside the limits).
    pub refused: usize,
    /// Whether a client stopped the device (`safe_stop`).
    pub stopped: bool,
    /// Times the watchdog zeroed the field after the commanding client fell silent.
    pub watchdog_stops: usize,
    /// Clients dropped because they did not read what they were sent.
    pub dropped_clients: usize,
    /// Connections refused past the cap.
    pub refused_connections: usize,
    /// Commands refused because another client commands the rig.
    pub read_only_refusals: usize,
    /// Simulated time at the end, s.
    pub t_end: f64,
}

/// Where the simulated device starts.
///
/// # Example
/// ```
/// use steer_apps::rig::RigStart;
/// use steer_apps::needle::TrackTrajectory;
/// let start = RigStart::Needle(TrackTrajectory::Cube);
/// assert!(matches!(start, RigStart::Needle(_)));
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RigStart {
    /// A needle rig: the needle starts where this scenario starts (placed in the calibrated box
    /// when the rig has an eMNS, as [`super::needle_rig_scenario`] places it for the client).
    Needle(TrackTrajectory),
    /// A catheter rig: the catheter starts straight at the cube's first target's length.
    Catheter,
}

/// One tracker frame of a simulated device.
pub(super) struct RigFrame {
    pub(super) t: f64,
    /// What the tracker reports: `[p]` or `[p; h]`, m.
    pub(super) seen: Vec<f64>,
    /// The truth, as `seen`.
    pub(super) truth: Vec<f64>,
    /// The visible end of the device (world points, the tip last), m.
    pub(super) shaft: [Vector3<f64>; 2],
}

/// The two cameras' views of `shaft` in the rig's `frame`-th pair (its noise seeded by the rig's
/// seed and the pair), whatever link serves them.
pub(super) fn render_views(
    cameras: [&PinholeCamera; 2],
    shaft: &[Vector3<f64>; 2],
    frame: usize,
    seed: u64,
) -> [GreyImage; 2] {
    let look = RenderSettings {
        seed: seed.wrapping_add(frame as u64),
        ..RenderSettings::default()
    };
    cameras.map(|cam| render_needle(cam, shaft, &look).0)
}

/// A simulated device behind the rig's ports.
pub(super) trait RigDevice {
    fn next_stamp(&self) -> Option<f64>;
    fn frame(&mut self) -> Result<RigFrame, String>;
    fn apply(&mut self, t: f64, u: &SVector<f64, 4>) -> Result<(), String>;
    fn stop(&mut self);
}

/// A needle device; the eMNS allocates where the tracker saw the tip (`seen`).
struct NeedleRig<'c, D: TrackedDevice> {
    device: D,
    seen: Option<&'c Cell<[f64; 3]>>,
}

impl<D: TrackedDevice> RigDevice for NeedleRig<'_, D> {
    fn next_stamp(&self) -> Option<f64> {
        self.device.next_stamp()
    }
    fn frame(&mut self) -> Result<RigFrame, String> {
        let r = self.device.read().map_err(|e| e.to_string())?;
        if let Some(cell) = self.seen {
            cell.set([r.value[0], r.value[1], r.value[2]]);
        }
        let x = self.device.truth();
        let (p, h) = (
            Vector3::new(x[0], x[1], x[2]),
            Vector3::new(x[3], x[4], x[5]),
        );
        Ok(RigFrame {
            t: r.t,
            seen: r.value.iter().copied().collect(),
            truth: x.iter().copied().collect(),
            // the last 30 mm of the needle, straight behind the tip
            shaft: [p - h.normalize() * 0.03, p],
        })
    }
    fn apply(&mut self, t: f64, u: &SVector<f64, 4>) -> Result<(), String> {
        self.device.command_at(t, u).map_err(|e| e.to_string())
    }
    fn stop(&mut self) {
        let _ = self.device.safe_stop();
    }
}

impl RigDevice for CatheterRig<'_> {
    fn next_stamp(&self) -> Option<f64> {
        Sensor::next_stamp(self)
    }
    fn frame(&mut self) -> Result<RigFrame, String> {
        let r = self.read().map_err(|e| e.to_string())?;
        let tip = self.true_tip();
        Ok(RigFrame {
            t: r.t,
            seen: r.value.iter().copied().collect(),
            truth: tip.iter().copied().collect(),
            // the last 20 mm of the catheter, drawn straight along the insertion axis
            shaft: [tip - Vector3::x() * 0.02, tip],
        })
    }
    fn apply(&mut self, _t: f64, u: &SVector<f64, 4>) -> Result<(), String> {
        self.command(u).map_err(|e| e.to_string())
    }
    fn stop(&mut self) {
        // the field goes to zero with the held length (the client's STOP command)
        let held = self.held();
        let _ = self.command(&SVector::from([held[0], 0.0, 0.0, 0.0]));
    }
}

/// Serves the simulated device of `start` on the rig's address: tracker frames (TRANSFORM, mm;
/// for the needle the tool axis is the heading) and the true tip as [`TRUE_TIP_DEVICE`] at the
/// tracker's rate to every client; commands of the field device applied (zero-order hold from
/// their arrival) or refused outside the limits, each answered with STATUS; `STOP` stops it.
/// With an `[emns]` section the field commands are realised through its coils, allocated at
/// the tracked tip; with `[cameras]`, both cameras' rendered frames go out as IMAGE messages on
/// the cameras' address. Its clock starts at the first command and runs `speed_up`
/// times faster than real time until `duration_s` of simulated time, until every client has
/// left, or until `stop` is set. `ready` gets the bound addresses (link, cameras).
///
/// # Errors
/// [`StudyError::Config`] for an address that cannot be bound, a plant that is not the rig
/// file's, or a failed simulation.
///
/// # Example
/// What `rig-sim` does, on this thread until `stop` is set (set it from another):
/// ```no_run
/// use std::sync::atomic::AtomicBool;
/// use steer_apps::needle::TrackTrajectory;
/// use steer_apps::rig::{serve_rig, RigFaults, RigFile, RigStart};
/// let rig = RigFile::load("data/rigs/sim.toml".as_ref())?;
/// let stop = AtomicBool::new(false);
/// let report = serve_rig(&rig, RigStart::Needle(TrackTrajectory::StraightOffset), 60.0, RigFaults::default(), &stop, None)?;
/// println!("{} commands, {} refused", report.commands, report.refused);
/// # Ok::<(), steer_apps::StudyError>(())
/// ```
pub fn serve_rig(
    rig: &RigFile,
    start: RigStart,
    duration_s: f64,
    faults: RigFaults,
    stop: &AtomicBool,
    ready: Option<Sender<RigAddresses>>,
) -> Result<RigSimReport, StudyError> {
    let calibration = rig.emns_calibration()?;
    let seen = Cell::new([0.0; 3]);
    match (start, rig.simulation.plant) {
        (RigStart::Needle(trajectory), RigPlant::Needle) => {
            let (_, x0) = super::needle_rig_scenario(rig, trajectory)?;
            seen.set([x0[0], x0[1], x0[2]]);
            let cfg = TrackSettings {
                camera_hz: rig.tracker.rate_hz,
                seed: rig.simulation.seed,
                ..TrackSettings::new(trajectory)
            };
            match &calibration {
                Some(cal) => {
                    let settings = EmnsSettings {
                        max_current_a: rig.emns.as_ref().map_or(60.0, |e| e.max_current_a),
                        ..EmnsSettings::default()
                    };
                    let device = emns_device(&cfg, cal, &settings, x0, &seen)?;
                    let mut dev = NeedleRig {
                        device,
                        seen: Some(&seen),
                    };
                    serve_on(
                        rig,
                        &mut dev,
                        SVector::zeros(),
                        duration_s,
                        faults,
                        stop,
                        ready,
                    )
                }
                None => {
                    let plant = TipNeedle::default();
                    let device = SimulatedPlant::<_, _, 6, 4, 1, 6>::new(
                        plant,
                        FullState::new(plant.states()),
                        x0,
                        SVector::from([DEFAULT_KAPPA_PER_TESLA]),
                        rig.tracker.rate_hz,
                        rig.simulation.seed,
                    )
                    .map_err(|e| StudyError::failed("rig-sim", e))?;
                    let mut dev = NeedleRig { device, seen: None };
                    serve_on(
                        rig,
                        &mut dev,
                        SVector::zeros(),
                        duration_s,
                        faults,
                        stop,
                        ready,
                    )
                }
            }
        }
        (RigStart::Catheter, RigPlant::Catheter) => {
            let cfg = catheter_rig_config(rig);
            let mut uniform;
            let mut through_coils;
            let truth: &mut dyn CatheterTruth = match &calibration {
                Some(cal) => {
                    let settings = CatheterEmnsSettings {
                        max_current_a: rig.emns.as_ref().map_or(60.0, |e| e.max_current_a),
                        ..CatheterEmnsSettings::default()
                    };
                    through_coils = emns_truth(&cfg, cal, &settings)?;
                    &mut through_coils
                }
                None => {
                    uniform = UniformTruth::new(&cfg);
                    &mut uniform
                }
            };
            let u0 = crate::catheter_track::catheter_start(&cfg);
            let mut dev = CatheterRig::new(truth, u0, &cfg);
            serve_on(rig, &mut dev, u0, duration_s, faults, stop, ready)
        }
        (start, plant) => Err(StudyError::failed(
            "rig-sim",
            format!("the rig file describes a {plant:?} rig; {start:?} cannot run on it"),
        )),
    }
}

/// The addresses a served rig is bound to.
///
/// # Example
/// A rig with cameras serves them on an address of their own:
/// ```
/// use std::sync::atomic::Ordering;
/// use steer_apps::rig::{spawn_rig, RigFaults, RigFile, RigStart};
/// let mut rig = RigFile::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../data/rigs/catheter_cameras.toml").as_ref())?;
/// rig.link.address = "127.0.0.1:0".into();
/// if let Some(c) = rig.cameras.as_mut() { c.address = "127.0.0.1:0".into(); }
/// let (addr, stop, sim) = spawn_rig(&rig, RigStart::Catheter, 1.0, RigFaults::default())?;
/// assert!(addr.link.ip().is_loopback() && addr.cameras.is_some_and(|c| c.port() != addr.link.port()));
/// stop.store(true, Ordering::Relaxed);
/// sim.join().map_err(|_| "the rig's thread panicked")??;
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RigAddresses {
    /// The link (tracker, true tip, field device).
    pub link: std::net::SocketAddr,
    /// The cameras' IMAGE stream, when the rig has cameras.
    pub cameras: Option<std::net::SocketAddr>,
}

/// A camera node: its server and the cameras (its viewers are among the simulator's clients).
struct CameraNode {
    server: IgtlServer,
    left: PinholeCamera,
    right: PinholeCamera,
    devices: [String; 2],
}

impl CameraNode {
    /// Renders and sends both views to every viewer; `false` (nothing rendered) without one.
    fn publish(
        &self,
        clients: &mut Clients,
        t: f64,
        shaft: &[Vector3<f64>; 2],
        frame: usize,
        seed: u64,
    ) -> Result<bool, String> {
        if !clients.has_viewers() {
            return Ok(false);
        }
        let stamp = Timestamp::from_seconds(t);
        let views = render_views([&self.left, &self.right], shaft, frame, seed);
        for (img, device) in views.into_iter().zip(&self.devices) {
            // the rig file's cameras are at most MAX_CAMERA_PX wide and tall (checked on load)
            let (w, h) = (
                u16::try_from(img.width).map_err(|e| e.to_string())?,
                u16::try_from(img.height).map_err(|e| e.to_string())?,
            );
            let image = Message::Image(Image::grey8(w, h, img.data));
            let frame = encode(device, stamp, &image).map_err(|e| e.to_string())?;
            clients.publish_to_viewers(&frame);
        }
        Ok(true)
    }
}

/// The served rig: its device, tracker feed, clients, clock and counts.
struct Served<'r> {
    rig: &'r RigFile,
    faults: RigFaults,
    limits: CommandLimits,
    tracker: FaultySensor<TrackerFeed, 6>,
    pending: Rc<RefCell<VecDeque<Stamped<SVector<f64, 6>>>>>,
    server: IgtlServer,
    cameras: Option<CameraNode>,
    clients: Clients,
    report: RigSimReport,
    /// The simulated time frames have been published to, s.
    published_to: f64,
    /// Whether the device was stopped (by STOP or the watchdog): only zeros are taken since.
    halted: bool,
    /// When the commander last commanded (the watchdog's reference), wall clock.
    last_command: Option<Instant>,
}

impl Served<'_> {
    fn config(e: impl Into<Box<dyn std::error::Error + Send + Sync>>) -> StudyError {
        StudyError::failed("rig-sim", e)
    }

    fn accept(&mut self) -> Result<(), StudyError> {
        let cameras = self.cameras.as_ref().map(|c| &c.server);
        self.clients
            .accept(&self.server, cameras, &self.rig.field.device)
            .map_err(Self::config)
    }

    fn publish(
        &mut self,
        device: &str,
        stamp: Timestamp,
        message: &Message,
    ) -> Result<(), StudyError> {
        let frame = encode(device, stamp, message).map_err(Self::config)?;
        self.clients.publish(&frame);
        Ok(())
    }

    /// Publishes every frame stamped up to `t` (before `t` unless `inclusive`): the true tip,
    /// the camera pairs, and the tracker's frames that have come through its faults by then.
    fn publish_until(
        &mut self,
        device: &mut dyn RigDevice,
        t: f64,
        inclusive: bool,
    ) -> Result<(), StudyError> {
        // a stamp within AT_THE_INSTANT_S of `t` is at `t`, as the runner schedules it
        let until = if inclusive {
            t + AT_THE_INSTANT_S
        } else {
            t - AT_THE_INSTANT_S
        };
        while device.next_stamp().is_some_and(|s| s <= until) {
            let f = device.frame().map_err(Self::config)?;
            let stamp = Timestamp::from_seconds(f.t);
            if !self.faults.hide_true_tip {
                self.publish(TRUE_TIP_DEVICE, stamp, &pose_message(&f.truth))?;
            }
            self.pending.borrow_mut().push_back(Stamped {
                t: f.t,
                value: seen_pose(&f),
            });
            if let Some(node) = &self.cameras
                && node
                    .publish(
                        &mut self.clients,
                        f.t,
                        &f.shaft,
                        self.report.camera_frames,
                        self.rig.simulation.seed,
                    )
                    .map_err(Self::config)?
            {
                self.report.camera_frames += 1;
            }
        }
        while let Ok(Some(r)) = self.tracker.poll(until) {
            let seen = with_tracker_faults(&self.faults, &r);
            let message = pose_message(seen.as_slice());
            let device_name = self.rig.tracker.device.clone();
            self.publish(&device_name, Timestamp::from_seconds(r.t), &message)?;
            self.report.frames += 1;
        }
        self.published_to = self.published_to.max(until);
        Ok(())
    }

    /// A lock-step advance to `t`: every client that has connected is taken first, the frames
    /// up to `t` go out, then the mark on every link and to every viewer.
    fn advance(
        &mut self,
        device: &mut dyn RigDevice,
        t: f64,
        inclusive: bool,
    ) -> Result<(), StudyError> {
        self.accept()?;
        self.publish_until(device, t, inclusive)?;
        let mark = encode(
            CLOCK_DEVICE,
            Timestamp::from_seconds(t),
            &Message::String {
                encoding: 3,
                text: lock_step_mark(t, inclusive),
            },
        )
        .map_err(Self::config)?;
        self.clients.publish(&mark);
        self.clients.publish_to_viewers(&mark);
        self.report.t_end = t;
        Ok(())
    }

    /// Answers every command waiting: applied or refused, each STATUS stamped with its
    /// command's identity. Returns how many there were.
    fn serve_commands(
        &mut self,
        device: &mut dyn RigDevice,
        t: f64,
        lock_step: bool,
    ) -> Result<usize, StudyError> {
        let mut served = 0;
        while let Some(Incoming {
            client,
            id,
            message,
        }) = self.clients.next_message()
        {
            let reply = match &message {
                Message::Sensor(_) | Message::String { .. } => {
                    match self.clients.authorize(client) {
                        Ok(()) => self.command(device, &message, t, lock_step)?,
                        Err(read_only) => Some(read_only),
                    }
                }
                // frames from a client are not commands: ignored
                _ => None,
            };
            let Some(reply) = reply else {
                continue;
            };
            served += 1;
            let frame = encode(&self.rig.field.device, id, &Message::Status(reply))
                .map_err(Self::config)?;
            self.clients.send_to(client, &frame);
        }
        Ok(served)
    }

    /// One command of the commanding client: its STATUS (`None`: not a command).
    fn command(
        &mut self,
        device: &mut dyn RigDevice,
        message: &Message,
        t: f64,
        lock_step: bool,
    ) -> Result<Option<Status>, StudyError> {
        let status = |code: u16, subcode: i64, name: &str, message: String| Status {
            code,
            subcode,
            error_name: name.into(),
            message,
        };
        let reply = match message {
            Message::Sensor(s) if s.data.len() == 4 => {
                self.last_command = Some(Instant::now());
                // what a stopped device still takes: no field, and for the needle no insertion
                let zeros = s.data[1..].iter().all(|b| *b == 0.0)
                    && (self.rig.simulation.plant == RigPlant::Catheter || s.data[0] == 0.0);
                if self.halted && !zeros {
                    self.report.refused += 1;
                    status(
                        13,
                        1,
                        "Stopped",
                        "the device is stopped: only a zero field is taken".into(),
                    )
                } else if self
                    .faults
                    .refuse_after
                    .is_some_and(|n| self.report.commands >= n)
                {
                    self.report.refused += 1;
                    status(2, 2, "Fault", "injected device fault".into())
                } else if !self.limits.admit(&s.data) {
                    self.report.refused += 1;
                    status(
                        10,
                        1,
                        "Limit",
                        format!("command {:?} outside the rig's limits", s.data),
                    )
                } else if self.halted {
                    Status::ok("stopped: zeros kept")
                } else {
                    match device.apply(t, &SVector::from_column_slice(&s.data)) {
                        Ok(()) => {
                            self.report.commands += 1;
                            Status::ok("applied")
                        }
                        Err(e) => status(2, 0, "Error", e),
                    }
                }
            }
            Message::Sensor(s) => status(
                12,
                0,
                "Unknown",
                format!(
                    "{} values, the rig takes [insertion, Bx, By, Bz]",
                    s.data.len()
                ),
            ),
            Message::String { text, .. } if text == "STOP" => {
                self.last_command = Some(Instant::now());
                if self.faults.refuse_stop {
                    status(
                        2,
                        3,
                        "Fault",
                        "injected fault: the device did not stop".into(),
                    )
                } else {
                    self.report.stopped = true;
                    self.halted = true;
                    device.stop();
                    Status::ok("stopped")
                }
            }
            Message::String { text, .. } => match parse_advance(text) {
                Some(_) if !lock_step => status(
                    12,
                    1,
                    "WallClock",
                    "this rig runs on the wall clock ([simulation] lock_step = false)".into(),
                ),
                // an advance to a time already passed publishes nothing new and marks again
                Some((to, _)) if !to.is_finite() => {
                    status(10, 2, "Clock", format!("cannot advance to t = {to} s"))
                }
                Some((to, inclusive)) => {
                    self.advance(device, to, inclusive)?;
                    Status::ok("advanced")
                }
                None => return Ok(None),
            },
            _ => return Ok(None),
        };
        Ok(Some(reply))
    }
}

/// The watchdog: a commander silent (since `last_command`) for longer than `window` leaves no
/// field on; the device is stopped once, and counted, until a command comes again.
pub(super) fn stop_when_silent(
    device: &mut dyn RigDevice,
    last_command: Option<Instant>,
    window: Duration,
    halted: &mut bool,
    report: &mut RigSimReport,
) {
    if !*halted && last_command.is_some_and(|at| at.elapsed() > window) {
        *halted = true;
        report.watchdog_stops += 1;
        device.stop();
    }
}

/// A tracker reading as the faulty tracker reports it: offset or mirrored from the faults'
/// times on.
pub(super) fn with_tracker_faults(
    faults: &RigFaults,
    r: &Stamped<SVector<f64, 6>>,
) -> SVector<f64, 6> {
    let mut seen = r.value;
    if let Some((from, offset)) = faults.tracker_offset
        && r.t >= from
    {
        for (k, o) in offset.iter().enumerate() {
            seen[k] += o;
        }
    }
    if faults.tracker_mirror_x.is_some_and(|from| r.t >= from) {
        seen[0] = -seen[0];
        seen[3] = -seen[3];
    }
    seen
}

/// The seen values of a frame as the tracker's 6: `[p]` gets the heading `+z`.
pub(super) fn seen_pose(f: &RigFrame) -> SVector<f64, 6> {
    let mut seen = [0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
    for (k, v) in f.seen.iter().take(6).enumerate() {
        seen[k] = *v;
    }
    SVector::from(seen)
}

/// How close two stamps are to count as one instant, s: the runner's own tolerance, so a frame
/// whose stamp rounds to a control slot is released on the same side of the slot's step in lock
/// step as in process.
pub(super) const AT_THE_INSTANT_S: f64 = 1e-9;

/// `ADVANCE t` (frames up to and at `t`) or `ADVANCE_BEFORE t` (frames before `t`).
fn parse_advance(text: &str) -> Option<(f64, bool)> {
    let (verb, t) = text.split_once(' ')?;
    let inclusive = match verb {
        "ADVANCE" => true,
        "ADVANCE_BEFORE" => false,
        _ => return None,
    };
    Some((t.trim().parse().ok()?, inclusive))
}

/// Serves `device` over the rig's link: ROS 2 with a `[ros2]` section, else OpenIGTLink.
/// `initial` is the command the device holds before the first one.
fn serve_on(
    rig: &RigFile,
    device: &mut dyn RigDevice,
    initial: SVector<f64, 4>,
    duration_s: f64,
    faults: RigFaults,
    stop: &AtomicBool,
    ready: Option<Sender<RigAddresses>>,
) -> Result<RigSimReport, StudyError> {
    match &rig.ros2 {
        Some(ros2) => {
            super::ros2_sim::serve(rig, ros2, device, initial, duration_s, faults, stop, ready)
        }
        None => serve(rig, device, duration_s, faults, stop, ready),
    }
}

fn serve(
    rig: &RigFile,
    device: &mut dyn RigDevice,
    duration_s: f64,
    faults: RigFaults,
    stop: &AtomicBool,
    ready: Option<Sender<RigAddresses>>,
) -> Result<RigSimReport, StudyError> {
    let pending = Rc::new(RefCell::new(VecDeque::new()));
    let tracker = FaultySensor::new(
        TrackerFeed {
            pending: Rc::clone(&pending),
        },
        faults.tracker,
        rig.simulation.seed,
    )
    .map_err(|e| StudyError::failed("rig-sim", e))?;
    let server = IgtlServer::bind(rig.address()?).map_err(|e| StudyError::failed("rig-sim", e))?;
    server
        .set_nonblocking(true)
        .map_err(|e| StudyError::failed("rig-sim", e))?;
    let cameras = match (&rig.cameras, rig.camera_models()?) {
        (Some(c), Some((left, right))) => {
            let s = IgtlServer::bind(c.address.as_str())
                .map_err(|e| StudyError::failed("rig-sim", e))?;
            s.set_nonblocking(true)
                .map_err(|e| StudyError::failed("rig-sim", e))?;
            Some(CameraNode {
                server: s,
                left,
                right,
                devices: [c.left.device.clone(), c.right.device.clone()],
            })
        }
        _ => None,
    };
    if let Some(tx) = ready {
        let cams = match &cameras {
            Some(c) => Some(
                c.server
                    .local_addr()
                    .map_err(|e| StudyError::failed("rig-sim", e))?,
            ),
            None => None,
        };
        let _ = tx.send(RigAddresses {
            link: server
                .local_addr()
                .map_err(|e| StudyError::failed("rig-sim", e))?,
            cameras: cams,
        });
    }
    let lock_step = rig.simulation.lock_step;
    let watchdog = Duration::from_millis(rig.field.watchdog_ms);
    let mut served = Served {
        rig,
        faults,
        limits: CommandLimits::of(rig),
        tracker,
        pending,
        server,
        cameras,
        clients: Clients::new(),
        report: RigSimReport::default(),
        published_to: f64::NEG_INFINITY,
        halted: false,
        last_command: None,
    };
    // on the wall clock, the simulated clock starts at the first command, so its stamps start
    // with the client's run (the frame at 0 goes out as soon as a client connects); in lock
    // step it moves only when the commanding client advances it
    let mut start: Option<Instant> = None;
    loop {
        let t = if lock_step {
            served.published_to.max(0.0)
        } else {
            start.map_or(0.0, |s| s.elapsed().as_secs_f64() * rig.simulation.speed_up)
        };
        if !lock_step {
            served.report.t_end = t;
        }
        if t > duration_s || stop.load(Ordering::Relaxed) || served.clients.all_left() {
            break;
        }
        served.accept()?;
        if !lock_step {
            served.publish_until(device, t, true)?;
        }
        let n = served.serve_commands(device, t, lock_step)?;
        if n > 0 && served.clients.commander().is_some() {
            start.get_or_insert_with(Instant::now);
        }
        if !lock_step {
            stop_when_silent(
                device,
                served.last_command,
                watchdog,
                &mut served.halted,
                &mut served.report,
            );
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    let counts = served.clients.counts;
    served.report.dropped_clients = counts.dropped_slow;
    served.report.refused_connections = counts.refused_connections;
    served.report.read_only_refusals = counts.read_only_refusals;
    Ok(served.report)
}

/// The tracker's frames before their faults: what the simulated tracker measured, in order.
pub(super) struct TrackerFeed {
    pub(super) pending: Rc<RefCell<VecDeque<Stamped<SVector<f64, 6>>>>>,
}

impl Sensor<6> for TrackerFeed {
    fn read(&mut self) -> Result<Stamped<SVector<f64, 6>>, IoError> {
        self.pending
            .borrow_mut()
            .pop_front()
            .ok_or_else(|| IoError::Timeout {
                device: "tracker".into(),
                waited_s: 0.0,
            })
    }
    fn name(&self) -> &str {
        "tracker"
    }
    fn next_stamp(&self) -> Option<f64> {
        self.pending.borrow().front().map(|r| r.t)
    }
    fn poll(&mut self, _now: f64) -> Result<Option<Stamped<SVector<f64, 6>>>, IoError> {
        Ok(self.pending.borrow_mut().pop_front())
    }
}

/// A TRANSFORM of `[p]` (identity rotation) or `[p; h]` (tool axis `h`), m → mm.
fn pose_message(v: &[f64]) -> Message {
    let p = |i: usize| v.get(i).copied().unwrap_or(f64::NAN) * MM_PER_M;
    let axis = if v.len() >= 6 {
        [v[3], v[4], v[5]]
    } else {
        [0.0, 0.0, 1.0]
    };
    Message::Transform(Transform::from_position_axis([p(0), p(1), p(2)], axis))
}

/// The field device's limits on `[insertion, Bx, By, Bz]`, to rounding (1e-9 relative: a
/// saturated law lands on them).
pub(super) struct CommandLimits {
    insertion: [f64; 2],
    field: f64,
}

impl CommandLimits {
    pub(super) fn of(rig: &RigFile) -> Self {
        let slack = 1.0 + 1e-9;
        let insertion = match rig.simulation.plant {
            RigPlant::Needle => [-1e-15, rig.field.max_speed_m_per_s.unwrap_or(0.0) * slack],
            RigPlant::Catheter => {
                let [lo, hi] = rig.length_limits_m();
                [lo / slack, hi * slack]
            }
        };
        Self {
            insertion,
            field: rig.field.max_field_t * slack,
        }
    }

    pub(super) fn admit(&self, u: &[f64]) -> bool {
        let [lo, hi] = self.insertion;
        u[0].is_finite()
            && (lo..=hi).contains(&u[0])
            && u[1..]
                .iter()
                .all(|c| c.is_finite() && c.abs() <= self.field)
    }
}

/// Runs [`serve_rig`] on a thread (for tests and examples) and returns its addresses, its stop
/// flag and its handle.
///
/// # Errors
/// As [`serve_rig`], when it cannot bind.
///
/// # Example
/// A simulator nobody connects to, stopped at once; it commanded nothing:
/// ```
/// use std::sync::atomic::Ordering;
/// use steer_apps::needle::TrackTrajectory;
/// use steer_apps::rig::{spawn_rig, RigFaults, RigFile, RigStart};
/// let rig = RigFile::parse("[link]\naddress = \"127.0.0.1:0\"\n[tracker]\ndevice = \"Tip\"\nrate_hz = 30.0\n\
///     [field]\ndevice = \"Field\"\nmax_field_t = 0.043\nmax_speed_m_per_s = 0.0056\n", "rig.toml")?;
/// let (addr, stop, sim) = spawn_rig(&rig, RigStart::Needle(TrackTrajectory::StraightOffset), 10.0, RigFaults::default())?;
/// assert!(addr.cameras.is_none());
/// stop.store(true, Ordering::Relaxed);
/// let served = sim.join().map_err(|_| "the rig's thread panicked")??;
/// assert_eq!((served.commands, served.refused), (0, 0));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[expect(
    clippy::type_complexity,
    reason = "a thread's handle, its flag and its addresses"
)]
pub fn spawn_rig(
    rig: &RigFile,
    start: RigStart,
    duration_s: f64,
    faults: RigFaults,
) -> Result<
    (
        RigAddresses,
        Arc<AtomicBool>,
        std::thread::JoinHandle<Result<RigSimReport, StudyError>>,
    ),
    StudyError,
> {
    let (tx, rx) = channel();
    let stop = Arc::new(AtomicBool::new(false));
    let (rig, flag) = (rig.clone(), Arc::clone(&stop));
    let handle =
        std::thread::spawn(move || serve_rig(&rig, start, duration_s, faults, &flag, Some(tx)));
    match rx.recv_timeout(Duration::from_secs(5)) {
        Ok(addr) => Ok((addr, stop, handle)),
        // the simulator ended before it was bound: its own error says why
        Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => Err(match handle.join() {
            Ok(Err(e)) => e,
            _ => StudyError::Config("rig-sim stopped before it was bound".into()),
        }),
        Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
            stop.store(true, Ordering::Relaxed);
            Err(StudyError::Config(
                "rig-sim did not start within 5 s".into(),
            ))
        }
    }
}
