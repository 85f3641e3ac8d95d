//! CBOR encoding of samples and control messages.
//!
//! Payloads are plain `ciborium` CBOR of the serde types: structs as maps
//! with field names (so unknown fields can be skipped by older readers) and
//! binary fields as byte strings. Decoding never panics, whatever the bytes:
//! it returns [`Error::Malformed`] instead (see the fuzz test in
//! `tests/decode_fuzz.rs`).

use serde::{de::DeserializeOwned, Serialize};

use crate::messages::{
    AgentInfo, ArmState, AudioChunk, ClockOffset, Embedding, Event, Image, Message, SimTick,
    TrialFeatures, TrialPredictions,
};
use crate::{Error, Sample};

/// The Zenoh encoding of every pwf payload; the schema name is its suffix.
pub const ENCODING: &str = "application/cbor";

/// Encodes any serialisable value (a [`Sample`], a command) as CBOR.
pub fn encode<T: Serialize>(value: &T) -> Vec<u8> {
    encode_with_capacity(value, 128)
}

/// Encodes into a buffer of `capacity` bytes: publishers of large samples
/// pass the previous sample's size, so a 1 MiB image is not copied through
/// a chain of doubling reallocations.
pub fn encode_with_capacity<T: Serialize>(value: &T, capacity: usize) -> Vec<u8> {
    let mut out = Vec::with_capacity(capacity);
    ciborium::into_writer(value, &mut out).expect("writing CBOR into a Vec cannot fail");
    out
}

/// Decodes a sample of a known type.
pub fn decode<T: Message>(bytes: &[u8]) -> Result<Sample<T>, Error> {
    decode_value(bytes, T::TYPE_NAME)
}

/// Decodes a bare control message (a command or reply), not a sample.
pub fn decode_message<T: Message>(bytes: &[u8]) -> Result<T, Error> {
    decode_value(bytes, T::TYPE_NAME)
}

fn decode_value<V: DeserializeOwned>(bytes: &[u8], type_name: &'static str) -> Result<V, Error> {
    ciborium::from_reader(bytes).map_err(|e| Error::Malformed {
        type_name,
        reason: e.to_string(),
    })
}

/// The envelope of a sample of any type: `seq` and `t_ns`, its body
/// present but not kept.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Header {
    /// Per-stream sequence number.
    pub seq: u64,
    /// Capture time, ns since the UNIX epoch on the agent's clock.
    pub t_ns: i64,
}

/// The envelope of `bytes`, whatever the body's type: what a reader needs
/// of a sample whose type it does not know.
pub fn peek_header(bytes: &[u8]) -> Result<Header, Error> {
    #[derive(serde::Deserialize)]
    struct Envelope {
        seq: u64,
        t_ns: i64,
        // Present, of any type, and skipped.
        #[allow(dead_code)]
        body: serde::de::IgnoredAny,
    }
    let envelope: Envelope = decode_value(bytes, "pwf sample envelope")?;
    Ok(Header {
        seq: envelope.seq,
        t_ns: envelope.t_ns,
    })
}

/// The `seq` of a sample of any type, without keeping its body: what the
/// recorder needs of a sample it drops, to count it as missed.
pub fn peek_seq(bytes: &[u8]) -> Option<u64> {
    peek_header(bytes).ok().map(|h| h.seq)
}

/// A sample as far as this build can read it.
// Matched as soon as it is made: boxing the large variant would allocate
// for every sample a recorder takes, to shrink a value that lives briefly.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum Decoded {
    /// Of a type this build knows: the whole sample.
    Known(AnySample),
    /// Of a type (or major version) it does not know, from a third party's
    /// agent: its envelope, which is all pwf itself needs of it.
    Opaque(Header),
}

impl Decoded {
    /// The sample's sequence number.
    pub fn seq(&self) -> u64 {
        match self {
            Decoded::Known(sample) => sample.seq(),
            Decoded::Opaque(header) => header.seq,
        }
    }

    /// The sample's capture time, ns.
    pub fn t_ns(&self) -> i64 {
        match self {
            Decoded::Known(sample) => sample.t_ns(),
            Decoded::Opaque(header) => header.t_ns,
        }
    }
}

/// Decodes `bytes` of schema `schema` (`pwf.<Type>/<major>`): wholly if
/// this build knows the type, else its envelope alone. Undecodable bytes
/// are an error, an unknown type is not: any pwf message type is data.
pub fn decode_any(schema: &str, bytes: &[u8]) -> Result<Decoded, Error> {
    match AnySample::decode(schema, bytes) {
        Ok(sample) => Ok(Decoded::Known(sample)),
        Err(Error::UnknownType { .. } | Error::UnsupportedVersion { .. }) => {
            peek_header(bytes).map(Decoded::Opaque)
        }
        Err(other) => Err(other),
    }
}

