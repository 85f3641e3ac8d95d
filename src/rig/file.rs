//! Rig files: which agents make up a rig, how each is started, and which
//! machine runs it.
//!
//! ```toml
//! rig = "lab1"
//! connect = ["tcp/192.0.2.10:7447"]     # the router every agent is a client of
//! config = "/etc/pwf/{agent}.json5"     # optional Zenoh config per agent
//!
//! [sim]                                 # options of every simulated agent
//! seed = 1
//! [protocol]                            # the conductor's protocol
//! foods = "apple,carrot"
//! trials = 2
//!
//! [hosts]
//! arm-pc = ["arm", "mic-board"]
//! control-pc = ["recorder", "conductor"]
//!
//! [agents]
//! arm = { kind = "arm" }
//! mic-board = { kind = "mic", mount = "board" }
//! recorder = { kind = "recorder", out = "recordings/lab1.mcap" }
//! conductor = { kind = "conductor" }
//! ```
//!
//! Every key of an agent's table other than `kind` and `config` is one of
//! that agent's command-line options (`mount = "board"` is `--mount board`;
//! `true` is a bare flag; an array repeats the option). `config` paths are
//! relative to the rig file; `{agent}` in them is the agent's name. A
//! [`Rig`] is checked whole before anything starts: every agent on exactly
//! one host, and every agent's command line parsed as `pwf` would parse it,
//! so a typo is one error line naming the agent, not a child that dies.
//! A program builds a [`Rig`] through its fields and [`AgentDef`], and
//! writes its file with [`Rig::to_toml`] (the tests do).
//!
//! Any other program joins a rig as kind `exec`:
//!
//! ```toml
//! ft = { kind = "exec", command = ["./ft_sensor", "--port", "/dev/ttyUSB0"] }
//! ```
//!
//! It is started with its command as written (a program path with a `/`
//! taken from the rig file's folder) and the rig's connection in its
//! environment: `PWF_RIG`, `PWF_AGENT` (its name), `PWF_MODE`,
//! `PWF_CONNECT` and `PWF_CONFIG` (see [`pwf_agent::connect`]). With
//! `ticked = true` it is on the rig clock: the conductor ticks it, and it
//! gets `PWF_EPOCH_NS` and `PWF_SEED` too. `pwf rig up` judges it like any
//! other agent: by its liveliness token, and by its manifest, every sample
//! of which the recording must hold (docs/agent-contract.md).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};
use clap::Parser;
use pwf_agent::connect::{ConnectArgs, AGENT_ENV};
use pwf_agents::conductor::ProtocolArgs;
use pwf_agents::sim::SimArgs;
use pwf_protocol::keys::{AgentName, RigName};
use serde::Deserialize;

/// The conductor's agent name: the name it runs under.
const CONDUCTOR: &str = "conductor";

/// What an agent of a rig is, which decides how it is started.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Kind {
    /// `pwf agent arm`.
    Arm,
    /// `pwf agent franka`: a real arm, on the wall clock.
    Franka,
    /// `pwf agent ros2`: a ROS 2 robot's topics, on the wall clock; the
    /// rig's arm when its mapping names a `[skills]` interface.
    Ros2,
    /// `pwf agent camera`.
    Camera,
    /// `pwf agent mic`.
    Mic,
    /// `pwf record`.
    Recorder,
    /// `pwf agent analyzer`.
    Analyzer,
    /// `pwf agent conductor`: runs the protocol once.
    Conductor,
    /// Any program, started with the rig's connection in its environment.
    Exec,
}

impl Kind {
    /// Its name in rig files: `arm`, `exec`, …
    pub fn name(self) -> &'static str {
        match self {
            Kind::Arm => "arm",
            Kind::Franka => "franka",
            Kind::Ros2 => "ros2",
            Kind::Camera => "camera",
            Kind::Mic => "mic",
            Kind::Recorder => "recorder",
            Kind::Analyzer => "analyzer",
            Kind::Conductor => "conductor",
            Kind::Exec => "exec",
        }
    }

    /// Kinds the simulated world can stand in for.
    fn simulated(self) -> bool {
        matches!(self, Kind::Arm | Kind::Camera | Kind::Mic | Kind::Conductor)
    }

    /// Agents whose streams the recording must hold in full.
    pub fn publishes_data(self) -> bool {
        matches!(
            self,
            Kind::Arm
                | Kind::Franka
                | Kind::Ros2
                | Kind::Camera
                | Kind::Mic
                | Kind::Analyzer
                | Kind::Exec
        )
    }
}

/// One agent of a rig: its kind, its own options and Zenoh config.
#[derive(Debug, Clone)]
pub struct AgentDef {
    /// What it is.
    pub kind: Kind,
    /// Its command-line options, as `pwf` takes them; for an `exec` agent,
    /// its whole command, program first.
    pub args: Vec<String>,
    /// Its Zenoh config file, if it has one of its own.
    pub config: Option<PathBuf>,
    /// An `exec` agent on the rig clock.
    pub ticked: bool,
}

impl AgentDef {
    /// An agent with options and no Zenoh config of its own.
    pub fn new(kind: Kind, args: &[&str]) -> Self {
        Self {
            kind,
            args: args.iter().map(|s| (*s).to_owned()).collect(),
            config: None,
            ticked: false,
        }
    }

