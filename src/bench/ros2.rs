//! `pwf bench ros2`: what the ROS 2 bridge (`pwf agent ros2`, with the
//! shipped franka_ros2 mapping) adds between a ROS 2 robot and the rig.
//!
//! A Rust publisher stands in for the robot, on rmw_zenoh's keys with its
//! attachments, through a loopback zenohd:
//! - the arm: franka_ros2's four state topics (measured joint states,
//!   external wrench, current pose, the gripper's joint states), which the
//!   bridge makes one `ArmState` per joint state;
//! - a camera: 1280×720 JPEG `CompressedImage`s, which it makes `Image`s.
//!
//! Each runs at its real rate (1 kHz, 30 fps) for `--rig-seconds`, then
//! flat out. The baseline, in the same run and on the same messages, is a
//! plain Zenoh subscriber of the robot's own keys: what any subscriber of
//! the ROS data gets. Latency is from the message's stamp (taken as it is
//! published) to its arrival, as the ROS message or as the pwf sample.
//!
//! The machine is shared and noisy: read the ratios, not the absolute times.

use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use pwf_protocol::codec;
use pwf_protocol::messages::{ArmState, Image as PwfImage};
use pwf_ros2::msg::{
    CompressedImage, Header, JointState, Point, Pose, PoseStamped, Quaternion, Time, Vector3,
    Wrench, WrenchStamped,
};
use pwf_ros2::{Attachment, Endianness, KeyFormat, RosMessage};
use zenoh::Wait;

use super::fabric::{open, start_zenohd};
use super::{percentile, BenchArgs};
use crate::rig::process_cpu_seconds;

/// The mapping the bridge runs with: the one users start from.
const FRANKA_MAPPING: &str = include_str!("../../deploy/ros2/franka.toml");
const RIG: &str = "bench";
const JOINTS_TOPIC: &str = "/franka_robot_state_broadcaster/measured_joint_states";
const CAMERA_TOPIC: &str = "/camera/color/image_raw/compressed";

/// Arrival latencies, µs, and when the last arrived.
#[derive(Default)]
struct Arrivals {
    latencies_us: Vec<f64>,
    last: Option<Instant>,
}

type Shared = Arc<Mutex<Arrivals>>;

fn arrived(arrivals: &Shared, stamp_ns: i64) {
    let mut a = arrivals.lock().expect("never poisoned");
    a.latencies_us
        .push((pwf_protocol::time::now_ns() - stamp_ns) as f64 / 1e3);
    a.last = Some(Instant::now());
}

/// One side's result of a run.
struct Side {
    received: usize,
    rate_s: f64,
    p50_us: f64,
    p99_us: f64,
}

fn side(arrivals: &Shared, started: Instant) -> Side {
    let a = arrivals.lock().expect("never poisoned");
    let mut sorted = a.latencies_us.clone();
    sorted.sort_by(f64::total_cmp);
    let elapsed = a.last.map_or(f64::NAN, |l| (l - started).as_secs_f64());
    let at = |p| {
        if sorted.is_empty() {
            f64::NAN
        } else {
            percentile(&sorted, p)
        }
    };
    Side {
        received: sorted.len(),
        rate_s: sorted.len() as f64 / elapsed,
        p50_us: at(0.5),
        p99_us: at(0.99),
    }
}

/// The robot's stand-in: its publishers of one kind of data on rmw_zenoh's
/// keys, each put numbered with an attachment as rmw_zenoh does.
struct RosTopic {
    publisher: zenoh::pubsub::Publisher<'static>,
    gid: [u8; 16],
    sequence: i64,
}

impl RosTopic {
    fn declare<T: RosMessage>(session: &zenoh::Session, topic: &str, gid: u8) -> Result<Self> {
        let key = KeyFormat::RmwZenoh { domain: 0 }.topic_key(topic, T::TYPE, T::HASH);
        let publisher = session
            .declare_publisher(key)
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .wait()
            .map_err(|e| anyhow!("{e}"))?;
        Ok(Self {
            publisher,
            gid: [gid; 16],
            sequence: 0,
        })
    }

