//! `needle track --rig` against the rig simulator over loopback OpenIGTLink, with exactly the
//! devices that would drive hardware (`IgtlSensor`, `IgtlActuator`), against the same loop in
//! process. The comparisons run in lock step (both ends on one simulated clock, advanced over
//! the sockets: docs/rig-protocol.md), so their figures are the same on any machine and load;
//! one short run at real time keeps the wall-clock path honest, with tolerances that hold on a
//! busy machine.

use steer::apps::needle::{TrackSettings, TrackTrajectory, run_track};
use steer::apps::rig::{RigFaults, RigFile, RigStart, run_track_rig, spawn_rig};

pub(crate) const RIG: &str = r#"
[link]
address = "127.0.0.1:0"
[tracker]
device = "Tip"
rate_hz = 30.0
[field]
device = "Field"
max_field_t = 0.043
max_speed_m_per_s = 0.0056
[simulation]
lock_step = true
"#;

#[test]
fn tracking_over_the_rig_matches_the_in_process_loop() {
    let cfg = TrackSettings {
        saturate: true,
        ..TrackSettings::new(TrackTrajectory::StraightOffset)
    };
    let in_process = run_track(&cfg).unwrap();
    let mut rig = RigFile::parse(RIG, "rig.toml").unwrap();
    let path = cfg.trajectory.path().unwrap();
    let x0 = cfg.trajectory.start_state(path.as_ref());
    let start = RigStart::Needle(cfg.trajectory);
    let (addr, stop, sim) = spawn_rig(&rig, start, 120.0, RigFaults::default()).unwrap();
    rig.link.address = addr.link.to_string();
    // 3D Slicer's part: a server that counts what it is shown
    let slicer = steer::adapters::igtl::IgtlServer::bind("127.0.0.1:0").unwrap();
    let slicer_addr = slicer.local_addr().unwrap();
    let shown = std::thread::spawn(move || {
        let mut view = slicer.accept().unwrap();
        let mut counts = std::collections::BTreeMap::<String, usize>::new();
        while let Ok(m) = view.receive() {
            *counts.entry(m.header.device).or_default() += 1;
        }
        counts
    });
    let over_link = run_track_rig(&cfg, path.as_ref(), x0, &rig, Some(slicer_addr)).unwrap();
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let served = sim.join().unwrap().unwrap();
    assert!(served.stopped, "safe_stop reached the rig");
    // in lock step every slot runs, none late
    assert_eq!(over_link.control_steps, in_process.control_steps);
    assert_eq!(over_link.late_steps, 0);
    assert_eq!(served.commands, over_link.control_steps + 1); // and safe_stop's zeros
    assert_eq!(served.refused, 0);
    assert!(over_link.stop_acknowledged && over_link.completed);
    // each command, each advance of the clock (one after every step, the last to take its own
    // frames), the zeros, STOP
    assert_eq!(
        over_link.link.matched_replies,
        2 * over_link.control_steps + 2
    );
    assert_eq!(
        over_link.link.stale_replies + over_link.link.unmatched_replies,
        0
    );
    let (a, b) = (in_process.avg_error_mm, over_link.avg_error_mm.unwrap());
    eprintln!(
        "average error in process {a:.4} mm, over the rig {b:.4} mm; final {:.4} / {:.4} mm; \
         {} camera readings, {} late steps",
        in_process.final_error_mm,
        over_link.final_error_mm.unwrap(),
        over_link.camera_readings,
        over_link.late_steps
    );
    // the same loop; the simulator's run differs from the in-process one by 0.003 mm on
    // average, whatever the link: over ROS 2, whose positions are f64 m, the average is the
    // same to 1e-6 mm (rig_ros2.rs), so it is not the f32 mm of OpenIGTLink's frames
    assert!(
        (a - b).abs() < 0.01,
        "in process {a} mm, over the rig {b} mm"
    );
    assert!(
        over_link.final_error_mm.unwrap() < 0.05,
        "{:?}",
        over_link.final_error_mm
    );
    // Slicer saw the path once, then the tip and the target at every step
    let shown = shown.join().unwrap();
    assert_eq!(shown["SteerPath"], 1);
    assert_eq!(shown["SteerTip"], over_link.control_steps);
    assert_eq!(shown["SteerTarget"], over_link.control_steps);
    assert_eq!(over_link.slicer_failures, 0);
}

