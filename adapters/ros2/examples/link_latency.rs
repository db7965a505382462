//! Tracker-to-command latency of the runner's devices over ROS 2 and over OpenIGTLink, on
//! this machine, in a private network namespace of its own (it runs itself again inside one).
//!
//! A rig thread publishes a tracker pose every 1/RATE s (at 1×, on the wall clock) and notes
//! when; steer's side polls its tracker device (`Ros2Tracker` or `IgtlSensor`), and for each
//! pose sends a command with its actuator device (`Ros2Actuator` or `IgtlActuator`, each
//! waiting for the driver's acknowledgement); the rig notes when each command arrives. The
//! latency is the time from a pose's publication to its command's arrival, on the rig's one
//! clock. Prints JSON: for each link the median, p99 and largest latency, and the steps lost.
//!
//! ```sh
//! cargo run --release -p steer-ros2 --example link_latency -- [STEPS] [RATE_HZ]
//! ```
#![expect(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "a measurement program: a failure stops it loudly"
)]

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use nalgebra::SVector;
use steer_framework::{Actuator, Sensor};
use steer_igtl::{
    Extract, IgtlActuator, IgtlSensor, IgtlServer, LinkSettings, Message, Status, Timestamp,
    Transform,
};
use steer_ros2::messages::builtin_interfaces::Time;
use steer_ros2::messages::geometry_msgs::{Point, Pose, PoseStamped, Vector3Stamped};
use steer_ros2::messages::std_msgs::Header;
use steer_ros2::{
    CommandSettings, CommandTopic, PoseReading, Ros2Actuator, Ros2Node, Ros2Settings, Ros2Tracker,
    TopicQos, TrackerTopic,
};

/// When each pose went out and when its command came back, per step.
type Times = Arc<Mutex<Vec<(Option<Instant>, Option<Instant>)>>>;

fn summary(times: &Times) -> serde_json::Value {
    let times = times.lock().unwrap();
    let mut ms: Vec<f64> = times
        .iter()
        .filter_map(|(sent, back)| {
            Some((back.as_ref()?.duration_since(*sent.as_ref()?)).as_secs_f64() * 1e3)
        })
        .collect();
    ms.sort_by(f64::total_cmp);
    let at = |q: f64| {
        ms.get(((ms.len() as f64 - 1.0) * q).round() as usize)
            .copied()
    };
    serde_json::json!({
        "steps": times.len(),
        "lost": times.len() - ms.len(),
        "median_ms": at(0.5),
        "p99_ms": at(0.99),
        "max_ms": ms.last(),
    })
}

/// Steer's side: each pose's command, `[step, 0, 0]`, until `steps` poses came or 10 s of
/// silence.
fn steer_side(
    tracker: &mut dyn Sensor<3>,
    actuator: &mut dyn Actuator<3>,
    steps: usize,
    rate: f64,
) {
    let mut seen = 0;
    let mut last = Instant::now();
    while seen < steps && last.elapsed() < Duration::from_secs(10) {
        match tracker.poll(f64::INFINITY).expect("the tracker") {
            Some(r) => {
                let k = (r.t * rate).round();
                actuator
                    .command_at(r.t, &SVector::from([k, 0.0, 0.0]))
                    .expect("the command");
                seen += 1;
                last = Instant::now();
            }
            None => std::thread::sleep(Duration::from_micros(50)),
        }
    }
    actuator.safe_stop().expect("the stop");
}

