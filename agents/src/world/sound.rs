//! Contact-microphone signals from the food's contact physics.
//!
//! Three sources, all computed from an [`ActionPlan`]'s cues and the food's
//! physical values:
//!
//! - **squish** while the hand compresses the slice: low-passed noise, louder
//!   for juicier food and faster compression;
//! - **crunch** during the same compression: sparse clicks ringing at a pitch
//!   that rises with stiffness, denser for hard, dry food;
//! - **drop impact** when the released slice hits the board (and bounces):
//!   three damped modes whose pitch rises and whose decay lengthens with
//!   stiffness, and whose amplitude follows the impact energy.
//!
//! Every sample is a function of its absolute frame index (noise is
//! counter-addressed), so the signal does not depend on chunking or on how
//! fast the rig clock runs.

use std::f64::consts::TAU;

use super::catalog::Food;
use super::noise;
use super::plan::{ActionPlan, Cue};

/// Where a contact microphone is mounted; it sets what it hears loudest.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mount {
    /// Under the cutting board: drops are loud, the hand's work quieter.
    Board,
    /// On the gripper: pushes and grasps are loud, drops faint.
    Hand,
}

/// Background noise floor, RMS full scale.
const NOISE_FLOOR: f64 = 0.002;
/// How long a crunch click rings, s.
const CLICK_S: f64 = 0.004;
/// Crunch clicks are placed on a grid of this many seconds.
const CLICK_GRID_S: f64 = 0.001;

/// A cue placed on the rig clock, with the food it sounds like.
#[derive(Debug, Clone)]
pub struct PlacedCue {
    cue: Cue,
    /// When the plan started, s on the stream's own time axis.
    origin_s: f64,
    food: Food,
    mass_kg: f64,
}

impl PlacedCue {
    /// The cues of `plan`, whose skill started `origin_s` into the stream.
    pub fn from_plan(plan: &ActionPlan, origin_s: f64) -> Vec<PlacedCue> {
        plan.cues()
            .into_iter()
            .map(|cue| PlacedCue {
                cue,
                origin_s,
                food: plan.food().clone(),
                mass_kg: plan.slice_mass_kg(),
            })
            .collect()
    }

    /// The span of stream time this cue can be heard in, s.
    pub fn span_s(&self) -> (f64, f64) {
        match self.cue {
            Cue::Deform { start_s, end_s, .. } => {
                (self.origin_s + start_s, self.origin_s + end_s + CLICK_S)
            }
            Cue::Impact { t_s, .. } => {
                let (_, decay) = modes(&self.food);
                (self.origin_s + t_s, self.origin_s + t_s + decay * 8.0)
            }
        }
    }
}

/// Normalised stiffness: 1 for raw carrot, ~0 for bread.
fn stiffness(food: &Food) -> f64 {
    (food.youngs_modulus_kpa / 8000.0).sqrt().clamp(0.0, 1.2)
}

/// Fundamental frequency (Hz) and decay time (s) of a slice's ringing.
fn modes(food: &Food) -> (f64, f64) {
    let s = stiffness(food);
    let f0 = 250.0 + 1800.0 * s;
    let decay = 0.004 + 0.05 * s * (1.0 - 0.5 * food.water_pct / 100.0);
    (f0, decay)
}

/// Renders `out.len()` mono frames starting at `first_frame` of a stream at
/// `rate_hz`, summing the noise floor and every cue in `cues`.
pub fn render(
    out: &mut [f32],
    first_frame: u64,
    rate_hz: u32,
    seed: u64,
    mount: Mount,
    cues: &[PlacedCue],
) {
    let mic_stream = match mount {
        Mount::Board => 0xb0a2d,
        Mount::Hand => 0x4a2d,
    };
    let dt = 1.0 / f64::from(rate_hz);
    let start_s = first_frame as f64 * dt;
    let end_s = start_s + out.len() as f64 * dt;
    let audible: Vec<&PlacedCue> = cues
        .iter()
        .filter(|c| {
            let (a, b) = c.span_s();
            a < end_s && b > start_s
        })
        .collect();
    for (i, sample) in out.iter_mut().enumerate() {
        let n = first_frame + i as u64;
        let t = n as f64 * dt;
        let mut value = NOISE_FLOOR * noise::gaussian(seed, mic_stream, n);
        for cue in &audible {
            value += cue_sample(cue, t, n, seed, mount);
        }
        *sample = value.clamp(-1.0, 1.0) as f32;
    }
}

