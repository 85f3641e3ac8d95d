//! Commands safe for real motion: goals asked twice run once, a cancel
//! stops a skill mid-way, and an emergency stop halts the running rig.

use std::process::Stdio;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use pwf_protocol::codec;
use pwf_protocol::messages::{
    Action, ArmState, Command, CommandReply, Event, EventKind, GoalState, STOP_ANSWER_WITHIN_MS,
};

use crate::common::*;

/// The default rig clock epoch of simulated agents.
const EPOCH_NS: i64 = 1_767_225_600_000_000_000;
const S: i64 = 1_000_000_000;
/// Two readings of a still arm differ by less than this: the simulated
/// position's noise is 0.1 mm, so over thousands of readings 1 mm is many
/// deviations, while any move of a skill is centimetres.
const POSITION_NOISE_BOUND_M: f64 = 1e-3;

fn goal_of(reply: &CommandReply) -> (GoalState, Option<i64>) {
    let goal = reply
        .goal
        .as_ref()
        .unwrap_or_else(|| panic!("no goal in {reply:?}"));
    (goal.state, goal.end_ns.or(goal.expected_end_ns))
}

/// The arm's end-effector height and vertical speed at each capture time.
fn heights(states: &Mutex<Vec<(i64, f64, f64)>>, from_ns: i64, to_ns: i64) -> Vec<(i64, f64, f64)> {
    let states = states.lock().unwrap();
    states
        .iter()
        .filter(|(t, ..)| (from_ns..=to_ns).contains(t))
        .copied()
        .collect()
}

#[test]
fn a_skill_asked_twice_moves_the_arm_once_and_a_cancel_stops_it_mid_push() {
    let zenohd = Zenohd::start();
    let mut arm = KillOnDrop(spawn_pwf(
        &["agent", "arm"],
        &zenohd.endpoint,
        Stdio::null(),
    ));
    let session = zenoh_client(&zenohd.endpoint);
    let states = Arc::new(Mutex::new(Vec::new()));
    let sink = states.clone();
    let _subscriber = zenoh::Wait::wait(session.declare_subscriber("pwf/lab1/arm/state").callback(
        move |sample| {
            let s = codec::decode::<ArmState>(&sample.payload().to_bytes()).unwrap();
            let z = s.body.ee_position_m[2];
            // The wrist joints move with the height: 0 when the arm is still.
            let moving = s.body.joint_velocity_rad_s[1];
            sink.lock().unwrap().push((s.t_ns, z, moving));
        },
    ))
    .unwrap();
    wait_until("the arm", || status(&session, "arm").is_some());
    std::thread::sleep(Duration::from_millis(300));
    let apple = pwf_agents::world::catalog::food("apple", false).unwrap();
    let trial = pwf_agents::world::catalog::trial(&apple, 1, 0);
    let push = |goal: &str, start_ns: i64| Command::Skill {
        action: Action::Push,
        trial: trial.clone(),
        start_ns,
        goal: goal.into(),
    };
    let ask = |command: &Command| try_command(&session, "arm", command).expect("the arm answers");

    // The first push: taken at once, over once the rig clock passes its end.
    let taken = ask(&push("push-1", EPOCH_NS));
    let (state, end) = goal_of(&taken);
    assert_eq!(state, GoalState::Running, "{taken:?}");
    let end_ns = end.expect("the plan's end");
    assert!(
        end_ns - EPOCH_NS > 2 * S,
        "a push of {} ns",
        end_ns - EPOCH_NS
    );
    tick(&session, "arm", end_ns);
    let over = ask(&Command::Result {
        goal: "push-1".into(),
    });
    assert_eq!(goal_of(&over), (GoalState::Succeeded, Some(end_ns)));
    let home_z = heights(&states, EPOCH_NS, EPOCH_NS)[0].1;
    let lowest = |from, to| {
        heights(&states, from, to)
            .iter()
            .map(|s| s.1)
            .fold(f64::INFINITY, f64::min)
    };
    assert!(
        lowest(EPOCH_NS, end_ns) < home_z - 0.05,
        "the push went down"
    );

    // Asked again, its answer lost on the way: answered, not pushed again.
    let again = ask(&push("push-1", end_ns));
    assert_eq!(goal_of(&again), (GoalState::Succeeded, Some(end_ns)));
    let idle_until = end_ns + 4 * S;
    tick(&session, "arm", idle_until);
    let idle = heights(&states, end_ns + 1, idle_until);
    assert_eq!(idle.len(), 4000, "1 kHz for 4 s");
    // Still: no joint moves, and the height stays within its reading's
    // noise (0.1 mm) of home.
    assert!(
        idle.iter()
            .all(|s| (s.1 - home_z).abs() < POSITION_NOISE_BOUND_M && s.2 == 0.0),
        "the arm moved again for a goal asked twice"
    );

    // A new goal moves it again, and a cancel mid-push stops it there.
    let second = ask(&push("push-2", idle_until));
    assert_eq!(goal_of(&second).0, GoalState::Running);
    let cancel_at = idle_until + S;
    tick(&session, "arm", cancel_at);
    assert!(
        lowest(idle_until, cancel_at) < home_z - 0.01,
        "the second push went down"
    );
    let cancelled = ask(&Command::Cancel {
        goal: "push-2".into(),
    });
    assert_eq!(goal_of(&cancelled), (GoalState::Cancelled, Some(cancel_at)));
    let held_until = cancel_at + 3 * S;
    tick(&session, "arm", held_until);
    let at_cancel = heights(&states, cancel_at, cancel_at)[0].1;
    let held = heights(&states, cancel_at + 1, held_until);
    assert_eq!(held.len(), 3000);
    assert!(
        held.iter()
            .all(|s| (s.1 - at_cancel).abs() < POSITION_NOISE_BOUND_M && s.2 == 0.0),
        "the arm held still where it was cancelled"
    );
    assert_eq!(
        goal_of(&ask(&push("push-2", held_until))),
        (GoalState::Cancelled, Some(cancel_at)),
        "a cancelled goal asked again stays cancelled"
    );

    // An emergency stop halts the running goal and refuses new ones until Resume.
    let third = ask(&push("push-3", held_until));
    assert_eq!(goal_of(&third).0, GoalState::Running);
    tick(&session, "arm", held_until + S / 2);
    assert!(ask(&Command::Stop).ok);
    assert_eq!(
        goal_of(&ask(&Command::Result {
            goal: "push-3".into()
        }))
        .0,
        GoalState::Stopped
    );
    let refused = ask(&push("push-4", held_until + S));
    assert_eq!(goal_of(&refused).0, GoalState::Failed);
    assert!(!refused.ok && refused.detail.as_deref().unwrap_or("").contains("Resume"));
    assert!(ask(&Command::Resume).ok);
    assert_eq!(
        goal_of(&ask(&push("push-5", held_until + S))).0,
        GoalState::Running
    );
    assert_eq!(terminate(&mut arm.0).code(), Some(0));
}

