// Kept whole (750 lines): one serde type per scenario table with its defaults, the file format's reference beside docs/scenarios.md.
//! Scenario files: the world, the robot's start, the sensors' error models, the
//! links and their faults, in TOML. docs/scenarios.md documents every key, its unit
//! and its default; a key this code does not know, or a value outside its range, is
//! refused with a message that names the key.

use std::path::Path;

use serde::Deserialize;

mod check;
#[cfg(test)]
mod tests;

/// Why a scenario was refused.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("cannot read scenario {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The text is not valid TOML, has an unknown key, or a value of the wrong type
    /// (toml's message names the key and the line).
    #[error("scenario {origin}: {message}")]
    Parse {
        /// The file, or "text".
        origin: String,
        /// What is wrong, and where.
        message: String,
    },
    /// Values outside their allowed ranges: every one of them, in file order.
    #[error("scenario {origin}: {}", list(problems))]
    Invalid {
        /// The file, or "text".
        origin: String,
        /// What is wrong, key by key.
        problems: Vec<Problem>,
    },
}

/// One value outside its allowed range.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Problem {
    /// The key, as a dotted path (`sensors.gyro.noise`, `box[2].size`).
    pub key: String,
    /// The allowed range and the value found.
    pub problem: String,
}

/// `key: problem`, one, or all of them counted and joined by `; `.
fn list(problems: &[Problem]) -> String {
    let each: Vec<String> = problems
        .iter()
        .map(|p| format!("{}: {}", p.key, p.problem))
        .collect();
    match each.len() {
        1 => each[0].clone(),
        n => format!("{n} problems: {}", each.join("; ")),
    }
}

/// A whole scenario. Every section and key is optional; defaults are LittleDog's
/// and the error magnitudes of the HIL issue.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    /// A short name.
    pub name: String,
    /// What the scenario is for.
    pub description: String,
    /// The ground plane.
    pub ground: Ground,
    /// No-step patches painted on the ground (colour only, no geometry).
    pub patch: Vec<Patch>,
    /// Lines painted on the ground.
    pub line: Vec<Line>,
    /// Stretches of the ground lit brighter or darker (shadows).
    pub lighting: Vec<Lighting>,
    /// Segments a course's robot must cross, in order (judged, not drawn).
    pub gate: Vec<Gate>,
    /// Boxes standing on the ground.
    #[serde(rename = "box")]
    pub boxes: Vec<BoxSpec>,
    /// A motion-capture-tracked calibration chessboard.
    pub chessboard: Option<Chessboard>,
    /// The robot's camera, if it has one (`[camera]`; none without the section).
    pub camera: Option<CameraSpec>,
    /// Where a navigation goes, if anywhere (`[goal]`).
    pub goal: Option<Goal>,
    /// Where the robot starts.
    pub robot: RobotStart,
    /// The joint motors.
    pub motors: Motors,
    /// The sensors' error models.
    pub sensors: Sensors,
    /// The robot link.
    pub link: Link,
    /// The motion-capture system.
    pub mocap: Mocap,
}

impl Default for Scenario {
    fn default() -> Self {
        Scenario {
            name: "unnamed".into(),
            description: String::new(),
            ground: Ground::default(),
            patch: Vec::new(),
            line: Vec::new(),
            lighting: Vec::new(),
            gate: Vec::new(),
            boxes: Vec::new(),
            chessboard: None,
            camera: None,
            goal: None,
            robot: RobotStart::default(),
            motors: Motors::default(),
            sensors: Sensors::default(),
            link: Link::default(),
            mocap: Mocap::default(),
        }
    }
}

/// `[ground]`
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Ground {
    /// Coulomb friction coefficient of feet on the ground (and on boxes).
    pub friction: f64,
    /// Colour, RGB.
    pub color: [u8; 3],
    /// A pavement's grain: how far its brightness strays from `color`, a
    /// fraction (0: one even colour).
    pub texture: f64,
    /// The grain's coarsest blotches, m (a finer octave a third of it rides on
    /// them).
    pub texture_scale: f64,
}

impl Default for Ground {
    fn default() -> Self {
        Ground {
            friction: 0.8,
            color: [128, 128, 128],
            texture: 0.0,
            texture_scale: 0.05,
        }
    }
}

