//! The message bodies steer speaks: TRANSFORM, POSITION, POINT, STATUS, STRING, SENSOR and IMAGE
//! (big-endian, as the protocol's pages and the reference library's `igtl_*.h` lay them out).

use super::error::IgtlError;
use super::wire::{be_u16, be_u32, be_u64};

/// A pose: the upper 3×4 of a homogeneous transform, column by column
/// (`R11 R21 R31 R12 R22 R32 R13 R23 R33 TX TY TZ`); translations in mm by 3D Slicer's convention.
///
/// # Example
/// ```
/// let t = steer_igtl::Transform::from_rotation_translation([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], [1.0, 2.0, 3.0]);
/// assert_eq!(t.translation(), [1.0, 2.0, 3.0]);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transform {
    /// The 12 values in wire order.
    pub values: [f32; 12],
}

impl Transform {
    /// From a rotation (rows) and a translation.
    pub fn from_rotation_translation(rotation: [[f64; 3]; 3], translation: [f64; 3]) -> Self {
        let mut values = [0f32; 12];
        for col in 0..3 {
            for row in 0..3 {
                values[3 * col + row] = rotation[row][col] as f32;
            }
            values[9 + col] = translation[col] as f32;
        }
        Self { values }
    }

    /// A pose at `p` whose third axis (a tool's axis) is `axis` (normalised; `z` when zero or
    /// not finite); the first two axes complete a right-handed frame.
    ///
    /// # Example
    /// ```
    /// let t = steer_igtl::Transform::from_position_axis([1.0, 2.0, 3.0], [0.0, 2.0, 0.0]);
    /// assert_eq!(t.axis(), [0.0, 1.0, 0.0]);
    /// ```
    pub fn from_position_axis(p: [f64; 3], axis: [f64; 3]) -> Self {
        Self::from_rotation_translation(frame_with_axis(axis), p)
    }

    /// The translation.
    pub fn translation(&self) -> [f64; 3] {
        [
            f64::from(self.values[9]),
            f64::from(self.values[10]),
            f64::from(self.values[11]),
        ]
    }

    /// The rotation's third column (a tool's axis).
    ///
    /// # Example
    /// ```
    /// let t = steer_igtl::Transform { values: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0] };
    /// assert_eq!(t.axis(), [0.0, 0.0, 1.0]);
    /// ```
    pub fn axis(&self) -> [f64; 3] {
        [
            f64::from(self.values[6]),
            f64::from(self.values[7]),
            f64::from(self.values[8]),
        ]
    }
}

/// A position and orientation quaternion `(x, y, z, w)`.
///
/// # Example
/// ```
/// let p = steer_igtl::Position { position: [1.0, 2.0, 3.0], quaternion: [0.0, 0.0, 0.0, 1.0] };
/// assert_eq!(p.quaternion[3], 1.0);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Position {
    /// Position.
    pub position: [f32; 3],
    /// Quaternion `(ox, oy, oz, w)`.
    pub quaternion: [f32; 4],
}

/// One point of a POINT message (136 bytes on the wire).
///
/// # Example
/// ```
/// let p = steer_igtl::PointElement { name: "target".into(), group: "Fiducial".into(), rgba: [255, 0, 0, 255], position: [1.0, 2.0, 3.0], radius: 1.5, owner: String::new() };
/// assert_eq!(p.name, "target");
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct PointElement {
    /// Name (≤ 64 bytes).
    pub name: String,
    /// Group, e.g. `Fiducial` (≤ 32 bytes).
    pub group: String,
    /// Colour.
    pub rgba: [u8; 4],
    /// Position.
    pub position: [f32; 3],
    /// Radius (0 allowed).
    pub radius: f32,
    /// The owning image's device name (≤ 20 bytes).
    pub owner: String,
}