    /// An `exec` agent running `command`, on the rig clock if `ticked`.
    pub fn exec(command: &[&str], ticked: bool) -> Self {
        Self {
            ticked,
            ..Self::new(Kind::Exec, command)
        }
    }

    /// The value of option `--name` in its arguments, if given.
    fn option(&self, name: &str) -> Option<&str> {
        super::option_value(&self.args, name)
    }

    /// Whether it computes its data from the simulated world, on the rig
    /// clock's ticks: a simulated kind without a real source (a WAV file,
    /// a device, an image folder), which publishes on its own clock.
    fn simulated(&self) -> bool {
        let sources: &[&str] = match self.kind {
            Kind::Mic => &pwf_agents::microphone::SOURCE_OPTIONS,
            Kind::Camera => &pwf_agents::camera::SOURCE_OPTIONS,
            _ => &[],
        };
        self.kind.simulated() && !sources.iter().any(|o| self.option(o).is_some())
    }

    /// Whether the playing protocol's skills can be asked of it: a ROS 2
    /// bridge only if its mapping file, read here, names `[skills]` (on
    /// another host, name it with the conductor's `arm` option).
    fn takes_skills(&self) -> bool {
        match self.kind {
            Kind::Arm | Kind::Franka => true,
            Kind::Ros2 => self.option("mapping").is_some_and(|path| {
                pwf_agents::ros2::mapping::Mapping::load(std::path::Path::new(path))
                    .is_ok_and(|m| m.skills.is_some())
            }),
            _ => false,
        }
    }
}

/// A whole rig: its agents and the machines they run on.
#[derive(Debug, Clone)]
pub struct Rig {
    /// The rig's name, the second chunk of every key.
    pub name: RigName,
    /// The router endpoints every agent connects to as a client.
    pub connect: Vec<String>,
    /// A Zenoh config for every agent without its own; `{agent}` is its name.
    pub config: Option<PathBuf>,
    /// Options every simulated agent gets (`--seed`, `--epoch-ns`).
    pub sim_args: Vec<String>,
    /// The conductor's protocol options (`--foods`, `--trials`, …).
    pub protocol_args: Vec<String>,
    /// Host name → the agents it runs, in start order.
    pub hosts: BTreeMap<String, Vec<String>>,
    /// Agent name → how to start it.
    pub agents: BTreeMap<String, AgentDef>,
}

/// One agent process to start on this host.
#[derive(Debug, Clone)]
pub struct Planned {
    /// Its agent name.
    pub name: String,
    /// What it is.
    pub kind: Kind,
    /// The program: `None` for `pwf` itself.
    pub program: Option<PathBuf>,
    /// Its command line, without the program name.
    pub args: Vec<String>,
    /// What its environment adds: the rig's connection, for an `exec` agent.
    pub env: Vec<(String, String)>,
}

impl Planned {
    /// The command line as a shell would read it, environment first.
    pub fn shown(&self) -> String {
        let program = self
            .program
            .as_ref()
            .map_or("pwf".to_owned(), |p| p.display().to_string());
        let env = self.env.iter().map(|(k, v)| format!("{k}={v}"));
        env.chain([program])
            .chain(self.args.iter().cloned())
            .collect::<Vec<_>>()
            .join(" ")
    }
}

/// What `pwf rig up` starts on one host, and what it needs to know of the
/// rest of the rig.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The rig's name.
    pub rig: RigName,
    /// The agents started here: recorder first, conductor last.
    pub local: Vec<Planned>,
    /// Every agent of the rig, on any host, whose streams must be recorded.
    pub sources: Vec<String>,
    /// Whether the rig has an analyzer (whose features the run waits for).
    pub has_analyzer: bool,
    /// The Zenoh config of this host's conductor, for `rig up`'s own session.
    pub conductor_config: Option<PathBuf>,
    /// The rig's recorder, on whichever host.
    pub recorder: Option<String>,
}

impl Plan {
    /// The local agent of `kind`, if this host runs one.
    pub fn local(&self, kind: Kind) -> Option<&Planned> {
        self.local.iter().find(|p| p.kind == kind)
    }
}

/// The rig file as written.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RigToml {
    rig: String,
    connect: Vec<String>,
    #[serde(default)]
    config: Option<String>,
    #[serde(default)]
    sim: toml::Table,
    #[serde(default)]
    protocol: toml::Table,
    hosts: BTreeMap<String, Vec<String>>,
    agents: BTreeMap<String, toml::Table>,
}

impl Rig {
    /// Reads and checks a rig file.
    pub fn load(path: &Path) -> Result<Self> {
        let context = || format!("rig file {}", path.display());
        let text = std::fs::read_to_string(path).with_context(context)?;
        let base = path.parent().unwrap_or(Path::new("."));
        Self::parse(&text, base).with_context(context)
    }