#[test]
fn an_emergency_stop_halts_the_running_rig_and_every_agent_answers_in_time() {
    let dir = scratch("estop");
    // Every agent answers within 250 ms: not while a heavy rig takes the cores.
    let _one = one_heavy_rig_at_a_time();
    let zenohd = Zenohd::start();
    let out = dir.join("run");
    let rig = pwf()
        .args([
            "rig", "up", "--sim", "--speed", "1", "--foods", "apple", "--trials", "1",
        ])
        .args(["--connect", &zenohd.endpoint, "--out"])
        .arg(&out)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let session = zenoh_client(&zenohd.endpoint);
    let pushing = Arc::new(Mutex::new(false));
    let heard = pushing.clone();
    let _events = zenoh::Wait::wait(session.declare_subscriber("pwf/lab1/events").callback(
        move |sample| {
            let event = codec::decode::<Event>(&sample.payload().to_bytes()).unwrap();
            if event.body.kind == EventKind::ActionStart && event.body.action == Some(Action::Push)
            {
                *heard.lock().unwrap() = true;
            }
        },
    ))
    .unwrap();
    // Stop in the middle of the first push.
    wait_until("the first push", || *pushing.lock().unwrap());
    let stop = run_ok(pwf().arg("stop").args(on_router(&zenohd.endpoint)));
    let said = String::from_utf8_lossy(&stop.stdout);
    for agent in [
        "arm",
        "cam-overhead",
        "cam-side",
        "mic-board",
        "mic-hand",
        "conductor",
        "recorder",
        "analyzer",
    ] {
        let line = said
            .lines()
            .find(|l| l.split_whitespace().next() == Some(agent))
            .unwrap_or_else(|| panic!("{agent} did not answer: {said}"));
        let ms: f64 = line.split_whitespace().nth(3).unwrap().parse().unwrap();
        assert!(ms <= STOP_ANSWER_WITHIN_MS as f64, "{line}");
    }
    let ended = rig.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&ended.stderr);
    assert!(!ended.status.success());
    assert!(
        stderr.contains("emergency stop") || stderr.contains("Stopped"),
        "{stderr}"
    );
    // The recording is closed whole, with what came before the stop.
    let recording = read(&out.join("lab1.mcap"));
    assert!(recording
        .messages
        .iter()
        .any(|m| m.topic == "pwf/lab1/arm/state"));
}

