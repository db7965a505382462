//! The runner drives a device over OpenIGTLink on loopback: a rig thread integrates `ẋ = u` in
//! real time, publishes the position as TRANSFORM (mm) at 50 Hz, takes SENSOR commands and
//! answers STATUS; the runner's `IgtlSensor` and `IgtlActuator` close the loop on the wall clock.
#![expect(
    clippy::unwrap_used,
    clippy::panic,
    reason = "helpers outside #[test]: a failed set-up or a rig error fails the test"
)]
#![expect(
    clippy::float_cmp,
    reason = "stamps and positions that must come back exactly"
)]

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use nalgebra::SVector;
use steer_framework::{Sensor, Stamped};
use steer_igtl::{
    Extract, IgtlActuator, IgtlError, IgtlSensor, IgtlServer, LinkSettings, Message, Status,
    Timestamp, Transform,
};
use steer_runner::{BoxError, ClosedLoop, LogEntry, RunError, RunSettings, Runner};

/// The rig: tracker and actuator on one server, commands above `limit` refused.
fn rig(
    server: IgtlServer,
    epoch: Instant,
    limit: f64,
    done: Arc<AtomicBool>,
) -> std::thread::JoinHandle<(f64, usize, bool)> {
    std::thread::spawn(move || {
        let mut tracker = server.accept().unwrap();
        let mut coil = server.accept().unwrap();
        coil.set_read_timeout(Some(Duration::from_millis(1)))
            .unwrap();
        let (mut x, mut u, mut commands, mut stopped) = (0.0f64, 0.0f64, 0usize, false);
        let mut last = Instant::now();
        let mut next_frame = 0.0;
        while !done.load(Ordering::Relaxed) {
            let now = Instant::now();
            x += u * (now - last).as_secs_f64();
            last = now;
            let t = (now - epoch).as_secs_f64();
            if t >= next_frame {
                let pose = Transform::from_rotation_translation(
                    [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
                    [x * 1000.0, 0.0, 0.0],
                );
                if tracker
                    .send("Tip", Timestamp::from_seconds(t), &Message::Transform(pose))
                    .is_err()
                {
                    break;
                }
                next_frame += 0.02;
            }
            match coil.receive() {
                Ok(r) => {
                    let reply = match r.message {
                        Message::Sensor(s) if s.data.first().is_some_and(|v| v.abs() > limit) => {
                            Status {
                                code: 10,
                                subcode: 1,
                                error_name: "Limit".into(),
                                message: format!("{} over {limit}", s.data[0]),
                            }
                        }
                        Message::Sensor(s) => {
                            u = s.data[0];
                            commands += 1;
                            Status::ok("applied")
                        }
                        Message::String { text, .. } if text == "STOP" => {
                            u = 0.0;
                            stopped = true;
                            Status::ok("stopped")
                        }
                        _ => Status::ok(""),
                    };
                    // the reply echoes the command's identity, its stamp
                    coil.send("Coil", r.header.timestamp, &Message::Status(reply))
                        .unwrap();
                }
                Err(IgtlError::Io(_)) => {}
                Err(IgtlError::Closed) => break,
                Err(e) => panic!("rig: {e}"),
            }
            std::thread::sleep(Duration::from_micros(200));
        }
        (x, commands, stopped)
    })
}

/// Proportional control toward 10 mm.
struct Toward10mm {
    x: f64,
}

impl ClosedLoop<1> for Toward10mm {
    type Record = ();
    fn measure(&mut self, _: usize, r: &Stamped<&[f64]>) -> Result<(), BoxError> {
        self.x = r.value[0];
        Ok(())
    }
    fn control(&mut self, _: f64) -> Result<(SVector<f64, 1>, ()), BoxError> {
        Ok((SVector::from([2.0 * (0.01 - self.x)]), ()))
    }
}

fn run_against_rig(limit: f64) -> (Result<steer_runner::RunSummary, RunError>, f64, usize, bool) {
    let server = IgtlServer::bind("127.0.0.1:0").unwrap();
    let addr = server.local_addr().unwrap();
    let epoch = Instant::now();
    let done = Arc::new(AtomicBool::new(false));
    let rig = rig(server, epoch, limit, Arc::clone(&done));
    let sensor =
        IgtlSensor::<3>::connect(LinkSettings::new(addr, "Tip"), Extract::Position).unwrap();
    let actuator = IgtlActuator::<1>::connect(LinkSettings::new(addr, "Coil")).unwrap();
    let settings = RunSettings::wall_clock(0.1, 1.5);
    let result = Runner::<1>::new(settings)
        .unwrap()
        .with_sensor(sensor)
        .with_actuator(actuator)
        .run(&mut Toward10mm { x: 0.0 }, &mut |_: &LogEntry<'_, ()>| {
            Ok(())
        });
    done.store(true, Ordering::Relaxed);
    let (x, commands, stopped) = rig.join().unwrap();
    (result, x, commands, stopped)
}

