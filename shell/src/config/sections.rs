//! The configuration's tables: each as the code uses it, with its defaults, and the
//! partial tables as a file may write them.

use serde::Deserialize;
use untether_core::gait::GaitParams;
use untether_core::odometry::{ESTIMATORS, FusedParams};
use untether_core::protocol::PdGains;
use untether_core::safety::SafetyLimits;

/// PD gains as the file spells them.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gains {
    /// N·m/rad.
    pub kp: f64,
    /// N·m·s/rad.
    pub kd: f64,
}

impl Gains {
    /// As the wire carries them.
    pub fn wire(&self) -> PdGains {
        PdGains {
            kp: self.kp as f32,
            kd: self.kd as f32,
        }
    }
}

/// `[gains]`
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GainSet {
    /// While standing, swaying, wiggling.
    pub stand: Gains,
    /// While walking.
    pub walk: Gains,
    /// While crouching or stopped.
    pub crouch: Gains,
}

impl Default for GainSet {
    fn default() -> Self {
        GainSet {
            stand: Gains { kp: 20.0, kd: 0.1 },
            walk: Gains { kp: 20.0, kd: 0.1 },
            crouch: Gains { kp: 15.0, kd: 0.1 },
        }
    }
}

/// `[crawl]`, `[trot]`: gait parameters (core `GaitParams`, steering excluded);
/// each key is optional and defaults to the core's parameters for that gait.
#[derive(Clone, Debug, PartialEq)]
pub struct Gait {
    /// m per cycle.
    pub step_length: f64,
    /// m.
    pub step_height: f64,
    /// s per cycle.
    pub period: f64,
    /// m.
    pub body_height: f64,
    /// rad per cycle at steering ±1.
    pub max_turn: f64,
    /// Fraction of its quarter (crawl) or half (trot) a foot is in the air.
    pub swing_fraction: f64,
    /// m.
    pub stance_half_width: f64,
}

/// A gait table as written: any subset of the keys.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct GaitSection {
    step_length: Option<f64>,
    step_height: Option<f64>,
    period: Option<f64>,
    body_height: Option<f64>,
    max_turn: Option<f64>,
    swing_fraction: Option<f64>,
    stance_half_width: Option<f64>,
}

impl GaitSection {
    pub(super) fn over(&self, base: GaitParams) -> Gait {
        let d = Gait::from_params(base);
        Gait {
            step_length: self.step_length.unwrap_or(d.step_length),
            step_height: self.step_height.unwrap_or(d.step_height),
            period: self.period.unwrap_or(d.period),
            body_height: self.body_height.unwrap_or(d.body_height),
            max_turn: self.max_turn.unwrap_or(d.max_turn),
            swing_fraction: self.swing_fraction.unwrap_or(d.swing_fraction),
            stance_half_width: self.stance_half_width.unwrap_or(d.stance_half_width),
        }
    }
}

/// An exercise table as written.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ExerciseSection {
    amplitude: Option<f64>,
    period: Option<f64>,
}

impl ExerciseSection {
    pub(super) fn over(&self, base: Exercise) -> Exercise {
        Exercise {
            amplitude: self.amplitude.unwrap_or(base.amplitude),
            period: self.period.unwrap_or(base.period),
        }
    }
}

/// The file as written: every table optional.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(super) struct ConfigFile {
    pub(super) gains: GainSet,
    pub(super) crawl: GaitSection,
    pub(super) trot: GaitSection,
    pub(super) sway: ExerciseSection,
    pub(super) wiggle: ExerciseSection,
    pub(super) safety: Safety,
    pub(super) link: Link,
    pub(super) operator: Operator,
    pub(super) odometry: Odometry,
    pub(super) camera: Camera,
    pub(super) map: Map,
}

impl Gait {
    pub(super) fn from_params(p: GaitParams) -> Gait {
        Gait {
            step_length: p.step_length,
            step_height: p.step_height,
            period: p.period,
            body_height: p.body_height,
            max_turn: p.max_turn,
            swing_fraction: p.swing_fraction,
            stance_half_width: p.stance_half_width,
        }
    }

    /// The core's parameters with this steering.
    pub fn params(&self, steering: f64) -> GaitParams {
        GaitParams {
            step_length: self.step_length,
            step_height: self.step_height,
            period: self.period,
            body_height: self.body_height,
            steering,
            max_turn: self.max_turn,
            swing_fraction: self.swing_fraction,
            stance_half_width: self.stance_half_width,
        }
    }
}

/// `[sway]`, `[wiggle]`: the planted-feet exercises.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Exercise {
    /// Sway: metres of body travel; wiggle: a scale in (0, 1].
    pub amplitude: f64,
    /// s per cycle.
    pub period: f64,
}

/// `[safety]`
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Safety {
    /// Fastest a commanded joint target may move, rad/s.
    pub max_joint_velocity: f64,
    /// Body tilt beyond which the robot has fallen, rad.
    pub fall_tilt: f64,
    /// Joint speed on the way to the crouch, rad/s.
    pub stop_joint_velocity: f64,
}

impl Default for Safety {
    fn default() -> Self {
        let d = SafetyLimits::default();
        Safety {
            max_joint_velocity: d.max_joint_velocity,
            fall_tilt: d.fall_tilt,
            stop_joint_velocity: d.stop_joint_velocity,
        }
    }
}

/// `[link]`
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Link {
    /// How long the version handshake may take, s.
    pub handshake_timeout: f64,
}

impl Default for Link {
    fn default() -> Self {
        Link {
            handshake_timeout: 5.0,
        }
    }
}

