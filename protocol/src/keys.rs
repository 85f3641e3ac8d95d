//! The key space, as typed builders and parsers.
//!
//! ```text
//! pwf/<rig>/<agent>/<stream>   samples            (StreamKey)
//! pwf/<rig>/events             conductor events   (events_key)
//! pwf/<rig>/clock              simulated rig clock
//! pwf/<rig>/<agent>/@info      queryable manifest  (ControlKey::Info)
//! pwf/<rig>/<agent>/@cmd       queryable commands  (ControlKey::Cmd)
//! pwf/<rig>/<agent>/@tick      lock-step clock queryable of simulated agents
//! pwf/<rig>/<agent>/@time      the agent's capture clock, for offsets (ControlKey::Time)
//! pwf/<rig>/@live/<agent>      liveliness token
//! ```
//!
//! Chunks that begin with `@` are verbatim in Zenoh 1.x, so `pwf/<rig>/**`
//! never matches control traffic: a recorder subscribed to the rig sees data
//! only. Names are validated here so that a typo fails at start-up with a
//! clear message instead of silently publishing where nobody listens.

use std::fmt;

use crate::Error;

/// Root chunk of every pwf key.
pub const ROOT: &str = "pwf";

/// The analyzer's agent name, which is also its key chunk.
const ANALYZER: &str = "analyzer";

/// Agent names that would collide with rig-level keys.
const RESERVED_AGENT_NAMES: &[&str] = &["events", "clock", ANALYZER];

/// A stream name: one valid chunk, or two for the analyzer's outputs.
fn validate_stream(agent: &str, stream: &str) -> Result<(), Error> {
    let chunks: Vec<&str> = stream.split('/').collect();
    let allowed = if agent == ANALYZER { 2 } else { 1 };
    if chunks.len() > allowed {
        return Err(Error::InvalidName {
            what: "stream",
            name: stream.to_owned(),
            why: "only the analyzer's outputs have a second chunk",
        });
    }
    chunks
        .into_iter()
        .try_for_each(|chunk| validate("stream", chunk))
}

fn validate(what: &'static str, name: &str) -> Result<(), Error> {
    let fail = |why| Error::InvalidName {
        what,
        name: name.to_owned(),
        why,
    };
    if name.is_empty() {
        return Err(fail("it is empty"));
    }
    if name.len() > 64 {
        return Err(fail("it is longer than 64 characters"));
    }
    if !name.as_bytes()[0].is_ascii_alphanumeric() {
        return Err(fail("it must start with a letter or digit"));
    }
    if !name
        .bytes()
        .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-' || b == b'_')
    {
        return Err(fail(
            "only lowercase letters, digits, '-' and '_' are allowed",
        ));
    }
    Ok(())
}

macro_rules! name_type {
    ($(#[$doc:meta])* $ty:ident) => {
        $(#[$doc])*
        #[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub struct $ty(String);

        impl $ty {
            /// Returns the name as it appears in keys.
            pub fn as_str(&self) -> &str {
                &self.0
            }
        }

        impl fmt::Display for $ty {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(&self.0)
            }
        }

        impl std::str::FromStr for $ty {
            type Err = Error;
            fn from_str(s: &str) -> Result<Self, Error> {
                Self::new(s)
            }
        }
    };
}

name_type!(
    /// A rig: one physical (or simulated) setup, the second chunk of every key.
    RigName
);
name_type!(
    /// An agent: one process with one Zenoh session (`arm`, `cam-overhead`, …).
    AgentName
);

impl RigName {
    /// Validates a rig name: lowercase letters, digits, `-` and `_`.
    pub fn new(name: &str) -> Result<Self, Error> {
        validate("rig", name)?;
        Ok(Self(name.to_owned()))
    }

    /// Every data key of this rig: what a recorder subscribes to.
    pub fn all_data(&self) -> String {
        format!("{ROOT}/{self}/**")
    }

    /// The conductor's trial and action events.
    pub fn events_key(&self) -> String {
        format!("{ROOT}/{self}/events")
    }

    /// The simulated rig clock, published by the conductor.
    pub fn clock_key(&self) -> String {
        format!("{ROOT}/{self}/clock")
    }

    /// Liveliness tokens of every agent of this rig.
    pub fn all_liveliness(&self) -> String {
        format!("{ROOT}/{self}/@live/*")
    }

    /// One control queryable (`@info`, `@cmd`, `@tick`) on every agent.
    pub fn all_control(&self, control: ControlKey) -> String {
        format!("{ROOT}/{self}/*/{}", control.chunk())
    }
}

impl AgentName {
    /// Validates an agent name; `events`, `clock` and `analyzer` are reserved.
    pub fn new(name: &str) -> Result<Self, Error> {
        validate("agent", name)?;
        if RESERVED_AGENT_NAMES.contains(&name) {
            return Err(Error::InvalidName {
                what: "agent",
                name: name.to_owned(),
                why: "it is reserved for rig-level keys",
            });
        }
        Ok(Self(name.to_owned()))
    }

    /// The analyzer's own name: reserved, so that only the analyzer
    /// publishes under `pwf/<rig>/analyzer/`.
    pub fn analyzer() -> Self {
        Self(ANALYZER.to_owned())
    }

    /// Validates the name of an agent to wait for, query or command: as
    /// [`AgentName::new`], but the analyzer's reserved name is accepted.
    pub fn lookup(name: &str) -> Result<Self, Error> {
        if name == ANALYZER {
            return Ok(Self::analyzer());
        }
        Self::new(name)
    }
}

/// The control queryables an agent can serve.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ControlKey {
    /// The agent's manifest ([`crate::messages::AgentInfo`]).
    Info,
    /// Commands: arm skills, captures.
    Cmd,
    /// Lock-step advance of the simulated rig clock.
    Tick,
    /// The agent's capture clock, read by NTP-style exchanges.
    Time,
}

