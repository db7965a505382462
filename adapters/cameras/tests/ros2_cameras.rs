//! Two cameras on ROS 2 played by Eclipse Cyclone DDS (`tests/peers/cyclonedds_cameras.py`,
//! its message types declared independently of steer): rendered frames go out as
//! `sensor_msgs/msg/Image` (mono8) with `sensor_msgs/msg/CameraInfo`, and steer's
//! [`Ros2Stereo`] pairs, detects and triangulates them, inside a private network namespace.
//! The references: the renderer's true tip (within 0.1 mm), and the same frames detected and
//! triangulated in process (bit for bit: the link must not change a pixel or a coefficient).
#![expect(
    clippy::unwrap_used,
    clippy::float_cmp,
    reason = "test helpers outside #[test] functions unwrap freely; the stamps must cross exactly"
)]

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::atomic::Ordering;
use std::time::Duration;

use nalgebra::{Matrix3, Rotation3, Vector3};
use steer_cameras::{
    DetectSettings, PinholeCamera, RenderSettings, Ros2Camera, Ros2Stereo, Ros2StereoSettings,
    detect_tip, render_needle, triangulate,
};
use steer_framework::{IoError, Sensor};
use steer_ros2::{Reliability, Ros2Node, Ros2Settings, TopicQos};

const PEER: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/peers/cyclonedds_cameras.py"
);
const PAIRS: usize = 40;
const RATE_HZ: f64 = 30.0;

fn cameras() -> (PinholeCamera, PinholeCamera) {
    // 320 × 240 px, 25 cm above the workspace, the right one turned 0.5 rad about y
    let mut left = PinholeCamera::ideal(
        1200.0,
        320,
        240,
        Matrix3::identity(),
        Vector3::new(0.0, 0.0, 0.25),
    );
    left.distortion = [-0.05, 0.01, 0.0005, -0.0003, 0.0];
    let r = Rotation3::from_axis_angle(&Vector3::y_axis(), 0.5).into_inner();
    let right = PinholeCamera::ideal(1200.0, 320, 240, r, Vector3::new(0.0, 0.0, 0.25));
    (left, right)
}

/// The tip at pair `i`: along x, 3 mm either side of the centre, 1 mm off in y.
fn tip(i: usize) -> Vector3<f64> {
    Vector3::new(-0.003 + 0.006 * i as f64 / (PAIRS - 1) as f64, 0.001, 0.0)
}

fn stamp(i: usize) -> (i32, u32) {
    // 1000 s on the cameras' clock, then the frame period (a whole number of nanoseconds)
    let ns = (i as u64) * 33_333_333;
    (
        1000 + (ns / 1_000_000_000) as i32,
        (ns % 1_000_000_000) as u32,
    )
}

fn qos() -> TopicQos {
    // reliable, so that the verdict does not hang on a lost UDP fragment of a busy machine
    TopicQos {
        reliability: Reliability::Reliable,
        depth: 64,
        deadline: None,
    }
}

/// The frames of every pair, written for the peer; the in-process tip of each pair.
fn write_frames(dir: &std::path::Path) -> Vec<Vector3<f64>> {
    let (left, right) = cameras();
    let mut pixels = Vec::new();
    let mut expected = Vec::new();
    for i in 0..PAIRS {
        let needle = [tip(i) - Vector3::new(0.02, 0.0, 0.005), tip(i)];
        let look = RenderSettings {
            seed: i as u64,
            ..RenderSettings::default()
        };
        let (l, _) = render_needle(&left, &needle, &look);
        let (r, _) = render_needle(
            &right,
            &needle,
            &RenderSettings {
                seed: 1000 + i as u64,
                ..look
            },
        );
        let a = detect_tip(&l, &DetectSettings::default()).unwrap().tip;
        let b = detect_tip(&r, &DetectSettings::default()).unwrap().tip;
        expected.push(triangulate(&left, &a, &right, &b, 0.1).unwrap().position);
        pixels.extend_from_slice(&l.data);
        pixels.extend_from_slice(&r.data);
    }
    let cam = |c: &PinholeCamera, side: &str| {
        serde_json::json!({
            "image_topic": format!("rt/camera/{side}/image_raw"),
            "info_topic": format!("rt/camera/{side}/camera_info"),
            "frame_id": format!("{side}_optical"),
            "k": [c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0],
            "d": c.distortion,
        })
    };
    let spec = serde_json::json!({
        "rate_hz": RATE_HZ,
        "width": left.width,
        "height": left.height,
        "stamps": (0..PAIRS).map(stamp).collect::<Vec<_>>(),
        "cameras": [cam(&left, "left"), cam(&right, "right")],
    });
    std::fs::write(dir.join("frames.json"), spec.to_string()).unwrap();
    std::fs::write(dir.join("frames.bin"), pixels).unwrap();
    expected
}

