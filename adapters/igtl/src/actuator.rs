//! A device driven over OpenIGTLink as an [`Actuator`]: every command carries an identity that
//! its STATUS echoes, each command has one deadline for its whole reply, and `safe_stop`
//! reconnects a broken or poisoned link to deliver STOP (docs/rig-protocol.md).

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use nalgebra::SVector;
use steer_framework::{Actuator, IoError};

use super::devices::LinkSettings;
use super::error::IgtlError;
use super::link::{IgtlConnection, connect, connect_within};
use super::lock_step::{LockStepClock, LockStepSync};
use super::messages::{Message, SensorData};
use super::wire::Timestamp;

/// What an [`IgtlActuator`]'s link carried besides the replies it waited for, and how its last
/// `safe_stop` ended. Every count is of something ignored: none of them is taken as a reply.
///
/// # Example
/// ```
/// let c = steer_igtl::ReplyCounts::default();
/// assert_eq!(c.stale.load(std::sync::atomic::Ordering::Relaxed), 0);
/// assert!(!c.stop_acknowledged.load(std::sync::atomic::Ordering::Relaxed));
/// ```
#[derive(Debug, Default)]
pub struct ReplyCounts {
    /// Replies matched to their command.
    pub matched: AtomicUsize,
    /// STATUS replies that echo an earlier command's identity: duplicates, or replies that came
    /// after their command's deadline.
    pub stale: AtomicUsize,
    /// STATUS replies whose identity names no command sent on the link.
    pub unmatched: AtomicUsize,
    /// Other messages seen while a reply was awaited (tracker frames, heartbeats, echoes).
    pub other: AtomicUsize,
    /// Frames refused on the link (bad CRC or layout, an oversized body read past).
    pub refused_frames: AtomicUsize,
    /// Links dropped (closed, broken, out of step or silent past a deadline).
    pub links_lost: AtomicUsize,
    /// Reconnections made to deliver a command or STOP.
    pub reconnects: AtomicUsize,
    /// Whether the last `safe_stop` had its STOP acknowledged with an OK STATUS.
    pub stop_acknowledged: AtomicBool,
}

impl ReplyCounts {
    fn add(counter: &AtomicUsize) {
        counter.fetch_add(1, Ordering::Relaxed);
    }
}

/// How one exchange failed.
pub(crate) enum Failure {
    /// The device answered with a status other than OK.
    Refused(String),
    /// No matching reply before the deadline.
    Timeout(f64),
    /// The link broke or could not be reached.
    Link(String),
}

/// A device driven over OpenIGTLink as an [`Actuator`]: each command goes out as a SENSOR
/// message of SI values (e.g. `[v (m/s), B (T)]` or coil currents in A) whose header stamp is
/// its identity, unique and increasing on the link; the device answers with a STATUS stamped
/// with the same identity before the command's deadline (`LinkSettings::timeout`, one deadline
/// for the whole reply). A status other than OK refuses the command. Replies to other commands,
/// duplicates and any other traffic are counted and ignored ([`ReplyCounts`]).
///
/// `safe_stop` sends zeros (or holds what [`IgtlActuator::holding_on_stop`] names) and then,
/// whatever became of them, a STRING `STOP`, each waiting for its OK. A link that broke, went
/// out of step or fell silent is reconnected (within `LinkSettings::stop_within` in all) to
/// deliver them. `safe_stop` succeeds only when both were acknowledged; a refused or lost STOP
/// is an error.
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_igtl::{IgtlActuator, IgtlServer, LinkSettings, Message, Status};
/// use steer_framework::Actuator;
/// let server = IgtlServer::bind("127.0.0.1:0")?;
/// let settings = LinkSettings::new(server.local_addr()?, "Field");
/// let device = std::thread::spawn(move || -> Result<(), steer_igtl::IgtlError> {
///     let mut c = server.accept()?;
///     let command = c.receive()?;
///     // the reply echoes the command's identity: its header stamp
///     c.send("Field", command.header.timestamp, &Message::Status(Status::ok("applied")))
/// });
/// let mut coils = IgtlActuator::<3>::connect(settings)?;
/// coils.command(&SVector::from([0.01, 0.0, 0.0]))?;
/// device.join().unwrap()?;
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug)]
pub struct IgtlActuator<const NU: usize> {
    link: Arc<Mutex<CommandLink>>,
    name: String,
    /// Components that `safe_stop` holds at their last value instead of zeroing.
    hold_on_stop: usize,
    last: Option<SVector<f64, NU>>,
    counts: Arc<ReplyCounts>,
}

