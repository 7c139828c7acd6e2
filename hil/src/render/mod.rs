//! What the HIL's camera sees: the scenario's world (the ground and what is painted
//! on it, boxes, the chessboard) ray-cast through the exact camera model
//! ([`crate::camera::CameraModel`]) from the camera's true pose.
//!
//! Each pixel is first sampled at its centre; where it sees another surface than a
//! neighbour does (paint against pavement, a box's face, a chessboard's square) or
//! another light (a shadow's sharp edge), it is sampled again on a rotated 2 × 2
//! grid and the four averaged, which is what 2 × 2 supersampling gives at edges, at
//! a fraction of its cost. The pavement's grain is smooth at a pixel's footprint,
//! so it is not an edge. The rays are the model's own, distortion included,
//! computed once; the painted strokes are found through a grid over the ground; the
//! image rows are shared out between threads.

use nalgebra as na;

use crate::camera::model::CameraModel;
use crate::scenario::Scenario;

mod strokes;
use strokes::Strokes;

/// An 8-bit RGB image, row-major.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Image {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// `width × height` pixels of R, G, B.
    pub rgb: Vec<u8>,
}

impl Image {
    /// Writes the image as an 8-bit RGB PNG.
    pub fn write_png(&self, path: &std::path::Path) -> std::io::Result<()> {
        let file = std::io::BufWriter::new(std::fs::File::create(path)?);
        let mut encoder = png::Encoder::new(file, self.width, self.height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header().map_err(std::io::Error::other)?;
        writer
            .write_image_data(&self.rgb)
            .map_err(std::io::Error::other)?;
        writer.finish().map_err(std::io::Error::other)
    }

    /// The pixel at column `u`, row `v`.
    pub fn pixel(&self, u: u32, v: u32) -> [u8; 3] {
        let i = 3 * (v as usize * self.width as usize + u as usize);
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }
}

/// The colour of what lies beyond the world: the walls of the room, far away.
const BACKGROUND: [f32; 3] = [170.0, 180.0, 190.0];
/// The light the boxes' faces are shaded by (a unit vector toward it, world frame).
const LIGHT: [f32; 3] = [0.36, 0.48, 0.8];
/// The white margin around a chessboard's squares, in squares.
const BOARD_MARGIN: f32 = 1.0;

/// A rectangle on the ground.
struct Rect {
    center: [f32; 2],
    /// Its x axis in the world (cos, sin of its yaw).
    axis: [f32; 2],
    half: [f32; 2],
}

impl Rect {
    fn new(center: [f64; 2], size: [f64; 2], yaw: f64) -> Rect {
        Rect {
            center: center.map(|v| v as f32),
            axis: [yaw.cos() as f32, yaw.sin() as f32],
            half: size.map(|v| 0.5 * v as f32),
        }
    }

    /// How far `(x, y)` lies outside it along its axes, m (≤ 0 inside).
    fn outside(&self, x: f32, y: f32) -> f32 {
        let (dx, dy) = (x - self.center[0], y - self.center[1]);
        let along = (dx * self.axis[0] + dy * self.axis[1]).abs() - self.half[0];
        let across = (-dx * self.axis[1] + dy * self.axis[0]).abs() - self.half[1];
        along.max(across)
    }
}

struct Patch {
    area: Rect,
    color: [f32; 3],
}

/// What one ray meets: its colour, the surface it lies on (whose change from a
/// neighbour's makes an edge) and the light falling there.
#[derive(Clone, Copy, Debug)]
struct Sample {
    colour: [f32; 3],
    surface: u32,
    light: f32,
}

/// The surfaces a sample can lie on, as [`Sample::surface`] numbers them: a kind
/// in the top bits, which one below.
mod surface {
    pub const BEYOND: u32 = 0;
    pub const PAVEMENT: u32 = 1;
    pub const PATCH: u32 = 1 << 28;
    pub const LINE: u32 = 2 << 28;
    pub const BOX: u32 = 3 << 28;
    pub const BOARD: u32 = 4 << 28;
}

impl Sample {
    /// What a ray that meets nothing sees: the room's far walls.
    const BEYOND: Sample = Sample {
        colour: BACKGROUND,
        surface: surface::BEYOND,
        light: 1.0,
    };