/// A device status: code (1 = OK, 2 = generic error, …), device sub-code, error name, message.
///
/// # Example
/// ```
/// let s = steer_igtl::Status::ok("ready");
/// assert_eq!(s.code, 1);
/// ```
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Status {
    /// Status code.
    pub code: u16,
    /// Device-specific sub-code.
    pub subcode: i64,
    /// Error name (≤ 20 bytes).
    pub error_name: String,
    /// Free text.
    pub message: String,
}

impl Status {
    /// Code 1 (OK) with a message.
    pub fn ok(message: &str) -> Self {
        Self {
            code: 1,
            subcode: 0,
            error_name: "OK".into(),
            message: message.into(),
        }
    }

    /// Whether the code is 1 (OK).
    ///
    /// # Example
    /// ```
    /// assert!(steer_igtl::Status::ok("").is_ok());
    /// ```
    pub fn is_ok(&self) -> bool {
        self.code == 1
    }
}

/// A SENSOR reading: up to 255 values with a unit code and a status byte.
///
/// # Example
/// ```
/// let s = steer_igtl::SensorData { status: 0, unit: 0, data: vec![0.01, 0.02] };
/// assert_eq!(s.data.len(), 2);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct SensorData {
    /// Sensor status (reserved).
    pub status: u8,
    /// Unit (the protocol's 64-bit unit code; 0 = none).
    pub unit: u64,
    /// Values.
    pub data: Vec<f64>,
}

/// An IMAGE: the 72-byte image header and the voxels of the sub-volume, as sent.
///
/// # Example
/// ```
/// let img = steer_igtl::Image::grey8(2, 1, vec![10, 20]);
/// assert_eq!(img.size, [2, 1, 1]);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    /// Components per voxel.
    pub components: u8,
    /// Scalar type: 2 int8, 3 uint8, 4 int16, 5 uint16, 6 int32, 7 uint32, 10 float32, 11 float64.
    pub scalar_type: u8,
    /// Voxel byte order: big-endian when true.
    pub big_endian: bool,
    /// Coordinates: RAS when true, LPS otherwise.
    pub ras: bool,
    /// Volume size (i, j, k).
    pub size: [u16; 3],
    /// `tx ty tz sx sy sz nx ny nz px py pz`: spacing-scaled axes and the centre.
    pub matrix: [f32; 12],
    /// Sub-volume offset.
    pub sub_offset: [u16; 3],
    /// Sub-volume size.
    pub sub_size: [u16; 3],
    /// Voxels.
    pub data: Vec<u8>,
}

impl Image {
    /// A `width × height` 8-bit grey frame (unit spacing, LPS), row by row.
    pub fn grey8(width: u16, height: u16, data: Vec<u8>) -> Self {
        Self {
            components: 1,
            scalar_type: 3,
            big_endian: false,
            ras: false,
            size: [width, height, 1],
            matrix: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
            sub_offset: [0, 0, 0],
            sub_size: [width, height, 1],
            data,
        }
    }

    fn scalar_bytes(scalar_type: u8) -> Option<usize> {
        match scalar_type {
            2 | 3 => Some(1),
            4 | 5 => Some(2),
            6 | 7 | 10 => Some(4),
            11 => Some(8),
            _ => None,
        }
    }
}

/// A message steer sends or receives; any other type is kept as raw content.
///
/// # Example
/// ```
/// use steer_igtl::{Message, Status};
/// let m = Message::Status(Status::ok("ready"));
/// let content = m.encode()?;
/// assert_eq!(Message::decode("STATUS", "Stage", &content)?, m);
/// # Ok::<(), steer_igtl::IgtlError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub enum Message {
    /// TRANSFORM.
    Transform(Transform),
    /// POSITION.
    Position(Position),
    /// POINT (a list).
    Point(Vec<PointElement>),
    /// STATUS.
    Status(Status),
    /// STRING with its IANA character set (3 = US-ASCII, 106 = UTF-8).
    String {
        /// MIBenum of the encoding.
        encoding: u16,
        /// The text.
        text: String,
    },
    /// SENSOR.
    Sensor(SensorData),
    /// IMAGE.
    Image(Image),
    /// Any other type, undecoded.
    Other {
        /// The type name.
        kind: String,
        /// The content.
        content: Vec<u8>,
    },
}

