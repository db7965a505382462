//! The 58-byte header, time stamps, and reading and writing whole frames with a size limit.

use std::io::{Read, Write};

use super::crc::crc64;
use super::error::IgtlError;

/// Header size, bytes.
pub const HEADER_SIZE: usize = 58;
/// The default limit on a frame's body, bytes (16 MiB: a 2048 × 2048 × 4-byte image).
pub const DEFAULT_BODY_LIMIT: u64 = 16 << 20;
/// The largest body limit, bytes (1 GiB): a larger limit is refused by
/// [`crate::IgtlConnection::set_body_limit`] and read as this one by [`read_frame`].
pub const MAX_BODY_LIMIT: u64 = 1 << 30;
/// Bodies up to this many times the limit are skipped; larger ones end the link.
pub(crate) const SKIP_FACTOR: u64 = 16;

/// An OpenIGTLink time stamp: whole seconds and a 32-bit binary fraction (protocol version 2).
///
/// # Example
/// ```
/// use steer_igtl::Timestamp;
/// let t = Timestamp::from_seconds(12.25);
/// assert_eq!((t.seconds, t.fraction), (12, 0x4000_0000));
/// assert!((t.to_seconds() - 12.25).abs() < 1e-9);
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Timestamp {
    /// Whole seconds.
    pub seconds: u32,
    /// Fraction of a second in units of 2⁻³².
    pub fraction: u32,
}

impl Timestamp {
    /// From seconds (clamped to the field's range: negative and NaN times give 0; the stamp
    /// carries no time zone or epoch).
    pub fn from_seconds(t: f64) -> Self {
        if !(t.is_finite() && t > 0.0) {
            return Self::default();
        }
        let mut whole = t.floor();
        let mut nanos = ((t - whole) * 1e9).round();
        if nanos >= 1e9 {
            // 59.99999999999 s is 60 s to the nanosecond, not 59.999999999 s
            whole += 1.0;
            nanos = 0.0;
        }
        if whole > f64::from(u32::MAX) {
            return Self {
                seconds: u32::MAX,
                fraction: nanos_to_fraction(999_999_999),
            };
        }
        Self {
            seconds: whole as u32,
            fraction: nanos_to_fraction(nanos as u32),
        }
    }

    /// Seconds, with the fraction read to the nanosecond as the reference library does.
    pub fn to_seconds(self) -> f64 {
        f64::from(self.seconds) + f64::from(fraction_to_nanos(self.fraction)) * 1e-9
    }

    /// The header's 64 bits: seconds high, fraction low (the order of time).
    pub(crate) fn to_bits(self) -> u64 {
        (u64::from(self.seconds) << 32) | u64::from(self.fraction)
    }

    /// From the header's 64 bits.
    pub(crate) fn from_bits(bits: u64) -> Self {
        Self {
            seconds: (bits >> 32) as u32,
            fraction: bits as u32,
        }
    }
}

/// The reference library's nanosecond → fraction conversion (bit by bit, as `igtl_util.c`).
fn nanos_to_fraction(mut nanos: u32) -> u32 {
    let (mut base, mut mask, mut r) = (1_000_000_000u32, 0x8000_0000u32, 0u32);
    while mask != 0 {
        base = (base + 1) >> 1;
        if nanos >= base {
            r |= mask;
            nanos -= base;
        }
        mask >>= 1;
    }
    r
}

fn fraction_to_nanos(fraction: u32) -> u32 {
    let (mut base, mut mask, mut r) = (1_000_000_000u32, 0x8000_0000u32, 0u32);
    while mask != 0 {
        base = (base + 1) >> 1;
        if fraction & mask != 0 {
            r += base;
        }
        mask >>= 1;
    }
    r
}

/// A frame's header.
///
/// # Example
/// ```
/// use steer_igtl::{read_frame, write_frame, Timestamp};
/// let mut wire = Vec::new();
/// write_frame(&mut wire, "STRING", "Note", Timestamp::from_seconds(3.5), &[0, 3, 0, 2, b'h', b'i'])?;
/// let h = read_frame(&mut wire.as_slice(), 1024)?.header;
/// assert_eq!((h.version, h.body_size), (1, 6));
/// assert!((h.timestamp.to_seconds() - 3.5).abs() < 1e-9);
/// # Ok::<(), steer_igtl::IgtlError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Header {
    /// Header version: 1 (protocol 1 and 2) or 2 (protocol 3, extended header).
    pub version: u16,
    /// Message type, e.g. `TRANSFORM`.
    pub kind: String,
    /// Device name.
    pub device: String,
    /// Time stamp.
    pub timestamp: Timestamp,
    /// Body size, bytes.
    pub body_size: u64,
    /// CRC-64 of the body.
    pub crc: u64,
}

