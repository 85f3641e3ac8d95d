//! The knife's cut of one slice: slicing strokes, learned as a DMP from the
//! shipped demonstrations, chained until the blade reaches the board.
//!
//! Like [`plan`](super::plan) for the playing skills, a [`CutPlan`] is a
//! pure function of (seed, trial), so the knife arm, the microphones and the
//! cameras of one run agree on it without talking.
//!
//! **The food.** [`CutProperties`] derives what shapes a cut from the
//! catalog's physical values: fracture *toughness* (J/m², rising with
//! Young's modulus), *crunch* (stiff, turgid flesh fractures in clicks) and
//! *stickiness* (soft, drier food drags on the blade).
//!
//! **The strokes.** The food stands `height` tall; the blade's edge meets
//! it along a chord whose length depends on the depth (a disc's chord grows
//! then shrinks; a block's is its width). Each stroke does about the same
//! work, so it sinks `STROKE_WORK_J / (toughness × chord)`: a carrot takes
//! a dozen short strokes, a tomato a few deep ones. An angled cut sinks
//! along its tilted plane and so cuts a longer chord. The strokes are the
//! stroke DMP rolled out to each new goal and chained, velocity included.
//!
//! **Cut-through.** The board stops the blade: the first instant the edge
//! reaches z = 0, the knife feels the board's reaction, stops the chain and
//! lifts home. That instant is [`CutPlan::through_s`].
//!
//! **Forces** on the knife: the food resists sinking with its toughness
//! along the chord (less when the blade draws sideways faster than it sinks,
//! the slice/push ratio of cutting mechanics), drags on the blade with its
//! stickiness, and cracks in a sawtooth where it is crunchy.

use std::sync::OnceLock;

use pwf_protocol::messages::Trial;

use super::catalog::{Food, Shape};
use super::item::{Item, Keys};
use super::noise;
use super::plan::{min_jerk, slice_position_m, Kinematics, HOME_Z_M};
use crate::dmp::{chain, Demonstration, Dmp, DmpConfig, Link, State};

/// The knife's state rate, Hz: its plan is sampled on the arm's 1 kHz grid.
pub const RATE_HZ: f64 = 1000.0;
/// Duration of one slicing stroke, s.
pub const STROKE_S: f64 = 1.2;
/// Work one stroke does on the food, J.
const STROKE_WORK_J: f64 = 0.06;
/// Shallowest and deepest stroke, m.
const STROKE_DEPTH_M: (f64, f64) = (0.0015, 0.012);
/// The most strokes a cut takes: tough, tall food is pressed harder so
/// that it is through by then.
const MAX_STROKES: usize = 40;
/// The edge waits this far above the food before the first stroke, m.
const APPROACH_GAP_M: f64 = 0.002;
/// Time to come down from home and to lift back, s.
const MOVE_S: f64 = 0.8;
/// Pause on the board after cut-through, s.
const DWELL_S: f64 = 0.2;
/// The board's stiffness under the blade, N/m.
const BOARD_N_M: f64 = 2.0e4;
/// How fast the board's push fades once the arm stops pressing, s.
const KNOCK_S: f64 = 0.015;
/// Where the knife waits between cuts: its edge above the board, m.
pub const KNIFE_HOME_M: [f64; 3] = [0.45, 0.06, HOME_Z_M];
/// Where the tongs wait between cuts, m.
pub const TONGS_HOME_M: [f64; 3] = [0.50, -0.15, HOME_Z_M];
/// How hard the tongs hold the food, N: on the board, and for an in-hand cut.
const HOLD_FORCE_N: (f64, f64) = (15.0, 30.0);
/// Share of the knife's push the tongs feel: on the board, and in hand.
const TONGS_SHARE: (f64, f64) = (0.1, 0.45);
/// Spacing of crunchy food's cracks along the cut, m.
const CRACK_SPACING_M: f64 = 0.0006;

/// What a food's flesh does to a knife.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CutProperties {
    /// Fracture toughness, J/m².
    pub toughness_j_m2: f64,
    /// How much of the resistance comes in cracks, 0–1.
    pub crunch: f64,
    /// How much the flesh drags on the blade, 0–1.
    pub stickiness: f64,
}

