//! The Franka agent against the simulated FR3 of `pwf franka-sim`, which
//! speaks the real robot's protocol: the state stream, the push's force
//! threshold on soft and hard food, goals asked twice, cancel, stop, the
//! safety limits, and connections refused. One simulator at a time, and
//! never beside a multi-host lab ([`one_heavy_rig_at_a_time`]): it takes
//! 1–1.4 cores, and its gripper's port is fixed.

use std::io::{BufRead, BufReader};
use std::process::{Child, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use pwf::franka_sim::{FoodModel, BOARD_Z_M, FOOD_XY_M};
use pwf_agents::world::catalog;
use pwf_protocol::codec;
use pwf_protocol::messages::{Action, ArmState, Command, GoalState, GoalStatus, Trial};
use pwf_protocol::Sample;

use crate::common::*;

/// The home pose's height above the board in these tests, m: close to
/// franka-sim's start pose (8 cm), so that the moves are short.
const HOME_HEIGHT: &str = "0.1";

/// `pwf franka-sim` with one food item, ready; stopped (with the simulator)
/// when dropped.
struct Simulator {
    command: Child,
    /// The simulator's own pid.
    pid: i32,
}

impl Simulator {
    fn start(food: &str, slice: u8) -> Self {
        Self::start_with(food, slice, &[])
    }

    /// [`Simulator::start`] with more of `pwf franka-sim`'s options.
    fn start_with(food: &str, slice: u8, extra: &[&str]) -> Self {
        let mut command = pwf()
            .args(["franka-sim", "--food", food, "--slice", &slice.to_string()])
            .args(extra)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .spawn()
            .unwrap();
        let mut lines = BufReader::new(command.stdout.take().unwrap()).lines();
        let ready = lines
            .next()
            .unwrap_or_else(|| panic!("pwf franka-sim ended: {:?}", command.wait()))
            .unwrap();
        let pid = ready
            .strip_prefix("franka-sim ready: pid ")
            .and_then(|rest| rest.split(',').next())
            .and_then(|pid| pid.parse().ok())
            .unwrap_or_else(|| panic!("not the ready line: {ready}"));
        Self { command, pid }
    }

    /// Kills the simulator as a crash would, under the agent's feet.
    fn crash(&self) {
        // SAFETY: kill(2) on the simulator this test started.
        unsafe { libc::kill(self.pid, libc::SIGKILL) };
    }
}

impl Drop for Simulator {
    fn drop(&mut self) {
        terminate(&mut self.command);
    }
}

/// `pwf agent franka` on the simulator, with `extra` options (which may
/// put the food elsewhere with `--food-at`).
fn start_agent(endpoint: &str, model: &FoodModel, extra: &[&str]) -> KillOnDrop {
    let board_z = BOARD_Z_M.to_string();
    let food_at = format!("{},{}", FOOD_XY_M[0], FOOD_XY_M[1]);
    let approach = (model.thickness_m + 0.01).to_string();
    let mut args = vec![
        "agent",
        "franka",
        "--robot",
        "127.0.0.1:1337",
        "--board-z",
        &board_z,
        "--home-height",
        HOME_HEIGHT,
        "--approach-height",
        &approach,
    ];
    if !extra.contains(&"--food-at") {
        args.extend(["--food-at", &food_at]);
    }
    args.extend_from_slice(extra);
    KillOnDrop(spawn_pwf(&args, endpoint, Stdio::null()))
}

/// Arm states as they arrive.
type States = Arc<Mutex<Vec<Sample<ArmState>>>>;

/// Every arm state published, as it arrives.
fn collect_states(session: &zenoh::Session) -> (States, zenoh::pubsub::Subscriber<()>) {
    let states = Arc::new(Mutex::new(Vec::new()));
    let sink = states.clone();
    let subscriber = zenoh::Wait::wait(session.declare_subscriber("pwf/lab1/arm/state").callback(
        move |sample| {
            let state = codec::decode::<ArmState>(&sample.payload().to_bytes()).unwrap();
            sink.lock().unwrap().push(state);
        },
    ))
    .unwrap();
    (states, subscriber)
}

/// Goal `goal`: `action` on `trial`'s slice, starting now.
fn skill(action: Action, trial: &Trial, goal: &str) -> Command {
    Command::Skill {
        action,
        trial: trial.clone(),
        start_ns: pwf_protocol::time::now_ns(),
        goal: goal.into(),
    }
}

fn goal_of(session: &zenoh::Session, command: &Command) -> GoalStatus {
    let reply = try_command(session, "arm", command).expect("the arm answers");
    match reply.goal {
        Some(goal) => goal,
        None => panic!("no goal in {reply:?}"),
    }
}

/// Gives `action` as goal `goal` and waits until it is over.
fn run_goal(session: &zenoh::Session, goal: &str, action: Action, trial: &Trial) -> GoalStatus {
    let taken = goal_of(session, &skill(action, trial, goal));
    assert_eq!(taken.state, GoalState::Running, "{taken:?}");
    run_until_over(session, goal)
}

/// Asks how `goal` stands until it is over.
fn run_until_over(session: &zenoh::Session, goal: &str) -> GoalStatus {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let status = goal_of(session, &Command::Result { goal: goal.into() });
        if status.state.is_over() {
            return status;
        }
        assert!(Instant::now() < deadline, "{goal} still running after 60 s");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// The states captured in `[from_ns, to_ns]`.
fn between(
    states: &Mutex<Vec<Sample<ArmState>>>,
    from_ns: i64,
    to_ns: i64,
) -> Vec<Sample<ArmState>> {
    let states = states.lock().unwrap();
    states
        .iter()
        .filter(|s| (from_ns..=to_ns).contains(&s.t_ns))
        .cloned()
        .collect()
}

#[test]
fn the_state_streams_at_the_robots_rate_and_a_push_sinks_deeper_into_soft_food_than_hard() {
    let _one = one_heavy_rig_at_a_time();
    let zenohd = Zenohd::start();
    let session = zenoh_client(&zenohd.endpoint);
    let mut depths = Vec::new();
    for (food, slice) in [("banana", 5), ("carrot", 5)] {
        let model = FoodModel::of(food, false, slice).unwrap();
        let _simulator = Simulator::start(food, slice);
        if food == "banana" {
            // The FR3 speaks v10: an agent told it is a Panda (v5) says so.
            let output = pwf()
                .args([
                    "agent",
                    "franka",
                    "--robot",
                    "127.0.0.1:1337",
                    "--board-z",
                    "0.6",
                    "--model",
                    "panda",
                ])
                .args(on_router(&zenohd.endpoint))
                .output()
                .unwrap();
            let stderr = String::from_utf8_lossy(&output.stderr);
            assert!(!output.status.success());
            assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
            assert!(
                stderr.contains(
                    "Incompatible library version (server version: 10, library version: 5)"
                ),
                "{stderr}"
            );
        }
        let (states, _subscriber) = collect_states(&session);
        let mut agent = start_agent(&zenohd.endpoint, &model, &[]);
        wait_until("the Franka agent", || status(&session, "arm").is_some());
        std::thread::sleep(Duration::from_secs(1));

        // The stream: every state in order, at the robot's rate, in the
        // board frame, the gripper open. The simulator is not real time on
        // 2 shared cores (it has served 200 to 550 states a second in CI,
        // the real robot 1000), so the floor is a tenth of the robot's rate:
        // far above any camera's, far below a stalled stream's.
        let now = pwf_protocol::time::now_ns();
        let second = between(&states, now - 1_500_000_000, now - 500_000_000);
        assert!(second.len() > 100, "{} states in a second", second.len());
        for pair in second.windows(2) {
            assert_eq!(pair[1].seq, pair[0].seq + 1, "a gap in the stream");
            assert!(pair[1].t_ns > pair[0].t_ns, "capture times went back");
        }
        let idle = &second[0].body;
        assert!(
            (idle.ee_position_m[2] - 0.0826).abs() < 0.01,
            "{:?}",
            idle.ee_position_m
        );
        assert!(idle.joint_position_rad.iter().all(|q| q.is_finite()));
        assert!(
            (idle.gripper_width_m - 0.08).abs() < 0.005,
            "{}",
            idle.gripper_width_m
        );
        assert!(idle.wrench[2].abs() < 0.5, "{:?}", idle.wrench);

        // The push: it stops on 10 N, and Δz is the item's give.
        let trial = catalog::trial(&catalog::food(food, false).unwrap(), slice, 0);
        let started = pwf_protocol::time::now_ns();
        let pushed = run_goal(&session, "push-1", Action::Push, &trial);
        assert_eq!(pushed.state, GoalState::Succeeded, "{pushed:?}");
        let end_ns = pushed.end_ns.unwrap();
        let window = between(&states, started, end_ns);
        let (z_f, delta_z) = pwf_analyzer::proprio::push_depth(&window).unwrap();
        let peak = window.iter().map(|s| s.body.wrench[2]).fold(0.0, f64::max);
        println!(
            "{food}: push {:.1} s, z_f {:.1} mm, Δz {:.2} mm (the item's {:.2} mm), peak {peak:.1} N, {} states",
            (end_ns - started) as f64 * 1e-9,
            z_f * 1e3,
            delta_z * 1e3,
            10.0 / model.press_stiffness_n_m * 1e3,
            window.len()
        );
        // It stops on its force: once the reaction first reaches 10 N the
        // hand goes no deeper than the ramp's stop (a stiff item's contact
        // may still ring in the simulator: the peak is printed, not judged).
        let lowest = window
            .iter()
            .map(|s| s.body.ee_position_m[2])
            .fold(f64::INFINITY, f64::min);
        assert!(
            z_f - lowest < 0.0005,
            "the hand went {} m past 10 N",
            z_f - lowest
        );
        // The item's give under 10 N, within what the arm's own compliance
        // adds in the simulator.
        let expected = 10.0 / model.press_stiffness_n_m;
        assert!(
            (delta_z - expected).abs() < 0.001,
            "Δz {delta_z} m, the item gives {expected} m"
        );
        depths.push(delta_z);

        // Asked again: the first answer, and the arm stays where it is.
        let again = goal_of(&session, &skill(Action::Push, &trial, "push-1"));
        assert_eq!(
            (again.state, again.end_ns),
            (GoalState::Succeeded, Some(end_ns))
        );
        let asked_again = pwf_protocol::time::now_ns();
        std::thread::sleep(Duration::from_secs(1));
        let still = between(&states, asked_again, pwf_protocol::time::now_ns());
        let heights = still.iter().map(|s| s.body.ee_position_m[2]);
        let spread = heights.clone().fold(f64::MIN, f64::max) - heights.fold(f64::MAX, f64::min);
        assert!(
            spread < 0.001,
            "the arm moved {spread} m for a goal asked twice"
        );
        assert_eq!(terminate(&mut agent.0).code(), Some(0));
    }
    let [soft, hard] = depths[..] else {
        unreachable!()
    };
    assert!(
        soft > hard + 0.005,
        "soft Δz {soft} m against hard {hard} m"
    );
}

#[test]
fn a_robot_that_refuses_the_connection_is_one_error_line() {
    // Nothing listens on port 1.
    let output = pwf()
        .args([
            "agent",
            "franka",
            "--robot",
            "127.0.0.1:1",
            "--board-z",
            "0.6",
        ])
        .args(on_router("tcp/127.0.0.1:1"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success());
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains("cannot connect to the Franka at 127.0.0.1:1"),
        "{stderr}"
    );
    assert!(stderr.contains("refused"), "{stderr}");
}

/// The playing rig with the Franka agent as its arm, for one food on the
/// simulator: recorder, conductor, the simulated overhead camera and board
/// microphone as today.
fn franka_rig(
    endpoint: &str,
    recording: &std::path::Path,
    model: &FoodModel,
    food: &str,
    slice: u8,
) -> pwf::rig::Rig {
    let mut rig = sim_rig(
        endpoint,
        None,
        recording,
        protocol(food, &slice.to_string(), 1, "1"),
        &[(
            "lab",
            &["recorder", "arm", "cam-overhead", "mic-board", "conductor"],
        )],
    );
    for gone in ["cam-side", "mic-hand", "analyzer"] {
        rig.agents.remove(gone);
    }
    let approach = (model.thickness_m + 0.01).to_string();
    let board_z = BOARD_Z_M.to_string();
    let food_at = format!("{},{}", FOOD_XY_M[0], FOOD_XY_M[1]);
    rig.agents.insert(
        "arm".into(),
        pwf::rig::AgentDef::new(
            pwf::rig::Kind::Franka,
            &[
                "--robot",
                "127.0.0.1:1337",
                "--board-z",
                &board_z,
                "--food-at",
                &food_at,
                "--home-height",
                HOME_HEIGHT,
                "--approach-height",
                &approach,
                // The grasp closes on the item's middle.
                "--grasp-height",
                &(model.thickness_m / 2.0).to_string(),
            ],
        ),
    );
    rig
}

#[test]
fn a_playing_trial_on_the_simulated_franka_is_recorded_whole_and_gives_p() {
    let _one = one_heavy_rig_at_a_time();
    let zenohd = Zenohd::start();
    let dir = scratch("franka-rig");
    let mut p = Vec::new();
    for (food, slice) in [("banana", 5), ("carrot", 5)] {
        let model = FoodModel::of(food, false, slice).unwrap();
        let simulator = Simulator::start(food, slice);
        let run = dir.join(food);
        let recording = run.join("play.mcap");
        std::fs::create_dir_all(&run).unwrap();
        let rig_file = run.join("rig.toml");
        write_rig_file(
            &rig_file,
            &franka_rig(&zenohd.endpoint, &recording, &model, food, slice),
        );
        let started = Instant::now();
        let up = run_ok(
            pwf()
                .args(["rig", "up", "--rig-file"])
                .arg(&rig_file)
                .args(["--host", "lab", "--out"])
                .arg(&run),
        );
        let report = String::from_utf8_lossy(&up.stdout);
        assert!(
            report.contains("complete: every published sample is in the recording"),
            "{report}"
        );
        let simulator_cpu_s =
            pwf::rig::process_cpu_seconds(simulator.pid as u32).unwrap_or(f64::NAN);
        println!("{food}: the simulator used {simulator_cpu_s:.1} CPU s; the rig:\n{report}");
        let features = run.join("features");
        pwf_features(&recording, &features);
        let trials = trials_csv(&features);
        let row = trials.values().next().expect("one trial");
        let value = |column: &str| -> f64 {
            row[column]
                .parse()
                .unwrap_or_else(|_| panic!("{column} of {row:?}"))
        };
        let (z_f, delta_z, w_g) = (value("z_f_m"), value("delta_z_m"), value("w_g_m"));
        println!(
            "{food}: trial in {:.0} s; z_f {:.1} mm, Δz {:.2} mm, w_g {:.1} mm (item {:.0} mm thick)",
            started.elapsed().as_secs_f64(),
            z_f * 1e3,
            delta_z * 1e3,
            w_g * 1e3,
            model.thickness_m * 1e3
        );
        p.push((delta_z, w_g, model.thickness_m));
    }
    let [(soft_dz, soft_w, soft_h), (hard_dz, hard_w, hard_h)] = p[..] else {
        unreachable!()
    };
    assert!(
        soft_dz > hard_dz + 0.005,
        "soft Δz {soft_dz} m, hard {hard_dz} m"
    );
    // The hard item barely gives: the grasp's width is its size; the soft
    // one is squeezed narrower than its size.
    assert!(
        (hard_w - hard_h).abs() < 0.003,
        "w_g {hard_w} m of a {hard_h} m item"
    );
    assert!(soft_w < soft_h, "w_g {soft_w} m of a {soft_h} m item");
}

#[test]
fn a_cancel_or_a_stop_brings_the_arm_to_rest_and_each_limit_ends_a_push_safely() {
    let _one = one_heavy_rig_at_a_time();
    let zenohd = Zenohd::start();
    let session = zenoh_client(&zenohd.endpoint);
    let model = FoodModel::of("banana", false, 5).unwrap();
    let _simulator = Simulator::start("banana", 5);
    let trial = catalog::trial(&catalog::food("banana", false).unwrap(), 5, 0);
    let push = |goal: &str| skill(Action::Push, &trial, goal);
    let (states, _subscriber) = collect_states(&session);
    let at_rest_since = |from_ns: i64| {
        let after = between(&states, from_ns, i64::MAX);
        let heights = after.iter().map(|s| s.body.ee_position_m[2]);
        heights.clone().fold(f64::MIN, f64::max) - heights.fold(f64::MAX, f64::min)
    };

    let mut agent = start_agent(&zenohd.endpoint, &model, &[]);
    wait_until("the Franka agent", || status(&session, "arm").is_some());
    // Cancelled mid-way down: over at once, and the arm holds still.
    assert_eq!(goal_of(&session, &push("p1")).state, GoalState::Running);
    std::thread::sleep(Duration::from_millis(1500));
    let cancelled = goal_of(&session, &Command::Cancel { goal: "p1".into() });
    assert_eq!(cancelled.state, GoalState::Cancelled, "{cancelled:?}");
    let rest = pwf_protocol::time::now_ns();
    std::thread::sleep(Duration::from_secs(1));
    assert!(
        at_rest_since(rest) < 0.0005,
        "moved {} m after the cancel",
        at_rest_since(rest)
    );
    // Stopped: answered in time, goals refused until Resume.
    assert_eq!(goal_of(&session, &push("p2")).state, GoalState::Running);
    std::thread::sleep(Duration::from_millis(800));
    let asked = Instant::now();
    let stop = try_command(&session, "arm", &Command::Stop).unwrap();
    let answered = asked.elapsed();
    assert!(stop.ok, "{stop:?}");
    assert!(
        answered < Duration::from_millis(pwf_protocol::messages::STOP_ANSWER_WITHIN_MS),
        "{answered:?}"
    );
    assert_eq!(
        goal_of(&session, &Command::Result { goal: "p2".into() }).state,
        GoalState::Stopped
    );
    let rest = pwf_protocol::time::now_ns();
    std::thread::sleep(Duration::from_secs(1));
    assert!(
        at_rest_since(rest) < 0.0005,
        "moved {} m after the stop",
        at_rest_since(rest)
    );
    let refused = goal_of(&session, &push("p3"));
    assert_eq!(refused.state, GoalState::Failed, "{refused:?}");
    assert!(try_command(&session, "arm", &Command::Resume).unwrap().ok);
    assert_eq!(terminate(&mut agent.0).code(), Some(0));

    // Each limit ends a push with its reason, the arm within it.
    for (limit, why) in [
        (&["--max-force", "5"][..], "passed the 5 N limit"),
        (&["--motion-timeout", "1"][..], "timeout"),
        (&["--ceiling", "0.05"][..], "outside the workspace box"),
    ] {
        let mut agent = start_agent(&zenohd.endpoint, &model, limit);
        wait_until("the Franka agent", || status(&session, "arm").is_some());
        let goal = format!("limit-{}", limit[0]);
        let started = pwf_protocol::time::now_ns();
        let reply = try_command(&session, "arm", &push(&goal)).unwrap();
        let failed = match reply.goal.as_ref().map(|g| g.state) {
            Some(GoalState::Running) => run_until_over(&session, &goal),
            _ => reply.goal.clone().unwrap(),
        };
        assert_eq!(failed.state, GoalState::Failed, "{limit:?}: {failed:?}");
        assert!(
            failed.detail.as_deref().unwrap_or("").contains(why),
            "{limit:?}: {failed:?}"
        );
        let window = between(&states, started, pwf_protocol::time::now_ns());
        let peak = window.iter().map(|s| s.body.wrench[2]).fold(0.0, f64::max);
        assert!(peak < 8.0, "{limit:?}: {peak} N");
        assert_eq!(terminate(&mut agent.0).code(), Some(0));
    }
}

#[test]
fn a_simulator_killed_mid_push_fails_the_run_with_one_line_and_loses_nothing_recorded() {
    let _one = one_heavy_rig_at_a_time();
    let zenohd = Zenohd::start();
    let session = zenoh_client(&zenohd.endpoint);
    let dir = scratch("franka-crash");
    let model = FoodModel::of("banana", false, 5).unwrap();
    let simulator = Simulator::start("banana", 5);
    let recording = dir.join("play.mcap");
    let rig_file = dir.join("rig.toml");
    write_rig_file(
        &rig_file,
        &franka_rig(&zenohd.endpoint, &recording, &model, "banana", 5),
    );
    let (states, _subscriber) = collect_states(&session);
    let up = pwf()
        .args(["rig", "up", "--rig-file"])
        .arg(&rig_file)
        .args(["--host", "lab", "--out"])
        .arg(&*dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Down into the food: the push is under way.
    wait_until("the push", || {
        states
            .lock()
            .unwrap()
            .last()
            .is_some_and(|s| s.body.wrench[2] > 2.0)
    });
    simulator.crash();
    let up = up.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&up.stderr);
    assert!(!up.status.success(), "the run went on without its arm");
    let last = stderr.trim().lines().last().unwrap_or_default();
    assert!(last.contains("lost the Franka"), "{stderr}");
    // What the arm published before is all in the file, in order.
    let recorded = read(&recording);
    let seqs: Vec<u64> = recorded
        .messages
        .iter()
        .filter(|m| m.topic == "pwf/lab1/arm/state")
        .map(|m| codec::peek_seq(&m.data).unwrap())
        .collect();
    assert!(seqs.len() > 1000, "{} states recorded", seqs.len());
    assert_eq!(seqs, (0..seqs.len() as u64).collect::<Vec<_>>());
    let tapped = states.lock().unwrap().len();
    assert!(
        seqs.len() >= tapped,
        "{} recorded, {tapped} seen live",
        seqs.len()
    );
}

#[test]
fn a_reflex_fails_the_goal_and_the_arm_takes_goals_again_only_after_resume() {
    let _one = one_heavy_rig_at_a_time();
    let zenohd = Zenohd::start();
    let session = zenoh_client(&zenohd.endpoint);
    let model = FoodModel::of("banana", false, 5).unwrap();
    let _simulator = Simulator::start_with("banana", 5, &["--enforce-limits"]);
    let trial = catalog::trial(&catalog::food("banana", false).unwrap(), 5, 0);
    // "Food" beyond the FR3's reach, inside a box wide enough to go there:
    // the robot's joints hit their limits on the way.
    let mut agent = start_agent(
        &zenohd.endpoint,
        &model,
        &["--food-at", "1.1,0", "--reach", "0.7", "--max-speed", "0.2"],
    );
    wait_until("the Franka agent", || status(&session, "arm").is_some());
    let reflex = run_goal(&session, "too-far", Action::Reset, &trial);
    assert_eq!(reflex.state, GoalState::Failed, "{reflex:?}");
    let why = reflex.detail.clone().unwrap_or_default();
    assert!(
        why.contains("the robot stopped") && why.contains("reflex"),
        "{why}"
    );
    let refused = try_command(
        &session,
        "arm",
        &skill(Action::Reset, &trial, "before-resume"),
    )
    .unwrap();
    assert!(!refused.ok, "{refused:?}");
    assert!(
        refused
            .detail
            .as_deref()
            .unwrap_or("")
            .contains("send Resume"),
        "{refused:?}"
    );
    let resumed = try_command(&session, "arm", &Command::Resume).unwrap();
    assert!(resumed.ok, "{resumed:?}");
    let again = goal_of(&session, &skill(Action::Reset, &trial, "after-resume"));
    assert_eq!(again.state, GoalState::Running, "{again:?}");
    let cancelled = goal_of(
        &session,
        &Command::Cancel {
            goal: "after-resume".into(),
        },
    );
    assert!(cancelled.state.is_over(), "{cancelled:?}");
    assert_eq!(terminate(&mut agent.0).code(), Some(0));
}