#[test]
fn two_cyclone_cameras_give_the_tip_of_their_frames() {
    steer_test_support::in_private_network(
        "two_cyclone_cameras_give_the_tip_of_their_frames",
        || {
            let dir =
                std::env::temp_dir().join(format!("steer-ros2-cameras-{}", std::process::id()));
            std::fs::create_dir_all(&dir).unwrap();
            let expected = write_frames(&dir);
            let mut peer = Command::new(steer_test_support::peer_python())
                .arg(PEER)
                .arg(dir.join("frames.json"))
                .stdout(Stdio::piped())
                .stderr(Stdio::inherit())
                .spawn()
                .expect("starting the Cyclone DDS cameras");
            let mut lines = BufReader::new(peer.stdout.take().unwrap()).lines();
            let node = Ros2Node::new(&Ros2Settings {
                discovery_timeout: Duration::from_secs(30),
                ..Ros2Settings::new(0, "/")
            })
            .unwrap();
            let (left, right) = cameras();
            let mount =
                |prefix: &str, c: &PinholeCamera, expected: Option<PinholeCamera>| Ros2Camera {
                    expected,
                    ..Ros2Camera::new(prefix, c.rotation, c.translation)
                };
            let settings = Ros2StereoSettings {
                qos: qos(),
                time_origin_s: 1000.0,
                timeout: Duration::from_secs(10),
                ..Ros2StereoSettings::default()
            };
            let mut stereo = Ros2Stereo::open(
                &node,
                [
                    mount("/camera/left", &left, Some(left.clone())),
                    mount("/camera/right", &right, Some(right.clone())),
                ],
                settings.clone(),
            )
            .unwrap();
            assert_eq!(lines.next().and_then(Result::ok).as_deref(), Some("ready"));
            // the calibration crossed bit for bit
            assert_eq!(stereo.cameras(), (&left, &right));
            let counts = stereo.counts_handle();
            let mut readings = Vec::new();
            let (sec, ns) = stamp(PAIRS - 1);
            let last_t = f64::from(sec) + f64::from(ns) * 1e-9 - 1000.0;
            loop {
                match stereo.read() {
                    Ok(r) => {
                        let last = r.t == last_t;
                        readings.push(r);
                        if last {
                            break;
                        }
                    }
                    Err(IoError::Timeout { .. }) => break,
                    Err(e) => panic!("{e}"),
                }
            }
            let done = lines.next().and_then(Result::ok).expect("the peer's count");
            // a rig file whose left calibration is 1 % off the camera's is refused at start
            let off = PinholeCamera {
                fx: left.fx * 1.01,
                ..left.clone()
            };
            let refused = Ros2Stereo::open(
                &node,
                [
                    mount("/camera/left", &left, Some(off)),
                    mount("/camera/right", &right, None),
                ],
                settings,
            )
            .unwrap_err()
            .to_string();
            assert!(
                refused.contains("/camera/left/camera_info") && refused.contains("rig file"),
                "{refused}"
            );
            // the cameras stay until stopped: RustDDS forgets the untaken samples of a writer
            // that has left
            let _ = peer.kill();
            let _ = peer.wait();
            let done: serde_json::Value = serde_json::from_str(&done).unwrap();
            assert_eq!(done["pairs"], PAIRS);
            // the peer publishes once all four readers have matched: every pair, in order
            assert_eq!(readings.len(), PAIRS);
            let mut worst = 0.0_f64;
            for (i, r) in readings.iter().enumerate() {
                let (sec, ns) = stamp(i);
                let t = f64::from(sec) + f64::from(ns) * 1e-9 - 1000.0;
                assert_eq!(r.t, t, "reading {i}");
                assert_eq!(
                    r.value, expected[i],
                    "pair {i}: not the in-process triangulation"
                );
                worst = worst.max((r.value - tip(i)).norm());
            }
            eprintln!(
                "{} pairs from Cyclone DDS triangulated, largest error against the true tip {:.1} µm",
                readings.len(),
                worst * 1e6
            );
            assert!(worst < 1e-4, "{worst} m");
            assert_eq!(counts.taken.load(Ordering::Relaxed), readings.len());
            assert_eq!(counts.ignored.load(Ordering::Relaxed), 0);
            assert_eq!(counts.refused.load(Ordering::Relaxed), 0);
            assert_eq!(stereo.unpaired(), 0);
            let _ = std::fs::remove_dir_all(&dir);
        },
    );
}
