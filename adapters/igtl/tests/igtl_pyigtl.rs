//! steer's OpenIGTLink link against pyigtl 0.3.4, an implementation no one here wrote
//! (installed from PyPI by `.ci/peers`; a missing peer fails this test, it is never skipped).
//! pyigtl sends 30 rounds of TRANSFORM, POINT, STRING, IMAGE and POSITION at 30 Hz and steer
//! compares every field with what pyigtl reports it sent; then steer sends TRANSFORM, POINT,
//! STRING and IMAGE and pyigtl reports every field it received.
#![expect(
    clippy::unwrap_used,
    reason = "a test: a failing peer must stop it loudly"
)]
#![expect(
    clippy::float_cmp,
    reason = "the fields are single-precision numbers that must come back exactly"
)]

use std::process::{Command, Stdio};
use std::time::Duration;

use serde_json::Value;
use steer_igtl::{IgtlError, IgtlServer, Image, Message, PointElement, Timestamp, Transform};

const ROUNDS: usize = 30;

use steer_test_support::peer_python;

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn same_floats(ours: &[f32], theirs: &Value, what: &str) {
    let theirs = floats(theirs);
    let ours: Vec<f64> = ours.iter().map(|v| f64::from(*v)).collect();
    assert_eq!(ours, theirs, "{what}");
}

fn point_matches(p: &PointElement, v: &Value, what: &str) {
    assert_eq!(p.name, v["name"].as_str().unwrap(), "{what} name");
    assert_eq!(p.group, v["group"].as_str().unwrap(), "{what} group");
    assert_eq!(p.owner, v["owner"].as_str().unwrap(), "{what} owner");
    let rgba: Vec<u64> = v["rgba"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_u64().unwrap())
        .collect();
    assert_eq!(
        p.rgba.iter().map(|c| u64::from(*c)).collect::<Vec<_>>(),
        rgba,
        "{what} colour"
    );
    same_floats(&p.position, &v["position"], what);
    assert_eq!(
        f64::from(p.radius),
        v["radius"].as_f64().unwrap(),
        "{what} radius"
    );
}

fn steer_message(kind: &str, r: usize) -> Message {
    let rf = r as f32;
    match kind {
        "TRANSFORM" => {
            let (s, c) = (0.2 * r as f64).sin_cos();
            Message::Transform(Transform::from_rotation_translation(
                [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]],
                [0.5 * r as f64, -1.25, 3.0 + r as f64],
            ))
        }
        "POINT" => Message::Point(vec![PointElement {
            name: format!("target {r}"),
            group: "Target".into(),
            rgba: [255, (r % 256) as u8, 0, 128],
            position: [rf, 2.0 * rf, -0.75],
            radius: 2.5,
            owner: "SteerCam".into(),
        }]),
        "STRING" => Message::String {
            encoding: 106,
            text: format!("steer → Slicer, round {r}"),
        },
        _ => {
            let mut img = Image::grey8(
                6,
                4,
                (0..24u8).map(|i| i.wrapping_mul(7) ^ r as u8).collect(),
            );
            img.matrix = [0.3, 0.0, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 1.0, 1.0, 2.0, 3.0];
            Message::Image(img)
        }
    }
}

