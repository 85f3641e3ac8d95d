//! Contact-microphone signals from the food's contact physics.
//!
//! Three sources, all computed from an [`ActionPlan`]'s cues and the food's
//! physical values:
//!
//! - **squish** while the hand compresses the slice: low-passed noise, louder
//!   the more juice the squeeze expresses and the faster it compresses;
//! - **crunch** during the same compression: sparse clicks ringing at a pitch
//!   that rises with stiffness, denser for stiff, turgid flesh (the cut's
//!   [`crunch`](super::cut::CutProperties::crunch)) and for a brittle
//!   tissue ([`Tissue::brittleness`]);
//! - **drop impact** when the released slice hits the board (and bounces):
//!   three damped modes whose pitch rises and whose decay lengthens with
//!   stiffness, shifted by the food's own tissue ([`Tissue`]) and damped by
//!   its juice, whose amplitude follows the impact energy and, on the
//!   board, falls with the landing's distance from the microphone, and
//!   whose mix changes with how the slice lands; a juicy slice lands with
//!   a longer wet slap;
//! - **motors** whining while the arm makes a fast move, loudest on the
//!   hand;
//! - **cutting**, from a [`CutPlan`]: the blade's sawing hiss while it draws
//!   through the food (louder for a faster draw, a longer chord and a
//!   stickier or wetter flesh, brighter for crunchy food), a click at each
//!   crack of crunchy food, and the board's knock at cut-through.
//!
//! Each trial couples to each microphone a little differently (within
//! ±6 dB, see [`Handling::coupling_gain`]), and a slice cracks its own way
//! (how often, how high; [`Crackle`]) while its clicks fall anew each trial. Every sample is a function of
//! its absolute frame index (noise is counter-addressed), so the signal
//! does not depend on chunking or on how fast the rig clock runs.

use std::f64::consts::TAU;
use std::sync::Arc;

use super::catalog::Food;
use super::cut::{cut_properties, CutPlan};
use super::item::{Crackle, Handling, Keys, Tissue};
use super::noise;
use super::plan::{min_jerk, ActionPlan, Cue, MIN_JERK_PEAK};

/// Where a contact microphone is mounted; it sets what it hears loudest.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mount {
    /// Under the cutting board: drops are loud, the hand's work quieter.
    Board,
    /// On the gripper: pushes and grasps are loud, drops faint.
    Hand,
    /// On the knife: the blade's hiss and the cracks are loudest.
    Knife,
    /// On the tongs holding the food: the food's cracks carry, the hiss less.
    Tongs,
}

impl Mount {
    /// How loud (hiss, cracks, knock) a cut is on this mount.
    fn cut_gains(self) -> (f64, f64, f64) {
        match self {
            Mount::Knife => (1.0, 1.0, 0.8),
            Mount::Tongs => (0.35, 0.7, 0.3),
            Mount::Board => (0.25, 0.5, 1.0),
            Mount::Hand => (0.05, 0.1, 0.2),
        }
    }
}

/// Background noise floor, RMS full scale.
const NOISE_FLOOR: f64 = 0.002;
/// How long a crunch click rings, s.
const CLICK_S: f64 = 0.004;
/// Crunch clicks are placed on a grid of this many seconds.
const CLICK_GRID_S: f64 = 0.001;
/// Chance of a click in a grid bin for the crunchiest flesh of typical
/// brittleness (raw carrot's, about one click in 9 ms).
const CLICKS_PER_BIN: f64 = 0.12;

/// What makes a sound.
#[derive(Debug, Clone)]
enum Heard {
    /// A moment of a playing skill.
    Contact(ContactSound),
    /// A whole cut.
    Cut(CutSound),
}

/// What a cut's sound needs beyond its plan, worked out once per cut rather
/// than per frame.
#[derive(Debug, Clone)]
struct CutSound {
    plan: Arc<CutPlan>,
    /// The cracks' times, s since the cut began.
    cracks: Vec<f64>,
    /// The knock's loudness: the arm presses the blade onto the board, so
    /// it knocks even when the stroke was slowing, louder when it came down
    /// fast.
    knock_energy: f64,
}

