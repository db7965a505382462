//! The runner's devices over OpenIGTLink: a tracker or camera node as a [`Sensor`], a device
//! that takes SENSOR commands and answers STATUS as an [`Actuator`], and the stream of the
//! estimated tip, the target and the planned path that 3D Slicer shows.

use std::cell::RefCell;
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, TryRecvError, TrySendError, sync_channel};
use std::thread::JoinHandle;
use std::time::Duration;

use nalgebra::SVector;
use steer_framework::{IoError, Sensor, Stamped};

use super::error::IgtlError;
use super::link::{Backoff, IgtlConnection, Received, connect};
use super::lock_step::{CLOCK_DEVICE, LockStepSync};
use super::messages::{Message, PointElement, Transform};
use super::wire::Timestamp;

/// Millimetres per metre: OpenIGTLink peers (3D Slicer, PLUS) send positions in mm; steer is SI.
pub const MM_PER_M: f64 = 1000.0;

/// What an [`IgtlSensor`] reads from each message of its device.
///
/// # Example
/// ```
/// assert_eq!(steer_igtl::Extract::Pose.dimension(), 6);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Extract {
    /// The position (m) from TRANSFORM, POSITION or the first POINT: 3 values.
    Position,
    /// The position (m) and the tool axis (the rotation's third column) from TRANSFORM, or the
    /// quaternion's third axis from POSITION: 6 values, as the needle's `[p; h]`.
    Pose,
}

impl Extract {
    /// Values per reading.
    pub fn dimension(self) -> usize {
        match self {
            Self::Position => 3,
            Self::Pose => 6,
        }
    }

    fn values(self, message: &Message) -> Option<Vec<f64>> {
        let (p, axis) = match message {
            Message::Transform(t) => (t.translation(), t.axis()),
            Message::Position(pos) => {
                let [x, y, z, w] = pos.quaternion.map(f64::from);
                // third column of the rotation of the unit quaternion (x, y, z, w)
                let axis = [
                    2.0 * (x * z + w * y),
                    2.0 * (y * z - w * x),
                    1.0 - 2.0 * (x * x + y * y),
                ];
                (pos.position.map(f64::from), axis)
            }
            Message::Point(points) => (points.first()?.position.map(f64::from), [f64::NAN; 3]),
            _ => return None,
        };
        let p = p.map(|v| v / MM_PER_M);
        Some(match self {
            Self::Position => p.to_vec(),
            Self::Pose => [p, axis].concat(),
        })
    }
}

/// How an [`IgtlSensor`] or [`super::IgtlActuator`] reaches its device.
///
/// # Example
/// ```
/// let s = steer_igtl::LinkSettings::new("127.0.0.1:18944".parse().unwrap(), "Tracker");
/// assert_eq!(s.device, "Tracker");
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct LinkSettings {
    /// The device server's address.
    pub address: SocketAddr,
    /// The device name to read (sensor) or to send as (actuator).
    pub device: String,
    /// Reconnection policy.
    pub backoff: Backoff,
    /// The device's clock at the run's start, s: stamps are mapped to `stamp − time_origin_s`.
    pub time_origin_s: f64,
    /// How long a blocking read or a STATUS reply may take: one deadline for the whole reply,
    /// which no other traffic on the link extends.
    pub timeout: Duration,
    /// How long an actuator's `safe_stop` may take in all, reconnections included, to have its
    /// STOP acknowledged (docs/rig-protocol.md).
    pub stop_within: Duration,
    /// A sensor on a lock-step simulator's link notes its marks here (`None`: the wall clock).
    pub lock_step: Option<LockStepSync>,
}

impl LinkSettings {
    /// Defaults: back-off 50 ms … 2 s over 10 tries, time origin 0, timeout 100 ms, STOP
    /// delivered within 5 s.
    pub fn new(address: SocketAddr, device: &str) -> Self {
        Self {
            address,
            device: device.into(),
            backoff: Backoff::default(),
            time_origin_s: 0.0,
            timeout: Duration::from_millis(100),
            stop_within: Duration::from_secs(5),
            lock_step: None,
        }
    }
}

/// What an [`IgtlSensor`]'s receiver saw besides readings.
#[derive(Debug, Default)]
pub struct LinkCounts {
    /// Frames refused (over the limit, bad CRC, bad layout) with the link kept.
    pub refused: AtomicUsize,
    /// Messages of the device that carried nothing to extract.
    pub ignored: AtomicUsize,
    /// Reconnections after the link dropped.
    pub reconnects: AtomicUsize,
    /// Readings dropped because the queue to the runner was full (a device flooding the link).
    pub overflowed: AtomicUsize,
}

