//! The conductor: runs the playing protocol (and, with `--cutting`, the
//! cutting protocol) and drives the simulated clock.
//!
//! For each food, slice and trial it announces the trial, has the overhead
//! camera capture, commands push, reset, grasp and release on the arm,
//! captures again, and publishes trial and action start/end events that
//! bracket each action on the rig clock. With `--cutting`, each slice is
//! first cut off in a cutting trial of its own (capture, the knife's cut,
//! capture), which the slice's playing trials name as their `cut_trial`. Between commands it advances the
//! rig clock in lock-step ticks (see [`crate::sim`]), paced at `--speed`
//! times real time or as fast as the agents go (`--speed max`).

use std::collections::BTreeSet;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use pwf_protocol::codec;
use pwf_protocol::keys::{AgentName, ControlKey};
use pwf_protocol::messages::{
    Action, ActionPhase, Command, CommandReply, Event, EventKind, GoalState, GoalStatus, Scene,
    SimTick, Trial,
};
use zenoh::query::{ConsolidationMode, QueryTarget};

use crate::sim::SimArgs;
use crate::world::catalog::{self, Food};
use pwf_agent::ask::{attempt_timeout, ANSWER_TIMEOUT, RETRY_EVERY};
use pwf_agent::serve::serve_stop_only;
use pwf_agent::ConnectArgs;
use pwf_agent::{encoding_of, send_command_until_answered, Agent, Stream, StreamSpec};

/// Rig-clock step of one tick, ns.
pub const TICK_NS: i64 = 10_000_000;
/// Rig-clock step at `--speed max`, where pacing needs no fine grain: fewer
/// round trips, and each agent gets more work between them (500 ms records
/// the playing set about 12 % faster than 100 ms did); the data is the same
/// whatever the step.
pub const MAX_SPEED_TICK_NS: i64 = 500_000_000;
/// Rig-clock pause between trials, ns.
pub const BETWEEN_TRIALS_NS: i64 = 200_000_000;
/// How fast the rig clock runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Speed {
    /// `N` times real time.
    Factor(f64),
    /// As fast as the agents keep up.
    Max,
}

impl std::str::FromStr for Speed {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s == "max" {
            return Ok(Speed::Max);
        }
        match s.parse::<f64>() {
            Ok(f) if f > 0.0 && f.is_finite() => Ok(Speed::Factor(f)),
            _ => Err(format!(
                "speed {s:?} is neither a positive number nor 'max'"
            )),
        }
    }
}

impl std::fmt::Display for Speed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Speed::Factor(x) => write!(f, "{x}"),
            Speed::Max => f.write_str("max"),
        }
    }
}

/// Which foods, slices and trials a run covers.
#[derive(Debug, Clone, clap::Args)]
pub struct ProtocolArgs {
    /// Foods, comma-separated (`apple,bell-pepper`), or `all` for the paper's 21.
    #[arg(long, default_value = "apple,carrot")]
    pub foods: String,
    /// Slice numbers 1–10, comma-separated, or `all`.
    #[arg(long, default_value = "1")]
    pub slices: String,
    /// Trials per slice.
    #[arg(long, default_value_t = 1)]
    pub trials: u32,
    /// Add the boiled variant of every chosen food that has one.
    #[arg(long)]
    pub cooked: bool,
    /// Rig clock speed: a factor of real time (`1`, `10`) or `max`.
    #[arg(long, default_value = "1")]
    pub speed: Speed,
    /// Cut each slice off first (knife and tongs), then play it; with
    /// `--trials 0`, only cut.
    #[arg(long)]
    pub cutting: bool,
}

impl ProtocolArgs {
    /// These options as command-line arguments, for a child process.
    pub fn to_args(&self) -> Vec<String> {
        let mut args = vec![
            "--foods".into(),
            self.foods.clone(),
            "--slices".into(),
            self.slices.clone(),
            "--trials".into(),
            self.trials.to_string(),
            "--speed".into(),
            self.speed.to_string(),
        ];
        if self.cooked {
            args.push("--cooked".into());
        }
        if self.cutting {
            args.push("--cutting".into());
        }
        args
    }

