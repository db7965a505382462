//! The bridge between RustDDS and this crate's CDR rules: samples a DDS reader or writer
//! carries are encoded and decoded by [`crate::encode`]'s and [`crate::decode`]'s code, so a
//! malformed or oversized sample is refused with a [`CdrError`] and the limit
//! [`crate::MAX_SAMPLE_BYTES`] holds on the link as in the codec.

use std::marker::PhantomData;

use rustdds::RepresentationIdentifier;
use rustdds::bytes::Bytes;
use rustdds::no_key::{Decode, DefaultDecoder, DeserializerAdapter, SerializerAdapter};

use crate::RosMessage;
use crate::cdr::{CdrError, decode_payload, encode_payload};

/// The encodings a reader accepts: plain CDR in either byte order (ROS 2 writes little-endian).
const PLAIN_CDR: [RepresentationIdentifier; 2] = [
    RepresentationIdentifier::CDR_LE,
    RepresentationIdentifier::CDR_BE,
];

/// RustDDS's (de)serializer for a ROS message type `M`.
pub(crate) struct RosCdr<M>(PhantomData<M>);

impl<M: RosMessage> SerializerAdapter<M> for RosCdr<M> {
    type Error = CdrError;

    fn output_encoding() -> RepresentationIdentifier {
        RepresentationIdentifier::CDR_LE
    }

    fn to_bytes(value: &M) -> Result<Bytes, CdrError> {
        encode_payload(value).map(Bytes::from)
    }
}

impl<M: RosMessage> DeserializerAdapter<M> for RosCdr<M> {
    type Error = CdrError;
    type Decoded = M;

    fn supported_encodings() -> &'static [RepresentationIdentifier] {
        &PLAIN_CDR
    }

    fn transform_decoded(decoded: M) -> M {
        decoded
    }
}

impl<M: RosMessage> DefaultDecoder<M> for RosCdr<M> {
    type Decoder = RosCdrDecoder<M>;
    const DECODER: Self::Decoder = RosCdrDecoder(PhantomData);
}

/// Decodes one sample's fields (RustDDS has read the encapsulation header).
pub(crate) struct RosCdrDecoder<M>(PhantomData<M>);

impl<M> Clone for RosCdrDecoder<M> {
    fn clone(&self) -> Self {
        Self(PhantomData)
    }
}

impl<'de, M: RosMessage> Decode<'de, M> for RosCdrDecoder<M> {
    type Error = CdrError;

    fn decode_bytes(
        self,
        input_bytes: &'de [u8],
        encoding: RepresentationIdentifier,
    ) -> Result<M, CdrError> {
        let big_endian = encoding == RepresentationIdentifier::CDR_BE;
        decode_payload(input_bytes, big_endian, input_bytes.len().saturating_add(4))
    }
}
