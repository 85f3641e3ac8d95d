//! `pwf certs`: everything a secured rig needs, from its rig file.
//!
//! The secured rig uses Zenoh's own mechanisms: QUIC, whose TLS 1.3 carries
//! client certificates both ways (mutual TLS), a user name and password per
//! identity checked by the router (`usrpwd`), and the router's
//! `access_control` keyed on both ([`acl`]).
//!
//! QUIC, not Zenoh's `tls/` link: that link reads and writes one rustls
//! stream from two tasks at once (zenoh issue #2557, open in 1.10.2), which
//! corrupts it; here it killed a recorder with SIGILL about one secured run
//! in twelve. QUIC's streams keep sending and receiving apart, and take the
//! same certificates and `transport.link.tls` settings.
//!
//! `pwf certs` writes, into one folder:
//!
//! - `ca.pem`, `ca.key`: the rig's certificate authority;
//! - `router.pem`, `router.key`: the router's certificate, naming every
//!   address agents dial it at;
//! - `NAME.pem`, `NAME.key`, `NAME.json5` for every agent of the rig file and
//!   every viewer: its certificate (common name = its name), key, and Zenoh
//!   client config (TLS, certificate, user and password);
//! - `users.txt`: the router's user/password dictionary;
//! - `zenohd.json5`: the router's config, with the access control.
//!
//! Keys and files holding passwords are written owner-only (0600).

mod acl;
mod pki;

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use rand::distr::{Alphanumeric, SampleString};
use serde_json::json;

use crate::rig::{Kind, Rig};
use acl::{Identity, Role};

/// Options of `pwf certs`.
#[derive(Debug, clap::Args)]
pub struct CertsArgs {
    /// The rig file whose agents get an identity each.
    #[arg(long, value_name = "FILE")]
    pub rig_file: PathBuf,
    /// An address (IP or DNS name) agents dial the router at (repeatable):
    /// the router's certificate names each, and it listens on each IP.
    #[arg(long = "router-address", value_name = "ADDRESS", required = true)]
    pub router_addresses: Vec<String>,
    /// The router's QUIC (UDP) port.
    #[arg(long, default_value_t = 7447)]
    pub port: u16,
    /// A read-only identity, for a laptop or a dashboard (repeatable).
    #[arg(long = "viewer", value_name = "NAME", default_value = "viewer")]
    pub viewers: Vec<String>,
    /// A router interface viewers reach it by (Wi-Fi, a second NIC;
    /// repeatable): what the router sends out on it is dropped when the
    /// link is full, never waited for, so a slow laptop cannot hold the
    /// rig back (see deploy/README.md).
    #[arg(long = "viewer-interface", value_name = "NAME")]
    pub viewer_interfaces: Vec<String>,
    /// Where the files are written.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Where the files will be on the rig's machines, as the configs name
    /// them (default: OUT, made absolute).
    #[arg(long, value_name = "DIR")]
    pub install_dir: Option<PathBuf>,
}

/// The router's QoS rule for `interfaces`, which viewers reach it by:
/// publications it sends out on them become droppable, so a viewer's full
/// link drops what it would have received instead of stalling the router
/// (and, behind it, the arm) for up to zenoh's `wait_before_close`. The
/// same rule as deploy/zenohd-lan.json5's.
fn viewers_never_block(interfaces: &[String]) -> serde_json::Value {
    json!({
        "network": [{
            "id": "viewers_never_block_the_rig",
            "interfaces": interfaces,
            "messages": ["put", "delete"],
            "flows": ["egress"],
            "overwrite": { "congestion_control": "drop" },
        }],
    })
}

/// The role an agent of a rig file gets.
fn role_of(kind: Kind) -> Role {
    match kind {
        // A program of the user's publishes its own streams, as a sensor
        // does; so does a ROS 2 bridge on the pwf side (its ROS side's keys
        // are outside pwf's ACL: docs/ros2.md).
        Kind::Arm | Kind::Franka | Kind::Ros2 | Kind::Camera | Kind::Mic | Kind::Exec => {
            Role::Sensor
        }
        Kind::Recorder => Role::Recorder,
        Kind::Analyzer => Role::Analyzer,
        Kind::Conductor => Role::Conductor,
    }
}

fn write(path: &Path, text: &str, secret: bool) -> Result<()> {
    use std::io::Write;
    use std::os::unix::fs::PermissionsExt;
    let context = || format!("writing {}", path.display());
    let mut file = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .open(path)
        .with_context(context)?;
    // Set before writing, also on a file that existed with other modes.
    let mode = if secret { 0o600 } else { 0o644 };
    file.set_permissions(std::fs::Permissions::from_mode(mode))
        .with_context(context)?;
    file.write_all(text.as_bytes()).with_context(context)
}

/// Names of the files `pwf certs` writes for the rig itself: an identity of
/// the same name would overwrite them.
const RESERVED: [&str; 4] = ["ca", "router", "users", "zenohd"];

