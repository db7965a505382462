//! steer's CDR encoding of every ROS 2 message type it exchanges, against Eclipse Cyclone DDS's
//! own serializer (the `cyclonedds` Python package, declared independently in
//! `tests/peers/cyclonedds_samples.py` with ROS 2's DDS type names). Both sides build one sample
//! of each type from the same values; the bytes must be equal, and each side must decode the
//! other's to the same bits. Then the samples cross a real DDS link both ways: steer publishes
//! each type at 30 Hz, Cyclone DDS (`tests/peers/cyclonedds_echo.py`) reads and re-publishes
//! it, and steer reads the echo, bit for bit; inside a private network namespace.
#![expect(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "test helpers outside #[test] functions unwrap freely"
)]

use std::collections::BTreeMap;
use std::f64::consts::FRAC_1_SQRT_2;
use std::io::{BufRead, BufReader, Write};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use steer_ros2::messages::builtin_interfaces::Time;
use steer_ros2::messages::geometry_msgs::{
    Point, PointStamped, Pose, PoseStamped, PoseWithCovariance, PoseWithCovarianceStamped,
    Quaternion, Transform, TransformStamped, Vector3, Vector3Stamped,
};
use steer_ros2::messages::nav_msgs::Path;
use steer_ros2::messages::sensor_msgs::{CameraInfo, Image, MagneticField, RegionOfInterest};
use steer_ros2::messages::std_msgs::{
    Float64, Float64MultiArray, Header, MultiArrayDimension, MultiArrayLayout,
};
use steer_ros2::messages::tf2_msgs::TFMessage;
use steer_ros2::{Ros2Node, Ros2Settings, RosMessage, TopicQos, decode, encode};

const PEER: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/peers/cyclonedds_samples.py"
);
const ECHO_PEER: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/peers/cyclonedds_echo.py"
);

const STAMP: Time = Time {
    sec: 2_147_483_000,
    nanosec: 999_999_999,
};

fn header(frame: &str) -> Header {
    Header {
        stamp: STAMP,
        frame_id: frame.into(),
    }
}

fn tip() -> Pose {
    Pose {
        position: Point {
            x: 0.012,
            y: -0.0,
            z: 1e-3,
        },
        orientation: Quaternion {
            x: 0.0,
            y: FRAC_1_SQRT_2,
            z: 0.0,
            w: FRAC_1_SQRT_2,
        },
    }
}

/// Decodes a sample, checks it against the type's value and returns it encoded again.
type DecodeCheck = Box<dyn Fn(&[u8]) -> Result<Vec<u8>, String>>;

/// One type's topics to the echo peer and back.
trait Echo {
    /// Publishes the type's sample once.
    fn send(&mut self);
    /// Takes the echoes that arrived; an error names the first that differed.
    fn receive(&mut self) -> Result<(), String>;
    /// Echoes received (all equal to the sample, bit for bit).
    fn received(&self) -> usize;
    /// Waits for the peer's reader of our topic.
    fn wait_for_peer(&self);
    /// Waits until the peer has acknowledged every sample sent.
    fn acknowledged(&self) -> Result<(), String>;
}

type OpenEcho = Box<dyn Fn(&Ros2Node) -> Box<dyn Echo>>;

/// One sample of a type: its encoding, a check that Cyclone's bytes decode to it, and its
/// topics on a DDS link.
struct Case {
    encoded: Vec<u8>,
    decodes_to_itself: DecodeCheck,
    open_echo: OpenEcho,
}

struct TypedEcho<M: RosMessage> {
    message: M,
    encoded: Vec<u8>,
    to_peer: steer_ros2::TopicWriter<M>,
    from_peer: steer_ros2::TopicReader<M>,
    received: usize,
}

/// The topic token of a type: `geometry_msgs_PoseStamped`.
fn token<M: RosMessage>() -> String {
    format!("{}_{}", M::PACKAGE, M::NAME)
}

