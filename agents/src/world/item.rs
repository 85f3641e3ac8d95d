//! Each slice is its own item, and each trial handles it a little
//! differently.
//!
//! The catalog gives a food's typical values. Real slices of one food
//! differ from them, and the differences are what make the paper's tasks
//! hard: a probe that sees only "which food" learns nothing about the next
//! slice. [`Item::of`] draws one slice's own values, and [`Handling::of`]
//! one trial's own handling of it. Every draw is counter-addressed noise of
//! the world seed and the slice (or the trial), so every agent of a run
//! agrees on the same item without telling each other.
//!
//! What varies, why, and by how much:
//!
//! | what | why | how much |
//! |---|---|---|
//! | modulus | ripeness, variety, storage | lognormal, σ_log [`MODULUS_SIGMA_LOG`] |
//! | water | ripeness, drying on the bench | ±[`WATER_SIGMA_PCT`] points (σ) |
//! | size | where along the food the cut fell; one food to the next | profile × [`SIZE_SIGMA`] |
//! | thickness | a hand-guided knife | σ [`THICKNESS_SIGMA`], within ±15 % |
//! | angled cut | the blade's angle against the last face | a wedge, 0.5 to 1.5 × the thickness |
//! | colour | ripeness, variety | hue, saturation, value (see [`Item::of`]) |
//! | softening and set | each push and grasp crushes cells | per trial, see [`Item::of`] |
//! | push and grasp point | where vision put the slice | σ [`PUSH_OFFSET_SIGMA_MM`], [`GRASP_OFFSET_SIGMA_MM`] |
//! | grasp yaw, slip | the pads meet the faces at an angle, the slice rolls | σ 6°, σ 0.3 mm |
//! | restitution | how the slice lands: flat, on an edge | lognormal, σ_log 0.3 |
//! | force bias | the wrist sensor's drift with temperature | σ [`FORCE_BIAS_SIGMA_N`] per trial |
//! | juice | ripeness, how long it sat cut | lognormal, σ_log [`JUICE_SIGMA_LOG`] |
//! | how the flesh rings and cracks | the food's cells, pores, fibres and skin | per food, see [`Tissue`] |
//! | cracking | the slice's own cells | click density ×lognormal(σ_log 0.3), pitch σ 8 %; the clicks fall anew each trial |
//! | coupling gain | how the contact microphone sits each time | uniform ±[`COUPLING_DB`] dB |
//! | exposure, white balance | auto exposure, light drifting | σ 0.15 stop, σ 4 % per channel |

use pwf_protocol::messages::Trial;

use super::catalog::{food_of, Food};
use super::noise;

/// Spread of a slice's modulus around the catalog's, natural log: one σ is
/// ×1.5. Firmness of one apple cultivar spans about 2× over ripeness.
pub const MODULUS_SIGMA_LOG: f64 = 0.4;
/// Spread of a slice's water content, percentage points.
pub const WATER_SIGMA_PCT: f64 = 2.0;
/// Spread of the juice a slice gives, natural log: one σ is ×1.5, about
/// the spread between a ripe and an unripe fruit of one kind.
pub const JUICE_SIGMA_LOG: f64 = 0.4;
/// Spread of a food's ringing pitch against what its modulus gives,
/// natural log: one σ is ×1.65.
pub const TISSUE_PITCH_SIGMA_LOG: f64 = 0.5;
/// Spread of a food's ringing decay against what its modulus gives,
/// natural log.
pub const TISSUE_DECAY_SIGMA_LOG: f64 = 0.4;
/// Spread of how readily a food's cells burst against what its modulus and
/// turgor give, natural log: one σ is ×1.8. Sensory panels rank crispness
/// apart from firmness (an apple full of air spaces crunches, a potato
/// as firm and as wet hardly does).
pub const TISSUE_BRITTLENESS_SIGMA_LOG: f64 = 0.6;
/// Spread of a slice's cross-section from one whole food to the next.
pub const SIZE_SIGMA: f64 = 0.07;
/// Spread of a slice's thickness as cut, relative.
pub const THICKNESS_SIGMA: f64 = 0.06;
/// Largest relative error of a cut's thickness.
const THICKNESS_LIMIT: f64 = 0.15;
/// Spread of the push point around the slice's centre, mm.
pub const PUSH_OFFSET_SIGMA_MM: f64 = 3.0;
/// Spread of the grasp point along the slice, mm.
pub const GRASP_OFFSET_SIGMA_MM: f64 = 4.0;
/// Spread of the wrist force sensor's bias from trial to trial, N.
pub const FORCE_BIAS_SIGMA_N: f64 = 0.15;
/// Half-range of a microphone's coupling gain from trial to trial, dB.
pub const COUPLING_DB: f64 = 6.0;

