//! CDR, the encoding of DDS samples: a 4-byte encapsulation header (little- or big-endian
//! plain CDR), then the fields in order, each aligned to its own size from the payload's start.

use byteorder::{BigEndian, LittleEndian};

use crate::RosMessage;

/// The largest sample [`decode`] reads, bytes: above a 4096 × 4096 mono8 image (16 MiB) with
/// room to spare. A longer sample is refused before it is read.
pub const MAX_SAMPLE_BYTES: usize = 32 << 20;

/// Little-endian plain CDR, as ROS 2 writes.
const CDR_LE: [u8; 2] = [0x00, 0x01];
/// Big-endian plain CDR.
const CDR_BE: [u8; 2] = [0x00, 0x00];

/// Why a sample could not be encoded or decoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum CdrError {
    /// Shorter than the 4-byte encapsulation header.
    #[error("a CDR sample of {bytes} bytes has no encapsulation header (4 bytes)")]
    NoHeader {
        /// The sample's length.
        bytes: usize,
    },
    /// An encapsulation other than plain CDR (XCDR2, parameter lists).
    #[error(
        "encapsulation {kind:#06x} of a `{type_name}` sample is not plain CDR (0x0000 or 0x0001)"
    )]
    Encapsulation {
        /// The encapsulation identifier.
        kind: u16,
        /// The expected ROS type.
        type_name: String,
    },
    /// Longer than [`MAX_SAMPLE_BYTES`] (to decode, or once encoded).
    #[error("a `{type_name}` sample of {bytes} bytes is over the {MAX_SAMPLE_BYTES}-byte limit")]
    Oversized {
        /// The sample's length.
        bytes: usize,
        /// The expected ROS type.
        type_name: String,
    },
    /// The bytes do not hold the type (too short, a bad string or length, bytes left over).
    #[error("a {bytes}-byte sample is not a `{type_name}`: {why}")]
    Malformed {
        /// The sample's length.
        bytes: usize,
        /// The expected ROS type.
        type_name: String,
        /// What the decoder found.
        why: String,
    },
    /// The message could not be written (a field CDR cannot hold).
    #[error("a `{type_name}` message could not be encoded: {why}")]
    Encode {
        /// The ROS type.
        type_name: String,
        /// What the encoder found.
        why: String,
    },
}

/// A message as a DDS sample: the little-endian CDR encapsulation header `00 01 00 00`, then
/// its fields.
///
/// # Errors
/// [`CdrError::Encode`] when a field cannot be written, [`CdrError::Oversized`] for a sample
/// over [`MAX_SAMPLE_BYTES`].
///
/// # Example
/// ```
/// use steer_ros2::encode;
/// use steer_ros2::messages::std_msgs::Float64;
/// let bytes = encode(&Float64 { data: 1.0 })?;
/// assert_eq!(bytes, [0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0xf0, 0x3f]);
/// # Ok::<(), steer_ros2::CdrError>(())
/// ```
pub fn encode<M: RosMessage>(message: &M) -> Result<Vec<u8>, CdrError> {
    let payload = encode_payload(message)?;
    let mut sample = Vec::with_capacity(4 + payload.len());
    sample.extend_from_slice(&CDR_LE);
    sample.extend_from_slice(&[0, 0]);
    sample.extend_from_slice(&payload);
    Ok(sample)
}

/// A message from a DDS sample in plain CDR, either byte order. Up to three bytes of padding
/// may follow the fields (writers round samples to 4 bytes); more left over is an error.
///
/// # Errors
/// [`CdrError`]: no header, another encapsulation, over [`MAX_SAMPLE_BYTES`], or bytes that
/// are not the type.
///
/// # Example
/// ```
/// use steer_ros2::{decode, CdrError};
/// use steer_ros2::messages::std_msgs::Float64;
/// let sample = [0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0xf0, 0x3f];
/// assert_eq!(decode::<Float64>(&sample)?.data, 1.0);
/// assert!(matches!(decode::<Float64>(&sample[..8]), Err(CdrError::Malformed { .. })));
/// # Ok::<(), CdrError>(())
/// ```
pub fn decode<M: RosMessage>(sample: &[u8]) -> Result<M, CdrError> {
    let type_name = M::ros_type_name;
    if sample.len() > MAX_SAMPLE_BYTES {
        return Err(CdrError::Oversized {
            bytes: sample.len(),
            type_name: type_name(),
        });
    }
    let (header, payload) = match sample.split_first_chunk::<4>() {
        Some((header, payload)) => (header, payload),
        None => {
            return Err(CdrError::NoHeader {
                bytes: sample.len(),
            });
        }
    };
    let kind = [header[0], header[1]];
    let big_endian = if kind == CDR_LE {
        false
    } else if kind == CDR_BE {
        true
    } else {
        return Err(CdrError::Encapsulation {
            kind: u16::from_be_bytes(kind),
            type_name: type_name(),
        });
    };
    decode_payload(payload, big_endian, sample.len())
}