impl<M: RosMessage + Clone> Echo for TypedEcho<M> {
    fn send(&mut self) {
        self.to_peer.publish(self.message.clone()).unwrap();
    }
    fn receive(&mut self) -> Result<(), String> {
        while let Some(got) = self.from_peer.take().map_err(|e| e.to_string())? {
            let bytes = encode(&got.message).map_err(|e| e.to_string())?;
            if bytes != self.encoded {
                return Err(format!(
                    "{}: echo {} came back as {} instead of {}",
                    M::ros_type_name(),
                    self.received,
                    hex(&bytes),
                    hex(&self.encoded)
                ));
            }
            self.received += 1;
        }
        if self
            .from_peer
            .counts()
            .refused
            .load(std::sync::atomic::Ordering::Relaxed)
            > 0
        {
            return Err(format!(
                "{}: refused an echo: {:?}",
                M::ros_type_name(),
                self.from_peer.last_refusal()
            ));
        }
        Ok(())
    }
    fn received(&self) -> usize {
        self.received
    }
    fn wait_for_peer(&self) {
        self.to_peer
            .wait_for_subscriber(Duration::from_secs(20))
            .unwrap();
        self.from_peer
            .wait_for_publisher(Duration::from_secs(20))
            .unwrap();
    }
    fn acknowledged(&self) -> Result<(), String> {
        self.to_peer
            .wait_acknowledged("sample", Duration::from_secs(5))
            .map_err(|e| e.to_string())
    }
}

fn case<M: RosMessage + PartialEq + Clone + std::fmt::Debug + 'static>(
    message: M,
) -> (String, Case) {
    let encoded = encode(&message).unwrap();
    let (echo_message, echo_encoded) = (message.clone(), encoded.clone());
    let open_echo = move |node: &Ros2Node| -> Box<dyn Echo> {
        let qos = TopicQos {
            depth: 64,
            ..TopicQos::commands()
        };
        let to_peer = node
            .writer::<M>(&format!("/steer_test/to_peer/{}", token::<M>()), qos)
            .unwrap();
        let from_peer = node
            .reader::<M>(&format!("/steer_test/from_peer/{}", token::<M>()), qos)
            .unwrap();
        Box::new(TypedEcho {
            message: echo_message.clone(),
            encoded: echo_encoded.clone(),
            to_peer,
            from_peer,
            received: 0,
        })
    };
    let check = move |bytes: &[u8]| {
        let decoded: M = decode(bytes).map_err(|e| e.to_string())?;
        if decoded != message {
            return Err(format!("decoded {decoded:?}, expected {message:?}"));
        }
        // equal values can differ in bits (-0.0 == 0.0): the re-encoding compares bits
        encode(&decoded).map_err(|e| e.to_string())
    };
    (
        M::ros_type_name(),
        Case {
            encoded,
            decodes_to_itself: Box::new(check),
            open_echo: Box::new(open_echo),
        },
    )
}