/// The commanding link: shared by the actuator and its lock-step clock, which send their
/// commands on it in turn.
#[derive(Debug)]
pub(crate) struct CommandLink {
    settings: LinkSettings,
    conn: Option<IgtlConnection>,
    /// The last command's identity (its header stamp's bits).
    last_id: u64,
    /// The first identity sent on this link (replies below it are no command of ours).
    first_id: Option<u64>,
    /// The last command's time, s (the stop's commands are stamped after it).
    last_t: f64,
    counts: Arc<ReplyCounts>,
}

impl<const NU: usize> IgtlActuator<NU> {
    /// Connects (with back-off).
    ///
    /// # Errors
    /// The connection's error when no attempt succeeds.
    pub fn connect(settings: LinkSettings) -> Result<Self, IgtlError> {
        let conn = connect(settings.address, &settings.backoff)?;
        let counts = Arc::new(ReplyCounts::default());
        Ok(Self {
            name: settings.device.clone(),
            link: Arc::new(Mutex::new(CommandLink {
                settings,
                conn: Some(conn),
                last_id: 0,
                first_id: None,
                last_t: 0.0,
                counts: Arc::clone(&counts),
            })),
            hold_on_stop: 0,
            last: None,
            counts,
        })
    }

    /// The clock of a simulator in lock step, driven over this actuator's link (its requests
    /// are commands with identities, as the actuator's): the runner's
    /// [`steer_runner::SharedClock`], which waits until every sensor of `sync` has all readings up to
    /// the time asked (docs/rig-protocol.md, "Lock step").
    ///
    /// # Example
    /// ```no_run
    /// # use steer_igtl::{IgtlActuator, LinkSettings, LockStepSync};
    /// let sync = LockStepSync::new();
    /// let field = IgtlActuator::<4>::connect(LinkSettings::new("127.0.0.1:18944".parse()?, "Field"))?;
    /// let clock = field.lock_step_clock(sync.clone());
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn lock_step_clock(&self, sync: LockStepSync) -> LockStepClock {
        LockStepClock::new(Arc::clone(&self.link), sync)
    }

    fn with_link<T>(
        &self,
        f: impl FnOnce(&mut CommandLink) -> Result<T, IoError>,
    ) -> Result<T, IoError> {
        let mut link = self.link.lock().map_err(|_| IoError::Link {
            device: self.name.clone(),
            message: "the link's lock was poisoned by a panic".into(),
        })?;
        f(&mut link)
    }

    /// Makes `safe_stop` hold the first `k` components at their last commanded value and zero
    /// the rest: a catheter's insertion stage keeps its length while the field goes to zero
    /// (zeroing it would pull the catheter back). `k` is capped at the command's size.
    ///
    /// # Example
    /// ```no_run
    /// # use steer_igtl::{IgtlActuator, LinkSettings};
    /// let catheter = IgtlActuator::<4>::connect(LinkSettings::new("127.0.0.1:18944".parse()?, "Field"))?
    ///     .holding_on_stop(1); // [L, Bx, By, Bz]: L stays, the field goes to zero
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    #[must_use]
    pub fn holding_on_stop(mut self, k: usize) -> Self {
        self.hold_on_stop = k.min(NU);
        self
    }