    fn put<T: RosMessage>(&mut self, message: &T, stamp_ns: i64) -> Result<()> {
        self.sequence += 1;
        let attachment = Attachment {
            sequence: self.sequence,
            source_ns: stamp_ns,
            gid: self.gid,
        };
        self.publisher
            .put(pwf_ros2::encode(message, Endianness::Little))
            .attachment(attachment.to_bytes())
            .wait()
            .map_err(|e| anyhow!("{e}"))
    }
}

/// franka_ros2's four state topics.
struct ArmTopics {
    wrench: RosTopic,
    pose: RosTopic,
    gripper: RosTopic,
    joints: RosTopic,
}

/// What one tick of the stand-in publishes.
enum Load {
    /// The arm's state, the joint states last.
    Arm(Box<ArmTopics>),
    /// One compressed camera frame.
    Camera { camera: RosTopic, jpeg: Vec<u8> },
}

impl Load {
    fn arm(session: &zenoh::Session) -> Result<Self> {
        Ok(Load::Arm(Box::new(ArmTopics {
            wrench: RosTopic::declare::<WrenchStamped>(
                session,
                "/franka_robot_state_broadcaster/external_wrench_in_stiffness_frame",
                1,
            )?,
            pose: RosTopic::declare::<PoseStamped>(
                session,
                "/franka_robot_state_broadcaster/current_pose",
                2,
            )?,
            gripper: RosTopic::declare::<JointState>(session, "/franka_gripper/joint_states", 3)?,
            joints: RosTopic::declare::<JointState>(session, JOINTS_TOPIC, 4)?,
        })))
    }

    fn camera(session: &zenoh::Session) -> Result<Self> {
        Ok(Load::Camera {
            camera: RosTopic::declare::<CompressedImage>(session, CAMERA_TOPIC, 5)?,
            jpeg: camera_frame()?,
        })
    }

    fn publish(&mut self, i: u64) -> Result<()> {
        let stamp_ns = pwf_protocol::time::now_ns();
        let header = Header {
            stamp: Time::from_ns(stamp_ns),
            frame_id: "fr3_link0".into(),
        };
        match self {
            Load::Arm(arm) => {
                let ArmTopics {
                    wrench,
                    pose,
                    gripper,
                    joints,
                } = arm.as_mut();
                let x = i as f64 * 1e-6;
                let v3 = |x, y, z| Vector3 { x, y, z };
                wrench.put(
                    &WrenchStamped {
                        header: header.clone(),
                        wrench: Wrench {
                            force: v3(0.1, -0.2, 5.0 + x),
                            torque: v3(0.0, 0.0, 0.0),
                        },
                    },
                    stamp_ns,
                )?;
                pose.put(
                    &PoseStamped {
                        header: header.clone(),
                        pose: Pose {
                            position: Point {
                                x: 0.5,
                                y: 0.0,
                                z: 0.2 + x,
                            },
                            orientation: Quaternion {
                                x: 1.0,
                                y: 0.0,
                                z: 0.0,
                                w: 0.0,
                            },
                        },
                    },
                    stamp_ns,
                )?;
                gripper.put(
                    &JointState {
                        header: header.clone(),
                        name: vec!["fr3_finger_joint1".into(), "fr3_finger_joint2".into()],
                        position: vec![0.02, 0.02],
                        velocity: vec![0.0, 0.0],
                        effort: vec![30.0, 30.0],
                    },
                    stamp_ns,
                )?;
                joints.put(
                    &JointState {
                        header,
                        name: (1..=7).map(|j| format!("fr3_joint{j}")).collect(),
                        position: (0..7).map(|j| 0.1 * j as f64 + x).collect(),
                        velocity: vec![0.0; 7],
                        effort: vec![1.0; 7],
                    },
                    stamp_ns,
                )
            }
            Load::Camera { camera, jpeg } => camera.put(
                &CompressedImage {
                    header,
                    format: "jpeg".into(),
                    data: jpeg.clone(),
                },
                stamp_ns,
            ),
        }
    }
}