    /// Parses a rig file's text; relative config paths are taken from `base`.
    pub fn parse(text: &str, base: &Path) -> Result<Self> {
        let file: RigToml = toml::from_str(text).map_err(|e| {
            let line = e
                .span()
                .map(|span| 1 + text[..span.start].matches('\n').count());
            match line {
                Some(line) => anyhow!("line {line}: {}", e.message().trim()),
                None => anyhow!("{}", e.message().trim()),
            }
        })?;
        let resolve = |p: &str| base.join(p);
        let mut agents = BTreeMap::new();
        for (name, mut table) in file.agents {
            let kind: Kind = table
                .remove("kind")
                .ok_or_else(|| anyhow!("agent {name} has no kind"))?
                .try_into()
                .map_err(|e: toml::de::Error| anyhow!("agent {name}: {}", e.message().trim()))?;
            let config = match table.remove("config") {
                Some(toml::Value::String(path)) => Some(resolve(&path)),
                Some(other) => bail!("agent {name}: config must be a path, not {other}"),
                None => None,
            };
            let agent = if kind == Kind::Exec {
                exec_agent(&mut table, base).with_context(|| format!("agent {name}"))?
            } else {
                AgentDef::new(kind, &[])
            };
            let args = match kind {
                Kind::Exec => agent.args,
                _ => options_to_args(&table).with_context(|| format!("agent {name}"))?,
            };
            agents.insert(
                name,
                AgentDef {
                    args,
                    config,
                    ..agent
                },
            );
        }
        let rig = Self {
            name: RigName::new(&file.rig)?,
            connect: file.connect,
            config: file.config.as_deref().map(resolve),
            sim_args: options_to_args(&file.sim).context("[sim]")?,
            protocol_args: options_to_args(&file.protocol).context("[protocol]")?,
            hosts: file.hosts,
            agents,
        };
        rig.check()?;
        Ok(rig)
    }

    /// The rig file of this rig, which [`Rig::parse`] reads back as this
    /// rig: how a program (a test, a deployment script) writes one. Paths
    /// are written as the rig holds them, resolved.
    pub fn to_toml(&self) -> String {
        let path = |p: &Path| toml::Value::from(p.to_string_lossy().into_owned());
        let mut file = toml::Table::new();
        file.insert("rig".into(), self.name.to_string().into());
        file.insert("connect".into(), self.connect.clone().into());
        if let Some(config) = &self.config {
            file.insert("config".into(), path(config));
        }
        file.insert("sim".into(), args_to_options(&self.sim_args).into());
        file.insert(
            "protocol".into(),
            args_to_options(&self.protocol_args).into(),
        );
        let hosts = toml::Value::try_from(&self.hosts).expect("lists of names serialise");
        file.insert("hosts".into(), hosts);
        let agents: toml::Table = self
            .agents
            .iter()
            .map(|(name, agent)| {
                let mut table = match agent.kind {
                    Kind::Exec => {
                        let mut table = toml::Table::new();
                        table.insert("command".into(), agent.args.clone().into());
                        table.insert("ticked".into(), agent.ticked.into());
                        table
                    }
                    _ => args_to_options(&agent.args),
                };
                table.insert("kind".into(), agent.kind.name().into());
                if let Some(config) = &agent.config {
                    table.insert("config".into(), path(config));
                }
                (name.clone(), table.into())
            })
            .collect();
        file.insert("agents".into(), agents.into());
        toml::to_string(&file).expect("a table of text serialises")
    }

    /// Every agent on exactly one host, names valid, at most one conductor.
    fn check(&self) -> Result<()> {
        if self.connect.is_empty() {
            bail!("connect lists no router endpoint");
        }
        let mut placed: BTreeMap<&str, &str> = BTreeMap::new();
        for (host, names) in &self.hosts {
            for name in names {
                if !self.agents.contains_key(name) {
                    bail!("host {host} runs {name}, which [agents] does not define");
                }
                match placed.insert(name, host) {
                    Some(other) if other == host => bail!("host {host} lists {name} twice"),
                    Some(other) => bail!("{name} is on two hosts, {other} and {host}"),
                    None => {}
                }
            }
        }
        for (name, agent) in &self.agents {
            if !placed.contains_key(name.as_str()) {
                bail!("agent {name} is on no host");
            }
            AgentName::lookup(name)?;
            if (agent.kind == Kind::Analyzer) != (name == AgentName::analyzer().as_str()) {
                bail!("the analyzer, and only it, must be named analyzer (not {name})");
            }
        }
        if self.runs_in_real_time() && self.of_kind(Kind::Conductor).next().is_some() {
            let speed = self.protocol()?.speed;
            if speed != pwf_agents::conductor::Speed::Factor(1.0) {
                bail!("a rig with a real arm (franka or ros2) runs its protocol in real time: [protocol] speed must be 1, not {speed}");
            }
        }
        let conductors: Vec<&str> = self.of_kind(Kind::Conductor).collect();
        match conductors[..] {
            [] => {}
            [CONDUCTOR] => {
                if self.of_kind(Kind::Recorder).count() != 1 {
                    bail!("a rig with a conductor needs exactly one recorder");
                }
            }
            [other] => bail!("the conductor must be named {CONDUCTOR} (not {other})"),
            _ => bail!("a rig has at most one conductor"),
        }
        Ok(())
    }

    /// The conductor's protocol, as it will parse it.
    pub fn protocol(&self) -> Result<ProtocolArgs> {
        parse_section("protocol", &self.protocol_args)
    }

    fn of_kind(&self, kind: Kind) -> impl Iterator<Item = &str> {
        self.agents
            .iter()
            .filter(move |(_, a)| a.kind == kind)
            .map(|(n, _)| n.as_str())
    }