/// Readings an [`IgtlSensor`] holds for the runner at most (a minute of a 60 Hz tracker).
pub const READING_QUEUE: usize = 4096;

type Reading = Stamped<Vec<f64>>;

/// What an [`IgtlSensor`]'s converter makes of one message.
#[derive(Debug, Clone, PartialEq)]
pub enum Convert {
    /// A reading (SI values).
    Reading(Vec<f64>),
    /// A message of the sensor's device that carried nothing to read (counted).
    Ignored,
    /// Not the sensor's message.
    Skip,
}

/// A tracker or camera node as a [`Sensor`]: a receiver thread reads the link (reconnecting with
/// back-off when it drops), keeps the messages of one device, converts mm to m, maps the stamps
/// to the run's clock, and queues the readings; [`Sensor::poll`] returns what has arrived
/// without waiting.
///
/// # Example
/// ```
/// use std::time::Duration;
/// use steer_igtl::{Extract, IgtlSensor, IgtlServer, LinkSettings, Message, Timestamp, Transform};
/// use steer_framework::Sensor;
/// let server = IgtlServer::bind("127.0.0.1:0")?;
/// let settings = LinkSettings::new(server.local_addr()?, "Tip");
/// let mut sensor = IgtlSensor::<3>::connect(settings, Extract::Position)?;
/// let mut tracker = server.accept()?;
/// let pose = Transform::from_rotation_translation([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], [10.0, 0.0, 2.5]);
/// tracker.send("Tip", Timestamp::from_seconds(0.5), &Message::Transform(pose))?;
/// let r = sensor.read()?;
/// assert_eq!((r.t, r.value[0], r.value[2]), (0.5, 0.01, 0.0025));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug)]
pub struct IgtlSensor<const NY: usize> {
    name: String,
    readings: Receiver<Reading>,
    /// A reading taken off the queue to tell its stamp ([`Sensor::next_stamp`]), not yet polled.
    peeked: RefCell<Option<Reading>>,
    stop: Arc<AtomicBool>,
    counts: Arc<LinkCounts>,
    timeout: Duration,
    worker: Option<JoinHandle<()>>,
}

impl<const NY: usize> IgtlSensor<NY> {
    /// Connects (with back-off) and starts the receiver.
    ///
    /// # Errors
    /// [`IgtlError::Malformed`] when `extract` does not give `NY` values; the connection's
    /// error when no attempt succeeds.
    pub fn connect(settings: LinkSettings, extract: Extract) -> Result<Self, IgtlError> {
        if extract.dimension() != NY {
            return Err(IgtlError::Malformed {
                kind: "sensor".into(),
                device: settings.device,
                why: format!("{extract:?} gives {} values, not {NY}", extract.dimension()),
            });
        }
        let device = settings.device.clone();
        Self::connect_with(settings, move |got: &Received| {
            if got.header.device != device {
                return Convert::Skip;
            }
            match extract.values(&got.message) {
                Some(values) => Convert::Reading(values),
                None => Convert::Ignored,
            }
        })
    }