    /// The trials of the run, in protocol order: food, then slice, then
    /// trial (a cutting run's cut of each slice before its trials).
    pub fn trials(&self) -> Result<Vec<Trial>> {
        let mut foods: Vec<Food> = if self.foods == "all" {
            catalog::raw_foods()
        } else {
            self.foods
                .split(',')
                .map(|name| {
                    catalog::food(name.trim(), false).ok_or_else(|| {
                        let known: Vec<String> =
                            catalog::raw_foods().into_iter().map(|f| f.slug()).collect();
                        anyhow!("unknown food {name:?}; known foods: {}", known.join(", "))
                    })
                })
                .collect::<Result<_>>()?
        };
        if self.cooked {
            let boiled: Vec<Food> = foods
                .iter()
                .filter_map(|f| catalog::food(&f.name, true))
                .collect();
            foods.extend(boiled);
        }
        let slices: Vec<u8> = if self.slices == "all" {
            (1..=catalog::SLICES_PER_FOOD).collect()
        } else {
            self.slices
                .split(',')
                .map(|s| match s.trim().parse::<u8>() {
                    Ok(n) if (1..=catalog::SLICES_PER_FOOD).contains(&n) => Ok(n),
                    _ => Err(anyhow!(
                        "slice {s:?} is not a number from 1 to {}",
                        catalog::SLICES_PER_FOOD
                    )),
                })
                .collect::<Result<_>>()?
        };
        if self.trials == 0 && !self.cutting {
            bail!("--trials must be at least 1 (0 only with --cutting, to cut without playing)");
        }
        let mut trials = Vec::new();
        for food in &foods {
            for &slice in &slices {
                let cut = self.cutting.then(|| catalog::cut_trial(food, slice));
                for trial in 0..self.trials {
                    trials.push(Trial {
                        cut_trial: cut.as_ref().map(|c| c.id.clone()),
                        ..catalog::trial(food, slice, trial)
                    });
                }
                if let Some(cut) = cut {
                    let first_play = trials.len() - self.trials as usize;
                    trials.insert(first_play, cut);
                }
            }
        }
        Ok(trials)
    }
}

/// Options of `pwf agent conductor`.
#[derive(Debug, Clone, clap::Args)]
pub struct ConductorArgs {
    #[command(flatten)]
    pub protocol: ProtocolArgs,
    /// The arm agent to command.
    #[arg(long, default_value = "arm")]
    pub arm: String,
    /// The knife arm agent to command (with `--cutting`).
    #[arg(long, default_value = "knife")]
    pub knife: String,
    /// The overhead camera agent to command.
    #[arg(long, default_value = "cam-overhead")]
    pub overhead: String,
    /// Agents that follow the rig clock (serve `@tick`), comma-separated.
    #[arg(long, default_value = "arm,cam-side,mic-board,mic-hand")]
    pub clocked: String,
    /// The rig clock is the wall clock: it starts at `--epoch-ns` (the
    /// rig's start, in the past) and keeps pace with the wall clock, so
    /// that events bracket what agents moving in real time (a Franka)
    /// did. Needs `--speed 1`.
    #[arg(long)]
    pub wall_clock: bool,
    /// Other agents to wait for before starting (the recorder), comma-separated.
    #[arg(long, default_value = "")]
    pub wait_for: String,
    #[command(flatten)]
    pub connect: ConnectArgs,
    #[command(flatten)]
    pub sim: SimArgs,
}

fn names(list: &str) -> Result<Vec<AgentName>> {
    list.split(',')
        .filter(|s| !s.trim().is_empty())
        .map(|s| Ok(AgentName::lookup(s.trim())?))
        .collect()
}