fn cue_sample(placed: &PlacedCue, t: f64, n: u64, seed: u64, mount: Mount) -> f64 {
    let food = &placed.food;
    let local = t - placed.origin_s;
    match placed.cue {
        Cue::Deform {
            start_s,
            end_s,
            strain_rate,
            grasp,
        } => {
            if local < start_s || local > end_s + CLICK_S {
                return 0.0;
            }
            let gain = match (mount, grasp) {
                (Mount::Hand, _) => 1.0,
                (Mount::Board, false) => 0.5,
                (Mount::Board, true) => 0.25,
            };
            let loudness = gain * (strain_rate / 0.5).sqrt().min(2.0);
            let wet = food.water_pct / 100.0;
            let mut value = 0.0;
            if local <= end_s {
                // Squish: an 8-tap moving average of white noise (low-pass).
                let squish: f64 = (0..8)
                    .map(|k| noise::gaussian(seed, 0x5e15, n.wrapping_sub(k)))
                    .sum::<f64>()
                    / 8.0;
                value += 0.03 * loudness * wet * wet * squish;
            }
            value + loudness * crunch(food, seed, start_s, end_s, local)
        }
        Cue::Impact { t_s, speed_m_s } => {
            let since = local - t_s;
            if since < 0.0 {
                return 0.0;
            }
            let gain = match mount {
                Mount::Board => 1.0,
                Mount::Hand => 0.12,
            };
            let (f0, decay) = modes(food);
            let energy = (placed.mass_kg / 0.03).sqrt() * speed_m_s / 1.7;
            let ring: f64 = [(1.0, 1.0), (2.76, 0.5), (5.40, 0.25)]
                .iter()
                .map(|&(ratio, weight)| {
                    weight * (-since * ratio / decay).exp() * (TAU * f0 * ratio * since).sin()
                })
                .sum();
            let thud = if since < 0.002 {
                noise::gaussian(seed, 0x7d0d, n) * (1.0 - since / 0.002)
            } else {
                0.0
            };
            gain * energy * (0.25 * ring + 0.05 * thud)
        }
    }
}

/// Sum of the crunch clicks of a compression audible at `local` seconds.
fn crunch(food: &Food, seed: u64, start_s: f64, end_s: f64, local: f64) -> f64 {
    let s = stiffness(food);
    let dryness = 1.0 - food.water_pct / 100.0;
    let probability = (0.05 + 0.5 * dryness) * s.min(1.0);
    let pitch = 1500.0 + 3500.0 * s;
    let now_bin = ((local - start_s) / CLICK_GRID_S).floor() as i64;
    let bins_ringing = (CLICK_S / CLICK_GRID_S).ceil() as i64;
    let last_bin = ((end_s - start_s) / CLICK_GRID_S).floor() as i64;
    let mut value = 0.0;
    for bin in (now_bin - bins_ringing).max(0)..=now_bin.min(last_bin) {
        let address = noise::hash_str(&food.name) ^ (bin as u64);
        if noise::uniform(seed, 0xc2c4, address) >= probability {
            continue;
        }
        let onset = start_s + (bin as f64 + noise::uniform(seed, 0xc2c5, address)) * CLICK_GRID_S;
        let since = local - onset;
        if (0.0..CLICK_S).contains(&since) {
            let amp = 0.04 * (0.5 + noise::uniform(seed, 0xc2c6, address));
            value += amp * (-since / (CLICK_S / 4.0)).exp() * (TAU * pitch * since).sin();
        }
    }
    value
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::catalog::{food, trial};
    use pwf_protocol::messages::Action;

    fn drop_rms(name: &str, mount: Mount) -> f64 {
        let plan = ActionPlan::new(
            3,
            &trial(&food(name, false).unwrap(), 3, 0),
            Action::Release,
        );
        let cues = PlacedCue::from_plan(&plan, 0.0);
        let mut out = vec![0.0f32; (plan.duration_s() * 48_000.0) as usize];
        render(&mut out, 0, 48_000, 3, mount, &cues);
        (out.iter().map(|x| f64::from(*x).powi(2)).sum::<f64>() / out.len() as f64).sqrt()
    }

    #[test]
    fn a_drop_is_heard_loudest_on_the_board() {
        assert!(drop_rms("apple", Mount::Board) > 3.0 * drop_rms("apple", Mount::Hand));
        assert!(drop_rms("apple", Mount::Board) > 5.0 * NOISE_FLOOR);
    }

    #[test]
    fn chunking_does_not_change_the_signal() {
        let plan = ActionPlan::new(
            3,
            &trial(&food("carrot", false).unwrap(), 2, 0),
            Action::Push,
        );
        let cues = PlacedCue::from_plan(&plan, 0.0);
        let frames = (plan.duration_s() * 48_000.0) as usize;
        let mut whole = vec![0.0f32; frames];
        render(&mut whole, 0, 48_000, 9, Mount::Hand, &cues);
        let mut chunked = vec![0.0f32; frames];
        for (k, chunk) in chunked.chunks_mut(480).enumerate() {
            render(chunk, (k * 480) as u64, 48_000, 9, Mount::Hand, &cues);
        }
        assert_eq!(whole, chunked);
    }
}