/// One received frame: its header, the message content (the body without a version-2 extended
/// header and metadata) and the metadata's key/value pairs.
///
/// # Example
/// ```
/// use steer_igtl::{read_frame, write_frame, Timestamp};
/// let mut wire = Vec::new();
/// write_frame(&mut wire, "STRING", "Note", Timestamp::default(), &[0, 3, 0, 2, b'h', b'i'])?;
/// let f = read_frame(&mut wire.as_slice(), 1024)?;
/// assert_eq!(f.content, [0, 3, 0, 2, b'h', b'i']);
/// assert!(f.metadata.is_empty()); // a version-1 header has none
/// assert!(read_frame(&mut wire.as_slice(), 4).is_err()); // a body over the limit is refused
/// # Ok::<(), steer_igtl::IgtlError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// The header.
    pub header: Header,
    /// The message content.
    pub content: Vec<u8>,
    /// Version-2 metadata.
    pub metadata: Metadata,
}

fn text(field: &[u8], what: &str, kind: &str, device: &str) -> Result<String, IgtlError> {
    let end = field.iter().position(|b| *b == 0).unwrap_or(field.len());
    std::str::from_utf8(&field[..end])
        .map(str::to_string)
        .map_err(|_| IgtlError::Malformed {
            kind: kind.into(),
            device: device.into(),
            why: format!("{what} is not UTF-8"),
        })
}

fn put_text(out: &mut Vec<u8>, s: &str, width: usize) {
    let bytes = s.as_bytes();
    let n = bytes.len().min(width);
    out.extend_from_slice(&bytes[..n]);
    out.resize(out.len() + (width - n), 0);
}

pub(crate) fn be_u16(b: &[u8], at: usize) -> u16 {
    u16::from_be_bytes([b[at], b[at + 1]])
}

pub(crate) fn be_u32(b: &[u8], at: usize) -> u32 {
    u32::from_be_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

pub(crate) fn be_u64(b: &[u8], at: usize) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[at..at + 8]);
    u64::from_be_bytes(a)
}

/// Reads one frame. A body over `limit` bytes (at most [`MAX_BODY_LIMIT`]) is refused ([`IgtlError::TooLarge`]) and never
/// allocated: up to 16 times the limit it is read past in bounded chunks, so the stream is at
/// the next frame; beyond that it is not drained (the caller closes the link). A CRC mismatch
/// or a malformed extended header is refused after the body was read, the stream at the next
/// frame.
///
/// # Errors
/// [`IgtlError`]; [`IgtlError::Closed`] when the stream ends between frames.
///
/// # Example
/// ```
/// use steer_igtl::{read_frame, write_frame, Timestamp};
/// let mut wire = Vec::new();
/// write_frame(&mut wire, "STRING", "Note", Timestamp::from_seconds(3.5), &[0, 3, 0, 2, b'h', b'i'])?;
/// let f = read_frame(&mut wire.as_slice(), 1024)?;
/// assert_eq!((f.header.kind.as_str(), f.header.device.as_str()), ("STRING", "Note"));
/// assert_eq!(f.content, [0, 3, 0, 2, b'h', b'i']);
/// # Ok::<(), steer_igtl::IgtlError>(())
/// ```
pub fn read_frame<R: Read>(r: &mut R, limit: u64) -> Result<Frame, IgtlError> {
    let limit = limit.min(MAX_BODY_LIMIT);
    let mut h = [0u8; HEADER_SIZE];
    let mut got = 0;
    while got < HEADER_SIZE {
        match r.read(&mut h[got..]) {
            Ok(0) if got == 0 => return Err(IgtlError::Closed),
            Ok(0) => {
                return Err(IgtlError::Io(std::io::Error::new(
                    std::io::ErrorKind::UnexpectedEof,
                    format!("the stream ended {got} bytes into a header"),
                )));
            }
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(IgtlError::Io(e)),
        }
    }
    let kind = text(&h[2..14], "the type name", "header", "?")?;
    let device = text(&h[14..34], "the device name", &kind, "?")?;
    let header = Header {
        version: be_u16(&h, 0),
        timestamp: Timestamp::from_bits(be_u64(&h, 34)),
        body_size: be_u64(&h, 42),
        crc: be_u64(&h, 50),
        kind,
        device,
    };
    if header.body_size > limit {
        // skip a moderately large body so the link goes on; refuse to drain a huge one
        let skipped = header.body_size <= limit.saturating_mul(SKIP_FACTOR);
        if skipped {
            let n = std::io::copy(
                &mut Read::take(&mut *r, header.body_size),
                &mut std::io::sink(),
            )?;
            if n < header.body_size {
                return Err(IgtlError::Io(std::io::Error::new(
                    std::io::ErrorKind::UnexpectedEof,
                    format!(
                        "the stream ended {n} bytes into a {}-byte body",
                        header.body_size
                    ),
                )));
            }
        }
        return Err(IgtlError::TooLarge {
            device: header.device,
            size: header.body_size,
            limit,
            skipped,
        });
    }
    let mut body = vec![0u8; header.body_size as usize];
    r.read_exact(&mut body)?;
    let malformed = |why: String| IgtlError::Malformed {
        kind: header.kind.clone(),
        device: header.device.clone(),
        why,
    };
    if header.kind.is_empty() {
        return Err(malformed("empty message type".into()));
    }
    let computed = crc64(&body);
    if computed != header.crc {
        return Err(IgtlError::Crc {
            device: header.device,
            kind: header.kind,
            header: header.crc,
            computed,
        });
    }
    let (content, metadata) = if header.version >= 2 {
        split_extended(&body).map_err(malformed)?
    } else {
        (body, Vec::new())
    };
    Ok(Frame {
        header,
        content,
        metadata,
    })
}

