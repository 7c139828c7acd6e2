//! untether's own recorded messages: what neither the wire protocol nor Foxglove
//! defines. The wire messages themselves are recorded as `untether-core` defines them.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use untether_core::protocol::{Behaviour, BehaviourKind, Refusal, Status};

/// The controller's view of one tick: behaviour, stance set and gait phase
/// (odometry replays it).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ControllerTick {
    /// Controller clock (ticks × 10 ms), µs.
    pub time_us: u64,
    /// `robot_time` of the state the tick answered, µs.
    pub robot_time: u64,
    /// The behaviour running.
    pub behaviour: BehaviourKind,
    /// Feet planted, FL FR HL HR (all four unless walking).
    pub stance: [bool; 4],
    /// Gait phase in [0, 1) while walking.
    pub phase: Option<untether_core::Real>,
    /// Gait cycles completed while walking.
    pub cycle: Option<u64>,
    /// Whether a fall is latched.
    pub fallen: bool,
    /// Why the safety check refused this tick's own targets.
    pub rejected: Option<String>,
    /// Why the controller changed what it does by itself this tick.
    pub event: Option<String>,
    /// Whether a command was sent (none before a posture is measured, while an
    /// estop is latched, or when a refused tick had no good command to hold).
    pub commanded: bool,
}

/// One operator datagram and the status it was answered with.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct OperatorExchange {
    /// The operator's address.
    pub from: String,
    /// The request's id (0 if it could not be read).
    pub request_id: u32,
    /// The behaviour asked for; null for a status query or a refused datagram.
    pub behaviour: Option<Behaviour>,
    /// Why the datagram was refused before reaching the controller.
    pub refused: Option<Refusal>,
    /// The reply.
    pub reply: Status,
}

/// What became of one camera frame on the onboard computer: its stamps, and the
/// body pose of its exposure it was paired with, or why it was not.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct CameraFrame {
    /// The camera's frame counter.
    pub sequence: u32,
    /// The onboard clock when it arrived, µs.
    pub arrival_us: u64,
    /// The camera's own stamp of its exposure, µs, if it gives one.
    pub device_stamp_us: Option<u64>,
    /// Its exposure on the onboard clock (its stamp less the calibrated lag), µs.
    pub exposure_us: u64,
    /// `posed`, `stale` (left out) or `unposed` (no pose for its exposure).
    pub outcome: String,
    /// Why it was left out or unposed.
    pub why: Option<String>,
    /// The body's pose in the world at the exposure, if posed.
    pub body: Option<crate::foxglove::Pose>,
    /// The camera's optical frame in the world then, if posed and the mount is known.
    pub camera: Option<crate::foxglove::Pose>,
    /// What the line detector saw in it, if posed and a line is watched for.
    pub line: Option<LineSeen>,
}

/// What the line detector saw in one frame's band.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct LineSeen {
    /// How many lines the band held.
    pub lines: usize,
    /// The intensity a line's pixel reached, the band's rows' mean.
    pub threshold: f64,
    /// The line followed, if one is seen: where it crosses the band's middle row
    /// from the image's centre column, pixels (positive: right).
    pub offset_px: Option<f64>,
    /// Its slant: pixels right per pixel down.
    pub slant: Option<f64>,
    /// The band's rows it crosses.
    pub rows: Option<usize>,
    /// Where it lies on the ground, `[near, far]` world `[x, y]`, m, if cast.
    pub ground: Option<[[f64; 2]; 2]>,
    /// Whether the path took it (null if not cast; false: refused, far from the
    /// path's end or on the line walked).
    pub taken: Option<bool>,
}

/// One foot's ground truth.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct FootTruth {
    /// Whether the foot touches the ground.
    pub contact: bool,
    /// The foot sphere's centre, m.
    pub center: [f64; 3],
    /// Horizontal speed of the contact point while in contact, m/s.
    pub slip: f64,
}

/// The truth of one camera exposure in the HIL: what the frame stream never carries.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct CameraTruth {
    /// The exposure's frame counter.
    pub sequence: u32,
    /// When it was exposed, simulated µs.
    pub exposure_us: u64,
    /// The same instant on the robot's clock (`State::robot_time`'s), µs.
    pub exposure_robot_time: u64,
    /// The camera's optical frame (z forward, x right, y down) in the world: position, m.
    pub position: [f64; 3],
    /// Its orientation, quaternion `[w, x, y, z]`.
    pub orientation: [f64; 4],
    /// When a frame went out for it, simulated µs; null if it was dropped.
    pub delivered_us: Option<u64>,
    /// The older frame that went out in its place (a stale duplicate), if any.
    pub replaced_by: Option<u32>,
}

/// A course painted on the HIL's ground (its scenario's `[[line]]`s, `[[gate]]`s,
/// `[[patch]]`es and `[goal]`), recorded once at the start: what a run on it is
/// judged against.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Course {
    /// The painted lines.
    pub lines: Vec<PaintedLine>,
    /// The gates, in the order the body must cross them.
    pub gates: Vec<Gate>,
    /// The no-step patches.
    #[serde(default)]
    pub patches: Vec<NoStep>,
    /// Where a navigation goes, if the course has a goal.
    #[serde(default)]
    pub goal: Option<Goal>,
}

/// A no-step patch on the ground: a rectangle.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct NoStep {
    /// Its corners in order around it (world x, y), m.
    pub corners: [[f64; 2]; 4],
}

/// A course's goal (its scenario's `[goal]`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Goal {
    /// Where the body's centre is to end (world x, y), m.
    pub position: [f64; 2],
    /// How close it must end, m.
    pub tolerance: f64,
    /// The rectangle the robot may walk in, `[[x0, y0], [x1, y1]]`, m.
    pub area: [[f64; 2]; 2],
    /// Whether the course has a path to the goal that no foot need step into a
    /// patch on (the course generator's ruling).
    pub path: bool,
}

/// A polyline painted on the ground.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PaintedLine {
    /// Its vertices on the ground (world x, y), m.
    pub points: Vec<[f64; 2]>,
    /// Its width, m.
    pub width: f64,
}

/// A segment on the ground the body's centre must cross.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Gate {
    /// One end (world x, y), m.
    pub a: [f64; 2],
    /// The other end, m.
    pub b: [f64; 2],
}

/// The HIL's ground truth at the end of a 10 ms tick: what the robot link never
/// carries. World frame: x ahead at start, z up.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Truth {
    /// Simulated time, µs.
    pub time_us: u64,
    /// `robot_time` of this tick's state, µs.
    pub robot_time: u64,
    /// `sequence` of this tick's state.
    pub state_sequence: u32,
    /// Body centre, m.
    pub position: [f64; 3],
    /// Quaternion w x y z, body to world.
    pub orientation: [f64; 4],
    /// Body velocity, m/s.
    pub linear_velocity: [f64; 3],
    /// Body rate, world frame, rad/s.
    pub angular_velocity: [f64; 3],
    /// True joint angles, rad.
    pub joint_angles: [f64; 12],
    /// FL FR HL HR.
    pub feet: [FootTruth; 4],
    /// Fault bits of this tick's state.
    pub faults: u32,
}
