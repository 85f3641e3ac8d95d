//! Proprioception `P = [z_f, Δz, w_g]` from the arm's state in the push and
//! grasp windows.
//!
//! - `z_f`: end-effector z at the first sample where the push force
//!   (`wrench[2]`) reaches [`PUSH_TARGET_N`];
//! - `Δz`: z at first contact minus `z_f`, where first contact is the first
//!   sample of the push window whose force is at least [`CONTACT_FORCE_N`]
//!   above the window's first readings (the sensor's reading with nothing
//!   touched: a wrist sensor carries a bias that nobody re-zeroes);
//! - `w_g`: gripper width at the first sample where the grasp force reaches
//!   [`GRASP_TARGET_N`].
//!
//! "Reaches" allows [`TARGET_TOLERANCE`] below the target: the skills stop
//! *at* their target, so a noisy reading can sit just under it for the whole
//! hold. The deeper a food gives under the same force, the larger `Δz`; the
//! softer it is, the narrower `w_g`.

use pwf_protocol::messages::ArmState;
use pwf_protocol::Sample;

/// The push skill's target force, N.
pub const PUSH_TARGET_N: f64 = 10.0;
/// The grasp skill's target force, N.
pub const GRASP_TARGET_N: f64 = 60.0;
/// Readings at the start of the push window, taken before the arm reaches
/// the slice, whose median is the sensor's reading with nothing touched.
pub const TARE_SAMPLES: usize = 20;
/// Fraction below a target that still counts as reaching it.
pub const TARGET_TOLERANCE: f64 = 0.01;
/// Force that marks first contact, N: well above the force sensor's noise
/// (0.03 N standard deviation on the simulated arm, 0.05–0.2 N on real
/// wrist sensors) and far below anything a slice resists with.
pub const CONTACT_FORCE_N: f64 = 0.5;

/// `z_f` and `Δz` of a push, m, or why they cannot be had.
pub fn push_depth(states: &[Sample<ArmState>]) -> Result<(f64, f64), String> {
    check_contiguous(states, "push")?;
    let force = |s: &Sample<ArmState>| s.body.wrench[2];
    let target = PUSH_TARGET_N * (1.0 - TARGET_TOLERANCE);
    let reached = states.iter().find(|s| force(s) >= target).ok_or_else(|| {
        format!(
            "the push never reached {PUSH_TARGET_N} N (peak {:.2} N)",
            peak(states, force)
        )
    })?;
    let mut untouched: Vec<f64> = states.iter().take(TARE_SAMPLES).map(force).collect();
    untouched.sort_by(f64::total_cmp);
    let tare = untouched[untouched.len() / 2];
    let contact = states
        .iter()
        .take_while(|s| s.seq <= reached.seq)
        .find(|s| force(s) - tare >= CONTACT_FORCE_N)
        .unwrap_or(reached);
    let z_f = reached.body.ee_position_m[2];
    Ok((z_f, contact.body.ee_position_m[2] - z_f))
}

/// `w_g` of a grasp, m, or why it cannot be had.
pub fn grasp_width(states: &[Sample<ArmState>]) -> Result<f64, String> {
    check_contiguous(states, "grasp")?;
    let force = |s: &Sample<ArmState>| s.body.gripper_force_n;
    let target = GRASP_TARGET_N * (1.0 - TARGET_TOLERANCE);
    states
        .iter()
        .find(|s| force(s) >= target)
        .map(|s| s.body.gripper_width_m)
        .ok_or_else(|| {
            format!(
                "the grasp never reached {GRASP_TARGET_N} N (peak {:.2} N)",
                peak(states, force)
            )
        })
}

fn peak(states: &[Sample<ArmState>], force: impl Fn(&Sample<ArmState>) -> f64) -> f64 {
    states.iter().map(force).fold(f64::NEG_INFINITY, f64::max)
}

/// A window with lost arm samples would place contact at the wrong sample.
fn check_contiguous(states: &[Sample<ArmState>], window: &str) -> Result<(), String> {
    if states.is_empty() {
        return Err(format!("no arm state in the {window} window"));
    }
    let lost: u64 = states
        .windows(2)
        .map(|w| w[1].seq.saturating_sub(w[0].seq + 1))
        .sum();
    if lost > 0 {
        return Err(format!(
            "{lost} arm state samples are missing from the {window} window"
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(seq: u64, z: f64, fz: f64, width: f64, grip: f64) -> Sample<ArmState> {
        Sample {
            seq,
            t_ns: seq as i64 * 1_000_000,
            body: ArmState {
                joint_position_rad: [0.0; 7],
                joint_velocity_rad_s: [0.0; 7],
                joint_torque_nm: [0.0; 7],
                ee_position_m: [0.5, 0.0, z],
                ee_orientation_xyzw: [1.0, 0.0, 0.0, 0.0],
                wrench: [0.0, 0.0, fz, 0.0, 0.0, 0.0],
                gripper_width_m: width,
                gripper_force_n: grip,
            },
        }
    }

    /// A push from 45 mm down, 1 mm per sample; force rises 2 N per mm
    /// after contact at z = 0.0205, on a sensor reading `bias` untouched.
    fn push(bias: f64) -> Vec<Sample<ArmState>> {
        (0..40)
            .map(|i| {
                let z = 0.045 - 0.001 * i as f64;
                let fz = ((0.0205 - z) * 2000.0).max(0.0) + bias;
                state(i, z, fz, 0.0, 0.0)
            })
            .collect()
    }

    #[test]
    fn push_depth_is_from_first_contact_to_the_target_force() {
        let (z_f, dz) = push_depth(&push(0.0)).unwrap();
        // Contact (≥ 0.5 N) first at z = 0.020 (1 N); 9.9 N first at z = 0.015 (11 N).
        assert!((z_f - 0.015).abs() < 1e-12, "{z_f}");
        assert!((dz - 0.005).abs() < 1e-12, "{dz}");
    }

    #[test]
    fn a_biased_sensor_finds_contact_where_the_force_rises_from_its_reading() {
        // Read 0.6 N untouched: contact is 0.5 N above that, at z = 0.020
        // still, not at the first sample (which reads over 0.5 N).
        let (z_f, dz) = push_depth(&push(0.6)).unwrap();
        assert!((z_f - 0.015).abs() < 1e-12, "{z_f}");
        assert!((dz - 0.005).abs() < 1e-12, "{dz}");
    }

    #[test]
    fn a_push_short_of_its_target_or_with_lost_samples_says_why() {
        let weak: Vec<_> = (0..5).map(|i| state(i, 0.02, 4.0, 0.0, 0.0)).collect();
        assert_eq!(
            push_depth(&weak).unwrap_err(),
            "the push never reached 10 N (peak 4.00 N)"
        );
        let gappy = vec![
            state(0, 0.02, 10.0, 0.0, 0.0),
            state(3, 0.02, 10.0, 0.0, 0.0),
        ];
        assert!(push_depth(&gappy)
            .unwrap_err()
            .starts_with("2 arm state samples are missing"));
        assert_eq!(
            push_depth(&[]).unwrap_err(),
            "no arm state in the push window"
        );
    }

    #[test]
    fn grasp_width_is_read_when_the_grip_reaches_60_newtons() {
        let states: Vec<_> = (0..10)
            .map(|i| state(i, 0.01, 0.0, 0.05 - 0.002 * i as f64, 10.0 * i as f64))
            .collect();
        // 59.4 N is first reached at i = 6 (60 N).
        assert!((grasp_width(&states).unwrap() - 0.038).abs() < 1e-12);
    }
}
