//! Hostile clients against `rig-sim`: a viewer that never reads, connections past the cap,
//! clients announcing enormous bodies, a second client that tries to command or stop the rig,
//! and a commander that falls silent. The real client's run must complete and its STOP be
//! acknowledged; `rig-sim` must stay bounded in memory and never wait on a client
//! (docs/rig-protocol.md, "What rig-sim does as a device"). The runs are in lock step, so the
//! verdicts do not depend on the machine's load.

use std::io::Write;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use steer::adapters::igtl::{
    CLOCK_DEVICE, IgtlConnection, Message, SensorData, Timestamp, connect,
};
use steer::apps::needle::TrackTrajectory;
use steer::apps::rig::{RigFaults, RigFile, RigStart, spawn_rig};

use super::rig::{RIG, repo_rig, rig_file_on_a_free_port, straight_line_over};

/// Reads `conn` until a lock-step mark at or after `t`: the real client is running and has
/// commanded the rig by then.
fn wait_for_mark(conn: &mut IgtlConnection, t: f64) {
    let deadline = Instant::now() + Duration::from_secs(60);
    while Instant::now() < deadline {
        if let Ok(r) = conn.receive_before(deadline)
            && r.header.device == CLOCK_DEVICE
            && let Message::String { text, .. } = &r.message
            && text.parse::<f64>().is_ok_and(|m| m >= t)
        {
            return;
        }
    }
    unreachable!("no mark of t = {t} s within 60 s");
}

/// The straight line in lock step, while `meanwhile` runs beside it with the rig's link address;
/// the client's report and what the rig saw.
fn needle_run_beside<T: Send + 'static>(
    meanwhile: impl FnOnce(std::net::SocketAddr) -> T + Send + 'static,
) -> (
    steer::apps::rig::RigTrackReport,
    steer::apps::rig::RigSimReport,
    T,
) {
    let (report, served, beside) = straight_line_over(RIG, true, RigFaults::default(), meanwhile);
    (report.unwrap(), served, beside)
}

#[test]
fn a_viewer_that_never_reads_is_dropped_and_the_run_completes() {
    // before, rig-sim wrote to every client from one thread: a camera viewer that never read
    // froze it at once, and the real client could not stop
    let mut rig = repo_rig("catheter_cameras.toml");
    let config = steer::apps::catheter::CatheterTrackSettings {
        cube_side: 0.003,
        ..steer::apps::rig::catheter_rig_config(&rig)
    };
    let (addr, stop, sim) =
        spawn_rig(&rig, RigStart::Catheter, 60.0, RigFaults::default()).unwrap();
    let cameras = addr.cameras.unwrap();
    // a viewer that connects and never reads
    let stuck = std::net::TcpStream::connect(cameras).unwrap();
    std::thread::sleep(Duration::from_millis(100));
    rig.link.address = addr.link.to_string();
    if let Some(c) = rig.cameras.as_mut() {
        c.address = cameras.to_string();
    }
    let over = steer::apps::rig::run_catheter_track_rig(&config, &rig).unwrap();
    stop.store(true, Ordering::Relaxed);
    let served = sim.join().unwrap().unwrap();
    drop(stuck);
    assert!(over.stop_acknowledged && served.stopped);
    assert!(served.dropped_clients >= 1, "{served:?}");
    assert!(over.tip_readings > 0 && over.missed_frames * 100 <= served.camera_frames);
}

#[test]
fn connections_past_the_cap_are_refused_and_the_run_completes() {
    // before, 100 idle connections froze rig-sim; now 8 links are served and the rest told
    // the rig is busy. Four idle links and a probe take five of the eight before the client's
    // three; the probe opens 100 more once the client has run a second.
    let (report, served, refused_seen) = needle_run_beside(|link| {
        let idle: Vec<_> = (0..4)
            .map(|_| std::net::TcpStream::connect(link).unwrap())
            .collect();
        let mut probe = connect(link, &Default::default()).unwrap();
        wait_for_mark(&mut probe, 1.0);
        let mut busy = 0;
        for _ in 0..100 {
            let Ok(mut c) = connect(link, &Default::default()) else {
                continue;
            };
            if let Ok(r) = c.receive_before(Instant::now() + Duration::from_secs(10))
                && let Message::Status(s) = r.message
                && s.code == 6
            {
                busy += 1;
            }
        }
        drop(idle);
        busy
    });
    assert!(report.completed && report.stop_acknowledged);
    assert_eq!(refused_seen, 100);
    assert_eq!(served.refused_connections, 100, "{served:?}");
}

