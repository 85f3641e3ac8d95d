/// Everything that can go wrong when naming keys or decoding payloads.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A rig, agent or stream name that is not a valid key chunk.
    #[error("invalid {what} name {name:?}: {why}")]
    InvalidName {
        what: &'static str,
        name: String,
        why: &'static str,
    },
    /// A key expression that is not part of pwf's key space.
    #[error("key {key:?} is not a pwf key: {why}")]
    InvalidKey { key: String, why: &'static str },
    /// A schema name that does not follow `pwf.<Type>/<major>`.
    #[error("schema {schema:?} is not a pwf schema name (expected pwf.<Type>/<major>)")]
    InvalidSchemaName { schema: String },
    /// A Zenoh encoding that is not `application/cbor;pwf.<Type>/<major>`.
    #[error("encoding {encoding:?} is not application/cbor;pwf.<Type>/<major>")]
    InvalidEncoding { encoding: String },
    /// A known type at a major version this build cannot read.
    #[error(
        "schema {schema:?}: major version {found} is not supported (this build reads {supported})"
    )]
    UnsupportedVersion {
        schema: String,
        found: u32,
        supported: u32,
    },
    /// A type name this build does not know.
    #[error("schema {schema:?}: unknown message type")]
    UnknownType { schema: String },
    /// Bytes that are not a CBOR sample of the expected type.
    #[error("cannot decode {type_name} sample: {reason}")]
    Malformed {
        type_name: &'static str,
        reason: String,
    },
}
