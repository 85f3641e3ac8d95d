//! Camera images of the simulated scene.
//!
//! The overhead RGB-D camera looks straight down at the board from
//! [`OVERHEAD_HEIGHT_MM`]: colour shows the slice's cut face (colour, rim,
//! outline, size, angle) on a wooden board; depth (mm, 16-bit) shows its
//! thickness. The side camera looks along the board at the arm and slice,
//! drawing the gripper at the plan's height and opening. The wrist cameras
//! of the cutting rig ride on the knife and the tongs, looking down past
//! the tool at the food: it grows as the tool comes down, the blade's kerf
//! opens across it, and the slice comes apart at cut-through.

use image::{ImageBuffer, Luma, Rgb, RgbImage};
use pwf_protocol::messages::Trial;

use super::catalog::{Food, Shape};
use super::item::Item;
use super::noise;
use super::plan::{landing_position_m, slice_position_m, Kinematics, OPEN_WIDTH_M};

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
        let stream = noise::hash_str(&trial.id) ^ 0xd209;
        if !after {
            return Self {
                xy_m: slice_position_m(seed, trial),
                yaw_rad: 0.3 * noise::gaussian(seed, stream, 0),
            };
        }
        Self {
            xy_m: landing_position_m(seed, trial),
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

/// A slice's cut face seen from above, worked out once per frame: its
/// half-extents and the phases of its lumps, so that the measure of each
/// pixel costs no hashing.
struct Outline {
    shape: Shape,
    half_extents_mm: (f64, f64),
    /// A lump's own outline: the phases of its 3- and 5-fold wobble.
    lump: [f64; 2],
    /// A boiled slice's sagging edge: how far it droops, and its phases.
    sag: f64,
    droop: [f64; 2],
}

impl Outline {
    fn new(item: &Item, seed: u64, trial: &Trial) -> Self {
        let phase = |n: u64| TAU_F * noise::uniform(seed, item.key, 100 + n);
        Self {
            shape: item.food.shape,
            half_extents_mm: face_half_extents_mm(&item.food, trial),
            lump: [phase(1), phase(2)],
            sag: item.sag,
            droop: [phase(3), phase(4)],
        }
    }

    /// Signed "inside" measure at local point (u, v) mm: < 1 inside, with
    /// the rim where it approaches 1.
    fn measure(&self, u: f64, v: f64) -> f64 {
        let (a, b) = self.half_extents_mm;
        let ellipse = ((u / a).powi(2) + (v / b).powi(2)).sqrt();
        // Far outside even the widest wobble: no need for the angle.
        if ellipse > 1.5 {
            return ellipse;
        }
        let r = match self.shape {
            Shape::Round => ellipse,
            Shape::Strip | Shape::Rectangle => (u / a).abs().max((v / b).abs()),
            Shape::Irregular => {
                let phi = v.atan2(u);
                let wobble = 1.0
                    + 0.12 * (3.0 * phi + self.lump[0]).sin()
                    + 0.07 * (5.0 * phi + self.lump[1]).sin();
                ellipse / wobble
            }
        };
        if self.sag > 0.0 {
            let phi = v.atan2(u);
            let droop =
                0.12 * (3.0 * phi + self.droop[0]).sin() + 0.08 * (5.0 * phi + self.droop[1]).sin();
            r / (1.0 + self.sag * droop)
        } else {
            r
        }
    }
}

const TAU_F: f64 = std::f64::consts::TAU;

/// Direction towards the overhead camera's key light (from the rig's left
/// and behind, 55° up), unit length.
const KEY_LIGHT: [f64; 3] = [-0.4657, -0.3622, 0.8073];
/// Share of the light that reaches every surface whatever its slope.
const AMBIENT: f64 = 0.45;
/// How much of the light a shadowed board still gets.
const SHADOW: f64 = 0.55;

/// Brightness of a surface with normal `n` under the key light, 1 for a
/// level surface.
fn shade(n: [f64; 3]) -> f64 {
    let lit = (n[0] * KEY_LIGHT[0] + n[1] * KEY_LIGHT[1] + n[2] * KEY_LIGHT[2]).max(0.0);
    AMBIENT + (1.0 - AMBIENT) * lit / KEY_LIGHT[2]
}

/// Value noise in the slice's own coordinates: smooth, ±1, the same on
/// every capture of the slice wherever it lies.
fn value_noise(seed: u64, key: u64, x: f64, y: f64) -> f64 {
    let (ix, iy) = (x.floor(), y.floor());
    let (fx, fy) = (x - ix, y - iy);
    let corner = |dx: f64, dy: f64| {
        let cell = ((ix + dx) as i64 as u64).wrapping_mul(0x9e37_79b9) ^ ((iy + dy) as i64 as u64);
        2.0 * noise::uniform(seed, key, cell) - 1.0
    };
    let (sx, sy) = (fx * fx * (3.0 - 2.0 * fx), fy * fy * (3.0 - 2.0 * fy));
    let top = corner(0.0, 0.0) + (corner(1.0, 0.0) - corner(0.0, 0.0)) * sx;
    let bottom = corner(0.0, 1.0) + (corner(1.0, 1.0) - corner(0.0, 1.0)) * sx;
    top + (bottom - top) * sy
}

/// The cut face's texture at (u, v) mm, `r` out from its centre, as a
/// brightness factor: crumb for bread and cheese, fibres along a lump,
/// rings and seeds in a fruit's section. Boiled flesh is smoother.
fn texture(item: &Item, seed: u64, u: f64, v: f64, r: f64) -> f64 {
    let (cell_u, cell_v) = match item.food.shape {
        Shape::Rectangle => (0.8, 0.8),
        Shape::Irregular => (4.0, 0.8),
        Shape::Round | Shape::Strip => (1.5, 1.5),
    };
    let mut t = 0.08 * value_noise(seed, item.key, u / cell_u, v / cell_v);
    if item.food.shape == Shape::Round {
        let rings = 3.0 + (item.key % 4) as f64;
        t += 0.04 * (TAU_F * rings * r).sin();
        // Seeds: dark dots on a ring half way out.
        let (gu, gv) = ((u / 3.0).floor(), (v / 3.0).floor());
        let cell = (gu as i64 as u64).wrapping_mul(0x9e37_79b9) ^ (gv as i64 as u64);
        if (0.25..0.5).contains(&r) && noise::uniform(seed, item.key ^ 0x5eed, cell) < 0.2 {
            let (du, dv) = (u - (gu + 0.5) * 3.0, v - (gv + 0.5) * 3.0);
            if du.hypot(dv) < 0.8 {
                t -= 0.35;
            }
        }
    }
    let smooth = if item.food.cooked { 0.4 } else { 1.0 };
    1.0 + smooth * t
}

/// One capture's exposure and white balance: the camera's automatic
/// exposure moves by σ 0.15 stop, its white balance by σ 4 % in red and
/// blue, from one capture to the next.
fn capture_gains(seed: u64, stream: u64) -> [f64; 3] {
    let exposure = (0.15 * std::f64::consts::LN_2 * noise::gaussian(seed, stream, 10)).exp();
    [
        exposure * (1.0 + 0.04 * noise::gaussian(seed, stream, 11)),
        exposure,
        exposure * (1.0 + 0.04 * noise::gaussian(seed, stream, 12)),
    ]
}

/// Renders the overhead colour image and depth map (mm) of a trial's slice.
///
/// A pinhole camera [`OVERHEAD_HEIGHT_MM`] above the board, 0.5 mm per
/// pixel at board level, sees the slice's top (its own colour and texture,
/// shaded by its slope under the key light, with a sheen on wet flesh), its
/// side walls where they face the camera, and its shadow on the board: the
/// thicker the slice, the longer the shadow and the more wall shows.
pub fn overhead(
    seed: u64,
    trial: &Trial,
    after: bool,
    width: u32,
    height: u32,
) -> (RgbImage, ImageBuffer<Luma<u16>, Vec<u16>>) {
    let item = Item::of(seed, trial);
    let food = &item.food;
    let pose = SlicePose::of(seed, trial, after);
    let capture_stream = noise::hash_str(&trial.id) ^ if after { 0xaf7e } else { 0xbef0 };
    let gains = capture_gains(seed, capture_stream);
    let gloss = item.gloss();
    let (sin, cos) = pose.yaw_rad.sin_cos();
    let centre_mm = [pose.xy_m[0] * 1e3, pose.xy_m[1] * 1e3];
    let camera_mm = [500.0, 0.0, OVERHEAD_HEIGHT_MM];
    let focal_px = OVERHEAD_HEIGHT_MM / OVERHEAD_MM_PER_PX;
    let outline = Outline::new(&item, seed, trial);
    let (half_along, _) = outline.half_extents_mm;
    let h0 = item.thickness_mm;
    let mut color = RgbImage::new(width, height);
    let mut depth = ImageBuffer::new(width, height);
    for py in 0..height {
        for px in 0..width {
            let ray = [
                (f64::from(px) - f64::from(width) / 2.0) / focal_px,
                (f64::from(py) - f64::from(height) / 2.0) / focal_px,
            ];
            // Where the pixel's ray is at height `z`, in the board's mm.
            let at = |z: f64| {
                let drop = OVERHEAD_HEIGHT_MM - z;
                [camera_mm[0] + ray[0] * drop, camera_mm[1] + ray[1] * drop]
            };
            // A board point in the slice's frame, and its outline measure.
            let local = |p: [f64; 2]| {
                let (x, y) = (p[0] - centre_mm[0], p[1] - centre_mm[1]);
                let (u, v) = (cos * x + sin * y, -sin * x + cos * y);
                (u, v, outline.measure(u, v))
            };
            let pixel_id = u64::from(py) * u64::from(width) + u64::from(px);
            let grain = noise::dither(seed, capture_stream, pixel_id);
            let (mut u, mut v, mut r) = local(at(h0));
            let mut top_mm = h0;
            if r < 1.0 {
                top_mm = item.thickness_at_mm(u, r);
                (u, v, r) = local(at(top_mm));
            }
            let (rgb, surface_mm) = if r < 1.0 {
                // The top: its slope (the wedge, the sag) tilts its normal.
                let radial = -4.0 * h0 * item.sag * r.powi(3) / half_along;
                let norm = u.hypot(v).max(1e-9);
                let grad_local = [item.wedge_slope + radial * u / norm, radial * v / norm];
                let grad = [
                    cos * grad_local[0] - sin * grad_local[1],
                    sin * grad_local[0] + cos * grad_local[1],
                ];
                let n = normalize([-grad[0], -grad[1], 1.0]);
                let base = if r > 0.93 {
                    food.rim_rgb
                } else {
                    food.face_rgb
                };
                let lit = shade(n) * texture(&item, seed, u, v, r);
                let p = at(top_mm);
                let view = normalize([
                    camera_mm[0] - p[0],
                    camera_mm[1] - p[1],
                    OVERHEAD_HEIGHT_MM - top_mm,
                ]);
                let half = normalize([0, 1, 2].map(|d| view[d] + KEY_LIGHT[d]));
                let n_dot_h = (0..3).map(|d| n[d] * half[d]).sum::<f64>().max(0.0);
                let sheen = 35.0 * gloss * n_dot_h.powi(20);
                (base.map(|c| f64::from(c) * lit + sheen), top_mm)
            } else {
                let board = at(0.0);
                let (u0, v0, r0) = local(board);
                if r0 < 1.0 {
                    // A side wall, facing out from the slice's centre.
                    let norm = u0.hypot(v0).max(1e-9);
                    let (nu, nv) = (u0 / norm, v0 / norm);
                    let n = [cos * nu - sin * nv, sin * nu + cos * nv, 0.0];
                    let wall = item.thickness_at_mm(u0, 1.0);
                    (
                        food.rim_rgb.map(|c| f64::from(c) * shade(n) * 0.8),
                        wall * 0.5,
                    )
                } else {
                    let wood = 1.0
                        + 0.06
                            * ((f64::from(py) * 0.21 + 3.0 * (f64::from(px) * 0.013).sin()).sin());
                    // In shadow if the way to the light passes under the slice's top.
                    let towards_light = [
                        board[0] + KEY_LIGHT[0] / KEY_LIGHT[2] * h0,
                        board[1] + KEY_LIGHT[1] / KEY_LIGHT[2] * h0,
                    ];
                    let light = if local(towards_light).2 < 1.0 {
                        SHADOW
                    } else {
                        1.0
                    };
                    (BOARD_RGB.map(|c| c * wood * light), 0.0)
                }
            };
            let mut out = [0u8; 3];
            for c in 0..3 {
                out[c] = (rgb[c] * gains[c] + 3.0 * grain).clamp(0.0, 255.0) as u8;
            }
            color.put_pixel(px, py, Rgb(out));
            let d = OVERHEAD_HEIGHT_MM - surface_mm + 0.8 * grain;
            depth.put_pixel(px, py, Luma([d.round() as u16]));
        }
    }
    (color, depth)
}

fn normalize(v: [f64; 3]) -> [f64; 3] {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    v.map(|c| c / n)
}

/// Entries of the sensor-noise table (a power of two).
const NOISE_TABLE: usize = 1 << 16;

/// A streaming camera's sensor noise: a table of dithered values, one per
/// pixel and repeated for its three channels, read from an offset per
/// frame, so noise costs a saturating addition per byte over two runs of
/// the table (which the compiler vectorises).
struct SensorNoise(Vec<i8>);

impl SensorNoise {
    /// The noise of one camera of a world with `seed`.
    fn new(seed: u64, camera: u64) -> Self {
        Self(
            (0..NOISE_TABLE as u64)
                .flat_map(|n| {
                    let value = (2.0 * noise::dither(seed, camera, n))
                        .round()
                        .clamp(-8.0, 8.0) as i8;
                    [value; 3]
                })
                .collect(),
        )
    }

    /// Adds frame `frame`'s noise to RGB `pixels`: pixel `i` gets entry
    /// `(i + offset) mod NOISE_TABLE` on each of its channels.
    fn apply(&self, seed: u64, frame: u64, pixels: &mut [u8]) {
        let offset = (noise::mix(seed ^ frame) as usize) & (NOISE_TABLE - 1);
        let mut from = 3 * offset;
        let mut rest = pixels;
        while !rest.is_empty() {
            let run = (self.0.len() - from).min(rest.len());
            let (head, tail) = rest.split_at_mut(run);
            for (channel, &n) in head.iter_mut().zip(&self.0[from..from + run]) {
                *channel = channel.saturating_add_signed(n);
            }
            rest = tail;
            from = 0;
        }
    }
}

/// The side camera's renderer. The static scene (wall and board) is drawn
/// once; each frame copies it, draws the slice and gripper in their boxes,
/// and adds sensor noise from a table offset per frame, so a 1280×720 frame
/// costs a few milliseconds.
pub struct SideRenderer {
    width: u32,
    height: u32,
    background: Vec<u8>,
    noise: SensorNoise,
}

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
        Self {
            width,
            height,
            background,
            noise: SensorNoise::new(seed, 0x51de),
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
            let item = Item::of(seed, t);
            let (half_len, _) = face_half_extents_mm(&item.food, t);
            let centre = slice_position_m(seed, t)[0];
            fill(
                to_px_x(centre - half_len * 1e-3),
                to_px_x(centre + half_len * 1e-3),
                to_px_z(arm.slice_bottom_m + item.thickness_mm * 1e-3),
                to_px_z(arm.slice_bottom_m),
                item.food.rim_rgb,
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
        self.noise.apply(seed, frame, &mut pixels);
        RgbImage::from_raw(width, height, pixels).expect("buffer matches the frame size")
    }
}

/// The tool a wrist camera rides on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wrist {
    /// The knife: the camera sits behind and above the blade.
    Knife,
    /// The tongs: the camera sits above the tips.
    Tongs,
}