fn f32s<const N: usize>(b: &[u8], at: usize) -> [f32; N] {
    std::array::from_fn(|i| f32::from_bits(be_u32(b, at + 4 * i)))
}

fn put_f32s(out: &mut Vec<u8>, v: &[f32]) {
    for x in v {
        out.extend_from_slice(&x.to_be_bytes());
    }
}

fn fixed(out: &mut Vec<u8>, s: &str, width: usize) -> Result<(), String> {
    if s.len() > width {
        return Err(format!("\"{s}\" is longer than its {width}-byte field"));
    }
    out.extend_from_slice(s.as_bytes());
    out.resize(out.len() + width - s.len(), 0);
    Ok(())
}

fn read_fixed(b: &[u8]) -> String {
    let end = b.iter().position(|c| *c == 0).unwrap_or(b.len());
    String::from_utf8_lossy(&b[..end]).into_owned()
}

const POINT_SIZE: usize = 136;
const IMAGE_HEADER: usize = 72;

impl Message {
    /// The protocol's type name.
    ///
    /// # Example
    /// ```
    /// assert_eq!(steer_igtl::Message::Status(steer_igtl::Status::ok("")).kind(), "STATUS");
    /// ```
    pub fn kind(&self) -> &str {
        match self {
            Self::Transform(_) => "TRANSFORM",
            Self::Position(_) => "POSITION",
            Self::Point(_) => "POINT",
            Self::Status(_) => "STATUS",
            Self::String { .. } => "STRING",
            Self::Sensor(_) => "SENSOR",
            Self::Image(_) => "IMAGE",
            Self::Other { kind, .. } => kind,
        }
    }

    /// The message's content bytes.
    ///
    /// # Errors
    /// [`IgtlError::Malformed`] for a text over its field, a string over 65 535 bytes, more than
    /// 255 sensor values, or image data of the wrong size.
    pub fn encode(&self) -> Result<Vec<u8>, IgtlError> {
        let mut out = Vec::new();
        let result = match self {
            Self::Transform(t) => {
                put_f32s(&mut out, &t.values);
                Ok(())
            }
            Self::Position(p) => {
                put_f32s(&mut out, &p.position);
                put_f32s(&mut out, &p.quaternion);
                Ok(())
            }
            Self::Point(points) => points.iter().try_for_each(|p| {
                fixed(&mut out, &p.name, 64)?;
                fixed(&mut out, &p.group, 32)?;
                out.extend_from_slice(&p.rgba);
                put_f32s(&mut out, &p.position);
                put_f32s(&mut out, &[p.radius]);
                fixed(&mut out, &p.owner, 20)
            }),
            Self::Status(s) => {
                out.extend_from_slice(&s.code.to_be_bytes());
                out.extend_from_slice(&s.subcode.to_be_bytes());
                fixed(&mut out, &s.error_name, 20).map(|()| {
                    out.extend_from_slice(s.message.as_bytes());
                    out.push(0);
                })
            }
            Self::String { encoding, text } => match u16::try_from(text.len()) {
                Ok(n) => {
                    out.extend_from_slice(&encoding.to_be_bytes());
                    out.extend_from_slice(&n.to_be_bytes());
                    out.extend_from_slice(text.as_bytes());
                    Ok(())
                }
                Err(_) => Err(format!("{} bytes of text (at most 65 535)", text.len())),
            },
            Self::Sensor(s) => match u8::try_from(s.data.len()) {
                Ok(n) => {
                    out.push(n);
                    out.push(s.status);
                    out.extend_from_slice(&s.unit.to_be_bytes());
                    for v in &s.data {
                        out.extend_from_slice(&v.to_be_bytes());
                    }
                    Ok(())
                }
                Err(_) => Err(format!("{} sensor values (at most 255)", s.data.len())),
            },
            Self::Image(img) => {
                let expected = image_bytes(img);
                if expected != Some(img.data.len()) {
                    Err(format!(
                        "{} data bytes for a {:?} sub-volume of scalar type {} × {} components",
                        img.data.len(),
                        img.sub_size,
                        img.scalar_type,
                        img.components
                    ))
                } else {
                    out.extend_from_slice(&1u16.to_be_bytes());
                    out.push(img.components);
                    out.push(img.scalar_type);
                    out.push(if img.big_endian { 1 } else { 2 });
                    out.push(if img.ras { 1 } else { 2 });
                    for v in img.size {
                        out.extend_from_slice(&v.to_be_bytes());
                    }
                    put_f32s(&mut out, &img.matrix);
                    for v in img.sub_offset.iter().chain(img.sub_size.iter()) {
                        out.extend_from_slice(&v.to_be_bytes());
                    }
                    out.extend_from_slice(&img.data);
                    Ok(())
                }
            }
            Self::Other { content, .. } => {
                out.extend_from_slice(content);
                Ok(())
            }
        };
        result.map(|()| out).map_err(|why| IgtlError::Malformed {
            kind: self.kind().into(),
            device: "(outgoing)".into(),
            why,
        })
    }

