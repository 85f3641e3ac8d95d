//! What can go wrong for an agent, told apart so that a caller can act on
//! it: an agent that did not answer may be asked again, one that refused
//! must not be.

use std::error::Error as StdError;

/// An error from an agent's own code (a command or tick handler, a capture
/// loop): whatever it is, it becomes a refusal or ends the agent.
pub type BoxError = Box<dyn StdError + Send + Sync + 'static>;

/// What the SDK reports.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The connection options are wrong: an endpoint, a config file, an
    /// environment variable.
    #[error("{0}")]
    Options(String),
    /// The protocol refused: a name that is not a valid key chunk, a
    /// payload that is not pwf's envelope of the expected type.
    #[error(transparent)]
    Protocol(#[from] pwf_protocol::Error),
    /// A query that must carry a payload (a command, a tick) came without.
    #[error("query on {0} has no payload")]
    NoPayload(String),
    /// Zenoh failed at `what` (opening a session, declaring, publishing).
    #[error("{what}: {source}")]
    Zenoh {
        /// What was being done, naming the key.
        what: String,
        /// Zenoh's own error.
        #[source]
        source: zenoh::Error,
    },
    /// Nobody answered `key` in time: the agent is down, or unreachable.
    #[error("{agent} did not answer {key}: is it running?")]
    NoAnswer {
        /// Whom was asked.
        agent: String,
        /// What was asked.
        key: String,
    },
    /// The agent answered `key` with a Zenoh error reply.
    #[error("{agent} failed on {key}: {reason}")]
    Failed {
        /// Who failed.
        agent: String,
        /// What was asked.
        key: String,
        /// Its error reply.
        reason: String,
    },
    /// The agent answered, and refused: asking again would be refused too.
    #[error("{agent} refused: {reason}")]
    Refused {
        /// Who refused.
        agent: String,
        /// Why, in its words.
        reason: String,
    },
    /// An agent's own code failed (see [`BoxError`]).
    #[error("{}", chain(.0.as_ref()))]
    Agent(BoxError),
}

impl Error {
    /// A Zenoh failure at `what`.
    pub(crate) fn zenoh(what: impl Into<String>) -> impl FnOnce(zenoh::Error) -> Self {
        let what = what.into();
        move |source| Error::Zenoh { what, source }
    }
}

/// An error and its causes on one line, `outer: inner: …`: what a refusal
/// says, since it crosses the wire as text.
pub fn chain(error: &(dyn StdError + 'static)) -> String {
    let mut line = error.to_string();
    let mut source = error.source();
    while let Some(cause) = source {
        let text = cause.to_string();
        // Wrappers (anyhow's, for one) may repeat their cause in their own text.
        if !line.ends_with(&text) {
            line.push_str(": ");
            line.push_str(&text);
        }
        source = cause.source();
    }
    line
}

/// The SDK's results.
pub type Result<T, E = Error> = std::result::Result<T, E>;

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, thiserror::Error)]
    #[error("outer")]
    struct Outer(#[source] std::io::Error);

    #[test]
    fn a_refusal_carries_every_cause() {
        let error: BoxError = Box::new(Outer(std::io::Error::other("disk full")));
        assert_eq!(Error::Agent(error).to_string(), "outer: disk full");
    }
}
