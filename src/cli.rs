//! The command line: every subcommand of `pwf` and what runs it. The
//! binary (`src/main.rs`) parses it and calls [`dispatch`]; the rig file's
//! agents are checked against it as `pwf` would parse them.

use crate::{
    bench, dataset, eval, features, foxglove_bridge, franka_sim, info, live, mfcc, progress, rig,
    ros2_bag, secure,
};
use anyhow::Result;
use clap::{Parser, Subcommand};

/// A distributed sensing fabric for robots that learn food by playing with it.
#[derive(Parser)]
#[command(name = "pwf", version, about)]
pub struct Cli {
    #[command(subcommand)]
    command: Commands,
}

#[derive(Subcommand)]
enum Commands {
    /// Start a rig, run the protocol, and record it.
    Rig {
        #[command(subcommand)]
        command: RigCommand,
    },
    /// Run one agent process.
    Agent {
        #[command(subcommand)]
        agent: AgentCommand,
    },
    /// Record the rig's key space to MCAP until interrupted.
    Record(pwf_recorder::record::RecordArgs),
    /// Publish a recording back on its keys.
    Play(pwf_recorder::replay::PlayArgs),
    /// Show a recording's channels, counts, rates, duration and gaps.
    Info(info::InfoArgs),
    /// Rebuild a complete recording from one cut off by a crash.
    Recover {
        /// The damaged file.
        input: std::path::PathBuf,
        /// Where to write the complete one.
        output: std::path::PathBuf,
    },
    /// List live agents and their streams.
    Ls(live::LsArgs),
    /// Decode and print samples live, with per-stream rate and gaps.
    Tap(live::TapArgs),
    /// Measure every live agent's clock offset and round-trip time.
    Clock(live::ClockArgs),
    /// Emergency stop: every agent of the rig halts its motion now.
    Stop(live::StopArgs),
    /// Serve the live rig to Foxglove over its WebSocket protocol.
    Foxglove(foxglove_bridge::FoxgloveArgs),
    /// A simulated Franka FR3 (franka-sim, MuJoCo) with a food item, for
    /// `pwf agent franka` to play with.
    FrankaSim(franka_sim::FrankaSimArgs),
    /// A microphone agent, as `pwf agent mic`; `pwf mic --list` shows the
    /// input devices to capture from.
    Mic(pwf_agents::microphone::MicArgs),
    /// MFCCs of a WAV file, exactly as librosa computes them, into a .npy.
    Mfcc(mfcc::MfccArgs),
    /// The paper's per-trial features (P, A_play, labels) from recordings.
    Features(features::FeaturesArgs),
    /// Write recordings out as a dataset in the paper's layout (folders by
    /// food, slice and trial: WAV, PNG, CSV, labels.json).
    Export(dataset::export::ExportArgs),
    /// Read a dataset in the paper's layout back into a recording.
    Import(dataset::import::ImportArgs),
    /// The paper's evaluation end to end: embeddings, Table 1, Table 2, Figure 7.
    Eval(Box<eval::EvalArgs>),
    /// One scorecard over `pwf eval` reports of several world seeds.
    EvalSummary(eval::summary::SummaryArgs),
    /// Measure pwf against its baselines (`pwf bench fabric`).
    Bench(bench::BenchArgs),
    /// A secured rig's CA, certificates, Zenoh configs and access control.
    Certs(secure::CertsArgs),
    /// Recordings as a ROS 2 bag (MCAP of CDR) for ros2 bag play and rosbags.
    Ros2Bag(ros2_bag::Ros2BagArgs),
}

#[derive(Subcommand)]
enum RigCommand {
    /// Start the agents and the recorder, run the protocol, write the MCAP.
    Up(Box<rig::UpArgs>),
    /// Check a rig file and show what a host would start.
    Check(rig::CheckArgs),
}