/// The rig clock as the conductor runs it.
struct RigClock<'a> {
    agent: &'a Agent,
    clock: Stream<SimTick>,
    clocked: BTreeSet<String>,
    speed: Speed,
    epoch_ns: i64,
    now_ns: i64,
    wall_start: Instant,
    /// Set by an emergency stop.
    stopped: Arc<AtomicBool>,
}

impl RigClock<'_> {
    /// The longest step of one tick at this speed.
    fn step_ns(&self) -> i64 {
        if self.speed == Speed::Max {
            MAX_SPEED_TICK_NS
        } else {
            TICK_NS
        }
    }

    /// Advances the clock to `target_ns` in ticks, with `scene` throughout.
    async fn advance_to(&mut self, target_ns: i64, scene: Option<&Scene>) -> Result<()> {
        while self.now_ns < target_ns {
            if self.stopped.load(Ordering::SeqCst) {
                bail!(
                    "emergency stop: the protocol ends at rig time {}",
                    self.now_ns
                );
            }
            let step = self.step_ns();
            let next = (self.now_ns + step).min(target_ns);
            if let Speed::Factor(factor) = self.speed {
                let due = Duration::from_secs_f64((next - self.epoch_ns) as f64 * 1e-9 / factor);
                tokio::time::sleep_until((self.wall_start + due).into()).await;
            }
            let tick = SimTick {
                until_ns: next,
                scene: scene.cloned(),
            };
            self.tick(&tick).await?;
            // The recorded clock keeps a 10 ms grid whatever the step, so
            // recordings are identical at any speed.
            let mut published = self.now_ns;
            while published < next {
                published = (published + TICK_NS).min(next);
                let sample = SimTick {
                    until_ns: published,
                    scene: tick.scene.clone(),
                };
                self.clock.publish(published, &sample).await?;
            }
            self.now_ns = next;
        }
        Ok(())
    }

    /// Sends one tick to every clocked agent and waits for all of them,
    /// asking again those that did not answer until [`ANSWER_TIMEOUT`].
    async fn tick(&self, tick: &SimTick) -> Result<()> {
        let deadline = Instant::now() + ANSWER_TIMEOUT;
        let mut missing = self.clocked.clone();
        loop {
            self.tick_once(tick, &mut missing, deadline).await?;
            if missing.is_empty() {
                return Ok(());
            }
            if Instant::now() + RETRY_EVERY >= deadline {
                let list: Vec<String> = missing.into_iter().collect();
                bail!(
                    "agents {} did not answer the tick to {}: are they running?",
                    list.join(", "),
                    tick.until_ns
                );
            }
            tracing::info!("asking {missing:?} again for the tick to {}", tick.until_ns);
            tokio::time::sleep(RETRY_EVERY).await;
        }
    }

    /// One round of a tick: every clocked agent that answers leaves `missing`.
    async fn tick_once(
        &self,
        tick: &SimTick,
        missing: &mut BTreeSet<String>,
        deadline: Instant,
    ) -> Result<()> {
        let selector = self.agent.rig().all_control(ControlKey::Tick);
        let replies = self
            .agent
            .session()
            .get(&selector)
            .payload(codec::encode(tick))
            .encoding(encoding_of::<SimTick>())
            .target(QueryTarget::All)
            .consolidation(ConsolidationMode::None)
            .timeout(attempt_timeout(deadline))
            .await
            .map_err(|e| anyhow!("sending tick: {e}"))?;
        while let Ok(reply) = replies.recv_async().await {
            // Agents answer failures in the reply's body; an error reply is
            // zenoh's (this attempt timed out), and whoever did not answer
            // stays missing and is asked again.
            let sample = match reply.result() {
                Ok(sample) => sample,
                Err(e) => {
                    tracing::info!("a tick attempt ended without every answer: {e:?}");
                    continue;
                }
            };
            let body: CommandReply = codec::decode_message(&sample.payload().to_bytes())?;
            let agent = sample
                .key_expr()
                .as_str()
                .split('/')
                .nth(2)
                .unwrap_or_default()
                .to_owned();
            if !body.ok {
                bail!(
                    "agent {agent} failed the tick to {}: {}",
                    tick.until_ns,
                    body.detail.unwrap_or_default()
                );
            }
            missing.remove(&agent);
        }
        Ok(())
    }
}

