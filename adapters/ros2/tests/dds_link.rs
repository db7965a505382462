//! The runner's devices over a real DDS link, against Eclipse Cyclone DDS (the `cyclonedds`
//! Python package) as the other nodes, each test inside a private network namespace:
//!
//! - a whole closed loop: Cyclone plays the tracker and a velocity stage in lock step
//!   (`tests/peers/cyclonedds_plant.py`), steer's runner drives it through `Ros2Tracker`,
//!   `Ros2Actuator` and `Ros2LockStep`; every pose is checked against the exact integral of
//!   the commands steer sent, and the stop against what Cyclone received;
//! - a publisher of another type on the tracker's topic is an error at start;
//! - a STOP that no subscriber acknowledges is an error, never a success;
//! - coil currents go out as one `Float64MultiArray`, bit for bit;
//! - a malformed sample (the right type name, the wrong bytes) is refused and counted, and the
//!   next sample is read;
//! - a Cyclone field probe's `MagneticField` samples are read bit for bit, in their frame.
#![expect(
    clippy::expect_used,
    reason = "test helpers outside #[test] functions stop loudly"
)]

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use nalgebra::SVector;
use steer_framework::{Actuator, Stamped};
use steer_ros2::messages::std_msgs::{Float64, Float64MultiArray};
use steer_ros2::{
    CommandSettings, CommandTopic, FieldSensorTopic, PoseReading, Ros2Actuator, Ros2Error,
    Ros2FieldSensor, Ros2LockStep, Ros2Node, Ros2Settings, Ros2Tracker, TopicQos, TrackerTopic,
};
use steer_runner::{BoxError, ClosedLoop, LogEntry, RunSettings, Runner};

fn peer_path(name: &str) -> String {
    format!("{}/tests/peers/{name}", env!("CARGO_MANIFEST_DIR"))
}

/// A peer script started with `args`, and its stdout line by line.
fn start_peer(script: &str, args: &[String]) -> (Child, mpsc::Receiver<String>) {
    let mut child = Command::new(steer_test_support::peer_python())
        .arg(peer_path(script))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("starting the Cyclone DDS peer");
    let (tx, lines) = mpsc::channel();
    let stdout = child.stdout.take().expect("the peer's stdout");
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    (child, lines)
}

/// The loop's gain, 1/s: with the 0.1 s period each step halves the error.
const GAIN: f64 = 5.0;
const PERIOD: f64 = 0.1;
const TARGET: [f64; 3] = [0.01, -0.005, 0.02];

/// A proportional controller of a velocity stage: `u = K (r − y)` from the latest pose (the
/// prior, the start at the origin, before the first: the runner's first step comes at t = 0,
/// before any reading).
struct Proportional {
    y: [f64; 3],
}

impl ClosedLoop<3> for Proportional {
    type Record = [f64; 3];
    fn measure(&mut self, _: usize, reading: &Stamped<&[f64]>) -> Result<(), BoxError> {
        self.y = [reading.value[0], reading.value[1], reading.value[2]];
        Ok(())
    }
    fn control(&mut self, _t: f64) -> Result<(SVector<f64, 3>, [f64; 3]), BoxError> {
        let y = self.y;
        let u = SVector::from_fn(|i, _| GAIN * (TARGET[i] - y[i]));
        Ok((u, y))
    }
}

#[derive(serde::Deserialize)]
struct PlantReport {
    /// `[sec, nanosec, ux, uy, uz]` of each command received.
    commands: Vec<[f64; 5]>,
    /// `[s, x, y, z]` of each pose published.
    poses: Vec<[f64; 4]>,
    last_command: [f64; 3],
}