#[test]
fn a_bad_rig_file_is_refused_with_its_name() {
    for (text, needle) in [
        ("[tracker]\ndevice = \"Tip\"\n", "missing field"),
        (&RIG.replace("rate_hz = 30.0", "rate_hz = -1.0"), "rate_hz"),
        (&RIG.replace("127.0.0.1:0", "localhost"), "IP:port"),
        (
            &RIG.replace("[simulation]", "[simulation]\nwarp = 9"),
            "unknown field",
        ),
        (&RIG.replace("\"Field\"", "\"TrueTip\""), "TrueTip"),
        (&RIG.replace("\"Field\"", "\"Tip\""), "also tracker's"),
        (
            &RIG.replace("max_speed_m_per_s = 0.0056", ""),
            "needs field.max_speed_m_per_s",
        ),
        (
            &RIG.replace("[simulation]", "[simulation]\nplant = \"catheter\""),
            "not field.max_speed_m_per_s",
        ),
        (
            &RIG.replace("[simulation]", "[simulation]\nplant = \"cart\""),
            "unknown variant",
        ),
        (
            &RIG.replace(
                "[simulation]",
                "[emns]\ncalibration = \"x.yaml\"\nmax_current_a = -1.0\n[simulation]",
            ),
            "max_current_a",
        ),
        // rates, speed-ups, limits and timeouts past what any rig has (each was accepted)
        (
            &RIG.replace("rate_hz = 30.0", "rate_hz = 1e5"),
            "at most 1000",
        ),
        (
            &RIG.replace("rate_hz = 30.0", "rate_hz = 1e300"),
            "at most 1000",
        ),
        (
            &RIG.replace("lock_step = true", "speed_up = 1e6"),
            "simulation.speed_up",
        ),
        (
            &RIG.replace("max_field_t = 0.043", "max_field_t = 1e300"),
            "at most 1 T",
        ),
        (
            &RIG.replace("max_speed_m_per_s = 0.0056", "max_speed_m_per_s = 1e300"),
            "max_speed_m_per_s",
        ),
        (
            &RIG.replace(
                "max_field_t = 0.043",
                "max_field_t = 0.043\nreply_timeout_ms = 0",
            ),
            "reply_timeout_ms",
        ),
        (&RIG.replace("\"Field\"", "\"Clock\""), "Clock"),
        (&RIG.replace("\"Field\"", "\"Fi\\u0000eld\""), "NUL"),
        (
            &RIG.replace(
                "max_speed_m_per_s = 0.0056",
                "length_limits_m = [0.02, 0.05, 0.1]",
            )
            .replace("[simulation]", "[simulation]\nplant = \"catheter\""),
            "expected 2 numbers, got 3",
        ),
        (
            &RIG.replace(
                "max_speed_m_per_s = 0.0056",
                "length_limits_m = [0.02, 1e300]",
            )
            .replace("[simulation]", "[simulation]\nplant = \"catheter\""),
            "length_limits_m",
        ),
    ] {
        let err = RigFile::parse(text, "lab.toml").unwrap_err().to_string();
        assert!(err.contains("lab.toml") && err.contains(needle), "{err}");
        // one line, naming the file (before, toml's errors took five)
        assert!(!err.contains('\n'), "{err}");
    }
}

/// The straight line (saturated when `saturate`) against the rig of `text` with `faults`, while
/// `beside` runs on a thread with the rig's link address (its clients connect first): the
/// client's outcome, what the rig saw and what `beside` returned.
pub(crate) fn straight_line_over<T: Send + 'static>(
    text: &str,
    saturate: bool,
    faults: RigFaults,
    beside: impl FnOnce(std::net::SocketAddr) -> T + Send + 'static,
) -> (
    Result<steer::apps::rig::RigTrackReport, String>,
    steer::apps::rig::RigSimReport,
    T,
) {
    let cfg = TrackSettings {
        saturate,
        ..TrackSettings::new(TrackTrajectory::StraightOffset)
    };
    let mut rig = RigFile::parse(text, "rig.toml").unwrap();
    let path = cfg.trajectory.path().unwrap();
    let x0 = cfg.trajectory.start_state(path.as_ref());
    let (addr, stop, sim) =
        spawn_rig(&rig, RigStart::Needle(cfg.trajectory), 120.0, faults).unwrap();
    rig.link.address = addr.link.to_string();
    let beside = std::thread::spawn(move || beside(addr.link));
    std::thread::sleep(std::time::Duration::from_millis(200));
    let outcome = run_track_rig(&cfg, path.as_ref(), x0, &rig, None).map_err(|e| e.to_string());
    let beside = beside.join().unwrap();
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    (outcome, sim.join().unwrap().unwrap(), beside)
}