/// A 1280×720 JPEG with the detail of a real scene (gradients and grain):
/// about the size a RealSense color frame compresses to.
fn camera_frame() -> Result<Vec<u8>> {
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let frame = image::RgbImage::from_fn(1280, 720, |x, y| {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        let grain = (state % 24) as u8;
        image::Rgb([
            (x / 6) as u8 ^ grain,
            (y / 3) as u8 ^ grain,
            ((x + y) / 8) as u8 ^ grain,
        ])
    });
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 85)
        .encode_image(&frame)
        .context("encoding the camera frame")?;
    Ok(jpeg)
}

/// `pwf agent ros2` with the franka mapping, a client of `endpoint`;
/// killed when dropped.
struct Bridge(Child);

impl Drop for Bridge {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl Bridge {
    async fn start(
        dir: &std::path::Path,
        endpoint: &str,
        session: &zenoh::Session,
    ) -> Result<Self> {
        let mapping = dir.join("franka.toml");
        std::fs::write(&mapping, FRANKA_MAPPING)?;
        let child = Command::new(std::env::current_exe()?)
            .args(["agent", "ros2", "--name", "arm", "--mapping"])
            .arg(&mapping)
            .args(["--rig", RIG, "--mode", "client", "--connect", endpoint])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .context("starting pwf agent ros2")?;
        let bridge = Self(child);
        let rig = RIG.parse().expect("a valid rig name");
        let deadline = Instant::now() + Duration::from_secs(20);
        while !pwf_agent::live_agents(session, &rig).await?.contains("arm") {
            if Instant::now() > deadline {
                bail!("the bridge did not come up within 20 s");
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        // Its subscriptions reach the router.
        tokio::time::sleep(Duration::from_millis(500)).await;
        Ok(bridge)
    }

    fn cpu_s(&self) -> f64 {
        process_cpu_seconds(self.0.id()).unwrap_or(f64::NAN)
    }
}

/// One run: `ticks` of `load` at `rate_hz` (flat out if `None`); both
/// sides measured on the same messages.
struct Run {
    ticks: u64,
    /// From the first put until both sides had all they would get.
    wall_s: f64,
    baseline: Side,
    bridged: Side,
    bridge_cpu_s: f64,
}

async fn run_load(
    session: &zenoh::Session,
    bridge: &Bridge,
    camera: bool,
    ticks: u64,
    rate_hz: Option<f64>,
) -> Result<Run> {
    let (ros_key, pwf_key) = if camera {
        (
            KeyFormat::RmwZenoh { domain: 0 }.subscription_key(CAMERA_TOPIC, CompressedImage::TYPE),
            format!("pwf/{RIG}/arm/color"),
        )
    } else {
        (
            KeyFormat::RmwZenoh { domain: 0 }.subscription_key(JOINTS_TOPIC, JointState::TYPE),
            format!("pwf/{RIG}/arm/state"),
        )
    };
    let baseline = Shared::default();
    let seen = baseline.clone();
    let _baseline_sub = session
        .declare_subscriber(ros_key)
        .callback(move |sample| {
            if let Some(a) = sample
                .attachment()
                .and_then(|a| Attachment::from_bytes(&a.to_bytes()).ok())
            {
                arrived(&seen, a.source_ns);
            }
        })
        .await
        .map_err(|e| anyhow!("{e}"))?;
    let bridged = Shared::default();
    let seen = bridged.clone();
    let _bridged_sub = session
        .declare_subscriber(pwf_key)
        .callback(move |sample| {
            let bytes = sample.payload().to_bytes();
            let t_ns = if camera {
                codec::decode::<PwfImage>(&bytes).map(|s| s.t_ns)
            } else {
                codec::decode::<ArmState>(&bytes).map(|s| s.t_ns)
            };
            if let Ok(t_ns) = t_ns {
                arrived(&seen, t_ns);
            }
        })
        .await
        .map_err(|e| anyhow!("{e}"))?;
    tokio::time::sleep(Duration::from_millis(300)).await;

    let publisher_session = session.clone();
    let cpu_before = bridge.cpu_s();
    let started = Instant::now();
    let publishing = tokio::task::spawn_blocking(move || -> Result<()> {
        let mut load = if camera {
            Load::camera(&publisher_session)?
        } else {
            Load::arm(&publisher_session)?
        };
        let began = Instant::now();
        for i in 0..ticks {
            if let Some(rate) = rate_hz {
                let due = began + Duration::from_secs_f64(i as f64 / rate);
                if let Some(wait) = due.checked_duration_since(Instant::now()) {
                    std::thread::sleep(wait);
                }
            }
            load.publish(i)?;
        }
        Ok(())
    });
    publishing.await??;
    // Until both sides have everything, or 5 s of nothing new.
    let mut last = (0, Instant::now());
    loop {
        let counts = (
            baseline.lock().expect("never poisoned").latencies_us.len(),
            bridged.lock().expect("never poisoned").latencies_us.len(),
        );
        if counts.0 as u64 >= ticks && counts.1 as u64 >= ticks {
            break;
        }
        if counts.0 + counts.1 != last.0 {
            last = (counts.0 + counts.1, Instant::now());
        } else if last.1.elapsed() > Duration::from_secs(5) {
            break;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let ended = [&baseline, &bridged]
        .iter()
        .filter_map(|a| a.lock().expect("never poisoned").last)
        .max()
        .unwrap_or_else(Instant::now);
    Ok(Run {
        ticks,
        wall_s: (ended - started).as_secs_f64(),
        baseline: side(&baseline, started),
        bridged: side(&bridged, started),
        bridge_cpu_s: bridge.cpu_s() - cpu_before,
    })
}

fn row(label: &str, run: &Run) {
    let (b, p) = (&run.baseline, &run.bridged);
    println!(
        "| {label} | {} | {} / {} | {:.0} / {:.0} ({:.2}×) | {:.0} / {:.0} | {:.0} / {:.0} | {:+.0} µs | {:.0}% |",
        run.ticks,
        b.received,
        p.received,
        b.rate_s,
        p.rate_s,
        p.rate_s / b.rate_s,
        b.p50_us,
        p.p50_us,
        b.p99_us,
        p.p99_us,
        p.p50_us - b.p50_us,
        100.0 * run.bridge_cpu_s / run.wall_s,
    );
}

/// Runs `pwf bench ros2`.
pub async fn run(args: &BenchArgs) -> Result<()> {
    let seconds = f64::from(args.rig_seconds.clamp(5, 120));
    let scaled = |n: f64| ((n * args.scale) as u64).max(10);
    let router = start_zenohd()?;
    let dir = std::env::temp_dir().join(format!("pwf-bench-ros2-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let session = open(&router.endpoint).await?;
    let bridge = Bridge::start(&dir, &router.endpoint, &session).await?;
    let jpeg_kib = camera_frame()?.len() / 1024;
    println!(
        "pwf bench ros2 — franka_ros2's topics on rmw_zenoh's keys through zenohd on {}, {} cores",
        router.endpoint,
        std::thread::available_parallelism().map_or(0, |n| n.get())
    );
    println!();
    println!("Each row: the robot's messages to a plain Zenoh subscriber of its keys (baseline) / through");
    println!(
        "`pwf agent ros2` (deploy/ros2/franka.toml) to a subscriber of the pwf stream, in one run."
    );
    println!("An arm tick is 4 messages (joint states, wrench, pose, gripper) → 1 ArmState; a camera frame");
    println!("is a 1280×720 JPEG of {jpeg_kib} KiB. Latency is from the stamp, set as the message is published.");
    println!();
    println!("| load | sent | received: baseline / bridged | per second: baseline / bridged (ratio) | p50 µs | p99 µs | added p50 | bridge CPU |");
    println!("|---|---|---|---|---|---|---|---|");
    let outcome = async {
        let arm = run_load(
            &session,
            &bridge,
            false,
            (1000.0 * seconds) as u64,
            Some(1000.0),
        )
        .await?;
        row("arm at 1 kHz", &arm);
        let camera = run_load(&session, &bridge, true, (30.0 * seconds) as u64, Some(30.0)).await?;
        row("camera at 30 fps", &camera);
        let arm = run_load(&session, &bridge, false, scaled(20_000.0), None).await?;
        row("arm flat out", &arm);
        let camera = run_load(&session, &bridge, true, scaled(300.0), None).await?;
        row("camera flat out", &camera);
        anyhow::Ok(())
    }
    .await;
    drop(bridge);
    let _ = session.close().await;
    let _ = std::fs::remove_dir_all(&dir);
    outcome
}