#[test]
fn a_closed_loop_runs_in_lock_step_with_cyclone_dds_as_the_rig() {
    steer_test_support::in_private_network(
        "a_closed_loop_runs_in_lock_step_with_cyclone_dds_as_the_rig",
        || {
            let args = ["30", "0", "0", "0"].map(String::from);
            let (child, lines) = start_peer("cyclonedds_plant.py", &args);
            let mut settings = Ros2Settings::new(0, "/");
            settings.discovery_timeout = Duration::from_secs(20);
            let node = Ros2Node::new(&settings).unwrap();
            // in lock step the tracker is reliable: an acknowledged pose has arrived
            let tracker = TrackerTopic {
                qos: TopicQos {
                    depth: 256,
                    ..TopicQos::commands()
                },
                ..TrackerTopic::new("/tracker/tip", PoseReading::Position)
            };
            let tip = Ros2Tracker::<3>::open(&node, tracker).unwrap();
            let stage = Ros2Actuator::<3>::open(
                &node,
                CommandSettings {
                    ack_timeout: Duration::from_secs(5),
                    ..CommandSettings::new(
                        "stage",
                        vec![CommandTopic::Vector3 {
                            topic: "/stage/velocity_command".into(),
                            first: 0,
                            frame_id: "world".into(),
                        }],
                    )
                },
            )
            .unwrap();
            let clock = Ros2LockStep::open(&node, Duration::from_secs(10)).unwrap();
            assert_eq!(
                lines.recv_timeout(Duration::from_secs(40)).as_deref(),
                Ok("ready")
            );
            let mut runner = Runner::<3>::new(RunSettings::simulated(PERIOD, 2.0))
                .unwrap()
                .with_shared_clock(clock)
                .with_sensor(tip)
                .with_actuator(stage);
            let mut steps: Vec<(f64, [f64; 3])> = Vec::new();
            let mut log = |entry: &LogEntry<'_, [f64; 3]>| {
                if let LogEntry::Step { t, command, .. } = entry {
                    steps.push((*t, [command[0], command[1], command[2]]));
                }
                Ok(())
            };
            let mut app = Proportional { y: [0.0; 3] };
            let summary = runner.run(&mut app, &mut log).unwrap();
            drop(runner);
            let report = lines
                .recv_timeout(Duration::from_secs(30))
                .expect("the plant's report");
            let out = child.wait_with_output().unwrap();
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
            let report: PlantReport = serde_json::from_str(&report).unwrap();

            // every step ran (the slots 0, 0.1, …, 2.0 s) and every pose was accepted
            assert_eq!(summary.control_steps, 21);
            assert_eq!(steps.len(), 21);
            assert_eq!(summary.sensors[0].rejected(), 0, "{:?}", summary.sensors);
            assert_eq!(summary.sensors[0].accepted, report.poses.len());
            // the stage received each command bit for bit, then the stop: zeros
            assert_eq!(report.commands.len(), steps.len() + 1);
            for ((_, u), got) in steps.iter().zip(&report.commands) {
                assert_eq!(
                    [got[2], got[3], got[4]].map(f64::to_bits),
                    u.map(f64::to_bits)
                );
            }
            assert_eq!(
                report.last_command.map(f64::to_bits),
                [0.0_f64.to_bits(); 3]
            );
            // each pose is the exact integral of the commands, each held from its slot
            for pose in &report.poses {
                let s = pose[0];
                for i in 0..3 {
                    let mut x = 0.0;
                    for (k, (t, u)) in steps.iter().enumerate() {
                        let end = steps.get(k + 1).map_or(f64::INFINITY, |n| n.0);
                        x += u[i] * (s.min(end) - t).max(0.0);
                    }
                    assert!(
                        (pose[1 + i] - x).abs() < 1e-12,
                        "pose at {s}: {pose:?} against {x}"
                    );
                }
            }
            // and the loop converged: the error halves each step, from 23 mm
            let last = report.poses.last().unwrap();
            for i in 0..3 {
                assert!((last[1 + i] - TARGET[i]).abs() < 1e-6, "{last:?}");
            }
        },
    );
}