/// The cutting properties of `food`, from its modulus and water content.
pub fn cut_properties(food: &Food) -> CutProperties {
    let stiffness = (food.youngs_modulus_kpa / 8000.0).sqrt().min(1.0);
    let wet = food.water_pct / 100.0;
    CutProperties {
        toughness_j_m2: 80.0 + 0.12 * food.youngs_modulus_kpa,
        crunch: (stiffness * wet).clamp(0.0, 1.0),
        stickiness: ((1.0 - stiffness) * (1.0 - wet) * 2.0).clamp(0.0, 1.0),
    }
}

/// Height of the whole food lying on the board, m.
pub fn food_height_m(food: &Food) -> f64 {
    let share = match food.shape {
        Shape::Round => 1.0,
        Shape::Strip => 0.6,
        Shape::Rectangle => 0.6,
        Shape::Irregular => 0.5,
    };
    share * food.size_mm * 1e-3
}

/// Length of the blade in the food at `depth_m` below its top, m.
fn chord_m(food: &Food, depth_m: f64) -> f64 {
    let height = food_height_m(food);
    let u = depth_m.clamp(0.0, height);
    match food.shape {
        Shape::Round => 2.0 * (u * (height - u)).sqrt().max(0.002),
        Shape::Strip => 0.4 * food.size_mm * 1e-3,
        Shape::Rectangle => food.size_mm * 1e-3,
        // A lump: widest in the middle, never a point.
        Shape::Irregular => {
            let width = 0.7 * food.size_mm * 1e-3;
            width * (0.4 + 0.6 * (std::f64::consts::PI * u / height).sin())
        }
    }
}

/// The slicing stroke, fitted once from the shipped demonstrations.
pub fn stroke_skill() -> &'static Dmp {
    static SKILL: OnceLock<Dmp> = OnceLock::new();
    SKILL.get_or_init(|| {
        let demos: Vec<Demonstration> = [
            include_str!("../../data/demonstrations/stroke_1.csv"),
            include_str!("../../data/demonstrations/stroke_2.csv"),
            include_str!("../../data/demonstrations/stroke_3.csv"),
            include_str!("../../data/demonstrations/stroke_4.csv"),
        ]
        .iter()
        .map(|csv| Demonstration::from_csv(csv).expect("the shipped demonstrations parse"))
        .collect();
        Dmp::fit(&demos, DmpConfig::default()).expect("the shipped demonstrations fit")
    })
}

/// Where the knife is and what it feels at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KnifeKinematics {
    /// Middle of the blade's edge, m, base frame.
    pub edge_m: [f64; 3],
    /// Its velocity, m/s.
    pub velocity_m_s: [f64; 3],
    /// Force of the food and board on the knife, N (up positive).
    pub force_n: [f64; 3],
    /// How deep the edge is in the food, m (0 above it).
    pub depth_in_food_m: f64,
}

/// The cut of one trial's slice, as a function of time since it began.
#[derive(Debug, Clone)]
pub struct CutPlan {
    food: Food,
    properties: CutProperties,
    height_m: f64,
    angle_rad: f64,
    /// The edge's path at [`RATE_HZ`], from the first sample of the approach.
    path: Vec<[f64; 3]>,
    strokes: usize,
    through_s: f64,
    /// Cut between the tongs.
    in_hand: bool,
    /// Where the tongs hold the food, m.
    hold_m: [f64; 3],
    keys: Keys,
}

/// A minimum-jerk move from `from` to `to` over [`MOVE_S`], both ends
/// included, at [`RATE_HZ`].
fn move_between(from: [f64; 3], to: [f64; 3]) -> Vec<[f64; 3]> {
    let samples = (MOVE_S * RATE_HZ) as usize;
    (0..=samples)
        .map(|k| {
            let p = min_jerk(k as f64 / samples as f64).0;
            [0, 1, 2].map(|d| from[d] + (to[d] - from[d]) * p)
        })
        .collect()
}