/// What a playing skill's cue needs beyond the cue, worked out once per
/// cue rather than per frame.
#[derive(Debug, Clone)]
struct ContactSound {
    cue: Cue,
    mass_kg: f64,
    /// How the slice cracks under the hand, worked out once per cue.
    clicks: Clicks,
    /// How the slice rings when it lands, worked out once per cue.
    modes: Modes,
    /// Each ringing mode's weight for how this drop lands.
    mode_weights: [f64; 3],
    /// The board microphone's gain for where the slice lands: 1 at the
    /// board's centre, less the farther away.
    board_gain: f64,
}

/// A cue placed on the rig clock, with the slice it sounds like.
#[derive(Debug, Clone)]
pub struct PlacedCue {
    heard: Heard,
    /// When the plan started, s on the stream's own time axis.
    origin_s: f64,
    food: Food,
    keys: Keys,
}

impl PlacedCue {
    /// The cues of `plan`, whose skill started `origin_s` into the stream.
    pub fn from_plan(plan: &ActionPlan, origin_s: f64) -> Vec<PlacedCue> {
        let to_mic = |xy: [f64; 2]| (xy[0] - BOARD_MIC_M[0]).hypot(xy[1] - BOARD_MIC_M[1]);
        let board_gain =
            (ATTENUATION_M + to_mic([0.5, 0.0])) / (ATTENUATION_M + to_mic(plan.landing_m()));
        let mix = plan.mode_mix();
        let mode_weights = [0, 1, 2].map(|k| MODE_WEIGHTS[k] * mix[k]);
        plan.cues()
            .into_iter()
            .map(|cue| PlacedCue {
                heard: Heard::Contact(ContactSound {
                    cue,
                    mass_kg: plan.slice_mass_kg(),
                    clicks: Clicks::of(plan.food(), &plan.tissue(), &plan.crackle()),
                    modes: Modes::of(plan.food(), &plan.tissue()),
                    mode_weights,
                    board_gain,
                }),
                origin_s,
                food: plan.food().clone(),
                keys: plan.keys(),
            })
            .collect()
    }

    /// The sound of the cut `plan`, which began `origin_s` into the stream.
    pub fn from_cut(plan: Arc<CutPlan>, origin_s: f64) -> PlacedCue {
        let cracks = plan.cracks_s();
        let speed = plan.at(plan.through_s()).velocity_m_s[2].abs();
        let knock_energy = 0.6 + (speed / 0.02).min(1.4);
        PlacedCue {
            food: plan.food().clone(),
            keys: plan.keys(),
            heard: Heard::Cut(CutSound {
                plan,
                cracks,
                knock_energy,
            }),
            origin_s,
        }
    }

    /// The span of stream time this cue can be heard in, s.
    pub fn span_s(&self) -> (f64, f64) {
        match &self.heard {
            Heard::Contact(contact) => match contact.cue {
                Cue::Deform { start_s, end_s, .. } => {
                    (self.origin_s + start_s, self.origin_s + end_s + CLICK_S)
                }
                Cue::Motion { start_s, end_s } => (self.origin_s + start_s, self.origin_s + end_s),
                Cue::Impact { t_s, .. } => {
                    let heard_s = (contact.modes.decay_s * 8.0).max(slap_s(&self.food));
                    (self.origin_s + t_s, self.origin_s + t_s + heard_s)
                }
            },
            Heard::Cut(CutSound { plan, .. }) => (
                self.origin_s,
                self.origin_s + plan.through_s() + KNOCK_DECAY_S * 8.0,
            ),
        }
    }
}

/// Normalised stiffness: 1 for raw carrot, ~0 for bread.
fn stiffness(food: &Food) -> f64 {
    (food.youngs_modulus_kpa / 8000.0).sqrt().clamp(0.0, 1.2)
}

/// How long the slap of a slice's face meeting the board lasts, s: the
/// more juice wets it, the longer the film takes to squeeze out.
fn slap_s(food: &Food) -> f64 {
    0.002 * (1.0 + food.juice_pct / 8.0)
}