#[test]
fn another_type_on_the_trackers_topic_is_an_error_at_start() {
    steer_test_support::in_private_network(
        "another_type_on_the_trackers_topic_is_an_error_at_start",
        || {
            let (mut child, lines) = start_peer("cyclonedds_impostor.py", &[]);
            assert_eq!(
                lines.recv_timeout(Duration::from_secs(30)).as_deref(),
                Ok("ready")
            );
            let mut settings = Ros2Settings::new(0, "/");
            settings.discovery_timeout = Duration::from_secs(15);
            let node = Ros2Node::new(&settings).unwrap();
            let opened =
                Ros2Tracker::<6>::open(&node, TrackerTopic::new("/tracker/tip", PoseReading::Pose));
            let _ = child.kill();
            let _ = child.wait();
            match opened {
                Err(Ros2Error::WrongType {
                    topic,
                    expected,
                    found,
                }) => {
                    assert_eq!(topic, "/tracker/tip");
                    assert_eq!(expected, "geometry_msgs::msg::dds_::PoseStamped_");
                    assert_eq!(found, "std_msgs::msg::dds_::Float64_");
                }
                other => panic!("expected a wrong-type error, got {other:?}"),
            }
        },
    );
}

#[test]
fn a_stop_nobody_acknowledges_is_an_error() {
    steer_test_support::in_private_network("a_stop_nobody_acknowledges_is_an_error", || {
        let mut settings = Ros2Settings::new(0, "/");
        settings.discovery_timeout = Duration::from_millis(300);
        let node = Ros2Node::new(&settings).unwrap();
        let speed = || CommandSettings {
            stop_within: Duration::from_millis(500),
            ..CommandSettings::new(
                "insertion",
                vec![CommandTopic::Scalar {
                    topic: "/insertion/speed_command".into(),
                    component: 0,
                }],
            )
        };
        // no driver at start: refused
        assert!(matches!(
            Ros2Actuator::<1>::open(&node, speed()),
            Err(Ros2Error::NoSubscriber { .. })
        ));
        // a driver that goes away: the stop is not acknowledged
        settings.discovery_timeout = Duration::from_secs(10);
        let driver_node = Ros2Node::new(&settings).unwrap();
        let driver = driver_node
            .reader::<Float64>("/insertion/speed_command", TopicQos::commands())
            .unwrap();
        let node = Ros2Node::new(&settings).unwrap();
        let mut insertion = Ros2Actuator::<1>::open(&node, speed()).unwrap();
        insertion.command_at(0.0, &SVector::from([1e-3])).unwrap();
        drop(driver);
        drop(driver_node);
        let stopped = insertion.safe_stop();
        assert!(stopped.is_err(), "a stop with no driver succeeded");
        // a command that is not finite is refused before anything is sent
        assert!(
            insertion
                .command_at(0.1, &SVector::from([f64::NAN]))
                .is_err()
        );
    });
}

#[test]
fn coil_currents_go_out_as_one_array_in_calibration_order() {
    steer_test_support::in_private_network(
        "coil_currents_go_out_as_one_array_in_calibration_order",
        || {
            let mut settings = Ros2Settings::new(0, "/");
            settings.discovery_timeout = Duration::from_secs(10);
            let driver_node = Ros2Node::new(&settings).unwrap();
            let mut driver = driver_node
                .reader::<Float64MultiArray>("/emns/coil_currents", TopicQos::commands())
                .unwrap();
            let node = Ros2Node::new(&settings).unwrap();
            let mut coils = Ros2Actuator::<8>::open(
                &node,
                CommandSettings::new(
                    "coils",
                    vec![CommandTopic::Array {
                        topic: "/emns/coil_currents".into(),
                        first: 0,
                        len: 8,
                        label: "coils".into(),
                    }],
                ),
            )
            .unwrap();
            let currents = [1.5, -2.25, 0.0, -0.0, 5e-324, 20.0, -19.75, 3.0];
            coils.command_at(0.5, &SVector::from(currents)).unwrap();
            coils.safe_stop().unwrap();
            let mut got = Vec::new();
            let deadline = std::time::Instant::now() + Duration::from_secs(5);
            while got.len() < 2 && std::time::Instant::now() < deadline {
                while let Some(r) = driver.take().unwrap() {
                    got.push(r.message);
                }
                std::thread::sleep(Duration::from_millis(2));
            }
            assert_eq!(got.len(), 2, "the command and the stop");
            assert_eq!(
                got[0].data.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                currents.map(f64::to_bits).to_vec()
            );
            let dim = &got[0].layout.dim[0];
            assert_eq!((dim.label.as_str(), dim.size, dim.stride), ("coils", 8, 8));
            assert!(got[1].data.iter().all(|v| v.to_bits() == 0));
        },
    );
}