    /// Connects (with back-off) and starts a receiver that turns messages into readings with
    /// `convert` (it sees every message on the link, of any device, and may keep state, e.g. to
    /// pair two cameras' frames): the reading's stamp is the message's, less the time origin.
    /// The sensor is named after `settings.device`.
    ///
    /// # Errors
    /// The connection's error when no attempt succeeds.
    ///
    /// # Example
    /// ```
    /// use steer_igtl::{Convert, IgtlSensor, IgtlServer, LinkSettings, Message, Timestamp};
    /// use steer_framework::Sensor;
    /// let server = IgtlServer::bind("127.0.0.1:0")?;
    /// let settings = LinkSettings::new(server.local_addr()?, "Temperature");
    /// // a STRING carrying a number, as some lab devices send
    /// let mut sensor = IgtlSensor::<1>::connect_with(settings, |got| match &got.message {
    ///     Message::String { text, .. } => text.parse().map_or(Convert::Ignored, |v| Convert::Reading(vec![v])),
    ///     _ => Convert::Skip,
    /// })?;
    /// let mut node = server.accept()?;
    /// node.send("Temperature", Timestamp::from_seconds(2.0), &Message::String { encoding: 3, text: "36.6".into() })?;
    /// assert_eq!(sensor.read()?.value[0], 36.6);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn connect_with(
        settings: LinkSettings,
        mut convert: impl FnMut(&Received) -> Convert + Send + 'static,
    ) -> Result<Self, IgtlError> {
        let first = connect(settings.address, &settings.backoff)?;
        let lock_step = settings
            .lock_step
            .as_ref()
            .map(|sync| (sync.clone(), sync.register()));
        // bounded: a device that floods the link cannot grow the client without limit; what
        // does not fit is dropped and counted (`LinkCounts::overflowed`)
        let (tx, rx) = sync_channel(READING_QUEUE);
        let stop = Arc::new(AtomicBool::new(false));
        let counts = Arc::new(LinkCounts::default());
        let (stop_w, counts_w, s) = (Arc::clone(&stop), Arc::clone(&counts), settings.clone());
        let worker = std::thread::Builder::new()
            // a thread's name may not hold NUL
            .name(format!("igtl sensor {}", settings.device.replace('\0', "?")))
            .spawn(move || {
                let mut conn = Some(first);
                while !stop_w.load(Ordering::Relaxed) {
                    let Some(c) = conn.as_mut() else {
                        match connect(s.address, &s.backoff) {
                            Ok(c) => {
                                counts_w.reconnects.fetch_add(1, Ordering::Relaxed);
                                conn = Some(c);
                            }
                            Err(_) => std::thread::sleep(s.backoff.max),
                        }
                        continue;
                    };
                    if c.set_read_timeout(Some(Duration::from_millis(50))).is_err() {
                        conn = None;
                        continue;
                    }
                    match c.receive() {
                        Ok(got) if got.header.device == CLOCK_DEVICE => {
                            // a lock-step mark: every frame before it has been queued
                            if let (Some((sync, slot)), Message::String { text, .. }) =
                                (&lock_step, &got.message)
                                && let Some((t, inclusive)) = super::lock_step::parse_mark(text)
                            {
                                sync.mark(*slot, t - s.time_origin_s, inclusive);
                            }
                        }
                        Ok(got) => match convert(&got) {
                            Convert::Reading(value) => {
                                let t = got.header.timestamp.to_seconds() - s.time_origin_s;
                                match tx.try_send(Stamped { t, value }) {
                                    Ok(()) => {}
                                    Err(TrySendError::Full(_)) => {
                                        counts_w.overflowed.fetch_add(1, Ordering::Relaxed);
                                    }
                                    Err(TrySendError::Disconnected(_)) => return,
                                }
                            }
                            Convert::Ignored => {
                                counts_w.ignored.fetch_add(1, Ordering::Relaxed);
                            }
                            Convert::Skip => {}
                        },
                        Err(e) if e.is_timeout() => {}
                        Err(e) if e.is_refused_frame() => {
                            counts_w.refused.fetch_add(1, Ordering::Relaxed);
                        }
                        Err(_) => conn = None,
                    }
                }
            })
            .map_err(IgtlError::Io)?;
        Ok(Self {
            name: settings.device,
            readings: rx,
            peeked: RefCell::new(None),
            stop,
            counts,
            timeout: settings.timeout,
            worker: Some(worker),
        })
    }

    /// What the receiver refused, ignored and how often it reconnected.
    pub fn counts(&self) -> &LinkCounts {
        &self.counts
    }

    /// The counts, shared: they stay readable after the sensor has moved into a runner.
    ///
    /// # Example
    /// ```no_run
    /// # use steer_igtl::{Extract, IgtlSensor, LinkSettings};
    /// let sensor = IgtlSensor::<3>::connect(LinkSettings::new("127.0.0.1:18944".parse()?, "Tip"), Extract::Position)?;
    /// let counts = sensor.counts_handle();
    /// drop(sensor);
    /// assert_eq!(counts.refused.load(std::sync::atomic::Ordering::Relaxed), 0);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn counts_handle(&self) -> Arc<LinkCounts> {
        Arc::clone(&self.counts)
    }

    fn to_stamped(r: Reading) -> Stamped<SVector<f64, NY>> {
        Stamped {
            t: r.t,
            // `connect` checked that the extraction gives NY values; a short one reads as NaN,
            // which the runner rejects
            value: SVector::from_fn(|i, _| r.value.get(i).copied().unwrap_or(f64::NAN)),
        }
    }
}

impl<const NY: usize> Drop for IgtlSensor<NY> {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(w) = self.worker.take() {
            let _ = w.join();
        }
    }
}

impl<const NY: usize> Sensor<NY> for IgtlSensor<NY> {
    fn read(&mut self) -> Result<Stamped<SVector<f64, NY>>, IoError> {
        if let Some(r) = self.peeked.get_mut().take() {
            return Ok(Self::to_stamped(r));
        }
        match self.readings.recv_timeout(self.timeout) {
            Ok(r) => Ok(Self::to_stamped(r)),
            Err(RecvTimeoutError::Timeout) => Err(IoError::Timeout {
                device: self.name.clone(),
                waited_s: self.timeout.as_secs_f64(),
            }),
            Err(RecvTimeoutError::Disconnected) => Err(IoError::Device {
                device: self.name.clone(),
                message: "the OpenIGTLink receiver stopped".into(),
            }),
        }
    }