impl CutPlan {
    /// Plans the cut of `trial`'s slice: its food (as this item is),
    /// thickness and angle.
    pub fn new(seed: u64, trial: &Trial) -> Self {
        let item = Item::of(seed, trial);
        let food = item.food;
        let properties = cut_properties(&food);
        let height_m = food_height_m(&food);
        let angle_rad = trial.angle_deg.to_radians();
        let [x, y] = slice_position_m(seed, trial);
        // The blade starts behind the food and draws forward through it, in
        // the plane `thickness` from the food's end.
        let top = [
            x - 0.03,
            y + item.thickness_mm * 1e-3,
            height_m + APPROACH_GAP_M,
        ];
        let mut path = move_between(KNIFE_HOME_M, top);

        // Each stroke's goal: sink as deep as its work allows at the chord
        // it starts from, aiming 1 mm into the board for the last one.
        let mut goals = Vec::new();
        let mut depth = 0.0;
        let stroke = stroke_skill();
        let through_depth = height_m + APPROACH_GAP_M + 0.001;
        while depth < height_m + APPROACH_GAP_M {
            let along = chord_m(&food, depth - APPROACH_GAP_M) / angle_rad.cos();
            // A person's strokes vary by a tenth.
            let jitter = 1.0 + 0.1 * noise::gaussian(seed, 0xc07, goals.len() as u64);
            let sink = (STROKE_WORK_J / (properties.toughness_j_m2 * along))
                .clamp(STROKE_DEPTH_M.0, STROKE_DEPTH_M.1)
                * jitter.clamp(0.7, 1.3);
            // A tall, tough food is pressed harder rather than sawn for
            // ever: the cut is through by its last allowed stroke.
            let strokes_left = (MAX_STROKES - goals.len()) as f64;
            let sink = sink.max((through_depth - depth) / strokes_left);
            depth = (depth + sink).min(through_depth);
            let lateral = (depth - APPROACH_GAP_M).max(0.0) * angle_rad.tan();
            goals.push([top[0], top[1] + lateral, top[2] - depth]);
        }
        let links: Vec<Link> = goals
            .iter()
            .map(|goal| Link {
                dmp: stroke,
                goal,
                duration_s: STROKE_S,
            })
            .collect();
        let strokes = chain(State::at_rest(top.to_vec()), &links, RATE_HZ)
            .expect("the stroke skill rolls out from any start");
        let mut through = None;
        for k in 1..strokes.times_s.len() {
            let p = strokes.position(k);
            if p[2] <= 0.0 {
                through = Some(path.len());
                path.push([p[0], p[1], 0.0]);
                break;
            }
            path.push([p[0], p[1], p[2]]);
        }
        let through_index = through.unwrap_or(path.len() - 1);
        // The strokes begin at the approach's last sample; stroke `j` holds
        // the chain's samples (j·n, (j+1)·n].
        let approach_end = (MOVE_S * RATE_HZ) as usize;
        let per_stroke = (STROKE_S * RATE_HZ) as usize;
        let stroke_count = (through_index - approach_end).saturating_sub(1) / per_stroke + 1;
        let rest = path[through_index];
        path.extend(std::iter::repeat_n(rest, (DWELL_S * RATE_HZ) as usize));
        path.extend(move_between(rest, KNIFE_HOME_M).into_iter().skip(1));
        Self {
            food,
            properties,
            height_m,
            angle_rad,
            in_hand: trial.in_hand,
            hold_m: [x, y - 0.02, 0.5 * height_m],
            path,
            strokes: stroke_count,
            through_s: through_index as f64 / RATE_HZ,
            keys: Keys::of(trial),
        }
    }

    /// The streams that key this cut's noise.
    pub fn keys(&self) -> Keys {
        self.keys
    }

    /// The food being cut.
    pub fn food(&self) -> &Food {
        &self.food
    }

    /// Its cutting properties.
    pub fn properties(&self) -> CutProperties {
        self.properties
    }

    /// Slicing strokes until the blade reached the board.
    pub fn strokes(&self) -> usize {
        self.strokes
    }

    /// When the edge reached the board, s since the cut began.
    pub fn through_s(&self) -> f64 {
        self.through_s
    }

    /// The whole cut, approach to lift, s.
    pub fn duration_s(&self) -> f64 {
        (self.path.len() - 1) as f64 / RATE_HZ
    }

    /// The cut's duration, ns, in whole milliseconds (the arm's grid).
    pub fn duration_ns(&self) -> i64 {
        (self.path.len() as i64 - 1) * 1_000_000
    }

    /// Height of the food, m.
    pub fn food_height_m(&self) -> f64 {
        self.height_m
    }

