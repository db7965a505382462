//! `needle track --rig` against the rig simulator over ROS 2 (DDS on loopback, inside a private
//! network namespace), with exactly the devices that would drive a ROS 2 rig (`Ros2Tracker`,
//! `Ros2Actuator`), against the same loop in process, in lock step over ROS 2 (both ends on
//! one simulated clock), while Eclipse Cyclone DDS subscribes to the tracker's stream as a
//! viewer would.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};

use steer::apps::needle::{TrackSettings, TrackTrajectory, run_track};
use steer::apps::rig::{RigFaults, RigFile, RigStart, run_track_rig, spawn_rig};

pub(crate) const ROS2_RIG: &str = r#"
[ros2]
domain_id = 0
discovery_timeout_ms = 20000
[tracker]
rate_hz = 30.0
[field]
max_field_t = 0.043
max_speed_m_per_s = 0.0056
[simulation]
lock_step = true
"#;

/// A Cyclone DDS viewer of one topic (`kind` its ROS type: PoseStamped,
/// PoseWithCovarianceStamped, PointStamped), as `ros2 topic echo` would be: its process and
/// its lines, `ready` once it has matched a writer, then its JSON count once no sample has come
/// for `quiet_s`.
#[expect(
    clippy::expect_used,
    reason = "a test helper: a viewer that cannot start stops the test loudly"
)]
fn cyclone_viewer(
    dds_topic: &str,
    kind: &str,
    quiet_s: u32,
) -> (
    std::process::Child,
    std::io::Lines<BufReader<std::process::ChildStdout>>,
) {
    let listener = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../adapters/ros2/tests/peers/cyclonedds_listen.py"
    );
    let mut child = Command::new(steer_test_support::peer_python())
        .args([listener, dds_topic, &quiet_s.to_string(), kind])
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("starting a Cyclone DDS viewer");
    let lines = BufReader::new(child.stdout.take().expect("its stdout")).lines();
    (child, lines)
}

#[test]
fn tracking_over_ros2_matches_the_in_process_loop() {
    steer_test_support::in_private_network(
        "rig_ros2::tracking_over_ros2_matches_the_in_process_loop",
        || {
            let cfg = TrackSettings {
                saturate: true,
                ..TrackSettings::new(TrackTrajectory::StraightOffset)
            };
            let in_process = run_track(&cfg).unwrap();
            let rig = RigFile::parse(ROS2_RIG, "rig.toml").unwrap();
            let path = cfg.trajectory.path().unwrap();
            let x0 = cfg.trajectory.start_state(path.as_ref());
            let (_, stop, sim) = spawn_rig(
                &rig,
                RigStart::Needle(cfg.trajectory),
                120.0,
                RigFaults::default(),
            )
            .unwrap();
            // a viewer of the tracker's stream, as `ros2 topic echo /tracker/tip` would be
            let (mut viewer, mut lines) = cyclone_viewer("rt/tracker/tip", "PoseStamped", 3);
            assert_eq!(lines.next().and_then(Result::ok).as_deref(), Some("ready"));
            let over = run_track_rig(&cfg, path.as_ref(), x0, &rig, None).unwrap();
            let seen = lines
                .next()
                .and_then(Result::ok)
                .expect("the viewer's count");
            stop.store(true, std::sync::atomic::Ordering::Relaxed);
            let served = sim.join().unwrap().unwrap();
            let status = viewer.wait().unwrap();
            assert!(status.success());
            let seen: serde_json::Value = serde_json::from_str(&seen).unwrap();

            assert!(served.stopped, "the stop reached the rig");
            assert_eq!(over.control_steps, in_process.control_steps);
            assert_eq!(over.late_steps, 0);
            // each step's command, then the stop's
            assert_eq!(served.commands, over.control_steps + 1);
            assert_eq!(served.refused, 0);
            assert!(over.stop_acknowledged && over.completed);
            assert_eq!(over.link.matched_replies, over.control_steps + 1);
            assert_eq!(over.rejected_readings, 0);
            // the runner took every frame up to its end (the last release's few after it are
            // published but not taken)
            assert!(
                over.camera_readings <= served.frames && served.frames - over.camera_readings < 10
            );
            // the viewer saw the whole stream
            assert_eq!(seen["samples"], served.frames);
            let (a, b) = (in_process.avg_error_mm, over.avg_error_mm.unwrap());
            eprintln!(
                "average error in process {a:.6} mm, over ROS 2 {b:.6} mm; final {:.6} / {:.6} mm; \
                 {} tracker frames, {} seen by Cyclone DDS",
                in_process.final_error_mm,
                over.final_error_mm.unwrap(),
                served.frames,
                seen["samples"]
            );
            // the same loop over OpenIGTLink in lock step, against the same simulator
            let mut igtl = RigFile::parse(super::rig::RIG, "rig.toml").unwrap();
            let (addr, stop, sim) = spawn_rig(
                &igtl,
                RigStart::Needle(cfg.trajectory),
                120.0,
                RigFaults::default(),
            )
            .unwrap();
            igtl.link.address = addr.link.to_string();
            let over_igtl = run_track_rig(&cfg, path.as_ref(), x0, &igtl, None).unwrap();
            stop.store(true, std::sync::atomic::Ordering::Relaxed);
            sim.join().unwrap().unwrap();
            let c = over_igtl.avg_error_mm.unwrap();
            eprintln!(
                "average error over OpenIGTLink {c:.6} mm (final {:.6} mm)",
                over_igtl.final_error_mm.unwrap()
            );
            assert!((a - b).abs() < 0.1, "in process {a} mm, over ROS 2 {b} mm");
            // the two links carry the same loop: OpenIGTLink's positions are f32 mm on the
            // wire (a few µm at most), ROS 2's f64 m
            assert!(
                (b - c).abs() < 1e-3,
                "over ROS 2 {b} mm, over OpenIGTLink {c} mm"
            );
            assert!(
                (in_process.final_error_mm - over.final_error_mm.unwrap()).abs() < 0.1,
                "final: in process {} mm, over ROS 2 {:?} mm",
                in_process.final_error_mm,
                over.final_error_mm
            );
        },
    );
}