    /// Decodes `content` of type `kind` from `device`; unknown types come back as
    /// [`Message::Other`].
    ///
    /// # Errors
    /// [`IgtlError::Malformed`] when the content's size or fields break the type's layout.
    pub fn decode(kind: &str, device: &str, c: &[u8]) -> Result<Self, IgtlError> {
        let bad = |why: String| IgtlError::Malformed {
            kind: kind.into(),
            device: device.into(),
            why,
        };
        let need = |n: usize| {
            if c.len() == n {
                Ok(())
            } else {
                Err(bad(format!(
                    "{} content bytes, the layout needs {n}",
                    c.len()
                )))
            }
        };
        Ok(match kind {
            "TRANSFORM" => {
                need(48)?;
                Self::Transform(Transform { values: f32s(c, 0) })
            }
            "POSITION" => match c.len() {
                // position only, or with the quaternion's (x, y, z) and w = √(1 − |q|²), or whole
                12 => Self::Position(Position {
                    position: f32s(c, 0),
                    quaternion: [0.0, 0.0, 0.0, 1.0],
                }),
                24 => {
                    let q: [f32; 3] = f32s(c, 12);
                    let w = (1.0 - (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]))
                        .max(0.0)
                        .sqrt();
                    Self::Position(Position {
                        position: f32s(c, 0),
                        quaternion: [q[0], q[1], q[2], w],
                    })
                }
                28 => Self::Position(Position {
                    position: f32s(c, 0),
                    quaternion: f32s(c, 12),
                }),
                n => {
                    return Err(bad(format!(
                        "{n} content bytes, the layout needs 12, 24 or 28"
                    )));
                }
            },
            "POINT" => {
                if !c.len().is_multiple_of(POINT_SIZE) {
                    return Err(bad(format!(
                        "{} content bytes are not a whole number of {POINT_SIZE}-byte points",
                        c.len()
                    )));
                }
                Self::Point(
                    c.chunks_exact(POINT_SIZE)
                        .map(|p| PointElement {
                            name: read_fixed(&p[0..64]),
                            group: read_fixed(&p[64..96]),
                            rgba: [p[96], p[97], p[98], p[99]],
                            position: f32s(p, 100),
                            radius: f32::from_bits(be_u32(p, 112)),
                            owner: read_fixed(&p[116..136]),
                        })
                        .collect(),
                )
            }
            "STATUS" => {
                if c.len() < 30 {
                    return Err(bad(format!(
                        "{} content bytes, at least 30 needed",
                        c.len()
                    )));
                }
                Self::Status(Status {
                    code: be_u16(c, 0),
                    subcode: be_u64(c, 2) as i64,
                    error_name: read_fixed(&c[10..30]),
                    message: read_fixed(&c[30..]),
                })
            }
            "STRING" => {
                if c.len() < 4 {
                    return Err(bad(format!("{} content bytes, at least 4 needed", c.len())));
                }
                let n = usize::from(be_u16(c, 2));
                need(4 + n)?;
                let text = std::str::from_utf8(&c[4..])
                    .map_err(|_| bad("the text is not UTF-8".into()))?
                    .to_string();
                Self::String {
                    encoding: be_u16(c, 0),
                    text,
                }
            }
            "SENSOR" => {
                if c.len() < 10 {
                    return Err(bad(format!(
                        "{} content bytes, at least 10 needed",
                        c.len()
                    )));
                }
                let n = usize::from(c[0]);
                need(10 + 8 * n)?;
                Self::Sensor(SensorData {
                    status: c[1],
                    unit: be_u64(c, 2),
                    data: (0..n)
                        .map(|i| f64::from_bits(be_u64(c, 10 + 8 * i)))
                        .collect(),
                })
            }
            "IMAGE" => {
                if c.len() < IMAGE_HEADER {
                    return Err(bad(format!(
                        "{} content bytes, the image header alone takes {IMAGE_HEADER}",
                        c.len()
                    )));
                }
                let u16s = |at: usize| [be_u16(c, at), be_u16(c, at + 2), be_u16(c, at + 4)];
                let img = Image {
                    components: c[2],
                    scalar_type: c[3],
                    big_endian: c[4] == 1,
                    ras: c[5] == 1,
                    size: u16s(6),
                    matrix: f32s(c, 12),
                    sub_offset: u16s(60),
                    sub_size: u16s(66),
                    data: c[IMAGE_HEADER..].to_vec(),
                };
                match image_bytes(&img) {
                    Some(n) if n == img.data.len() => Self::Image(img),
                    Some(n) => {
                        return Err(bad(format!(
                            "{} voxel bytes, the header announces {n}",
                            img.data.len()
                        )));
                    }
                    None => {
                        return Err(bad(format!("unknown scalar type {}", img.scalar_type)));
                    }
                }
            }
            other => Self::Other {
                kind: other.into(),
                content: c.to_vec(),
            },
        })
    }
}