/// `[operator]`
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Operator {
    /// UDP port operator messages arrive on (0: any free port).
    pub port: u16,
    /// The address the operator port listens on: loopback (this computer only) by
    /// default; `0.0.0.0` or an interface's address for a console elsewhere. The
    /// operator link is not authenticated yet: anyone who reaches the port can
    /// command the robot.
    pub address: std::net::IpAddr,
}

impl Default for Operator {
    fn default() -> Self {
        Operator {
            port: 7800,
            address: std::net::IpAddr::from([127, 0, 0, 1]),
        }
    }
}

/// `[camera]`: the onboard camera (docs/calibration.md): where its frames come
/// from, its three calibrations' files, and how often a frame is recorded.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Camera {
    /// The frame source (`tcp:HOST:PORT`, `v4l2:N`, `/dev/videoN`, a folder, a
    /// video file; `--camera` overrides); none: no camera.
    pub source: Option<String>,
    /// The intrinsic calibration (`untether calibrate intrinsics`). A relative path
    /// of a configuration file is relative to the file's folder, as are the two
    /// below.
    pub intrinsics: Option<std::path::PathBuf>,
    /// The extrinsic calibration (`untether calibrate extrinsics`).
    pub extrinsics: Option<std::path::PathBuf>,
    /// The latency calibration (`untether calibrate latency`); without it frames
    /// are taken for exposed when they arrive.
    pub latency: Option<std::path::PathBuf>,
    /// Frames recorded a second (`/camera/image`); 0 records none (every frame's
    /// pairing is still recorded).
    pub record_hz: f64,
    /// The recorded images' JPEG quality, 1–100.
    pub jpeg_quality: f64,
    /// The band a line-follow reads the line in: its middle row, a fraction of the
    /// image's height from the top. Low in the image, the ground nearest the
    /// body: a curve tighter than the view's reach stays in sight.
    pub line_band: f64,
}

impl Default for Camera {
    fn default() -> Self {
        Camera {
            source: None,
            intrinsics: None,
            extrinsics: None,
            latency: None,
            record_hz: 1.0,
            jpeg_quality: 80.0,
            line_band: 0.8,
        }
    }
}

/// `[map]`: the ground map the camera draws (thesis 5.3), for the footstep
/// planner: where, how finely, how far it sees and forgets, how it tells a
/// no-step patch.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Map {
    /// The rectangle the robot may walk in, which the map covers,
    /// `[[x0, y0], [x1, y1]]` in the estimate's world (the start at the origin,
    /// facing +x), m; none: no map.
    pub area: Option<[[f64; 2]; 2]>,
    /// A cell's side, m.
    pub cell: f64,
    /// How far from the camera the ground is mapped, m.
    pub range: f64,
    /// The time over which a cell's confidence falls to 1/e, s.
    pub fade_s: f64,
    /// The chromaticity distance from the ground's beyond which a cell is a
    /// no-step patch.
    pub chroma: f64,
    /// Maps recorded a second (`/map`); 0: none.
    pub record_hz: f64,
}

impl Default for Map {
    fn default() -> Self {
        let p = crate::mapping::MapParams::default();
        Map {
            area: None,
            cell: 0.02,
            range: 1.5,
            fade_s: p.fade_s,
            chroma: f64::from(p.chroma),
            record_hz: 1.0,
        }
    }
}

impl Map {
    /// The map's grid over its area, if it has one (the area checked).
    pub fn grid(&self) -> Option<crate::mapping::Grid> {
        let [[x0, y0], [x1, y1]] = self.area?;
        let columns = ((x1 - x0) / self.cell).ceil() as usize;
        let rows = ((y1 - y0) / self.cell).ceil() as usize;
        crate::mapping::Grid::new([x0, y0], self.cell, columns, rows).ok()
    }

    /// How the map weighs, forgets and tells patches.
    pub fn params(&self) -> crate::mapping::MapParams {
        crate::mapping::MapParams {
            fade_s: self.fade_s,
            chroma: self.chroma as f32,
            ..crate::mapping::MapParams::default()
        }
    }
}

/// `[odometry]`: the live estimator's figures for this robot, and the estimators
/// recorded beside it.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Odometry {
    /// The gears' backlash, the whole dead band, degrees (LittleDog's are 1–3°).
    pub backlash_deg: f64,
    /// The estimators run on the recorder's thread and recorded beside the live
    /// fused one (of `naive`, `rolling`, `kinodynamic`, `kinodynamic_euler`).
    pub recorded: Vec<String>,
}

impl Default for Odometry {
    fn default() -> Self {
        Odometry {
            backlash_deg: 2.0,
            recorded: Vec::new(),
        }
    }
}

impl Odometry {
    /// The range `backlash_deg` must lie in, degrees (the configuration's and
    /// `untether odometry eval --backlash-deg`'s).
    pub const BACKLASH_DEG: [f64; 2] = [0.0, 10.0];

    /// The estimators `recorded` may name: all but the live fused one.
    pub const RECORDABLE: [&'static str; 4] =
        [ESTIMATORS[0], ESTIMATORS[1], ESTIMATORS[2], ESTIMATORS[3]];

    /// The fused filter's noise model with this robot's backlash.
    pub fn fused(&self) -> FusedParams {
        fused_with_backlash(self.backlash_deg)
    }

    /// The estimators `recorded` names, in [`ESTIMATORS`] order.
    pub fn recorded_names(&self) -> Vec<&'static str> {
        ESTIMATORS
            .iter()
            .copied()
            .filter(|n| self.recorded.iter().any(|r| r == n))
            .collect()
    }
}

/// The fused filter's noise model for gears of `backlash_deg` (the whole dead band).
pub fn fused_with_backlash(backlash_deg: f64) -> FusedParams {
    FusedParams {
        backlash_half_band: (backlash_deg / 2.0).to_radians(),
        ..FusedParams::LITTLEDOG
    }
}
