//! steer's OpenIGTLink codec against the reference C++ library (Debian's libopenigtlink-dev,
//! installed by `.ci/peers`; a missing library fails this test, it is never skipped). A small
//! program built against it (`tests/peers/igtl_reference.cxx`) packs SENSOR, STATUS, POSITION,
//! TRANSFORM, STRING, POINT and IMAGE frames, which steer decodes and re-encodes byte for byte,
//! and unpacks (CRC checked) the frames steer writes.
#![expect(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a test: a failing peer must stop it loudly"
)]
#![expect(
    clippy::float_cmp,
    reason = "the fields are single-precision numbers that must come back exactly"
)]

use std::io::Write;
use std::path::PathBuf;
use std::process::{Command, Stdio};

use serde_json::Value;
use steer_igtl::{
    Frame, Image, Message, PointElement, Position, SensorData, Status, Timestamp, Transform,
    read_frame, write_frame,
};

/// Builds the reference program (once per test binary) and returns its path.
fn reference() -> PathBuf {
    static BUILT: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    BUILT.get_or_init(build).clone()
}

fn build() -> PathBuf {
    let exe = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("igtl_reference");
    let source = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/peers/igtl_reference.cxx"
    );
    let out = Command::new("g++")
        .args(["-O1", "-o"])
        .arg(&exe)
        .arg(source)
        .args(["-I/usr/include/openigtlink", "-lOpenIGTLink"])
        .output()
        .expect("running g++");
    assert!(
        out.status.success(),
        "could not build against the reference OpenIGTLink library (run .ci/peers, which \
         installs Debian's libopenigtlink-dev): {}",
        String::from_utf8_lossy(&out.stderr)
    );
    exe
}

/// The messages the reference program packs, with its values and time stamps.
fn expected() -> Vec<(&'static str, Timestamp, Message)> {
    let t = |seconds, fraction| Timestamp { seconds, fraction };
    vec![
        (
            "Field",
            t(100, 0x8000_0000),
            Message::Sensor(SensorData {
                status: 0,
                unit: 0x0102_0304_0506_0708,
                data: vec![0.01, -0.02, 0.043],
            }),
        ),
        (
            "Stage",
            t(101, 0),
            Message::Status(Status {
                code: 15,
                subcode: -7,
                error_name: "Overheat".into(),
                message: "coil 3 at 81 C".into(),
            }),
        ),
        (
            "Tracker",
            t(102, 0x4000_0000),
            Message::Position(Position {
                position: [1.5, -2.0, 30.0],
                quaternion: [0.0, 0.0, 0.707_106_77, 0.707_106_77],
            }),
        ),
        (
            "Tip",
            t(103, 0),
            Message::Transform(Transform {
                values: [
                    0.0, 1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 10.0, 20.5, -3.25,
                ],
            }),
        ),
        (
            "Note",
            t(104, 0),
            Message::String {
                encoding: 3,
                text: "needle at target".into(),
            },
        ),
        (
            "Targets",
            t(105, 0),
            Message::Point(vec![PointElement {
                name: "entry".into(),
                group: "Fiducial".into(),
                rgba: [255, 128, 0, 255],
                position: [12.5, -7.0, 40.0],
                radius: 2.0,
                owner: "Cam".into(),
            }]),
        ),
    ]
}

fn frames(mut bytes: &[u8]) -> Vec<Frame> {
    let mut out = Vec::new();
    while !bytes.is_empty() {
        out.push(read_frame(&mut bytes, 1 << 20).unwrap());
    }
    out
}