/// One slice, as cut.
#[derive(Debug, Clone, PartialEq)]
pub struct Item {
    /// The food as this slice is: the catalog's labels, shape and density,
    /// with the slice's own modulus, water, size and colours.
    pub food: Food,
    /// Thickness at the slice's centre, mm (the label says the nominal one).
    pub thickness_mm: f64,
    /// How the thickness changes along the slice, mm per mm: a wedge for an
    /// angled cut, 0 for a straight one.
    pub wedge_slope: f64,
    /// How far a boiled slice's edges sag below its centre, relative.
    pub sag: f64,
    /// Stream id of everything keyed on this slice (its texture, its outline).
    pub key: u64,
    /// How this slice cracks under the hand.
    pub crackle: Crackle,
    /// How its food's flesh rings.
    pub tissue: Tissue,
}

/// How a food's flesh rings and cracks beyond what its modulus says.
///
/// A dropped slice rings at modes its stiffness sets only in part: the
/// size of its cells, its pores and air spaces, its fibres and its skin
/// shift the pitch, the damping and the spacing of the overtones, and the
/// catalog holds none of them. A cucumber and a pepper of one modulus
/// sound different, and a food's sound says which food it is better than
/// how hard it is. Each food (raw and boiled apart: boiling breaks the
/// cell walls) draws its tissue once per world, so the world seeds differ
/// in which foods sound alike.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tissue {
    /// The ringing's fundamental against the modulus's, × (lognormal,
    /// σ_log [`TISSUE_PITCH_SIGMA_LOG`]).
    pub ring_pitch: f64,
    /// How long it rings against the modulus's, × (lognormal, σ_log
    /// [`TISSUE_DECAY_SIGMA_LOG`]).
    pub ring_decay: f64,
    /// The second and third modes over the fundamental: a flat plate's
    /// 2.76 and 5.40, each ×(1 ± 0.1) (σ).
    pub overtones: [f64; 2],
    /// The crunch clicks' pitch against the modulus's, × (lognormal,
    /// σ_log 0.3).
    pub crack_pitch: f64,
    /// How often its cells burst under the hand against what its
    /// stiffness and turgor say, × (lognormal, σ_log
    /// [`TISSUE_BRITTLENESS_SIGMA_LOG`]): the cell walls' strength, the
    /// cells' size and the air between them.
    pub brittleness: f64,
}

impl Tissue {
    /// The tissue of `food` in the world of `seed`.
    pub fn of(seed: u64, food: &Food) -> Self {
        let stream = noise::hash_str(&food.slug()) ^ 0x7155;
        let draw = |n: u64| noise::gaussian(seed, stream, n);
        Self {
            ring_pitch: (TISSUE_PITCH_SIGMA_LOG * draw(0)).exp(),
            ring_decay: (TISSUE_DECAY_SIGMA_LOG * draw(1)).exp(),
            overtones: [
                2.76 * (1.0 + 0.1 * draw(2)).max(0.7),
                5.40 * (1.0 + 0.1 * draw(3)).max(0.7),
            ],
            crack_pitch: (0.3 * draw(4)).exp(),
            brittleness: (TISSUE_BRITTLENESS_SIGMA_LOG * draw(5)).exp(),
        }
    }
}