/// A message from a sample's fields (the bytes after the encapsulation header), in the byte
/// order the header named; `sample_len` is the whole sample's length, for errors and the limit.
pub(crate) fn decode_payload<M: RosMessage>(
    payload: &[u8],
    big_endian: bool,
    sample_len: usize,
) -> Result<M, CdrError> {
    let type_name = M::ros_type_name;
    if sample_len > MAX_SAMPLE_BYTES {
        return Err(CdrError::Oversized {
            bytes: sample_len,
            type_name: type_name(),
        });
    }
    let decoded = if big_endian {
        cdr_encoding::from_bytes::<M, BigEndian>(payload)
    } else {
        cdr_encoding::from_bytes::<M, LittleEndian>(payload)
    };
    let malformed = |why: String| CdrError::Malformed {
        bytes: sample_len,
        type_name: type_name(),
        why,
    };
    let (message, used) = decoded.map_err(|e| malformed(e.to_string()))?;
    let left = payload.len().saturating_sub(used);
    if left > 3 {
        return Err(malformed(format!("{left} bytes left after the message")));
    }
    Ok(message)
}

/// A message's fields in little-endian CDR, without the encapsulation header (which DDS
/// writes itself), refused as [`encode`] refuses.
pub(crate) fn encode_payload<M: RosMessage>(message: &M) -> Result<Vec<u8>, CdrError> {
    let payload =
        cdr_encoding::to_vec::<M, LittleEndian>(message).map_err(|e| CdrError::Encode {
            type_name: M::ros_type_name(),
            why: e.to_string(),
        })?;
    // CDR writes lengths as u32, and `decode` reads at most MAX_SAMPLE_BYTES: a longer sample
    // would be refused by the reader or hold a wrapped length
    if payload.len() + 4 > MAX_SAMPLE_BYTES {
        return Err(CdrError::Oversized {
            bytes: payload.len() + 4,
            type_name: M::ros_type_name(),
        });
    }
    Ok(payload)
}

#[cfg(test)]
mod tests {
    use super::{CdrError, MAX_SAMPLE_BYTES, decode, encode};
    use crate::messages::geometry_msgs::PoseStamped;
    use crate::messages::sensor_msgs::Image;
    use crate::messages::std_msgs::Float64;

    #[test]
    fn bad_samples_are_typed_errors() {
        assert!(matches!(
            decode::<Float64>(&[0, 1]),
            Err(CdrError::NoHeader { bytes: 2 })
        ));
        let xcdr2 = [0, 7, 0, 0, 0, 0, 0, 0, 0, 0, 0xf0, 0x3f];
        assert!(matches!(
            decode::<Float64>(&xcdr2),
            Err(CdrError::Encapsulation { kind: 7, .. })
        ));
        let mut long = encode(&Float64 { data: 2.0 }).unwrap_or_default();
        long.extend_from_slice(&[0; 8]);
        assert!(matches!(
            decode::<Float64>(&long),
            Err(CdrError::Malformed { .. })
        ));
        // a string whose length runs past the sample
        let mut pose = encode(&PoseStamped::default()).unwrap_or_default();
        pose[12] = 0xff;
        assert!(matches!(
            decode::<PoseStamped>(&pose),
            Err(CdrError::Malformed { .. })
        ));
        let huge = vec![0_u8; MAX_SAMPLE_BYTES + 1];
        assert!(matches!(
            decode::<Image>(&huge),
            Err(CdrError::Oversized { .. })
        ));
        let too_big = Image {
            data: vec![0; MAX_SAMPLE_BYTES],
            ..Image::default()
        };
        assert!(matches!(encode(&too_big), Err(CdrError::Oversized { .. })));
    }

    #[test]
    fn an_image_claiming_four_gigabytes_of_pixels_is_refused_without_allocating_them() {
        let mut image = encode(&Image::default()).unwrap_or_default();
        // the last field is the pixel count (u32), here 0: claim u32::MAX
        let at = image.len() - 4;
        image[at..].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(matches!(
            decode::<Image>(&image),
            Err(CdrError::Malformed { .. })
        ));
    }

    #[test]
    fn big_endian_samples_decode() {
        let sample = [0, 0, 0, 0, 0x3f, 0xf0, 0, 0, 0, 0, 0, 0];
        assert_eq!(
            decode::<Float64>(&sample).map(|m| m.data.to_bits()),
            Ok(1f64.to_bits())
        );
    }
}
