//! What every simulated agent shares: the seed and epoch options, the
//! lock-step `@tick` protocol, and the scene as the ticks describe it.
//!
//! A simulated agent publishes, on each tick, every sample whose capture
//! time falls in `(previous until_ns, until_ns]`, computing it from the
//! [`world`](crate::world) for the tick's scene, then replies. Because data
//! depends only on (seed, scene, time), a run is identical at any speed.

use std::sync::Arc;

use anyhow::Result;
use pwf_protocol::keys::ControlKey;
use pwf_protocol::messages::{Action, ActionPhase, CommandReply, Scene, SimTick, Trial};
use zenoh::handlers::FifoChannelHandler;
use zenoh::query::{Query, Queryable};

use crate::runtime::{self, query_body, Agent, OnCommand};
use crate::world::cut::CutPlan;
use crate::world::plan::{slice_position_m, ActionPlan, Kinematics};

/// Options of every simulated agent.
#[derive(Debug, Clone, clap::Args)]
pub struct SimArgs {
    /// World seed: the same seed gives the same data.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Rig clock at the start of the run, ns since the UNIX epoch.
    #[arg(long, default_value_t = 1_767_225_600_000_000_000)]
    pub epoch_ns: i64,
}

impl SimArgs {
    /// These options as command-line arguments, for a child process.
    pub fn to_args(&self) -> Vec<String> {
        vec![
            "--seed".into(),
            self.seed.to_string(),
            "--epoch-ns".into(),
            self.epoch_ns.to_string(),
        ]
    }
}

/// What the current action plans: a playing skill of the arm, or the
/// knife's cut (shared, as the microphones keep it to render its sound).
#[derive(Debug, Clone)]
pub enum Plan {
    /// Push, reset, grasp, release or a capture.
    Play(ActionPlan),
    /// The cut of the slice.
    Cut(Arc<CutPlan>),
}

impl Plan {
    /// The plan of `action` on `trial`'s slice.
    pub fn new(seed: u64, trial: &Trial, action: Action) -> Self {
        match action {
            Action::Cut => Plan::Cut(Arc::new(CutPlan::new(seed, trial))),
            _ => Plan::Play(ActionPlan::new(seed, trial, action)),
        }
    }
}

/// Longest step of rig time one tick may take: the conductor's ticks are
/// tens of milliseconds.
pub const MAX_TICK_NS: i64 = 60_000_000_000;

/// The scene and clock as the ticks received so far describe them.
pub struct SimState {
    seed: u64,
    /// End of the last window published, ns.
    until_ns: i64,
    scene: Option<Scene>,
    plan: Option<(ActionPhase, Plan)>,
}

impl SimState {
    /// A state before the first tick: nothing published yet.
    pub fn new(args: &SimArgs) -> Self {
        Self {
            seed: args.seed,
            until_ns: args.epoch_ns - 1,
            scene: None,
            plan: None,
        }
    }

