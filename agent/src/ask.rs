//! Asking agents: a query to one agent's queryable (`@cmd`, `@info`,
//! `@time`), answered or not within a stated time, and who is up.
//!
//! What did not come back is told apart from what came back refused
//! ([`Error::NoAnswer`] and [`Error::Refused`]): only the first is worth
//! asking again.

use std::time::{Duration, Instant};

use pwf_protocol::codec;
use pwf_protocol::keys::{AgentName, ControlKey, RigName};
use pwf_protocol::messages::{Command, CommandReply};
use zenoh::bytes::Encoding;
use zenoh::Session;

use crate::error::{Error, Result};
use crate::runtime::encoding_of;

/// How long an agent may take to answer a tick or command, retries
/// included.
pub const ANSWER_TIMEOUT: Duration = Duration::from_secs(30);
/// Pause before asking again an agent that did not answer: its link or the
/// router may be coming back (a partition, a router restart). Ticks and
/// commands are idempotent, so asking twice is safe.
pub const RETRY_EVERY: Duration = Duration::from_millis(100);
/// Longest wait for one attempt's answer before asking again: an answer
/// lost on a link that stayed up is not waited for until the deadline.
const ATTEMPT_TIMEOUT: Duration = Duration::from_secs(5);

/// How long the next attempt may wait, given the overall deadline.
pub fn attempt_timeout(deadline: Instant) -> Duration {
    deadline
        .saturating_duration_since(Instant::now())
        .min(ATTEMPT_TIMEOUT)
}

/// Sends `command` to `agent`'s `@cmd` queryable and returns its reply. One
/// lost query or answer is not the end: the agent is asked again until
/// [`ANSWER_TIMEOUT`], so that a run survives a link that drops for a
/// moment; no answer by then is an error that names the agent.
pub async fn send_command_until_answered(
    session: &Session,
    rig: &RigName,
    agent: &AgentName,
    command: &Command,
) -> Result<CommandReply> {
    let key = ControlKey::Cmd.key(rig, agent);
    let request = (codec::encode(command), encoding_of::<Command>());
    let sample = ask_until_answered(session, agent, &key, Some(request)).await?;
    Ok(codec::decode_message(&sample.payload().to_bytes())?)
}

/// Like [`ask`], asking again every [`RETRY_EVERY`] until [`ANSWER_TIMEOUT`]
/// while nobody answers; an error reply is not asked again.
pub async fn ask_until_answered(
    session: &Session,
    agent: &AgentName,
    key: &str,
    request: Option<(Vec<u8>, Encoding)>,
) -> Result<zenoh::sample::Sample> {
    let deadline = Instant::now() + ANSWER_TIMEOUT;
    loop {
        match ask(
            session,
            agent,
            key,
            request.clone(),
            attempt_timeout(deadline),
        )
        .await
        {
            Ok(sample) => return Ok(sample),
            Err(e @ (Error::NoAnswer { .. } | Error::Zenoh { .. }))
                if Instant::now() + RETRY_EVERY < deadline =>
            {
                tracing::info!("asking {agent} again: {e}");
                tokio::time::sleep(RETRY_EVERY).await;
            }
            Err(e) => return Err(e),
        }
    }
}

/// Queries `agent`'s queryable `key` (with a payload and its encoding, if
/// given) and returns the first answer. No answer within `timeout` is an
/// error that names the agent.
pub async fn ask(
    session: &Session,
    agent: &AgentName,
    key: &str,
    request: Option<(Vec<u8>, Encoding)>,
    timeout: Duration,
) -> Result<zenoh::sample::Sample> {
    let mut get = session.get(key).timeout(timeout);
    if let Some((payload, encoding)) = request {
        get = get.payload(payload).encoding(encoding);
    }
    // No consolidation: the answer is handed over as it arrives (a clock
    // exchange times it), not held for the query's end.
    let replies = get
        .consolidation(zenoh::query::ConsolidationMode::None)
        .await
        .map_err(Error::zenoh(format!("querying {key}")))?;
    let reply = replies.recv_async().await.map_err(|_| Error::NoAnswer {
        agent: agent.to_string(),
        key: key.to_owned(),
    })?;
    reply.into_result().map_err(|e| {
        let reason = e
            .payload()
            .try_to_string()
            .map_or_else(|_| format!("{e:?}"), |s| s.into_owned());
        if reason == TIMED_OUT {
            // Nobody answered in time: a busy agent, worth asking again.
            Error::NoAnswer {
                agent: agent.to_string(),
                key: key.to_owned(),
            }
        } else {
            Error::Failed {
                agent: agent.to_string(),
                key: key.to_owned(),
                reason,
            }
        }
    })
}