    /// Whether `other` lies on another surface or in another light, so that a
    /// pixel between them is an edge to supersample.
    fn differs(&self, other: &Sample) -> bool {
        self.surface != other.surface || (self.light - other.light).abs() > LIGHT_STEP
    }
}

struct Block {
    /// World → box frame (origin at the footprint's centre on the ground).
    to_local: na::Isometry3<f32>,
    half: [f32; 3],
    color: [f32; 3],
    /// The face normals' shading, by face: −x, +x, −y, +y, top.
    shade: [f32; 5],
}

/// A stretch of different light on the ground.
struct Lit {
    area: Rect,
    gain: f32,
    edge: f32,
}

impl Lit {
    /// How much of its gain reaches `(x, y)`: 1 inside, 0 outside, a linear fade
    /// over `edge` across its border.
    fn weight(&self, x: f32, y: f32) -> f32 {
        let outside = self.area.outside(x, y);
        if self.edge > 0.0 {
            (0.5 - outside / self.edge).clamp(0.0, 1.0)
        } else if outside <= 0.0 {
            1.0
        } else {
            0.0
        }
    }
}

/// The pavement's grain: value noise, two octaves, in [−1, 1].
struct Grain {
    amplitude: f32,
    scale: f32,
}

impl Grain {
    /// A lattice point's value in [−1, 1], from its coordinates alone.
    fn lattice(i: i32, j: i32) -> f32 {
        let mut h = (i as u32).wrapping_mul(0x8DA6_B343) ^ (j as u32).wrapping_mul(0xD816_3841);
        h ^= h >> 13;
        h = h.wrapping_mul(0x85EB_CA6B);
        h ^= h >> 16;
        (h & 0xFFFF) as f32 / 32767.5 - 1.0
    }

    /// Smoothly interpolated lattice values at `(u, v)`, lattice units.
    fn noise(u: f32, v: f32) -> f32 {
        // floor without a libm call (the baseline x86-64 has no rounding instruction).
        let floor = |x: f32| {
            let t = x as i32 as f32;
            if t > x { t - 1.0 } else { t }
        };
        let (i, j) = (floor(u), floor(v));
        let (fu, fv) = (u - i, v - j);
        let (su, sv) = (fu * fu * (3.0 - 2.0 * fu), fv * fv * (3.0 - 2.0 * fv));
        let (i, j) = (i as i32, j as i32);
        let top = Self::lattice(i, j) * (1.0 - su) + Self::lattice(i + 1, j) * su;
        let bottom = Self::lattice(i, j + 1) * (1.0 - su) + Self::lattice(i + 1, j + 1) * su;
        top * (1.0 - sv) + bottom * sv
    }

