//! `pwf-agent`: write a pwf agent, in or out of this repository.
//!
//! An agent is one process with one Zenoh session that joins a rig and
//! publishes timestamped samples. Whatever it senses, it is built the same
//! way, and that is what the recorder, `pwf rig up` and every tool judge it
//! by:
//!
//! - a **liveliness token** `pwf/<rig>/@live/<agent>`, declared once it
//!   serves everything below ([`Agent::announce`]);
//! - a **manifest** on `pwf/<rig>/<agent>/@info` ([`AgentInfo`]): each
//!   stream's key, schema name, JSON Schema, rate, whether it is lossless,
//!   and how many samples it has published;
//! - **`@cmd`**, which answers `Status` with the same counts and hands
//!   other commands to the agent ([`OnCommand`]). Commands to move are
//!   goals, with ids: a goal asked again is answered from its first
//!   execution, never carried out twice; `Cancel` stops one, and `Stop`
//!   halts every motion ([`goals`]);
//! - for a bridge, the **inputs** it receives from outside the fabric, with
//!   their own loss counts ([`Input`]);
//! - **`@time`**, its capture clock, for offset measurements ([`clock`]);
//! - **streams** ([`Stream`]) of [`Sample`]s in pwf's envelope (`seq` from
//!   0 without gaps, capture time `t_ns`, typed body) encoded as CBOR with
//!   the encoding `application/cbor;pwf.<Type>/<major>`, published with a
//!   history cache so that a subscriber that missed some recovers them;
//! - on a simulated rig, **`@tick`**: publish everything up to the rig
//!   clock's time, then reply ([`lockstep`]).
//!
//! Any type that implements [`Message`] can be a stream's body, including
//! one of an agent's own: the recorder writes it, with the JSON Schema the
//! manifest gives. `examples/force_torque.rs` is a whole third-party agent.
//!
//! The crate depends on `pwf-protocol`, Zenoh and tokio (and, with the
//! `clap` feature, clap for the connection options as command-line
//! arguments); no device, world or file format comes with it.

#![warn(missing_docs)]

pub mod ask;
pub mod clock;
pub mod connect;
pub mod error;
pub mod goals;
pub mod input;
pub mod lockstep;
pub mod runtime;
pub mod serve;

pub use ask::{
    ask, ask_until_answered, live_agents, send_command_until_answered, tell_every_agent, StopReport,
};
pub use connect::{ConnectArgs, Mode};
pub use error::{BoxError, Error, Result};
pub use goals::Goals;
pub use input::Input;
pub use lockstep::{serve_lock_step, Grid, OnTick, RigClock, Window};
pub use runtime::{encoding_of, shutdown_signal, Agent, RawStream, Stream, StreamSpec};
pub use serve::{answer_command, serve_free_running, OnCommand, StatusOnly};

pub use pwf_protocol::messages::{
    AgentInfo, Command, CommandReply, GoalState, GoalStatus, InputInfo, Message, SimTick,
    StreamInfo,
};
pub use pwf_protocol::{codec, keys, messages, time, Sample};
