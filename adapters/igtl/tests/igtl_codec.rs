//! The OpenIGTLink frame reader refuses what it must without losing the link: a body over the
//! limit is skipped without being allocated, a bad CRC or layout is consumed, the next frame is
//! read intact; the SENSOR and STATUS layouts match byte vectors written from the protocol's
//! tables; no byte string makes it panic.
#![expect(clippy::unwrap_used, reason = "helpers outside #[test]")]

use std::io::Write;
use std::time::Duration;

use proptest::prelude::*;
use steer_igtl::{
    Backoff, HEADER_SIZE, IgtlError, IgtlServer, Message, SensorData, Status, Timestamp, connect,
    crc64, read_frame, write_frame,
};

fn frame(kind: &str, device: &str, content: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    write_frame(
        &mut out,
        kind,
        device,
        Timestamp::from_seconds(1.0),
        content,
    )
    .unwrap();
    out
}

fn status_frame() -> Vec<u8> {
    frame(
        "STATUS",
        "Stage",
        &Message::Status(Status::ok("ready")).encode().unwrap(),
    )
}

/// A header announcing `size` body bytes (followed by that many zeros only when `send_body`).
fn announced(size: u64) -> Vec<u8> {
    let mut h = frame("IMAGE", "Huge", &[]);
    h[42..50].copy_from_slice(&size.to_be_bytes());
    h
}

#[test]
fn sensor_and_status_match_the_protocols_layout() {
    // SENSOR: larray u8, status u8, unit u64, then larray float64, big-endian
    let sensor = Message::Sensor(SensorData {
        status: 0,
        unit: 0x0102_0304_0506_0708,
        data: vec![1.0, -2.5],
    });
    let want: Vec<u8> = [
        &[2u8, 0][..],
        &[1, 2, 3, 4, 5, 6, 7, 8],
        &[0x3F, 0xF0, 0, 0, 0, 0, 0, 0],
        &[0xC0, 0x04, 0, 0, 0, 0, 0, 0],
    ]
    .concat();
    assert_eq!(sensor.encode().unwrap(), want);
    // STATUS: code u16, sub-code int64, error name char[20], message + NUL
    let status = Message::Status(Status {
        code: 2,
        subcode: -1,
        error_name: "Error".into(),
        message: "hot".into(),
    });
    let mut want = vec![0u8, 2, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF];
    want.extend_from_slice(b"Error");
    want.resize(30, 0);
    want.extend_from_slice(b"hot\0");
    assert_eq!(status.encode().unwrap(), want);
    // the header: version 1, names NUL-padded, time stamp, body size, CRC-64 of the body
    let f = frame("SENSOR", "Field", &sensor.encode().unwrap());
    assert_eq!(f.len(), HEADER_SIZE + 26);
    assert_eq!(&f[0..2], &[0, 1]);
    assert_eq!(&f[2..14], b"SENSOR\0\0\0\0\0\0");
    assert_eq!(&f[14..34], b"Field\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0");
    assert_eq!(&f[34..42], &[0, 0, 0, 1, 0, 0, 0, 0]);
    assert_eq!(&f[42..50], &26u64.to_be_bytes());
    assert_eq!(&f[50..58], &crc64(&f[58..]).to_be_bytes());
}

#[test]
fn an_oversized_body_is_skipped_and_the_next_frame_read() {
    let mut wire = announced(10_000);
    wire.extend(std::iter::repeat_n(0u8, 10_000));
    wire.extend(status_frame());
    let mut r = wire.as_slice();
    match read_frame(&mut r, 1024) {
        Err(IgtlError::TooLarge {
            size,
            limit,
            skipped,
            ..
        }) => assert_eq!((size, limit, skipped), (10_000, 1024, true)),
        other => panic!("{other:?}"),
    }
    let next = read_frame(&mut r, 1024).unwrap();
    assert_eq!(next.header.device, "Stage");
}

#[test]
fn a_hostile_size_is_refused_without_allocating_or_draining() {
    // 2⁶⁴ − 1 announced: refused at once, nothing allocated, nothing read past the header
    let mut wire = announced(u64::MAX);
    wire.extend(status_frame());
    let mut r = wire.as_slice();
    assert!(matches!(
        read_frame(&mut r, 1 << 20),
        Err(IgtlError::TooLarge { skipped: false, .. })
    ));
    assert_eq!(r.len(), status_frame().len());
}

#[test]
fn a_bad_crc_and_a_bad_layout_are_consumed_and_the_link_goes_on() {
    let mut bad_crc = status_frame();
    let last = bad_crc.len() - 1;
    bad_crc[last] ^= 0xFF;
    let bad_layout = frame("TRANSFORM", "Tip", &[0u8; 47]);
    let mut wire = bad_crc;
    wire.extend(&bad_layout);
    wire.extend(status_frame());
    let mut r = wire.as_slice();
    assert!(matches!(
        read_frame(&mut r, 1024),
        Err(IgtlError::Crc { .. })
    ));
    let f = read_frame(&mut r, 1024).unwrap();
    let err = Message::decode(&f.header.kind, &f.header.device, &f.content).unwrap_err();
    assert!(err.to_string().contains("47 content bytes"), "{err}");
    assert!(read_frame(&mut r, 1024).is_ok());
    assert!(matches!(read_frame(&mut r, 1024), Err(IgtlError::Closed)));
}