/// A slice's own way of cracking under the hand: how often and how high,
/// the same on each of its trials (its cells are what they are), while
/// the cracks themselves fall anew each trial.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crackle {
    /// Clicks per unit of compression against the food's typical, ×
    /// (lognormal, σ_log 0.3).
    pub density: f64,
    /// Their ringing pitch against the food's typical, × (σ 8 %).
    pub pitch: f64,
}

/// The slice a trial plays with: its id without the trial part
/// (`apple/s03/t2` and `apple/s03/cut` are slice `apple/s03`).
pub fn slice_key(trial: &Trial) -> &str {
    trial
        .id
        .rsplit_once('/')
        .map_or(trial.id.as_str(), |(slice, _)| slice)
}

/// Where along the food the slice was cut, 0 to 1, from its number in the
/// trial id (`s03` of 10); the middle when the id does not say.
fn position_along(trial: &Trial) -> f64 {
    slice_key(trial)
        .rsplit_once("/s")
        .and_then(|(_, n)| n.parse::<u8>().ok())
        .map_or(0.5, |n| {
            (f64::from(n.clamp(1, 10)) - 0.5) / f64::from(super::catalog::SLICES_PER_FOOD)
        })
}

/// A slice's cross-section relative to the food's typical one, by where
/// along the food it was cut: the ends of a fruit are smaller than its
/// middle, a loaf or a strip keeps its section.
fn size_profile(food: &Food, along: f64) -> f64 {
    use super::catalog::Shape;
    let bulge = (std::f64::consts::PI * along).sin();
    match food.shape {
        Shape::Round => 0.6 + 0.4 * bulge.sqrt(),
        Shape::Irregular => 0.75 + 0.25 * bulge,
        Shape::Strip | Shape::Rectangle => 0.92 + 0.08 * bulge,
    }
}

impl Item {
    /// The slice `trial` plays with, as it is at that trial: softer and
    /// thinner after the trials before it.
    ///
    /// - Colour: hue ±0.02 of a turn, saturation and value ×(1 ± 0.08) (σ),
    ///   one draw for the face and the rim together (a riper fruit is
    ///   riper throughout).
    /// - Softening: each earlier trial's push and grasp take 2–5 % off the
    ///   modulus (cells crushed under the pads).
    /// - Set: each earlier trial leaves the slice thinner by up to 3 %, the
    ///   more the softer the flesh (bread keeps a dent, carrot springs back).
    /// - Boiled: one look for every food (desaturated, paler, translucent),
    ///   with edges that sag up to 30 % below the centre.
    pub fn of(seed: u64, trial: &Trial) -> Self {
        let catalog = food_of(trial);
        let key = Keys::of(trial).item;
        let draw = |n: u64| noise::gaussian(seed, key, n);
        let mut food = catalog.clone();
        let fresh_modulus = catalog.youngs_modulus_kpa * (MODULUS_SIGMA_LOG * draw(0)).exp();
        food.water_pct = (catalog.water_pct + WATER_SIGMA_PCT * draw(1)).clamp(5.0, 98.0);
        food.juice_pct = catalog.juice_pct * (JUICE_SIGMA_LOG * draw(11)).exp();
        food.size_mm = catalog.size_mm
            * size_profile(&catalog, position_along(trial))
            * (1.0 + SIZE_SIGMA * draw(2)).max(0.7);
        let error = (THICKNESS_SIGMA * draw(3)).clamp(-THICKNESS_LIMIT, THICKNESS_LIMIT);
        let fresh_thickness_mm = trial.thickness_mm * (1.0 + error);
        let hsv = [0.02 * draw(4), 0.08 * draw(5), 0.08 * draw(6)];
        let earlier = f64::from(trial.trial);
        let softening = 0.02 + 0.03 * noise::uniform(seed, key, 7);
        food.youngs_modulus_kpa = fresh_modulus * (1.0 - softening).powf(earlier);
        let firmness = (fresh_modulus / 8000.0).sqrt().min(1.0);
        let set = 0.03 * (1.0 - firmness);
        let thickness_mm = fresh_thickness_mm * (1.0 - set).powf(earlier);
        let cooked = catalog.cooked;
        let recolour = |rgb: [u8; 3]| {
            let [h, s, v] = rgb_to_hsv(rgb);
            let (mut s, mut v) = (s * (1.0 + hsv[1]), v * (1.0 + hsv[2]));
            if cooked {
                s *= BOILED_SATURATION;
                v = v * (1.0 - BOILED_PALING) + BOILED_PALING;
            }
            hsv_to_rgb([
                (h + hsv[0]).rem_euclid(1.0),
                s.clamp(0.0, 1.0),
                v.clamp(0.0, 1.0),
            ])
        };
        food.face_rgb = recolour(catalog.face_rgb);
        food.rim_rgb = recolour(catalog.rim_rgb);
        let half_length_mm = food.size_mm * 0.5 / trial.angle_deg.to_radians().cos();
        let wedge_slope = if trial.angle_deg == 0.0 {
            0.0
        } else {
            trial.angle_deg.signum() * 0.5 * thickness_mm / half_length_mm
        };
        let sag = if cooked {
            0.15 + 0.15 * noise::uniform(seed, key, 8)
        } else {
            0.0
        };
        let crackle = Crackle {
            density: (0.3 * draw(9)).exp(),
            pitch: (1.0 + 0.08 * draw(10)).max(0.7),
        };
        Self {
            food,
            thickness_mm,
            wedge_slope,
            sag,
            key,
            crackle,
            tissue: Tissue::of(seed, &catalog),
        }
    }

