//! A lab of separate network hosts on this machine: one network namespace
//! per host, each joined by a veth pair to a bridge in the first (router)
//! namespace, on a /24 that exists only inside them. The multi-host tests
//! and `pwf bench multihost` start processes in a host with
//! [`Lab::command`] and cut and restore a host's link; the namespaces (with
//! every process left in them) go when the lab is dropped, also when a test
//! fails.
//!
//! Needs root and iproute2 (`.ci/run` installs it). The tests include this
//! file as a module of their own, so both use the same lab.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};

/// The lab's network, private to its namespaces.
const SUBNET: &str = "10.77.0";
/// Prefix of every namespace a lab creates, followed by the test's pid.
const PREFIX: &str = "pwft";

/// One host of the lab.
pub struct Host {
    /// The host's role name, e.g. `cameras`.
    pub name: String,
    /// Its network namespace.
    pub netns: String,
    /// Its address on the lab network.
    pub ip: String,
    /// The router's end of its link (in the router's namespace).
    port: String,
}

/// A set of network hosts; the first is the router.
pub struct Lab {
    hosts: Vec<Host>,
}

fn ip(args: &[&str]) -> Result<()> {
    let output = Command::new("ip")
        .args(args)
        .stdin(Stdio::null())
        .output()
        .context("running `ip`: is iproute2 installed?")?;
    if !output.status.success() {
        bail!(
            "ip {}: {} (a lab of network namespaces needs root)",
            args.join(" "),
            String::from_utf8_lossy(&output.stderr).trim()
        );
    }
    Ok(())
}

/// Gives `dev` in namespace `netns` the address `cidr` (`10.77.0.1/24`).
fn add_address(netns: &str, cidr: String, dev: &str) -> Result<()> {
    ip(&["-n", netns, "addr", "add", &cidr, "dev", dev])
}

/// Deletes namespaces left by lab tests whose process is gone (killed
/// before it could clean up), so they never pile up.
fn sweep_stale() {
    let Ok(listing) = Command::new("ip").args(["netns", "list"]).output() else {
        return;
    };
    for line in String::from_utf8_lossy(&listing.stdout).lines() {
        let name = line.split_whitespace().next().unwrap_or_default();
        let Some(rest) = name.strip_prefix(PREFIX) else {
            continue;
        };
        let pid: Option<u32> = rest.split('-').next().and_then(|p| p.parse().ok());
        if pid.is_some_and(|pid| !std::path::Path::new(&format!("/proc/{pid}")).exists()) {
            remove_namespace(name);
        }
    }
}

fn remove_namespace(netns: &str) {
    // Processes first: a namespace with live processes outlives `del`.
    if let Ok(pids) = Command::new("ip").args(["netns", "pids", netns]).output() {
        for pid in String::from_utf8_lossy(&pids.stdout).split_whitespace() {
            if let Ok(pid) = pid.parse::<i32>() {
                // SAFETY: kill(2); the pid was listed in the lab's namespace.
                unsafe {
                    libc::kill(pid, libc::SIGKILL);
                }
            }
        }
    }
    let _ = Command::new("ip").args(["netns", "del", netns]).status();
}

impl Lab {
    /// Creates the hosts, `names[0]` being the router at `10.77.0.1`;
    /// `label` tells this lab's namespaces from others' of the same process.
    pub fn new(label: &str, names: &[&str]) -> Result<Self> {
        sweep_stale();
        let pid = std::process::id();
        let hosts: Vec<Host> = names
            .iter()
            .enumerate()
            .map(|(i, name)| Host {
                name: (*name).to_owned(),
                netns: format!("{PREFIX}{pid}-{label}-{i}"),
                ip: format!("{SUBNET}.{}", i + 1),
                port: format!("port{i}"),
            })
            .collect();
        // Dropped on any error below: what was made so far goes.
        let lab = Self { hosts };
        for host in &lab.hosts {
            ip(&["netns", "add", &host.netns])?;
            ip(&["-n", &host.netns, "link", "set", "lo", "up"])?;
        }
        let router = &lab.hosts[0].netns;
        ip(&["-n", router, "link", "add", "br0", "type", "bridge"])?;
        add_address(router, format!("{SUBNET}.1/24"), "br0")?;
        ip(&["-n", router, "link", "set", "br0", "up"])?;
        for host in &lab.hosts[1..] {
            ip(&[
                "link",
                "add",
                "eth0",
                "netns",
                &host.netns,
                "type",
                "veth",
                "peer",
                "name",
                &host.port,
                "netns",
                router,
            ])?;
            ip(&[
                "-n", router, "link", "set", &host.port, "master", "br0", "up",
            ])?;
            add_address(&host.netns, format!("{}/24", host.ip), "eth0")?;
            ip(&["-n", &host.netns, "link", "set", "eth0", "up"])?;
        }
        Ok(lab)
    }