impl Wrist {
    /// Where the camera sits relative to the tool's point, m.
    fn camera_offset_m(self) -> [f64; 3] {
        match self {
            Wrist::Knife => [0.0, -0.02, 0.12],
            Wrist::Tongs => [0.0, 0.0, 0.10],
        }
    }
}

/// How far a cut has gone, as a wrist camera sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kerf {
    /// The blade has not entered the food.
    None,
    /// The blade is in the food: a dark line across its top.
    Cutting,
    /// Cut through: the slice stands apart from the rest.
    Through,
}

/// What a wrist camera sees at one instant.
#[derive(Debug, Clone, Copy)]
pub struct WristScene<'a> {
    /// The tool's point (the knife's edge, the tongs' tips), m.
    pub tool_m: [f64; 3],
    /// The tongs' opening, m (0 for the knife).
    pub opening_m: f64,
    /// The food under the tool while a cut is under way: its trial, the
    /// height of its top (m) and how far the cut has gone.
    pub food: Option<(&'a Trial, f64, Kerf)>,
}

/// A wrist camera's renderer: a pinhole camera with a 60° field of view,
/// fixed to its tool and looking straight down. Each pixel's ray meets the
/// food's top or the board; the tool itself is drawn where it always is in
/// the frame, as the camera moves with it.
pub struct WristRenderer {
    wrist: Wrist,
    width: u32,
    height: u32,
    /// Focal length, px.
    focal_px: f64,
    noise: SensorNoise,
}

