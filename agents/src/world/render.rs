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

/// The side camera's renderer. The static scene (wall and board) is drawn
/// once; each frame copies it, draws the slice and gripper in their boxes,
/// and adds sensor noise from a table offset per frame, so a 1280×720 frame
/// costs a few milliseconds.
pub struct SideRenderer {
    width: u32,
    height: u32,
    background: Vec<u8>,
    noise: Vec<i8>,
}

/// Entries of the sensor-noise table (a power of two).
const NOISE_TABLE: usize = 1 << 16;

impl SideRenderer {
    /// A renderer for `width`×`height` frames of a world with `seed`.
    pub fn new(seed: u64, width: u32, height: u32) -> Self {
        let board_top = f64::from(height) * 0.85;
        let mut background = Vec::with_capacity(width as usize * height as usize * 3);
        for py in 0..height {
            let fy = f64::from(py);
            let rgb = if fy > board_top {
                BOARD_RGB
            } else {
                let shade = 205.0 - 30.0 * fy / f64::from(height);
                [shade, shade + 3.0, shade + 8.0]
            };
            for _ in 0..width {
                background.extend(rgb.map(|c| c as u8));
            }
        }
        let noise = (0..NOISE_TABLE as u64)
            .map(|n| {
                (2.0 * noise::dither(seed, 0x51de, n))
                    .round()
                    .clamp(-8.0, 8.0) as i8
            })
            .collect();
        Self {
            width,
            height,
            background,
            noise,
        }
    }

    /// Renders the view of the arm and slice at one instant, frame `frame`.
    pub fn render(
        &self,
        seed: u64,
        frame: u64,
        trial: Option<&Trial>,
        arm: &Kinematics,
    ) -> RgbImage {
        let (width, height) = (self.width, self.height);
        // Scale so the view spans 320 mm of board whatever the resolution.
        let px_per_m = f64::from(width) / 0.320;
        let board_top = f64::from(height) * 0.85;
        let to_px_x = |x_m: f64| f64::from(width) / 2.0 + (x_m - 0.5) * px_per_m;
        let to_px_z = |z_m: f64| board_top - z_m * px_per_m;
        let mut pixels = self.background.clone();
        let mut fill = |left: f64, right: f64, top: f64, bottom: f64, rgb: [u8; 3]| {
            let x0 = left.max(0.0).round() as u32;
            let x1 = right.min(f64::from(width)).round() as u32;
            let y0 = top.max(0.0).round() as u32;
            let y1 = bottom.min(f64::from(height)).round() as u32;
            for y in y0..y1 {
                let row = (y * width) as usize * 3;
                for x in x0..x1 {
                    pixels[row + x as usize * 3..row + x as usize * 3 + 3].copy_from_slice(&rgb);
                }
            }
        };
        if let Some(t) = trial {
            let food = food_of(t);
            let (half_len, _) = face_half_extents_mm(&food, t);
            let centre = slice_position_m(seed, t)[0];
            fill(
                to_px_x(centre - half_len * 1e-3),
                to_px_x(centre + half_len * 1e-3),
                to_px_z(arm.slice_bottom_m + t.thickness_mm * 1e-3),
                to_px_z(arm.slice_bottom_m),
                food.rim_rgb,
            );
        }
        let finger_w_m = 0.008;
        let finger_h_m = 0.045;
        let ee_x = arm.ee_m[0];
        let half_gap = arm.gripper_width_m * 0.5;
        let finger_top = to_px_z(arm.ee_m[2] + finger_h_m);
        let finger_bottom = to_px_z(arm.ee_m[2]);
        let dark = [60, 60, 65];
        let light = [232, 232, 228];
        for side in [-1.0, 1.0] {
            let inner = ee_x + side * half_gap;
            let outer = inner + side * finger_w_m;
            fill(
                to_px_x(inner.min(outer)),
                to_px_x(inner.max(outer)),
                finger_top,
                finger_bottom,
                dark,
            );
        }
        let hand_half_m = OPEN_WIDTH_M * 0.5 + finger_w_m;
        let hand_top = finger_top - 0.030 * px_per_m;
        fill(
            to_px_x(ee_x - hand_half_m),
            to_px_x(ee_x + hand_half_m),
            hand_top,
            finger_top,
            light,
        );
        fill(
            to_px_x(ee_x - 0.025),
            to_px_x(ee_x + 0.025),
            0.0,
            hand_top,
            light,
        );
        let offset = (noise::mix(seed ^ frame) as usize) & (NOISE_TABLE - 1);
        for (i, pixel) in pixels.chunks_exact_mut(3).enumerate() {
            let n = self.noise[(i + offset) & (NOISE_TABLE - 1)];
            for channel in pixel {
                *channel = channel.saturating_add_signed(n);
            }
        }
        RgbImage::from_raw(width, height, pixels).expect("buffer matches the frame size")
    }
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
    fn the_side_view_follows_the_gripper_down() {
        let t = trial(&food("apple", false).unwrap(), 1, 0);
        let renderer = SideRenderer::new(1, 320, 240);
        let mut arm = crate::sim::home_kinematics(1, Some(&t));
        let high = renderer.render(1, 0, Some(&t), &arm);
        arm.ee_m[2] = 0.02;
        let low = renderer.render(1, 0, Some(&t), &arm);
        // Dark finger pixels appear lower in the frame when the arm descends.
        let lowest_dark_row = |img: &RgbImage| {
            (0..img.height())
                .rev()
                .find(|&y| (0..img.width()).any(|x| img.get_pixel(x, y).0[0] < 80))
                .unwrap()
        };
        assert!(lowest_dark_row(&low) > lowest_dark_row(&high) + 50);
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