    /// The knife `t_s` seconds into the cut (held at home after it).
    pub fn at(&self, t_s: f64) -> KnifeKinematics {
        let last = self.path.len() - 1;
        let index = ((t_s * RATE_HZ).round().max(0.0) as usize).min(last);
        let edge_m = self.path[index];
        let before = self.path[index.saturating_sub(1)];
        let velocity_m_s = if index == 0 {
            [0.0; 3]
        } else {
            [0, 1, 2].map(|d| (edge_m[d] - before[d]) * RATE_HZ)
        };
        let depth_in_food_m = (self.height_m - edge_m[2]).clamp(0.0, self.height_m);
        let mut force_n = [0.0; 3];
        if depth_in_food_m > 0.0 && t_s < self.through_s {
            let p = &self.properties;
            let chord = chord_m(&self.food, depth_in_food_m) / self.angle_rad.cos();
            let [vx, _, vz] = velocity_m_s;
            let sinking = (-vz).max(0.0);
            // Slice/push ratio: a blade drawn sideways needs less push.
            let push_share = sinking / (sinking.powi(2) + vx.powi(2) + 1e-8).sqrt();
            let crack = 1.0 + 0.6 * p.crunch * ((depth_in_food_m / CRACK_SPACING_M).fract() - 0.5);
            let resist = p.toughness_j_m2 * chord * (0.25 + 0.75 * push_share) * crack;
            force_n[2] = resist;
            let drag = (0.15 + 0.6 * p.stickiness) * resist + 8.0 * p.stickiness * chord;
            force_n[0] = -vx.signum() * drag * (vx.abs() / 0.02).min(1.0);
        }
        let since_through = t_s - self.through_s;
        if (0.0..DWELL_S).contains(&since_through) {
            // The board pushes back once the blade meets it, fading as the
            // arm stops pressing.
            force_n[2] += BOARD_N_M * 0.001 * (-since_through / KNOCK_S).exp();
        }
        KnifeKinematics {
            edge_m,
            velocity_m_s,
            force_n,
            depth_in_food_m,
        }
    }

    /// The tongs `t_s` seconds into the cut: they come down with the knife,
    /// hold the food beside the cut (harder, and taking more of the push,
    /// for an in-hand cut) and let go once the knife is through.
    pub fn tongs_at(&self, t_s: f64) -> Kinematics {
        let mut k = tongs_home();
        let release_s = self.through_s + DWELL_S;
        let (from, to, since) = if t_s < release_s {
            (TONGS_HOME_M, self.hold_m, t_s)
        } else {
            (self.hold_m, TONGS_HOME_M, t_s - release_s)
        };
        let (p, dp) = min_jerk(since / MOVE_S);
        k.ee_m = [0, 1, 2].map(|d| from[d] + (to[d] - from[d]) * p);
        k.ee_vz_m_s = (to[2] - from[2]) * dp / MOVE_S;
        if t_s >= MOVE_S && t_s < release_s {
            let (force, share) = if self.in_hand {
                (HOLD_FORCE_N.1, TONGS_SHARE.1)
            } else {
                (HOLD_FORCE_N.0, TONGS_SHARE.0)
            };
            k.gripper_width_m = chord_m(&self.food, 0.5 * self.height_m);
            k.gripper_force_n = force;
            k.force_z_n = share * self.at(t_s).force_n[2];
        }
        k
    }

    /// When the food cracks, s since the cut began: each time the edge
    /// sinks past another crack of a crunchy food (the sound's clicks).
    pub fn cracks_s(&self) -> Vec<f64> {
        if self.properties.crunch < 0.3 {
            return Vec::new();
        }
        let mut cracks = Vec::new();
        let mut next = CRACK_SPACING_M;
        for (k, p) in self.path.iter().enumerate() {
            let depth = self.height_m - p[2];
            if depth >= next && (k as f64) < self.through_s * RATE_HZ {
                cracks.push(k as f64 / RATE_HZ);
                next += CRACK_SPACING_M;
            }
        }
        cracks
    }
}

impl KnifeKinematics {
    /// The knife as an arm's state: its edge is the end effector, the food's
    /// push and drag its wrench.
    pub fn as_arm(&self) -> Kinematics {
        Kinematics {
            ee_m: self.edge_m,
            ee_vz_m_s: self.velocity_m_s[2],
            gripper_width_m: 0.0,
            force_z_n: self.force_n[2],
            force_x_n: self.force_n[0],
            gripper_force_n: 0.0,
            slice_bottom_m: 0.0,
        }
    }
}

/// The knife waiting at [`KNIFE_HOME_M`].
pub fn knife_home() -> Kinematics {
    Kinematics {
        ee_m: KNIFE_HOME_M,
        gripper_width_m: 0.0,
        ..Kinematics::home([KNIFE_HOME_M[0], KNIFE_HOME_M[1]])
    }
}

