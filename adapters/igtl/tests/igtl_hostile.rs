//! A hostile field device on loopback against `IgtlActuator`: each device misbehaves in one way
//! that real devices and networks do (duplicated or stale replies, chatter that never answers,
//! echoes, heartbeats, a reply dribbled a byte at a time, an oversized frame, garbage bytes,
//! a dropped link), and the actuator must match replies to their commands, keep one deadline
//! per command, and deliver STOP on every path (docs/rig-protocol.md).
//!
//! The verdicts do not depend on the machine's speed: a deadline that holds is checked against
//! a bound many times the deadline (before, these cases blocked for ever or for seconds).
#![expect(
    clippy::unwrap_used,
    clippy::panic,
    reason = "helpers outside #[test]: a failed set-up fails the test"
)]

use std::io::Write;
use std::net::{TcpListener, TcpStream};
use std::sync::atomic::Ordering;
use std::sync::mpsc::{Sender, channel};
use std::time::{Duration, Instant};

use nalgebra::SVector;
use steer_framework::{Actuator, IoError};
use steer_igtl::{
    IgtlActuator, LinkSettings, Message, ReplyCounts, Status, Timestamp, Transform, read_frame,
    write_frame,
};

/// What the device does with one command on its link.
#[derive(Clone, Copy, Debug)]
enum Misbehaviour {
    /// Answers OK, twice.
    DuplicateOk,
    /// Answers OK to commands and refuses STOP, each reply sent twice.
    DuplicateRefusingStop,
    /// Sends tracker frames and never answers.
    Chatter,
    /// Echoes the command back and never answers.
    Echo,
    /// Sends OK statuses stamped with no command's identity (a heartbeat).
    Heartbeat,
    /// Dribbles its OK one byte per 100 ms.
    Dribble,
    /// Sends a frame header announcing an enormous body.
    Oversized,
    /// Sends 200 garbage bytes.
    Garbage,
    /// Closes the link.
    Hangs,
}

/// What the device saw: the commands and STOPs on each link, in order (link index, text).
type Seen = Vec<(usize, String)>;

fn frame(device: &str, stamp: Timestamp, message: &Message) -> Vec<u8> {
    let mut out = Vec::new();
    write_frame(
        &mut out,
        message.kind(),
        device,
        stamp,
        &message.encode().unwrap(),
    )
    .unwrap();
    out
}

fn status(ok: bool) -> Message {
    Message::Status(if ok {
        Status::ok("applied")
    } else {
        Status {
            code: 2,
            subcode: 3,
            error_name: "Fault".into(),
            message: "the device did not stop".into(),
        }
    })
}

/// Serves one device: the first link misbehaves as `first`; later links (the actuator's
/// reconnections) answer honestly. Every command it read is reported on `seen`.
fn hostile_device(first: Misbehaviour, seen: Sender<(usize, String)>) -> std::net::SocketAddr {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap();
    std::thread::spawn(move || {
        for link in 0..4 {
            let Ok((mut stream, _)) = listener.accept() else {
                return;
            };
            let seen = seen.clone();
            std::thread::spawn(move || serve_link(&mut stream, link, first, &seen));
        }
    });
    addr
}

fn serve_link(
    stream: &mut TcpStream,
    link: usize,
    first: Misbehaviour,
    seen: &Sender<(usize, String)>,
) {
    stream.set_nodelay(true).unwrap();
    let mut reader = stream.try_clone().unwrap();
    while let Ok(f) = read_frame(&mut reader, 1 << 20) {
        let message = Message::decode(&f.header.kind, &f.header.device, &f.content).unwrap();
        let text = match &message {
            Message::String { text, .. } => text.clone(),
            Message::Sensor(s) => format!("{:?}", s.data),
            other => format!("{other:?}"),
        };
        let is_stop = text == "STOP";
        let _ = seen.send((link, text));
        let id = f.header.timestamp;
        let honest = link > 0;
        let out: Vec<u8> = match (honest, first) {
            (true, _) => frame("Field", id, &status(true)),
            (false, Misbehaviour::DuplicateOk) => frame("Field", id, &status(true)).repeat(2),
            (false, Misbehaviour::DuplicateRefusingStop) => {
                frame("Field", id, &status(!is_stop)).repeat(2)
            }
            (false, Misbehaviour::Chatter) => {
                // tracker frames for 3 s, never a reply
                for k in 0..300 {
                    let pose =
                        Transform::from_position_axis([f64::from(k), 0.0, 0.0], [0.0, 0.0, 1.0]);
                    let bytes = frame(
                        "Tip",
                        Timestamp::from_seconds(f64::from(k) * 0.01),
                        &Message::Transform(pose),
                    );
                    if stream.write_all(&bytes).is_err() {
                        return;
                    }
                    std::thread::sleep(Duration::from_millis(10));
                }
                continue;
            }
            (false, Misbehaviour::Echo) => frame("Field", id, &message),
            (false, Misbehaviour::Heartbeat) => {
                let mut beats = Vec::new();
                for k in 0..50u32 {
                    beats.extend(frame(
                        "Field",
                        Timestamp {
                            seconds: 1_000_000 + k,
                            fraction: 0,
                        },
                        &status(true),
                    ));
                }
                beats
            }
            (false, Misbehaviour::Dribble) => {
                for b in frame("Field", id, &status(true)) {
                    if stream.write_all(&[b]).is_err() {
                        return;
                    }
                    std::thread::sleep(Duration::from_millis(100));
                }
                continue;
            }
            (false, Misbehaviour::Oversized) => {
                let mut header = frame("Field", id, &status(true));
                header[42..50].copy_from_slice(&u64::MAX.to_be_bytes());
                header.truncate(58);
                header
            }
            (false, Misbehaviour::Garbage) => (0..200u8).map(|b| b.wrapping_mul(37)).collect(),
            (false, Misbehaviour::Hangs) => return,
        };
        if stream.write_all(&out).is_err() {
            return;
        }
    }
}