    fn name(&self) -> &str {
        &self.name
    }

    /// The stamp of the first reading that has arrived, if any (on a lock-step link, every
    /// reading up to the released time has arrived).
    fn next_stamp(&self) -> Option<f64> {
        let mut peeked = self.peeked.borrow_mut();
        if peeked.is_none() {
            *peeked = self.readings.try_recv().ok();
        }
        peeked.as_ref().map(|r| r.t)
    }

    fn poll(&mut self, _now: f64) -> Result<Option<Stamped<SVector<f64, NY>>>, IoError> {
        if let Some(r) = self.peeked.get_mut().take() {
            return Ok(Some(Self::to_stamped(r)));
        }
        match self.readings.try_recv() {
            Ok(r) => Ok(Some(Self::to_stamped(r))),
            Err(TryRecvError::Empty) => Ok(None),
            Err(TryRecvError::Disconnected) => Err(IoError::Device {
                device: self.name.clone(),
                message: "the OpenIGTLink receiver stopped".into(),
            }),
        }
    }
}

/// What 3D Slicer shows of a run: the estimated tip (TRANSFORM `SteerTip`), the target (POINT
/// `SteerTarget`) and the planned path (POINT list `SteerPath`), in mm.
///
/// # Example
/// ```
/// use steer_igtl::{IgtlServer, Message, SlicerStream};
/// let slicer = IgtlServer::bind("127.0.0.1:0")?;
/// let mut stream = SlicerStream::connect(slicer.local_addr()?)?;
/// let mut view = slicer.accept()?;
/// stream.tip(1.0, [0.01, 0.0, 0.02], [0.0, 0.0, 1.0])?;
/// match view.receive()?.message {
///     Message::Transform(t) => assert_eq!(t.translation(), [10.0, 0.0, 20.0]),
///     other => panic!("{other:?}"),
/// }
/// # Ok::<(), steer_igtl::IgtlError>(())
/// ```
#[derive(Debug)]
pub struct SlicerStream {
    conn: IgtlConnection,
}

impl SlicerStream {
    /// Connects to Slicer's OpenIGTLinkIF server (with the default back-off).
    ///
    /// # Errors
    /// The connection's error.
    pub fn connect(address: SocketAddr) -> Result<Self, IgtlError> {
        Ok(Self {
            conn: connect(address, &Backoff::default())?,
        })
    }

    /// The estimated tip at `t` s: position (m) and heading (unit), as a transform whose third
    /// axis is the heading.
    ///
    /// # Errors
    /// [`IgtlError`] from the link.
    pub fn tip(&mut self, t: f64, p: [f64; 3], h: [f64; 3]) -> Result<(), IgtlError> {
        let pose = Transform::from_position_axis(p.map(|v| v * MM_PER_M), h);
        self.conn.send(
            "SteerTip",
            Timestamp::from_seconds(t),
            &Message::Transform(pose),
        )
    }

    /// The target at `t` s (m).
    ///
    /// # Errors
    /// [`IgtlError`] from the link.
    pub fn target(&mut self, t: f64, p: [f64; 3]) -> Result<(), IgtlError> {
        let point = point("target", "Target", [255, 64, 0, 255], p);
        self.conn.send(
            "SteerTarget",
            Timestamp::from_seconds(t),
            &Message::Point(vec![point]),
        )
    }

    /// The planned path as points (m), at most 512 of them (evenly thinned).
    ///
    /// # Errors
    /// [`IgtlError`] from the link.
    ///
    /// # Example
    /// ```no_run
    /// # let mut stream = steer_igtl::SlicerStream::connect("127.0.0.1:18944".parse().unwrap())?;
    /// stream.path(0.0, &[[0.0, 0.0, 0.0], [0.0, 0.0, 0.01]])?;
    /// # Ok::<(), steer_igtl::IgtlError>(())
    /// ```
    pub fn path(&mut self, t: f64, points: &[[f64; 3]]) -> Result<(), IgtlError> {
        let step = points.len().div_ceil(512).max(1);
        let list = points
            .iter()
            .step_by(step)
            .enumerate()
            .map(|(i, p)| point(&format!("path {i}"), "Path", [0, 160, 255, 255], *p))
            .collect();
        self.conn.send(
            "SteerPath",
            Timestamp::from_seconds(t),
            &Message::Point(list),
        )
    }
}

fn point(name: &str, group: &str, rgba: [u8; 4], p: [f64; 3]) -> PointElement {
    PointElement {
        name: name.into(),
        group: group.into(),
        rgba,
        position: p.map(|v| (v * MM_PER_M) as f32),
        radius: 1.0,
        owner: String::new(),
    }
}