#[test]
fn steer_reads_and_rewrites_the_reference_librarys_frames_byte_for_byte() {
    let out = Command::new(reference()).arg("pack").output().unwrap();
    assert!(out.status.success());
    let theirs = frames(&out.stdout);
    assert_eq!(theirs.len(), 7);
    for (frame, (device, stamp, message)) in theirs.iter().zip(expected()) {
        let what = format!("{} {device}", frame.header.kind);
        assert_eq!(frame.header.device, device, "{what}");
        assert_eq!(frame.header.timestamp, stamp, "{what}");
        let decoded = Message::decode(&frame.header.kind, device, &frame.content).unwrap();
        assert_eq!(decoded, message, "{what}");
        // and steer writes the very same bytes
        let mut ours = Vec::new();
        write_frame(
            &mut ours,
            message.kind(),
            device,
            stamp,
            &message.encode().unwrap(),
        )
        .unwrap();
        let mut again = ours.as_slice();
        assert_eq!(read_frame(&mut again, 1 << 20).unwrap(), *frame, "{what}");
    }
    // the image: 4 × 3 uint8 voxels 0, 17, 34, …
    let image = &theirs[6];
    match Message::decode("IMAGE", "Cam", &image.content).unwrap() {
        Message::Image(img) => {
            assert_eq!(
                (img.size, img.scalar_type, img.components),
                ([4, 3, 1], 3, 1)
            );
            assert_eq!(img.data, (0..12u8).map(|i| 17 * i).collect::<Vec<_>>());
            // spacing 0.5, 0.5, 1 along the axes
            let norm = |a: &[f32]| a.iter().map(|v| v * v).sum::<f32>().sqrt();
            assert_eq!(
                [
                    norm(&img.matrix[0..3]),
                    norm(&img.matrix[3..6]),
                    norm(&img.matrix[6..9])
                ],
                [0.5, 0.5, 1.0]
            );
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn the_reference_library_unpacks_what_steer_writes() {
    let mut wire = Vec::new();
    let mut sent = expected();
    // values of our own beside the library's, and an image
    sent.push((
        "Coils",
        Timestamp::from_seconds(7.75),
        Message::Sensor(SensorData {
            status: 0,
            unit: 0,
            data: (0..8).map(|i| f64::from(i) * 1.25 - 3.0).collect(),
        }),
    ));
    sent.push((
        "Note",
        Timestamp::from_seconds(8.0),
        Message::String {
            encoding: 106,
            text: "aiguille → cible".into(),
        },
    ));
    let mut img = Image::grey8(5, 2, (0..10u8).map(|i| 250 - i).collect());
    img.matrix = [0.5, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
    sent.push(("Cam", Timestamp::from_seconds(9.0), Message::Image(img)));
    for (device, stamp, message) in &sent {
        write_frame(
            &mut wire,
            message.kind(),
            device,
            *stamp,
            &message.encode().unwrap(),
        )
        .unwrap();
    }
    let mut child = Command::new(reference())
        .arg("unpack")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    child.stdin.take().unwrap().write_all(&wire).unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "{:?}", out.status);
    let lines: Vec<Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), sent.len());
    for (line, (device, stamp, message)) in lines.iter().zip(&sent) {
        let what = format!("{} {device}", message.kind());
        assert_eq!(line["crc_ok"], true, "{what}: CRC");
        assert_eq!(line["kind"], message.kind(), "{what}");
        assert_eq!(line["device"], *device, "{what}");
        assert_eq!(line["seconds"], stamp.seconds, "{what}");
        assert_eq!(line["fraction"], stamp.fraction, "{what}");
        let floats = |v: &Value| -> Vec<f64> {
            v.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        };
        // the program prints single-precision fields with 9 digits: exact once read back as f32
        let singles = |v: &Value| -> Vec<f32> { floats(v).iter().map(|x| *x as f32).collect() };
        match message {
            Message::Sensor(s) => {
                assert_eq!(floats(&line["values"]), s.data, "{what}");
                assert_eq!(line["unit"], s.unit, "{what}");
            }
            Message::Status(s) => {
                assert_eq!(line["code"], s.code, "{what}");
                assert_eq!(line["subcode"], s.subcode, "{what}");
                assert_eq!(line["error_name"], s.error_name.as_str(), "{what}");
                assert_eq!(line["message"], s.message.as_str(), "{what}");
            }
            Message::Position(p) => {
                assert_eq!(singles(&line["position"]), p.position, "{what}");
                assert_eq!(singles(&line["quaternion"]), p.quaternion, "{what}");
            }
            Message::Transform(t) => assert_eq!(singles(&line["values"]), t.values, "{what}"),
            Message::String { encoding, text } => {
                assert_eq!(line["encoding"], *encoding, "{what}");
                assert_eq!(line["text"], text.as_str(), "{what}");
            }
            Message::Point(points) => {
                let p = &points[0];
                let theirs = &line["points"][0];
                assert_eq!(theirs["name"], p.name.as_str(), "{what}");
                assert_eq!(theirs["group"], p.group.as_str(), "{what}");
                assert_eq!(theirs["owner"], p.owner.as_str(), "{what}");
                assert_eq!(singles(&theirs["position"]), p.position, "{what}");
                assert_eq!(
                    theirs["radius"].as_f64().unwrap() as f32,
                    p.radius,
                    "{what}"
                );
                let rgba: Vec<u8> = floats(&theirs["rgba"]).iter().map(|c| *c as u8).collect();
                assert_eq!(rgba, p.rgba, "{what}");
            }
            Message::Image(img) => {
                assert_eq!(floats(&line["size"]), [5.0, 2.0, 1.0], "{what}");
                assert_eq!(floats(&line["spacing"]), [0.5, 0.5, 1.0], "{what}");
                let data: Vec<f64> = img.data.iter().map(|v| f64::from(*v)).collect();
                assert_eq!(floats(&line["data"]), data, "{what}");
            }
            Message::Other { .. } => unreachable!(),
        }
    }
}