    /// Whether an agent of the rig lives in real time (a Franka, a ROS 2
    /// robot stamping with its clock): then the rig clock is the wall
    /// clock, so that the conductor's events bracket what the arm did.
    fn runs_in_real_time(&self) -> bool {
        self.of_kind(Kind::Franka)
            .chain(self.of_kind(Kind::Ros2))
            .next()
            .is_some()
    }

    /// What `host` starts, each command line checked as `pwf` parses it.
    /// A rig that runs in real time starts its rig clock now, unless
    /// `[sim]` says when (one host resolves it for its own agents: a rig
    /// with ticked agents on other hosts must give `epoch_ns`).
    pub fn plan(&self, host: &str) -> Result<Plan> {
        if self.runs_in_real_time() && !self.sim_args.iter().any(|a| a == "--epoch-ns") {
            let mut now = self.clone();
            now.sim_args.extend([
                "--epoch-ns".into(),
                pwf_protocol::time::now_ns().to_string(),
            ]);
            return now.plan(host);
        }
        let names = self.hosts.get(host).ok_or_else(|| {
            let known: Vec<&str> = self.hosts.keys().map(String::as_str).collect();
            anyhow!("no host {host} in the rig (hosts: {})", known.join(", "))
        })?;
        let mut local = Vec::new();
        for name in names {
            let agent = &self.agents[name];
            local.push(match agent.kind {
                Kind::Exec => self.exec_plan(name, agent)?,
                _ => {
                    let args = self.command_line(name, agent)?;
                    crate::cli::Cli::try_parse_from(
                        std::iter::once("pwf".to_owned()).chain(args.clone()),
                    )
                    .map_err(|e| anyhow!("agent {name}: {}", first_line(&e)))?;
                    Planned {
                        name: name.clone(),
                        kind: agent.kind,
                        program: None,
                        args,
                        env: Vec::new(),
                    }
                }
            });
        }
        // The recorder must be up before anything publishes; the conductor
        // starts the protocol, so it comes last.
        local.sort_by_key(|p| match p.kind {
            Kind::Recorder => 0,
            Kind::Conductor => 2,
            _ => 1,
        });
        let conductor_config = self
            .agents
            .iter()
            .find(|(n, a)| a.kind == Kind::Conductor && names.contains(n))
            .and_then(|(n, a)| self.config_of(n, a));
        Ok(Plan {
            rig: self.name.clone(),
            local,
            sources: self
                .agents
                .iter()
                .filter(|(_, a)| a.kind.publishes_data())
                .map(|(n, _)| n.clone())
                .collect(),
            has_analyzer: self.of_kind(Kind::Analyzer).next().is_some(),
            conductor_config,
            recorder: self.of_kind(Kind::Recorder).next().map(str::to_owned),
        })
    }

    fn config_of(&self, name: &str, agent: &AgentDef) -> Option<PathBuf> {
        let template = agent.config.as_ref().or(self.config.as_ref())?;
        Some(PathBuf::from(
            template.to_string_lossy().replace("{agent}", name),
        ))
    }

    /// How an `exec` agent starts: its command, with the rig's connection
    /// (and, on the rig clock, the world's options) in its environment.
    fn exec_plan(&self, name: &str, agent: &AgentDef) -> Result<Planned> {
        let (program, args) = agent
            .args
            .split_first()
            .expect("an exec agent's command was checked not empty");
        let connect = ConnectArgs {
            config: self.config_of(name, agent),
            ..ConnectArgs::client_of(self.name.clone(), "tcp/127.0.0.1:0")
        };
        let connect = ConnectArgs {
            connect: self.connect.clone(),
            ..connect
        };
        let mut env: Vec<(String, String)> = connect
            .to_env()
            .into_iter()
            .map(|(k, v)| (k.to_owned(), v))
            .chain([(AGENT_ENV.to_owned(), name.to_owned())])
            .collect();
        if agent.ticked {
            let world = self.world().with_context(|| format!("agent {name}"))?;
            env.extend(world.to_env().into_iter().map(|(k, v)| (k.to_owned(), v)));
        }
        Ok(Planned {
            name: name.to_owned(),
            kind: Kind::Exec,
            program: Some(PathBuf::from(program)),
            args: args.to_vec(),
            env,
        })
    }

    /// The world's options, as every simulated agent parses them.
    fn world(&self) -> Result<SimArgs> {
        parse_section("sim", &self.sim_args)
    }

