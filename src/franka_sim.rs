//! `pwf franka-sim`: a simulated Franka FR3 that speaks the real robot's
//! network protocol, with a food item on a board, for `pwf agent franka`
//! to play with when there is no robot (tests, demos, a lab's dry run).
//!
//! It runs franka-sim (MuJoCo) from the venv `scripts/setup` makes
//! (`$PWF_FRANKA_SIM`, by default `~/.cache/pwf-franka-sim`) through
//! `deploy/franka-sim/launch.py`, which adds the external wrench franka-sim
//! does not compute. The scene is written from the catalog ([`FoodModel`]):
//! the item is a block on a vertical slide joint whose stiffness is the
//! simulated world's secant stiffness of the slice under the 10 N push, and
//! whose sides are plates on horizontal slides with the secant stiffness of
//! the 60 N squeeze, so the push's Δz and the grasp's width mean what they
//! do in the simulated world. The command waits until the simulator speaks
//! the protocol, prints the agent's flags, and stops the simulator (by its
//! process group) on SIGINT or SIGTERM; a simulator that dies ends it with
//! an error.

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use pwf_agents::world::catalog;
use pwf_agents::world::contact::{Contact, PAD_AREA_M2, PUSH_AREA_M2};
use pwf_agents::world::plan::{GRASP_FORCE_N, PUSH_FORCE_N};

/// Where the food lies, robot base frame, m: under the hand at franka-sim's
/// start pose.
pub const FOOD_XY_M: [f64; 2] = [0.5544, 0.0];
/// Height of the board's top, m.
pub const BOARD_TOP_M: f64 = 0.43;
/// How far the closed fingertips reach below franka-sim's `O_T_EE` (link 7,
/// no flange offset), m.
pub const FINGERTIPS_BELOW_EE_M: f64 = 0.2192;
/// `pwf agent franka --board-z` for this scene: the end effector's z with
/// the fingertips on the board.
pub const BOARD_Z_M: f64 = BOARD_TOP_M + FINGERTIPS_BELOW_EE_M;
/// The simulator's physics step, s: it bounds how stiff a joint may be for
/// its mass.
const PHYSICS_STEP_S: f64 = 0.001;
/// A joint of stiffness `k` behind mass `m` is integrated stably while
/// `sqrt(k/m)·dt` stays under 2. The block weighs at least `k·dt²`
/// (`sqrt(k/m)·dt` ≤ 1; heavier, a hard item's contact rings when the hand
/// lands on it); the plates, which the fingers squeeze from both sides,
/// at least this times more (≤ 0.5).
const PLATE_MASS_FACTOR: f64 = 4.0;
/// Thickness of each squeezable side plate, m.
const PLATE_M: f64 = 0.004;

/// Options of `pwf franka-sim`.
#[derive(Debug, clap::Args)]
pub struct FrankaSimArgs {
    /// The food on the board, as the catalog names it (`banana`, `carrot`).
    #[arg(long)]
    pub food: String,
    /// The boiled variant.
    #[arg(long)]
    pub cooked: bool,
    /// Its slice number (sets the thickness, as in the simulated world).
    #[arg(long, default_value_t = 5)]
    pub slice: u8,
    /// The arm's TCP port (the gripper's is always 1338).
    #[arg(long, default_value_t = 1337)]
    pub port: u16,
    /// Abort a motion that breaks the robot's motion limits with a
    /// reflex, as the robot does (franka-sim only logs them by default).
    #[arg(long)]
    pub enforce_limits: bool,
}

