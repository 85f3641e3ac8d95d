//! What every simulated agent shares: the seed and epoch options, and the
//! scene and plan as the rig clock's ticks describe them.
//!
//! A simulated agent is on the lock-step clock of
//! [`pwf_agent::lockstep`]: on each tick it publishes every sample of the
//! tick's window, computing it from the [`world`](crate::world) for the
//! tick's scene, then replies. Because data depends only on (seed, scene,
//! time), a run is identical at any speed.

use std::future::Future;
use std::sync::Arc;

use anyhow::Result;
use pwf_agent::{
    serve_free_running, serve_lock_step, Agent, BoxError, Goals, OnCommand, OnTick, Window,
};
use pwf_protocol::messages::{Action, ActionPhase, Command, CommandReply, Scene, SimTick, Trial};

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

    /// These options as the environment of a program on the rig clock
    /// that is not `pwf` (see [`pwf_agent::lockstep::EPOCH_ENV`]).
    pub fn to_env(&self) -> Vec<(&'static str, String)> {
        vec![
            (pwf_agent::lockstep::SEED_ENV, self.seed.to_string()),
            (pwf_agent::lockstep::EPOCH_ENV, self.epoch_ns.to_string()),
        ]
    }
}

/// What the current action plans: a playing skill of the arm, or the
/// knife's cut (shared, as the microphones keep it to render its sound).
#[derive(Debug, Clone)]
pub enum Plan {
    /// Push, reset, grasp, release or a capture.
    Play(Box<ActionPlan>),
    /// The cut of the slice.
    Cut(Arc<CutPlan>),
}

impl Plan {
    /// The plan of `action` on `trial`'s slice.
    pub fn new(seed: u64, trial: &Trial, action: Action) -> Self {
        match action {
            Action::Cut => Plan::Cut(Arc::new(CutPlan::new(seed, trial))),
            _ => Plan::Play(Box::new(ActionPlan::new(seed, trial, action))),
        }
    }
}

/// The scene and plan as the ticks received so far describe them.
pub struct SimState {
    seed: u64,
    scene: Option<Scene>,
    plan: Option<(ActionPhase, Plan)>,
}

impl SimState {
    /// A state before the first tick: nothing published yet.
    pub fn new(args: &SimArgs) -> Self {
        Self {
            seed: args.seed,
            scene: None,
            plan: None,
        }
    }

    /// Why `tick` cannot be taken, if it cannot: a scene the world cannot
    /// simulate.
    pub fn check(&self, tick: &SimTick) -> Result<(), String> {
        match &tick.scene {
            Some(scene) => crate::world::catalog::check_simulable(&scene.trial),
            None => Ok(()),
        }
    }

    /// Takes a tick: updates the scene (and the arm plan, when a new action
    /// began).
    pub fn advance(&mut self, tick: &SimTick) {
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

/// What a simulated agent does on each tick and each command.
pub trait SimAgent: OnCommand {
    /// Publishes every sample in `window` for the state's scene.
    fn on_tick(
        &mut self,
        state: &SimState,
        window: Window,
    ) -> impl Future<Output = Result<()>> + Send;
}

/// A simulated agent on the lock-step clock: the world's state, moved by
/// each tick before the agent publishes from it.
struct Simulated<A> {
    state: SimState,
    agent: A,
}

impl<A: SimAgent> OnCommand for Simulated<A> {
    async fn on_command(&mut self, command: Command) -> Result<CommandReply, BoxError> {
        self.agent.on_command(command).await
    }

    fn goals(&mut self) -> Option<&mut Goals> {
        self.agent.goals()
    }

    async fn on_cancel(&mut self, goal: String) -> Result<(), BoxError> {
        self.agent.on_cancel(goal).await
    }

    async fn on_stop(&mut self) -> Result<(), BoxError> {
        self.agent.on_stop().await
    }
}

impl<A: SimAgent> OnTick for Simulated<A> {
    fn check(&self, tick: &SimTick) -> Result<(), String> {
        self.state.check(tick)
    }

    async fn on_tick(&mut self, tick: &SimTick, window: Window) -> Result<(), BoxError> {
        self.state.advance(tick);
        Ok(self.agent.on_tick(&self.state, window).await?)
    }
}

/// Runs a simulated agent until SIGINT/SIGTERM: on the rig clock's ticks
/// (if `ticked`; the overhead camera only captures when commanded) and
/// `@cmd`, answering `Status` itself.
pub async fn serve<A: SimAgent>(agent: &Agent, args: &SimArgs, ticked: bool, sim: A) -> Result<()> {
    let mut sim = Simulated {
        state: SimState::new(args),
        agent: sim,
    };
    if ticked {
        serve_lock_step(agent, args.epoch_ns, &mut sim).await?;
    } else {
        let idle = std::future::pending::<Result<(), BoxError>>();
        serve_free_running(agent, idle, &mut sim).await?;
    }
    Ok(())
}