/// `quic/<address>:<port>`, with an IPv6 address in brackets.
fn quic_endpoint(address: &str, port: u16) -> String {
    match address.parse::<std::net::IpAddr>() {
        Ok(std::net::IpAddr::V6(v6)) => format!("quic/[{v6}]:{port}"),
        _ => format!("quic/{address}:{port}"),
    }
}

fn json5(value: &serde_json::Value) -> String {
    serde_json::to_string_pretty(value).expect("JSON values serialize") + "\n"
}

/// Writes the secured rig's material and prints what was written.
pub fn run(args: &CertsArgs) -> Result<()> {
    let rig = Rig::load(&args.rig_file)?;
    let mut identities: Vec<Identity> = rig
        .agents
        .iter()
        .map(|(name, agent)| Identity {
            name: name.clone(),
            role: role_of(agent.kind),
        })
        .collect();
    for viewer in &args.viewers {
        pwf_protocol::keys::AgentName::new(viewer).with_context(|| format!("--viewer {viewer}"))?;
        if identities.iter().any(|i| i.name == *viewer) {
            bail!("--viewer {viewer} is already an identity of the rig");
        }
        identities.push(Identity {
            name: viewer.clone(),
            role: Role::Viewer,
        });
    }
    if let Some(clash) = identities
        .iter()
        .find(|i| RESERVED.contains(&i.name.as_str()))
    {
        bail!(
            "an identity may not be named {}: pwf certs writes {}.* for the rig itself",
            clash.name,
            clash.name
        );
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let installed = match &args.install_dir {
        Some(dir) => dir.clone(),
        None => std::fs::canonicalize(&args.out)?,
    };
    let at = |file: &str| installed.join(file).display().to_string();

    let ca = pki::Authority::new(&format!("pwf {} rig CA", rig.name))?;
    write(&args.out.join("ca.pem"), &ca.cert_pem(), false)?;
    write(&args.out.join("ca.key"), &ca.key_pem(), true)?;
    let router = ca.issue("router", &args.router_addresses)?;
    write(&args.out.join("router.pem"), &router.cert_pem, false)?;
    write(&args.out.join("router.key"), &router.key_pem, true)?;

    let endpoint = quic_endpoint(&args.router_addresses[0], args.port);
    let mut users = String::new();
    for identity in &identities {
        let name = &identity.name;
        let issued = ca.issue(name, &[])?;
        write(
            &args.out.join(format!("{name}.pem")),
            &issued.cert_pem,
            false,
        )?;
        write(&args.out.join(format!("{name}.key")), &issued.key_pem, true)?;
        let password = Alphanumeric.sample_string(&mut rand::rng(), 24);
        users.push_str(&format!("{name}:{password}\n"));
        let client = json!({
            "mode": "client",
            "connect": { "endpoints": [endpoint] },
            "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
            "transport": {
                "link": {
                    "protocols": ["quic"],
                    "tls": {
                        "root_ca_certificate": at("ca.pem"),
                        "enable_mtls": true,
                        "connect_certificate": at(&format!("{name}.pem")),
                        "connect_private_key": at(&format!("{name}.key")),
                        "verify_name_on_connect": true,
                    },
                },
                "auth": { "usrpwd": { "user": name, "password": password } },
            },
        });
        write(
            &args.out.join(format!("{name}.json5")),
            &json5(&client),
            true,
        )?;
    }
    write(&args.out.join("users.txt"), &users, true)?;

    let listen: Vec<String> = args
        .router_addresses
        .iter()
        .filter(|a| a.parse::<std::net::IpAddr>().is_ok())
        .map(|a| quic_endpoint(a, args.port))
        .collect();
    if listen.is_empty() {
        bail!("give the router's IP address as one --router-address: it listens on it");
    }
    let mut router_config = json!({
        "mode": "router",
        "listen": { "endpoints": listen },
        "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
        "timestamping": { "enabled": { "router": true, "peer": true, "client": true } },
        "adminspace": { "enabled": true, "permissions": { "read": true, "write": false } },
        "transport": {
            "link": {
                "protocols": ["quic"],
                "tls": {
                    "root_ca_certificate": at("ca.pem"),
                    "listen_certificate": at("router.pem"),
                    "listen_private_key": at("router.key"),
                    "enable_mtls": true,
                    "verify_name_on_connect": true,
                },
            },
            "auth": { "usrpwd": { "dictionary_file": at("users.txt") } },
        },
        "access_control": acl::access_control(&rig.name, &identities),
    });
    if !args.viewer_interfaces.is_empty() {
        router_config["qos"] = viewers_never_block(&args.viewer_interfaces);
    }
    write(
        &args.out.join("zenohd.json5"),
        &json5(&router_config),
        false,
    )?;
    println!(
        "wrote the CA, the router's certificate and config (zenohd.json5, listening on {}), \
         and a certificate, key and Zenoh config for each of {} into {}",
        listen.join(", "),
        identities
            .iter()
            .map(|i| i.name.as_str())
            .collect::<Vec<_>>()
            .join(", "),
        args.out.display()
    );
    Ok(())
}