/// The tongs waiting at [`TONGS_HOME_M`], open.
pub fn tongs_home() -> Kinematics {
    Kinematics::home([TONGS_HOME_M[0], TONGS_HOME_M[1]])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::catalog::{food, trial};

    fn plan(name: &str, slice: u8) -> CutPlan {
        CutPlan::new(1, &trial(&food(name, false).unwrap(), slice, 0))
    }

    #[test]
    fn every_cut_reaches_the_board_and_lifts_home() {
        for name in [
            "carrot",
            "tomato",
            "bread",
            "cheddar",
            "bell pepper",
            "raw steak",
        ] {
            let p = plan(name, 1);
            let through = p.at(p.through_s());
            assert!(
                through.edge_m[2].abs() < 1e-12,
                "{name} stops at {:?}",
                through
            );
            assert!(p.at(p.through_s() - 0.05).edge_m[2] > 0.0, "{name}");
            let end = p.at(p.duration_s());
            assert!(
                (0..3).all(|d| (end.edge_m[d] - KNIFE_HOME_M[d]).abs() < 1e-9),
                "{name} ends at {end:?}"
            );
            assert_eq!(p.at(0.0).edge_m, KNIFE_HOME_M, "{name} starts at home");
            // The tongs hold the food while the knife cuts, and go home.
            let holding = p.tongs_at(p.through_s() - 0.1);
            assert!(
                holding.gripper_force_n > 10.0 && holding.force_z_n > 0.0,
                "{holding:?}"
            );
            assert_eq!(p.tongs_at(p.duration_s() + 1.0).ee_m, TONGS_HOME_M);
            assert!(
                p.strokes() >= 2 && p.strokes() < MAX_STROKES,
                "{name}: {}",
                p.strokes()
            );
            println!(
                "{name}: {:.0} mm tall, {} strokes, through at {:.1} s, {} cracks",
                p.food_height_m() * 1e3,
                p.strokes(),
                p.through_s(),
                p.cracks_s().len()
            );
            // The board knocks back.
            let knock = p.at(p.through_s() + 0.001).force_n[2];
            assert!(knock > 10.0, "{name}: knock {knock} N");
        }
    }

    #[test]
    fn every_food_of_the_catalog_is_cut_through() {
        for food in crate::world::catalog::foods() {
            for slice in [1, 5] {
                let p = CutPlan::new(3, &trial(&food, slice, 0));
                let through = p.at(p.through_s());
                assert!(
                    through.edge_m[2].abs() < 1e-12 && p.strokes() <= MAX_STROKES,
                    "{} slice {slice}: {} strokes, stops at {:?}",
                    food.slug(),
                    p.strokes(),
                    through.edge_m
                );
            }
        }
    }

    #[test]
    fn hard_food_takes_more_strokes_and_pushes_back_harder() {
        let (carrot, tomato) = (plan("carrot", 1), plan("tomato", 1));
        let per_mm = |p: &CutPlan| p.strokes() as f64 / (p.food_height_m() * 1e3);
        assert!(
            per_mm(&carrot) > 2.0 * per_mm(&tomato),
            "{} vs {}",
            carrot.strokes(),
            tomato.strokes()
        );
        let peak = |p: &CutPlan| {
            (0..(p.through_s() * 1000.0) as usize)
                .map(|ms| p.at(ms as f64 / 1000.0).force_n[2])
                .fold(0.0, f64::max)
        };
        assert!(
            peak(&carrot) > 2.0 * peak(&tomato),
            "{} vs {}",
            peak(&carrot),
            peak(&tomato)
        );
        assert!(!carrot.cracks_s().is_empty());
        assert!(tomato.cracks_s().is_empty());
    }

    #[test]
    fn an_angled_cut_moves_sideways_as_it_sinks() {
        let apple = food("apple", false).unwrap();
        let angled = (1..=14)
            .map(|n| trial(&apple, n, 0))
            .find(|t| t.angle_deg == 30.0)
            .unwrap();
        let p = CutPlan::new(1, &angled);
        let start = p.at(MOVE_S);
        let through = p.at(p.through_s());
        let sideways = through.edge_m[1] - start.edge_m[1];
        let expected = p.food_height_m() * 30f64.to_radians().tan();
        assert!(
            (sideways - expected).abs() < 0.004,
            "{sideways} vs {expected}"
        );
    }

    #[test]
    fn the_plan_is_the_same_for_the_same_seed_and_trial() {
        let t = trial(&food("potato", false).unwrap(), 4, 2);
        let (a, b) = (CutPlan::new(7, &t), CutPlan::new(7, &t));
        assert_eq!(a.path, b.path);
        assert_ne!(CutPlan::new(8, &t).path, a.path);
    }
}
