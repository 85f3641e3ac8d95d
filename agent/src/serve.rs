//! Serving an agent's commands: `@cmd`, answered while the agent captures.
//!
//! The runtime answers `Status` itself, from the manifest's counters;
//! everything else goes to the agent's [`OnCommand`] handler, whose error
//! is the reply's refusal. [`serve_free_running`] is the loop of an agent
//! that captures on its own clock (a device, a file); agents on the rig's
//! lock-step clock use [`crate::lockstep::serve_lock_step`] instead.

use std::future::Future;

use pwf_protocol::codec;
use pwf_protocol::keys::ControlKey;
use pwf_protocol::messages::{Command, CommandReply, Message};
use zenoh::query::Query;

use crate::error::{chain, BoxError, Error, Result};
use crate::runtime::{shutdown_signal, Agent};

/// What an agent does with the commands of `@cmd` other than `Status`,
/// which the runtime answers itself. Handlers are `Send`, and so are their
/// futures, so an agent may be served from any task of a multi-threaded
/// runtime.
pub trait OnCommand: Send {
    /// Handles `command`; an error is the reply's refusal. By default every
    /// command is refused.
    fn on_command(
        &mut self,
        command: Command,
    ) -> impl Future<Output = Result<CommandReply, BoxError>> + Send {
        async move {
            Ok(CommandReply::refused(format!(
                "unsupported command {command:?}"
            )))
        }
    }
}

/// The commands of an agent that takes none but `Status`.
pub struct StatusOnly;

impl OnCommand for StatusOnly {}

/// Answers one query on `@cmd`: `Status` from the manifest, anything else
/// from `handler`, a bad payload or a failure as a refusal.
pub async fn answer_command(
    agent: &Agent,
    query: Query,
    handler: &mut impl OnCommand,
) -> Result<()> {
    let reply = match query_body::<Command>(&query) {
        Ok(Command::Status) => agent.status(),
        Ok(command) => handler
            .on_command(command)
            .await
            .unwrap_or_else(|e| CommandReply::refused(chain(e.as_ref()))),
        Err(e) => CommandReply::refused(e.to_string()),
    };
    agent.reply(&query, ControlKey::Cmd, &reply).await
}

/// Runs an agent that captures on its own clock (a device, a file) until
/// SIGINT/SIGTERM: announces it, serves `@cmd` with `handler`, and drives
/// `capture`, the loop that publishes. A capture that ends (a file played
/// to its end) leaves the agent up, answering `Status`, so the rig can
/// still count what it published; a capture that fails ends the agent.
pub async fn serve_free_running<E: Into<BoxError>>(
    agent: &Agent,
    capture: impl Future<Output = Result<(), E>>,
    handler: &mut impl OnCommand,
) -> Result<()> {
    let commands = agent.control(ControlKey::Cmd).await?;
    agent.announce().await?;
    let shutdown = shutdown_signal();
    tokio::pin!(shutdown, capture);
    let mut capturing = true;
    loop {
        tokio::select! {
            _ = &mut shutdown => return Ok(()),
            done = &mut capture, if capturing => {
                done.map_err(|e| Error::Agent(e.into()))?;
                tracing::info!("{}: capture finished; serving until stopped", agent.name());
                capturing = false;
            }
            query = commands.recv_async() => {
                let query = query.map_err(Error::zenoh("the @cmd queryable closed"))?;
                answer_command(agent, query, handler).await?;
            }
        }
    }
}

/// Decodes the payload of a control query as `T`.
pub fn query_body<T: Message>(query: &Query) -> Result<T> {
    let payload = query
        .payload()
        .ok_or_else(|| Error::NoPayload(query.key_expr().to_string()))?;
    Ok(codec::decode_message(&payload.to_bytes())?)
}