#[derive(Subcommand)]
enum AgentCommand {
    /// A simulated 7-DoF arm with the playing skills.
    Arm(pwf_agents::arm::ArmArgs),
    /// A Franka FR3 or Panda over its own network protocol (FCI).
    Franka(pwf_agents::franka::FrankaArgs),
    /// A camera (overhead RGB-D or side view): simulated or an image folder.
    Camera(pwf_agents::camera::CameraArgs),
    /// A contact microphone: simulated, a WAV file, or a real device.
    Mic(pwf_agents::microphone::MicArgs),
    /// A ROS 2 robot's topics as pwf streams (rmw_zenoh or ros2dds).
    Ros2(pwf_agents::ros2::Ros2Args),
    /// The conductor: runs the playing protocol once.
    Conductor(pwf_agents::conductor::ConductorArgs),
    /// The live analyzer: each trial's features as it ends.
    Analyzer(pwf_analyzer::agent::AnalyzerArgs),
}

/// What is logged when no variable says: warnings, and pwf's own progress.
const DEFAULT_LOG: &str = "warn,pwf=info";

/// The log filter from `RUST_LOG`, as every Rust program reads it, or its
/// alias `PWF_LOG`, which wins when both are set; a filter that does not
/// parse is an error naming its variable.
fn log_filter(
    pwf_log: Option<String>,
    rust_log: Option<String>,
) -> Result<tracing_subscriber::EnvFilter, String> {
    let (variable, directives) = match (pwf_log, rust_log) {
        (Some(pwf), _) => ("PWF_LOG", pwf),
        (None, Some(rust)) => ("RUST_LOG", rust),
        (None, None) => return Ok(tracing_subscriber::EnvFilter::new(DEFAULT_LOG)),
    };
    tracing_subscriber::EnvFilter::try_new(&directives).map_err(|e| {
        format!("{variable}={directives:?} is not a log filter ({e}): logging {DEFAULT_LOG}")
    })
}

/// Logs to stderr, filtered by `RUST_LOG` or `PWF_LOG` ([`log_filter`]).
pub fn init_logging() {
    let filter = log_filter(
        std::env::var("PWF_LOG").ok(),
        std::env::var("RUST_LOG").ok(),
    )
    .unwrap_or_else(|why| {
        eprintln!("warning: {why}");
        tracing_subscriber::EnvFilter::new(DEFAULT_LOG)
    });
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .init();
}

/// Runs the subcommand `cli` names.
pub async fn dispatch(cli: Cli) -> Result<()> {
    match cli.command {
        Commands::Rig { command } => match command {
            RigCommand::Up(args) => rig::up(*args).await,
            RigCommand::Check(args) => rig::check(&args),
        },
        Commands::Agent { agent } => match agent {
            AgentCommand::Arm(args) => pwf_agents::arm::run(args).await,
            AgentCommand::Franka(args) => pwf_agents::franka::run(args).await,
            AgentCommand::Camera(args) => pwf_agents::camera::run(args).await,
            AgentCommand::Mic(args) => pwf_agents::microphone::run(args).await,
            AgentCommand::Ros2(args) => pwf_agents::ros2::run(args).await,
            AgentCommand::Conductor(args) => pwf_agents::conductor::run(args).await,
            AgentCommand::Analyzer(args) => pwf_analyzer::agent::run(args).await,
        },
        Commands::Record(args) => {
            let summary = pwf_recorder::record::run(args).await?;
            pwf_recorder::record::print_summary(&summary);
            Ok(())
        }
        Commands::Play(args) => {
            let summary = pwf_recorder::replay::run(args).await?;
            println!(
                "played {} messages on {} topics",
                summary.messages, summary.topics
            );
            Ok(())
        }
        Commands::Info(args) => info::run(&args),
        Commands::Recover { input, output } => {
            let size = std::fs::metadata(&input).map_or(0, |m| m.len());
            let progress = progress::Progress::new("recovering", size, progress::Unit::Bytes);
            let recovered =
                pwf_recorder::recover::recover(&input, &output, |at| progress.set(at, None))?;
            progress.finish();
            print!("{}", recovery_report(&recovered, &output));
            Ok(())
        }
        Commands::Ls(args) => live::ls(args).await,
        Commands::Tap(args) => live::tap(args).await,
        Commands::Clock(args) => live::clock(args).await,
        Commands::Stop(args) => live::stop(args).await,
        Commands::Mic(args) => pwf_agents::microphone::run(args).await,
        Commands::Foxglove(args) => foxglove_bridge::run(args).await,
        Commands::FrankaSim(args) => franka_sim::run(args).await,
        Commands::Bench(args) => bench::run(args).await,
        Commands::Mfcc(args) => mfcc::run(&args),
        Commands::Features(args) => features::run(&args),
        Commands::Eval(args) => eval::run(&args),
        Commands::EvalSummary(args) => eval::summary::run(&args),
        Commands::Ros2Bag(args) => {
            let written = ros2_bag::run(&args)?;
            println!(
                "wrote {} ROS 2 messages on {} topics into {} ({} samples of types ROS has no message for left out)",
                written.messages,
                written.topics,
                args.out.display(),
                written.left_out
            );
            Ok(())
        }
        Commands::Export(args) => {
            let trials = dataset::export::run(&args)?;
            println!("exported {trials} trials into {}", args.out.display());
            Ok(())
        }
        Commands::Import(args) => {
            let trials = dataset::import::run(&args)?;
            println!("imported {trials} trials into {}", args.out.display());
            Ok(())
        }
        Commands::Certs(args) => secure::run(&args),
    }
}

