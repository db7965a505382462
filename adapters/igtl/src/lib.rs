//! OpenIGTLink, the link of image-guided therapy (3D Slicer, PLUS, navigation systems):
//! frames with a CRC-64 and a body limit ([`read_frame`], [`write_frame`]), the TRANSFORM,
//! POSITION, POINT, STATUS, STRING, SENSOR and IMAGE messages ([`Message`]), and a TCP client
//! and server ([`connect`], [`IgtlServer`]) bound to loopback by default; the runner's devices
//! over it ([`IgtlSensor`], [`IgtlActuator`]) and the stream 3D Slicer shows ([`SlicerStream`]). Why this is ours and
//! not a crate, and what it was tested against: docs/decisions/0014-openigtlink.md.

mod actuator;
mod crc;
mod devices;
mod error;
mod link;
mod lock_step;
mod messages;
mod wire;

pub use actuator::{IgtlActuator, ReplyCounts};
pub use crc::crc64;
pub use devices::{
    Convert, Extract, IgtlSensor, LinkCounts, LinkSettings, MM_PER_M, READING_QUEUE, SlicerStream,
};
pub use error::IgtlError;
pub use link::{
    Backoff, DEFAULT_ADDRESS, IgtlConnection, IgtlServer, Received, connect, connect_within,
};
pub use lock_step::{CLOCK_DEVICE, LockStepClock, LockStepSync, lock_step_mark};
pub use messages::{Image, Message, PointElement, Position, SensorData, Status, Transform};
pub use wire::{
    DEFAULT_BODY_LIMIT, Frame, HEADER_SIZE, Header, MAX_BODY_LIMIT, Timestamp, read_frame,
    write_frame,
};