    /// The agent's `pwf` command line: subcommand, name, its options, the
    /// rig's connection and, for simulated agents, the world's options.
    fn command_line(&self, name: &str, agent: &AgentDef) -> Result<Vec<String>> {
        let mut args: Vec<String> = match agent.kind {
            Kind::Arm => vec!["agent".into(), "arm".into(), "--name".into(), name.into()],
            Kind::Franka => vec![
                "agent".into(),
                "franka".into(),
                "--name".into(),
                name.into(),
            ],
            Kind::Ros2 => vec!["agent".into(), "ros2".into(), "--name".into(), name.into()],
            Kind::Camera => vec![
                "agent".into(),
                "camera".into(),
                "--name".into(),
                name.into(),
            ],
            Kind::Mic => vec!["agent".into(), "mic".into(), "--name".into(), name.into()],
            Kind::Recorder => {
                let mut args = vec!["record".into(), "--name".into(), name.into()];
                // A simulated world's data depends on its seed: the
                // recording says which it was.
                if self
                    .agents
                    .values()
                    .any(|a| a.simulated() && a.kind != Kind::Conductor)
                {
                    let seed = self.world().context("[sim]")?.seed;
                    args.extend(["--run-info".into(), format!("world_seed={seed}")]);
                }
                args
            }
            Kind::Analyzer => vec!["agent".into(), "analyzer".into()],
            Kind::Conductor => {
                let mut args = vec!["agent".into(), "conductor".into()];
                if self.runs_in_real_time() {
                    args.push("--wall-clock".into());
                }
                args.extend(self.conductor_roles(name, agent));
                args.extend(self.protocol_args.iter().cloned());
                args
            }
            Kind::Exec => unreachable!("an exec agent is not started as pwf"),
        };
        args.extend(agent.args.iter().cloned());
        args.extend([
            "--rig".into(),
            self.name.to_string(),
            "--mode".into(),
            "client".into(),
        ]);
        for endpoint in &self.connect {
            args.extend(["--connect".into(), endpoint.clone()]);
        }
        if let Some(config) = self.config_of(name, agent) {
            let config = config
                .to_str()
                .ok_or_else(|| anyhow!("agent {name}: its config path is not UTF-8"))?;
            args.extend(["--config".into(), config.to_owned()]);
        }
        if agent.simulated() {
            args.extend(self.sim_args.iter().cloned());
        }
        Ok(args)
    }

    /// Who the conductor commands, ticks and waits for, from the rig's
    /// agents, unless its own options say otherwise.
    fn conductor_roles(&self, name: &str, conductor: &AgentDef) -> Vec<String> {
        let role_of = |agent: &AgentDef| agent.option("role").unwrap_or("overhead").to_owned();
        let cameras = |wanted: bool| -> Vec<&str> {
            self.agents
                .iter()
                .filter(|(_, a)| a.kind == Kind::Camera && (role_of(a) == "overhead") == wanted)
                .map(|(n, _)| n.as_str())
                .collect()
        };
        let mut clocked: Vec<&str> = self
            .of_kind(Kind::Arm)
            .chain(self.of_kind(Kind::Mic))
            .chain(cameras(false))
            .filter(|n| self.agents[*n].simulated())
            .chain(self.of_kind(Kind::Exec).filter(|n| self.agents[*n].ticked))
            .collect();
        clocked.sort_unstable();
        let others: BTreeSet<&str> = self
            .agents
            .keys()
            .map(String::as_str)
            .filter(|n| *n != name)
            .collect();
        let arm_with = |tool: &str| {
            self.agents
                .iter()
                .find(|(_, a)| a.takes_skills() && a.option("tool").unwrap_or("gripper") == tool)
                .map(|(n, _)| n.clone())
        };
        let mut roles = Vec::new();
        let derived = [
            ("arm", arm_with("gripper")),
            ("knife", arm_with("knife")),
            ("overhead", cameras(true).first().map(|s| (*s).to_owned())),
            ("clocked", Some(clocked.join(","))),
            (
                "wait-for",
                Some(others.into_iter().collect::<Vec<_>>().join(",")),
            ),
        ];
        for (option, value) in derived {
            if let (None, Some(value)) = (conductor.option(option), value) {
                roles.extend([format!("--{option}"), value]);
            }
        }
        roles
    }
}

/// An `exec` agent's table, `kind` and `config` taken: its `command` (a
/// program path with a `/` taken from `base`, the rig file's folder) and
/// whether it is `ticked`; any other key is a mistake.
fn exec_agent(table: &mut toml::Table, base: &Path) -> Result<AgentDef> {
    let command: Vec<String> = match table.remove("command") {
        Some(toml::Value::Array(items)) => items
            .into_iter()
            .map(|item| match item {
                toml::Value::String(s) => Ok(s),
                other => bail!("command must be a list of strings, not one holding {other}"),
            })
            .collect::<Result<_>>()?,
        Some(other) => bail!("command must be a list of strings, not {other}"),
        None => bail!("an exec agent needs a command, e.g. command = [\"./my_sensor\"]"),
    };
    let ticked = match table.remove("ticked") {
        Some(toml::Value::Boolean(ticked)) => ticked,
        Some(other) => bail!("ticked must be true or false, not {other}"),
        None => false,
    };
    if let Some(key) = table.keys().next() {
        bail!("an exec agent takes command, ticked and config, not {key}");
    }
    let Some((program, args)) = command.split_first() else {
        bail!("command is empty: it needs at least the program");
    };
    let program = if program.contains('/') {
        base.join(program).to_string_lossy().into_owned()
    } else {
        program.clone()
    };
    let command: Vec<&str> = std::iter::once(program.as_str())
        .chain(args.iter().map(String::as_str))
        .collect();
    Ok(AgentDef::exec(&command, ticked))
}

