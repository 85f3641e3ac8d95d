//! The arm's trajectory for each skill of the playing protocol, as a pure
//! function of time since the skill started.
//!
//! The arm agent samples it at 1 kHz, the side camera draws it, and the
//! microphones turn its contact phases into sound: all from the same plan,
//! so they agree. Coordinates: base frame, z up, z = 0 on the board; the
//! slice lies at [`slice_position_m`] with its top at its thickness.

use pwf_protocol::messages::{Action, Trial};

use super::catalog::Food;
use super::contact::{Contact, PAD_AREA_M2, PUSH_AREA_M2};
use super::item::{Crackle, Handling, Item, Keys, Tissue};
use super::noise;

/// Height of the home pose above the board, m.
pub const HOME_Z_M: f64 = 0.20;
/// Gripper opening at home and before a grasp, m.
pub const OPEN_WIDTH_M: f64 = 0.08;
/// Push skill: stop when the reaction reaches this force, N.
pub const PUSH_FORCE_N: f64 = 10.0;
/// Grasp skill: stop when the grip force reaches this, N.
pub const GRASP_FORCE_N: f64 = 60.0;
/// Release skill: lift to this height before opening, m.
pub const RELEASE_HEIGHT_M: f64 = 0.15;
/// Gravity, m/s².
pub const G_M_S2: f64 = 9.81;

const FAST_SPEED_M_S: f64 = 0.2;
const APPROACH_GAP_M: f64 = 0.01;
const APPROACH_SPEED_M_S: f64 = 0.01;
const PUSH_SPEED_M_S: f64 = 0.005;
const CLOSE_SPEED_M_S: f64 = 0.1;
const SQUEEZE_SPEED_M_S: f64 = 0.01;
const OPEN_SPEED_M_S: f64 = 0.2;
const HOLD_S: f64 = 0.25;
const CAPTURE_S: f64 = 0.033;

/// Where the arm is and what it feels at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kinematics {
    /// Fingertip centre, m.
    pub ee_m: [f64; 3],
    /// Vertical speed, m/s (up positive).
    pub ee_vz_m_s: f64,
    /// Finger opening, m.
    pub gripper_width_m: f64,
    /// Vertical reaction on the hand, N (food pushing up is positive).
    pub force_z_n: f64,
    /// Force along x on the hand, N (the food's drag on a knife).
    pub force_x_n: f64,
    /// Grip force, N.
    pub gripper_force_n: f64,
    /// Height of the slice's underside above the board, m.
    pub slice_bottom_m: f64,
}

impl Kinematics {
    /// The arm at home above `xy_m`, gripper open, touching nothing.
    pub fn home(xy_m: [f64; 2]) -> Self {
        Self {
            ee_m: [xy_m[0], xy_m[1], HOME_Z_M],
            ee_vz_m_s: 0.0,
            gripper_width_m: OPEN_WIDTH_M,
            force_z_n: 0.0,
            force_x_n: 0.0,
            gripper_force_n: 0.0,
            slice_bottom_m: 0.0,
        }
    }
}

/// A sound-producing moment of a plan, in seconds since the plan started.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Cue {
    /// The hand deforms the slice from `start_s` to `end_s` (push or grasp).
    Deform {
        /// When the contact starts compressing the slice.
        start_s: f64,
        /// When the compression stops.
        end_s: f64,
        /// Strain rate the flesh sees, 1/s: louder when faster.
        strain_rate: f64,
        /// Whether the pads (hand microphone side) or the fingertip pushes.
        grasp: bool,
    },
    /// The arm makes a fast move from `start_s` to `end_s`: its motors
    /// whine, loudest at the move's peak speed.
    Motion {
        /// When the move starts.
        start_s: f64,
        /// When it ends.
        end_s: f64,
    },
    /// The slice hits the board at `t_s` with `speed_m_s`.
    Impact {
        /// When.
        t_s: f64,
        /// Impact speed, m/s.
        speed_m_s: f64,
    },
}

/// The trajectory of one skill on one slice.
#[derive(Debug, Clone)]
pub struct ActionPlan {
    action: Action,
    food: Food,
    xy_m: [f64; 2],
    /// The slice's thickness at its centre, m.
    thickness_m: f64,
    /// The slice's thickness under the fingertip, m.
    push_length_m: f64,
    /// The chord the pads close on, m.
    grasp_length_m: f64,
    mass_kg: f64,
    /// Breakpoints of the skill's segments, s since start.
    t: Vec<f64>,
    push: Contact,
    grasp: Contact,
    /// Depth at which the push reaches its force, m.
    push_depth_m: f64,
    /// Finger opening when the grasp reaches its force, m.
    grasp_width_m: f64,
    restitution: f64,
    /// What the force sensor reads with no force, N.
    force_bias_n: f64,
    /// Where the dropped slice comes to rest, m.
    landing_m: [f64; 2],
    /// How its landing excites each ringing mode, ×.
    mode_mix: [f64; 3],
    keys: Keys,
    crackle: Crackle,
    tissue: Tissue,
}