/// How often, in rig time, the conductor asks how a running goal stands
/// (at `--speed max`, every tick): a goal cancelled or stopped by someone
/// else is noticed that soon.
pub const RESULT_EVERY_NS: i64 = 100_000_000;

/// Gives goals ids unique to this conductor: its session id and a count.
struct GoalIds {
    prefix: String,
    next: u64,
}

impl GoalIds {
    fn new(agent: &Agent) -> Self {
        Self {
            prefix: format!("{}/{}", agent.name(), agent.session().zid()),
            next: 0,
        }
    }

    fn next(&mut self) -> String {
        self.next += 1;
        format!("{}/{}", self.prefix, self.next)
    }
}

/// Sends a goal to one agent's `@cmd` and returns how it stands; an agent
/// that does not answer is asked again until [`ANSWER_TIMEOUT`], which is
/// safe: it answers a goal asked again without carrying it out again.
async fn command(agent: &Agent, target: &AgentName, command: &Command) -> Result<GoalStatus> {
    let body = send_command_until_answered(agent.session(), agent.rig(), target, command).await?;
    match body.goal {
        Some(status) if body.ok => Ok(status),
        _ => bail!(
            "{target} refused {command:?}: {}",
            body.detail.unwrap_or_default()
        ),
    }
}

/// Runs the rig clock, with `scene`, until `target`'s goal is over, asking
/// how it stands every [`RESULT_EVERY_NS`] and at the end it expects;
/// returns when it ended. A goal that failed, was cancelled or stopped ends
/// the run.
async fn until_over(
    clock: &mut RigClock<'_>,
    target: &AgentName,
    mut status: GoalStatus,
    scene: &Scene,
) -> Result<i64> {
    loop {
        match status.state {
            GoalState::Succeeded => return Ok(status.end_ns.unwrap_or(clock.now_ns)),
            GoalState::Running => {}
            state => bail!(
                "{target}'s goal {} of {:?} was {state:?} at {}{}: the run stops",
                status.goal,
                scene.phase.as_ref().map(|p| p.action),
                status.end_ns.map_or("?".to_owned(), |t| t.to_string()),
                status.detail.map(|d| format!(" ({d})")).unwrap_or_default()
            ),
        }
        let every = RESULT_EVERY_NS.max(clock.step_ns());
        let next = match status.expected_end_ns {
            Some(end) if end > clock.now_ns => end.min(clock.now_ns + every),
            _ => clock.now_ns + every,
        };
        clock.advance_to(next, Some(scene)).await?;
        let ask = Command::Result {
            goal: status.goal.clone(),
        };
        status = command(clock.agent, target, &ask).await?;
    }
}