#[test]
fn pyigtl_and_steer_read_each_others_messages_at_30_hz() {
    let server = IgtlServer::bind("127.0.0.1:0").unwrap();
    let port = server.local_addr().unwrap().port();
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/peers/pyigtl_peer.py");
    let child = Command::new(peer_python())
        .arg(script)
        .arg(port.to_string())
        .arg(ROUNDS.to_string())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("starting the pyigtl peer");
    let mut conn = server.accept().unwrap();
    conn.set_read_timeout(Some(Duration::from_secs(20)))
        .unwrap();
    // phase 1: pyigtl → steer
    let mut received = Vec::new();
    let mut position_refusals = 0;
    while received.len() + position_refusals < 5 * ROUNDS {
        match conn.receive() {
            Ok(m) => received.push(m),
            // pyigtl's POSITION is a 152-byte record with names and colours, not the protocol's
            // 12/24/28-byte body: refused, typed, and the link goes on
            Err(IgtlError::Malformed { kind, .. }) if kind == "POSITION" => {
                position_refusals += 1;
            }
            Err(e) => {
                let out = child.wait_with_output().unwrap();
                panic!(
                    "receiving from pyigtl: {e}; the peer said: {}",
                    String::from_utf8_lossy(&out.stderr)
                );
            }
        }
    }
    assert_eq!(position_refusals, ROUNDS);
    // phase 2: steer → pyigtl, 30 Hz
    let kinds = ["TRANSFORM", "POINT", "STRING", "IMAGE"];
    let devices = ["SteerTip", "SteerTarget", "SteerNote", "SteerCam"];
    for r in 0..ROUNDS {
        for (kind, dev) in kinds.iter().zip(devices) {
            let t = Timestamp::from_seconds(2000.0 + r as f64 / 30.0);
            conn.send(&format!("{dev}{r:02}"), t, &steer_message(kind, r))
                .unwrap();
        }
        std::thread::sleep(Duration::from_millis(33));
    }
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "pyigtl peer failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let sent: Vec<&Value> = lines.iter().filter(|l| l["direction"] == "sent").collect();
    let echoed: Vec<&Value> = lines
        .iter()
        .filter(|l| l["direction"] == "received")
        .collect();
    assert_eq!(sent.len(), 5 * ROUNDS);
    assert_eq!(echoed.len(), 4 * ROUNDS);
    // every message pyigtl sent (POSITION aside) arrived intact, in order
    let decodable: Vec<&&Value> = sent.iter().filter(|s| s["kind"] != "POSITION").collect();
    assert_eq!(decodable.len(), received.len());
    for (theirs, ours) in decodable.iter().zip(&received) {
        let what = format!("{} {}", theirs["kind"], theirs["device"]);
        assert_eq!(ours.header.kind, theirs["kind"].as_str().unwrap(), "{what}");
        assert_eq!(
            ours.header.device,
            theirs["device"].as_str().unwrap(),
            "{what}"
        );
        let dt = ours.header.timestamp.to_seconds() - theirs["timestamp"].as_f64().unwrap();
        assert!(dt.abs() < 2e-9, "{what}: time stamps differ by {dt} s");
        match &ours.message {
            Message::Transform(t) => same_floats(&t.values, &theirs["values"], &what),
            Message::Point(points) => {
                let list = theirs["points"].as_array().unwrap();
                assert_eq!(points.len(), list.len(), "{what}");
                for (p, v) in points.iter().zip(list) {
                    point_matches(p, v, &what);
                }
            }
            Message::String { text, .. } => {
                assert_eq!(text, theirs["text"].as_str().unwrap(), "{what}");
            }
            Message::Image(img) => {
                assert_eq!(img.size, [6, 4, 1], "{what}");
                assert_eq!((img.components, img.scalar_type), (1, 3), "{what}");
                let data: Vec<u64> = img.data.iter().map(|v| u64::from(*v)).collect();
                let theirs_data: Vec<u64> = theirs["data"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_u64().unwrap())
                    .collect();
                assert_eq!(data, theirs_data, "{what}");
                same_floats(&img.matrix[..9], &theirs["axes"], &what);
            }
            other => panic!("{what}: unexpected {other:?}"),
        }
    }
    // every message steer sent arrived in pyigtl intact
    for (i, theirs) in echoed.iter().enumerate() {
        let (r, k) = (i / 4, i % 4);
        let what = format!("{} {}", kinds[k], theirs["device"]);
        assert_eq!(theirs["kind"], kinds[k], "{what}");
        assert_eq!(theirs["device"], format!("{}{r:02}", devices[k]), "{what}");
        let dt = theirs["timestamp"].as_f64().unwrap() - (2000.0 + r as f64 / 30.0);
        assert!(dt.abs() < 2e-9, "{what}: time stamps differ by {dt} s");
        match steer_message(kinds[k], r) {
            Message::Transform(t) => same_floats(&t.values, &theirs["values"], &what),
            Message::Point(points) => {
                let list = theirs["points"].as_array().unwrap();
                assert_eq!(list.len(), 1, "{what}");
                point_matches(&points[0], &list[0], &what);
            }
            Message::String { text, .. } => assert_eq!(theirs["text"], text.as_str(), "{what}"),
            Message::Image(img) => {
                assert_eq!(floats(&theirs["shape"]), [1.0, 4.0, 6.0], "{what}");
                let data: Vec<f64> = img.data.iter().map(|v| f64::from(*v)).collect();
                assert_eq!(floats(&theirs["data"]), data, "{what}");
                same_floats(&img.matrix[..9], &theirs["axes"], &what);
            }
            _ => unreachable!(),
        }
    }
}