    /// The link's counts and the stop's acknowledgement, shared: they stay readable after the
    /// actuator has moved into a runner.
    ///
    /// # Example
    /// ```no_run
    /// # use steer_igtl::{IgtlActuator, LinkSettings};
    /// let coils = IgtlActuator::<3>::connect(LinkSettings::new("127.0.0.1:18944".parse()?, "Field"))?;
    /// let counts = coils.counts_handle();
    /// drop(coils);
    /// assert!(!counts.stop_acknowledged.load(std::sync::atomic::Ordering::Relaxed));
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn counts_handle(&self) -> Arc<ReplyCounts> {
        Arc::clone(&self.counts)
    }
}

impl CommandLink {
    /// The device's name and the link's reply timeout.
    pub(crate) fn identity(&self) -> (String, Duration) {
        (self.settings.device.clone(), self.settings.timeout)
    }

    /// Sends `message` as the command of time `t` and waits for its STATUS until the link's
    /// timeout: a lost link is not reconnected here (only a stop reconnects).
    pub(crate) fn command(&mut self, t: f64, message: &Message) -> Result<(), IoError> {
        if self.conn.is_none() {
            return Err(IoError::Link {
                device: self.settings.device.clone(),
                message: "the link was lost; only safe_stop reconnects".into(),
            });
        }
        self.last_t = self.last_t.max(t);
        let id = self.next_id(t);
        let deadline = Instant::now() + self.settings.timeout;
        self.exchange(id, message, deadline)
            .map_err(|f| self.io_error(f))
    }

    /// The stop: `zeros`, then `STOP` whatever became of them, each delivered on a
    /// reconnected link if need be; the zeros may take half of `stop_within`, STOP has the
    /// rest. Records whether STOP was acknowledged; the first failure is returned.
    fn stop(&mut self, zeros: &Message) -> Result<(), IoError> {
        self.counts
            .stop_acknowledged
            .store(false, Ordering::Relaxed);
        let within = self.settings.stop_within.max(Duration::from_millis(2));
        let start = Instant::now();
        let zeroed = self.deliver(zeros, start + within / 2);
        let stop = Message::String {
            encoding: 3,
            text: "STOP".into(),
        };
        let stopped = self.deliver(&stop, start + within);
        self.counts
            .stop_acknowledged
            .store(stopped.is_ok(), Ordering::Relaxed);
        zeroed.and(stopped)
    }

    /// The next identity: the stamp of `t`, or one tick after the last identity when that is
    /// not later.
    pub(crate) fn next_id(&mut self, t: f64) -> u64 {
        let id = Timestamp::from_seconds(t + self.settings.time_origin_s)
            .to_bits()
            .max(self.last_id.saturating_add(1));
        self.last_id = id;
        self.first_id.get_or_insert(id);
        id
    }

    /// Drops the link (it is reconnected before the next exchange).
    fn lose_link(&mut self) {
        if self.conn.take().is_some() {
            ReplyCounts::add(&self.counts.links_lost);
        }
    }