    /// Why `tick` cannot be taken, if it cannot: a scene the world cannot
    /// simulate, or a step longer than [`MAX_TICK_NS`] (each step's samples
    /// are made at once: a tick to the end of time would never end).
    pub fn check(&self, tick: &SimTick) -> Result<(), String> {
        if let Some(scene) = &tick.scene {
            crate::world::catalog::check_simulable(&scene.trial)?;
        }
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

    /// Takes a tick: returns the window `(from, to]` to publish and updates
    /// the scene (and the arm plan, when a new action began).
    pub fn advance(&mut self, tick: &SimTick) -> (i64, i64) {
        let from = self.until_ns;
        self.until_ns = self.until_ns.max(tick.until_ns);
        let phase = tick.scene.as_ref().and_then(|s| s.phase.clone());
        match (&phase, &tick.scene) {
            (Some(phase), Some(scene)) => {
                let current = self.plan.as_ref().map(|(p, _)| p);
                if current != Some(phase) {
                    let plan = Plan::new(self.seed, &scene.trial, phase.action);
                    self.plan = Some((phase.clone(), plan));
                }
            }
            _ => self.plan = None,
        }
        self.scene = tick.scene.clone();
        (from, self.until_ns)
    }

    /// The current scene.
    pub fn scene(&self) -> Option<&Scene> {
        self.scene.as_ref()
    }

    /// The world seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// The current action's plan and its start, if an action is under way.
    pub fn plan(&self) -> Option<(&ActionPhase, &Plan)> {
        self.plan.as_ref().map(|(phase, plan)| (phase, plan))
    }

    /// The playing arm's kinematics at capture time `t_ns` within the
    /// current window (at home while the knife cuts).
    pub fn kinematics_at(&self, t_ns: i64) -> Kinematics {
        match &self.plan {
            Some((phase, Plan::Play(plan))) => plan.at((t_ns - phase.start_ns) as f64 * 1e-9),
            _ => home_kinematics(self.seed, self.scene.as_ref().map(|s| &s.trial)),
        }
    }

    /// The cut under way at capture time `t_ns`, and how far into it that
    /// is, s; none outside a cut, when the knife and tongs wait at home.
    pub fn cut_at(&self, t_ns: i64) -> Option<(&CutPlan, f64)> {
        match &self.plan {
            Some((phase, Plan::Cut(plan))) => Some((plan, (t_ns - phase.start_ns) as f64 * 1e-9)),
            _ => None,
        }
    }
}

/// The arm at home above the trial's slice (or the board's centre), gripper open.
pub fn home_kinematics(seed: u64, trial: Option<&Trial>) -> Kinematics {
    Kinematics::home(trial.map_or([0.5, 0.0], |t| slice_position_m(seed, t)))
}

/// Capture times on a regular grid: sample `k` at `epoch + k·10⁹/rate`.
/// Yields, per window, the indices and times not yet published.
pub struct Grid {
    epoch_ns: i64,
    numerator_ns: i64,
    denominator: i64,
    next: u64,
}

impl Grid {
    /// A grid of `rate_hz` samples per second from `epoch_ns` (rate as a
    /// fraction `per_s / per`, e.g. 15 per 1 s, or 100 chunks per 1 s).
    pub fn new(epoch_ns: i64, per_s: u32) -> Self {
        Self {
            epoch_ns,
            numerator_ns: 1_000_000_000,
            denominator: i64::from(per_s),
            next: 0,
        }
    }

    /// Capture time of sample `k`.
    pub fn time_of(&self, k: u64) -> i64 {
        self.epoch_ns + (k as i64 * self.numerator_ns) / self.denominator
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

/// What a simulated agent does on each tick and each command.
#[allow(async_fn_in_trait)]
pub trait SimAgent: OnCommand {
    /// Publishes every sample in `(from, to]` for the state's scene.
    async fn on_tick(&mut self, state: &SimState, from_ns: i64, to_ns: i64) -> Result<()>;
}

/// Runs a simulated agent until SIGINT/SIGTERM: serves `@tick` (if
/// `ticked`) and `@cmd`, answering `Status` itself.
pub async fn serve<A: SimAgent>(
    agent: &Agent,
    args: &SimArgs,
    ticked: bool,
    mut sim: A,
) -> Result<()> {
    let mut state = SimState::new(args);
    let ticks = if ticked {
        Some(agent.control(ControlKey::Tick).await?)
    } else {
        None
    };
    let commands = agent.control(ControlKey::Cmd).await?;
    agent.announce().await?;
    let shutdown = runtime::shutdown_signal();
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            _ = &mut shutdown => return Ok(()),
            query = next_query(ticks.as_ref()) => {
                let query = query?;
                // A tick that does not decode, or names a scene the world
                // cannot simulate, is refused: it must not stop the agent.
                let tick = query_body::<SimTick>(&query)
                    .map_err(|e| format!("{e:#}"))
                    .and_then(|tick| state.check(&tick).map(|()| tick));
                let reply = match tick {
                    Ok(tick) => {
                        let (from, to) = state.advance(&tick);
                        match sim.on_tick(&state, from, to).await {
                            Ok(()) => CommandReply::done(to),
                            Err(e) => CommandReply::refused(format!("{e:#}")),
                        }
                    }
                    Err(why) => CommandReply::refused(why),
                };
                agent.reply(&query, ControlKey::Tick, &reply).await?;
            }
            query = commands.recv_async() => {
                let query = query.map_err(|e| anyhow::anyhow!("command queryable closed: {e}"))?;
                runtime::answer_command(agent, query, &mut sim).await?;
            }
        }
    }
}

async fn next_query(ticks: Option<&Queryable<FifoChannelHandler<Query>>>) -> Result<Query> {
    match ticks {
        Some(q) => q
            .recv_async()
            .await
            .map_err(|e| anyhow::anyhow!("tick queryable closed: {e}")),
        None => std::future::pending().await,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
