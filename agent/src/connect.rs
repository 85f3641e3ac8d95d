//! The connection options every pwf process takes, and the Zenoh config they
//! build. One struct, so that `--rig --config --mode --connect --listen
//! --cfg` (with the `clap` feature, flattened into a binary's arguments;
//! `-c -m -e -l` for short, as zenoh's own tools spell them) and the
//! `PWF_*` environment variables ([`ConnectArgs::from_env`]) mean the same
//! everywhere.
//!
//! `pwf rig up` hands a program of kind `exec` its options in the
//! environment: [`ConnectArgs::to_env`] writes them, and an agent built on
//! this SDK reads them with [`ConnectArgs::from_env`].

use std::path::PathBuf;

use pwf_protocol::keys::RigName;

use crate::error::{Error, Result};

/// The rig to join (default `lab1`).
pub const RIG_ENV: &str = "PWF_RIG";
/// A Zenoh JSON5 config file.
pub const CONFIG_ENV: &str = "PWF_CONFIG";
/// `peer`, `client` or `router`.
pub const MODE_ENV: &str = "PWF_MODE";
/// Endpoints to connect to, comma-separated.
pub const CONNECT_ENV: &str = "PWF_CONNECT";
/// Endpoints to listen on, comma-separated.
pub const LISTEN_ENV: &str = "PWF_LISTEN";
/// Zenoh config entries, `KEY:VALUE` one per line (see [`ConnectArgs::cfg`]).
pub const CFG_ENV: &str = "PWF_CFG";
/// The agent's name, which `pwf rig up` gives a program of kind `exec`.
pub const AGENT_ENV: &str = "PWF_AGENT";
/// The rig's default name when none is given.
pub const DEFAULT_RIG: &str = "lab1";

/// How a process joins the rig's Zenoh network.
#[derive(Debug, Clone)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct ConnectArgs {
    /// The rig to join: the second chunk of every key.
    #[cfg_attr(feature = "clap", arg(long, default_value = DEFAULT_RIG, value_parser = parse_rig))]
    pub rig: RigName,
    /// A Zenoh JSON5 config file; the options below override it.
    #[cfg_attr(feature = "clap", arg(short, long))]
    pub config: Option<PathBuf>,
    /// Zenoh mode: `peer` talks to peers and routers, `client` only to its router.
    #[cfg_attr(feature = "clap", arg(short, long, value_enum))]
    pub mode: Option<Mode>,
    /// Endpoints to connect to, e.g. `tcp/127.0.0.1:7447` (repeatable).
    #[cfg_attr(
        feature = "clap",
        arg(short = 'e', long = "connect", value_name = "ENDPOINT")
    )]
    pub connect: Vec<String>,
    /// Endpoints to listen on, e.g. `tcp/127.0.0.1:0` (repeatable).
    #[cfg_attr(
        feature = "clap",
        arg(short = 'l', long = "listen", value_name = "ENDPOINT")
    )]
    pub listen: Vec<String>,
    /// Any Zenoh config entry, as `KEY:VALUE` with VALUE in JSON5, e.g.
    /// `--cfg 'transport/unicast/max_links:2'` (repeatable; over the file
    /// and the options above, as in zenoh's own tools).
    #[cfg_attr(
        feature = "clap",
        arg(long = "cfg", value_name = "KEY:VALUE", value_parser = parse_cfg)
    )]
    pub cfg: Vec<String>,
    /// For tests of the clock-offset measurement only: run this agent's
    /// capture clock MS milliseconds ahead (negative: behind) of the
    /// system clock. Every capture time it stamps and every `@time` answer
    /// moves by that much, as on a machine whose clock is off.
    #[cfg_attr(
        feature = "clap",
        arg(
            long,
            value_name = "MS",
            default_value_t = 0.0,
            allow_hyphen_values = true,
            value_parser = parse_skew_ms
        )
    )]
    pub clock_skew_ms: f64,
}

/// The Zenoh session modes an agent may use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Mode {
    /// Connects to peers and routers; may route for others.
    Peer,
    /// Connects to one router only.
    Client,
    /// Routes for others (the embedded rig's hub).
    Router,
}

impl Mode {
    /// The mode's name, as Zenoh's config and `PWF_MODE` spell it.
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Peer => "peer",
            Mode::Client => "client",
            Mode::Router => "router",
        }
    }

    fn parse(text: &str) -> Option<Self> {
        [Mode::Peer, Mode::Client, Mode::Router]
            .into_iter()
            .find(|m| m.as_str() == text)
    }
}

/// A clock skew within a day either way: enough to test with, and far from
/// overflowing a capture time.
#[cfg(feature = "clap")]
fn parse_skew_ms(text: &str) -> Result<f64, String> {
    const DAY_MS: f64 = 86_400_000.0;
    match text.parse::<f64>() {
        Ok(ms) if ms.abs() <= DAY_MS => Ok(ms),
        _ => Err(format!("{text:?} is not a number of ms within ±{DAY_MS}")),
    }
}