    /// Thickness at `u_mm` along the slice and `r` (0 at the centre, 1 at
    /// the outline) out from its centre, mm: the wedge, and a boiled
    /// slice's sag towards its edges.
    pub fn thickness_at_mm(&self, u_mm: f64, r: f64) -> f64 {
        let wedge = self.thickness_mm + self.wedge_slope * u_mm;
        wedge * (1.0 - self.sag * r.clamp(0.0, 1.0).powi(4))
    }

    /// How glossy the cut face is, 0–1: wet flesh shines, boiled flesh more.
    pub fn gloss(&self) -> f64 {
        let wet = ((self.food.water_pct - 80.0) / 15.0).clamp(0.0, 1.0);
        if self.food.cooked {
            (0.3 + wet).min(1.0)
        } else {
            wet
        }
    }
}

/// How much of a boiled slice's saturation is left.
const BOILED_SATURATION: f64 = 0.6;
/// How far a boiled slice's value moves towards white (translucent flesh
/// lets the light through).
const BOILED_PALING: f64 = 0.1;

/// One trial's handling of its slice.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Handling {
    /// Where the fingertip pushes, mm from the slice's centre, along and across it.
    pub push_offset_mm: [f64; 2],
    /// Where the pads grasp, mm along the slice from its centre.
    pub grasp_offset_mm: f64,
    /// Yaw of the pads against the slice's faces, rad: they squeeze a
    /// longer chord.
    pub grasp_yaw_rad: f64,
    /// How far the slice rolls between the pads as they close, m.
    pub slip_m: f64,
    /// Restitution of the landing against the flesh's own, ×.
    pub restitution_factor: f64,
    /// How strongly the landing excites each of the slice's three ringing
    /// modes against a flat landing, × (flat or on an edge).
    pub mode_mix: [f64; 3],
    /// The wrist force sensor's bias during the trial, N: it wanders with
    /// temperature and nobody re-zeroes it between trials, so the arm
    /// stops its push when the reading, not the force, reaches the target.
    pub force_bias_n: f64,
}

