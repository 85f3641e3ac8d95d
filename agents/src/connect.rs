//! The connection options every pwf process takes, and the Zenoh config they
//! build. One struct, flattened into every binary's arguments, so that
//! `--rig --config --mode --connect --listen` mean the same everywhere.

use std::path::PathBuf;

use anyhow::{Context, Result};
use pwf_protocol::keys::RigName;

/// How a process joins the rig's Zenoh network.
#[derive(Debug, Clone, clap::Args)]
pub struct ConnectArgs {
    /// The rig to join: the second chunk of every key.
    #[arg(long, default_value = "lab1", value_parser = parse_rig)]
    pub rig: RigName,
    /// A Zenoh JSON5 config file; the options below override it.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Zenoh mode: `peer` talks to peers and routers, `client` only to its router.
    #[arg(long, value_enum)]
    pub mode: Option<Mode>,
    /// Endpoints to connect to, e.g. `tcp/127.0.0.1:7447` (repeatable).
    #[arg(long = "connect", value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// Endpoints to listen on, e.g. `tcp/127.0.0.1:0` (repeatable).
    #[arg(long = "listen", value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// For tests of the clock-offset measurement only: run this agent's
    /// capture clock MS milliseconds ahead (negative: behind) of the
    /// system clock. Every capture time it stamps and every `@time` answer
    /// moves by that much, as on a machine whose clock is off.
    #[arg(
        long,
        value_name = "MS",
        default_value_t = 0.0,
        allow_hyphen_values = true,
        value_parser = parse_skew_ms
    )]
    pub clock_skew_ms: f64,
}

/// The Zenoh session modes an agent may use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Mode {
    /// Connects to peers and routers; may route for others.
    Peer,
    /// Connects to one router only.
    Client,
    /// Routes for others (the embedded rig's hub).
    Router,
}

impl Mode {
    fn as_str(self) -> &'static str {
        match self {
            Mode::Peer => "peer",
            Mode::Client => "client",
            Mode::Router => "router",
        }
    }
}

/// A clock skew within a day either way: enough to test with, and far from
/// overflowing a capture time.
fn parse_skew_ms(text: &str) -> Result<f64, String> {
    const DAY_MS: f64 = 86_400_000.0;
    match text.parse::<f64>() {
        Ok(ms) if ms.abs() <= DAY_MS => Ok(ms),
        _ => Err(format!("{text:?} is not a number of ms within ±{DAY_MS}")),
    }
}

fn parse_rig(name: &str) -> Result<RigName, String> {
    RigName::new(name).map_err(|e| e.to_string())
}

impl ConnectArgs {
    /// Options for a process that connects to `endpoint` as a client.
    pub fn client_of(rig: RigName, endpoint: &str) -> Self {
        Self {
            rig,
            config: None,
            mode: Some(Mode::Client),
            connect: vec![endpoint.to_owned()],
            listen: Vec::new(),
            clock_skew_ms: 0.0,
        }
    }

    /// The capture clock's shift from the system clock, ns.
    pub fn clock_skew_ns(&self) -> i64 {
        (self.clock_skew_ms * 1e6).round() as i64
    }

    /// These options as command-line arguments, to hand to a child process.
    pub fn to_args(&self) -> Vec<String> {
        let mut args = vec!["--rig".to_owned(), self.rig.to_string()];
        if let Some(config) = &self.config {
            args.extend(["--config".to_owned(), config.display().to_string()]);
        }
        if let Some(mode) = self.mode {
            args.extend(["--mode".to_owned(), mode.as_str().to_owned()]);
        }
        for endpoint in &self.connect {
            args.extend(["--connect".to_owned(), endpoint.clone()]);
        }
        for endpoint in &self.listen {
            args.extend(["--listen".to_owned(), endpoint.clone()]);
        }
        if self.clock_skew_ms != 0.0 {
            args.extend(["--clock-skew-ms".to_owned(), self.clock_skew_ms.to_string()]);
        }
        args
    }

    /// Builds the Zenoh config: the file if given, then the options, with
    /// multicast scouting off (pwf never sends traffic where it was not told
    /// to) and HLC timestamps on every put.
    pub fn zenoh_config(&self) -> Result<zenoh::Config> {
        let mut config = match &self.config {
            Some(path) => zenoh::Config::from_file(path)
                .map_err(|e| anyhow::anyhow!("{e}"))
                .with_context(|| format!("reading Zenoh config {}", path.display()))?,
            None => {
                let mut config = zenoh::Config::default();
                set(&mut config, "scouting/multicast/enabled", "false")?;
                config
            }
        };
        if let Some(mode) = self.mode {
            set(&mut config, "mode", &format!("{:?}", mode.as_str()))?;
        }
        if !self.connect.is_empty() {
            set(&mut config, "connect/endpoints", &endpoints(&self.connect)?)?;
        }
        if !self.listen.is_empty() {
            set(&mut config, "listen/endpoints", &endpoints(&self.listen)?)?;
        }
        set(&mut config, "timestamping/enabled", "true")?;
        Ok(config)
    }
}

fn endpoints(list: &[String]) -> Result<String> {
    for endpoint in list {
        endpoint
            .parse::<zenoh::config::EndPoint>()
            .map_err(|e| anyhow::anyhow!("invalid endpoint {endpoint:?}: {e}"))?;
    }
    Ok(serde_json::to_string(list)?)
}

fn set(config: &mut zenoh::Config, key: &str, json5: &str) -> Result<()> {
    config
        .insert_json5(key, json5)
        .map_err(|e| anyhow::anyhow!("Zenoh config {key} = {json5}: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        connect: ConnectArgs,
    }

    #[test]
    fn options_survive_being_handed_to_a_child() {
        let cli = Cli::parse_from([
            "x",
            "--rig",
            "lab2",
            "--mode",
            "client",
            "--connect",
            "tcp/127.0.0.1:7447",
            "--clock-skew-ms",
            "-12.5",
        ]);
        let again = Cli::parse_from(std::iter::once("x".to_owned()).chain(cli.connect.to_args()));
        assert_eq!(again.connect.to_args(), cli.connect.to_args());
        assert_eq!(again.connect.clock_skew_ns(), -12_500_000);
        assert!(cli.connect.zenoh_config().is_ok());
    }

    #[test]
    fn a_bad_endpoint_or_rig_is_one_clear_error() {
        let bad = ConnectArgs {
            connect: vec!["nonsense".into()],
            ..ConnectArgs::client_of(RigName::new("lab1").unwrap(), "tcp/127.0.0.1:1")
        };
        let err = bad.zenoh_config().unwrap_err().to_string();
        assert!(err.contains("invalid endpoint \"nonsense\""), "{err}");
        assert!(Cli::try_parse_from(["x", "--rig", "Bad Rig"]).is_err());
    }
}