/// Minimum-jerk progress from 0 to 1 and its derivative, for `tau` in [0, 1].
pub(crate) fn min_jerk(tau: f64) -> (f64, f64) {
    let t = tau.clamp(0.0, 1.0);
    (
        t * t * t * (10.0 - 15.0 * t + 6.0 * t * t),
        30.0 * t * t * (1.0 - t) * (1.0 - t),
    )
}

/// Where the drop of a trial leaves its slice, m: a few centimetres from
/// where it was placed.
pub fn landing_position_m(seed: u64, trial: &Trial) -> [f64; 2] {
    let xy = slice_position_m(seed, trial);
    let stream = noise::hash_str(&trial.id) ^ 0xd209;
    [
        xy[0] + 0.015 * noise::gaussian(seed, stream, 1),
        xy[1] + 0.015 * noise::gaussian(seed, stream, 2),
    ]
}

/// Position of the slice's centre on the board for a trial, m: the board's
/// centre plus a few millimetres of placement jitter.
pub fn slice_position_m(seed: u64, trial: &Trial) -> [f64; 2] {
    let stream = noise::hash_str(&trial.id);
    [
        0.50 + 0.004 * noise::gaussian(seed, stream, 0),
        0.004 * noise::gaussian(seed, stream, 1),
    ]
}

impl ActionPlan {
    /// Plans `action` on the trial's slice: the slice as it is at this
    /// trial ([`Item`]), handled as this trial handles it ([`Handling`]).
    pub fn new(seed: u64, trial: &Trial, action: Action) -> Self {
        let item = Item::of(seed, trial);
        let handling = Handling::of(seed, trial);
        let food = item.food.clone();
        let thickness_m = item.thickness_mm * 1e-3;
        let [push_u, push_v] = handling.push_offset_mm;
        let push_r = push_u.hypot(push_v) / (food.size_mm * 0.5);
        let push_length_m = item.thickness_at_mm(push_u, push_r) * 1e-3;
        let grasp_length_m = item.thickness_at_mm(handling.grasp_offset_mm, 0.0) * 1e-3
            / handling.grasp_yaw_rad.cos()
            + handling.slip_m;
        let push = Contact::new(&food, PUSH_AREA_M2, push_length_m);
        let grasp = Contact::new(&food, PAD_AREA_M2, grasp_length_m);
        // The push stops on the sensor's reading, bias and all.
        let push_depth_m = push.depth_for_force_m(PUSH_FORCE_N - handling.force_bias_n);
        let grasp_width_m = grasp_length_m - grasp.depth_for_force_m(GRASP_FORCE_N);
        let face_m2 = std::f64::consts::PI * (food.size_mm * 0.5e-3).powi(2);
        let mass_kg = food.density_kg_m3 * face_m2 * thickness_m;
        // Firm flesh bounces, soft flesh splats; how it lands does the rest.
        let firmness = (food.youngs_modulus_kpa / 8000.0).sqrt().min(1.0);
        let restitution = ((0.06 + 0.3 * firmness) * handling.restitution_factor).min(0.6);
        let mut plan = Self {
            action,
            xy_m: slice_position_m(seed, trial),
            food,
            thickness_m,
            push_length_m,
            grasp_length_m,
            mass_kg,
            t: Vec::new(),
            push,
            grasp,
            push_depth_m,
            grasp_width_m,
            restitution,
            force_bias_n: handling.force_bias_n,
            landing_m: landing_position_m(seed, trial),
            mode_mix: handling.mode_mix,
            keys: Keys::of(trial),
            crackle: item.crackle,
            tissue: item.tissue,
        };
        plan.t = plan.breakpoints();
        plan
    }

    fn pregrasp_z(&self) -> f64 {
        self.thickness_m * 0.5 + 0.05
    }