/// `[[lighting]]`: a rectangle of the ground, and what is painted on it, lit
/// `gain` times as bright (below 1: a shadow), its edge blurred over `edge`.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Lighting {
    /// Centre on the ground, m.
    pub center: [f64; 2],
    /// Length and width, m.
    pub size: [f64; 2],
    /// Rotation about z, rad.
    #[serde(default)]
    pub yaw: f64,
    /// Brightness, times the ground's elsewhere.
    pub gain: f64,
    /// The width over which the edge fades, m (0: a sharp edge, a cast shadow's).
    #[serde(default)]
    pub edge: f64,
}

/// `[[gate]]`: a segment on the ground the robot's body must cross on a course;
/// the gates are crossed in the order written.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gate {
    /// One end on the ground, m.
    pub a: [f64; 2],
    /// The other end, m.
    pub b: [f64; 2],
}

/// `[[patch]]`: a rectangle painted on the ground, a no-step zone (thesis 5.3).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Patch {
    /// Centre on the ground, m.
    pub center: [f64; 2],
    /// Length and width, m.
    pub size: [f64; 2],
    /// Rotation about z, rad.
    #[serde(default)]
    pub yaw: f64,
    /// Colour, RGB.
    #[serde(default = "red")]
    pub color: [u8; 3],
}

impl Patch {
    /// Its corners on the ground, in order around it, m.
    pub fn corners(&self) -> [[f64; 2]; 4] {
        let (s, c) = self.yaw.sin_cos();
        let [a, b] = [self.size[0] / 2.0, self.size[1] / 2.0];
        [[a, b], [-a, b], [-a, -b], [a, -b]].map(|[x, y]| {
            [
                self.center[0] + c * x - s * y,
                self.center[1] + s * x + c * y,
            ]
        })
    }

    /// How far `point` is from the patch, m (0 inside).
    pub fn distance(&self, point: [f64; 2]) -> f64 {
        let (s, c) = self.yaw.sin_cos();
        let (dx, dy) = (point[0] - self.center[0], point[1] - self.center[1]);
        let u = (c * dx + s * dy).abs() - self.size[0] / 2.0;
        let v = (-s * dx + c * dy).abs() - self.size[1] / 2.0;
        u.max(0.0).hypot(v.max(0.0))
    }
}

/// `[goal]`: where a navigation goes (thesis 5.3), and the area it may walk in.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Goal {
    /// Where the body's centre is to end, m.
    pub position: [f64; 2],
    /// How close it must end, m.
    #[serde(default = "goal_tolerance")]
    pub tolerance: f64,
    /// The rectangle the robot may walk in (and its map covers),
    /// `[[x0, y0], [x1, y1]]`, m.
    pub area: [[f64; 2]; 2],
    /// Whether a path exists on which no foot need step into a patch (the course
    /// generator's ruling; what `navigate eval` expects).
    #[serde(default = "yes")]
    pub path: bool,
}

fn goal_tolerance() -> f64 {
    0.1
}

fn yes() -> bool {
    true
}

fn red() -> [u8; 3] {
    [200, 30, 30]
}

fn black() -> [u8; 3] {
    [20, 20, 20]
}

fn light() -> [u8; 3] {
    [210, 210, 200]
}

/// `[[line]]`: a polyline painted on the ground.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Line {
    /// Vertices on the ground, m; at least two.
    pub points: Vec<[f64; 2]>,
    /// Width, m.
    #[serde(default = "line_width")]
    pub width: f64,
    /// Colour, RGB.
    #[serde(default = "black")]
    pub color: [u8; 3],
}

fn line_width() -> f64 {
    0.02
}

/// `[[box]]`: a box standing on the ground.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxSpec {
    /// Centre of its footprint on the ground, m.
    pub center: [f64; 2],
    /// Length, width, height, m.
    pub size: [f64; 3],
    /// Rotation about z, rad.
    #[serde(default)]
    pub yaw: f64,
    /// Colour, RGB.
    #[serde(default = "light")]
    pub color: [u8; 3],
    /// Fiducial marker ids printed on its faces.
    #[serde(default)]
    pub markers: FaceMarkers,
}

/// `[box.markers]`: a marker id per face, if any (faces in the box's own axes).
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaceMarkers {
    /// The +x face.
    pub front: Option<u32>,
    /// The −x face.
    pub back: Option<u32>,
    /// The +y face.
    pub left: Option<u32>,
    /// The −y face.
    pub right: Option<u32>,
    /// The top face.
    pub top: Option<u32>,
}