fn settings(addr: std::net::SocketAddr) -> LinkSettings {
    let mut s = LinkSettings::new(addr, "Field");
    s.timeout = Duration::from_millis(200);
    s.stop_within = Duration::from_secs(5);
    s
}

/// What one command and `safe_stop` against a misbehaving device came to.
struct Outcome {
    commanded: Result<(), IoError>,
    stopped: Result<(), IoError>,
    /// How long the command took.
    took: Duration,
    counts: std::sync::Arc<ReplyCounts>,
    /// What the device saw.
    seen: Seen,
}

/// One command, then `safe_stop`, against a device that misbehaves as `how`.
fn against(how: Misbehaviour) -> Outcome {
    let (tx, rx) = channel();
    let addr = hostile_device(how, tx);
    let mut field = IgtlActuator::<4>::connect(settings(addr)).unwrap();
    let counts = field.counts_handle();
    let start = Instant::now();
    let commanded = field.command_at(1.0, &SVector::from([0.001, 0.01, 0.0, 0.0]));
    let took = start.elapsed();
    let stopped = field.safe_stop();
    drop(field);
    std::thread::sleep(Duration::from_millis(50));
    Outcome {
        commanded,
        stopped,
        took,
        counts,
        seen: rx.try_iter().collect(),
    }
}

/// A bound that only a command waiting past its deadline breaks, on any load: 200 ms deadline,
/// 10 s bound (before, the chatter and the heartbeat blocked for ever, the dribble 9.4 s for
/// one command of the rig).
const FAR_PAST_THE_DEADLINE: Duration = Duration::from_secs(10);

#[test]
fn a_duplicated_ok_does_not_shift_the_replies() {
    let Outcome {
        commanded,
        stopped,
        counts,
        ..
    } = against(Misbehaviour::DuplicateOk);
    commanded.unwrap();
    stopped.unwrap();
    // the command's duplicate is read while the zeros wait, the zeros' while STOP waits
    assert!(counts.stale.load(Ordering::Relaxed) >= 2);
    assert_eq!(counts.matched.load(Ordering::Relaxed), 3);
    assert!(counts.stop_acknowledged.load(Ordering::Relaxed));
}

#[test]
fn a_refused_stop_behind_duplicated_oks_is_never_success() {
    let Outcome {
        commanded,
        stopped,
        counts,
        ..
    } = against(Misbehaviour::DuplicateRefusingStop);
    commanded.unwrap();
    // before, the zeros' duplicated OK was read as STOP's answer and the stop succeeded
    match stopped {
        Err(IoError::Refused { why, .. }) => assert!(why.contains("did not stop"), "{why}"),
        other => panic!("{other:?}"),
    }
    assert!(!counts.stop_acknowledged.load(Ordering::Relaxed));
}