    fn breakpoints(&self) -> Vec<f64> {
        let mut t = vec![0.0];
        let mut add = |d: f64| {
            let last = *t.last().expect("non-empty");
            t.push(last + d.max(0.0));
        };
        match self.action {
            Action::CaptureBefore | Action::CaptureAfter => add(CAPTURE_S),
            // The playing arm takes no part in a cut: it stays home.
            Action::Cut => {}
            Action::Push => {
                let approach_z = self.push_length_m + APPROACH_GAP_M;
                add(fast_move_s(HOME_Z_M - approach_z));
                add(APPROACH_GAP_M / APPROACH_SPEED_M_S);
                add(self.push_depth_m / PUSH_SPEED_M_S);
                add(HOLD_S);
                add(fast_move_s(HOME_Z_M - self.push_length_m));
            }
            Action::Reset => add(fast_move_s(HOME_Z_M - self.pregrasp_z())),
            Action::Grasp => {
                add(fast_move_s(0.05));
                add((OPEN_WIDTH_M - self.grasp_length_m) / CLOSE_SPEED_M_S);
                add((self.grasp_length_m - self.grasp_width_m) / SQUEEZE_SPEED_M_S);
                add(HOLD_S);
            }
            Action::Release => {
                let lift_s = fast_move_s(RELEASE_HEIGHT_M - self.thickness_m * 0.5);
                let open_s = (OPEN_WIDTH_M - self.grasp_width_m) / OPEN_SPEED_M_S;
                add(lift_s);
                add(open_s);
                // Let the slice land and ring before returning home.
                let impacts = self.impacts_after(self.release_after_lift_s(lift_s));
                let last_impact_s = impacts.last().map_or(0.0, |&(t, _)| t);
                add((last_impact_s - lift_s - open_s).max(0.0) + 0.3);
                add(fast_move_s(HOME_Z_M - RELEASE_HEIGHT_M));
            }
        }
        t
    }

    /// The skill's duration, s.
    pub fn duration_s(&self) -> f64 {
        *self.t.last().expect("plans have breakpoints")
    }

    /// The skill's duration, ns, rounded up to whole milliseconds so that
    /// consecutive skills start on the arm's 1 kHz grid.
    pub fn duration_ns(&self) -> i64 {
        ((self.duration_s() * 1e3).ceil() as i64) * 1_000_000
    }

    /// Mass of the slice, kg.
    pub fn slice_mass_kg(&self) -> f64 {
        self.mass_kg
    }

    /// When the fingers, opening after a lift of `lift_s`, let the slice go, s.
    fn release_after_lift_s(&self, lift_s: f64) -> f64 {
        lift_s + (self.grasp_length_m - self.grasp_width_m).max(0.0) / OPEN_SPEED_M_S
    }

    /// When the fingers let the slice go (release), s.
    fn release_s(&self) -> f64 {
        self.release_after_lift_s(self.t[1])
    }

    /// Impacts of the dropped slice on the board: (time s, speed m/s).
    fn impacts(&self) -> Vec<(f64, f64)> {
        if self.action != Action::Release {
            return Vec::new();
        }
        self.impacts_after(self.release_s())
    }

    /// Impacts of a slice let go at `release_s`, bouncing with the food's restitution.
    fn impacts_after(&self, release_s: f64) -> Vec<(f64, f64)> {
        let drop_m = RELEASE_HEIGHT_M - self.thickness_m * 0.5;
        let mut t = release_s + (2.0 * drop_m / G_M_S2).sqrt();
        let mut speed = (2.0 * G_M_S2 * drop_m).sqrt();
        let mut impacts = vec![(t, speed)];
        for _ in 0..2 {
            speed *= self.restitution;
            if speed < 0.05 {
                break;
            }
            t += 2.0 * speed / G_M_S2;
            impacts.push((t, speed));
        }
        impacts
    }

    /// The sound-producing moments of this skill.
    pub fn cues(&self) -> Vec<Cue> {
        let mut cues = self.deform_cues();
        let fast_moves: &[usize] = match self.action {
            Action::Push => &[0, 4],
            Action::Reset | Action::Grasp => &[0],
            Action::Release => &[0, 3],
            _ => &[],
        };
        cues.extend(fast_moves.iter().map(|&i| Cue::Motion {
            start_s: self.t[i],
            end_s: self.t[i + 1],
        }));
        cues
    }

    /// The moments the skill deforms the slice or the slice lands.
    fn deform_cues(&self) -> Vec<Cue> {
        match self.action {
            Action::Push => vec![Cue::Deform {
                start_s: self.t[2],
                end_s: self.t[3],
                strain_rate: PUSH_SPEED_M_S / self.push_length_m,
                grasp: false,
            }],
            Action::Grasp => vec![Cue::Deform {
                start_s: self.t[2],
                end_s: self.t[3],
                strain_rate: SQUEEZE_SPEED_M_S / self.grasp_length_m,
                grasp: true,
            }],
            Action::Release => self
                .impacts()
                .into_iter()
                .map(|(t_s, speed_m_s)| Cue::Impact { t_s, speed_m_s })
                .collect(),
            _ => Vec::new(),
        }
    }