/// Key/value pairs of a version-2 frame's metadata.
type Metadata = Vec<(String, String)>;

/// Splits a version-2 body into content and metadata.
fn split_extended(body: &[u8]) -> Result<(Vec<u8>, Metadata), String> {
    if body.len() < 12 {
        return Err(format!(
            "{} bytes cannot hold the 12-byte extended header",
            body.len()
        ));
    }
    let ext = usize::from(be_u16(body, 0));
    let meta_header = usize::from(be_u16(body, 2));
    let meta_size = be_u32(body, 4) as usize;
    let tail = meta_header.saturating_add(meta_size);
    if ext < 12 || ext.saturating_add(tail) > body.len() {
        return Err(format!(
            "extended header {ext} + metadata {tail} bytes exceed the body of {}",
            body.len()
        ));
    }
    let content = body[ext..body.len() - tail].to_vec();
    let meta = &body[body.len() - tail..];
    let mut metadata = Vec::new();
    if meta_header >= 2 {
        let count = usize::from(be_u16(meta, 0));
        if 2 + 8 * count > meta_header {
            return Err(format!(
                "{count} metadata entries do not fit {meta_header} bytes"
            ));
        }
        let mut at = meta_header;
        for i in 0..count {
            let key = usize::from(be_u16(meta, 2 + 8 * i));
            let value = be_u32(meta, 2 + 8 * i + 4) as usize;
            let end = at.saturating_add(key).saturating_add(value);
            if end > meta.len() {
                return Err(format!("metadata entry {i} runs past the body"));
            }
            let k = String::from_utf8_lossy(&meta[at..at + key]).into_owned();
            let v = String::from_utf8_lossy(&meta[at + key..end]).into_owned();
            metadata.push((k, v));
            at = end;
        }
    }
    Ok((content, metadata))
}

/// Writes one version-1 frame (the form every peer reads) with its CRC-64.
///
/// # Errors
/// [`IgtlError::Malformed`] for a type name over 12 or a device name over 20 bytes;
/// [`IgtlError::Io`].
pub fn write_frame<W: Write>(
    w: &mut W,
    kind: &str,
    device: &str,
    timestamp: Timestamp,
    content: &[u8],
) -> Result<(), IgtlError> {
    if kind.is_empty() || kind.len() > 12 || device.len() > 20 {
        return Err(IgtlError::Malformed {
            kind: kind.into(),
            device: device.into(),
            why: "the type name takes 1–12 bytes and the device name at most 20".into(),
        });
    }
    let mut out = Vec::with_capacity(HEADER_SIZE + content.len());
    out.extend_from_slice(&1u16.to_be_bytes());
    put_text(&mut out, kind, 12);
    put_text(&mut out, device, 20);
    out.extend_from_slice(&timestamp.to_bits().to_be_bytes());
    out.extend_from_slice(&(content.len() as u64).to_be_bytes());
    out.extend_from_slice(&crc64(content).to_be_bytes());
    out.extend_from_slice(content);
    w.write_all(&out)?;
    w.flush()?;
    Ok(())
}