/// The values of `samples()` in the peer script.
fn samples() -> BTreeMap<String, Case> {
    let covariance: [f64; 36] = std::array::from_fn(|i| i as f64 * 1e-6);
    [
        case(PoseStamped {
            header: header("tracker"),
            pose: tip(),
        }),
        case(Vector3Stamped {
            header: header("emns"),
            vector: Vector3 {
                x: 1e-3,
                y: -2.5e-3,
                z: 5e-324,
            },
        }),
        case(PointStamped {
            header: header("world"),
            point: Point {
                x: 0.1,
                y: 0.2,
                z: f64::MAX,
            },
        }),
        case(PoseWithCovarianceStamped {
            header: header("world"),
            pose: PoseWithCovariance {
                pose: tip(),
                covariance,
            },
        }),
        case(Float64 { data: 0.0025 }),
        case(Float64MultiArray {
            layout: MultiArrayLayout {
                dim: vec![MultiArrayDimension {
                    label: "coils".into(),
                    size: 8,
                    stride: 8,
                }],
                data_offset: 0,
            },
            data: vec![0.5, -1.25, 3.0, 0.0, -0.0, 1e-9, 2.5, 7.75],
        }),
        case(Image {
            header: header("camera_a"),
            height: 2,
            width: 3,
            encoding: "mono8".into(),
            is_bigendian: 0,
            step: 3,
            data: vec![0, 1, 2, 253, 254, 255],
        }),
        case(CameraInfo {
            header: header("camera_a"),
            height: 480,
            width: 640,
            distortion_model: "plumb_bob".into(),
            d: vec![-0.25, 0.1, 1e-3, -2e-4, 0.0],
            k: [800.0, 0.0, 320.5, 0.0, 801.0, 240.5, 0.0, 0.0, 1.0],
            r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            p: [
                800.0, 0.0, 320.5, -40.0, 0.0, 801.0, 240.5, 0.0, 0.0, 0.0, 1.0, 0.0,
            ],
            binning_x: 1,
            binning_y: 2,
            roi: RegionOfInterest {
                x_offset: 4,
                y_offset: 8,
                height: 100,
                width: 200,
                do_rectify: true,
            },
        }),
        case(MagneticField {
            header: header("probe"),
            magnetic_field: Vector3 {
                x: 1e-3,
                y: 2e-3,
                z: -3e-3,
            },
            magnetic_field_covariance: [1e-12, 0.0, 0.0, 0.0, 1e-12, 0.0, 0.0, 0.0, 4e-12],
        }),
        case(Path {
            header: header("world"),
            poses: vec![
                PoseStamped {
                    header: header("world"),
                    pose: tip(),
                },
                PoseStamped {
                    header: Header {
                        stamp: Time {
                            sec: -5,
                            nanosec: 0,
                        },
                        frame_id: "wörld".into(),
                    },
                    pose: Pose {
                        position: Point {
                            x: 0.0,
                            y: 0.0,
                            z: 0.05,
                        },
                        orientation: Quaternion::default(),
                    },
                },
            ],
        }),
        case(TFMessage {
            transforms: vec![TransformStamped {
                header: header("world"),
                child_frame_id: "tip".into(),
                transform: Transform {
                    translation: Vector3 {
                        x: 0.012,
                        y: -0.0,
                        z: 1e-3,
                    },
                    rotation: tip().orientation,
                },
            }],
        }),
    ]
    .into_iter()
    .collect()
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn unhex(text: &str) -> Vec<u8> {
    (0..text.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&text[i..i + 2], 16).unwrap())
        .collect()
}