    /// The arm's state `t_s` seconds after the skill started (held at the
    /// end pose after it finished).
    pub fn at(&self, t_s: f64) -> Kinematics {
        let t = &self.t;
        let h = self.thickness_m;
        let mut k = Kinematics::home(self.xy_m);
        let phase = |i: usize| ((t_s - t[i]) / (t[i + 1] - t[i]).max(1e-9)).clamp(0.0, 1.0);
        let moving = |k: &mut Kinematics, i: usize, from: f64, to: f64| {
            let (s, ds) = min_jerk(phase(i));
            k.ee_m[2] = from + (to - from) * s;
            if t_s > t[i] && t_s < t[i + 1] {
                k.ee_vz_m_s = (to - from) * ds / (t[i + 1] - t[i]).max(1e-9);
            }
        };
        match self.action {
            Action::CaptureBefore | Action::CaptureAfter | Action::Cut => {}
            Action::Push => {
                let h = self.push_length_m;
                let approach_z = h + APPROACH_GAP_M;
                let closing = phase(0);
                k.gripper_width_m = OPEN_WIDTH_M * (1.0 - closing);
                if t_s < t[1] {
                    moving(&mut k, 0, HOME_Z_M, approach_z);
                } else if t_s < t[2] {
                    k.ee_m[2] = approach_z - APPROACH_SPEED_M_S * (t_s - t[1]);
                    k.ee_vz_m_s = -APPROACH_SPEED_M_S;
                } else if t_s < t[3] {
                    let depth = PUSH_SPEED_M_S * (t_s - t[2]);
                    k.ee_m[2] = h - depth;
                    k.ee_vz_m_s = -PUSH_SPEED_M_S;
                    k.force_z_n = self.push.force_n(depth, PUSH_SPEED_M_S);
                } else if t_s < t[4] {
                    k.ee_m[2] = h - self.push_depth_m;
                    // Stress relaxation while holding: softer, wetter food relaxes more.
                    let relax = 1.0 - 0.08 * (1.0 - (-(t_s - t[3]) / 0.08).exp());
                    k.force_z_n = (PUSH_FORCE_N - self.force_bias_n) * relax;
                } else {
                    moving(&mut k, 4, h - self.push_depth_m, HOME_Z_M);
                    let depth = h - k.ee_m[2];
                    k.force_z_n = self.push.force_n(depth, 0.0) * 0.92;
                }
                if t_s >= t[1] {
                    k.gripper_width_m = 0.0;
                }
            }
            Action::Reset => moving(&mut k, 0, HOME_Z_M, self.pregrasp_z()),
            Action::Grasp => {
                let grasp_z = h * 0.5;
                moving(&mut k, 0, self.pregrasp_z(), grasp_z);
                let chord = self.grasp_length_m;
                if t_s >= t[1] {
                    let closing = phase(1);
                    k.gripper_width_m = OPEN_WIDTH_M + (chord - OPEN_WIDTH_M) * closing;
                }
                if t_s >= t[2] {
                    let squeeze =
                        (SQUEEZE_SPEED_M_S * (t_s - t[2])).min(chord - self.grasp_width_m);
                    k.gripper_width_m = chord - squeeze;
                    let speed = if t_s < t[3] { SQUEEZE_SPEED_M_S } else { 0.0 };
                    k.gripper_force_n =
                        self.grasp.force_n(squeeze, speed).min(GRASP_FORCE_N * 1.02);
                }
                if t_s >= t[3] {
                    k.gripper_force_n = GRASP_FORCE_N;
                }
            }
            Action::Release => {
                let grasp_z = h * 0.5;
                let release = self.release_s();
                let weight = -self.mass_kg * G_M_S2;
                k.gripper_width_m = self.grasp_width_m;
                k.gripper_force_n = GRASP_FORCE_N;
                if t_s < t[1] {
                    moving(&mut k, 0, grasp_z, RELEASE_HEIGHT_M);
                    k.force_z_n = weight;
                    k.slice_bottom_m = k.ee_m[2] - h * 0.5;
                } else {
                    k.ee_m[2] = RELEASE_HEIGHT_M;
                    let opening = phase(1);
                    k.gripper_width_m =
                        self.grasp_width_m + (OPEN_WIDTH_M - self.grasp_width_m) * opening;
                    k.gripper_force_n = if t_s < release {
                        GRASP_FORCE_N * (1.0 - (t_s - t[1]) / (release - t[1]).max(1e-9))
                    } else {
                        0.0
                    };
                    if t_s < release {
                        k.force_z_n = weight;
                        k.slice_bottom_m = RELEASE_HEIGHT_M - h * 0.5;
                    } else {
                        k.slice_bottom_m = self.slice_height_after_release(t_s - release);
                    }
                    if t_s >= t[3] {
                        moving(&mut k, 3, RELEASE_HEIGHT_M, HOME_Z_M);
                        k.gripper_width_m = OPEN_WIDTH_M;
                    }
                }
            }
        }
        k.force_z_n += self.force_bias_n;
        k
    }