/// A food item as a MuJoCo body.
#[derive(Debug, Clone, PartialEq)]
pub struct FoodModel {
    /// The catalog's name.
    pub food: String,
    /// Height on the board, and width across the fingers, m: the slice's
    /// thickness.
    pub thickness_m: f64,
    /// Length along the fingers, m: the food's cross-section.
    pub length_m: f64,
    /// Vertical stiffness, N/m: 10 N over the simulated world's push depth.
    pub press_stiffness_n_m: f64,
    /// Stiffness of each side plate, N/m: 60 N over half the simulated
    /// world's squeeze.
    pub plate_stiffness_n_m: f64,
    /// Damping of every joint, N·s/m: the world's viscous term.
    pub damping_n_s_m: f64,
    /// Mass of the block, kg: the slice's, or more where its stiff joint
    /// needs it to stay stable at the physics step.
    pub mass_kg: f64,
    /// Mass of each side plate, kg: as much as its joint needs. The plates
    /// are weightless (franka-sim compensates gravity on them); only the
    /// block's weight pulls the item down.
    pub plate_mass_kg: f64,
}

impl FoodModel {
    /// The item for slice `slice` of the catalog's `food`.
    pub fn of(food: &str, cooked: bool, slice: u8) -> Result<Self> {
        let Some(food) = catalog::food(food, cooked) else {
            bail!("{food:?} is not in the catalog (apple, banana, carrot, …)");
        };
        let trial = catalog::trial(&food, slice, 0);
        let thickness_m = trial.thickness_mm * 1e-3;
        let push = Contact::new(&food, PUSH_AREA_M2, thickness_m);
        let squeeze = Contact::new(&food, PAD_AREA_M2, thickness_m);
        let press_stiffness_n_m = PUSH_FORCE_N / push.depth_for_force_m(PUSH_FORCE_N);
        let plate_stiffness_n_m = 2.0 * GRASP_FORCE_N / squeeze.depth_for_force_m(GRASP_FORCE_N);
        let length_m = food.size_mm * 1e-3;
        let real_kg = food.density_kg_m3 * length_m * thickness_m * thickness_m;
        let stable_kg = |stiffness: f64| stiffness * PHYSICS_STEP_S.powi(2);
        Ok(Self {
            food: food.name.clone(),
            thickness_m,
            length_m,
            press_stiffness_n_m,
            plate_stiffness_n_m,
            damping_n_s_m: 2.0 + 0.4 * food.water_pct,
            mass_kg: real_kg.max(stable_kg(press_stiffness_n_m)),
            plate_mass_kg: PLATE_MASS_FACTOR * stable_kg(plate_stiffness_n_m),
        })
    }

    /// The MuJoCo scene: the FR3 (`fr3.xml`, beside the scene file), the
    /// board, and this item on it at [`FOOD_XY_M`].
    pub fn scene_xml(&self) -> String {
        let h = self.thickness_m;
        let [x, y] = FOOD_XY_M;
        let (half_h, half_l) = (h / 2.0, self.length_m / 2.0);
        let core_half_w = (half_h - PLATE_M).max(0.0005);
        let plate_y = half_h - PLATE_M / 2.0;
        let (k, kp, c, m, plate_m) = (
            self.press_stiffness_n_m,
            self.plate_stiffness_n_m,
            self.damping_n_s_m,
            self.mass_kg,
            self.plate_mass_kg,
        );
        let stiff_contact =
            r#"solref="0.002 1" solimp="0.95 0.99 0.001" priority="1" friction="1 0.005 0.0001""#;
        format!(
            r#"<mujoco model="pwf franka-sim: {food}, {thickness:.0} mm">
  <include file="fr3.xml"/>
  <worldbody>
    <geom name="board" type="box" size="0.25 0.25 0.01" pos="{x} {y} {board_z}" rgba="0.6 0.45 0.3 1"/>
    <body name="slide" pos="{x} {y} {food_z}">
      <joint name="slide_lift" type="slide" axis="0 0 1" limited="true" range="0 0.3" solreflimit="0.002 1"/>
      <geom name="slide_carriage" type="box" size="0.001 0.001 0.001" mass="1" contype="0" conaffinity="0"/>
      <body name="food">
        <joint name="food_press" type="slide" axis="0 0 1" limited="true" range="{press_min} 0.001" stiffness="{k}" damping="{c}"/>
        <geom name="food_core" type="box" size="{half_l} {core_half_w} {half_h}" mass="{m}" {stiff_contact} rgba="0.95 0.8 0.3 1"/>
        <body name="plate_neg" pos="0 {neg_y} 0">
          <joint name="squeeze_neg" type="slide" axis="0 1 0" limited="true" range="-0.001 {squeeze_max}" stiffness="{kp}" damping="{c}"/>
          <geom type="box" size="{half_l} {half_plate} {half_h}" mass="{plate_m}" {stiff_contact} rgba="0.9 0.7 0.2 1"/>
        </body>
        <body name="plate_pos" pos="0 {plate_y} 0">
          <joint name="squeeze_pos" type="slide" axis="0 -1 0" limited="true" range="-0.001 {squeeze_max}" stiffness="{kp}" damping="{c}"/>
          <geom type="box" size="{half_l} {half_plate} {half_h}" mass="{plate_m}" {stiff_contact} rgba="0.9 0.7 0.2 1"/>
        </body>
      </body>
    </body>
  </worldbody>
  <contact>
    <exclude body1="world" body2="food"/>
    <exclude body1="world" body2="plate_neg"/>
    <exclude body1="world" body2="plate_pos"/>
    <exclude body1="food" body2="plate_neg"/>
    <exclude body1="food" body2="plate_pos"/>
    <exclude body1="plate_neg" body2="plate_pos"/>
  </contact>
</mujoco>
"#,
            food = self.food,
            thickness = h * 1e3,
            board_z = BOARD_TOP_M - 0.01,
            food_z = BOARD_TOP_M + half_h,
            press_min = -0.95 * h,
            neg_y = -plate_y,
            squeeze_max = 0.45 * h,
            half_plate = PLATE_M / 2.0,
        )
    }
}