impl Handling {
    /// How `trial` handles its slice.
    pub fn of(seed: u64, trial: &Trial) -> Self {
        let stream = Keys::of(trial).trial ^ 0x4a4d;
        let draw = |n: u64| noise::gaussian(seed, stream, n);
        Self {
            push_offset_mm: [
                PUSH_OFFSET_SIGMA_MM * draw(0),
                PUSH_OFFSET_SIGMA_MM * draw(1),
            ],
            grasp_offset_mm: GRASP_OFFSET_SIGMA_MM * draw(2),
            grasp_yaw_rad: 6f64.to_radians() * draw(3),
            slip_m: 0.3e-3 * draw(4),
            restitution_factor: (0.3 * draw(5)).exp(),
            mode_mix: [7, 8, 9].map(|n| (0.4 * draw(n)).exp()),
            force_bias_n: FORCE_BIAS_SIGMA_N * draw(6),
        }
    }

    /// How loud the trial is on a microphone: the coupling of a contact
    /// microphone changes each time it is pressed on, uniform in ±6 dB.
    pub fn coupling_gain(seed: u64, trial_stream: u64, mic_stream: u64) -> f64 {
        let u = noise::uniform(seed, trial_stream ^ 0xc0b1, mic_stream);
        10f64.powf(COUPLING_DB * (2.0 * u - 1.0) / 20.0)
    }
}

/// The streams that key a trial's noise: the trial's own, and its slice's
/// (what sounds like this slice sounds alike on every trial of it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Keys {
    /// The trial's stream id.
    pub trial: u64,
    /// The slice's stream id ([`Item::key`]).
    pub item: u64,
}

impl Keys {
    /// The keys of `trial`.
    pub fn of(trial: &Trial) -> Self {
        Self {
            trial: noise::hash_str(&trial.id),
            item: noise::hash_str(slice_key(trial)),
        }
    }
}

/// RGB (0–255) to hue (turns), saturation and value (0–1).
fn rgb_to_hsv(rgb: [u8; 3]) -> [f64; 3] {
    let [r, g, b] = rgb.map(|c| f64::from(c) / 255.0);
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let delta = max - min;
    let hue = if delta == 0.0 {
        0.0
    } else if max == r {
        ((g - b) / delta).rem_euclid(6.0) / 6.0
    } else if max == g {
        ((b - r) / delta + 2.0) / 6.0
    } else {
        ((r - g) / delta + 4.0) / 6.0
    };
    let saturation = if max == 0.0 { 0.0 } else { delta / max };
    [hue, saturation, max]
}

