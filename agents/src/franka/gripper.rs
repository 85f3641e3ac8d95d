//! The Franka Hand: its commands, and its width as the arm's state carries
//! it.
//!
//! The gripper speaks its own protocol on its own port. Its commands block
//! until the fingers stop, so each runs on a blocking thread while a poller
//! keeps [`GripperReading`] current for the robot thread to stamp into
//! every state. The hand reports no force: while it holds a grasp
//! (`is_grasped`), the reading's force is the force the grasp was
//! commanded with, which the hand keeps up; otherwise it is 0.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use franka::Gripper;

use super::skill::GripperCommand;

/// Finger speed of every move and grasp, m/s.
const SPEED_M_S: f64 = 0.05;
/// A grasp succeeds at any width: it is the measurement.
const ANY_WIDTH_M: f64 = 0.1;

/// What the arm's state says of the gripper.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct GripperReading {
    /// Finger opening, m.
    pub width_m: f64,
    /// Grip force, N: the commanded force while a grasp holds.
    pub force_n: f64,
}

/// The gripper's handle.
pub struct GripperLink {
    gripper: Arc<Gripper>,
    reading: Arc<Mutex<GripperReading>>,
    /// The force of the grasp under way or held, N.
    grasp_force_n: Arc<Mutex<f64>>,
    polling: Arc<AtomicBool>,
}

impl GripperLink {
    /// Connects to the gripper at `address` (`host` or `host:port`).
    pub fn connect(address: &str) -> Result<Self, franka::FrankaError> {
        let gripper = Arc::new(Gripper::new(address)?);
        // Read once before anything is published: no state says 0 mm.
        let first = gripper.read_once()?;
        let link = Self {
            gripper,
            reading: Arc::new(Mutex::new(GripperReading {
                width_m: first.width,
                force_n: 0.0,
            })),
            grasp_force_n: Arc::default(),
            polling: Arc::new(AtomicBool::new(true)),
        };
        link.start_polling();
        Ok(link)
    }

    /// The reading the robot thread stamps into every state.
    pub fn reading(&self) -> Arc<Mutex<GripperReading>> {
        self.reading.clone()
    }

    fn start_polling(&self) {
        let (gripper, reading, force, polling) = (
            self.gripper.clone(),
            self.reading.clone(),
            self.grasp_force_n.clone(),
            self.polling.clone(),
        );
        std::thread::Builder::new()
            .name("franka-gripper".into())
            .spawn(move || {
                while polling.load(Ordering::SeqCst) {
                    match gripper.read_once() {
                        Ok(state) => {
                            let force_n = if state.is_grasped {
                                *force.lock().expect("never poisoned")
                            } else {
                                0.0
                            };
                            *reading.lock().expect("never poisoned") = GripperReading {
                                width_m: state.width,
                                force_n,
                            };
                        }
                        Err(e) => {
                            tracing::warn!("reading the gripper: {e}");
                            std::thread::sleep(Duration::from_millis(100));
                        }
                    }
                }
            })
            .expect("spawning the gripper poller");
    }

    /// Carries out `command`; resolves when the fingers have stopped.
    pub async fn run(&self, command: GripperCommand) -> Result<(), String> {
        let gripper = self.gripper.clone();
        let force = self.grasp_force_n.clone();
        let done = tokio::task::spawn_blocking(move || match command {
            GripperCommand::MoveTo(width_m) => {
                *force.lock().expect("never poisoned") = 0.0;
                gripper.move_gripper(width_m, SPEED_M_S).map(|moved| {
                    moved
                        .then_some(())
                        .ok_or(format!("the gripper did not reach {width_m} m"))
                })
            }
            GripperCommand::Grasp(force_n) => {
                *force.lock().expect("never poisoned") = force_n;
                gripper
                    .grasp(0.0, SPEED_M_S, force_n, ANY_WIDTH_M, ANY_WIDTH_M)
                    .map(|held| {
                        held.then_some(())
                            .ok_or("the grasp closed on nothing".to_owned())
                    })
            }
        })
        .await
        .map_err(|e| format!("the gripper command panicked: {e}"))?;
        done.map_err(|e| e.to_string())?
    }

    /// Stops the fingers where they are.
    pub async fn stop(&self) -> Result<(), String> {
        let gripper = self.gripper.clone();
        tokio::task::spawn_blocking(move || gripper.stop())
            .await
            .map_err(|e| format!("the gripper stop panicked: {e}"))?
            .map(|_| ())
            .map_err(|e| e.to_string())
    }
}

impl Drop for GripperLink {
    fn drop(&mut self) {
        self.polling.store(false, Ordering::SeqCst);
    }
}
