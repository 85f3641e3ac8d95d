//! The Franka agent against the simulated FR3 of `pwf franka-sim`, which
//! speaks the real robot's protocol: the state stream, the push's force
//! threshold on soft and hard food, goals asked twice, cancel, stop, the
//! safety limits, and connections refused. One simulator at a time: it
//! takes 1–1.4 cores and the gripper's port is fixed.

use std::io::{BufRead, BufReader};
use std::process::{Child, Stdio};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use pwf::franka_sim::{FoodModel, BOARD_Z_M, FOOD_XY_M};
use pwf_agents::world::catalog;
use pwf_protocol::codec;
use pwf_protocol::messages::{Action, ArmState, Command, GoalState, GoalStatus};
use pwf_protocol::Sample;

use crate::common::*;

/// The home pose's height above the board in these tests, m: close to
/// franka-sim's start pose (8 cm), so that the moves are short.
const HOME_HEIGHT: &str = "0.1";

fn one_simulator_at_a_time() -> MutexGuard<'static, ()> {
    static ONE: Mutex<()> = Mutex::new(());
    ONE.lock().unwrap_or_else(|e| e.into_inner())
}

/// `pwf franka-sim` with one food item, ready; stopped (with the simulator)
/// when dropped.
struct Simulator {
    command: Child,
}

impl Simulator {
    fn start(food: &str, slice: u8) -> Self {
        let mut command = pwf()
            .args(["franka-sim", "--food", food, "--slice", &slice.to_string()])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .spawn()
            .unwrap();
        let mut lines = BufReader::new(command.stdout.take().unwrap()).lines();
        let ready = lines
            .next()
            .unwrap_or_else(|| panic!("pwf franka-sim ended: {:?}", command.wait()))
            .unwrap();
        assert!(
            ready.starts_with("franka-sim ready: pid "),
            "not the ready line: {ready}"
        );
        Self { command }
    }
}

impl Drop for Simulator {
    fn drop(&mut self) {
        terminate(&mut self.command);
    }
}

/// `pwf agent franka` on the simulator, with `extra` options.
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
        "--food-at",
        &food_at,
        "--home-height",
        HOME_HEIGHT,
        "--approach-height",
        &approach,
    ];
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

fn goal_of(session: &zenoh::Session, command: &Command) -> GoalStatus {
    let reply = try_command(session, "arm", command).expect("the arm answers");
    match reply.goal {
        Some(goal) => goal,
        None => panic!("no goal in {reply:?}"),
    }
}

/// Gives `action` as goal `goal` and waits until it is over.
fn run_goal(
    session: &zenoh::Session,
    goal: &str,
    action: Action,
    trial: &pwf_protocol::messages::Trial,
) -> GoalStatus {
    let taken = goal_of(
        session,
        &Command::Skill {
            action,
            trial: trial.clone(),
            start_ns: pwf_protocol::time::now_ns(),
            goal: goal.into(),
        },
    );
    assert_eq!(taken.state, GoalState::Running, "{taken:?}");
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
    let _one = one_simulator_at_a_time();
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

        // The stream: every state in order, at the robot's rate (not real
        // time on 2 cores), in the board frame, the gripper open.
        let now = pwf_protocol::time::now_ns();
        let second = between(&states, now - 1_500_000_000, now - 500_000_000);
        assert!(second.len() > 300, "{} states in a second", second.len());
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
        assert!(peak < 14.0, "the push went past its force: {peak} N");
        // The item's give under 10 N, within what the arm's own compliance
        // adds in the simulator.
        let expected = 10.0 / model.press_stiffness_n_m;
        assert!(
            (delta_z - expected).abs() < 0.001,
            "Δz {delta_z} m, the item gives {expected} m"
        );
        depths.push(delta_z);

        // Asked again: the first answer, and the arm stays where it is.
        let again = goal_of(
            &session,
            &Command::Skill {
                action: Action::Push,
                trial: trial.clone(),
                start_ns: pwf_protocol::time::now_ns(),
                goal: "push-1".into(),
            },
        );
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