/// Runs the straight line against a faulty rig; the client's error and what the rig saw.
fn against_faulty_rig(faults: RigFaults) -> (String, steer::apps::rig::RigSimReport) {
    let (outcome, served, ()) = straight_line_over(RIG, true, faults, |_| ());
    (outcome.unwrap_err(), served)
}

#[test]
fn a_stalled_camera_and_a_device_fault_stop_the_rig_safely() {
    let (err, served) = against_faulty_rig(RigFaults {
        tracker: steer::adapters::SensorFaults {
            disconnect_at: Some(10.0),
            ..Default::default()
        },
        ..RigFaults::default()
    });
    // the camera's silence ends the run after the 20 s (1 s × speed-up) timeout
    assert!(err.contains("no accepted reading"), "{err}");
    assert!(served.stopped);
    let (err, served) = against_faulty_rig(RigFaults {
        refuse_after: Some(5),
        ..RigFaults::default()
    });
    assert!(err.contains("injected device fault"), "{err}");
    // the 6th command and safe_stop's zeros are refused; STOP still goes out
    assert_eq!((served.commands, served.refused), (5, 2));
    assert!(served.stopped);
}

/// The in-process error `a` and the error over the rig `b` in lock step agree within
/// `within` mm (printed with the late steps, which lock step never has).
fn agree(what: &str, a: f64, b: f64, late_steps: usize, within: f64) {
    eprintln!("{what}: in process {a:.4} mm, over the rig {b:.4} mm; {late_steps} late steps");
    assert_eq!(late_steps, 0);
    assert!(
        (a - b).abs() < within,
        "in process {a} mm, over the rig {b} mm"
    );
}