#[test]
fn another_client_can_neither_command_nor_stop_the_rig() {
    // before, any loopback client could command or stop the rig, and once one had sent STOP
    // the real client's safe-stop zeros were refused
    let (report, served, replies) = needle_run_beside(|link| {
        let mut other = connect(link, &Default::default()).unwrap();
        wait_for_mark(&mut other, 1.0);
        let tries = [
            Message::Sensor(SensorData {
                status: 0,
                unit: 0,
                data: vec![0.001, 0.04, 0.0, 0.0],
            }),
            Message::String {
                encoding: 3,
                text: "STOP".into(),
            },
        ];
        let mut codes = Vec::new();
        for (k, m) in tries.iter().enumerate() {
            let id = Timestamp {
                seconds: 1_000,
                fraction: k as u32,
            };
            other.send("Field", id, m).unwrap();
            let deadline = Instant::now() + Duration::from_secs(30);
            loop {
                let r = other.receive_before(deadline).unwrap();
                if let Message::Status(s) = r.message
                    && r.header.timestamp == id
                {
                    codes.push((s.code, s.error_name));
                    break;
                }
            }
        }
        codes
    });
    assert_eq!(
        replies,
        [(5, "ReadOnly".to_string()), (5, "ReadOnly".to_string())]
    );
    assert!(report.completed && report.stop_acknowledged && served.stopped);
    assert_eq!(served.read_only_refusals, 2);
    assert_eq!(served.refused, 0);
}

#[test]
fn enormous_bodies_cost_rig_sim_no_memory() {
    // before, rig-sim held 16 MiB for each client that announced a 16 MiB body and stayed open
    // (20 clients: 327 MB); now a client's body is limited to 64 KiB and such a link is closed.
    // Measured as the peak resident memory of the rig-sim process.
    let (dir, file, link) = rig_file_on_a_free_port(RIG, "127.0.0.1:0", "bodies");
    let mut sim = std::process::Command::new(env!("CARGO_BIN_EXE_rig-sim"))
        .args(["--rig", file.to_str().unwrap(), "--duration", "60"])
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut clients = Vec::new();
    for _ in 0..20 {
        let mut c = None;
        for _ in 0..200 {
            if let Ok(s) = std::net::TcpStream::connect(&link) {
                c = Some(s);
                break;
            }
            std::thread::sleep(Duration::from_millis(25));
        }
        let mut c = c.unwrap();
        let mut header = vec![0u8; 58];
        header[1] = 1;
        header[2..8].copy_from_slice(b"SENSOR");
        header[14..19].copy_from_slice(b"Field");
        header[42..50].copy_from_slice(&(16u64 << 20).to_be_bytes());
        let _ = c.write_all(&header);
        let _ = c.write_all(&vec![0x55; 1 << 20]);
        clients.push(c);
    }
    std::thread::sleep(Duration::from_millis(500));
    let status = std::fs::read_to_string(format!("/proc/{}/status", sim.id())).unwrap();
    let peak_kib: u64 = status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap();
    let _ = sim.kill();
    let _ = sim.wait();
    drop(clients);
    let _ = std::fs::remove_dir_all(&dir);
    eprintln!(
        "rig-sim peak resident memory with 20 clients announcing 16 MiB: {} MiB",
        peak_kib / 1024
    );
    assert!(peak_kib < 100 * 1024, "{peak_kib} KiB");
}

#[test]
fn a_silent_commander_leaves_no_field_on() {
    // on the wall clock: one command, then silence; after the watchdog's 300 ms the field goes
    // to zero on its own, and a later command that is not a zero field is refused
    let mut rig = RigFile::parse(
        &RIG.replace("lock_step = true", "speed_up = 1.0").replace(
            "max_speed_m_per_s = 0.0056",
            "max_speed_m_per_s = 0.0056\nwatchdog_ms = 300",
        ),
        "rig.toml",
    )
    .unwrap();
    rig.link.address = "127.0.0.1:0".into();
    let (addr, stop, sim) = spawn_rig(
        &rig,
        RigStart::Needle(TrackTrajectory::StraightOffset),
        60.0,
        RigFaults::default(),
    )
    .unwrap();
    let mut c = connect(addr.link, &Default::default()).unwrap();
    let mut exchange = |k: u32, data: Vec<f64>| -> u16 {
        let id = Timestamp {
            seconds: k,
            fraction: 0,
        };
        c.send(
            "Field",
            id,
            &Message::Sensor(SensorData {
                status: 0,
                unit: 0,
                data,
            }),
        )
        .unwrap();
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            let r = c.receive_before(deadline).unwrap();
            if let Message::Status(s) = r.message
                && r.header.timestamp == id
            {
                return s.code;
            }
        }
    };
    assert_eq!(exchange(1, vec![0.001, 0.02, 0.0, 0.0]), 1);
    std::thread::sleep(Duration::from_millis(1500));
    assert_eq!(exchange(2, vec![0.001, 0.02, 0.0, 0.0]), 13);
    assert_eq!(exchange(3, vec![0.0, 0.0, 0.0, 0.0]), 1);
    drop(c);
    stop.store(true, Ordering::Relaxed);
    let served = sim.join().unwrap().unwrap();
    assert_eq!(served.watchdog_stops, 1, "{served:?}");
}