#[test]
fn the_catheter_over_ros2_matches_the_in_process_loop() {
    steer_test_support::in_private_network(
        "rig_ros2::the_catheter_over_ros2_matches_the_in_process_loop",
        || {
            let file = concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../../data/rigs/ros2_catheter.toml"
            );
            let mut rig = RigFile::load(file.as_ref()).unwrap();
            rig.emns = None; // the uniform field, as the OpenIGTLink comparison
            rig.simulation.lock_step = true;
            let config = steer::apps::rig::catheter_rig_config(&rig);
            let in_process = steer::apps::catheter::run_catheter_track(&config).unwrap();
            let (_, stop, sim) = spawn_rig(
                &rig,
                RigStart::Catheter,
                config.duration_s() + 30.0,
                RigFaults::default(),
            )
            .unwrap();
            // RViz's view of the run: the target and the tip, as Cyclone DDS sees them. The
            // viewers are up before the run: a writer of each topic here lets them say so
            let here = steer::ros2::Ros2Node::new(&steer::ros2::Ros2Settings::new(0, "/")).unwrap();
            let qos = steer::ros2::TopicQos::display();
            let _target_writer = here
                .writer::<steer::ros2::messages::geometry_msgs::PointStamped>("/steer/target", qos)
                .unwrap();
            let _tip_writer = here
                .writer::<steer::ros2::messages::geometry_msgs::PoseWithCovarianceStamped>(
                    "/steer/tip_estimate",
                    qos,
                )
                .unwrap();
            let mut targets = cyclone_viewer("rt/steer/target", "PointStamped", 10);
            let mut tips = cyclone_viewer("rt/steer/tip_estimate", "PoseWithCovarianceStamped", 10);
            for v in [&mut targets, &mut tips] {
                assert_eq!(v.1.next().and_then(Result::ok).as_deref(), Some("ready"));
            }
            let over = steer::apps::rig::run_catheter_track_rig(&config, &rig).unwrap();
            stop.store(true, std::sync::atomic::Ordering::Relaxed);
            let served = sim.join().unwrap().unwrap();
            let seen = |v: &mut (
                std::process::Child,
                std::io::Lines<BufReader<std::process::ChildStdout>>,
            )| {
                let counts = v.1.next().and_then(Result::ok).expect("the viewer's count");
                assert!(v.0.wait().unwrap().success());
                serde_json::from_str::<serde_json::Value>(&counts).unwrap()
            };
            let (targets, tips) = (seen(&mut targets), seen(&mut tips));
            assert_eq!(over.display_failures, 0);
            // a target and a tip at each step from the viewers' discovery of the run's node on
            // (steer's display does not wait for RViz: on a busy machine the first steps may
            // go unseen), and the last ones shown
            for (what, seen) in [("targets", &targets), ("tips", &tips)] {
                let n = seen["samples"].as_u64().unwrap() as usize;
                assert!(
                    n >= 1 && n <= over.control_steps,
                    "{n} {what} in {} steps",
                    over.control_steps
                );
            }
            let last_target = steer::apps::catheter::cube_vertices(&config).pop().unwrap();
            for (k, v) in last_target.iter().enumerate() {
                assert!(
                    (targets["last"][k].as_f64().unwrap() - v).abs() < 1e-12,
                    "{targets}"
                );
                // the loop ended on its target: the last tip shown is within a millimetre
                assert!(
                    (tips["last"][k].as_f64().unwrap() - v).abs() < 1e-3,
                    "{tips}"
                );
            }
            assert_eq!(over.tip_source, "tracker");
            assert!(served.stopped, "the stop reached the rig");
            assert_eq!(
                served.refused, 0,
                "the stop held the length inside its limits"
            );
            assert_eq!(served.commands, over.control_steps + 1, "{served:?}");
            assert!(over.true_tip && over.stop_acknowledged);
            let (a, b) = (in_process.mean_error_mm, over.track.mean_error_mm);
            eprintln!(
                "catheter mean error in process {a:.6} mm, over ROS 2 {b:.6} mm; final {:.6} / {:.6} mm",
                in_process.final_error_mm, over.track.final_error_mm
            );
            assert!(
                (a - b).abs() < 0.001,
                "in process {a} mm, over ROS 2 {b} mm"
            );
            assert_eq!(over.track.samples.len(), in_process.samples.len());
        },
    );
}