/// The options of the rig file's `[section]`, parsed as the agents that
/// take them will parse them.
fn parse_section<T: clap::Args + clap::FromArgMatches>(
    section: &str,
    args: &[String],
) -> Result<T> {
    #[derive(Parser)]
    struct Section<T: clap::Args + clap::FromArgMatches> {
        #[command(flatten)]
        options: T,
    }
    let args = std::iter::once(section.to_owned()).chain(args.iter().cloned());
    Section::<T>::try_parse_from(args)
        .map(|s| s.options)
        .map_err(|e| anyhow!("[{section}]: {}", first_line(&e)))
}

/// The gist of a command-line error: its first line, without `error: `.
fn first_line(error: &clap::Error) -> String {
    let message = error.to_string();
    let first = message.lines().next().unwrap_or_default();
    first.trim_start_matches("error: ").to_owned()
}

/// A TOML table of options as command-line arguments, in key order.
fn options_to_args(table: &toml::Table) -> Result<Vec<String>> {
    let mut args = Vec::new();
    for (key, value) in table {
        let flag = format!("--{}", key.replace('_', "-"));
        let scalar = |value: &toml::Value| -> Result<String> {
            Ok(match value {
                toml::Value::String(s) => s.clone(),
                toml::Value::Integer(i) => i.to_string(),
                toml::Value::Float(f) => f.to_string(),
                other => bail!("option {key} = {other} is neither text nor a number"),
            })
        };
        match value {
            toml::Value::Boolean(true) => args.push(flag),
            toml::Value::Boolean(false) => {}
            toml::Value::Array(items) => {
                for item in items {
                    args.extend([flag.clone(), scalar(item)?]);
                }
            }
            other => args.extend([flag, scalar(other)?]),
        }
    }
    Ok(args)
}