/// Where `scripts/setup` put franka-sim's venv and models.
pub fn install_dir() -> PathBuf {
    std::env::var_os("PWF_FRANKA_SIM")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(std::env::var_os("HOME").unwrap_or_default())
                .join(".cache/pwf-franka-sim")
        })
}

/// The installation's pieces, checked.
struct Install {
    python: PathBuf,
    check: PathBuf,
    fr3_dir: PathBuf,
    hand: PathBuf,
}

impl Install {
    fn find() -> Result<Self> {
        let dir = install_dir();
        let install = Self {
            python: dir.join("venv/bin/python"),
            check: dir.join("venv/bin/franka-sim-check"),
            fr3_dir: dir.join("models/fr3"),
            hand: dir.join("models/hand/hand.xml"),
        };
        for needed in [
            &install.python,
            &install.check,
            &install.fr3_dir.join("fr3.xml"),
            &install.hand,
        ] {
            if !needed.exists() {
                bail!(
                    "the Franka simulator is not installed ({} is missing): run `bash scripts/setup`, or point PWF_FRANKA_SIM at an installation",
                    needed.display()
                );
            }
        }
        Ok(install)
    }
}

/// Runs the simulator until SIGINT/SIGTERM.
pub async fn run(args: FrankaSimArgs) -> Result<()> {
    let model = FoodModel::of(&args.food, args.cooked, args.slice)?;
    let install = Install::find()?;
    // The scene must sit beside fr3.xml, whose include and meshes resolve
    // against the scene's folder.
    let scene = install
        .fr3_dir
        .join(format!("pwf-scene-{}.xml", std::process::id()));
    let run_dir = std::env::temp_dir().join(format!("pwf-franka-sim-{}", std::process::id()));
    std::fs::create_dir_all(&run_dir).with_context(|| format!("creating {}", run_dir.display()))?;
    let _cleanup = Cleanup(vec![scene.clone(), run_dir.clone()]);
    std::fs::write(&scene, model.scene_xml())
        .with_context(|| format!("writing {}", scene.display()))?;
    let launcher = run_dir.join("launch.py");
    std::fs::write(&launcher, include_str!("../deploy/franka-sim/launch.py"))?;
    let log = run_dir.join("franka-sim.log");
    let log_file = std::fs::File::create(&log)?;
    let mut simulator = tokio::process::Command::new(&install.python)
        .arg(&launcher)
        .args(["--gripper-physics", "--port", &args.port.to_string()])
        .args(args.enforce_limits.then_some("--enforce-motion-limits"))
        .env("FR3_MJCF", &scene)
        .env("FRANKA_HAND_MJCF", &install.hand)
        .stdin(Stdio::null())
        .stdout(log_file.try_clone()?)
        .stderr(log_file)
        .process_group(0)
        .kill_on_drop(true)
        .spawn()
        .with_context(|| format!("starting {}", install.python.display()))?;
    let pid = simulator.id().context("the simulator exited at once")?;
    let ready = tokio::process::Command::new(&install.check)
        .args(["--port", &args.port.to_string(), "--timeout", "60"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status();
    tokio::select! {
        status = ready => {
            if !status?.success() {
                stop(pid, &mut simulator).await;
                bail!("the simulator did not speak the Franka protocol within 60 s:\n{}", tail(&log));
            }
        }
        status = simulator.wait() => bail!("the simulator exited ({}) before it was ready:\n{}", status?, tail(&log)),
    }
    println!(
        "franka-sim ready: pid {pid}, {} {:.0} mm (press {:.0} N/m, plates {:.0} N/m); run the agent with \
         --robot 127.0.0.1:{} --gripper 127.0.0.1:1338 --board-z {BOARD_Z_M} --food-at {},{}",
        model.food,
        model.thickness_m * 1e3,
        model.press_stiffness_n_m,
        model.plate_stiffness_n_m,
        args.port,
        FOOD_XY_M[0],
        FOOD_XY_M[1],
    );
    tokio::select! {
        _ = pwf_agent::shutdown_signal() => {
            stop(pid, &mut simulator).await;
            Ok(())
        }
        status = simulator.wait() => bail!("the simulator exited ({}):\n{}", status?, tail(&log)),
    }
}

/// Stops the simulator's process group: SIGINT (franka-sim shuts down
/// cleanly), SIGKILL after 5 s.
async fn stop(pid: u32, simulator: &mut tokio::process::Child) {
    let group = -(pid as libc::pid_t);
    // SAFETY: kill(2) on the process group this command started.
    unsafe { libc::kill(group, libc::SIGINT) };
    if tokio::time::timeout(Duration::from_secs(5), simulator.wait())
        .await
        .is_err()
    {
        // SAFETY: as above.
        unsafe { libc::kill(group, libc::SIGKILL) };
        let _ = simulator.wait().await;
    }
}

/// The last lines of the simulator's log, for an error.
fn tail(log: &Path) -> String {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(20)..].join("\n")
}

/// Files and folders removed when the command ends, however it ends.
struct Cleanup(Vec<PathBuf>);

impl Drop for Cleanup {
    fn drop(&mut self) {
        for path in &self.0 {
            let _ = std::fs::remove_file(path).or_else(|_| std::fs::remove_dir_all(path));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_soft_slice_is_a_softer_item_and_the_scene_names_its_joints() {
        let banana = FoodModel::of("banana", false, 5).unwrap();
        let carrot = FoodModel::of("carrot", false, 5).unwrap();
        assert!(carrot.press_stiffness_n_m > 10.0 * banana.press_stiffness_n_m);
        assert!(carrot.plate_stiffness_n_m > 10.0 * banana.plate_stiffness_n_m);
        // The push depth of the simulated world at 10 N.
        let depth = PUSH_FORCE_N / banana.press_stiffness_n_m;
        assert!((0.001..banana.thickness_m).contains(&depth), "{depth}");
        let scene = banana.scene_xml();
        for part in [
            "fr3.xml",
            "food_press",
            "squeeze_neg",
            "squeeze_pos",
            "board",
        ] {
            assert!(scene.contains(part), "{part}");
        }
        assert!(FoodModel::of("granite", false, 1).is_err());
    }
}