/// `[chessboard]`: a flat calibration board tracked by motion capture.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Chessboard {
    /// Inner corners along the board's x and y.
    pub inner_corners: [u32; 2],
    /// Side of one square, m.
    pub square: f64,
    /// Position of the board's origin (its first inner corner), world frame, m.
    pub position: [f64; 3],
    /// Orientation as roll, pitch, yaw (rad, applied z-y-x).
    #[serde(default)]
    pub rpy: [f64; 3],
    /// Its motion-capture body id.
    #[serde(default = "chessboard_id")]
    pub body_id: u16,
    /// Poses it is carried through, in time order (`[[chessboard.waypoint]]`).
    #[serde(default)]
    pub waypoint: Vec<BoardWaypoint>,
    /// A person waving it in front of the camera (`[chessboard.wave]`).
    pub wave: Option<BoardWave>,
}

fn chessboard_id() -> u16 {
    2
}

/// `[[chessboard.waypoint]]`: a pose the board reaches at a time. It moves there
/// smoothly from the previous one (from its resting `position` and `rpy` first) and
/// holds the last.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoardWaypoint {
    /// When it is there, s since the start.
    pub at_s: f64,
    /// Its origin, world frame, m.
    pub position: [f64; 3],
    /// Its orientation, roll-pitch-yaw (rad, z-y-x).
    #[serde(default)]
    pub rpy: [f64; 3],
}

/// `[chessboard.wave]`: the board held still at `views` seeded poses around its
/// resting pose, moved between them, and put back: what a person does for an
/// intrinsic calibration. The poses are spread evenly over the ranges (a Latin
/// hypercube), so every part of the image and every tilt is visited.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BoardWave {
    /// When the first move starts, s.
    pub start_s: f64,
    /// Poses it is held at.
    pub views: u32,
    /// How long it is held still at each, s.
    pub hold_s: f64,
    /// How long each move takes, s.
    pub move_s: f64,
    /// How far its centre moves from the resting pose along the world's x, y, z, m
    /// (either way).
    pub spread: [f64; 3],
    /// How far it tilts about its own x and y axes, through its centre, rad (either
    /// way).
    pub tilt: f64,
}

impl Default for BoardWave {
    fn default() -> Self {
        BoardWave {
            start_s: 1.0,
            views: 24,
            hold_s: 0.5,
            move_s: 0.6,
            spread: [0.08, 0.14, 0.08],
            tilt: 0.5,
        }
    }
}

/// How the frames a camera hands over are stamped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Stamp {
    /// The onboard computer stamps a frame when it arrives (a USB camera).
    Arrival,
    /// The frame carries a stamp of its exposure on the camera's clock, which runs
    /// `device_offset_ms` ahead of the robot's (a Firewire camera).
    Device,
}

/// `[camera]`: the robot's camera, its optics, its mount and its faults. The
/// defaults are the thesis's USB camera (640×480 at 15 fps, 60 ms late, stamped on
/// arrival) on its 14 cm boom above the saddle, looking ahead and down.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraSpec {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Frames a second.
    pub fps: f64,
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point, x, pixels (OpenCV's convention: the first pixel's centre
    /// is 0).
    pub cx: f64,
    /// Principal point, y, pixels.
    pub cy: f64,
    /// OpenCV's distortion `[k1, k2, p1, p2, k3]`.
    pub distortion: [f64; 5],
    /// The `camera_link` frame's origin in the body frame, m.
    pub mount_xyz: [f64; 3],
    /// The `camera_link` frame's orientation in the body, roll-pitch-yaw (rad,
    /// z-y-x; REP-103: x along the optical axis, y left, z up). Positive pitch
    /// looks down.
    pub mount_rpy: [f64; 3],
    /// Exposure to the frame handed to the onboard computer, ms.
    pub latency_ms: f64,
    /// One standard deviation of that latency, ms.
    pub jitter_ms: f64,
    /// How frames are stamped.
    pub stamp: Stamp,
    /// With `stamp = "device"`: the camera's clock less the robot's, ms.
    pub device_offset_ms: f64,
    /// Chance that a frame is a duplicate of an older one, with its old stamp (the
    /// thesis's driver bug).
    pub stale_probability: f64,
    /// The oldest such a duplicate is, ms.
    pub stale_max_ms: f64,
    /// Chance that a frame never arrives.
    pub drop_probability: f64,
    /// Pixel noise, one standard deviation, 8-bit levels.
    pub noise_sigma: f64,
    /// Slow seeded changes of brightness over the image and in time (shadows,
    /// clouds, auto exposure), as a fraction of the level.
    pub brightness_variation: f64,
    /// Slow seeded changes of each channel's gain (white balance), a fraction.
    pub white_balance_variation: f64,
}

