//! The wire codec: MessagePack with named fields (`rmp-serde`), the one entry point for
//! every message (`encode`/`decode`), strict on the way in.
//!
//! Decoding refuses, with an error that names the offending field:
//! - a `version` other than [`PROTOCOL_VERSION`] (said as such also when the other
//!   version's fields do not decode here, e.g. a field added or renamed),
//! - a missing or unknown field, or a value of the wrong type,
//! - an array of the wrong length (every joint vector has exactly 16 entries),
//! - a non-finite number where a finite one is required,
//! - bytes left over after the message.
//!
//! Zenoh encoding of these payloads: [`ENCODING`].

use serde::Serialize;
use serde::de::DeserializeOwned;

/// Version of the wire protocol. Every message carries it in its `version` field; a change
/// to any golden vector is a protocol change and bumps this number.
pub const PROTOCOL_VERSION: u16 = 1;

/// The Zenoh encoding string published with every payload.
pub const ENCODING: &str = "application/msgpack";

/// Why a payload was refused.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum CodecError {
    /// The bytes are not a well-formed message of the expected type.
    #[error("malformed {message}: field `{field}`: {reason}")]
    Malformed {
        /// Message type that was expected.
        message: &'static str,
        /// Path of the field where decoding failed (`.` for the message itself).
        field: String,
        /// What the decoder found wrong.
        reason: String,
    },
    /// The message was written by another protocol version.
    #[error(
        "{message}: protocol version {got}, this build speaks {expected}; run the same catchds release on both ends"
    )]
    Version {
        /// Message type.
        message: &'static str,
        /// Version this build speaks.
        expected: u16,
        /// Version found on the wire.
        got: u16,
    },
    /// A field has the wrong number of elements.
    #[error("{message}: field `{field}` has {got} elements, expected {expected}")]
    Length {
        /// Message type.
        message: &'static str,
        /// Offending field.
        field: &'static str,
        /// Required length.
        expected: usize,
        /// Length found.
        got: usize,
    },
    /// A number that must be finite is NaN or infinite.
    #[error("{message}: field `{field}` is not finite ({value})")]
    NonFinite {
        /// Message type.
        message: &'static str,
        /// Offending field, with its index for arrays (`q[3]`).
        field: String,
        /// The value found.
        value: f64,
    },
    /// A field holds a value outside its documented range.
    #[error("{message}: field `{field}`: {reason}")]
    Invalid {
        /// Message type.
        message: &'static str,
        /// Offending field.
        field: &'static str,
        /// What is wrong and what is allowed.
        reason: String,
    },
    /// The message decoded but bytes were left after it.
    #[error("{message}: {extra} trailing byte(s) after the message")]
    TrailingBytes {
        /// Message type.
        message: &'static str,
        /// Number of bytes left over.
        extra: usize,
    },
}

/// Implements [`Message`] for a message type named as its type, with a `version` field, and
/// the checks in the block: `message!(JointState, self => { finite(…, self.stamp_s) })`.
macro_rules! message {
    ($ty:ident, $this:ident => $checks:block) => {
        impl $crate::codec::Message for $ty {
            const NAME: &'static str = stringify!($ty);
            fn version(&self) -> u16 {
                self.version
            }
            fn validate(&$this) -> Result<(), $crate::codec::CodecError> $checks
        }
    };
}
pub(crate) use message;

/// A message of the catchds protocol: named, versioned and checkable after decoding.
pub trait Message: Serialize + DeserializeOwned {
    /// Type name used in error messages.
    const NAME: &'static str;
    /// The `version` field as decoded.
    fn version(&self) -> u16;
    /// Checks lengths, finiteness and ranges that serde's types cannot express.
    fn validate(&self) -> Result<(), CodecError>;
}

/// Encodes a message as MessagePack with named fields.
pub fn encode<M: Message>(message: &M) -> Vec<u8> {
    let mut out = Vec::with_capacity(256);
    encode_into(message, &mut out);
    out
}

/// Encodes a message into `out` (cleared first), reusing its allocation.
pub fn encode_into<M: Message>(message: &M, out: &mut Vec<u8>) {
    out.clear();
    let mut ser = rmp_serde::Serializer::new(&mut *out).with_struct_map();
    // Writing plain data (numbers, strings, arrays, maps) into a Vec cannot fail.
    if let Err(e) = message.serialize(&mut ser) {
        unreachable!("encoding {} into memory failed: {e}", M::NAME);
    }
}

/// Decodes and checks a message. See the module docs for what is refused.
pub fn decode<M: Message>(bytes: &[u8]) -> Result<M, CodecError> {
    // rmp-serde also reads a struct from an array of its fields in order; the wire has named
    // fields only, so anything but a map is refused before it is read.
    if !matches!(bytes.first(), Some(0x80..=0x8f | 0xde | 0xdf)) {
        return Err(CodecError::Malformed {
            message: M::NAME,
            field: ".".into(),
            reason: match bytes.first() {
                None => "empty payload; a message is a MessagePack map of named fields".into(),
                Some(b) => format!(
                    "not a MessagePack map of named fields (first byte {b:#04x}); array-form or bare values are refused"
                ),
            },
        });
    }
    let mut rest = bytes;
    let mut de = rmp_serde::Deserializer::new(&mut rest);
    let message: M = match serde_path_to_error::deserialize(&mut de) {
        Ok(m) => m,
        Err(e) => {
            // Another version's message may not decode as this one: say which it is.
            if let Some(got) = version_of(bytes).filter(|&v| v != PROTOCOL_VERSION) {
                return Err(version_error::<M>(got));
            }
            return Err(CodecError::Malformed {
                message: M::NAME,
                field: e.path().to_string(),
                reason: e.into_inner().to_string(),
            });
        }
    };
    if message.version() != PROTOCOL_VERSION {
        return Err(version_error::<M>(message.version()));
    }
    if !rest.is_empty() {
        return Err(CodecError::TrailingBytes {
            message: M::NAME,
            extra: rest.len(),
        });
    }
    message.validate()?;
    Ok(message)
}

fn version_error<M: Message>(got: u16) -> CodecError {
    CodecError::Version {
        message: M::NAME,
        expected: PROTOCOL_VERSION,
        got,
    }
}

/// The `version` field of a message map, whatever its other fields, if it has one.
fn version_of(bytes: &[u8]) -> Option<u16> {
    #[derive(serde::Deserialize)]
    struct Versioned {
        version: u16,
    }
    rmp_serde::from_slice::<Versioned>(bytes).ok().map(|v| v.version)
}

/// Requires `value` to be finite.
pub(crate) fn finite(message: &'static str, field: &'static str, value: f64) -> Result<(), CodecError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(CodecError::NonFinite {
            message,
            field: field.to_string(),
            value,
        })
    }
}

/// Requires every element of `values` to be finite.
pub(crate) fn all_finite(
    message: &'static str,
    field: &'static str,
    values: &[f64],
) -> Result<(), CodecError> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => Err(CodecError::NonFinite {
            message,
            field: format!("{field}[{i}]"),
            value: values[i],
        }),
    }
}

/// Requires `values` to have exactly `expected` elements.
pub(crate) fn length(
    message: &'static str,
    field: &'static str,
    values: &[f64],
    expected: usize,
) -> Result<(), CodecError> {
    if values.len() == expected {
        Ok(())
    } else {
        Err(CodecError::Length {
            message,
            field,
            expected,
            got: values.len(),
        })
    }
}