/// A `--cfg` entry's key and value: the key is a path of `/`-separated
/// names, which never hold a colon, so the first colon divides them.
fn split_cfg(entry: &str) -> Result<(&str, &str)> {
    entry
        .split_once(':')
        .filter(|(key, value)| !key.trim().is_empty() && !value.trim().is_empty())
        .ok_or_else(|| Error::Options(format!("--cfg {entry:?} is not of the form KEY:VALUE")))
}

#[cfg(feature = "clap")]
fn parse_cfg(entry: &str) -> Result<String, String> {
    split_cfg(entry)
        .map(|_| entry.to_owned())
        .map_err(|e| e.to_string())
}

#[cfg(feature = "clap")]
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
            cfg: Vec::new(),
            clock_skew_ms: 0.0,
        }
    }

    /// The options `pwf rig up` gave this process in its environment (see
    /// [`ConnectArgs::to_env`]); unset variables take their defaults, as
    /// for a process started by hand: rig `lab1`, Zenoh's own mode, no
    /// endpoints.
    pub fn from_env() -> Result<Self> {
        Self::from_vars(|name| std::env::var(name).ok())
    }

    /// [`ConnectArgs::from_env`] over any lookup, for tests.
    fn from_vars(var: impl Fn(&str) -> Option<String>) -> Result<Self> {
        let list = |name: &str| -> Vec<String> {
            var(name)
                .map(|v| {
                    v.split(',')
                        .map(str::trim)
                        .filter(|e| !e.is_empty())
                        .map(str::to_owned)
                        .collect()
                })
                .unwrap_or_default()
        };
        let rig = var(RIG_ENV).unwrap_or_else(|| DEFAULT_RIG.to_owned());
        let mode = match var(MODE_ENV) {
            Some(text) => Some(Mode::parse(&text).ok_or_else(|| {
                Error::Options(format!("{MODE_ENV}={text:?} is not peer, client or router"))
            })?),
            None => None,
        };
        let args = Self {
            rig: RigName::new(&rig)
                .map_err(|e| Error::Options(format!("{RIG_ENV}={rig:?}: {e}")))?,
            config: var(CONFIG_ENV).map(PathBuf::from),
            mode,
            connect: list(CONNECT_ENV),
            listen: list(LISTEN_ENV),
            cfg: var(CFG_ENV)
                .map(|v| {
                    v.lines()
                        .map(str::trim)
                        .filter(|e| !e.is_empty())
                        .map(str::to_owned)
                        .collect()
                })
                .unwrap_or_default(),
            clock_skew_ms: 0.0,
        };
        // Bad endpoints and entries are one error now, not a failed session later.
        endpoints(&args.connect)?;
        endpoints(&args.listen)?;
        for entry in &args.cfg {
            split_cfg(entry)?;
        }
        Ok(args)
    }

    /// These options as `PWF_*` environment variables, for a program that
    /// is not `pwf` (a rig file's `exec` agent). Unset options are left out.
    pub fn to_env(&self) -> Vec<(&'static str, String)> {
        let mut vars = vec![(RIG_ENV, self.rig.to_string())];
        if let Some(config) = &self.config {
            vars.push((CONFIG_ENV, config.display().to_string()));
        }
        if let Some(mode) = self.mode {
            vars.push((MODE_ENV, mode.as_str().to_owned()));
        }
        if !self.connect.is_empty() {
            vars.push((CONNECT_ENV, self.connect.join(",")));
        }
        if !self.listen.is_empty() {
            vars.push((LISTEN_ENV, self.listen.join(",")));
        }
        if !self.cfg.is_empty() {
            vars.push((CFG_ENV, self.cfg.join("\n")));
        }
        vars
    }

    /// The agent's name from `PWF_AGENT`, or `default` for a program
    /// started by hand.
    pub fn agent_name_from_env(default: &str) -> String {
        std::env::var(AGENT_ENV).unwrap_or_else(|_| default.to_owned())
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
        for entry in &self.cfg {
            args.extend(["--cfg".to_owned(), entry.clone()]);
        }
        if self.clock_skew_ms != 0.0 {
            args.extend(["--clock-skew-ms".to_owned(), self.clock_skew_ms.to_string()]);
        }
        args
    }

    /// Builds the Zenoh config: the file if given, then the options, then
    /// the `--cfg` entries, with multicast scouting off unless the file or an
    /// entry turns it on (pwf never sends traffic where it was not told to)
    /// and HLC timestamps on every put, which pwf's recovery relies on.
    pub fn zenoh_config(&self) -> Result<zenoh::Config> {
        let mut config = match &self.config {
            Some(path) => zenoh::Config::from_file(path).map_err(|e| {
                Error::Options(format!("reading Zenoh config {}: {e}", path.display()))
            })?,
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
        for entry in &self.cfg {
            let (key, value) = split_cfg(entry)?;
            set(&mut config, key.trim(), value.trim())?;
        }
        set(&mut config, "timestamping/enabled", "true")?;
        Ok(config)
    }
}