    /// The brightness factor at `(x, y)`, m.
    fn at(&self, x: f32, y: f32) -> f32 {
        if self.amplitude == 0.0 {
            return 1.0;
        }
        let (u, v) = (x / self.scale, y / self.scale);
        let n = 0.65 * Self::noise(u, v) + 0.35 * Self::noise(3.0 * u + 17.3, 3.0 * v - 5.1);
        1.0 + self.amplitude * n
    }
}

/// The chessboard's squares, in its own frame: origin at the first inner corner.
struct Board {
    corners: [u32; 2],
    square: f32,
}

/// The world as the camera sees it.
pub struct Scene {
    ground: [f32; 3],
    grain: Grain,
    lighting: Vec<Lit>,
    patches: Vec<Patch>,
    strokes: Strokes,
    blocks: Vec<Block>,
    board: Option<Board>,
}

pub(super) fn colour(c: [u8; 3]) -> [f32; 3] {
    c.map(f32::from)
}

impl Scene {
    /// The scenario's world.
    pub fn new(scenario: &Scenario) -> Scene {
        let light = na::Vector3::from(LIGHT).normalize();
        let patches = scenario
            .patch
            .iter()
            .map(|p| Patch {
                area: Rect::new(p.center, p.size, p.yaw),
                color: colour(p.color),
            })
            .collect();
        let blocks = scenario
            .boxes
            .iter()
            .map(|b| {
                let pose = na::Isometry3::from_parts(
                    na::Translation3::new(b.center[0] as f32, b.center[1] as f32, 0.0),
                    na::UnitQuaternion::from_euler_angles(0.0, 0.0, b.yaw as f32),
                );
                let normals = [
                    -na::Vector3::x(),
                    na::Vector3::x(),
                    -na::Vector3::y(),
                    na::Vector3::y(),
                    na::Vector3::z(),
                ];
                Block {
                    to_local: pose.inverse(),
                    half: [
                        0.5 * b.size[0] as f32,
                        0.5 * b.size[1] as f32,
                        b.size[2] as f32,
                    ],
                    color: colour(b.color),
                    shade: normals.map(|n| 0.55 + 0.45 * (pose.rotation * n).dot(&light).max(0.0)),
                }
            })
            .collect();
        let board = scenario.chessboard.as_ref().map(|c| Board {
            corners: c.inner_corners,
            square: c.square as f32,
        });
        let lighting = scenario
            .lighting
            .iter()
            .map(|l| Lit {
                area: Rect::new(l.center, l.size, l.yaw),
                gain: l.gain as f32,
                edge: l.edge as f32,
            })
            .collect();
        Scene {
            ground: colour(scenario.ground.color),
            grain: Grain {
                amplitude: scenario.ground.texture as f32,
                scale: scenario.ground.texture_scale as f32,
            },
            lighting,
            patches,
            strokes: Strokes::painted(&scenario.line),
            blocks,
            board,
        }
    }

    /// What the ground shows at `(x, y)`: a painted line over a patch over the
    /// pavement and its grain, all in the light that falls there.
    fn ground_at(&self, x: f32, y: f32) -> Sample {
        let light: f32 = self
            .lighting
            .iter()
            .map(|l| 1.0 + l.weight(x, y) * (l.gain - 1.0))
            .product();
        let (colour, surface) = self.painted_at(x, y);
        Sample {
            colour: colour.map(|c| c * light),
            surface,
            light,
        }
    }

    /// What is painted at `(x, y)`, or the pavement, in even light; and which.
    fn painted_at(&self, x: f32, y: f32) -> ([f32; 3], u32) {
        if let Some(s) = self.strokes.at(x, y) {
            return (s.color, surface::LINE | s.line);
        }
        for (i, p) in self.patches.iter().enumerate() {
            if p.area.outside(x, y) <= 0.0 {
                return (p.color, surface::PATCH | i as u32);
            }
        }
        let grain = self.grain.at(x, y);
        (self.ground.map(|c| c * grain), surface::PAVEMENT)
    }

    /// The camera's pose as each object sees it, for one frame: what every ray of
    /// the frame shares.
    fn view(&self, camera: &na::Isometry3<f32>, board: Option<&na::Isometry3<f32>>) -> View {
        let into = |to_local: &na::Isometry3<f32>| {
            let local = to_local * camera;
            (
                na::Point3::from(local.translation.vector),
                local.rotation.to_rotation_matrix().into_inner(),
            )
        };
        View {
            origin: na::Point3::from(camera.translation.vector),
            rotation: camera.rotation.to_rotation_matrix().into_inner(),
            blocks: self.blocks.iter().map(|b| into(&b.to_local)).collect(),
            board: board.map(|pose| into(&pose.inverse())),
        }
    }