/// The schema name inside a Zenoh encoding `application/cbor;pwf.<Type>/<major>`.
pub fn schema_of_encoding(encoding: &str) -> Result<&str, Error> {
    encoding
        .strip_prefix(ENCODING)
        .and_then(|rest| rest.strip_prefix(';'))
        .ok_or_else(|| Error::InvalidEncoding {
            encoding: encoding.to_owned(),
        })
}

/// Splits a schema name `pwf.<Type>/<major>` into its type and major version.
pub fn parse_schema_name(schema: &str) -> Result<(&str, u32), Error> {
    let invalid = || Error::InvalidSchemaName {
        schema: schema.to_owned(),
    };
    let rest = schema.strip_prefix("pwf.").ok_or_else(invalid)?;
    let (type_name, major) = rest.split_once('/').ok_or_else(invalid)?;
    if type_name.is_empty() || !type_name.bytes().all(|b| b.is_ascii_alphanumeric()) {
        return Err(invalid());
    }
    let major = major.parse().map_err(|_| invalid())?;
    Ok((type_name, major))
}

/// Checks that `schema` names type `T` at the major version this build reads.
pub fn check_schema<T: Message>(schema: &str) -> Result<(), Error> {
    let (type_name, major) = parse_schema_name(schema)?;
    if type_name != T::TYPE_NAME {
        return Err(Error::UnknownType {
            schema: schema.to_owned(),
        });
    }
    check_major(schema, major, T::MAJOR)
}

fn check_major(schema: &str, found: u32, supported: u32) -> Result<(), Error> {
    if found == supported {
        Ok(())
    } else {
        Err(Error::UnsupportedVersion {
            schema: schema.to_owned(),
            found,
            supported,
        })
    }
}