    /// Sends `message` as command `id` and waits, until `deadline`, for its STATUS.
    pub(crate) fn exchange(
        &mut self,
        id: u64,
        message: &Message,
        deadline: Instant,
    ) -> Result<(), Failure> {
        let name = &self.settings.device;
        let Some(conn) = self.conn.as_mut() else {
            return Err(Failure::Link("not connected".into()));
        };
        if let Err(e) = conn.send(name, Timestamp::from_bits(id), message) {
            self.lose_link();
            return Err(Failure::Link(e.to_string()));
        }
        let first = self.first_id.unwrap_or(id);
        loop {
            let got = match conn.receive_before(deadline) {
                Ok(got) => got,
                Err(e) if e.is_timeout() => {
                    // silent, or out of step: the next exchange starts on a fresh link
                    self.lose_link();
                    return Err(Failure::Timeout(self.settings.timeout.as_secs_f64()));
                }
                Err(e) if e.is_refused_frame() => {
                    ReplyCounts::add(&self.counts.refused_frames);
                    continue;
                }
                Err(e) => {
                    self.lose_link();
                    return Err(Failure::Link(e.to_string()));
                }
            };
            let Message::Status(status) = got.message else {
                ReplyCounts::add(&self.counts.other);
                continue;
            };
            if got.header.device != *name {
                ReplyCounts::add(&self.counts.other);
                continue;
            }
            let echoed = got.header.timestamp.to_bits();
            if echoed != id {
                let earlier = (first..id).contains(&echoed);
                ReplyCounts::add(if earlier {
                    &self.counts.stale
                } else {
                    &self.counts.unmatched
                });
                continue;
            }
            ReplyCounts::add(&self.counts.matched);
            if status.is_ok() {
                return Ok(());
            }
            return Err(Failure::Refused(format!(
                "status {} {}: {}",
                status.code, status.error_name, status.message
            )));
        }
    }

    pub(crate) fn io_error(&self, failure: Failure) -> IoError {
        let device = self.settings.device.clone();
        match failure {
            Failure::Refused(why) => IoError::Refused { device, why },
            Failure::Timeout(waited_s) => IoError::Timeout { device, waited_s },
            Failure::Link(message) => IoError::Link { device, message },
        }
    }

    /// Delivers `message` before `deadline`, reconnecting a lost link and trying again with a
    /// new identity; a refusal is an answer and is not retried.
    pub(crate) fn deliver(&mut self, message: &Message, deadline: Instant) -> Result<(), IoError> {
        let mut last = Failure::Link("no time left to deliver it".into());
        while Instant::now() < deadline {
            if self.conn.is_none() {
                let left = deadline.saturating_duration_since(Instant::now());
                match connect_within(self.settings.address, &self.settings.backoff, left) {
                    Ok(c) => {
                        ReplyCounts::add(&self.counts.reconnects);
                        self.conn = Some(c);
                    }
                    Err(e) => {
                        last = Failure::Link(format!("reconnecting: {e}"));
                        break;
                    }
                }
            }
            let id = self.next_id(self.last_t);
            let reply_by = deadline.min(Instant::now() + self.settings.timeout);
            match self.exchange(id, message, reply_by) {
                Ok(()) => return Ok(()),
                Err(Failure::Refused(why)) => return Err(self.io_error(Failure::Refused(why))),
                Err(other) => last = other,
            }
        }
        Err(self.io_error(last))
    }
}

impl<const NU: usize> Actuator<NU> for IgtlActuator<NU> {
    fn command(&mut self, u: &SVector<f64, NU>) -> Result<(), IoError> {
        let t = self.with_link(|link| Ok(link.last_t))?;
        self.command_at(t, u)
    }

    fn command_at(&mut self, t: f64, u: &SVector<f64, NU>) -> Result<(), IoError> {
        if u.iter().any(|v| !v.is_finite()) {
            return Err(IoError::Refused {
                device: self.name.clone(),
                why: format!("non-finite command {:?}", u.as_slice()),
            });
        }
        let message = Message::Sensor(SensorData {
            status: 0,
            unit: 0,
            data: u.iter().copied().collect(),
        });
        self.with_link(|link| link.command(t, &message))?;
        self.last = Some(*u);
        Ok(())
    }

    fn safe_stop(&mut self) -> Result<(), IoError> {
        self.counts
            .stop_acknowledged
            .store(false, Ordering::Relaxed);
        let last = self.last.unwrap_or_else(SVector::zeros);
        let zeros = Message::Sensor(SensorData {
            status: 0,
            unit: 0,
            data: (0..NU)
                .map(|i| if i < self.hold_on_stop { last[i] } else { 0.0 })
                .collect(),
        });
        self.with_link(|link| link.stop(&zeros))
    }

    fn name(&self) -> &str {
        &self.name
    }
}