    /// What the ray along `ray` (optical frame) meets.
    fn trace(&self, view: &View, ray: &na::Vector3<f32>) -> Sample {
        let origin = &view.origin;
        let dir = view.rotation * ray;
        let mut best = f32::INFINITY;
        let mut seen = Sample::BEYOND;
        if dir.z < -1e-6 {
            let t = -origin.z / dir.z;
            if t > 0.0 {
                best = t;
                let p = origin + dir * t;
                seen = self.ground_at(p.x, p.y);
            }
        }
        for (index, (b, (o, m))) in self.blocks.iter().zip(&view.blocks).enumerate() {
            let d = m * ray;
            let (mut near, mut far, mut face) = (0.0f32, best, usize::MAX);
            let lows = [-b.half[0], -b.half[1], 0.0];
            let highs = [b.half[0], b.half[1], b.half[2]];
            let mut missed = false;
            for axis in 0..3 {
                if d[axis].abs() < 1e-12 {
                    if o[axis] < lows[axis] || o[axis] > highs[axis] {
                        missed = true;
                        break;
                    }
                    continue;
                }
                let (t1, t2) = (
                    (lows[axis] - o[axis]) / d[axis],
                    (highs[axis] - o[axis]) / d[axis],
                );
                let (enter, leave, entered) = if t1 < t2 {
                    (t1, t2, 2 * axis)
                } else {
                    (t2, t1, 2 * axis + 1)
                };
                if enter > near {
                    near = enter;
                    face = entered;
                }
                far = far.min(leave);
                if near > far {
                    missed = true;
                    break;
                }
            }
            // Entered through the bottom (face 4) cannot be seen from above ground.
            if !missed && face != usize::MAX && face != 4 && near < best {
                best = near;
                let face = if face == 5 { 4 } else { face };
                seen = Sample {
                    colour: b.color.map(|c| c * b.shade[face]),
                    surface: surface::BOX | (index as u32) << 3 | face as u32,
                    light: 1.0,
                };
            }
        }
        if let (Some(spec), Some((o, m))) = (&self.board, &view.board) {
            let d = m * ray;
            if d.z.abs() > 1e-9 {
                let t = -o.z / d.z;
                if t > 0.0 && t < best {
                    let (x, y) = (o.x + t * d.x, o.y + t * d.y);
                    let s = spec.square;
                    let (i, j) = ((x / s).floor() + 1.0, (y / s).floor() + 1.0);
                    let (nx, ny) = (spec.corners[0] as f32 + 1.0, spec.corners[1] as f32 + 1.0);
                    let m = BOARD_MARGIN;
                    if i >= -m && i < nx + m && j >= -m && j < ny + m {
                        let inside = i >= 0.0 && i < nx && j >= 0.0 && j < ny;
                        let dark = inside && (i + j) as i64 % 2 == 0;
                        seen = Sample {
                            colour: if dark { [25.0; 3] } else { [235.0; 3] },
                            surface: surface::BOARD | u32::from(dark),
                            light: 1.0,
                        };
                    }
                }
            }
        }
        seen
    }
}

/// One frame's camera pose: in the world, and in each object's own frame (its
/// position there, and the rotation that takes an optical-frame ray there).
struct View {
    origin: na::Point3<f32>,
    rotation: na::Matrix3<f32>,
    blocks: Vec<(na::Point3<f32>, na::Matrix3<f32>)>,
    board: Option<(na::Point3<f32>, na::Matrix3<f32>)>,
}

/// Where in a pixel its four sub-samples lie: the rotated 2 × 2 grid, so that an
/// edge along a row or a column is covered in quarters, not halves.
const SUBSAMPLES: [(f64, f64); 4] = [
    (-0.375, -0.125),
    (0.125, -0.375),
    (0.375, 0.125),
    (-0.125, 0.375),
];

/// The rays of every pixel centre and of every pixel's 2 × 2 sub-samples, in the
/// optical frame.
pub struct Renderer {
    model: CameraModel,
    centres: Vec<na::Vector3<f32>>,
    subs: Vec<[na::Vector3<f32>; 4]>,
}

impl Renderer {
    /// A renderer for `model` (computes its rays: a few hundred milliseconds at
    /// 640 × 480).
    pub fn new(model: CameraModel) -> Renderer {
        let (w, h) = (model.lens.width, model.lens.height);
        let mut centres = Vec::with_capacity((w * h) as usize);
        let mut subs = Vec::with_capacity((w * h) as usize);
        for v in 0..h {
            for u in 0..w {
                let (u, v) = (f64::from(u), f64::from(v));
                centres.push(model.lens.ray(u, v).cast::<f32>());
                subs.push(SUBSAMPLES.map(|(du, dv)| model.lens.ray(u + du, v + dv).cast::<f32>()));
            }
        }
        Renderer {
            model,
            centres,
            subs,
        }
    }

    /// The camera model.
    pub fn model(&self) -> &CameraModel {
        &self.model
    }

