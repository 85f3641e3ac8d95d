//! Camera images of the simulated scene.
//!
//! The overhead RGB-D camera looks straight down at the board from
//! [`OVERHEAD_HEIGHT_MM`]: colour shows the slice's cut face (colour, rim,
//! outline, size, angle) on a wooden board; depth (mm, 16-bit) shows its
//! thickness. The side camera looks along the board at the arm and slice,
//! drawing the gripper at the plan's height and opening.

use image::{ImageBuffer, Luma, Rgb, RgbImage};
use pwf_protocol::messages::Trial;

use super::catalog::{food_of, Food, Shape};
use super::noise;
use super::plan::{slice_position_m, Kinematics, OPEN_WIDTH_M};

/// Height of the overhead camera above the board, mm.
pub const OVERHEAD_HEIGHT_MM: f64 = 600.0;
/// Ground resolution of the overhead camera at board level, mm per pixel.
const OVERHEAD_MM_PER_PX: f64 = 0.5;
const BOARD_RGB: [f64; 3] = [168.0, 124.0, 82.0];

/// Where the slice lies in one overhead capture: centre (m) and yaw (rad).
#[derive(Debug, Clone, Copy)]
pub struct SlicePose {
    /// Centre on the board, m.
    pub xy_m: [f64; 2],
    /// Rotation about z, rad.
    pub yaw_rad: f64,
}

impl SlicePose {
    /// Before the trial: where the slice was placed. After: where the drop
    /// left it, a few centimetres away and turned.
    pub fn of(seed: u64, trial: &Trial, after: bool) -> Self {
        let xy = slice_position_m(seed, trial);
        let stream = noise::hash_str(&trial.id) ^ 0xd209;
        if !after {
            return Self {
                xy_m: xy,
                yaw_rad: 0.3 * noise::gaussian(seed, stream, 0),
            };
        }
        Self {
            xy_m: [
                xy[0] + 0.015 * noise::gaussian(seed, stream, 1),
                xy[1] + 0.015 * noise::gaussian(seed, stream, 2),
            ],
            yaw_rad: 0.3 * noise::gaussian(seed, stream, 0)
                + 0.6 * noise::gaussian(seed, stream, 3),
        }
    }
}

/// Half-extents of the cut face, mm: along and across the slice.
fn face_half_extents_mm(food: &Food, trial: &Trial) -> (f64, f64) {
    let stretch = 1.0 / trial.angle_deg.to_radians().cos();
    let r = food.size_mm * 0.5;
    match food.shape {
        Shape::Strip => (r * 3.0 * stretch, r),
        _ => (r * stretch, r),
    }
}

/// Signed "inside" measure of the face outline at local point (u, v) mm:
/// < 1 inside, with the rim where it approaches 1.
fn outline(food: &Food, seed: u64, trial: &Trial, u: f64, v: f64) -> f64 {
    let (a, b) = face_half_extents_mm(food, trial);
    match food.shape {
        Shape::Round => ((u / a).powi(2) + (v / b).powi(2)).sqrt(),
        Shape::Strip | Shape::Rectangle => (u / a).abs().max((v / b).abs()),
        Shape::Irregular => {
            let phi = v.atan2(u);
            let stream = noise::hash_str(&trial.food);
            let p1 = TAU_F * noise::uniform(seed, stream, 1);
            let p2 = TAU_F * noise::uniform(seed, stream, 2);
            let wobble = 1.0 + 0.12 * (3.0 * phi + p1).sin() + 0.07 * (5.0 * phi + p2).sin();
            ((u / a).powi(2) + (v / b).powi(2)).sqrt() / wobble
        }
    }
}

const TAU_F: f64 = std::f64::consts::TAU;

/// Renders the overhead colour image and depth map (mm) of a trial's slice.
pub fn overhead(
    seed: u64,
    trial: &Trial,
    after: bool,
    width: u32,
    height: u32,
) -> (RgbImage, ImageBuffer<Luma<u16>, Vec<u16>>) {
    let food = food_of(trial);
    let pose = SlicePose::of(seed, trial, after);
    let capture_stream = noise::hash_str(&trial.id) ^ if after { 0xaf7e } else { 0xbef0 };
    let (sin, cos) = pose.yaw_rad.sin_cos();
    let mut color = RgbImage::new(width, height);
    let mut depth = ImageBuffer::new(width, height);
    let thickness_mm = trial.thickness_mm;
    for py in 0..height {
        for px in 0..width {
            // Pixel → board mm, relative to the slice centre, then into the slice frame.
            let x = (f64::from(px) - f64::from(width) / 2.0) * OVERHEAD_MM_PER_PX + 500.0
                - pose.xy_m[0] * 1e3;
            let y =
                (f64::from(py) - f64::from(height) / 2.0) * OVERHEAD_MM_PER_PX - pose.xy_m[1] * 1e3;
            let (u, v) = (cos * x + sin * y, -sin * x + cos * y);
            let r = outline(&food, seed, trial, u, v);
            let pixel_id = u64::from(py) * u64::from(width) + u64::from(px);
            let grain = noise::dither(seed, capture_stream, pixel_id);
            let (rgb, surface_mm) = if r < 1.0 {
                let base = if r > 0.93 {
                    food.rim_rgb
                } else {
                    food.face_rgb
                };
                let texture =
                    1.0 + 0.05 * noise::dither(seed, noise::hash_str(&food.name), pixel_id % 4099);
                (base.map(|c| f64::from(c) * texture), thickness_mm)
            } else {
                let wood = 1.0
                    + 0.06 * ((f64::from(py) * 0.21 + 3.0 * (f64::from(px) * 0.013).sin()).sin());
                (BOARD_RGB.map(|c| c * wood), 0.0)
            };
            let [r8, g8, b8] = rgb.map(|c| (c + 3.0 * grain).clamp(0.0, 255.0) as u8);
            color.put_pixel(px, py, Rgb([r8, g8, b8]));
            let d = OVERHEAD_HEIGHT_MM - surface_mm + 0.8 * grain;
            depth.put_pixel(px, py, Luma([d.round() as u16]));
        }
    }
    (color, depth)
}

