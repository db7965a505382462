//! What every sensor on a ROS 2 topic shares: samples taken without waiting, their header
//! stamps mapped to the run's clock, samples in another frame passed over and counted, a
//! peeked reading kept for the next poll.

use std::cell::RefCell;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use nalgebra::SVector;
use steer_framework::{IoError, Stamped};

use crate::messages::std_msgs::Header;
use crate::names::RosMessage;
use crate::topic::{ReaderCounts, TopicReader};

/// The values a sensor reads from a sample.
pub(crate) type Values<M, const NY: usize> = Box<dyn Fn(&M) -> SVector<f64, NY> + Send>;

/// A topic read as a sensor of `NY` values.
pub(crate) struct TopicSensor<M: RosMessage, const NY: usize> {
    pub(crate) name: String,
    reader: RefCell<TopicReader<M>>,
    header: fn(&M) -> &Header,
    values: Values<M, NY>,
    /// The device's clock at the run's start, s.
    time_origin_s: f64,
    /// How long `read` waits.
    pub(crate) timeout: Duration,
    /// The frame samples must be in (`None`: any).
    frame_id: Option<String>,
    ahead: Lookahead<Stamped<SVector<f64, NY>>>,
    pub(crate) counts: Arc<ReaderCounts>,
}

impl<M: RosMessage, const NY: usize> std::fmt::Debug for TopicSensor<M, NY> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TopicSensor")
            .field("topic", &self.name)
            .field("type", &M::ros_type_name())
            .field("frame_id", &self.frame_id)
            .field("counts", &self.counts)
            .finish_non_exhaustive()
    }
}

impl<M: RosMessage, const NY: usize> TopicSensor<M, NY> {
    pub(crate) fn new(
        reader: TopicReader<M>,
        header: fn(&M) -> &Header,
        values: Values<M, NY>,
        time_origin_s: f64,
        timeout: Duration,
        frame_id: Option<String>,
    ) -> Self {
        Self {
            name: reader.topic().to_string(),
            counts: reader.counts_handle(),
            reader: RefCell::new(reader),
            header,
            values,
            time_origin_s,
            timeout,
            frame_id,
            ahead: Lookahead::default(),
        }
    }

    /// Samples taken, and refused as malformed, so far.
    pub(crate) fn taken_and_refused(&self) -> (usize, usize) {
        (
            self.counts.taken.load(Ordering::Relaxed),
            self.counts.refused.load(Ordering::Relaxed),
        )
    }

    /// The next sample that has arrived, in the wanted frame.
    fn take(&self) -> Result<Option<Stamped<SVector<f64, NY>>>, IoError> {
        let mut reader = self.reader.borrow_mut();
        loop {
            let got = reader.take().map_err(|e| IoError::Device {
                device: self.name.clone(),
                message: e.to_string(),
            })?;
            let Some(got) = got else { return Ok(None) };
            let header = (self.header)(&got.message);
            if let Some(frame) = &self.frame_id
                && header.frame_id != *frame
            {
                self.counts.ignored.fetch_add(1, Ordering::Relaxed);
                continue;
            }
            return Ok(Some(Stamped {
                t: header.stamp.seconds() - self.time_origin_s,
                value: (self.values)(&got.message),
            }));
        }
    }

    /// [`steer_framework::Sensor::read`]: waits up to the timeout for a sample.
    pub(crate) fn read(&mut self) -> Result<Stamped<SVector<f64, NY>>, IoError> {
        let (name, timeout) = (self.name.clone(), self.timeout);
        read_within(&name, timeout, || self.poll())
    }

    /// [`steer_framework::Sensor::next_stamp`]: the stamp of the first sample that has
    /// arrived, kept for the next poll.
    pub(crate) fn next_stamp(&self) -> Option<f64> {
        self.ahead.peek(|| self.take(), |r| r.t)
    }

    /// [`steer_framework::Sensor::poll`]: what has arrived, without waiting.
    pub(crate) fn poll(&mut self) -> Result<Option<Stamped<SVector<f64, NY>>>, IoError> {
        self.ahead.poll(|| self.take())
    }
}

/// A reading taken ahead of its poll, for a polled sensor's `next_stamp`: [`Lookahead::peek`]
/// takes one when none is held and keeps it (or the error met) for the next
/// [`Lookahead::poll`], which hands out the error first, then the held reading, then a fresh
/// one.
///
/// # Example
/// ```
/// let ahead = steer_ros2::Lookahead::default();
/// let mut queue = vec![2.0, 1.0];
/// let mut take = || Ok(queue.pop());
/// assert_eq!(ahead.peek(&mut take, |t| *t), Some(1.0));
/// assert_eq!(ahead.poll(&mut take)?, Some(1.0)); // the one peeked
/// assert_eq!(ahead.poll(&mut take)?, Some(2.0));
/// # Ok::<(), steer_framework::IoError>(())
/// ```
#[derive(Debug)]
pub struct Lookahead<R> {
    held: RefCell<Option<R>>,
    /// An error met while peeking, returned by the next poll.
    error: RefCell<Option<IoError>>,
}

impl<R> Default for Lookahead<R> {
    fn default() -> Self {
        Self {
            held: RefCell::new(None),
            error: RefCell::new(None),
        }
    }
}

impl<R> Lookahead<R> {
    /// `look` at the held reading, taking one with `take` when none is held.
    pub fn peek<T>(
        &self,
        take: impl FnOnce() -> Result<Option<R>, IoError>,
        look: impl FnOnce(&R) -> T,
    ) -> Option<T> {
        let mut held = self.held.borrow_mut();
        if held.is_none() {
            match take() {
                Ok(r) => *held = r,
                Err(e) => *self.error.borrow_mut() = Some(e),
            }
        }
        held.as_ref().map(look)
    }

    /// The error a peek met, else the held reading, else what `take` gives.
    ///
    /// # Errors
    /// The peek's error, or `take`'s.
    pub fn poll(
        &self,
        take: impl FnOnce() -> Result<Option<R>, IoError>,
    ) -> Result<Option<R>, IoError> {
        if let Some(e) = self.error.borrow_mut().take() {
            return Err(e);
        }
        if let Some(r) = self.held.borrow_mut().take() {
            return Ok(Some(r));
        }
        take()
    }
}

/// [`steer_framework::Sensor::read`] for a sensor that can only be polled: `poll` every 200 µs
/// until it gives a reading, [`IoError::Timeout`] naming `device` after `timeout`.
///
/// # Errors
/// The poll's error, or the timeout.
///
/// # Example
/// ```
/// use std::time::Duration;
/// let mut polls = 0;
/// let r = steer_ros2::read_within("probe", Duration::from_secs(1), || {
///     polls += 1;
///     Ok((polls == 3).then_some(0.5))
/// });
/// assert_eq!(r?, 0.5);
/// let silent = steer_ros2::read_within::<f64>("probe", Duration::from_millis(1), || Ok(None));
/// assert!(silent.unwrap_err().to_string().contains("probe"));
/// # Ok::<(), steer_framework::IoError>(())
/// ```
pub fn read_within<R>(
    device: &str,
    timeout: Duration,
    mut poll: impl FnMut() -> Result<Option<R>, IoError>,
) -> Result<R, IoError> {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(r) = poll()? {
            return Ok(r);
        }
        if Instant::now() >= deadline {
            return Err(IoError::Timeout {
                device: device.into(),
                waited_s: timeout.as_secs_f64(),
            });
        }
        std::thread::sleep(Duration::from_micros(200));
    }
}