/// One width sample of `python/tests/gripper_agent.py`.
#[derive(Debug, Clone, serde::Deserialize)]
struct Width {
    goal: String,
    run: u32,
    width_m: f64,
}

#[test]
fn a_python_agent_takes_a_goal_once_halts_on_cancel_and_answers_the_stop() {
    let zenohd = Zenohd::start();
    let mut gripper = KillOnDrop(
        std::process::Command::new(python())
            .arg(python_script("gripper_agent.py"))
            .envs([
                ("PWF_RIG", "lab1"),
                ("PWF_MODE", "client"),
                ("PWF_CONNECT", zenohd.endpoint.as_str()),
                ("PWF_AGENT", "gripper"),
            ])
            .stdin(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let session = zenoh_client(&zenohd.endpoint);
    let widths = Arc::new(Mutex::new(Vec::<Width>::new()));
    let sink = widths.clone();
    let _subscriber = zenoh::Wait::wait(
        session
            .declare_subscriber("pwf/lab1/gripper/width")
            .callback(move |sample| {
                let encoding = sample.encoding().to_string();
                assert_eq!(encoding, "application/cbor;pwf.GripperWidth/1");
                let sample: pwf_protocol::Sample<Width> =
                    ciborium::from_reader(&*sample.payload().to_bytes()).unwrap();
                sink.lock().unwrap().push(sample.body);
            }),
    )
    .unwrap();
    wait_until("the gripper", || status(&session, "gripper").is_some());
    let apple = pwf_agents::world::catalog::food("apple", false).unwrap();
    let grasp = |goal: &str| Command::Skill {
        action: Action::Grasp,
        trial: pwf_agents::world::catalog::trial(&apple, 1, 0),
        start_ns: 0,
        goal: goal.into(),
    };
    let ask =
        |command: &Command| try_command(&session, "gripper", command).expect("the gripper answers");
    let of_goal = |goal: &str| -> Vec<Width> {
        let widths = widths.lock().unwrap();
        widths.iter().filter(|w| w.goal == goal).cloned().collect()
    };

    // Taken at once; asked again, answered from the book, not run again.
    assert_eq!(goal_of(&ask(&grasp("grasp-1"))).0, GoalState::Running);
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(goal_of(&ask(&grasp("grasp-1"))).0, GoalState::Running);
    std::thread::sleep(Duration::from_millis(300));
    // Cancelled mid-way: it stops where it is, half closed.
    let cancelled = ask(&Command::Cancel {
        goal: "grasp-1".into(),
    });
    assert_eq!(goal_of(&cancelled).0, GoalState::Cancelled, "{cancelled:?}");
    std::thread::sleep(Duration::from_millis(500));
    let first = of_goal("grasp-1");
    assert!(first.iter().all(|w| w.run == 1), "run twice: {first:?}");
    let last = first.last().expect("widths of the first grasp").width_m;
    assert!(
        (0.02..0.07).contains(&last),
        "halted at {last} m, not mid-way"
    );
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(
        of_goal("grasp-1").len(),
        first.len(),
        "moved after the cancel"
    );

    // The emergency stop reaches it in time, and it refuses goals until resumed.
    let stop = run_ok(pwf().arg("stop").args(on_router(&zenohd.endpoint)));
    let said = String::from_utf8_lossy(&stop.stdout);
    let line = said
        .lines()
        .find(|l| l.split_whitespace().next() == Some("gripper"))
        .unwrap_or_else(|| panic!("the gripper did not answer: {said}"));
    let ms: f64 = line.split_whitespace().nth(3).unwrap().parse().unwrap();
    assert!(ms <= STOP_ANSWER_WITHIN_MS as f64, "{line}");
    let refused = ask(&grasp("grasp-2"));
    assert!(!refused.ok, "{refused:?}");
    assert_eq!(goal_of(&refused).0, GoalState::Failed);
    run_ok(
        pwf()
            .args(["stop", "--resume"])
            .args(on_router(&zenohd.endpoint)),
    );
    assert_eq!(goal_of(&ask(&grasp("grasp-3"))).0, GoalState::Running);
    wait_until("the third grasp to succeed", || {
        goal_of(&ask(&Command::Result {
            goal: "grasp-3".into(),
        }))
        .0 == GoalState::Succeeded
    });
    assert_eq!(of_goal("grasp-3").last().unwrap().width_m, 0.0);
    assert!(of_goal("grasp-2").is_empty());
    assert_eq!(terminate(&mut gripper.0).code(), Some(0));
}