/// How a dropped slice rings.
#[derive(Debug, Clone)]
struct Modes {
    /// Fundamental, Hz.
    f0_hz: f64,
    /// Decay time of the fundamental, s.
    decay_s: f64,
    /// Each mode's frequency over the fundamental.
    ratios: [f64; 3],
}

impl Modes {
    /// The ringing of `food`'s slice: pitch and decay rise with stiffness
    /// as the food's tissue shifts them; expressed juice damps it (a wet
    /// face sticks to the board and loses the energy in the film).
    fn of(food: &Food, tissue: &Tissue) -> Self {
        let s = stiffness(food);
        let wet_damping = 1.0 + food.juice_pct / 10.0;
        Self {
            f0_hz: (250.0 + 1800.0 * s) * tissue.ring_pitch,
            decay_s: (0.004 + 0.05 * s * (1.0 - 0.5 * food.water_pct / 100.0)) * tissue.ring_decay
                / wet_damping,
            ratios: [1.0, tissue.overtones[0], tissue.overtones[1]],
        }
    }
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
        Mount::Knife => 0x4a1fe,
        Mount::Tongs => 0x7095,
    };
    let dt = 1.0 / f64::from(rate_hz);
    let start_s = first_frame as f64 * dt;
    let end_s = start_s + out.len() as f64 * dt;
    let audible: Vec<(&PlacedCue, f64)> = cues
        .iter()
        .filter(|c| {
            let (a, b) = c.span_s();
            a < end_s && b > start_s
        })
        .map(|c| (c, Handling::coupling_gain(seed, c.keys.trial, mic_stream)))
        .collect();
    for (i, sample) in out.iter_mut().enumerate() {
        let n = first_frame + i as u64;
        let t = n as f64 * dt;
        let mut value = NOISE_FLOOR * noise::gaussian(seed, mic_stream, n);
        for (cue, coupling) in &audible {
            value += coupling * cue_sample(cue, t, n, seed, mount);
        }
        *sample = value.clamp(-1.0, 1.0) as f32;
    }
}

fn cue_sample(placed: &PlacedCue, t: f64, n: u64, seed: u64, mount: Mount) -> f64 {
    let food = &placed.food;
    let local = t - placed.origin_s;
    let contact = match &placed.heard {
        Heard::Contact(contact) => contact,
        Heard::Cut(cut) => return cut_sample(cut, placed.keys, local, n, seed, mount),
    };
    match contact.cue {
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
                // The cutting arms' microphones, on arms away from the play.
                (Mount::Knife | Mount::Tongs, _) => 0.05,
            };
            let loudness = gain * (strain_rate / 0.5).sqrt().min(2.0);
            let juice = food.juice_pct / JUICE_LOUD_PCT;
            let mut value = 0.0;
            if local <= end_s {
                // Squish: an 8-tap moving average of white noise (low-pass).
                let squish: f64 = (0..8)
                    .map(|k| noise::gaussian(seed, 0x5e15, n.wrapping_sub(k)))
                    .sum::<f64>()
                    / 8.0;
                value += 0.03 * loudness * juice * squish;
            }
            value + loudness * crunch(placed, contact, seed, start_s, end_s, local)
        }
        Cue::Motion { start_s, end_s } => {
            if local < start_s || local > end_s {
                return 0.0;
            }
            let gain = match mount {
                Mount::Hand => 1.0,
                Mount::Board => 0.15,
                Mount::Knife | Mount::Tongs => 0.03,
            };
            // Relative speed of the minimum-jerk move, 1 at its peak.
            let speed = min_jerk((local - start_s) / (end_s - start_s)).1 / MIN_JERK_PEAK;
            let whine = (TAU * MOTOR_HZ * local).sin() + 0.5 * (TAU * 2.0 * MOTOR_HZ * local).sin();
            gain * speed * (0.004 * whine + 0.002 * noise::gaussian(seed, 0x30f0, n))
        }
        Cue::Impact { t_s, speed_m_s } => {
            let since = local - t_s;
            if since < 0.0 {
                return 0.0;
            }
            let gain = match mount {
                Mount::Board => 1.0,
                Mount::Hand => 0.12,
                Mount::Knife | Mount::Tongs => 0.05,
            };
            let modes = &contact.modes;
            let energy = (contact.mass_kg / 0.03).sqrt() * speed_m_s / 1.7;
            let distance = if mount == Mount::Board {
                contact.board_gain
            } else {
                1.0
            };
            let ring: f64 = modes
                .ratios
                .iter()
                .zip(contact.mode_weights)
                .map(|(&ratio, weight)| {
                    weight
                        * (-since * ratio / modes.decay_s).exp()
                        * (TAU * modes.f0_hz * ratio * since).sin()
                })
                .sum();
            let slap_s = slap_s(food);
            let thud = if since < slap_s {
                noise::gaussian(seed, 0x7d0d, n) * (1.0 - since / slap_s)
            } else {
                0.0
            };
            let slap_gain = 0.05 * (1.0 + food.juice_pct / 20.0);
            gain * distance * energy * (0.25 * ring + slap_gain * thud)
        }
    }
}