/// A device that never answers its command on the first link: the command fails within its
/// deadline, and `safe_stop` reconnects and has its zeros and STOP acknowledged.
fn silent_then_stopped(how: Misbehaviour) {
    let Outcome {
        commanded,
        stopped,
        took,
        counts,
        seen,
    } = against(how);
    assert!(
        matches!(
            commanded,
            Err(IoError::Timeout { .. } | IoError::Link { .. })
        ),
        "{how:?}: {commanded:?}"
    );
    assert!(
        took < FAR_PAST_THE_DEADLINE,
        "{how:?}: the command took {took:?}"
    );
    stopped.unwrap_or_else(|e| panic!("{how:?}: {e}"));
    assert!(counts.stop_acknowledged.load(Ordering::Relaxed), "{how:?}");
    assert!(counts.reconnects.load(Ordering::Relaxed) >= 1, "{how:?}");
    // the STOP reached the device on a fresh link
    assert!(
        seen.iter().any(|(link, text)| *link > 0 && text == "STOP"),
        "{how:?}: {seen:?}"
    );
}

#[test]
fn a_device_that_chatters_but_never_answers_meets_the_deadline() {
    silent_then_stopped(Misbehaviour::Chatter);
}

#[test]
fn an_echo_of_the_command_is_no_answer() {
    silent_then_stopped(Misbehaviour::Echo);
}

#[test]
fn a_heartbeat_is_no_answer() {
    let Outcome {
        commanded, counts, ..
    } = against(Misbehaviour::Heartbeat);
    assert!(
        matches!(commanded, Err(IoError::Timeout { .. })),
        "{commanded:?}"
    );
    assert!(counts.unmatched.load(Ordering::Relaxed) >= 1);
    silent_then_stopped(Misbehaviour::Heartbeat);
}

#[test]
fn a_reply_dribbled_byte_by_byte_cannot_stretch_the_deadline() {
    silent_then_stopped(Misbehaviour::Dribble);
}

#[test]
fn an_oversized_frame_is_a_link_error_and_stop_is_still_delivered() {
    let Outcome { commanded, .. } = against(Misbehaviour::Oversized);
    assert!(
        matches!(commanded, Err(IoError::Link { .. })),
        "{commanded:?}"
    );
    silent_then_stopped(Misbehaviour::Oversized);
}

#[test]
fn garbage_bytes_and_a_dropped_link_still_let_stop_through() {
    silent_then_stopped(Misbehaviour::Garbage);
    silent_then_stopped(Misbehaviour::Hangs);
}

#[test]
fn a_device_that_is_gone_fails_the_stop_within_its_bound() {
    // the listener takes the connection and goes away: nothing answers, nothing can reconnect
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let mut s = settings(listener.local_addr().unwrap());
    s.stop_within = Duration::from_millis(500);
    let mut field = IgtlActuator::<4>::connect(s).unwrap();
    let counts = field.counts_handle();
    drop(listener);
    let start = Instant::now();
    let stopped = field.safe_stop();
    assert!(
        matches!(stopped, Err(IoError::Link { .. } | IoError::Timeout { .. })),
        "{stopped:?}"
    );
    assert!(start.elapsed() < FAR_PAST_THE_DEADLINE);
    assert!(!counts.stop_acknowledged.load(Ordering::Relaxed));
}

#[test]
fn a_tracker_that_floods_the_link_cannot_grow_the_client() {
    // before, every frame was queued: a 1e5 Hz tracker grew the client to 359 MB; now the
    // queue holds READING_QUEUE readings and the rest are dropped and counted
    use steer_framework::Sensor;
    use steer_igtl::{Extract, IgtlSensor, IgtlServer, READING_QUEUE};
    let server = IgtlServer::bind("127.0.0.1:0").unwrap();
    let mut sensor = IgtlSensor::<3>::connect(
        LinkSettings::new(server.local_addr().unwrap(), "Tip"),
        Extract::Position,
    )
    .unwrap();
    let counts = sensor.counts_handle();
    let mut tracker = server.accept().unwrap();
    let sent = 50_000u32;
    for k in 0..sent {
        let pose = Transform::from_position_axis([1.0, 2.0, 3.0], [0.0, 0.0, 1.0]);
        tracker
            .send(
                "Tip",
                Timestamp {
                    seconds: k,
                    fraction: 0,
                },
                &Message::Transform(pose),
            )
            .unwrap();
    }
    // nobody reads the queue: once the receiver has seen every frame, it holds exactly
    // READING_QUEUE of them and has dropped the rest (waiting as long as any machine needs)
    let expected_drops = sent as usize - READING_QUEUE;
    let deadline = Instant::now() + Duration::from_secs(120);
    while counts.overflowed.load(Ordering::Relaxed) < expected_drops && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert_eq!(counts.overflowed.load(Ordering::Relaxed), expected_drops);
    let mut queued = 0usize;
    while let Ok(Some(_)) = sensor.poll(0.0) {
        queued += 1;
    }
    assert_eq!(queued, READING_QUEUE);
}