/// A payload of 8 bytes: a `std_msgs/Float64`, sent under `PoseStamped`'s type name by a
/// writer that lies about its type.
#[derive(Debug, serde::Serialize, serde::Deserialize)]
struct Short {
    data: f64,
}

#[test]
fn a_malformed_sample_is_refused_and_counted_and_the_next_is_read() {
    steer_test_support::in_private_network(
        "a_malformed_sample_is_refused_and_counted_and_the_next_is_read",
        || {
            let mut settings = Ros2Settings::new(0, "/");
            settings.discovery_timeout = Duration::from_secs(10);
            // the liar: RustDDS itself, with the right type name and the wrong bytes
            let liar = rustdds::DomainParticipant::new(0).unwrap();
            let qos = rustdds::QosPolicyBuilder::new()
                .reliability(rustdds::policy::Reliability::Reliable {
                    max_blocking_time: rustdds::Duration::from_millis(100),
                })
                .build();
            let topic = liar
                .create_topic(
                    "rt/tracker/tip".into(),
                    "geometry_msgs::msg::dds_::PoseStamped_".into(),
                    &qos,
                    rustdds::TopicKind::NoKey,
                )
                .unwrap();
            let short = liar
                .create_publisher(&qos)
                .unwrap()
                .create_datawriter_no_key::<Short, rustdds::CDRSerializerAdapter<Short>>(
                    &topic, None,
                )
                .unwrap();
            let node = Ros2Node::new(&settings).unwrap();
            let honest = node
                .writer::<steer_ros2::messages::geometry_msgs::PoseStamped>(
                    "/tracker/tip",
                    TopicQos::commands(),
                )
                .unwrap();
            let tracker = TrackerTopic {
                qos: TopicQos::commands(),
                timeout: Duration::from_secs(5),
                ..TrackerTopic::new("/tracker/tip", PoseReading::Position)
            };
            let mut tip = Ros2Tracker::<3>::open(&node, tracker).unwrap();
            honest.wait_for_subscriber(Duration::from_secs(10)).unwrap();
            std::thread::sleep(Duration::from_millis(500));
            short.write(Short { data: 0.5 }, None).unwrap();
            std::thread::sleep(Duration::from_millis(200));
            let mut pose = steer_ros2::messages::geometry_msgs::PoseStamped::default();
            pose.header.stamp.sec = 2;
            pose.pose.position.x = 0.01;
            honest.publish(pose).unwrap();
            let reading = steer_framework::Sensor::read(&mut tip).unwrap();
            assert_eq!((reading.t, reading.value[0]), (2.0, 0.01));
            let (taken, refused) = tip.counts();
            assert_eq!(
                (taken, refused),
                (1, 1),
                "the short sample was refused and counted"
            );
        },
    );
}