/// Command-line options as a TOML table: [`options_to_args`] the other
/// way (`--mount board` is `mount = "board"`, a bare flag `true`, an
/// option given twice an array).
fn args_to_options(args: &[String]) -> toml::Table {
    let mut table = toml::Table::new();
    let mut args = args.iter().peekable();
    while let Some(arg) = args.next() {
        let key = arg.trim_start_matches("--").to_owned();
        let value = match args.next_if(|next| !next.starts_with("--")) {
            Some(value) => toml::Value::from(value.as_str()),
            None => toml::Value::from(true),
        };
        match table.get_mut(&key) {
            Some(toml::Value::Array(items)) => items.push(value),
            Some(first) => *first = toml::Value::Array(vec![first.clone(), value]),
            None => {
                table.insert(key, value);
            }
        }
    }
    table
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::option_value;

    const THREE_HOSTS: &str = r#"
        rig = "lab1"
        connect = ["tcp/127.0.0.1:7447"]
        config = "secured/{agent}.json5"
        [sim]
        seed = 3
        [protocol]
        foods = "apple"
        trials = 2
        [hosts]
        arm-pc = ["mic-board", "arm"]
        camera-pc = ["cam-overhead", "cam-side"]
        control-pc = ["conductor", "recorder", "analyzer"]
        [agents]
        arm = { kind = "arm" }
        mic-board = { kind = "mic", mount = "board" }
        cam-overhead = { kind = "camera" }
        cam-side = { kind = "camera", role = "side", fps = 15 }
        recorder = { kind = "recorder", out = "lab1.mcap", config = "/etc/pwf/rec.json5" }
        analyzer = { kind = "analyzer" }
        conductor = { kind = "conductor" }
    "#;

    fn rig() -> Rig {
        Rig::parse(THREE_HOSTS, Path::new("/deploy")).unwrap()
    }

    #[test]
    fn a_rig_written_as_a_file_reads_back_as_the_same_rig() {
        let mut rig = rig();
        rig.agents.insert(
            "ft".into(),
            AgentDef::exec(&["/opt/ft/ft_sensor", "--port", "/dev/ttyUSB0"], true),
        );
        let recorder = rig.agents.get_mut("recorder").unwrap();
        recorder.args.extend(["--split-size-mb".into(), "4".into()]);
        rig.hosts.get_mut("arm-pc").unwrap().push("ft".into());
        let text = rig.to_toml();
        let again = Rig::parse(&text, Path::new("/elsewhere")).unwrap();
        assert_eq!(again.to_toml(), text);
        for host in rig.hosts.keys() {
            let shown = |rig: &Rig| -> Vec<String> {
                let plan = rig.plan(host).unwrap();
                plan.local.iter().map(Planned::shown).collect()
            };
            assert_eq!(shown(&again), shown(&rig), "host {host}");
        }
        let options = args_to_options(&[
            "--tag".into(),
            "a".into(),
            "--tag".into(),
            "b".into(),
            "--repeat".into(),
        ]);
        assert_eq!(
            options_to_args(&options).unwrap(),
            ["--repeat", "--tag", "a", "--tag", "b"]
        );
    }

    #[test]
    fn a_rig_with_a_franka_runs_on_the_wall_clock_from_one_epoch_and_in_real_time() {
        let one_host = |speed: &str| {
            format!(
                "rig = \"lab1\"\nconnect = [\"tcp/127.0.0.1:7447\"]\n\
                 [protocol]\nfoods = \"banana\"\nspeed = \"{speed}\"\n\
                 [hosts]\nlab = [\"recorder\", \"arm\", \"mic-board\", \"cam-overhead\", \"conductor\"]\n\
                 [agents]\nrecorder = {{ kind = \"recorder\", out = \"r.mcap\" }}\n\
                 arm = {{ kind = \"franka\", robot = \"192.0.2.2\", board_z = 0.25 }}\n\
                 mic-board = {{ kind = \"mic\", mount = \"board\" }}\n\
                 cam-overhead = {{ kind = \"camera\", role = \"overhead\" }}\n\
                 conductor = {{ kind = \"conductor\" }}\n"
            )
        };
        let before = pwf_protocol::time::now_ns();
        let plan = Rig::parse(&one_host("1"), Path::new("/deploy"))
            .unwrap()
            .plan("lab")
            .unwrap();
        let epochs: BTreeSet<i64> = plan
            .local
            .iter()
            .filter_map(|p| option_value(&p.args, "epoch-ns"))
            .map(|e| e.parse().unwrap())
            .collect();
        // The simulated mic, camera and conductor share one epoch: now.
        assert_eq!(epochs.len(), 1, "{epochs:?}");
        assert!(*epochs.first().unwrap() >= before);
        let conductor = plan.local(Kind::Conductor).unwrap().args.join(" ");
        assert!(conductor.contains("--wall-clock --arm arm "), "{conductor}");
        assert!(!conductor.contains("--clocked arm"), "{conductor}");
        let franka = plan.local.iter().find(|p| p.kind == Kind::Franka).unwrap();
        assert!(franka
            .args
            .join(" ")
            .starts_with("agent franka --name arm --board-z 0.25 --robot 192.0.2.2"));
        let fast = Rig::parse(&one_host("max"), Path::new("/deploy")).unwrap_err();
        assert!(
            format!("{fast:#}").contains("speed must be 1, not max"),
            "{fast:#}"
        );
    }

    #[test]
    fn a_ros_2_arm_with_skills_is_the_rigs_arm_on_the_wall_clock() {
        let mapping = Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/ros2/franka.toml");
        let text = format!(
            "rig = \"lab1\"\nconnect = [\"tcp/127.0.0.1:7447\"]\n\
             [protocol]\nfoods = \"banana\"\nspeed = \"1\"\n\
             [hosts]\nlab = [\"recorder\", \"robot\", \"cam-overhead\", \"conductor\"]\n\
             [agents]\nrecorder = {{ kind = \"recorder\", out = \"r.mcap\" }}\n\
             robot = {{ kind = \"ros2\", mapping = \"{}\" }}\n\
             cam-overhead = {{ kind = \"camera\", role = \"overhead\" }}\n\
             conductor = {{ kind = \"conductor\" }}\n",
            mapping.display()
        );
        let plan = Rig::parse(&text, Path::new("/deploy"))
            .unwrap()
            .plan("lab")
            .unwrap();
        let conductor = plan.local(Kind::Conductor).unwrap().args.join(" ");
        assert!(
            conductor.contains("--wall-clock --arm robot "),
            "{conductor}"
        );
        let bridge = plan.local(Kind::Ros2).unwrap().args.join(" ");
        assert!(
            bridge.starts_with("agent ros2 --name robot --mapping "),
            "{bridge}"
        );
        // Without [skills] it only records: the conductor has no arm to drive.
        let dir = tempfile::tempdir().unwrap();
        let cameras = dir.path().join("cameras.toml");
        let camera_only = std::fs::read_to_string(&mapping).unwrap();
        let camera_only = &camera_only[camera_only.find("[[topic]]\n# image_transport").unwrap()..];
        std::fs::write(&cameras, camera_only.split("[skills]").next().unwrap()).unwrap();
        let text = text.replace(
            &mapping.display().to_string(),
            &cameras.display().to_string(),
        );
        let plan = Rig::parse(&text, Path::new("/deploy"))
            .unwrap()
            .plan("lab")
            .unwrap();
        let conductor = plan.local(Kind::Conductor).unwrap().args.join(" ");
        assert!(!conductor.contains("--arm robot"), "{conductor}");
    }

    #[test]
    fn a_host_starts_its_agents_with_their_options_and_the_rig_s_connection() {
        let plan = rig().plan("arm-pc").unwrap();
        let names: Vec<&str> = plan.local.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(names, ["mic-board", "arm"]);
        assert_eq!(
            plan.local[0].args.join(" "),
            "agent mic --name mic-board --mount board --rig lab1 --mode client \
             --connect tcp/127.0.0.1:7447 --config /deploy/secured/mic-board.json5 --seed 3"
        );
        assert_eq!(
            plan.sources,
            ["analyzer", "arm", "cam-overhead", "cam-side", "mic-board"]
        );
        assert!(plan.has_analyzer && plan.conductor_config.is_none());
    }

    #[test]
    fn the_conductor_is_told_whom_to_command_tick_and_wait_for() {
        let plan = rig().plan("control-pc").unwrap();
        let order: Vec<Kind> = plan.local.iter().map(|p| p.kind).collect();
        assert_eq!(order, [Kind::Recorder, Kind::Analyzer, Kind::Conductor]);
        let conductor = plan.local(Kind::Conductor).unwrap().args.join(" ");
        assert!(
            conductor.starts_with(
                "agent conductor --arm arm --overhead cam-overhead \
                 --clocked arm,cam-side,mic-board \
                 --wait-for analyzer,arm,cam-overhead,cam-side,mic-board,recorder \
                 --foods apple --trials 2 --rig lab1"
            ),
            "{conductor}"
        );
        let recorder = plan.local(Kind::Recorder).unwrap().args.join(" ");
        assert!(
            recorder.ends_with("--config /etc/pwf/rec.json5"),
            "{recorder}"
        );
        assert_eq!(
            plan.conductor_config,
            Some(PathBuf::from("/deploy/secured/conductor.json5"))
        );
    }

    #[test]
    fn a_program_of_the_users_own_gets_the_rig_in_its_environment() {
        let text = THREE_HOSTS.replace(
            "arm-pc = [\"mic-board\", \"arm\"]",
            "arm-pc = [\"mic-board\", \"arm\", \"ft\", \"gel\"]",
        )
            + "ft = { kind = \"exec\", command = [\"bin/ft\", \"--port\", \"/dev/ttyUSB0\"] }\n"
            + "gel = { kind = \"exec\", command = [\"gelsight\"], ticked = true }\n";
        let rig = Rig::parse(&text, Path::new("/deploy")).unwrap();
        let plan = rig.plan("arm-pc").unwrap();
        let ft = plan.local.iter().find(|p| p.name == "ft").unwrap();
        assert_eq!(
            ft.shown(),
            "PWF_RIG=lab1 PWF_CONFIG=/deploy/secured/ft.json5 PWF_MODE=client \
             PWF_CONNECT=tcp/127.0.0.1:7447 PWF_AGENT=ft /deploy/bin/ft --port /dev/ttyUSB0"
        );
        let gel = plan.local.iter().find(|p| p.name == "gel").unwrap();
        assert_eq!(
            gel.program,
            Some(PathBuf::from("gelsight")),
            "found on PATH"
        );
        let env: BTreeMap<&str, &str> = gel
            .env
            .iter()
            .map(|(k, v)| (k.as_str(), v.as_str()))
            .collect();
        assert_eq!((env["PWF_SEED"], env["PWF_AGENT"]), ("3", "gel"));
        assert!(env.contains_key("PWF_EPOCH_NS"));
        // Both are sources the recording must hold; only the ticked one is clocked.
        assert!(
            plan.sources.contains(&"ft".to_owned()) && plan.sources.contains(&"gel".to_owned())
        );
        let control = rig.plan("control-pc").unwrap();
        let conductor = control.local(Kind::Conductor).unwrap().args.join(" ");
        assert!(
            conductor.contains("--clocked arm,cam-side,gel,mic-board "),
            "{conductor}"
        );

        let error = |agent: &str| {
            let text = THREE_HOSTS.replace("\"arm\"]", "\"arm\", \"x\"]") + agent;
            format!("{:#}", Rig::parse(&text, Path::new(".")).unwrap_err())
        };
        assert_eq!(
            error("x = { kind = \"exec\" }\n"),
            "agent x: an exec agent needs a command, e.g. command = [\"./my_sensor\"]"
        );
        assert_eq!(
            error("x = { kind = \"exec\", command = [] }\n"),
            "agent x: command is empty: it needs at least the program"
        );
        assert_eq!(
            error("x = { kind = \"exec\", command = [\"a\"], mount = \"board\" }\n"),
            "agent x: an exec agent takes command, ticked and config, not mount"
        );
    }

    #[test]
    fn mistakes_are_one_line_naming_what_is_wrong() {
        let error = |text: &str| -> String {
            let rig = Rig::parse(text, Path::new("."));
            let message = match rig {
                Ok(rig) => format!("{:#}", rig.plan("arm-pc").unwrap_err()),
                Err(e) => format!("{e:#}"),
            };
            assert!(!message.contains('\n'), "{message}");
            message
        };
        let typo = THREE_HOSTS.replace("mount = \"board\"", "mout = \"board\"");
        assert!(
            error(&typo).starts_with("agent mic-board: unexpected argument '--mout'"),
            "{}",
            error(&typo)
        );
        let twice = THREE_HOSTS.replace(
            "[\"conductor\", \"recorder\"",
            "[\"arm\", \"conductor\", \"recorder\"",
        );
        assert_eq!(error(&twice), "arm is on two hosts, arm-pc and control-pc");
        let nowhere = THREE_HOSTS.replace("\"mic-board\", \"arm\"", "\"arm\"");
        assert_eq!(error(&nowhere), "agent mic-board is on no host");
        let renamed = THREE_HOSTS
            .replace("[\"conductor\",", "[\"boss\",")
            .replace("conductor = {", "boss = {");
        assert_eq!(
            error(&renamed),
            "the conductor must be named conductor (not boss)"
        );
        let unknown = THREE_HOSTS.replace("kind = \"arm\"", "kind = \"robot\"");
        assert!(
            error(&unknown).starts_with("agent arm: unknown variant `robot`"),
            "{}",
            error(&unknown)
        );
        let bad_toml = THREE_HOSTS.replace("trials = 2", "trials = ");
        assert!(
            error(&bad_toml).starts_with("line 9: "),
            "{}",
            error(&bad_toml)
        );
        assert!(Rig::parse(THREE_HOSTS, Path::new("."))
            .unwrap()
            .plan("laptop")
            .unwrap_err()
            .to_string()
            .starts_with("no host laptop in the rig (hosts: arm-pc, camera-pc, control-pc)"));
    }
}