fn endpoints(list: &[String]) -> Result<String> {
    for endpoint in list {
        endpoint
            .parse::<zenoh::config::EndPoint>()
            .map_err(|e| Error::Options(format!("invalid endpoint {endpoint:?}: {e}")))?;
    }
    Ok(serde_json::to_string(list).expect("a list of strings serialises"))
}

fn set(config: &mut zenoh::Config, key: &str, json5: &str) -> Result<()> {
    config
        .insert_json5(key, json5)
        .map_err(|e| Error::Options(format!("Zenoh config {key} = {json5}: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn options_survive_being_handed_over_in_the_environment() {
        let args = ConnectArgs {
            listen: vec!["tcp/127.0.0.1:0".into()],
            config: Some("/etc/pwf/ft.json5".into()),
            ..ConnectArgs::client_of(RigName::new("lab2").unwrap(), "tcp/127.0.0.1:7447")
        };
        let env: std::collections::BTreeMap<&str, String> = args.to_env().into_iter().collect();
        let again = ConnectArgs::from_vars(|name| env.get(name).cloned()).unwrap();
        assert_eq!(again.to_env(), args.to_env());
        assert_eq!(env[CONNECT_ENV], "tcp/127.0.0.1:7447");
        let bad = ConnectArgs::from_vars(|name| (name == MODE_ENV).then(|| "server".into()));
        assert_eq!(
            bad.unwrap_err().to_string(),
            "PWF_MODE=\"server\" is not peer, client or router"
        );
        let defaults = ConnectArgs::from_vars(|_| None).unwrap();
        assert_eq!(defaults.to_env(), [(RIG_ENV, DEFAULT_RIG.to_owned())]);
    }

    #[cfg(feature = "clap")]
    #[derive(clap::Parser)]
    struct Cli {
        #[command(flatten)]
        connect: ConnectArgs,
    }

    #[cfg(feature = "clap")]
    #[test]
    fn options_survive_being_handed_to_a_child() {
        use clap::Parser;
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

    #[cfg(feature = "clap")]
    #[test]
    fn zenohs_short_flags_and_cfg_entries_mean_what_they_mean_to_zenoh() {
        use clap::Parser;
        let cli = Cli::parse_from([
            "x",
            "-m",
            "client",
            "-e",
            "tcp/127.0.0.1:7447",
            "-l",
            "tcp/127.0.0.1:0",
            "--cfg",
            "transport/unicast/max_links:3",
            "--cfg",
            "scouting/gossip/enabled: false",
        ]);
        let args = &cli.connect;
        assert_eq!(args.mode, Some(Mode::Client));
        assert_eq!(args.connect, ["tcp/127.0.0.1:7447"]);
        assert_eq!(args.listen, ["tcp/127.0.0.1:0"]);
        let config = args.zenoh_config().unwrap();
        assert_eq!(config.get_json("transport/unicast/max_links").unwrap(), "3");
        assert_eq!(config.get_json("scouting/gossip/enabled").unwrap(), "false");

        // Handed on to a child, in its arguments or its environment.
        let again = Cli::parse_from(std::iter::once("x".to_owned()).chain(args.to_args()));
        assert_eq!(again.connect.cfg, args.cfg);
        let env: std::collections::BTreeMap<&str, String> = args.to_env().into_iter().collect();
        let from_env = ConnectArgs::from_vars(|name| env.get(name).cloned()).unwrap();
        assert_eq!(from_env.cfg, args.cfg);

        // A malformed entry fails at parse time; a bad value or key when
        // the config is built, naming the entry.
        assert!(Cli::try_parse_from(["x", "--cfg", "no-colon"]).is_err());
        let bad = ConnectArgs {
            cfg: vec!["transport/unicast/max_links:many".into()],
            ..args.clone()
        };
        let err = bad.zenoh_config().unwrap_err().to_string();
        assert!(err.contains("transport/unicast/max_links = many"), "{err}");
        let env_bad = ConnectArgs::from_vars(|name| (name == CFG_ENV).then(|| "nothing".into()));
        assert!(env_bad.unwrap_err().to_string().contains("KEY:VALUE"));
    }

    #[test]
    fn a_bad_endpoint_or_rig_is_one_clear_error() {
        let bad = ConnectArgs {
            connect: vec!["nonsense".into()],
            ..ConnectArgs::client_of(RigName::new("lab1").unwrap(), "tcp/127.0.0.1:1")
        };
        let err = bad.zenoh_config().unwrap_err().to_string();
        assert!(err.contains("invalid endpoint \"nonsense\""), "{err}");
        #[cfg(feature = "clap")]
        assert!(<Cli as clap::Parser>::try_parse_from(["x", "--rig", "Bad Rig"]).is_err());
    }
}