#[test]
fn the_runner_closes_a_loop_over_openigtlink() {
    let (result, x, commands, stopped) = run_against_rig(1.0);
    let s = result.unwrap();
    // 16 steps at 10 Hz; 50 Hz tracking for 1.5 s
    assert_eq!(s.control_steps, 16);
    assert!(
        (60..=80).contains(&s.sensors[0].accepted),
        "{:?}",
        s.sensors[0]
    );
    // every step's command, then safe_stop's zeros
    assert_eq!(commands, 17);
    assert!(stopped, "safe_stop reached the rig");
    // the sampled loop x_k = 10 mm (1 − 0.8^k) with a frame's delay: about 9.7 mm after 15 steps
    assert!((0.0085..0.0101).contains(&x), "x = {x} m");
}

#[test]
fn a_refused_command_stops_the_rig() {
    // the first command asks 20 mm/s; the rig allows 10 mm/s and answers a limit status
    let (result, x, commands, stopped) = run_against_rig(0.01);
    match result {
        Err(RunError::Io { stage, source, .. }) => {
            assert_eq!(stage, "command");
            assert!(source.to_string().contains("Limit"), "{source}");
        }
        other => panic!("{other:?}"),
    }
    // only safe_stop's zeros were applied: the needle never moved
    assert_eq!((commands, x.to_bits()), (1, 0f64.to_bits()));
    assert!(stopped);
}

#[test]
fn the_sensor_reconnects_and_counts_refused_frames() {
    let server = IgtlServer::bind("127.0.0.1:0").unwrap();
    let addr = server.local_addr().unwrap();
    let mut settings = LinkSettings::new(addr, "Tip");
    settings.timeout = Duration::from_secs(5);
    let mut sensor = IgtlSensor::<6>::connect(settings, Extract::Pose).unwrap();
    let pose = |mm: f64| {
        Message::Transform(Transform::from_rotation_translation(
            [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]],
            [mm, 0.0, 0.0],
        ))
    };
    {
        let mut first = server.accept().unwrap();
        first
            .send("Tip", Timestamp::from_seconds(1.0), &pose(1.0))
            .unwrap();
        // a frame with a broken layout, then one of another device: neither is a reading
        first
            .send(
                "Tip",
                Timestamp::from_seconds(1.1),
                &Message::Other {
                    kind: "TRANSFORM".into(),
                    content: vec![0; 5],
                },
            )
            .unwrap();
        first
            .send("Other", Timestamp::from_seconds(1.2), &pose(9.0))
            .unwrap();
    }
    let r = sensor.read().unwrap();
    assert_eq!(r.t, 1.0);
    // position in m, heading = the rotation's third column (0, −1, 0)
    assert_eq!(r.value.as_slice(), &[0.001, 0.0, 0.0, 0.0, -1.0, 0.0]);
    // the first link closed; the receiver reconnects to the same server
    let mut second = server.accept().unwrap();
    second
        .send("Tip", Timestamp::from_seconds(2.0), &pose(2.0))
        .unwrap();
    let r = sensor.read().unwrap();
    assert_eq!((r.t, r.value[0]), (2.0, 0.002));
    assert_eq!(sensor.counts().refused.load(Ordering::Relaxed), 1);
    assert!(sensor.counts().reconnects.load(Ordering::Relaxed) >= 1);
}