#[test]
fn a_field_probes_samples_are_read_bit_for_bit_in_their_frame() {
    steer_test_support::in_private_network(
        "a_field_probes_samples_are_read_bit_for_bit_in_their_frame",
        || {
            const COUNT: usize = 30;
            let mut settings = Ros2Settings::new(0, "/");
            settings.discovery_timeout = Duration::from_secs(30);
            let node = Ros2Node::new(&settings).unwrap();
            let (mut peer, lines) = start_peer("cyclonedds_probe.py", &[COUNT.to_string()]);
            let topic = FieldSensorTopic {
                qos: TopicQos::commands(),
                time_origin_s: 100.0,
                timeout: Duration::from_secs(5),
                frame_id: Some("emns".into()),
                ..FieldSensorTopic::new("/emns/field")
            };
            let mut probe = Ros2FieldSensor::open(&node, topic).unwrap();
            let counts = probe.counts_handle();
            assert_eq!(
                lines.recv_timeout(Duration::from_secs(60)).unwrap(),
                "ready"
            );
            for i in 0..COUNT {
                let r = steer_framework::Sensor::read(&mut probe).unwrap();
                // the peer's values, computed the same IEEE way
                let ns = i as u64 * 33_333_333;
                let t =
                    (100 + ns / 1_000_000_000) as f64 + (ns % 1_000_000_000) as f64 * 1e-9 - 100.0;
                let b = [1e-3 * i as f64, -2e-3, 0.035 + 1e-6 * i as f64];
                assert_eq!(r.t.to_bits(), t.to_bits(), "sample {i}");
                for (k, expected) in b.iter().enumerate() {
                    assert_eq!(
                        r.value[k].to_bits(),
                        expected.to_bits(),
                        "sample {i}, component {k}"
                    );
                }
            }
            assert_eq!(lines.recv_timeout(Duration::from_secs(60)).unwrap(), "done");
            use std::sync::atomic::Ordering::Relaxed;
            // nothing after the last: the sample in frame `elsewhere` that followed it (reliable,
            // so it comes) is taken and passed over, while the probe is still there (RustDDS
            // forgets the untaken samples of a writer that has left, docs/decisions/0023-ros2.md)
            let deadline = std::time::Instant::now() + Duration::from_secs(20);
            while counts.ignored.load(Relaxed) < COUNT / 5 && std::time::Instant::now() < deadline {
                let rest = steer_framework::Sensor::poll(&mut probe, f64::INFINITY).unwrap();
                assert!(rest.is_none(), "{rest:?}");
                std::thread::sleep(Duration::from_millis(10));
            }
            // the probe waits to be stopped once it has published everything
            let _ = peer.kill();
            let _ = peer.wait();
            // the samples in frame `elsewhere` were passed over and counted
            assert_eq!(counts.ignored.load(Relaxed), COUNT / 5);
            assert_eq!(counts.refused.load(Relaxed), 0);
            assert_eq!(counts.taken.load(Relaxed), COUNT + COUNT / 5);
        },
    );
}

#[test]
fn a_driver_on_rustdds_takes_the_stop_of_an_actuator_dropped_at_once() {
    steer_test_support::in_private_network(
        "a_driver_on_rustdds_takes_the_stop_of_an_actuator_dropped_at_once",
        || {
            let mut settings = Ros2Settings::new(0, "/");
            settings.discovery_timeout = Duration::from_secs(10);
            // the driver: a node of its own that takes its topic every 50 ms, as a driver's loop
            let driver_node = Ros2Node::new(&settings).unwrap();
            let mut driver = driver_node
                .reader::<Float64>("/insertion/speed_command", TopicQos::commands())
                .unwrap();
            let node = Ros2Node::new(&settings).unwrap();
            let mut stage = Ros2Actuator::<1>::open(
                &node,
                CommandSettings::new(
                    "stage",
                    vec![CommandTopic::Scalar {
                        topic: "/insertion/speed_command".into(),
                        component: 0,
                    }],
                ),
            )
            .unwrap();
            let taken = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
            let done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
            let (t2, d2) = (taken.clone(), done.clone());
            let poller = std::thread::spawn(move || {
                let until = std::time::Instant::now() + Duration::from_secs(20);
                while std::time::Instant::now() < until {
                    while let Some(got) = driver.take().unwrap() {
                        t2.lock().unwrap().push(got.message.data);
                    }
                    if d2.load(std::sync::atomic::Ordering::Relaxed) {
                        break;
                    }
                    std::thread::sleep(Duration::from_millis(50));
                }
            });
            stage.command_at(0.0, &SVector::from([2e-3])).unwrap();
            stage.safe_stop().unwrap();
            // the commander leaves as soon as the stop is acknowledged
            drop(stage);
            drop(node);
            std::thread::sleep(Duration::from_millis(500));
            done.store(true, std::sync::atomic::Ordering::Relaxed);
            poller.join().unwrap();
            // RustDDS forgets a departed reliable writer's untaken samples: without the linger
            // the stop would be acknowledged and never taken
            assert_eq!(*taken.lock().unwrap(), vec![2e-3, 0.0]);
        },
    );
}