#[test]
fn a_truncated_frame_is_an_error_not_a_hang() {
    let wire = status_frame();
    for cut in [10, HEADER_SIZE, HEADER_SIZE + 5] {
        let mut r = &wire[..cut];
        assert!(
            matches!(read_frame(&mut r, 1024), Err(IgtlError::Io(_))),
            "cut {cut}"
        );
    }
}

#[test]
fn over_a_socket_the_connection_survives_refused_frames() {
    let server = IgtlServer::bind("127.0.0.1:0").unwrap();
    let addr = server.local_addr().unwrap();
    let sender = std::thread::spawn(move || {
        let mut s = std::net::TcpStream::connect(addr).unwrap();
        let mut big = announced(2 << 20);
        big.resize(big.len() + (2 << 20), 7);
        s.write_all(&big).unwrap();
        s.write_all(&frame("TRANSFORM", "Tip", &[1, 2, 3])).unwrap();
        s.write_all(&status_frame()).unwrap();
        // then a size it will not drain: the link is closed
        let _ = s.write_all(&announced(1 << 40));
    });
    let mut conn = server.accept().unwrap();
    conn.set_body_limit(1 << 20).unwrap();
    conn.set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    assert!(matches!(
        conn.receive(),
        Err(IgtlError::TooLarge { skipped: true, .. })
    ));
    assert!(matches!(conn.receive(), Err(IgtlError::Malformed { .. })));
    assert_eq!(
        conn.receive().unwrap().message,
        Message::Status(Status::ok("ready"))
    );
    assert!(matches!(
        conn.receive(),
        Err(IgtlError::TooLarge { skipped: false, .. })
    ));
    sender.join().unwrap();
    assert!(conn.receive().is_err());
}

#[test]
fn connecting_backs_off_until_the_server_appears() {
    let probe = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = probe.local_addr().unwrap();
    drop(probe);
    let late = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(150));
        let server = IgtlServer::bind(addr).unwrap();
        let _conn = server.accept().unwrap();
    });
    let backoff = Backoff {
        initial: Duration::from_millis(20),
        max: Duration::from_millis(100),
        attempts: 20,
    };
    assert!(connect(addr, &backoff).is_ok());
    late.join().unwrap();
    let refused = Backoff {
        attempts: 2,
        ..backoff
    };
    assert!(matches!(connect(addr, &refused), Err(IgtlError::Io(_))));
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 512,
        // seeded: the same cases every run
        rng_seed: proptest::test_runner::RngSeed::Fixed(1),
        ..ProptestConfig::default()
    })]
    /// No byte string panics the reader or the decoders.
    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
        let mut r = bytes.as_slice();
        let _ = read_frame(&mut r, 256);
        for kind in ["TRANSFORM", "POSITION", "POINT", "STATUS", "STRING", "SENSOR", "IMAGE"] {
            let _ = Message::decode(kind, "fuzz", &bytes);
        }
    }

    /// Every decoded frame re-encodes to the same bytes.
    #[test]
    fn sensor_frames_round_trip(values in proptest::collection::vec(-1e6f64..1e6, 0..255), unit in any::<u64>()) {
        let m = Message::Sensor(SensorData { status: 0, unit, data: values });
        let wire = frame("SENSOR", "Field", &m.encode().unwrap());
        let f = read_frame(&mut wire.as_slice(), 1 << 16).unwrap();
        prop_assert_eq!(Message::decode("SENSOR", "Field", &f.content).unwrap(), m);
    }
}

#[test]
fn a_read_timeout_inside_a_frame_loses_nothing() {
    let server = IgtlServer::bind("127.0.0.1:0").unwrap();
    let addr = server.local_addr().unwrap();
    let wire = status_frame();
    let (first, rest) = wire.split_at(20);
    let (first, rest) = (first.to_vec(), rest.to_vec());
    let sender = std::thread::spawn(move || {
        let mut s = std::net::TcpStream::connect(addr).unwrap();
        s.write_all(&first).unwrap();
        std::thread::sleep(Duration::from_millis(150));
        s.write_all(&rest).unwrap();
        std::thread::sleep(Duration::from_millis(50));
    });
    let mut conn = server.accept().unwrap();
    conn.set_read_timeout(Some(Duration::from_millis(30)))
        .unwrap();
    // the first 20 bytes arrive, then the timeout: an I/O timeout, the bytes kept
    assert!(matches!(conn.receive(), Err(IgtlError::Io(_))));
    conn.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    assert_eq!(
        conn.receive().unwrap().message,
        Message::Status(Status::ok("ready"))
    );
    sender.join().unwrap();
}