    /// Height of the falling slice `dt` seconds after it was let go, with bounces.
    fn slice_height_after_release(&self, dt: f64) -> f64 {
        let release = self.release_s();
        let drop_m = RELEASE_HEIGHT_M - self.thickness_m * 0.5;
        let impacts = self.impacts();
        let t = release + dt;
        if t < impacts[0].0 {
            return (drop_m - 0.5 * G_M_S2 * dt * dt).max(0.0);
        }
        for pair in impacts.windows(2) {
            let (t0, v0) = pair[0];
            let v = v0 * self.restitution;
            if t < pair[1].0 {
                let s = t - t0;
                return (v * s - 0.5 * G_M_S2 * s * s).max(0.0);
            }
        }
        0.0
    }

    /// The food this plan acts on, as its slice is.
    pub fn food(&self) -> &Food {
        &self.food
    }

    /// The streams that key this plan's noise.
    pub fn keys(&self) -> Keys {
        self.keys
    }

    /// How the slice cracks under the hand.
    pub fn crackle(&self) -> Crackle {
        self.crackle
    }

    /// How the slice's food rings.
    pub fn tissue(&self) -> Tissue {
        self.tissue
    }

    /// Where the dropped slice comes to rest, m.
    pub fn landing_m(&self) -> [f64; 2] {
        self.landing_m
    }

    /// How the slice's landing excites each of its three ringing modes, ×.
    pub fn mode_mix(&self) -> [f64; 3] {
        self.mode_mix
    }
}

/// Peak over mean speed of a minimum-jerk move.
pub(crate) const MIN_JERK_PEAK: f64 = 1.875;

/// Duration of a minimum-jerk move over `distance_m` whose peak speed is the fast speed.
fn fast_move_s(distance_m: f64) -> f64 {
    distance_m.abs() / FAST_SPEED_M_S * MIN_JERK_PEAK
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::catalog::{food, trial};

    fn plan(name: &str, action: Action) -> ActionPlan {
        ActionPlan::new(1, &trial(&food(name, false).unwrap(), 3, 0), action)
    }

    #[test]
    fn push_stops_at_10_newtons_and_hard_food_gives_less() {
        for name in ["carrot", "bread"] {
            let p = plan(name, Action::Push);
            let peak = (0..(p.duration_s() * 1000.0) as usize)
                .map(|ms| p.at(ms as f64 / 1000.0).force_z_n)
                .fold(0.0, f64::max);
            assert!((peak - PUSH_FORCE_N).abs() < 0.5, "{name} peak {peak}");
        }
        assert!(
            plan("carrot", Action::Push).push_depth_m < plan("bread", Action::Push).push_depth_m
        );
    }

    #[test]
    fn grasp_ends_at_60_newtons_narrower_for_soft_food() {
        let carrot = plan("carrot", Action::Grasp);
        let bread = plan("bread", Action::Grasp);
        let end = |p: &ActionPlan| p.at(p.duration_s());
        assert_eq!(end(&carrot).gripper_force_n, GRASP_FORCE_N);
        let squeezed = |p: &ActionPlan| end(p).gripper_width_m / p.grasp_length_m;
        assert!(squeezed(&bread) < 0.7, "bread keeps {}", squeezed(&bread));
        assert!(
            squeezed(&carrot) > 0.95,
            "carrot keeps {}",
            squeezed(&carrot)
        );
    }

    #[test]
    fn released_slice_falls_to_the_board_and_the_arm_returns_home() {
        let p = plan("apple", Action::Release);
        let end = p.at(p.duration_s());
        assert_eq!(end.slice_bottom_m, 0.0);
        assert!((end.ee_m[2] - HOME_Z_M).abs() < 1e-9);
        let impacts = p.cues();
        assert!(matches!(impacts[0], Cue::Impact { speed_m_s, .. } if speed_m_s > 1.5));
    }
}