/// Hue (turns), saturation and value (0–1) to RGB (0–255).
fn hsv_to_rgb([h, s, v]: [f64; 3]) -> [u8; 3] {
    let sector = h * 6.0;
    let c = v * s;
    let x = c * (1.0 - (sector.rem_euclid(2.0) - 1.0).abs());
    let (r, g, b) = match sector as u32 % 6 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [r, g, b].map(|channel| ((channel + m) * 255.0).round().clamp(0.0, 255.0) as u8)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::catalog::{food, raw_foods, trial, SLICES_PER_FOOD};

    fn items_of(name: &str, trial_no: u32) -> Vec<Item> {
        let f = food(name, false).unwrap();
        (0..200u64)
            .flat_map(|seed| {
                (1..=SLICES_PER_FOOD)
                    .map(|n| Item::of(seed, &trial(&f, n, trial_no)))
                    .collect::<Vec<_>>()
            })
            .collect()
    }

    fn mean_sd(xs: impl Iterator<Item = f64>) -> (f64, f64) {
        let xs: Vec<f64> = xs.collect();
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64;
        (mean, var.sqrt())
    }

    #[test]
    fn a_slices_modulus_is_lognormal_around_the_catalogs() {
        let catalog = food("apple", false).unwrap().youngs_modulus_kpa;
        let (mean, sd) = mean_sd(
            items_of("apple", 0)
                .iter()
                .map(|i| (i.food.youngs_modulus_kpa / catalog).ln()),
        );
        assert!(mean.abs() < 0.04, "log mean {mean}");
        assert!((sd - MODULUS_SIGMA_LOG).abs() < 0.03, "log sd {sd}");
    }

    #[test]
    fn a_slices_juice_is_lognormal_around_the_catalogs() {
        let catalog = food("tomato", false).unwrap().juice_pct;
        let (mean, sd) = mean_sd(
            items_of("tomato", 0)
                .iter()
                .map(|i| (i.food.juice_pct / catalog).ln()),
        );
        assert!(mean.abs() < 0.04, "log mean {mean}");
        assert!((sd - JUICE_SIGMA_LOG).abs() < 0.03, "log sd {sd}");
    }

    #[test]
    fn a_foods_tissue_is_one_per_world_and_spreads_across_worlds() {
        let apple = food("apple", false).unwrap();
        let items = items_of("apple", 0);
        assert!(items[..10].iter().all(|i| i.tissue == items[0].tissue));
        let boiled = food("apple", true).unwrap();
        assert_ne!(Tissue::of(3, &apple), Tissue::of(3, &boiled));
        let tissues: Vec<Tissue> = (0..2000).map(|seed| Tissue::of(seed, &apple)).collect();
        let (pitch_mean, pitch_sd) = mean_sd(tissues.iter().map(|t| t.ring_pitch.ln()));
        let (_, decay_sd) = mean_sd(tissues.iter().map(|t| t.ring_decay.ln()));
        let (_, brittleness_sd) = mean_sd(tissues.iter().map(|t| t.brittleness.ln()));
        let (overtone_mean, overtone_sd) = mean_sd(tissues.iter().map(|t| t.overtones[0]));
        assert!(pitch_mean.abs() < 0.04, "log mean {pitch_mean}");
        assert!(
            (pitch_sd - TISSUE_PITCH_SIGMA_LOG).abs() < 0.03,
            "{pitch_sd}"
        );
        assert!(
            (decay_sd - TISSUE_DECAY_SIGMA_LOG).abs() < 0.03,
            "{decay_sd}"
        );
        assert!(
            (brittleness_sd - TISSUE_BRITTLENESS_SIGMA_LOG).abs() < 0.03,
            "{brittleness_sd}"
        );
        assert!((overtone_mean - 2.76).abs() < 0.03 && (overtone_sd - 0.276).abs() < 0.03);
    }

    #[test]
    fn thickness_varies_by_about_six_percent_within_fifteen() {
        let items = items_of("carrot", 0);
        let relative: Vec<f64> = items
            .iter()
            .zip((0..200u64).flat_map(|_| 1..=SLICES_PER_FOOD))
            .map(|(item, n)| {
                let nominal = trial(&food("carrot", false).unwrap(), n, 0).thickness_mm;
                item.thickness_mm / nominal - 1.0
            })
            .collect();
        let (mean, sd) = mean_sd(relative.iter().copied());
        assert!(
            mean.abs() < 0.005 && (sd - THICKNESS_SIGMA).abs() < 0.006,
            "{mean} {sd}"
        );
        assert!(relative.iter().all(|r| r.abs() <= THICKNESS_LIMIT + 1e-12));
    }

    #[test]
    fn each_trial_softens_and_sets_the_slice() {
        let bread = food("bread", false).unwrap();
        let first = Item::of(4, &trial(&bread, 2, 0));
        let fifth = Item::of(4, &trial(&bread, 2, 4));
        let softened = fifth.food.youngs_modulus_kpa / first.food.youngs_modulus_kpa;
        assert!(
            (0.95f64.powi(4)..=0.98f64.powi(4)).contains(&softened),
            "{softened}"
        );
        let set = fifth.thickness_mm / first.thickness_mm;
        assert!(
            (0.97f64.powi(4)..1.0).contains(&set),
            "bread keeps a dent: {set}"
        );
        let carrot = food("carrot", false).unwrap();
        let springs = Item::of(4, &trial(&carrot, 2, 4)).thickness_mm
            / Item::of(4, &trial(&carrot, 2, 0)).thickness_mm;
        assert!(springs > set, "carrot springs back more than bread");
    }

    #[test]
    fn the_trials_of_one_slice_share_its_draws_and_slices_differ() {
        let apple = food("apple", false).unwrap();
        let a = Item::of(1, &trial(&apple, 3, 0));
        let cut = Item::of(1, &crate::world::catalog::cut_trial(&apple, 3));
        assert_eq!(a, cut);
        assert_ne!(a, Item::of(1, &trial(&apple, 4, 0)));
        assert_ne!(a, Item::of(2, &trial(&apple, 3, 0)));
    }

    #[test]
    fn ends_of_a_round_food_are_smaller_than_its_middle() {
        let apple = food("apple", false).unwrap();
        let size = |n: u8| {
            mean_sd((0..300).map(|seed| Item::of(seed, &trial(&apple, n, 0)).food.size_mm)).0
        };
        assert!(size(1) < 0.85 * size(5), "{} vs {}", size(1), size(5));
    }

    #[test]
    fn colours_vary_per_slice_and_boiling_looks_alike_across_foods() {
        let (_, value_sd) = mean_sd(
            items_of("carrot", 0)
                .iter()
                .map(|i| rgb_to_hsv(i.food.face_rgb)[2]),
        );
        assert!(value_sd > 0.03, "value spread {value_sd}");
        for raw in raw_foods()
            .into_iter()
            .filter(|f| food(&f.name, true).is_some())
        {
            let boiled = food(&raw.name, true).unwrap();
            let mean_hsv = |f: &Food| {
                let items: Vec<[f64; 3]> = (0..100)
                    .map(|seed| rgb_to_hsv(Item::of(seed, &trial(f, 3, 0)).food.face_rgb))
                    .collect();
                [1, 2].map(|c| items.iter().map(|x| x[c]).sum::<f64>() / items.len() as f64)
            };
            let ([s_raw, v_raw], [s_boiled, v_boiled]) = (mean_hsv(&raw), mean_hsv(&boiled));
            assert!(
                (s_boiled / s_raw - BOILED_SATURATION).abs() < 0.08,
                "{}: saturation {s_raw} → {s_boiled}",
                raw.name
            );
            assert!(v_boiled > v_raw, "{}: paler when boiled", raw.name);
        }
    }

    #[test]
    fn angled_cuts_are_wedges_and_boiled_edges_sag() {
        let apple = food("apple", false).unwrap();
        let angled = (1..=SLICES_PER_FOOD)
            .map(|n| trial(&apple, n, 0))
            .find(|t| t.angle_deg != 0.0)
            .unwrap();
        let item = Item::of(1, &angled);
        let half = item.food.size_mm * 0.5 / angled.angle_deg.to_radians().cos();
        let thin = item.thickness_at_mm(-half * angled.angle_deg.signum(), 0.0);
        let thick = item.thickness_at_mm(half * angled.angle_deg.signum(), 0.0);
        assert!((thin / item.thickness_mm - 0.5).abs() < 1e-9);
        assert!((thick / item.thickness_mm - 1.5).abs() < 1e-9);
        let boiled = Item::of(1, &trial(&food("apple", true).unwrap(), 3, 0));
        assert!(boiled.thickness_at_mm(0.0, 1.0) < 0.86 * boiled.thickness_at_mm(0.0, 0.0));
    }

    #[test]
    fn hsv_round_trips() {
        for rgb in [
            [238, 228, 188],
            [205, 35, 30],
            [45, 95, 45],
            [0, 0, 0],
            [255, 255, 255],
        ] {
            let back = hsv_to_rgb(rgb_to_hsv(rgb));
            assert!(
                rgb.iter().zip(back).all(|(a, b)| a.abs_diff(b) <= 1),
                "{rgb:?} → {back:?}"
            );
        }
    }

    #[test]
    fn coupling_gain_spans_six_decibels_either_way() {
        let db: Vec<f64> = (0..5000u64)
            .map(|n| 20.0 * Handling::coupling_gain(3, n, 0xb0a2d).log10())
            .collect();
        let (mean, sd) = mean_sd(db.iter().copied());
        assert!(db.iter().all(|d| d.abs() <= COUPLING_DB));
        assert!(
            mean.abs() < 0.2 && (sd - COUPLING_DB / 3f64.sqrt()).abs() < 0.15,
            "{mean} {sd}"
        );
    }
}