#[test]
fn steer_and_a_cyclone_node_find_each_other_by_unicast_alone() {
    steer_test_support::in_unicast_network(
        "steer_and_a_cyclone_node_find_each_other_by_unicast_alone",
        || {
            // a network that carries no multicast: steer on the interface of one address,
            // Cyclone DDS on the other with a unicast peer list naming steer's, as the guide
            // tells a lab to configure its nodes (docs/guides/ros2.md)
            let [steer_ip, cyclone_ip] = steer_test_support::UNICAST_HOSTS;
            let mut settings = Ros2Settings::new(0, "/");
            settings.interface = Some(steer_ip.parse().expect("an IP address"));
            settings.discovery_timeout = Duration::from_secs(30);
            let node = Ros2Node::new(&settings).expect("a node on the unicast interface");
            let writer = node
                .writer::<steer_ros2::messages::geometry_msgs::PoseStamped>(
                    "/tracker/tip",
                    TopicQos::commands(),
                )
                .expect("a writer");
            let config = format!(
                "<CycloneDDS><Domain><General><Interfaces><NetworkInterface address=\"{cyclone_ip}\"/>\
                 </Interfaces><AllowMulticast>false</AllowMulticast></General><Discovery><Peers>\
                 <Peer address=\"{steer_ip}\"/></Peers><ParticipantIndex>auto</ParticipantIndex>\
                 </Discovery></Domain></CycloneDDS>"
            );
            let mut child = Command::new(steer_test_support::peer_python())
                .arg(peer_path("cyclonedds_listen.py"))
                .args(["rt/tracker/tip", "3"])
                .env("CYCLONEDDS_URI", config)
                .stdout(Stdio::piped())
                .stderr(Stdio::inherit())
                .spawn()
                .expect("starting the Cyclone DDS viewer");
            let mut lines = BufReader::new(child.stdout.take().expect("its stdout")).lines();
            writer
                .wait_for_subscriber(Duration::from_secs(30))
                .expect("Cyclone DDS found by unicast");
            assert_eq!(
                lines.next().and_then(Result::ok).as_deref(),
                Some("ready"),
                "Cyclone DDS found steer by unicast"
            );
            for i in 0..30 {
                let mut pose = steer_ros2::messages::geometry_msgs::PoseStamped::default();
                pose.header.stamp.sec = i;
                pose.pose.position.x = f64::from(i) * 1e-3;
                writer.publish(pose).expect("published");
                std::thread::sleep(Duration::from_millis(33));
            }
            writer
                .wait_acknowledged("pose", Duration::from_secs(10))
                .expect("every pose acknowledged");
            let seen = lines
                .next()
                .and_then(Result::ok)
                .expect("the viewer's count");
            assert!(child.wait().expect("the viewer").success());
            let seen: serde_json::Value = serde_json::from_str(&seen).expect("JSON");
            assert_eq!(seen["samples"], 30);
            assert_eq!(seen["last"][0], 29.0 * 1e-3);
        },
    );
}