/// Waits until every agent in `names` has a liveliness token.
async fn wait_for_agents(agent: &Agent, names: &[AgentName]) -> Result<()> {
    let deadline = Instant::now() + ANSWER_TIMEOUT;
    loop {
        let alive = pwf_agent::live_agents(agent.session(), agent.rig()).await?;
        let missing: Vec<&str> = names
            .iter()
            .map(|n| n.as_str())
            .filter(|n| !alive.contains(*n))
            .collect();
        if missing.is_empty() {
            return Ok(());
        }
        if Instant::now() > deadline {
            bail!("agents {} never came up", missing.join(", "));
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

fn event(kind: EventKind, trial: Option<&Trial>, action: Option<Action>) -> Event {
    Event {
        kind,
        trial: trial.cloned(),
        action,
        detail: None,
    }
}

/// The instant the rig clock's epoch stands for: now, or with
/// `--wall-clock` the wall clock's own instant of the epoch.
fn wall_start(args: &ConductorArgs) -> Result<Instant> {
    if !args.wall_clock {
        return Ok(Instant::now());
    }
    if args.protocol.speed != Speed::Factor(1.0) {
        bail!("--wall-clock needs --speed 1, not {}", args.protocol.speed);
    }
    let since_epoch_ns = pwf_protocol::time::now_ns() - args.sim.epoch_ns;
    let since_epoch = u64::try_from(since_epoch_ns)
        .ok()
        .map(Duration::from_nanos)
        .filter(|d| *d < Duration::from_secs(3600))
        .ok_or_else(|| {
            anyhow!("--wall-clock: --epoch-ns must be the rig's start, within the last hour")
        })?;
    Ok(Instant::now() - since_epoch)
}

/// Runs the protocol once and returns; the agents keep running.
pub async fn run(args: ConductorArgs) -> Result<()> {
    let trials = args.protocol.trials()?;
    let arm = AgentName::new(&args.arm)?;
    let knife = AgentName::new(&args.knife)?;
    let overhead = AgentName::new(&args.overhead)?;
    let clocked = names(&args.clocked)?;
    let mut required = clocked.clone();
    required.extend([arm.clone(), overhead.clone()]);
    if args.protocol.cutting {
        required.push(knife.clone());
    }
    required.extend(names(&args.wait_for)?);

    let agent = Agent::start(&args.connect, "conductor", "conductor", "sim").await?;
    let lossless = StreamSpec {
        rate_hz: 0.0,
        units: "",
        lossless: true,
    };
    let events = agent
        .stream_on_key::<Event>(agent.rig().events_key(), lossless.clone())
        .await?;
    let clock = agent
        .stream_on_key::<SimTick>(
            agent.rig().clock_key(),
            StreamSpec {
                rate_hz: 1e9 / TICK_NS as f64,
                ..lossless
            },
        )
        .await?;
    // An emergency stop ends the protocol at its next tick.
    let stopped = Arc::new(AtomicBool::new(false));
    let stop_flag = stopped.clone();
    serve_stop_only(&agent, move || stop_flag.store(true, Ordering::SeqCst)).await?;
    agent.announce().await?;
    wait_for_agents(&agent, &required)
        .await
        .context("waiting for the rig")?;

    let mut clock = RigClock {
        agent: &agent,
        clock,
        clocked: clocked.iter().map(|n| n.to_string()).collect(),
        speed: args.protocol.speed,
        epoch_ns: args.sim.epoch_ns,
        now_ns: args.sim.epoch_ns,
        wall_start: wall_start(&args)?,
        stopped,
    };
    let mut goal_ids = GoalIds::new(&agent);
    let mut run_start = Event::run_start();
    // Nothing speed-dependent goes into the data: a run is the same at any speed.
    run_start.detail = Some(format!("{} trials", trials.len()));
    events.publish(clock.now_ns, &run_start).await?;
    for trial in &trials {
        tracing::info!("trial {}", trial.id);
        events
            .publish(
                clock.now_ns,
                &event(EventKind::TrialStart, Some(trial), None),
            )
            .await?;
        for &action in trial.kind.actions() {
            let start_ns = clock.now_ns;
            events
                .publish(
                    start_ns,
                    &event(EventKind::ActionStart, Some(trial), Some(action)),
                )
                .await?;
            let goal = goal_ids.next();
            let (by, asked) = match action {
                Action::CaptureBefore | Action::CaptureAfter => {
                    let capture = Command::Capture {
                        trial: trial.clone(),
                        action,
                        t_ns: start_ns,
                        goal,
                    };
                    (&overhead, capture)
                }
                _ => {
                    let skill = Command::Skill {
                        action,
                        trial: trial.clone(),
                        start_ns,
                        goal,
                    };
                    (if action == Action::Cut { &knife } else { &arm }, skill)
                }
            };
            let taken = command(&agent, by, &asked).await?;
            let scene = Scene {
                trial: trial.clone(),
                phase: Some(ActionPhase { action, start_ns }),
            };
            let end_ns = match until_over(&mut clock, by, taken, &scene).await {
                Ok(end_ns) => end_ns,
                Err(e) => {
                    // The trial's events say why the run stopped.
                    let why = Some(format!("{e:#}"));
                    let mut failed = event(EventKind::ActionEnd, Some(trial), Some(action));
                    failed.detail = why.clone();
                    events.publish(clock.now_ns, &failed).await?;
                    let mut end = event(EventKind::RunEnd, None, None);
                    end.detail = why;
                    events.publish(clock.now_ns, &end).await?;
                    return Err(e);
                }
            };
            clock.advance_to(end_ns, Some(&scene)).await?;
            events
                .publish(
                    clock.now_ns,
                    &event(EventKind::ActionEnd, Some(trial), Some(action)),
                )
                .await?;
        }
        events
            .publish(clock.now_ns, &event(EventKind::TrialEnd, Some(trial), None))
            .await?;
        let next = clock.now_ns + BETWEEN_TRIALS_NS;
        clock.advance_to(next, None).await?;
    }
    events
        .publish(clock.now_ns, &event(EventKind::RunEnd, None, None))
        .await?;
    tracing::info!(
        "run done: {} trials, {:.1} s of rig time",
        trials.len(),
        (clock.now_ns - clock.epoch_ns) as f64 * 1e-9
    );
    // Give late heartbeats a moment to go out before the session closes.
    tokio::time::sleep(Duration::from_millis(200)).await;
    Ok(agent.close().await?)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn protocol(foods: &str, slices: &str, trials: u32, cooked: bool) -> ProtocolArgs {
        ProtocolArgs {
            foods: foods.into(),
            slices: slices.into(),
            trials,
            cooked,
            speed: Speed::Max,
            cutting: false,
        }
    }

    #[test]
    fn a_cutting_run_cuts_each_slice_before_playing_it() {
        let run = ProtocolArgs {
            cutting: true,
            ..protocol("apple,carrot", "1,2", 2, false)
        };
        let trials = run.trials().unwrap();
        let ids: Vec<&str> = trials.iter().map(|t| t.id.as_str()).collect();
        assert_eq!(
            &ids[..6],
            [
                "apple/s01/cut",
                "apple/s01/t0",
                "apple/s01/t1",
                "apple/s02/cut",
                "apple/s02/t0",
                "apple/s02/t1"
            ]
        );
        assert_eq!(trials.len(), 2 * 2 * 3);
        assert_eq!(trials[0].kind, pwf_protocol::messages::TrialKind::Cut);
        assert_eq!(trials[2].cut_trial.as_deref(), Some("apple/s01/cut"));
        assert_eq!(trials[2].slice_type, trials[0].slice_type);
        let cut_only = ProtocolArgs {
            trials: 0,
            ..run.clone()
        };
        assert_eq!(cut_only.trials().unwrap().len(), 4);
        assert!(protocol("apple", "1", 0, false).trials().is_err());
    }

    #[test]
    fn the_full_playing_set_is_1050_trials_and_1330_with_boiled_foods() {
        assert_eq!(
            protocol("all", "all", 5, false).trials().unwrap().len(),
            1050
        );
        assert_eq!(
            protocol("all", "all", 5, true).trials().unwrap().len(),
            1050 + 7 * 50
        );
    }

    #[test]
    fn bad_protocol_options_are_clear_errors() {
        let err = protocol("apple,durian", "1", 1, false)
            .trials()
            .unwrap_err()
            .to_string();
        assert!(err.starts_with("unknown food \"durian\""), "{err}");
        let err = protocol("apple", "11", 1, false)
            .trials()
            .unwrap_err()
            .to_string();
        assert!(err.contains("not a number from 1 to 10"), "{err}");
        assert!("0".parse::<Speed>().is_err());
        assert_eq!("max".parse::<Speed>(), Ok(Speed::Max));
    }
}