/// Brushed steel of the blade's spine.
const STEEL_RGB: [u8; 3] = [192, 194, 200];
/// The tongs' dark tips.
const TONG_RGB: [u8; 3] = [58, 58, 64];

impl WristRenderer {
    /// A renderer for `width`×`height` frames of the camera on `wrist`.
    pub fn new(seed: u64, wrist: Wrist, width: u32, height: u32) -> Self {
        let half_fov = 30f64.to_radians();
        Self {
            wrist,
            width,
            height,
            focal_px: f64::from(width) / 2.0 / half_fov.tan(),
            noise: SensorNoise::new(seed, 0x3a15 + wrist as u64),
        }
    }

    /// The tool the camera rides on.
    pub fn wrist(&self) -> Wrist {
        self.wrist
    }

    /// Renders frame `frame` of `scene`.
    pub fn render(&self, seed: u64, frame: u64, scene: &WristScene) -> RgbImage {
        let (width, height) = (self.width, self.height);
        let offset = self.wrist.camera_offset_m();
        let camera = [0, 1, 2].map(|d| scene.tool_m[d] + offset[d]);
        // Pixel → the point its ray meets at height `z`, m.
        let (cx, cy) = (f64::from(width) / 2.0, f64::from(height) / 2.0);
        let ground = |px: f64, py: f64, z: f64| {
            let range = camera[2] - z;
            (
                camera[0] + (px - cx) / self.focal_px * range,
                camera[1] - (py - cy) / self.focal_px * range,
            )
        };
        // The food's top, if the camera is above it.
        let top = scene
            .food
            .filter(|(_, top_m, _)| camera[2] > *top_m)
            .map(|(trial, top_m, kerf)| (FoodTop::new(seed, trial, kerf), top_m));
        let mut pixels = Vec::with_capacity(width as usize * height as usize * 3);
        for py in 0..height {
            for px in 0..width {
                let (fx, fy) = (f64::from(px), f64::from(py));
                let food = top.as_ref().and_then(|(top, top_m)| {
                    let (x, y) = ground(fx, fy, *top_m);
                    top.rgb(x, y)
                });
                let rgb = food.unwrap_or_else(|| {
                    let (x, y) = ground(fx, fy, 0.0);
                    let wood = 1.0 + 0.06 * (y * 1e3 * 0.4 + 3.0 * (x * 1e3 * 0.025).sin()).sin();
                    BOARD_RGB.map(|c| (c * wood).clamp(0.0, 255.0) as u8)
                });
                pixels.extend(rgb);
            }
        }
        // The tool, fixed in the frame: the blade's spine across it, or the
        // two tips of the tongs either side of its centre.
        let mut fill = |x: (f64, f64), y: (f64, f64), above_m: f64, rgb: [u8; 3]| {
            let range = offset[2] - above_m;
            let to_px = |dx: f64| cx + dx / range * self.focal_px;
            let to_py = |dy: f64| cy - dy / range * self.focal_px;
            let (x0, x1) = (to_px(x.0 - offset[0]), to_px(x.1 - offset[0]));
            let (y0, y1) = (to_py(y.1 - offset[1]), to_py(y.0 - offset[1]));
            let clip = |v: f64, max: u32| v.clamp(0.0, f64::from(max)).round() as u32;
            for py in clip(y0, height)..clip(y1, height) {
                for px in clip(x0, width)..clip(x1, width) {
                    let i = (py * width + px) as usize * 3;
                    pixels[i..i + 3].copy_from_slice(&rgb);
                }
            }
        };
        match self.wrist {
            Wrist::Knife => fill((-0.06, 0.06), (-0.0015, 0.0015), 0.035, STEEL_RGB),
            Wrist::Tongs => {
                let half = scene.opening_m.max(0.01) / 2.0;
                fill((-half - 0.005, -half), (-0.004, 0.004), 0.02, TONG_RGB);
                fill((half, half + 0.005), (-0.004, 0.004), 0.02, TONG_RGB);
            }
        }
        self.noise.apply(seed, frame, &mut pixels);
        RgbImage::from_raw(width, height, pixels).expect("buffer matches the frame size")
    }
}

