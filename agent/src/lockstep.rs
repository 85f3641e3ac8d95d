//! The rig's lock-step clock: agents that publish on the conductor's ticks.
//!
//! A simulated rig has no wall clock of its own. The conductor sends every
//! clocked agent a [`SimTick`] on `@tick`: the rig time `until_ns` and the
//! scene (trial, action) at that time. The agent publishes every sample
//! whose capture time falls in `(previous until_ns, until_ns]` (a
//! [`Window`]) and only then replies, so the conductor's next tick starts
//! once all of this one's samples are out. Because what an agent publishes
//! depends only on the ticks, a run is the same at any clock speed.
//!
//! [`serve_lock_step`] runs that loop, and `@cmd` beside it; [`Grid`] gives
//! capture times on a regular grid, each in exactly one window.

use std::future::Future;

use pwf_protocol::keys::ControlKey;
use pwf_protocol::messages::{CommandReply, SimTick};
use zenoh::handlers::FifoChannelHandler;
use zenoh::query::{Query, Queryable};

use crate::error::{chain, BoxError, Error, Result};
use crate::runtime::{shutdown_signal, Agent};
use crate::serve::{answer_command, query_body, OnCommand};

/// The rig clock at the start of the run, ns since the UNIX epoch, as
/// `pwf rig up` hands it to a clocked `exec` agent.
pub const EPOCH_ENV: &str = "PWF_EPOCH_NS";
/// The world's seed, as `pwf rig up` hands it to a clocked `exec` agent.
pub const SEED_ENV: &str = "PWF_SEED";

/// What `pwf rig up` hands a clocked (`ticked = true`) `exec` agent besides
/// its connection: where the rig clock starts, and the world's seed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RigClock {
    /// The rig clock at the start of the run, ns since the UNIX epoch: the
    /// agent's [`LockStep::new`].
    pub epoch_ns: i64,
    /// The world's seed, for an agent that simulates what it publishes.
    pub seed: u64,
}

impl RigClock {
    /// From [`EPOCH_ENV`] and [`SEED_ENV`].
    pub fn from_env() -> Result<Self> {
        Self::from_vars(|name| std::env::var(name).ok())
    }

    fn from_vars(var: impl Fn(&str) -> Option<String>) -> Result<Self> {
        let read = |name: &str| {
            var(name).ok_or_else(|| {
                Error::Options(format!(
                    "{name} is not set: `pwf rig up` sets it for an agent with `ticked = true`"
                ))
            })
        };
        let epoch = read(EPOCH_ENV)?;
        let epoch_ns = epoch.parse().map_err(|_| {
            Error::Options(format!(
                "{EPOCH_ENV}={epoch:?} is not ns since the UNIX epoch"
            ))
        })?;
        let seed = read(SEED_ENV)?;
        let seed = seed.parse().map_err(|_| {
            Error::Options(format!("{SEED_ENV}={seed:?} is not an unsigned integer"))
        })?;
        Ok(Self { epoch_ns, seed })
    }
}

/// Longest step of rig time one tick may take: the conductor's ticks are
/// tens of milliseconds, and each step's samples are made at once (a tick
/// to the end of time would never end).
pub const MAX_TICK_NS: i64 = 60_000_000_000;

/// The span of rig time one tick asks for: capture times in
/// `(from_ns, to_ns]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Window {
    /// End of the previous window (excluded), ns.
    pub from_ns: i64,
    /// End of this one (included), ns.
    pub to_ns: i64,
}

/// What an agent on the lock-step clock does on each tick.
pub trait OnTick: OnCommand {
    /// Why `tick` cannot be taken, if it cannot (a scene this agent cannot
    /// produce); it is refused and the clock does not move. By default
    /// every tick is taken.
    fn check(&self, _tick: &SimTick) -> Result<(), String> {
        Ok(())
    }

    /// Publishes every sample in `window`, for the tick's scene.
    fn on_tick(
        &mut self,
        tick: &SimTick,
        window: Window,
    ) -> impl Future<Output = Result<(), BoxError>> + Send;
}

/// The clock as the ticks taken so far have moved it.
#[derive(Debug, Clone)]
pub struct LockStep {
    /// End of the last window published, ns.
    until_ns: i64,
}

impl LockStep {
    /// A clock before its first tick, at `epoch_ns`: the first window
    /// includes the epoch itself.
    pub fn new(epoch_ns: i64) -> Self {
        Self {
            until_ns: epoch_ns - 1,
        }
    }

    /// Why `tick` cannot be taken, if it cannot: a step longer than
    /// [`MAX_TICK_NS`].
    pub fn check(&self, tick: &SimTick) -> Result<(), String> {
        let step = i128::from(tick.until_ns) - i128::from(self.until_ns);
        if step > i128::from(MAX_TICK_NS) {
            return Err(format!(
                "a tick of {:.3} s is longer than the {} s an agent takes at once",
                step as f64 * 1e-9,
                MAX_TICK_NS / 1_000_000_000
            ));
        }
        Ok(())
    }

    /// Takes `tick`: the window to publish. A tick that goes back in time
    /// (asked again) gives an empty window.
    pub fn advance(&mut self, tick: &SimTick) -> Window {
        let from_ns = self.until_ns;
        self.until_ns = self.until_ns.max(tick.until_ns);
        Window {
            from_ns,
            to_ns: self.until_ns,
        }
    }
}