/// The error reply Zenoh routes back when a query's time runs out before
/// its queryable answered.
const TIMED_OUT: &str = "Timeout";

/// Names of the agents of `rig` whose liveliness token is up now.
pub async fn live_agents(
    session: &Session,
    rig: &RigName,
) -> Result<std::collections::BTreeSet<String>> {
    let replies = session
        .liveliness()
        .get(rig.all_liveliness())
        .await
        .map_err(Error::zenoh(format!("liveliness query on rig {rig}")))?;
    let mut alive = std::collections::BTreeSet::new();
    while let Ok(reply) = replies.recv_async().await {
        if let Ok(sample) = reply.result() {
            if let Some(name) = sample.key_expr().as_str().rsplit('/').next() {
                alive.insert(name.to_owned());
            }
        }
    }
    Ok(alive)
}

/// What an emergency stop heard back from the rig's agents.
#[derive(Debug, Clone, Default)]
pub struct StopReport {
    /// Agents that halted, and how soon their answer came back.
    pub halted: std::collections::BTreeMap<String, Duration>,
    /// Agents that answered they could not, and why.
    pub refused: std::collections::BTreeMap<String, String>,
    /// Live agents that did not answer in time.
    pub silent: std::collections::BTreeSet<String>,
}

impl StopReport {
    /// Whether every live agent halted within
    /// [`STOP_ANSWER_WITHIN_MS`](pwf_protocol::messages::STOP_ANSWER_WITHIN_MS).
    pub fn all_halted_in_time(&self) -> bool {
        let within = Duration::from_millis(pwf_protocol::messages::STOP_ANSWER_WITHIN_MS);
        self.refused.is_empty()
            && self.silent.is_empty()
            && self.halted.values().all(|d| *d <= within)
    }
}

/// Sends `command` (`Stop` or `Resume`) to every agent of `rig` at once and
/// reports who answered, how soon, and which live agent did not answer
/// within `wait`.
pub async fn tell_every_agent(
    session: &Session,
    rig: &RigName,
    command: &Command,
    wait: Duration,
) -> Result<StopReport> {
    let alive = live_agents(session, rig).await?;
    let started = Instant::now();
    let replies = session
        .get(rig.all_control(ControlKey::Cmd))
        .payload(codec::encode(command))
        .encoding(encoding_of::<Command>())
        .target(zenoh::query::QueryTarget::All)
        .consolidation(zenoh::query::ConsolidationMode::None)
        .timeout(wait)
        .await
        .map_err(Error::zenoh(format!("sending {command:?} to rig {rig}")))?;
    let mut report = StopReport {
        silent: alive,
        ..StopReport::default()
    };
    while let Ok(reply) = replies.recv_async().await {
        let after = started.elapsed();
        let Ok(sample) = reply.result() else { continue };
        let Some(name) = sample.key_expr().as_str().split('/').nth(2) else {
            continue;
        };
        report.silent.remove(name);
        match codec::decode_message::<CommandReply>(&sample.payload().to_bytes()) {
            Ok(body) if body.ok => {
                report.halted.insert(name.to_owned(), after);
            }
            Ok(body) => {
                report
                    .refused
                    .insert(name.to_owned(), body.detail.unwrap_or_default());
            }
            Err(e) => {
                report.refused.insert(name.to_owned(), e.to_string());
            }
        }
    }
    Ok(report)
}