/// The top of the food being cut, looked up once a frame.
struct FoodTop {
    outline: Outline,
    item: Item,
    /// Where the cut's plane crosses the food's middle, m: it runs along
    /// x, `thickness` from the food's end.
    centre_m: [f64; 2],
    kerf: Kerf,
}

impl FoodTop {
    fn new(seed: u64, trial: &Trial, kerf: Kerf) -> Self {
        let [x0, y0] = slice_position_m(seed, trial);
        let item = Item::of(seed, trial);
        Self {
            outline: Outline::new(&item, seed, trial),
            centre_m: [x0, y0 + item.thickness_mm * 1e-3],
            item,
            kerf,
        }
    }

    /// The colour at board point `(x, y)` m, if the food is there: its
    /// skin, the dark kerf along the cut's plane, or (once cut through)
    /// the board between slice and rest.
    fn rgb(&self, x: f64, y: f64) -> Option<[u8; 3]> {
        let (u, v) = ((x - self.centre_m[0]) * 1e3, (y - self.centre_m[1]) * 1e3);
        if self.outline.measure(u, v) >= 1.0 {
            return None;
        }
        let food = &self.item.food;
        match self.kerf {
            Kerf::Through if v.abs() < 1.5 => None,
            Kerf::Cutting if v.abs() < 0.75 => Some(food.face_rgb.map(|c| c / 2)),
            _ => Some(food.rim_rgb),
        }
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
        let thickness_mm = Item::of(1, &t).thickness_mm;
        assert!((f64::from(corner_depth - centre_depth) - thickness_mm).abs() <= 3.0);
        let [r, g, b] = color.get_pixel(160, 120).0;
        assert!(r > g && g > b, "carrot orange, got {r},{g},{b}");
    }

