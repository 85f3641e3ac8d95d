//! A force-torque sensor as a third-party pwf agent: a message type of its
//! own, one lossless stream on its own clock, nothing else to write.
//!
//! By hand: `cargo run -p pwf-agent --example force_torque`, with `PWF_RIG`,
//! `PWF_CONNECT`… set as for any agent. From a rig file:
//! `ft = { kind = "exec", command = ["path/to/force_torque"] }`.

use std::time::Duration;

use pwf_agent::{serve_free_running, time, Agent, ConnectArgs, Message, StatusOnly};
use pwf_agent::{Stream, StreamSpec};
use serde::{Deserialize, Serialize};

/// One reading in the sensor's frame.
#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
struct Wrench {
    /// Force, N.
    force_n: [f64; 3],
    /// Torque, N·m.
    torque_nm: [f64; 3],
}

impl Message for Wrench {
    const TYPE_NAME: &'static str = "Wrench";
    const MAJOR: u32 = 1;
}

const RATE_HZ: u32 = 500;

/// Reads the sensor (here, a 1 Hz wobble on gravity) at its rate.
async fn capture(wrench: &Stream<Wrench>) -> pwf_agent::Result<()> {
    let mut every = tokio::time::interval(Duration::from_secs(1) / RATE_HZ);
    loop {
        every.tick().await;
        let t_ns = time::now_ns();
        let wobble = (t_ns as f64 * 1e-9 * std::f64::consts::TAU).sin();
        let force_n = [0.0, 0.0, -9.81 + wobble];
        let reading = Wrench {
            force_n,
            torque_nm: [0.0, 0.02 * wobble, 0.0],
        };
        wrench.publish(t_ns, &reading).await?;
    }
}

async fn run() -> pwf_agent::Result<()> {
    let name = ConnectArgs::agent_name_from_env("force-torque");
    let agent = Agent::start(&ConnectArgs::from_env()?, &name, "force-torque", "example").await?;
    let spec = StreamSpec {
        rate_hz: RATE_HZ.into(),
        units: "N, N·m",
        lossless: true,
    };
    let wrench = agent.stream::<Wrench>("wrench", spec).await?;
    serve_free_running(&agent, capture(&wrench), &mut StatusOnly).await?;
    agent.close().await
}

#[tokio::main]
async fn main() {
    if let Err(e) = run().await {
        eprintln!("force_torque: {e}");
        std::process::exit(1);
    }
}
