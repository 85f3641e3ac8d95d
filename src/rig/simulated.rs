//! The simulated rig of `pwf rig up --sim`: every agent on one host.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{anyhow, Context, Result};

use super::{AgentDef, Kind, Rig, UpArgs};

/// A wrist camera of the cutting rig (`role` knife-wrist or tongs-wrist):
/// low-rate and small.
fn wrist_camera(role: &str) -> AgentDef {
    AgentDef::new(
        Kind::Camera,
        &[
            "--role", role, "--fps", "5", "--width", "320", "--height", "240",
        ],
    )
}

/// The simulated rig of `pwf rig up --sim` on one host, [`LOCAL_HOST`],
/// whose agents join `endpoint`.
pub fn simulated_rig(args: &UpArgs, endpoint: &str, recording: &Path) -> Result<Rig> {
    let (width, height) = args
        .side_size
        .split_once('x')
        .and_then(|(w, h)| Some((w.parse::<u32>().ok()?, h.parse::<u32>().ok()?)))
        .ok_or_else(|| anyhow!("--side-size {:?} is not WIDTHxHEIGHT", args.side_size))?;
    let out = recording.to_str().context("--out is not UTF-8")?;
    let (fps, width, height) = (
        args.side_fps.to_string(),
        width.to_string(),
        height.to_string(),
    );
    let mut analyzer = AgentDef::new(Kind::Analyzer, &[]);
    for (flag, path) in [
        ("--pca", &args.pca),
        ("--cut-pca", &args.cut_pca),
        ("--models", &args.models),
    ] {
        if let Some(path) = path {
            let path = path
                .to_str()
                .with_context(|| format!("{flag} is not UTF-8"))?;
            analyzer.args.extend([flag.into(), path.into()]);
        }
    }
    let agents: BTreeMap<String, AgentDef> = [
        ("recorder", AgentDef::new(Kind::Recorder, &["--out", out])),
        ("arm", AgentDef::new(Kind::Arm, &[])),
        (
            "cam-overhead",
            AgentDef::new(Kind::Camera, &["--role", "overhead"]),
        ),
        (
            "cam-side",
            AgentDef::new(
                Kind::Camera,
                &[
                    "--role", "side", "--fps", &fps, "--width", &width, "--height", &height,
                ],
            ),
        ),
        ("mic-board", AgentDef::new(Kind::Mic, &["--mount", "board"])),
        ("mic-hand", AgentDef::new(Kind::Mic, &["--mount", "hand"])),
        ("analyzer", analyzer),
        ("conductor", AgentDef::new(Kind::Conductor, &[])),
    ]
    .into_iter()
    .chain(
        // The cutting rig: knife and tongs, each with its microphone and
        // a low-rate wrist camera.
        [
            ("knife", AgentDef::new(Kind::Arm, &["--tool", "knife"])),
            ("tongs", AgentDef::new(Kind::Arm, &["--tool", "tongs"])),
            ("mic-knife", AgentDef::new(Kind::Mic, &["--mount", "knife"])),
            ("mic-tongs", AgentDef::new(Kind::Mic, &["--mount", "tongs"])),
            ("cam-knife", wrist_camera("knife-wrist")),
            ("cam-tongs", wrist_camera("tongs-wrist")),
        ]
        .into_iter()
        .filter(|_| args.protocol.cutting),
    )
    .map(|(name, agent)| (name.to_owned(), agent))
    .collect();
    Ok(Rig {
        name: args.rig.clone(),
        connect: vec![endpoint.to_owned()],
        config: None,
        sim_args: args.world.to_args(),
        protocol_args: args.protocol.to_args(),
        hosts: [(LOCAL_HOST.to_owned(), agents.keys().cloned().collect())].into(),
        agents,
    })
}

/// The one host of `pwf rig up --sim`.
pub const LOCAL_HOST: &str = "local";