/// Declares [`AnySample`] over the sample types, so that the enum, its
/// `From` impls, the decoding by schema name and the header accessors all
/// come from one list: a new type is added in one place.
macro_rules! any_sample {
    ($($(#[doc = $doc:literal])* $ty:ident),* $(,)?) => {
        /// A sample of any data type, decoded by its schema name: what a
        /// recorder, `pwf tap` or replay sees when it does not know the
        /// stream in advance.
        #[derive(Debug, Clone, PartialEq)]
        pub enum AnySample {
            $($(#[doc = $doc])* $ty(Sample<$ty>),)*
        }

        // A typed sample is an `AnySample` of its type: what a writer that
        // builds samples hands to code that takes any.
        $(impl From<Sample<$ty>> for AnySample {
            fn from(sample: Sample<$ty>) -> Self {
                AnySample::$ty(sample)
            }
        })*

        impl AnySample {
            /// Decodes `bytes` as the sample type that `schema` names,
            /// rejecting an unknown type or major version.
            pub fn decode(schema: &str, bytes: &[u8]) -> Result<Self, Error> {
                let (type_name, major) = parse_schema_name(schema)?;
                match type_name {
                    $(<$ty as Message>::TYPE_NAME => {
                        check_major(schema, major, $ty::MAJOR)?;
                        Ok(AnySample::$ty(decode::<$ty>(bytes)?))
                    })*
                    _ => Err(Error::UnknownType { schema: schema.to_owned() }),
                }
            }

            /// The body's type name, e.g. `ArmState`.
            pub fn type_name(&self) -> &'static str {
                match self {
                    $(AnySample::$ty(_) => $ty::TYPE_NAME,)*
                }
            }

            fn header(&self) -> (u64, i64) {
                match self {
                    $(AnySample::$ty(s) => (s.seq, s.t_ns),)*
                }
            }
        }
    };
}

any_sample!(
    /// Arm proprioception.
    ArmState,
    /// A camera frame.
    Image,
    /// Microphone audio.
    AudioChunk,
    /// A conductor event.
    Event,
    /// A manifest.
    AgentInfo,
    /// The simulated rig clock.
    SimTick,
    /// One trial's features, from the analyzer.
    TrialFeatures,
    /// One image's embedding, from the analyzer.
    Embedding,
    /// One trial's predictions, from the analyzer.
    TrialPredictions,
    /// An agent's clock offset, measured by the recorder.
    ClockOffset,
);

impl AnySample {
    /// The envelope's sequence number.
    pub fn seq(&self) -> u64 {
        self.header().0
    }

    /// The envelope's capture time, ns since the UNIX epoch.
    pub fn t_ns(&self) -> i64 {
        self.header().1
    }

    /// A one-line human summary of the body, for `pwf tap`.
    pub fn summary(&self) -> String {
        match self {
            AnySample::ArmState(s) => {
                let p = s.body.ee_position_m;
                format!(
                    "ee=({:.4},{:.4},{:.4}) m  Fz={:.2} N  grip={:.1} mm {:.1} N",
                    p[0],
                    p[1],
                    p[2],
                    s.body.wrench[2],
                    s.body.gripper_width_m * 1e3,
                    s.body.gripper_force_n
                )
            }
            AnySample::Image(s) => format!(
                "{}x{} {:?} {} B frame={}",
                s.body.width,
                s.body.height,
                s.body.encoding,
                s.body.data.len(),
                s.body.frame_id
            ),
            AnySample::AudioChunk(s) => {
                let samples = s.body.samples_f32();
                let rms = (samples.iter().map(|x| x * x).sum::<f32>()
                    / samples.len().max(1) as f32)
                    .sqrt();
                format!(
                    "{} frames @ {} Hz x{} first={} rms={:.4}",
                    s.body.frames(),
                    s.body.sample_rate_hz,
                    s.body.channels,
                    s.body.first_frame,
                    rms
                )
            }
            AnySample::Event(s) => format!(
                "{:?} {} {}",
                s.body.kind,
                s.body.trial.as_ref().map_or("-", |t| t.id.as_str()),
                s.body.action.map_or(String::new(), |a| format!("{a:?}"))
            ),
            AnySample::AgentInfo(s) => format!("agent {} ({})", s.body.name, s.body.kind),
            AnySample::SimTick(s) => format!("rig clock → {}", s.body.until_ns),
            AnySample::TrialFeatures(s) => format!(
                "features {} z_f={} Δz={} w_g={} a_play={} missing={}",
                s.body.trial.id,
                millimetres(s.body.z_f_m),
                millimetres(s.body.delta_z_m),
                millimetres(s.body.w_g_m),
                s.body.a_play.as_ref().map_or(0, Vec::len),
                s.body.missing.len()
            ),
            AnySample::Embedding(s) => format!(
                "embedding {} of {} #{}: {} values, {:.1} ms",
                s.body.metric,
                s.body.camera,
                s.body.image_seq,
                s.body.values.len(),
                s.body.inference_ms
            ),
            AnySample::TrialPredictions(s) => {
                let answers: Vec<String> = s
                    .body
                    .predictions
                    .iter()
                    .map(|p| format!("{}={} ({:.2})", p.task, p.class, p.probability))
                    .collect();
                format!("predictions {} {}", s.body.trial.id, answers.join(" "))
            }
            AnySample::ClockOffset(s) => format!(
                "clock of {}: offset {:+.3} ms, round trip {:.3} ms",
                s.body.agent,
                s.body.offset_ns as f64 * 1e-6,
                s.body.rtt_ns as f64 * 1e-6
            ),
        }
    }
}

/// A length in metres as `12.34mm`, or `-` when missing.
fn millimetres(m: Option<f64>) -> String {
    m.map_or("-".into(), |m| format!("{:.2}mm", m * 1e3))
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_sample_of_a_type_this_build_does_not_know_is_its_envelope() {
        #[derive(serde::Serialize)]
        struct Wrench {
            force_n: [f64; 3],
        }
        let bytes = encode(&Sample {
            seq: 7,
            t_ns: 11,
            body: Wrench {
                force_n: [0.0, 0.0, 9.8],
            },
        });
        let opaque = decode_any("pwf.Wrench/1", &bytes).unwrap();
        assert_eq!((opaque.seq(), opaque.t_ns()), (7, 11));
        assert!(matches!(opaque, Decoded::Opaque(_)));
        // A known type at a major this build cannot read: its envelope too.
        assert!(matches!(
            decode_any("pwf.ArmState/9", &bytes),
            Ok(Decoded::Opaque(_))
        ));
        // Undecodable stays an error, and so does a name that is no schema.
        assert!(decode_any("pwf.Wrench/1", b"not cbor").is_err());
        assert!(decode_any("pwf.Wrench/1", &encode(&(1, 2))).is_err());
        assert!(decode_any("Wrench", &bytes).is_err());
    }

    use super::*;

    #[test]
    fn schema_names_parse_and_reject_garbage() {
        assert_eq!(
            parse_schema_name("pwf.ArmState/1").unwrap(),
            ("ArmState", 1)
        );
        for bad in [
            "ArmState/1",
            "pwf.ArmState",
            "pwf./1",
            "pwf.Arm State/1",
            "pwf.A/x",
        ] {
            assert!(parse_schema_name(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn unknown_major_version_is_a_clear_error() {
        let bytes = encode(&Sample {
            seq: 0,
            t_ns: 0,
            body: Event::run_start(),
        });
        let err = AnySample::decode("pwf.Event/2", &bytes)
            .unwrap_err()
            .to_string();
        assert!(err.contains("major version 2 is not supported"), "{err}");
        assert!(check_schema::<Event>("pwf.Event/1").is_ok());
        assert!(check_schema::<Event>("pwf.Image/1").is_err());
    }
}