#[test]
fn a_silent_tracker_stops_the_ros2_rig_safely() {
    steer_test_support::in_private_network(
        "rig_ros2::a_silent_tracker_stops_the_ros2_rig_safely",
        || {
            let faults = RigFaults {
                tracker: steer::adapters::SensorFaults {
                    disconnect_at: Some(10.0),
                    ..Default::default()
                },
                ..RigFaults::default()
            };
            let (outcome, served, ()) =
                super::rig::straight_line_over(ROS2_RIG, true, faults, |_| ());
            let err = outcome.unwrap_err();
            // the tracker's silence ends the run after the 1 s timeout; the stop still goes out
            assert!(err.contains("no accepted reading"), "{err}");
            assert!(served.stopped, "the stop reached the rig");
        },
    );
}

#[test]
fn the_catheter_seen_by_two_ros2_cameras_matches_the_same_cameras_over_openigtlink() {
    steer_test_support::in_private_network(
        "rig_ros2::the_catheter_seen_by_two_ros2_cameras_matches_the_same_cameras_over_openigtlink",
        || {
            // both links in lock step: the same frames rendered, detected and triangulated
            let mut rig = super::rig::repo_rig("ros2_catheter_cameras.toml");
            rig.simulation.lock_step = true;
            // a 3 mm cube: 11 s of frames rendered and detected
            let config = steer::apps::catheter::CatheterTrackSettings {
                cube_side: 0.003,
                ..steer::apps::rig::catheter_rig_config(&rig)
            };
            let in_process = steer::apps::catheter::run_catheter_track(&config).unwrap();
            let (over, served) = super::rig::catheter_over(rig, &config);
            assert_eq!(over.tip_source, "cameras");
            assert!(
                served.stopped && over.stop_acknowledged,
                "the stop reached the rig"
            );
            assert_eq!(served.commands, over.control_steps + 1, "{served:?}");
            assert_eq!(over.late_steps, 0);

            let mut igtl = super::rig::repo_rig("catheter_cameras.toml");
            igtl.simulation.lock_step = true;
            let (over_igtl, served_igtl) = super::rig::catheter_over(igtl, &config);
            assert_eq!(over_igtl.tip_source, "cameras");
            let (a, b, c) = (
                in_process.mean_error_mm,
                over.track.mean_error_mm,
                over_igtl.track.mean_error_mm,
            );
            eprintln!(
                "catheter by cameras: in process (tracker noise 0.05 mm) {a:.6} mm, over ROS 2 {b:.6} mm, \
                 over OpenIGTLink {c:.6} mm; {} / {} readings, {} / {} missed, {} / {} pairs",
                over.tip_readings,
                over_igtl.tip_readings,
                over.missed_frames,
                over_igtl.missed_frames,
                served.camera_frames,
                served_igtl.camera_frames
            );
            // the same pairs reach the runner by either link
            assert_eq!(over.tip_readings, over_igtl.tip_readings);
            assert_eq!(over.missed_frames, over_igtl.missed_frames);
            assert!(
                (b - c).abs() < 1e-6,
                "over ROS 2 {b} mm, over OpenIGTLink {c} mm"
            );
            assert!(
                (a - b).abs() < 0.15,
                "in process {a} mm, by the cameras {b} mm"
            );
        },
    );
}