/// Runs a clocked agent until SIGINT/SIGTERM: serves `@tick` from the rig
/// clock's `epoch_ns` and `@cmd`, announces it, answers `Status` itself.
/// A tick that does not decode, or that `handler` cannot take, is refused:
/// it must not stop the agent.
pub async fn serve_lock_step(
    agent: &Agent,
    epoch_ns: i64,
    handler: &mut impl OnTick,
) -> Result<()> {
    let mut clock = LockStep::new(epoch_ns);
    let ticks = agent.control(ControlKey::Tick).await?;
    let commands = agent.control(ControlKey::Cmd).await?;
    agent.announce().await?;
    let shutdown = shutdown_signal();
    tokio::pin!(shutdown);
    loop {
        // Commands first: an emergency stop must not wait behind ticks.
        tokio::select! {
            biased;
            _ = &mut shutdown => return Ok(()),
            query = next(&commands, "@cmd") => {
                answer_command(agent, query?, handler).await?;
            }
            query = next(&ticks, "@tick") => {
                let query = query?;
                let tick = query_body::<SimTick>(&query)
                    .map_err(|e| e.to_string())
                    .and_then(|tick| clock.check(&tick).map(|()| tick))
                    .and_then(|tick| handler.check(&tick).map(|()| tick));
                let reply = match tick {
                    Ok(tick) => {
                        let window = clock.advance(&tick);
                        match handler.on_tick(&tick, window).await {
                            Ok(()) => CommandReply::done(window.to_ns),
                            Err(e) => CommandReply::refused(chain(e.as_ref())),
                        }
                    }
                    Err(why) => CommandReply::refused(why),
                };
                agent.reply(&query, ControlKey::Tick, &reply).await?;
            }
        }
    }
}

async fn next(queryable: &Queryable<FifoChannelHandler<Query>>, what: &str) -> Result<Query> {
    queryable
        .recv_async()
        .await
        .map_err(Error::zenoh(format!("the {what} queryable closed")))
}

/// Capture times on a regular grid: sample `k` at `epoch + k·10⁹/rate`.
/// Yields, per window, the indices and times not yet published.
#[derive(Debug, Clone)]
pub struct Grid {
    epoch_ns: i64,
    per_s: i64,
    next: u64,
}

impl Grid {
    /// A grid of `per_s` samples per second from `epoch_ns`.
    pub fn new(epoch_ns: i64, per_s: u32) -> Self {
        Self {
            epoch_ns,
            per_s: i64::from(per_s),
            next: 0,
        }
    }

    /// Capture time of sample `k`.
    pub fn time_of(&self, k: u64) -> i64 {
        self.epoch_ns + (k as i64 * 1_000_000_000) / self.per_s
    }

    /// The next samples with capture time ≤ `until_ns`, as (index, time).
    pub fn take_until(&mut self, until_ns: i64) -> Vec<(u64, i64)> {
        let mut out = Vec::new();
        while self.time_of(self.next) <= until_ns {
            out.push((self.next, self.time_of(self.next)));
            self.next += 1;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rig_clock_is_read_from_what_rig_up_sets() {
        let vars = |epoch: &'static str| {
            move |name: &str| match name {
                EPOCH_ENV => Some(epoch.to_owned()),
                SEED_ENV => Some("7".to_owned()),
                _ => None,
            }
        };
        assert_eq!(
            RigClock::from_vars(vars("1767225600000000000")).unwrap(),
            RigClock {
                epoch_ns: 1_767_225_600_000_000_000,
                seed: 7
            }
        );
        assert_eq!(
            RigClock::from_vars(vars("soon")).unwrap_err().to_string(),
            "PWF_EPOCH_NS=\"soon\" is not ns since the UNIX epoch"
        );
        assert!(RigClock::from_vars(|_| None)
            .unwrap_err()
            .to_string()
            .contains("PWF_EPOCH_NS is not set"));
    }

    #[test]
    fn a_grid_yields_each_sample_once_whatever_the_windows() {
        let mut grid = Grid::new(1000, 15);
        let mut seen = Vec::new();
        for until in [1000, 50_000_000, 50_000_001, 1_000_000_999, 2_000_001_000] {
            seen.extend(grid.take_until(until));
        }
        let indices: Vec<u64> = seen.iter().map(|s| s.0).collect();
        assert_eq!(indices, (0..=30).collect::<Vec<_>>());
        assert_eq!(seen[15].1, 1_000_001_000);
    }

    #[test]
    fn windows_tile_the_rig_time_and_a_repeated_tick_adds_nothing() {
        let tick = |until_ns| SimTick {
            until_ns,
            scene: None,
        };
        let mut clock = LockStep::new(1000);
        let windows: Vec<Window> = [1500, 1500, 1200, 2000]
            .map(|t| clock.advance(&tick(t)))
            .into();
        let spans: Vec<(i64, i64)> = windows.iter().map(|w| (w.from_ns, w.to_ns)).collect();
        assert_eq!(
            spans,
            [(999, 1500), (1500, 1500), (1500, 1500), (1500, 2000)]
        );
        assert!(clock.check(&tick(2000 + MAX_TICK_NS)).is_ok());
        assert!(clock
            .check(&tick(2001 + MAX_TICK_NS))
            .unwrap_err()
            .contains("longer than the 60 s"));
    }
}