impl Default for CameraSpec {
    fn default() -> Self {
        CameraSpec {
            width: 640,
            height: 480,
            fps: 15.0,
            fx: 550.0,
            fy: 550.0,
            cx: 319.5,
            cy: 239.5,
            distortion: [-0.12, 0.03, 0.0, 0.0, 0.0],
            mount_xyz: [0.0, 0.0, 0.14],
            mount_rpy: [0.0, 0.45, 0.0],
            latency_ms: 60.0,
            jitter_ms: 2.0,
            stamp: Stamp::Arrival,
            device_offset_ms: 0.0,
            stale_probability: 0.0,
            stale_max_ms: 1000.0,
            drop_probability: 0.0,
            noise_sigma: 2.0,
            brightness_variation: 0.1,
            white_balance_variation: 0.03,
        }
    }
}

/// `[robot]`
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotStart {
    /// Start position on the ground, m.
    pub start: [f64; 2],
    /// Start heading, rad.
    pub yaw: f64,
    /// Start joint angles, rad, wire order (FL, FR, HL, HR × roll, pitch, knee).
    pub joint_angles: [f64; 12],
}

impl Default for RobotStart {
    fn default() -> Self {
        RobotStart {
            start: [0.0, 0.0],
            yaw: 0.0,
            joint_angles: crate::physics::STAND_ANGLES,
        }
    }
}

/// `[motors]`
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Motors {
    /// Largest torque a joint motor delivers, N·m.
    pub torque_limit: f64,
    /// Rotor inertia reflected to each joint, kg·m².
    pub armature: f64,
}

impl Default for Motors {
    fn default() -> Self {
        Motors {
            torque_limit: 1.5,
            armature: 3e-4,
        }
    }
}

/// `[sensors]`: the error models.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Sensors {
    /// Motor-side joint encoders.
    pub encoder: Encoder,
    /// The IMU's gyro.
    pub gyro: Gyro,
    /// The IMU's accelerometer.
    pub accelerometer: Accelerometer,
    /// The on-robot attitude filter's orientation.
    pub attitude: Attitude,
    /// The single-axis foot force sensors.
    pub foot_force: FootForce,
    /// The IR proximity sensor.
    pub ir: Ir,
    /// The battery.
    pub battery: Battery,
}

/// `[sensors.encoder]`
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Encoder {
    /// Resolution at the joint, degrees.
    pub resolution_deg: f64,
    /// Per-joint gear backlash is drawn per seed uniformly in this range, degrees.
    pub backlash_deg: [f64; 2],
    /// Probability per joint per 1 ms tick that the encoder misses a count.
    pub missed_count_rate: f64,
}

impl Default for Encoder {
    fn default() -> Self {
        Encoder {
            resolution_deg: 0.01,
            backlash_deg: [1.0, 3.0],
            missed_count_rate: 1e-5,
        }
    }
}

/// `[sensors.gyro]`
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Gyro {
    /// White noise per 100 Hz sample, rad/s.
    pub noise: f64,
    /// Initial bias drawn per axis uniformly in ±this, rad/s.
    pub bias: f64,
    /// Bias random walk, rad/s/√s.
    pub random_walk: f64,
}

impl Default for Gyro {
    fn default() -> Self {
        Gyro {
            noise: 0.005,
            bias: 0.01,
            random_walk: 1e-4,
        }
    }
}

/// `[sensors.accelerometer]`
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Accelerometer {
    /// White noise per sample, m/s².
    pub noise: f64,
    /// Bias drawn per axis uniformly in ±this, m/s².
    pub bias: f64,
}

impl Default for Accelerometer {
    fn default() -> Self {
        Accelerometer {
            noise: 0.03,
            bias: 0.05,
        }
    }
}

/// `[sensors.attitude]`
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Attitude {
    /// Yaw drift of the on-robot filter, degrees per minute (sign drawn per seed).
    pub yaw_drift_deg_per_min: f64,
    /// Roll and pitch noise per sample, degrees.
    pub tilt_noise_deg: f64,
}

impl Default for Attitude {
    fn default() -> Self {
        Attitude {
            yaw_drift_deg_per_min: 1.0,
            tilt_noise_deg: 0.1,
        }
    }
}

/// `[sensors.foot_force]`
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FootForce {
    /// White noise per sample, as a fraction of the robot's weight.
    pub noise_fraction_of_weight: f64,
    /// Offset drift rate, N/min (sign drawn per foot and seed).
    pub drift_n_per_min: f64,
}