fn peer(mode: &str, input: &str) -> BTreeMap<String, String> {
    let mut child = Command::new(steer_test_support::peer_python())
        .args([PEER, mode])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("starting the Cyclone DDS peer");
    child
        .stdin
        .take()
        .expect("the peer's stdin")
        .write_all(input.as_bytes())
        .expect("writing to the peer");
    let out = child.wait_with_output().expect("the peer's output");
    assert!(
        out.status.success(),
        "the Cyclone DDS peer failed (is `cyclonedds` in the peers' venv, .ci/peers?): {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("the peer's JSON")
}

#[test]
fn every_message_type_encodes_as_cyclone_dds_does() {
    let ours = samples();
    let theirs = peer("encode", "");
    assert_eq!(
        theirs.keys().collect::<Vec<_>>(),
        ours.keys().collect::<Vec<_>>(),
        "the two sides' types"
    );
    for (name, case) in &ours {
        assert_eq!(
            hex(&case.encoded),
            theirs[name],
            "{name}: steer's bytes, then Cyclone's"
        );
    }
}

#[test]
fn each_side_decodes_the_others_samples_to_the_same_bits() {
    let ours = samples();
    for (name, bytes) in peer("encode", "") {
        let cyclone = unhex(&bytes);
        let again = (ours[&name].decodes_to_itself)(&cyclone)
            .unwrap_or_else(|e| panic!("{name}: Cyclone's sample: {e}"));
        assert_eq!(again, cyclone, "{name}: decoded and encoded again");
    }
    let sent: BTreeMap<&String, String> = ours.iter().map(|(n, c)| (n, hex(&c.encoded))).collect();
    let verdicts = peer("check", &serde_json::to_string(&sent).unwrap());
    assert_eq!(verdicts.len(), ours.len(), "{verdicts:?}");
    for (name, verdict) in verdicts {
        assert_eq!(verdict, "same", "{name}: Cyclone decoding steer's sample");
    }
}

/// Samples of each type sent, one per type per period.
const ECHO_ROUNDS: usize = 30;

#[test]
fn every_message_type_crosses_dds_both_ways_at_30_hz() {
    steer_test_support::in_private_network(
        "every_message_type_crosses_dds_both_ways_at_30_hz",
        || {
            let node = Ros2Node::new(&Ros2Settings::new(0, "/")).unwrap();
            let cases = samples();
            let mut echoes: Vec<(String, Box<dyn Echo>)> = cases
                .iter()
                .map(|(name, case)| (name.clone(), (case.open_echo)(&node)))
                .collect();
            let mut child = Command::new(steer_test_support::peer_python())
                .args([ECHO_PEER, &ECHO_ROUNDS.to_string()])
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .expect("starting the Cyclone DDS echo peer");
            let (lines_tx, lines) = mpsc::channel();
            let stdout = child.stdout.take().expect("the peer's stdout");
            std::thread::spawn(move || {
                for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                    if lines_tx.send(line).is_err() {
                        break;
                    }
                }
            });
            let ready = lines.recv_timeout(Duration::from_secs(40));
            if ready.as_deref() != Ok("ready") {
                let _ = child.kill();
                let out = child.wait_with_output().expect("the peer's output");
                panic!(
                    "the echo peer did not get ready ({ready:?}): {}",
                    String::from_utf8_lossy(&out.stderr)
                );
            }
            for (_, echo) in &echoes {
                echo.wait_for_peer();
            }
            let period = Duration::from_secs_f64(1.0 / 30.0);
            let start = Instant::now();
            for round in 0..ECHO_ROUNDS {
                for (_, echo) in &mut echoes {
                    echo.send();
                }
                for (_, echo) in &mut echoes {
                    echo.receive().unwrap();
                }
                let next = start + period * (round as u32 + 1);
                std::thread::sleep(next.saturating_duration_since(Instant::now()));
            }
            for (name, echo) in &echoes {
                echo.acknowledged()
                    .unwrap_or_else(|e| panic!("{name}: {e}"));
            }
            let deadline = Instant::now() + Duration::from_secs(10);
            while Instant::now() < deadline
                && echoes.iter().any(|(_, e)| e.received() < ECHO_ROUNDS)
            {
                for (_, echo) in &mut echoes {
                    echo.receive().unwrap();
                }
                std::thread::sleep(Duration::from_millis(5));
            }
            let summary = lines.recv_timeout(Duration::from_secs(70));
            let out = child.wait_with_output().expect("the peer's output");
            assert!(
                out.status.success(),
                "the echo peer failed: {}",
                String::from_utf8_lossy(&out.stderr)
            );
            let peer_counts: BTreeMap<String, usize> =
                serde_json::from_str(&summary.expect("the peer's summary")).unwrap();
            for (name, echo) in &echoes {
                assert_eq!(
                    peer_counts.get(name),
                    Some(&ECHO_ROUNDS),
                    "{name}: samples Cyclone DDS read"
                );
                assert_eq!(
                    echo.received(),
                    ECHO_ROUNDS,
                    "{name}: echoes steer read back"
                );
            }
        },
    );
}