fn ros2(steps: usize, rate: f64) -> serde_json::Value {
    let mut settings = Ros2Settings::new(0, "/");
    settings.discovery_timeout = Duration::from_secs(20);
    let rig = Ros2Node::new(&settings).expect("the rig's node");
    let poses = rig
        .writer::<PoseStamped>("/tracker/tip", TopicQos::sensor_data())
        .unwrap();
    let mut commands = rig
        .reader::<Vector3Stamped>("/emns/field_command", TopicQos::commands())
        .unwrap();
    let node = Ros2Node::new(&settings).expect("steer's node");
    let mut tracker = Ros2Tracker::<3>::open(
        &node,
        TrackerTopic::new("/tracker/tip", PoseReading::Position),
    )
    .unwrap();
    let mut actuator = Ros2Actuator::<3>::open(
        &node,
        CommandSettings::new(
            "field",
            vec![CommandTopic::Vector3 {
                topic: "/emns/field_command".into(),
                first: 0,
                frame_id: "emns".into(),
            }],
        ),
    )
    .unwrap();
    poses.wait_for_subscriber(Duration::from_secs(20)).unwrap();
    commands
        .wait_for_publisher(Duration::from_secs(20))
        .unwrap();
    let times: Times = Arc::new(Mutex::new(vec![(None, None); steps]));
    let rig_times = Arc::clone(&times);
    let rig_thread = std::thread::spawn(move || {
        let start = Instant::now();
        let period = Duration::from_secs_f64(1.0 / rate);
        let mut next = 0;
        let end = start + period * (steps as u32) + Duration::from_secs(2);
        while Instant::now() < end {
            if next < steps && Instant::now() >= start + period * (next as u32) {
                let t = next as f64 / rate;
                let pose = PoseStamped {
                    header: Header {
                        stamp: Time::from_seconds(t).unwrap(),
                        frame_id: "world".into(),
                    },
                    pose: Pose {
                        position: Point {
                            x: t,
                            y: 0.0,
                            z: 0.0,
                        },
                        ..Pose::default()
                    },
                };
                rig_times.lock().unwrap()[next].0 = Some(Instant::now());
                poses.publish(pose).unwrap();
                next += 1;
            }
            while let Some(got) = commands.take().unwrap() {
                let k = got.message.vector.x as usize;
                if let Some(slot) = rig_times.lock().unwrap().get_mut(k) {
                    slot.1.get_or_insert(Instant::now());
                }
            }
            std::thread::sleep(Duration::from_micros(50));
        }
    });
    steer_side(&mut tracker, &mut actuator, steps, rate);
    rig_thread.join().unwrap();
    summary(&times)
}

fn igtl(steps: usize, rate: f64) -> serde_json::Value {
    let server = IgtlServer::bind("127.0.0.1:0").unwrap();
    let address = server.local_addr().unwrap();
    let times: Times = Arc::new(Mutex::new(vec![(None, None); steps]));
    let (rig_times, back_times) = (Arc::clone(&times), Arc::clone(&times));
    let rig = std::thread::spawn(move || {
        let mut frames = server.accept().unwrap();
        let mut commands = server.accept().unwrap();
        let replies = std::thread::spawn(move || {
            while let Ok(got) = commands.receive() {
                if let Message::Sensor(s) = &got.message {
                    let k = s.data[0] as usize;
                    if let Some(slot) = back_times.lock().unwrap().get_mut(k) {
                        slot.1.get_or_insert(Instant::now());
                    }
                }
                let ok = Message::Status(Status::ok("applied"));
                if commands.send("Field", got.header.timestamp, &ok).is_err() {
                    break;
                }
            }
        });
        let start = Instant::now();
        let period = Duration::from_secs_f64(1.0 / rate);
        for k in 0..steps {
            let at = start + period * (k as u32);
            std::thread::sleep(at.saturating_duration_since(Instant::now()));
            let t = k as f64 / rate;
            let pose = Transform::from_position_axis([t * 1e3, 0.0, 0.0], [0.0, 0.0, 1.0]);
            rig_times.lock().unwrap()[k].0 = Some(Instant::now());
            frames
                .send("Tip", Timestamp::from_seconds(t), &Message::Transform(pose))
                .unwrap();
        }
        std::thread::sleep(Duration::from_secs(2));
        drop(frames);
        let _ = replies.join();
    });
    let mut tracker =
        IgtlSensor::<3>::connect(LinkSettings::new(address, "Tip"), Extract::Position).unwrap();
    let mut actuator = IgtlActuator::<3>::connect(LinkSettings::new(address, "Field")).unwrap();
    steer_side(&mut tracker, &mut actuator, steps, rate);
    drop(tracker);
    drop(actuator);
    rig.join().unwrap();
    summary(&times)
}

fn main() {
    if let Some(status) = steer_test_support::rerun_in_private_network().expect("a private network")
    {
        std::process::exit(status.code().unwrap_or(1));
    }
    let args: Vec<String> = std::env::args().collect();
    let steps: usize = args.get(1).map_or(1000, |s| s.parse().expect("STEPS"));
    let rate: f64 = args.get(2).map_or(30.0, |s| s.parse().expect("RATE_HZ"));
    let ros2 = ros2(steps, rate);
    let igtl = igtl(steps, rate);
    println!(
        "{}",
        serde_json::to_string_pretty(&serde_json::json!({
            "rate_hz": rate,
            "ros2": ros2,
            "openigtlink": igtl,
        }))
        .unwrap()
    );
}