#[test]
fn needle_track_drives_rig_sim_over_ros2_from_the_command_line() {
    steer_test_support::in_private_network(
        "rig_ros2::needle_track_drives_rig_sim_over_ros2_from_the_command_line",
        || {
            // the shipped rig file, both programs on one simulated clock (the figure does not
            // depend on the machine's load)
            let dir = std::env::temp_dir().join(format!("steer-ros2-cli-{}", std::process::id()));
            std::fs::create_dir_all(&dir).unwrap();
            let text = std::fs::read_to_string(
                std::path::Path::new(crate::WORKSPACE).join("data/rigs/ros2_needle.toml"),
            )
            .unwrap()
            .replace("[simulation]", "[simulation]\nlock_step = true");
            let file = dir.join("ros2_needle.toml");
            std::fs::write(&file, text).unwrap();
            let (sim_json, track_json) = (dir.join("sim.json"), dir.join("track.json"));
            let (mut viewer, mut lines) = cyclone_viewer("rt/tracker/tip", "PoseStamped", 3);
            let mut sim = Command::new(env!("CARGO_BIN_EXE_rig-sim"))
                .args([
                    "--rig",
                    file.to_str().unwrap(),
                    "--trajectory",
                    "straight-offset",
                    "--json",
                ])
                .arg(&sim_json)
                .stderr(Stdio::null())
                .spawn()
                .unwrap();
            assert_eq!(lines.next().and_then(Result::ok).as_deref(), Some("ready"));
            let track = Command::new(env!("CARGO_BIN_EXE_needle"))
                .args([
                    "track",
                    "--trajectory",
                    "straight-offset",
                    "--saturate",
                    "--rig",
                    file.to_str().unwrap(),
                    "--json",
                ])
                .arg(&track_json)
                .output()
                .unwrap();
            let served = sim.wait().unwrap();
            assert!(
                track.status.success() && served.success(),
                "{}",
                String::from_utf8_lossy(&track.stderr)
            );
            let seen = lines
                .next()
                .and_then(Result::ok)
                .expect("the viewer's count");
            assert!(viewer.wait().unwrap().success());
            let read = |p: &std::path::Path| -> serde_json::Value {
                serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
            };
            let (report, sim_report) = (read(&track_json), read(&sim_json));
            let seen: serde_json::Value = serde_json::from_str(&seen).unwrap();
            let in_process = run_track(&TrackSettings {
                saturate: true,
                ..TrackSettings::new(TrackTrajectory::StraightOffset)
            })
            .unwrap();
            let mean = report["avg_error_mm"].as_f64().unwrap();
            eprintln!(
                "needle track over ROS 2 from the command line: {mean:.6} mm (in process {:.6} mm), \
                 {} tracker frames, {} seen by Cyclone DDS",
                in_process.avg_error_mm, sim_report["frames"], seen["samples"]
            );
            assert!((mean - in_process.avg_error_mm).abs() < 0.1, "{mean}");
            assert_eq!(report["stop_acknowledged"], true);
            assert_eq!(report["completed"], true);
            assert_eq!(report["late_steps"], 0);
            assert_eq!(report["refused_samples"], 0);
            assert_eq!(sim_report["stopped"], true);
            assert_eq!(sim_report["refused"], 0);
            // the viewer saw the whole stream the rig published
            assert_eq!(seen["samples"], sim_report["frames"]);
            let _ = std::fs::remove_dir_all(&dir);
        },
    );
}
