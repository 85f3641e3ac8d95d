//! A simulated gel (tactile) sensor as a third-party agent on the rig's
//! lock-step clock: it publishes only when the conductor ticks it, and what
//! it reads depends on the scene (pressed during a push or a grasp).
//!
//! From a rig file: `gel = { kind = "exec", command = ["path/to/gel_sensor"],
//! ticked = true }`; `rig up` hands it `PWF_EPOCH_NS` and `PWF_SEED`.

use pwf_agent::messages::{Action, SimTick};
use pwf_agent::{
    serve_lock_step, Agent, BoxError, ConnectArgs, Grid, Message, OnCommand, OnTick, RigClock,
    Stream, StreamSpec, Window,
};
use serde::{Deserialize, Serialize};

/// One reading: how hard the gel is pressed.
#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
struct Pressure {
    /// Contact pressure, kPa.
    kpa: f64,
}

impl Message for Pressure {
    const TYPE_NAME: &'static str = "Pressure";
    const MAJOR: u32 = 1;
}

const RATE_HZ: u32 = 100;

struct Gel {
    pressure: Stream<Pressure>,
    grid: Grid,
}

/// It takes no goals: `Status`, `Stop` and `Resume` are the SDK's.
impl OnCommand for Gel {}

impl OnTick for Gel {
    async fn on_tick(&mut self, tick: &SimTick, window: Window) -> Result<(), BoxError> {
        let action = tick
            .scene
            .as_ref()
            .and_then(|s| s.phase.as_ref())
            .map(|p| p.action);
        let kpa = match action {
            Some(Action::Push | Action::Grasp) => 12.5,
            _ => 0.0,
        };
        for (_, t_ns) in self.grid.take_until(window.to_ns) {
            self.pressure.publish(t_ns, &Pressure { kpa }).await?;
        }
        Ok(())
    }
}

async fn run() -> pwf_agent::Result<()> {
    let clock = RigClock::from_env()?;
    let name = ConnectArgs::agent_name_from_env("gel");
    let agent = Agent::start(&ConnectArgs::from_env()?, &name, "tactile", "example").await?;
    let spec = StreamSpec {
        rate_hz: RATE_HZ.into(),
        units: "kPa",
        lossless: true,
    };
    let mut gel = Gel {
        pressure: agent.stream("pressure", spec).await?,
        grid: Grid::new(clock.epoch_ns, RATE_HZ),
    };
    serve_lock_step(&agent, clock.epoch_ns, &mut gel).await?;
    agent.close().await
}

#[tokio::main]
async fn main() {
    if let Err(e) = run().await {
        eprintln!("gel_sensor: {e}");
        std::process::exit(1);
    }
}
