//! CDR as ROS 2 puts it on the wire: a 4-byte encapsulation header, then
//! the message in plain CDR (XCDR1) of the byte order the header names.
//!
//! The header is `00 01 00 00` for little-endian and `00 00 00 00` for
//! big-endian; its last two bytes are options, which readers ignore (some
//! writers count trailing padding there). Alignment is measured from the
//! first byte after the header. The body goes through `cdr-encoding` by
//! serde; this module owns what that crate leaves to its caller: the
//! header, the byte order it names, and what is left over.
//!
//! Bad input is an error, never a panic or an allocation the input cannot
//! back: `cdr-encoding` checks every length against the bytes that remain
//! before it copies.

use byteorder::{BigEndian, LittleEndian};
use serde::de::DeserializeOwned;
use serde::Serialize;

/// The byte order of a CDR payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Endianness {
    /// `00 01` in the header: what every x86 and ARM ROS 2 node writes.
    Little,
    /// `00 00` in the header: allowed, and read like the other.
    Big,
}

/// Trailing bytes a reader accepts after a message: padding to the next
/// 8-byte boundary, which some DDS writers add.
pub const MAX_PADDING: usize = 7;

/// Why a payload is not a message of the expected type.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CdrError {
    /// Shorter than the 4-byte header.
    #[error("{0} bytes: shorter than the 4-byte CDR header")]
    NoHeader(usize),
    /// A representation other than plain CDR (parameter lists, XCDR2).
    #[error("CDR representation {0:02x}{1:02x} is not plain CDR (0000 or 0001)")]
    Representation(u8, u8),
    /// The body does not decode as the type (truncated, absurd lengths).
    #[error("not a {type_name}: {reason}")]
    Body {
        /// The ROS type expected.
        type_name: &'static str,
        /// What the decoder found.
        reason: String,
    },
    /// More bytes than the type and its padding: most likely another type.
    #[error("not a {type_name}: {extra} bytes after its end")]
    Trailing {
        /// The ROS type expected.
        type_name: &'static str,
        /// Bytes left over.
        extra: usize,
    },
}

/// Serializes `message` with its header, in `endianness`.
pub fn encode<T: Serialize>(message: &T, endianness: Endianness) -> Vec<u8> {
    let (header, body) = match endianness {
        Endianness::Little => (
            [0, 1, 0, 0],
            cdr_encoding::to_vec::<T, LittleEndian>(message),
        ),
        Endianness::Big => ([0, 0, 0, 0], cdr_encoding::to_vec::<T, BigEndian>(message)),
    };
    // Serializing plain structs of primitives, strings and sequences
    // cannot fail: only unknown-length sequences do, which serde's derive
    // never produces for Vec.
    let body = body.expect("a ROS message serializes to CDR");
    let mut out = Vec::with_capacity(4 + body.len());
    out.extend_from_slice(&header);
    out.extend_from_slice(&body);
    out
}

/// Deserializes a `type_name` message from `payload`, header included.
pub fn decode<T: DeserializeOwned>(payload: &[u8], type_name: &'static str) -> Result<T, CdrError> {
    if payload.len() < 4 {
        return Err(CdrError::NoHeader(payload.len()));
    }
    let body = &payload[4..];
    let decoded = match (payload[0], payload[1]) {
        (0, 1) => cdr_encoding::from_bytes::<T, LittleEndian>(body),
        (0, 0) => cdr_encoding::from_bytes::<T, BigEndian>(body),
        (a, b) => return Err(CdrError::Representation(a, b)),
    };
    let (message, used) = decoded.map_err(|e| CdrError::Body {
        type_name,
        reason: e.to_string(),
    })?;
    let extra = body.len() - used;
    if extra > MAX_PADDING {
        return Err(CdrError::Trailing { type_name, extra });
    }
    Ok(message)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::{CompressedImage, Header, JointState, RosMessage, StringMessage, Time};

    fn joint_state() -> JointState {
        JointState {
            header: Header {
                stamp: Time { sec: 1, nanosec: 2 },
                frame_id: "base".into(),
            },
            name: vec!["j1".into(), "j2".into()],
            position: vec![1.0, 2.0],
            velocity: vec![],
            effort: vec![0.5],
        }
    }

    fn unhex(text: &str) -> Vec<u8> {
        (0..text.len())
            .step_by(2)
            .map(|i| u8::from_str_radix(&text[i..i + 2], 16).unwrap())
            .collect()
    }

    /// rosbags 0.11.9's bytes for `joint_state()`: header, strings padded
    /// to 4, the f64s after 4 bytes of padding at body offset 44.
    const LE: &str = "00010000010000000200000005000000626173650000000002000000030000006a310000030000006a3200000200000000000000000000000000f03f00000000000000400000000001000000000000000000e03f";
    const BE: &str = "00000000000000010000000200000005626173650000000000000002000000036a310000000000036a32000000000002000000003ff0000000000000400000000000000000000000000000013fe0000000000000";

    #[test]
    fn both_byte_orders_match_rosbags() {
        assert_eq!(encode(&joint_state(), Endianness::Little), unhex(LE));
        assert_eq!(encode(&joint_state(), Endianness::Big), unhex(BE));
        for bytes in [LE, BE] {
            let back: JointState = decode(&unhex(bytes), JointState::TYPE).unwrap();
            assert_eq!(back, joint_state());
        }
    }

    #[test]
    fn bad_payloads_are_errors() {
        let good = unhex(LE);
        assert_eq!(
            decode::<JointState>(&good[..3], "x"),
            Err(CdrError::NoHeader(3))
        );
        let mut pl_cdr = good.clone();
        pl_cdr[1] = 3;
        assert_eq!(
            decode::<JointState>(&pl_cdr, "x"),
            Err(CdrError::Representation(0, 3))
        );
        // Truncated anywhere.
        for end in 4..good.len() {
            assert!(
                matches!(
                    decode::<JointState>(&good[..end], "x"),
                    Err(CdrError::Body { .. })
                ),
                "{end}"
            );
        }
        // Absurd lengths: the frame id's, the names', the positions'.
        for at in [12, 24, 44] {
            let mut absurd = good.clone();
            absurd[at..at + 4].copy_from_slice(&0xFFFF_FFF0u32.to_le_bytes());
            assert!(matches!(
                decode::<JointState>(&absurd, "x"),
                Err(CdrError::Body { .. })
            ));
        }
        // Padding is accepted; more is another type.
        let mut padded = good.clone();
        padded.extend_from_slice(&[0; MAX_PADDING]);
        assert!(decode::<JointState>(&padded, "x").is_ok());
        let string = encode(
            &StringMessage {
                data: "a".repeat(40),
            },
            Endianness::Little,
        );
        assert!(matches!(
            decode::<crate::msg::Time>(&string, Time::TYPE),
            // 4 + 41 bytes of string, 8 of them read as a Time.
            Err(CdrError::Trailing { extra: 37, .. })
        ));
        // A JointState read as a CompressedImage.
        assert!(decode::<CompressedImage>(&good, CompressedImage::TYPE).is_err());
    }
}