/// What `pwf recover` salvaged and lost, a line each.
fn recovery_report(r: &pwf_recorder::recover::Recovered, output: &std::path::Path) -> String {
    let mut out = format!(
        "recovered {} messages into {}\n",
        r.messages,
        output.display()
    );
    if r.truncated {
        out += &format!(
            "the input was cut off: {} bytes at its end held no whole record\n",
            r.torn_tail
        );
    }
    if !r.damaged.is_empty() {
        let at: Vec<String> = r
            .damaged
            .iter()
            .map(|(offset, len)| format!("{len} bytes at offset {offset}"))
            .collect();
        out += &format!(
            "skipped {} damaged stretches, {} bytes: {}\n",
            r.damaged.len(),
            r.damaged_bytes(),
            at.join(", ")
        );
    }
    if r.orphans > 0 {
        out += &format!(
            "left out {} messages whose channel was defined in a damaged stretch\n",
            r.orphans
        );
    }
    out += &format!(
        "samples missing by seq in the recovered streams: {}\n",
        r.missed
    );
    out
}

/// The exit status for error `e`: [`EXIT_EXISTS`] when it refused to
/// overwrite a recording, 1 otherwise.
pub fn exit_code(e: &anyhow::Error) -> i32 {
    let exists = e.chain().any(|cause| {
        matches!(
            cause.downcast_ref::<pwf_recorder::Error>(),
            Some(pwf_recorder::Error::Exists { .. })
        )
    });
    if exists {
        EXIT_EXISTS
    } else {
        1
    }
}

/// Exit status of a run that refused to overwrite an existing recording,
/// so that a service manager can tell it from a crash and not restart
/// into it (`RestartPreventExitStatus=3` in `deploy/systemd`).
const EXIT_EXISTS: i32 = 3;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_two_options_of_a_command_share_a_flag() {
        // Every subcommand flattens the connection options, `-c -m -e -l`
        // among them: clap checks each command for clashes.
        <Cli as clap::CommandFactory>::command().debug_assert();
    }

    #[test]
    fn rust_log_sets_the_filter_pwf_log_wins_and_a_bad_one_is_named() {
        let shown = |pwf: Option<&str>, rust: Option<&str>| {
            log_filter(pwf.map(Into::into), rust.map(Into::into)).map(|f| f.to_string())
        };
        let default = tracing_subscriber::EnvFilter::new(DEFAULT_LOG).to_string();
        assert_eq!(shown(None, None).unwrap(), default);
        assert_eq!(shown(None, Some("debug")).unwrap(), "debug");
        assert_eq!(
            shown(Some("pwf=trace"), Some("debug")).unwrap(),
            "pwf=trace"
        );
        let bad = shown(None, Some("pwf=loud")).unwrap_err();
        assert!(
            bad.starts_with("RUST_LOG=\"pwf=loud\" is not a log filter"),
            "{bad}"
        );
    }
}