fn image_bytes(img: &Image) -> Option<usize> {
    let voxels = img
        .sub_size
        .iter()
        .try_fold(1usize, |n, s| n.checked_mul(usize::from(*s)))?;
    voxels
        .checked_mul(usize::from(img.components))?
        .checked_mul(Image::scalar_bytes(img.scalar_type)?)
}

/// A rotation (rows) whose third column is `h` (normalised; `z` when `h` is zero).
fn frame_with_axis(h: [f64; 3]) -> [[f64; 3]; 3] {
    let n = (h[0] * h[0] + h[1] * h[1] + h[2] * h[2]).sqrt();
    let z = if n > 0.0 && n.is_finite() {
        h.map(|v| v / n)
    } else {
        [0.0, 0.0, 1.0]
    };
    // any unit vector orthogonal to z, then y = z × x
    let seed = if z[0].abs() < 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    let d = seed[0] * z[0] + seed[1] * z[1] + seed[2] * z[2];
    let x0 = [seed[0] - d * z[0], seed[1] - d * z[1], seed[2] - d * z[2]];
    let xn = (x0[0] * x0[0] + x0[1] * x0[1] + x0[2] * x0[2]).sqrt();
    let x = x0.map(|v| v / xn);
    let y = [
        z[1] * x[2] - z[2] * x[1],
        z[2] * x[0] - z[0] * x[2],
        z[0] * x[1] - z[1] * x[0],
    ];
    [[x[0], y[0], z[0]], [x[1], y[1], z[1]], [x[2], y[2], z[2]]]
}