    /// The host named `name`; a name not in the lab is a bug of the caller.
    pub fn host(&self, name: &str) -> &Host {
        self.hosts
            .iter()
            .find(|h| h.name == name)
            .unwrap_or_else(|| panic!("no host {name} in the lab"))
    }

    /// The router's address.
    pub fn router_ip(&self) -> &str {
        &self.hosts[0].ip
    }

    /// The router host's name.
    pub fn router_name(&self) -> &str {
        &self.hosts[0].name
    }

    /// `program` to be run on host `name`.
    pub fn command(&self, name: &str, program: impl AsRef<std::ffi::OsStr>) -> Command {
        let mut command = Command::new("ip");
        command
            .args(["netns", "exec", &self.host(name).netns])
            .arg(program)
            .stdin(Stdio::null());
        command
    }

    /// Waits until `server`, started on the router host, listens on `port`
    /// there, over TCP or UDP (QUIC); its exit, or 20 s without it, is an
    /// error.
    pub fn wait_for_router_port(&self, server: &mut Child, port: u16) -> Result<()> {
        self.wait_for_port(self.router_name(), server, port)
    }

    /// [`Lab::wait_for_router_port`] for a server on host `name`.
    pub fn wait_for_port(&self, name: &str, server: &mut Child, port: u16) -> Result<()> {
        let deadline = Instant::now() + Duration::from_secs(20);
        let filter = format!("sport = :{port}");
        loop {
            if server.try_wait()?.is_some() {
                bail!("the server on lab host {name} exited at start");
            }
            let listening = self
                .command(name, "ss")
                .args(["-Hlntu", &filter])
                .output()?;
            if listening.status.success() && !listening.stdout.is_empty() {
                return Ok(());
            }
            if Instant::now() > deadline {
                bail!(
                    "nothing listened on {}:{port} within 20 s",
                    self.host(name).ip
                );
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// Moves host `name` off the lab's bridge onto a link of its own to the
    /// router, on a subnet of its own, whose router end is the interface
    /// `interface`: as a laptop that reaches the router over Wi-Fi, not
    /// the rig's switch. Returns the router's address on that link.
    #[allow(dead_code)]
    pub fn give_own_link(&mut self, name: &str, interface: &str) -> Result<String> {
        let router = self.hosts[0].netns.clone();
        let index = self
            .hosts
            .iter()
            .position(|h| h.name == name)
            .unwrap_or_else(|| panic!("no host {name} in the lab"));
        let host = &mut self.hosts[index];
        let subnet = format!("10.77.{index}");
        let router_ip = format!("{subnet}.1");
        ip(&["-n", &router, "link", "set", &host.port, "down", "nomaster"])?;
        ip(&["-n", &router, "link", "set", &host.port, "name", interface])?;
        host.port = interface.to_owned();
        add_address(&router, format!("{router_ip}/24"), interface)?;
        ip(&["-n", &router, "link", "set", interface, "up"])?;
        host.ip = format!("{subnet}.2");
        ip(&["-n", &host.netns, "addr", "flush", "dev", "eth0"])?;
        add_address(&host.netns, format!("{}/24", host.ip), "eth0")?;
        Ok(router_ip)
    }

    /// Limits what the router sends to host `name` to `rate` (tc's units,
    /// e.g. `1mbit`) with a token bucket: a slow link, as far as the
    /// router is concerned (its queue toward the host fills).
    #[allow(dead_code)]
    pub fn limit_rate_to(&self, name: &str, rate: &str) -> Result<()> {
        let port = &self.host(name).port;
        let output = Command::new("tc")
            .args(["-n", &self.hosts[0].netns, "qdisc", "add", "dev", port])
            .args([
                "root", "tbf", "rate", rate, "burst", "16kb", "latency", "100ms",
            ])
            .stdin(Stdio::null())
            .output()
            .context("running `tc`: is iproute2 installed?")?;
        if !output.status.success() {
            bail!(
                "tc on {port}: {}",
                String::from_utf8_lossy(&output.stderr).trim()
            );
        }
        Ok(())
    }

    /// Sets host `name`'s link `up` or down at the router: taking it down
    /// is a network partition. (The multi-host tests use it.)
    #[allow(dead_code)]
    pub fn set_link(&self, name: &str, up: bool) -> Result<()> {
        let host = self.host(name);
        let state = if up { "up" } else { "down" };
        ip(&["-n", &self.hosts[0].netns, "link", "set", &host.port, state])
    }
}

impl Drop for Lab {
    fn drop(&mut self) {
        for host in self.hosts.iter().rev() {
            remove_namespace(&host.netns);
        }
    }
}