impl ControlKey {
    fn chunk(self) -> &'static str {
        match self {
            ControlKey::Info => "@info",
            ControlKey::Cmd => "@cmd",
            ControlKey::Tick => "@tick",
            ControlKey::Time => "@time",
        }
    }

    /// The key of this control queryable on one agent.
    pub fn key(self, rig: &RigName, agent: &AgentName) -> String {
        format!("{ROOT}/{rig}/{agent}/{}", self.chunk())
    }
}

/// The liveliness token key of one agent.
pub fn liveliness_key(rig: &RigName, agent: &AgentName) -> String {
    format!("{ROOT}/{rig}/@live/{agent}")
}

/// `pwf/<rig>/<agent>/<stream>`: where one stream's samples are published.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct StreamKey {
    /// The rig the stream belongs to.
    pub rig: RigName,
    /// The publishing agent, or `analyzer` for analyzer outputs.
    pub agent: String,
    /// The stream within the agent (`state`, `color`, `audio`, …).
    pub stream: String,
}

impl StreamKey {
    /// Builds an agent's stream key, validating the stream name: one chunk,
    /// or for the analyzer `<output>/<part>` (its embeddings are published
    /// per modality, `embedding/<modality>`).
    pub fn new(rig: RigName, agent: AgentName, stream: &str) -> Result<Self, Error> {
        validate_stream(&agent.0, stream)?;
        Ok(Self {
            rig,
            agent: agent.0,
            stream: stream.to_owned(),
        })
    }

    /// Parses any data key of the key space, including `pwf/<rig>/events`
    /// and `pwf/<rig>/clock` (whose agent part is empty) and analyzer outputs.
    pub fn parse(key: &str) -> Result<Self, Error> {
        let fail = |why| Error::InvalidKey {
            key: key.to_owned(),
            why,
        };
        let mut chunks = key.split('/');
        if chunks.next() != Some(ROOT) {
            return Err(fail("it does not start with 'pwf/'"));
        }
        let rig = chunks.next().ok_or_else(|| fail("it has no rig"))?;
        let rig = RigName::new(rig).map_err(|_| fail("the rig name is invalid"))?;
        let rest: Vec<&str> = chunks.collect();
        let (agent, stream) = match rest.as_slice() {
            [single @ ("events" | "clock")] => (String::new(), (*single).to_owned()),
            [agent, stream @ ..] if !stream.is_empty() => {
                if *agent != ANALYZER {
                    validate("agent", agent).map_err(|_| fail("the agent name is invalid"))?;
                }
                let stream = stream.join("/");
                validate_stream(agent, &stream).map_err(|_| fail("the stream name is invalid"))?;
                ((*agent).to_owned(), stream)
            }
            _ => return Err(fail("expected pwf/<rig>/<agent>/<stream>")),
        };
        Ok(Self { rig, agent, stream })
    }

    /// The same stream on another rig, for replay with `--remap-rig`.
    pub fn with_rig(&self, rig: RigName) -> Self {
        Self {
            rig,
            ..self.clone()
        }
    }
}

impl fmt::Display for StreamKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.agent.is_empty() {
            write!(f, "{ROOT}/{}/{}", self.rig, self.stream)
        } else {
            write!(f, "{ROOT}/{}/{}/{}", self.rig, self.agent, self.stream)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stream_keys_round_trip_through_their_text() {
        for text in [
            "pwf/lab1/arm/state",
            "pwf/lab1/cam-overhead/color",
            "pwf/lab1/events",
            "pwf/lab1/clock",
            "pwf/lab1/analyzer/features",
            "pwf/lab1/analyzer/embedding/a_play",
        ] {
            assert_eq!(StreamKey::parse(text).unwrap().to_string(), text);
        }
    }

    #[test]
    fn bad_names_are_rejected_with_the_reason() {
        for bad in ["", "Lab1", "lab 1", "-x", "a/b", "a*", "é", &"x".repeat(65)] {
            let err = RigName::new(bad).unwrap_err().to_string();
            assert!(err.starts_with("invalid rig name"), "{err}");
        }
        let err = AgentName::new("events").unwrap_err().to_string();
        assert!(err.contains("reserved"), "{err}");
        assert!(AgentName::new("mic-board").is_ok());
    }

    #[test]
    fn keys_outside_the_key_space_are_rejected() {
        for bad in [
            "ros/lab1/arm/state",
            "pwf",
            "pwf/lab1",
            "pwf/lab1/arm",
            "pwf/lab1/arm/state/extra",
            "pwf/lab1/analyzer/embedding/a_play/extra",
            "pwf/lab1/analyzer/embedding/",
            "pwf/Lab1/arm/state",
            "pwf/lab1/@live/arm",
        ] {
            assert!(StreamKey::parse(bad).is_err(), "{bad} was accepted");
        }
    }

    #[test]
    fn control_keys_are_verbatim_chunks() {
        let rig = RigName::new("lab1").unwrap();
        let arm = AgentName::new("arm").unwrap();
        assert_eq!(ControlKey::Info.key(&rig, &arm), "pwf/lab1/arm/@info");
        assert_eq!(liveliness_key(&rig, &arm), "pwf/lab1/@live/arm");
        assert_eq!(rig.all_control(ControlKey::Tick), "pwf/lab1/*/@tick");
    }
}