    #[test]
    fn sensor_noise_is_the_same_on_a_pixels_channels_small_and_wraps_its_table() {
        let noise = SensorNoise::new(1, 0x51de);
        let pixels = NOISE_TABLE + 1000;
        let mut frame = vec![128u8; 3 * pixels];
        noise.apply(1, 7, &mut frame);
        let added: Vec<i32> = frame
            .chunks_exact(3)
            .map(|p| {
                assert!(p[0] == p[1] && p[1] == p[2], "{p:?}");
                i32::from(p[0]) - 128
            })
            .collect();
        // Past the table's end the pattern starts again.
        assert_eq!(added[..1000], added[NOISE_TABLE..]);
        let mean = added.iter().sum::<i32>() as f64 / pixels as f64;
        let spread = added.iter().map(|&n| f64::from(n * n)).sum::<f64>() / pixels as f64;
        assert!(mean.abs() < 0.05, "mean {mean}");
        // Twice unit-variance dither, rounded: σ about 2 levels.
        assert!((3.0..5.0).contains(&spread), "mean square {spread}");
        assert!(added.iter().all(|n| n.abs() <= 8));
        // Another frame reads the table from elsewhere.
        let mut other = vec![128u8; 3 * pixels];
        noise.apply(1, 8, &mut other);
        assert_ne!(frame, other);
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
    fn the_knife_wrist_camera_sees_the_food_grow_the_kerf_open_and_the_slice_part() {
        let t = trial(&food("carrot", false).unwrap(), 2, 0);
        let carrot = Item::of(1, &t).food;
        let top_m = crate::world::cut::food_height_m(&carrot);
        let [x0, y0] = slice_position_m(1, &t);
        let renderer = WristRenderer::new(1, Wrist::Knife, 320, 240);
        let view = |z_m: f64, kerf: Kerf| {
            let scene = WristScene {
                tool_m: [x0, y0 + Item::of(1, &t).thickness_mm * 1e-3, z_m],
                opening_m: 0.0,
                food: Some((&t, top_m, kerf)),
            };
            renderer.render(1, 0, &scene)
        };
        let near = |a: [u8; 3], b: [u8; 3]| a.iter().zip(b).all(|(x, y)| x.abs_diff(y) <= 12);
        let count = |img: &RgbImage, rgb: [u8; 3]| img.pixels().filter(|p| near(p.0, rgb)).count();
        let skin = carrot.rim_rgb;
        let high = count(&view(0.2, Kerf::None), skin);
        let low = count(&view(top_m + 0.01, Kerf::None), skin);
        assert!(high > 100, "the carrot is in view from home: {high} px");
        assert!(
            low > 2 * high,
            "it grows as the knife comes down: {high} → {low} px"
        );
        let kerf_rgb = carrot.face_rgb.map(|c| c / 2);
        let cutting = view(top_m - 0.005, Kerf::Cutting);
        assert_eq!(count(&view(top_m + 0.01, Kerf::None), kerf_rgb), 0);
        assert!(count(&cutting, kerf_rgb) > 20, "the kerf shows");
        let through = view(0.05, Kerf::Through);
        assert_eq!(count(&through, kerf_rgb), 0, "no kerf once apart");
        // The blade's spine sits in the same place of every frame.
        let spine = |img: &RgbImage| img.get_pixel(160, 55).0;
        assert!(near(spine(&cutting), STEEL_RGB) && near(spine(&through), STEEL_RGB));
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