/// A slice's three ringing modes' weights in a flat landing.
const MODE_WEIGHTS: [f64; 3] = [1.0, 0.5, 0.25];
/// Expressed juice (% of mass) whose squish is as loud as the
/// compression's own scale: a juicy fruit's.
const JUICE_LOUD_PCT: f64 = 12.0;
/// Where the board's microphone is taped, m, base frame.
const BOARD_MIC_M: [f64; 2] = [0.35, 0.12];
/// Distance over which a knock through the board halves, m.
const ATTENUATION_M: f64 = 0.1;
/// The arm's motor whine, Hz.
const MOTOR_HZ: f64 = 157.0;

/// How long the board's knock at cut-through rings, s.
const KNOCK_DECAY_S: f64 = 0.02;
/// The cutting board's ringing pitch, Hz.
const BOARD_HZ: f64 = 820.0;

/// One frame of a cut `local` seconds after it began.
fn cut_sample(cut: &CutSound, keys: Keys, local: f64, n: u64, seed: u64, mount: Mount) -> f64 {
    let (plan, cracks) = (&cut.plan, &cut.cracks);
    let (hiss_gain, crack_gain, knock_gain) = mount.cut_gains();
    let food = plan.food();
    let properties = plan.properties();
    let mut value = 0.0;
    if local < plan.through_s() {
        let knife = plan.at(local);
        if knife.depth_in_food_m > 0.0 {
            // The hiss: white noise, its high band (first difference) mixed
            // in by crunch, scaled by the draw's speed and the blade's
            // length in the food.
            let white = noise::gaussian(seed, 0x5a3, n);
            let high = white - noise::gaussian(seed, 0x5a3, n.wrapping_sub(1));
            let low: f64 = (0..6)
                .map(|k| noise::gaussian(seed, 0x5a3, n.wrapping_sub(k)))
                .sum::<f64>()
                / 6.0;
            let timbre = properties.crunch * 0.5 * high + (1.0 - properties.crunch) * low;
            let wet = food.water_pct / 100.0;
            let draw = (knife.velocity_m_s[0].abs() / 0.1).min(2.0);
            let contact = (knife.depth_in_food_m / 0.01).min(1.0);
            let loudness = 0.03 * draw * contact * (0.3 + properties.stickiness + 0.5 * wet * wet);
            value += hiss_gain * loudness * timbre;
        }
    }
    let pitch = 1500.0 + 3500.0 * stiffness(food);
    let first = cracks.partition_point(|&c| c < local - CLICK_S);
    for (i, &crack) in cracks[first..].iter().enumerate() {
        let since = local - crack;
        if since < 0.0 {
            break;
        }
        let amp = 0.15
            * properties.crunch
            * (0.6 + 0.8 * noise::uniform(seed, keys.item ^ 0xc2c7, (first + i) as u64));
        value += crack_gain * amp * (-since / (CLICK_S / 4.0)).exp() * (TAU * pitch * since).sin();
    }
    let since_knock = local - plan.through_s();
    if since_knock >= 0.0 {
        value += knock_gain
            * 0.25
            * cut.knock_energy
            * (-since_knock / KNOCK_DECAY_S).exp()
            * (TAU * BOARD_HZ * since_knock).sin();
    }
    value
}