/// Renders the side camera's view of the arm and slice at one instant.
pub fn side(
    seed: u64,
    frame: u64,
    trial: Option<&Trial>,
    arm: &Kinematics,
    width: u32,
    height: u32,
) -> RgbImage {
    // Scale so the view spans 320 mm of board whatever the resolution.
    let mm_per_px = 320.0 / f64::from(width);
    let board_top = f64::from(height) * 0.85;
    let to_px_x = |x_m: f64| f64::from(width) / 2.0 + (x_m - 0.5) * 1e3 / mm_per_px;
    let to_px_z = |z_m: f64| board_top - z_m * 1e3 / mm_per_px;
    let slice = trial.map(|t| {
        let food = food_of(t);
        let (half_len, _) = face_half_extents_mm(&food, t);
        let centre = slice_position_m(seed, t)[0];
        (food, half_len, t.thickness_mm, centre)
    });
    let finger_half_gap = arm.gripper_width_m * 0.5;
    let finger_w = 0.008;
    let finger_h = 0.045;
    let mut img = RgbImage::new(width, height);
    for py in 0..height {
        let fy = f64::from(py);
        for px in 0..width {
            let fx = f64::from(px);
            let n = noise::dither(
                seed,
                0x51de ^ frame,
                u64::from(py) * u64::from(width) + u64::from(px),
            );
            let mut rgb = if fy > board_top {
                BOARD_RGB
            } else {
                let shade = 205.0 - 30.0 * fy / f64::from(height);
                [shade, shade + 3.0, shade + 8.0]
            };
            if let Some((food, half_len, thickness_mm, centre_x)) = &slice {
                let left = to_px_x(centre_x - half_len * 1e-3);
                let right = to_px_x(centre_x + half_len * 1e-3);
                let bottom = to_px_z(arm.slice_bottom_m);
                let top = to_px_z(arm.slice_bottom_m + thickness_mm * 1e-3);
                if fx >= left && fx <= right && fy >= top && fy <= bottom {
                    rgb = food.rim_rgb.map(f64::from);
                }
            }
            let ee_x = to_px_x(arm.ee_m[0]);
            let finger_bottom = to_px_z(arm.ee_m[2]);
            let finger_top = to_px_z(arm.ee_m[2] + finger_h);
            let gap_px = finger_half_gap * 1e3 / mm_per_px;
            let fw = finger_w * 1e3 / mm_per_px;
            let in_finger = fy >= finger_top
                && fy <= finger_bottom
                && ((fx - ee_x).abs() >= gap_px && (fx - ee_x).abs() <= gap_px + fw);
            let hand_half = (OPEN_WIDTH_M * 0.5 + finger_w) * 1e3 / mm_per_px;
            let in_hand = fy < finger_top
                && fy >= finger_top - 30.0 / mm_per_px
                && (fx - ee_x).abs() <= hand_half;
            let in_link =
                fy < finger_top - 30.0 / mm_per_px && (fx - ee_x).abs() <= 25.0 / mm_per_px;
            if in_finger {
                rgb = [60.0, 60.0, 65.0];
            } else if in_hand || in_link {
                rgb = [232.0, 232.0, 228.0];
            }
            let [r8, g8, b8] = rgb.map(|c| (c + 2.0 * n).clamp(0.0, 255.0) as u8);
            img.put_pixel(px, py, Rgb([r8, g8, b8]));
        }
    }
    img
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::catalog::{food, trial};

    #[test]
    fn depth_shows_the_slice_thickness_and_colour_its_face() {
        let t = trial(&food("carrot", false).unwrap(), 8, 0);
        let (color, depth) = overhead(1, &t, false, 320, 240);
        // The carrot sits near the image centre (the board's centre).
        let centre_depth = depth.get_pixel(160, 120).0[0];
        let corner_depth = depth.get_pixel(2, 2).0[0];
        assert!((f64::from(corner_depth) - OVERHEAD_HEIGHT_MM).abs() <= 3.0);
        assert!((f64::from(corner_depth - centre_depth) - t.thickness_mm).abs() <= 3.0);
        let [r, g, b] = color.get_pixel(160, 120).0;
        assert!(r > g && g > b, "carrot orange, got {r},{g},{b}");
    }

    #[test]
    fn the_drop_moves_the_slice() {
        let t = trial(&food("apple", false).unwrap(), 1, 2);
        assert_ne!(
            overhead(1, &t, false, 64, 48).0,
            overhead(1, &t, true, 64, 48).0
        );
    }
}
