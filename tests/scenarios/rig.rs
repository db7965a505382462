//! `needle track --rig` against the rig simulator over loopback OpenIGTLink, with exactly the
//! devices that would drive hardware (`IgtlSensor`, `IgtlActuator`), against the same loop in
//! process: the errors agree within what the link's latency allows.

use steer::studies::{
    RigFaults, RigFile, TrackConfig, TrackTrajectory, run_track, run_track_rig, spawn_rig,
};

const RIG: &str = r#"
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
speed_up = 20.0
"#;

#[test]
fn tracking_over_the_rig_matches_the_in_process_loop() {
    let cfg = TrackConfig {
        saturate: true,
        ..TrackConfig::new(TrackTrajectory::StraightOffset)
    };
    let in_process = run_track(&cfg).unwrap();
    let mut rig = RigFile::parse(RIG, "rig.toml").unwrap();
    let path = cfg.trajectory.path().unwrap();
    let x0 = cfg.trajectory.start_state(path.as_ref());
    let (addr, stop, sim) = spawn_rig(&rig, x0, 120.0, RigFaults::default()).unwrap();
    rig.link.address = addr.to_string();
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
    // a late step (a loaded machine) restarts the schedule from itself: a step or two fewer
    let fewer = in_process.control_steps - over_link.control_steps;
    assert!(
        fewer <= over_link.late_steps.max(1) + 1,
        "{fewer} fewer steps"
    );
    assert_eq!(served.commands, over_link.control_steps + 1); // and safe_stop's zeros
    assert_eq!(served.refused, 0);
    // at 20× real time a millisecond of link latency is 20 ms of needle time, a frame or so
    // of the 30 Hz camera: the loop converges the same way, to within 0.1 mm on average
    let (a, b) = (in_process.avg_error_mm, over_link.avg_error_mm);
    eprintln!(
        "average error in process {a:.4} mm, over the rig {b:.4} mm; final {:.4} / {:.4} mm; \
         {} camera readings, {} late steps",
        in_process.final_error_mm,
        over_link.final_error_mm,
        over_link.camera_readings,
        over_link.late_steps
    );
    assert!(
        (a - b).abs() < 0.1,
        "in process {a} mm, over the rig {b} mm"
    );
    assert!(
        over_link.final_error_mm < 0.1,
        "{}",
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
    ] {
        let err = RigFile::parse(text, "lab.toml").unwrap_err().to_string();
        assert!(err.contains("lab.toml") && err.contains(needle), "{err}");
    }
}

/// Runs the straight line against a faulty rig; the client's error and what the rig saw.
fn against_faulty_rig(faults: RigFaults) -> (String, steer::studies::RigSimReport) {
    let cfg = TrackConfig {
        saturate: true,
        ..TrackConfig::new(TrackTrajectory::StraightOffset)
    };
    let mut rig = RigFile::parse(RIG, "rig.toml").unwrap();
    let path = cfg.trajectory.path().unwrap();
    let x0 = cfg.trajectory.start_state(path.as_ref());
    let (addr, stop, sim) = spawn_rig(&rig, x0, 120.0, faults).unwrap();
    rig.link.address = addr.to_string();
    let err = run_track_rig(&cfg, path.as_ref(), x0, &rig, None)
        .unwrap_err()
        .to_string();
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    (err, sim.join().unwrap().unwrap())
}

#[test]
fn a_stalled_camera_and_a_device_fault_stop_the_rig_safely() {
    let (err, served) = against_faulty_rig(RigFaults {
        stall_at_s: Some(10.0),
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