/// How a slice's crunch clicks under the hand.
#[derive(Debug, Clone, Copy)]
struct Clicks {
    /// The chance of a click in each grid bin of a compression.
    chance: f64,
    /// Their ringing pitch, Hz.
    pitch_hz: f64,
}

impl Clicks {
    /// The clicks of `food`'s slice: the crunch of stiff, turgid flesh
    /// that a knife feels too, as brittle as the food's tissue and the
    /// slice's own cells make it, ringing higher the stiffer it is. A dry
    /// food cracks little however stiff (cheddar bends, bread crumbles
    /// quietly).
    fn of(food: &Food, tissue: &Tissue, crackle: &Crackle) -> Self {
        let crunch = cut_properties(food).crunch;
        Self {
            chance: (CLICKS_PER_BIN * crunch * tissue.brittleness * crackle.density).min(1.0),
            pitch_hz: (1500.0 + 3500.0 * stiffness(food)) * crackle.pitch * tissue.crack_pitch,
        }
    }
}

/// Sum of the crunch clicks of a compression audible at `local` seconds.
fn crunch(
    placed: &PlacedCue,
    contact: &ContactSound,
    seed: u64,
    start_s: f64,
    end_s: f64,
    local: f64,
) -> f64 {
    let Clicks { chance, pitch_hz } = contact.clicks;
    let now_bin = ((local - start_s) / CLICK_GRID_S).floor() as i64;
    let bins_ringing = (CLICK_S / CLICK_GRID_S).ceil() as i64;
    let last_bin = ((end_s - start_s) / CLICK_GRID_S).floor() as i64;
    let mut value = 0.0;
    for bin in (now_bin - bins_ringing).max(0)..=now_bin.min(last_bin) {
        let address = placed.keys.trial ^ (bin as u64);
        if noise::uniform(seed, 0xc2c4, address) >= chance {
            continue;
        }
        let onset = start_s + (bin as f64 + noise::uniform(seed, 0xc2c5, address)) * CLICK_GRID_S;
        let since = local - onset;
        if (0.0..CLICK_S).contains(&since) {
            let amp = 0.04 * (0.5 + noise::uniform(seed, 0xc2c6, address));
            value += amp * (-since / (CLICK_S / 4.0)).exp() * (TAU * pitch_hz * since).sin();
        }
    }
    value
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::catalog::{food, trial};
    use pwf_protocol::messages::Action;

    /// RMS of the 0.25 s from a drop's first impact (the lift's and the
    /// return's motor whine fall outside it), averaged over 10 trials so
    /// that each trial's coupling (±6 dB per microphone) averages out.
    fn drop_rms(name: &str, mount: Mount) -> f64 {
        let rms: f64 = (0..10)
            .map(|t| {
                let plan = ActionPlan::new(
                    3,
                    &trial(&food(name, false).unwrap(), 3, t),
                    Action::Release,
                );
                let first_impact_s = plan
                    .cues()
                    .iter()
                    .find_map(|c| match c {
                        Cue::Impact { t_s, .. } => Some(*t_s),
                        _ => None,
                    })
                    .expect("a release drops the slice");
                let cues = PlacedCue::from_plan(&plan, 0.0);
                let mut out = vec![0.0f32; 12_000];
                render(
                    &mut out,
                    (first_impact_s * 48_000.0) as u64,
                    48_000,
                    3,
                    mount,
                    &cues,
                );
                rms(&out)
            })
            .sum();
        rms / 10.0
    }

    #[test]
    fn stiff_turgid_brittle_flesh_clicks_most() {
        let typical = Tissue::of(0, &food("carrot", false).unwrap());
        let tissue = Tissue {
            brittleness: 1.0,
            ..typical
        };
        let crackle = Crackle {
            density: 1.0,
            pitch: 1.0,
        };
        let chance = |name: &str, cooked: bool, tissue: &Tissue| {
            Clicks::of(&food(name, cooked).unwrap(), tissue, &crackle).chance
        };
        let carrot = chance("carrot", false, &tissue);
        assert!((carrot - CLICKS_PER_BIN * 0.88).abs() < 1e-9, "{carrot}");
        assert!(chance("cheddar", false, &tissue) < carrot / 5.0);
        assert!(chance("carrot", true, &tissue) < carrot / 2.0);
        let brittle = Tissue {
            brittleness: 2.0,
            ..tissue
        };
        assert!((chance("carrot", false, &brittle) - 2.0 * carrot).abs() < 1e-9);
    }

    #[test]
    fn a_drop_is_heard_loudest_on_the_board() {
        assert!(drop_rms("apple", Mount::Board) > 3.0 * drop_rms("apple", Mount::Hand));
        assert!(drop_rms("apple", Mount::Board) > 5.0 * NOISE_FLOOR);
    }

    fn cut_audio(name: &str, mount: Mount) -> (Arc<CutPlan>, Vec<f32>) {
        let plan = Arc::new(CutPlan::new(2, &trial(&food(name, false).unwrap(), 1, 0)));
        let cues = [PlacedCue::from_cut(plan.clone(), 0.0)];
        let mut out = vec![0.0f32; (plan.duration_s() * 48_000.0) as usize];
        render(&mut out, 0, 48_000, 2, mount, &cues);
        (plan, out)
    }

    fn rms(samples: &[f32]) -> f64 {
        (samples.iter().map(|x| f64::from(*x).powi(2)).sum::<f64>() / samples.len() as f64).sqrt()
    }

    #[test]
    fn a_cut_hisses_while_the_blade_draws_and_knocks_on_the_board() {
        let (plan, knife) = cut_audio("tomato", Mount::Knife);
        let frame = |t_s: f64| (t_s * 48_000.0) as usize;
        // Before the blade touches the food there is only the noise floor.
        let approach = rms(&knife[..frame(0.7)]);
        assert!(
            (approach - NOISE_FLOOR).abs() < 0.2 * NOISE_FLOOR,
            "{approach}"
        );
        let cutting = rms(&knife[frame(1.0)..frame(plan.through_s())]);
        assert!(cutting > 3.0 * NOISE_FLOOR, "hiss {cutting}");
        let knock = |audio: &[f32]| {
            let at = frame(plan.through_s());
            rms(&audio[at..at + 2400])
        };
        let (_, board) = cut_audio("tomato", Mount::Board);
        println!(
            "hiss {cutting}, knock on the board {}, on the knife {}",
            knock(&board),
            knock(&knife)
        );
        assert!(knock(&board) > knock(&knife) && knock(&board) > 10.0 * NOISE_FLOOR);
    }

    #[test]
    fn a_crunchy_cut_clicks_and_a_soft_one_does_not() {
        // Clicks are short and sharp: frames that stand far out of the
        // hiss of the 20 ms around them (Gaussian hiss alone: 6e-7).
        let peaks = |name: &str| {
            let (plan, audio) = cut_audio(name, Mount::Knife);
            let cut = &audio[48_000..(plan.through_s() * 48_000.0) as usize];
            let standing_out: usize = cut
                .chunks(960)
                .map(|block| {
                    let level = rms(block);
                    block
                        .iter()
                        .filter(|x| f64::from(x.abs()) > 5.0 * level)
                        .count()
                })
                .sum();
            standing_out as f64 / cut.len() as f64
        };
        let (carrot, tomato) = (peaks("carrot"), peaks("tomato"));
        println!("frames far above the hiss: carrot {carrot}, tomato {tomato}");
        assert!(
            carrot > 1e-4 && tomato < 1e-5,
            "carrot {carrot}, tomato {tomato}"
        );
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