/// A rig file for two programs that find each other through it: `text` with its address
/// `from` replaced by a free port's, written to a folder of its own named after `tag`. The
/// folder, the file and the link's address.
pub(crate) fn rig_file_on_a_free_port(
    text: &str,
    from: &str,
    tag: &str,
) -> (std::path::PathBuf, std::path::PathBuf, String) {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .unwrap()
        .port();
    let dir = std::env::temp_dir().join(format!("steer-rig-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("rig.toml");
    let link = format!("127.0.0.1:{port}");
    std::fs::write(&file, text.replace(from, &link)).unwrap();
    (dir, file, link)
}

/// A rig file of the repository, bound to free ports (tests run side by side), in lock step
/// (its figures are the same on any load).
pub(crate) fn repo_rig(name: &str) -> RigFile {
    let path = std::path::Path::new(crate::WORKSPACE)
        .join("data/rigs")
        .join(name);
    let mut rig = RigFile::load(&path).unwrap();
    rig.simulation.lock_step = true;
    rig.link.address = "127.0.0.1:0".into();
    if let Some(c) = rig.cameras.as_mut() {
        c.address = "127.0.0.1:0".into();
    }
    rig
}

/// Serves `rig` and runs the catheter loop of `config` against it; the report and what the rig
/// saw.
pub(crate) fn catheter_over(
    rig: RigFile,
    config: &steer::apps::catheter::CatheterTrackSettings,
) -> (
    steer::apps::rig::CatheterRigReport,
    steer::apps::rig::RigSimReport,
) {
    catheter_over_faulty(rig, config, RigFaults::default())
}

/// As [`catheter_over`], against a rig with `faults`.
fn catheter_over_faulty(
    mut rig: RigFile,
    config: &steer::apps::catheter::CatheterTrackSettings,
    faults: RigFaults,
) -> (
    steer::apps::rig::CatheterRigReport,
    steer::apps::rig::RigSimReport,
) {
    let duration = config.duration_s() + 30.0;
    let (addr, stop, sim) = spawn_rig(&rig, RigStart::Catheter, duration, faults).unwrap();
    rig.link.address = addr.link.to_string();
    if let (Some(c), Some(a)) = (rig.cameras.as_mut(), addr.cameras) {
        c.address = a.to_string();
    }
    let report = steer::apps::rig::run_catheter_track_rig(config, &rig).unwrap();
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    (report, sim.join().unwrap().unwrap())
}

#[test]
fn the_catheter_over_the_rig_matches_the_in_process_loop() {
    let mut rig = repo_rig("catheter.toml");
    rig.emns = None; // the uniform field first
    let config = steer::apps::rig::catheter_rig_config(&rig);
    let in_process = steer::apps::catheter::run_catheter_track(&config).unwrap();
    let (over, served) = catheter_over(rig, &config);
    assert_eq!(over.tip_source, "tracker");
    assert!(served.stopped, "safe_stop reached the rig");
    assert_eq!(
        served.refused, 0,
        "safe_stop held the length inside its limits"
    );
    // every command reached the rig, and safe_stop's held length
    assert_eq!(served.commands, over.control_steps + 1, "{served:?}");
    assert!(over.true_tip && over.stop_acknowledged);
    let (a, b) = (in_process.mean_error_mm, over.track.mean_error_mm);
    eprintln!(
        "catheter mean error in process {a:.4} mm, over the rig {b:.4} mm; final {:.4} / {:.4} mm; \
         {} frames recorded, {} late steps",
        in_process.final_error_mm,
        over.track.final_error_mm,
        over.track.samples.len(),
        over.late_steps
    );
    // the same loop, frame for frame: the tip crosses the wire in mm as f32
    assert!(
        (a - b).abs() < 0.001,
        "in process {a} mm, over the rig {b} mm"
    );
    // the true tip came at every camera frame, as in process
    assert_eq!(over.track.samples.len(), in_process.samples.len());
}

#[test]
fn the_catheter_through_the_rigs_emns_matches_the_in_process_emns_loop() {
    let rig = repo_rig("catheter.toml");
    let config = steer::apps::rig::catheter_rig_config(&rig);
    let cal = rig.emns_calibration().unwrap().unwrap();
    let in_process = steer::apps::catheter::run_catheter_track_emns(
        &config,
        &cal,
        &steer::apps::catheter::CatheterEmnsSettings::default(),
    )
    .unwrap();
    let (over, served) = catheter_over(rig, &config);
    assert!(served.stopped);
    agree(
        "catheter through the OctoMag",
        in_process.emns.mean_error_mm,
        over.track.mean_error_mm,
        over.late_steps,
        0.001,
    );
}

#[test]
fn the_catheter_seen_by_two_cameras_over_the_rig_tracks_the_cube() {
    let rig = repo_rig("catheter_cameras.toml");
    // a 3 mm cube: 11 s of frames rendered and detected
    let config = steer::apps::catheter::CatheterTrackSettings {
        cube_side: 0.003,
        ..steer::apps::rig::catheter_rig_config(&rig)
    };
    let in_process = steer::apps::catheter::run_catheter_track(&config).unwrap();
    let (over, served) = catheter_over(rig, &config);
    assert_eq!(over.tip_source, "cameras");
    assert!(served.camera_frames > 0 && served.stopped);
    // the tip was found in (nearly) every pair the rig sent; a reading that comes after the
    // control step past its stamp is stale and counted as rejected (the runner's rule), and a
    // tenth of them at most are
    let seen = over.tip_readings + over.rejected_readings;
    assert!(
        seen + over.missed_frames + 5 >= served.camera_frames
            && over.missed_frames * 100 <= served.camera_frames
            && over.rejected_readings * 10 <= seen,
        "{} readings ({} rejected), {} missed of {} pairs",
        over.tip_readings,
        over.rejected_readings,
        over.missed_frames,
        served.camera_frames
    );
    let (a, b) = (in_process.mean_error_mm, over.track.mean_error_mm);
    eprintln!(
        "catheter by cameras: in process (tracker noise 0.05 mm) {a:.4} mm, over the rig's cameras {b:.4} mm; \
         {} readings ({} rejected), {} missed, {} late steps",
        over.tip_readings, over.rejected_readings, over.missed_frames, over.late_steps
    );
    assert!(
        (a - b).abs() < 0.15,
        "in process {a} mm, by the cameras {b} mm"
    );
}

#[test]
fn the_needle_through_an_emns_rig_matches_the_in_process_emns_loop() {
    let mut rig = RigFile::parse(
        &RIG.replace(
            "[simulation]",
            "[emns]\ncalibration = \"data/emns/clinical_cube8.yaml\"\n[simulation]",
        ),
        "rig.toml",
    )
    .unwrap();
    rig.folder = crate::WORKSPACE.into();
    let cfg = TrackSettings {
        saturate: true,
        ..TrackSettings::new(TrackTrajectory::StraightOffset)
    };
    let cal = rig.emns_calibration().unwrap().unwrap();
    let in_process = steer::apps::coils::run_track_emns(
        &cfg,
        &cal,
        &steer::apps::coils::EmnsSettings::default(),
    )
    .unwrap();
    let (path, x0) = steer::apps::rig::needle_rig_scenario(&rig, cfg.trajectory).unwrap();
    let (addr, stop, sim) = spawn_rig(
        &rig,
        RigStart::Needle(cfg.trajectory),
        120.0,
        RigFaults::default(),
    )
    .unwrap();
    rig.link.address = addr.link.to_string();
    let over = run_track_rig(&cfg, path.as_ref(), x0, &rig, None).unwrap();
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let served = sim.join().unwrap().unwrap();
    assert!(served.stopped);
    agree(
        "needle through the coils",
        in_process.emns.avg_error_mm,
        over.avg_error_mm.unwrap(),
        over.late_steps,
        0.01,
    );
}

#[test]
fn catheter_track_drives_rig_sim_from_the_command_line() {
    // a free port for this test's rig (the two programs find each other through the file)
    let text = std::fs::read_to_string(
        std::path::Path::new(crate::WORKSPACE).join("data/rigs/catheter.toml"),
    )
    .unwrap()
    .replace(
        "../emns/octomag.yaml",
        &format!("{}/data/emns/octomag.yaml", crate::WORKSPACE),
    )
    // both programs on one simulated clock: the figure does not depend on the machine's load
    .replace("[simulation]", "[simulation]\nlock_step = true");
    let (dir, file, _) = rig_file_on_a_free_port(&text, "127.0.0.1:18944", "cli");
    let (sim_json, track_json) = (dir.join("sim.json"), dir.join("track.json"));
    let mut sim = std::process::Command::new(env!("CARGO_BIN_EXE_rig-sim"))
        .args(["--rig", file.to_str().unwrap(), "--json"])
        .arg(&sim_json)
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let track = std::process::Command::new(env!("CARGO_BIN_EXE_catheter"))
        .args(["track", "--rig", file.to_str().unwrap(), "--json"])
        .arg(&track_json)
        .output()
        .unwrap();
    let served = sim.wait().unwrap();
    assert!(
        track.status.success() && served.success(),
        "{}",
        String::from_utf8_lossy(&track.stderr)
    );
    let read = |p: &std::path::Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
    };
    let (report, sim_report) = (read(&track_json), read(&sim_json));
    // the in-process OctoMag loop's mean is 0.1856 mm (docs/decisions/0012); in lock step the
    // two programs run the same loop (at 10× on the wall clock it once gave 1.34 mm on a
    // loaded machine)
    let mean = report["mean_error_mm"].as_f64().unwrap();
    assert!((mean - 0.1856).abs() < 0.001, "{mean}");
    assert_eq!(report["stop_acknowledged"], true);
    assert_eq!(report["completed"], true);
    assert_eq!(report["rig"]["tip_source"], "tracker");
    assert_eq!(sim_report["stopped"], true);
    assert_eq!(sim_report["refused"], 0);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Runs the straight line against a rig with `faults`: the client's outcome and what the rig
/// Runs the straight line against a rig with `faults`: the client's outcome and what the rig
/// saw.
fn over_faulty_rig(
    faults: RigFaults,
) -> (
    Result<steer::apps::rig::RigTrackReport, String>,
    steer::apps::rig::RigSimReport,
) {
    let (outcome, served, ()) = straight_line_over(RIG, true, faults, |_| ());
    (outcome, served)
}

#[test]
fn every_tracker_fault_of_rig_sim_ends_as_its_policy_says() {
    use steer::adapters::SensorFaults;
    let tracker = |f: SensorFaults| RigFaults {
        tracker: f,
        ..RigFaults::default()
    };
    let cases: Vec<(&str, RigFaults)> = vec![
        (
            "dropout",
            tracker(SensorFaults {
                dropout: 0.3,
                ..Default::default()
            }),
        ),
        (
            "late and out of order",
            tracker(SensorFaults {
                delay_s: 0.05,
                jitter_s: 0.03,
                reorder: 0.1,
                ..Default::default()
            }),
        ),
        (
            "NaN",
            tracker(SensorFaults {
                nan: 0.1,
                ..Default::default()
            }),
        ),
        (
            "stamps jump back",
            tracker(SensorFaults {
                stamp_jump: Some((10.0, -5.0)),
                ..Default::default()
            }),
        ),
        (
            "stuck clock",
            tracker(SensorFaults {
                stuck_clock_from: Some(10.0),
                ..Default::default()
            }),
        ),
        (
            "failing stop",
            RigFaults {
                refuse_stop: true,
                ..RigFaults::default()
            },
        ),
        (
            "jumps to 1 km",
            RigFaults {
                tracker_offset: Some((10.0, [1000.0, 0.0, 0.0])),
                ..RigFaults::default()
            },
        ),
        (
            "reversed x axis",
            RigFaults {
                tracker_mirror_x: Some(2.0),
                ..RigFaults::default()
            },
        ),
    ];
    // the cases run side by side, each against its own rig
    let outcomes: Vec<_> = std::thread::scope(|scope| {
        let runs: Vec<_> = cases
            .iter()
            .map(|(name, f)| (name, scope.spawn(move || over_faulty_rig(*f))))
            .collect();
        runs.into_iter()
            .map(|(name, h)| (*name, h.join().unwrap()))
            .collect()
    });
    for (name, (outcome, served)) in &outcomes {
        eprintln!("{name}: {outcome:?} / rig {served:?}");
    }
    let get = |name: &str| &outcomes.iter().find(|(n, _)| *n == name).unwrap().1;
    // lost frames: the loop runs on the rest, a little worse than the clean 0.966 mm
    let (r, served) = get("dropout");
    let r = r.as_ref().unwrap();
    let period = TrackSettings::new(TrackTrajectory::StraightOffset).control_period;
    let all = r.control_steps as f64 * period * 30.0;
    let kept = r.camera_readings as f64 / all;
    assert!((0.62..0.78).contains(&kept), "{kept} of the frames kept");
    assert!(served.frames >= r.camera_readings);
    assert!(r.avg_error_mm.unwrap() < 1.3, "{:?}", r.avg_error_mm);
    // late, jittered and reordered frames: a frame older than one already used is rejected as
    // not advancing, the others are used
    let (r, _) = get("late and out of order");
    let r = r.as_ref().unwrap();
    assert!(
        r.rejected_readings > 0 && r.avg_error_mm.unwrap() < 1.3,
        "{r:?}"
    );
    // NaN frames are rejected and counted, about one in ten
    let (r, _) = get("NaN");
    let r = r.as_ref().unwrap();
    let share = r.rejected_readings as f64 / (r.rejected_readings + r.camera_readings) as f64;
    assert!((0.06..0.14).contains(&share), "{share}");
    // stamps 5 s back: older than the 4 s (0.2 s of wall time) a reading may lag, so every
    // one is rejected, and the silence stops the run safely; taken as they come, they would
    // steer the needle 5 mm off (24 mm final error, before the lag rule)
    let (r, served) = get("stamps jump back");
    assert!(
        r.as_ref().is_err_and(|e| e.contains("no accepted reading")),
        "{r:?}"
    );
    assert!(served.stopped);
    // a stuck clock: every frame is rejected, the silence stops the run, safely
    let (r, served) = get("stuck clock");
    assert!(
        r.as_ref().is_err_and(|e| e.contains("no accepted reading")),
        "{r:?}"
    );
    assert!(served.stopped);
    // a tracker that jumps to 1 km, or reports its x axis reversed (the needle is 4 mm off the
    // axis at the start), is refused by the gate, its silence stops the run safely; before,
    // the needle was steered on it and the run finished with 140 mm / 30 mm average error
    for name in ["jumps to 1 km", "reversed x axis"] {
        let (r, served) = get(name);
        assert!(
            r.as_ref()
                .is_err_and(|e| e.contains("no accepted reading") && e.contains("implausible")),
            "{name}: {r:?}"
        );
        assert!(served.stopped, "{name}");
    }
    // the device refuses to stop: the run's own end is reported as a failed safe stop
    let (r, served) = get("failing stop");
    assert!(
        r.as_ref().is_err_and(|e| e.contains("did not stop")),
        "{r:?}"
    );
    assert!(!served.stopped);
}

#[test]
fn the_wall_clock_path_holds_at_real_time() {
    // a 3 mm line at 1 mm/s in real time: 3 s of wall time, 16 steps of 0.2 s; the tolerances
    // hold on a busy machine (a late step is held and counted, and a step or two may be lost)
    let mut rig = RigFile::parse(
        &RIG.replace("lock_step = true", "speed_up = 1.0"),
        "rig.toml",
    )
    .unwrap();
    let cfg = TrackSettings {
        saturate: true,
        ..TrackSettings::new(TrackTrajectory::StraightOffset)
    };
    // rig-sim's needle starts where the straight-offset scenario does; the line starts there
    let x0 = cfg
        .trajectory
        .start_state(cfg.trajectory.path().unwrap().as_ref());
    let line = steer::controllers::paths::Line::new(
        nalgebra::Vector3::new(x0[0], x0[1], x0[2]),
        nalgebra::Vector3::z(),
        0.003,
    )
    .unwrap();
    let start = RigStart::Needle(cfg.trajectory);
    let (addr, stop, sim) = spawn_rig(&rig, start, 30.0, RigFaults::default()).unwrap();
    rig.link.address = addr.link.to_string();
    let r = run_track_rig(&cfg, &line, x0, &rig, None).unwrap();
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let served = sim.join().unwrap().unwrap();
    eprintln!(
        "real time: {} steps ({} late), average {:?} mm, {:.2} s wall",
        r.control_steps, r.late_steps, r.avg_error_mm, r.wall_seconds
    );
    assert!(r.completed && r.stop_acknowledged && served.stopped);
    assert_eq!(served.refused, 0);
    assert!(r.control_steps >= 8, "{} steps", r.control_steps);
    assert!(
        r.wall_seconds >= 2.9,
        "{} s: not paced at real time",
        r.wall_seconds
    );
    assert!(r.avg_error_mm.unwrap() < 0.5, "{:?}", r.avg_error_mm);
    assert_eq!(r.link.stale_replies + r.link.unmatched_replies, 0);
}

#[test]
fn a_rig_without_a_true_tip_reports_no_error_rather_than_a_wrong_one() {
    // a real rig publishes no true tip: the run completes and its errors are unknown (null),
    // where the run used to fail with "final_error_mm is NaN" and write no JSON
    let rig = repo_rig("catheter.toml");
    let config = steer::apps::catheter::CatheterTrackSettings {
        cube_side: 0.003,
        ..steer::apps::rig::catheter_rig_config(&rig)
    };
    let faults = RigFaults {
        hide_true_tip: true,
        ..RigFaults::default()
    };
    let (over, served) = catheter_over_faulty(rig, &config, faults);
    assert!(!over.true_tip && over.stop_acknowledged && served.stopped);
    assert!(over.control_steps > 0 && over.tip_readings > 0);
    let json = over.to_json("rig.toml".as_ref(), "127.0.0.1:0").unwrap();
    for key in ["mean_error_mm", "max_error_mm", "final_error_mm"] {
        assert!(json[key].is_null(), "{key}: {}", json[key]);
    }
    assert_eq!(json["true_tip"], false);
    assert_eq!(json["completed"], true);
    assert_eq!(json["rig"]["tip_readings"], over.tip_readings);
}

#[test]
fn the_needle_is_held_to_the_rig_files_field_limit() {
    // a rig whose field device takes 10 mT at most: the law was held to the thesis's 43 mT and
    // sent commands the rig refused; now it saturates at the rig's own limit
    let text = RIG.replace("max_field_t = 0.043", "max_field_t = 0.010");
    let (r, served, ()) = straight_line_over(&text, false, RigFaults::default(), |_| ());
    let r = r.unwrap();
    assert_eq!(served.refused, 0, "{served:?}");
    assert_eq!(served.commands, r.control_steps + 1);
    assert!(r.stop_acknowledged);
}

#[test]
fn a_failed_rig_run_writes_its_json_and_exits_non_zero() {
    // a rig that refuses STOP: `needle track --rig` must not exit 0, and its JSON says so
    let (dir, file, _) = rig_file_on_a_free_port(RIG, "127.0.0.1:0", "stop");
    let out = dir.join("track.json");
    let mut sim = std::process::Command::new(env!("CARGO_BIN_EXE_rig-sim"))
        .args([
            "--rig",
            file.to_str().unwrap(),
            "--trajectory",
            "straight-offset",
            "--refuse-stop",
        ])
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let track = std::process::Command::new(env!("CARGO_BIN_EXE_needle"))
        .args([
            "track",
            "--trajectory",
            "straight-offset",
            "--saturate",
            "--rig",
            file.to_str().unwrap(),
            "--json",
        ])
        .arg(&out)
        .output()
        .unwrap();
    let _ = sim.kill();
    let _ = sim.wait();
    let stderr = String::from_utf8_lossy(&track.stderr);
    assert_eq!(track.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("STOP was not acknowledged"), "{stderr}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(json["completed"], false);
    assert_eq!(json["stop_acknowledged"], false);
    assert!(
        json["error"].as_str().unwrap().contains("did not stop"),
        "{json}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_reading_outside_the_rig_files_workspace_is_refused() {
    // the workspace box of the rig file: the 1 km jump is outside it, rejected before the
    // estimator sees it, and the silence stops the run safely
    let text = format!(
        "{RIG}[safety]\nworkspace_min_m = [-0.05, -0.05, -0.01]\nworkspace_max_m = [0.05, 0.05, 0.1]\n"
    );
    let faults = RigFaults {
        tracker_offset: Some((5.0, [1000.0, 0.0, 0.0])),
        ..RigFaults::default()
    };
    let (outcome, served, ()) = straight_line_over(&text, false, faults, |_| ());
    let err = outcome.unwrap_err();
    assert!(err.contains("outside the sensor's bounds"), "{err}");
    assert!(served.stopped);
    // a box that is not one is refused with the file's name
    let bad = format!(
        "{RIG}[safety]\nworkspace_min_m = [0.0, 0.0, 0.0]\nworkspace_max_m = [0.0, 1.0, 1.0]\n"
    );
    let e = RigFile::parse(&bad, "lab.toml").unwrap_err().to_string();
    assert!(e.contains("lab.toml") && e.contains("workspace"), "{e}");
}

#[test]
fn a_camera_larger_than_any_rig_has_is_refused_before_a_frame_is_drawn() {
    // a camera file declaring 60000 × 60000 px aborted rig-sim allocating its first frame
    let rigs = std::path::Path::new(crate::WORKSPACE).join("data/rigs");
    let dir = std::env::temp_dir().join(format!("steer-rig-camera-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let left = std::fs::read_to_string(rigs.join("left_camera.yaml"))
        .unwrap()
        .replace("image_width: 320", "image_width: 60000");
    std::fs::write(dir.join("left_camera.yaml"), left).unwrap();
    std::fs::copy(
        rigs.join("right_camera.yaml"),
        dir.join("right_camera.yaml"),
    )
    .unwrap();
    std::fs::copy(rigs.join("catheter_cameras.toml"), dir.join("rig.toml")).unwrap();
    let rig = RigFile::load(&dir.join("rig.toml")).unwrap();
    let e = rig.camera_models().unwrap_err().to_string();
    assert!(e.contains("cameras.left") && e.contains("4096"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
