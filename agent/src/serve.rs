//! Serving an agent's commands: `@cmd`, answered while the agent captures.
//!
//! The runtime answers `Status` itself, from the manifest's counters. For
//! an agent that takes goals ([`OnCommand::goals`]) it answers a goal asked
//! again, `Result`, and goals sent during an emergency stop from the goal
//! book ([`crate::goals`]), so that no goal runs twice; it hands the agent
//! a goal's first asking, `Cancel` and `Stop`. Everything else goes to the
//! agent's [`OnCommand`] handler, whose error is the reply's refusal. [`serve_free_running`] is the loop of an agent
//! that captures on its own clock (a device, a file); agents on the rig's
//! lock-step clock use [`crate::lockstep::serve_lock_step`] instead.

use std::future::Future;

use pwf_protocol::codec;
use pwf_protocol::keys::ControlKey;
use pwf_protocol::messages::{Command, CommandReply, GoalStatus, Message};
use zenoh::query::Query;

use crate::error::{chain, BoxError, Error, Result};
use crate::goals::Goals;
use crate::runtime::{shutdown_signal, Agent};

/// What an agent does with the commands of `@cmd` that the runtime does
/// not answer itself. Handlers are `Send`, and so are their futures, so an
/// agent may be served from any task of a multi-threaded runtime.
pub trait OnCommand: Send {
    /// Handles `command`; an error is the reply's refusal. A goal's reply
    /// says how it stands ([`CommandReply::of_goal`]): running, or over at
    /// once; a refusal is recorded as the goal's failure. By default every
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

    /// The agent's goal book, if it takes goals (skills, captures). An agent
    /// that moves must keep one: without it a command asked again would be
    /// carried out again.
    fn goals(&mut self) -> Option<&mut Goals> {
        None
    }

    /// Stops running goal `goal` where it is and records its end in the
    /// book (`Cancelled`). By default a goal cannot be cancelled.
    fn on_cancel(&mut self, goal: String) -> impl Future<Output = Result<(), BoxError>> + Send {
        async move { Err(format!("goal {goal} cannot be cancelled here").into()) }
    }

    /// Emergency stop: halts every motion at once and records the end of
    /// every running goal (`Stopped`); the runtime then takes no goal until
    /// `Resume`. It must return within
    /// [`STOP_ANSWER_WITHIN_MS`](pwf_protocol::messages::STOP_ANSWER_WITHIN_MS).
    /// By default nothing moves, and there is nothing to halt.
    fn on_stop(&mut self) -> impl Future<Output = Result<(), BoxError>> + Send {
        async { Ok(()) }
    }

    /// `Resume` after a stop or a fault: a robot whose error state must be
    /// cleared before it moves again (a reflex) clears it here, and only
    /// here, so that it recovers when its commander says so. An error
    /// leaves the agent stopped. By default there is nothing to clear.
    fn on_resume(&mut self) -> impl Future<Output = Result<(), BoxError>> + Send {
        async { Ok(()) }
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
        Ok(command) => answer(handler, command).await,
        Err(e) => CommandReply::refused(e.to_string()),
    };
    agent.reply(&query, ControlKey::Cmd, &reply).await
}

/// The reply to every command but `Status`.
async fn answer(handler: &mut impl OnCommand, command: Command) -> CommandReply {
    let refusal = |e: BoxError| CommandReply::refused(chain(e.as_ref()));
    match command {
        Command::Stop => match handler.on_stop().await {
            Ok(()) => {
                if let Some(goals) = handler.goals() {
                    goals.set_stopped(true);
                }
                CommandReply::done(pwf_protocol::time::now_ns())
            }
            Err(e) => refusal(e),
        },
        Command::Resume => match handler.on_resume().await {
            Ok(()) => {
                if let Some(goals) = handler.goals() {
                    goals.set_stopped(false);
                }
                CommandReply::done(pwf_protocol::time::now_ns())
            }
            Err(e) => refusal(e),
        },
        Command::Result { goal } => match handler.goals().map(|g| g.get(&goal).cloned()) {
            Some(Some(status)) => CommandReply::of_goal(status),
            Some(None) => CommandReply::refused(format!("no goal {goal} was given here")),
            None => CommandReply::refused("this agent takes no goals"),
        },
        Command::Cancel { goal } => {
            match handler.goals().map(|g| g.get(&goal).map(|s| s.state)) {
                Some(Some(state)) if !state.is_over() => {}
                Some(Some(_)) => return of_book(handler, &goal),
                Some(None) => {
                    return CommandReply::refused(format!("no goal {goal} was given here"))
                }
                None => return CommandReply::refused("this agent takes no goals"),
            }
            match handler.on_cancel(goal.clone()).await {
                Ok(()) => of_book(handler, &goal),
                Err(e) => refusal(e),
            }
        }
        command => {
            let Some(goal) = command.goal().map(str::to_owned) else {
                return handler.on_command(command).await.unwrap_or_else(refusal);
            };
            match handler.goals() {
                // An agent without a book answers every asking itself.
                None => return handler.on_command(command).await.unwrap_or_else(refusal),
                Some(goals) if goals.get(&goal).is_some() => return of_book(handler, &goal),
                Some(goals) if goals.is_stopped() => {
                    goals.record(GoalStatus::failed(&goal, "stopped: send Resume first"));
                    return of_book(handler, &goal);
                }
                Some(_) => {}
            }
            let reply = handler.on_command(command).await.unwrap_or_else(refusal);
            let status = match &reply.goal {
                Some(status) if status.goal == goal => status.clone(),
                _ if reply.ok => {
                    GoalStatus::failed(&goal, "the agent did not say how the goal stands")
                }
                _ => GoalStatus::failed(&goal, reply.detail.clone().unwrap_or_default()),
            };
            if let Some(goals) = handler.goals() {
                goals.record(status);
            }
            of_book(handler, &goal)
        }
    }
}

/// The reply for goal `goal` as the book has it.
fn of_book(handler: &mut impl OnCommand, goal: &str) -> CommandReply {
    match handler.goals().and_then(|g| g.get(goal).cloned()) {
        Some(status) => CommandReply::of_goal(status),
        None => CommandReply::refused(format!("no goal {goal} was given here")),
    }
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

/// Declares the `@cmd` of an agent whose own loop does not serve commands
/// (a conductor running its protocol, a player): answered from Zenoh's
/// callback, beside that loop, it takes `Stop`, calling `on_stop` at once,
/// and `Resume`; it refuses everything else. Every agent of a rig answers
/// an emergency stop.
pub async fn serve_stop_only(
    agent: &Agent,
    on_stop: impl Fn() + Send + Sync + 'static,
) -> Result<()> {
    let key = ControlKey::Cmd.key(agent.rig(), agent.name());
    let reply_key = key.clone();
    agent
        .session()
        .declare_queryable(&key)
        .callback(move |query| {
            let reply = match query_body::<Command>(&query) {
                Ok(Command::Stop) => {
                    on_stop();
                    CommandReply::done(pwf_protocol::time::now_ns())
                }
                Ok(Command::Resume) => CommandReply::done(pwf_protocol::time::now_ns()),
                Ok(other) => CommandReply::refused(format!(
                    "this agent takes only Stop and Resume, not {other:?}"
                )),
                Err(e) => CommandReply::refused(e.to_string()),
            };
            crate::runtime::reply_in_background(
                query,
                reply_key.clone(),
                codec::encode(&reply),
                crate::runtime::encoding_of::<CommandReply>(),
            );
        })
        .background()
        .await
        .map_err(Error::zenoh(format!("declaring {key}")))
}