    /// What the camera sees with the body at `body` (world frame) and the chessboard
    /// at `board`: an exact, noise-free image.
    pub fn render(
        &self,
        scene: &Scene,
        body: &na::Isometry3<f64>,
        board: Option<&na::Isometry3<f64>>,
    ) -> Image {
        let camera: na::Isometry3<f32> = (body * self.model.optical_in_body).cast();
        let board: Option<na::Isometry3<f32>> = board.map(|b| b.cast());
        let view = scene.view(&camera, board.as_ref());
        let (w, h) = (
            self.model.lens.width as usize,
            self.model.lens.height as usize,
        );
        let trace = |ray: &na::Vector3<f32>| scene.trace(&view, ray);
        // Pass 1: the centres.
        let mut centre = vec![Sample::BEYOND; w * h];
        rows_in_parallel(&mut centre, w, |v, row| {
            for (u, px) in row.iter_mut().enumerate() {
                *px = trace(&self.centres[v * w + u]);
            }
        });
        // Pass 2: edges, supersampled.
        let mut rgb = vec![0u8; 3 * w * h];
        rows_in_parallel(&mut rgb, 3 * w, |v, row| {
            for u in 0..w {
                let c = centre[v * w + u];
                let edge = [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)]
                    .iter()
                    .any(|(du, dv)| {
                        let (nu, nv) = (u as i64 + du, v as i64 + dv);
                        nu >= 0
                            && nv >= 0
                            && (nu as usize) < w
                            && (nv as usize) < h
                            && centre[nv as usize * w + nu as usize].differs(&c)
                    });
                let value = if edge {
                    let mut sum = [0.0f32; 3];
                    for ray in &self.subs[v * w + u] {
                        let s = trace(ray).colour;
                        for k in 0..3 {
                            sum[k] += s[k];
                        }
                    }
                    sum.map(|s| s / 4.0)
                } else {
                    c.colour
                };
                for k in 0..3 {
                    row[3 * u + k] = to_level(value[k]);
                }
            }
        });
        Image {
            width: self.model.lens.width,
            height: self.model.lens.height,
            rgb,
        }
    }
}

/// The step in the light between neighbouring pixel centres that makes a pixel an
/// edge to supersample (a shadow's sharp edge): a soft edge's fade changes it by
/// far less from one pixel to the next.
const LIGHT_STEP: f32 = 0.02;

/// A brightness as the nearest level in 0–255 (without libm's `roundf`: the
/// baseline x86-64 has no rounding instruction; the cast saturates).
pub(crate) fn to_level(value: f32) -> u8 {
    (value + 0.5) as u8
}

/// What the scenario's camera sees with the robot as the scenario sets it down
/// (its body's true pose after the first millisecond of physics); `None` if the
/// scenario has no camera.
pub fn snapshot(scenario: &Scenario, seed: u64) -> Option<Image> {
    let spec = scenario.camera.as_ref()?;
    let mut sim = crate::sim::Simulation::new(scenario, seed);
    let body = sim.tick().truth.body;
    let board = scenario
        .chessboard
        .as_ref()
        .map(|c| crate::board::BoardMotion::new(c, seed).pose_at(0.0));
    let renderer = Renderer::new(CameraModel::new(spec));
    Some(renderer.render(&Scene::new(scenario), &body, board.as_ref()))
}

/// Runs `work(row index, row)` over `data`'s rows of `row_len`, the rows shared out
/// between the machine's cores in contiguous bands (the result does not depend on
/// how many).
fn rows_in_parallel<T: Send>(
    data: &mut [T],
    row_len: usize,
    work: impl Fn(usize, &mut [T]) + Sync,
) {
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(8);
    let rows = data.len() / row_len.max(1);
    let band = rows.div_ceil(threads).max(1);
    std::thread::scope(|scope| {
        for (b, chunk) in data.chunks_mut(band * row_len).enumerate() {
            let work = &work;
            scope.spawn(move || {
                for (i, row) in chunk.chunks_mut(row_len).enumerate() {
                    work(b * band + i, row);
                }
            });
        }
    });
}

#[cfg(test)]
mod tests;