impl Default for FootForce {
    fn default() -> Self {
        FootForce {
            noise_fraction_of_weight: 0.1,
            drift_n_per_min: 5.0,
        }
    }
}

/// `[sensors.ir]`
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Ir {
    /// Beyond this the sensor reports nothing, m.
    pub max_range: f64,
    /// Range noise per sample, m.
    pub noise: f64,
}

impl Default for Ir {
    fn default() -> Self {
        Ir {
            max_range: 0.5,
            noise: 0.005,
        }
    }
}

/// `[sensors.battery]`
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Battery {
    /// Voltage when full, V.
    pub full_voltage: f64,
    /// Voltage when empty, V.
    pub empty_voltage: f64,
    /// Energy when full, W·h.
    pub capacity_wh: f64,
    /// Power drawn by the electronics, W.
    pub idle_power_w: f64,
}

impl Default for Battery {
    fn default() -> Self {
        Battery {
            full_voltage: 8.4,
            empty_voltage: 6.6,
            capacity_wh: 15.0,
            idle_power_w: 8.0,
        }
    }
}

/// `[link]`: the robot link.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Link {
    /// Without a valid command for this long, the robot goes to its limp-safe crouch, ms.
    pub watchdog_ms: f64,
    /// Faults on commands, onboard → robot.
    pub to_robot: LinkFaults,
    /// Faults on states, robot → onboard.
    pub from_robot: LinkFaults,
}

impl Default for Link {
    fn default() -> Self {
        Link {
            watchdog_ms: 100.0,
            to_robot: LinkFaults::default(),
            from_robot: LinkFaults::default(),
        }
    }
}

/// `[link.to_robot]`, `[link.from_robot]`: seeded faults of one direction.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkFaults {
    /// Probability that a datagram is lost.
    pub loss: f64,
    /// Fixed delay, ms.
    pub delay_ms: f64,
    /// Extra delay drawn uniformly in [0, jitter], ms.
    pub jitter_ms: f64,
    /// Probability that a datagram is sent twice.
    pub duplicate: f64,
    /// Probability that a datagram is held back behind the next one.
    pub reorder: f64,
    /// Probability that one byte of a datagram is changed.
    pub corrupt: f64,
}

/// `[mocap]`: the motion-capture system.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Mocap {
    /// Frame rate, Hz.
    pub rate_hz: f64,
    /// Position noise per frame and axis, m.
    pub position_noise: f64,
    /// Orientation noise per frame and axis, degrees.
    pub angle_noise_deg: f64,
    /// Probability that a body is missing from a frame.
    pub dropout: f64,
    /// The robot body's id.
    pub robot_body_id: u16,
}

impl Default for Mocap {
    fn default() -> Self {
        Mocap {
            rate_hz: 120.0,
            position_noise: 0.0005,
            angle_noise_deg: 0.1,
            dropout: 0.01,
            robot_body_id: 1,
        }
    }
}

impl Scenario {
    /// The course painted on the ground (its lines, gates, patches and goal), if
    /// it has one: what the HIL records for a run on it to be judged against.
    pub fn course(&self) -> Option<untether_recording::messages::Course> {
        use untether_recording::messages::{Course, Gate, Goal, NoStep, PaintedLine};
        let bare = self.line.is_empty()
            && self.gate.is_empty()
            && self.patch.is_empty()
            && self.goal.is_none();
        (!bare).then(|| Course {
            lines: self
                .line
                .iter()
                .map(|l| PaintedLine {
                    points: l.points.clone(),
                    width: l.width,
                })
                .collect(),
            gates: self.gate.iter().map(|g| Gate { a: g.a, b: g.b }).collect(),
            patches: self
                .patch
                .iter()
                .map(|p| NoStep {
                    corners: p.corners(),
                })
                .collect(),
            goal: self.goal.as_ref().map(|g| Goal {
                position: g.position,
                tolerance: g.tolerance,
                area: g.area,
                path: g.path,
            }),
        })
    }

    /// Reads and checks a scenario file.
    pub fn load(path: &Path) -> Result<Scenario, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Read {
            path: path.display().to_string(),
            source,
        })?;
        Scenario::parse(&text, &path.display().to_string())
    }

    /// Parses and checks scenario text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Scenario, ScenarioError> {
        let scenario: Scenario = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            origin: origin.into(),
            message: e.to_string().trim_end().to_string(),
        })?;
        scenario
            .validate()
            .map_err(|problems| ScenarioError::Invalid {
                origin: origin.into(),
                problems,
            })?;
        Ok(scenario)
    }
}
