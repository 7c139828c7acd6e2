//! The messages of the whole system, defined once.
//!
//! Every message is a plain `Copy` value whose payload is its postcard encoding
//! (docs/protocol.md gives the byte layout). Physical quantities travel as `f32` in
//! SI units whatever the core's [`crate::Real`] is; timestamps are `u64` µs. Joint
//! arrays are leg-major in the order FL, FR, HL, HR and, per leg, hip roll, hip
//! pitch, knee ([`crate::kinematics::Leg`], [`crate::kinematics::Joint`]).

use serde::{Deserialize, Serialize};

/// Joints on the robot.
pub const JOINTS: usize = 12;
/// Legs on the robot.
pub const LEGS: usize = 4;

/// The message kinds, as the frame header's kind byte carries them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Kind {
    /// [`Hello`]: version handshake.
    Hello = 0x01,
    /// [`Command`]: onboard computer → robot.
    Command = 0x02,
    /// [`State`]: robot → onboard computer.
    State = 0x03,
    /// [`MocapFrame`]: motion capture → anyone.
    Mocap = 0x04,
    /// [`Estop`]: stop now.
    Estop = 0x05,
    /// [`Release`]: release a latched emergency stop.
    Release = 0x06,
    /// [`BehaviourRequest`]: operator → onboard computer.
    Behaviour = 0x10,
    /// [`StatusQuery`]: operator → onboard computer.
    StatusQuery = 0x11,
    /// [`Status`]: onboard computer → operator.
    Status = 0x12,
}

impl Kind {
    /// Every kind, in code order.
    pub const ALL: [Kind; 9] = [
        Kind::Hello,
        Kind::Command,
        Kind::State,
        Kind::Mocap,
        Kind::Estop,
        Kind::Release,
        Kind::Behaviour,
        Kind::StatusQuery,
        Kind::Status,
    ];

    /// The kind with this code, if there is one.
    pub fn from_code(code: u8) -> Option<Kind> {
        Kind::ALL.into_iter().find(|k| *k as u8 == code)
    }
}

/// Who is speaking in a [`Hello`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub enum Peer {
    /// The onboard computer (`untether`).
    Onboard,
    /// The robot's low-level computer, or the HIL standing in for it.
    Robot,
    /// An operator console (`untether ctl`).
    Operator,
    /// A motion-capture server.
    Mocap,
}

/// Version handshake, sent first by the onboard computer and answered by the robot.
///
/// Its layout is the same in every protocol version, so a peer of another version
/// can still read it and report the mismatch (docs/protocol.md, "Versions").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct Hello {
    /// The protocol version the sender speaks.
    pub protocol_version: u8,
    /// Who the sender is.
    pub peer: Peer,
    /// A number the sender draws at start, so a peer notices a restart.
    pub session: u32,
}

/// PD gains of one joint's position loop on the robot.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct PdGains {
    /// Proportional gain, N·m/rad.
    pub kp: f32,
    /// Derivative gain, N·m·s/rad.
    pub kd: f32,
}

/// Joint position targets for the robot's 1 kHz PD loops (onboard → robot, 100 Hz).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct Command {
    /// Increases by one per command; the robot echoes it in [`State::command_echo`].
    pub sequence: u32,
    /// The sender's clock when sent, µs.
    pub sent_at: u64,
    /// Joint position targets, rad.
    pub targets: [f32; JOINTS],
    /// Per-joint PD gains.
    pub gains: [PdGains; JOINTS],
}

/// Fault flags in [`State::faults`] and [`Status::faults`]: a bit set.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct Faults(pub u32);

impl Faults {
    /// No fault.
    pub const NONE: Faults = Faults(0);
    /// The watchdog fired: no valid command arrived in time.
    pub const WATCHDOG: Faults = Faults(1 << 0);
    /// The last command was rejected (outside joint limits).
    pub const COMMAND_REJECTED: Faults = Faults(1 << 1);
    /// The robot is in its limp-safe crouch.
    pub const LIMP: Faults = Faults(1 << 2);
    /// The battery is below its safe voltage.
    pub const LOW_BATTERY: Faults = Faults(1 << 3);
    /// A motor is at its torque limit or overheating.
    pub const MOTOR: Faults = Faults(1 << 4);
    /// A sensor (encoder, IMU, force) reported an error.
    pub const SENSOR: Faults = Faults(1 << 5);
    /// An emergency stop is latched.
    pub const ESTOP: Faults = Faults(1 << 6);

    /// True if every flag of `other` is set.
    pub const fn contains(self, other: Faults) -> bool {
        self.0 & other.0 == other.0
    }

    /// Both sets of flags.
    pub const fn union(self, other: Faults) -> Faults {
        Faults(self.0 | other.0)
    }
}

/// The robot's sensors and status (robot → onboard, 100 Hz).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct State {
    /// The robot's own clock when sampled, µs.
    pub robot_time: u64,
    /// Increases by one per state message.
    pub sequence: u32,
    /// [`Command::sequence`] of the last command applied.
    pub command_echo: u32,
    /// Joint angles from the motor-side encoders, rad.
    pub joint_angles: [f32; JOINTS],
    /// Body orientation from the robot's attitude filter, quaternion `[w, x, y, z]`,
    /// body → world.
    pub orientation: [f32; 4],
    /// Gyro: body angular rate in the body frame, rad/s.
    pub angular_rate: [f32; 3],
    /// Accelerometer: specific force in the body frame, m/s² (reads +g up at rest).
    pub linear_acceleration: [f32; 3],
    /// Single-axis foot force sensors along the lower legs, N, in [`Leg`] order.
    ///
    /// [`Leg`]: crate::kinematics::Leg
    pub foot_forces: [f32; LEGS],
    /// IR proximity: distance to the nearest obstacle ahead, m; `None` if nothing is
    /// within range.
    pub ir_range: Option<f32>,
    /// Battery voltage, V.
    pub battery_voltage: f32,
    /// Faults the robot reports.
    pub faults: Faults,
}

/// One rigid body's pose from motion capture (120 Hz).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct MocapFrame {
    /// The motion-capture clock when captured, µs.
    pub timestamp: u64,
    /// The capture system's frame counter.
    pub frame_number: u32,
    /// Which tracked body (the robot, the calibration board, ...).
    pub body_id: u16,
    /// Position in the world frame, m.
    pub position: [f32; 3],
    /// Orientation, quaternion `[w, x, y, z]`, body → world.
    pub orientation: [f32; 4],
}

/// Stop now: the robot goes to its limp-safe crouch and latches [`Faults::ESTOP`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct Estop {
    /// The sender's clock when sent, µs.
    pub sent_at: u64,
    /// Who sent it.
    pub source: Peer,
}

/// Release a latched emergency stop, and clear a latched fall once the robot is
/// upright: the deliberate act that lets a stopped robot be commanded again
/// (operator → onboard, onboard → robot). Nothing moves until a behaviour is then
/// requested.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct Release {
    /// The sender's clock when sent, µs.
    pub sent_at: u64,
    /// Who sent it.
    pub source: Peer,
}

/// The gaits `walk` can use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub enum Gait {
    /// Statically stable crawl: one foot in flight at a time.
    Crawl,
    /// Trot: diagonal pairs.
    Trot,
}

/// Parameters of `walk`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct Walk {
    /// Which gait.
    pub gait: Gait,
    /// Forward speed, m/s.
    pub speed: f32,
    /// Steering in [-1, 1]: positive turns left.
    pub steering: f32,
}

/// Parameters of the planted-feet exercises `sway` and `wiggle`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct Exercise {
    /// Amplitude: metres of body travel for `sway`, a scale in (0, 1] for `wiggle`.
    pub amplitude: f32,
    /// Period of one cycle, s.
    pub period: f32,
}

/// A behaviour and its parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub enum Behaviour {
    /// Stand at the configured body height.
    Stand,
    /// Walk with a gait.
    Walk(Walk),
    /// Sway side to side with the feet planted (latency calibration, thesis 5.2.3).
    Sway(Exercise),
    /// Move the body through roll, pitch, yaw and height with the feet planted
    /// (extrinsic calibration, thesis 5.2.2).
    Wiggle(Exercise),
    /// Lower the body to the safe crouch and stay there.
    Crouch,
    /// Stop whatever runs and go to the safe crouch.
    Stop,
    /// Walk along the painted line the camera sees (the Mobot race, thesis 3.3):
    /// the walk's steering comes from the line, not from the request.
    LineFollow(Walk),
    /// Crawl to a goal across the no-step patches the camera maps, on footholds
    /// a footstep planner chooses (thesis 5.3).
    Navigate(Goal),
}

/// Where a navigation goes, and what it takes for the body's pose.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct Goal {
    /// The goal in the estimate's world (the start at the origin, facing +x), m.
    pub x: f32,
    /// m.
    pub y: f32,
    /// The pose the camera's frames are placed with.
    pub pose: PoseSource,
}

/// Which pose the camera's frames are placed with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub enum PoseSource {
    /// The fused odometry's estimate: the robot alone.
    Odometry,
    /// Motion capture's, where the lab has it.
    Mocap,
}

/// Which behaviour runs, without parameters (for status replies).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub enum BehaviourKind {
    /// Nothing has run yet.
    Idle,
    /// `stand`.
    Stand,
    /// `walk`.
    Walk,
    /// `sway`.
    Sway,
    /// `wiggle`.
    Wiggle,
    /// `crouch`.
    Crouch,
    /// `stop`.
    Stop,
    /// `line-follow`.
    LineFollow,
    /// `navigate`.
    Navigate,
}

impl Behaviour {
    /// The behaviour's kind.
    pub const fn kind(&self) -> BehaviourKind {
        match self {
            Behaviour::Stand => BehaviourKind::Stand,
            Behaviour::Walk(_) => BehaviourKind::Walk,
            Behaviour::Sway(_) => BehaviourKind::Sway,
            Behaviour::Wiggle(_) => BehaviourKind::Wiggle,
            Behaviour::Crouch => BehaviourKind::Crouch,
            Behaviour::Stop => BehaviourKind::Stop,
            Behaviour::LineFollow(_) => BehaviourKind::LineFollow,
            Behaviour::Navigate(_) => BehaviourKind::Navigate,
        }
    }
}

/// Operator → onboard: switch to a behaviour. Answered by a [`Status`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct BehaviourRequest {
    /// Chosen by the operator; the reply carries it back.
    pub request_id: u32,
    /// The behaviour to switch to.
    pub behaviour: Behaviour,
}

/// Operator → onboard: report status. Answered by a [`Status`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct StatusQuery {
    /// Chosen by the operator; the reply carries it back.
    pub request_id: u32,
}

/// Why the onboard computer refused an operator message.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub enum Refusal {
    /// The datagram was not a valid frame or message.
    Malformed,
    /// The frame's protocol version is not the receiver's.
    UnsupportedVersion,
    /// The message kind is unknown or not for this receiver.
    UnexpectedKind,
    /// A parameter is outside its allowed range.
    OutOfRange,
    /// The behaviour cannot start now: an estop is latched, the robot has fallen
    /// (only `stop` and `crouch` are taken), the robot's state is stale (the link is
    /// down; likewise), or a walk on a low battery.
    NotNow,
}

/// The outcome of an operator message.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub enum Outcome {
    /// Done (the behaviour switched, or the status is attached).
    Accepted,
    /// Refused, and why.
    Refused(Refusal),
}

/// The onboard computer's estimate of the body pose (the fused odometry), as of one
/// robot state.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct BodyPose {
    /// The onboard clock of the state it was estimated from, µs.
    pub time: u64,
    /// Body position in the world frame, m.
    pub position: [f32; 3],
    /// Body orientation, quaternion `[w, x, y, z]`, body → world.
    pub orientation: [f32; 4],
    /// One standard deviation of the position along world x, y and z, m.
    pub position_sigma: [f32; 3],
}

/// Onboard → operator: the reply to every operator message.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct Status {
    /// The request this answers (0 if the request could not be read).
    pub request_id: u32,
    /// Whether the request was carried out.
    pub outcome: Outcome,
    /// The behaviour running now.
    pub behaviour: BehaviourKind,
    /// Control loop rate over the last second, Hz.
    pub loop_rate: f32,
    /// Worst control-loop period jitter over the last second, µs.
    pub jitter: f32,
    /// Control ticks that overran their deadline since start.
    pub overruns: u32,
    /// Fraction of robot states lost over the last second, in [0, 1].
    pub link_loss: f32,
    /// Battery voltage, V.
    pub battery_voltage: f32,
    /// Faults the robot reports.
    pub faults: Faults,
    /// The body pose estimate, once the first robot state has been estimated.
    pub pose: Option<BodyPose>,
}

/// Any message of the protocol.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Message {
    /// Version handshake.
    Hello(Hello),
    /// Joint targets.
    Command(Command),
    /// Robot sensors.
    State(State),
    /// A motion-capture pose.
    Mocap(MocapFrame),
    /// Emergency stop.
    Estop(Estop),
    /// Release a latched emergency stop or fall.
    Release(Release),
    /// Switch behaviour.
    Behaviour(BehaviourRequest),
    /// Ask for status.
    StatusQuery(StatusQuery),
    /// Status reply.
    Status(Status),
}

impl Message {
    /// The kind byte this message travels with.
    pub const fn kind(&self) -> Kind {
        match self {
            Message::Hello(_) => Kind::Hello,
            Message::Command(_) => Kind::Command,
            Message::State(_) => Kind::State,
            Message::Mocap(_) => Kind::Mocap,
            Message::Estop(_) => Kind::Estop,
            Message::Release(_) => Kind::Release,
            Message::Behaviour(_) => Kind::Behaviour,
            Message::StatusQuery(_) => Kind::StatusQuery,
            Message::Status(_) => Kind::Status,
        }
    }

    /// True if every orientation quaternion the message carries has unit norm within
    /// [`crate::protocol::ORIENTATION_TOLERANCE`].
    pub fn has_unit_orientations(&self) -> bool {
        fn unit(q: &[f32; 4]) -> bool {
            let norm = q.iter().map(|v| v * v).sum::<f32>();
            let tolerance = crate::protocol::ORIENTATION_TOLERANCE;
            // |‖q‖ − 1| ≤ t  ⇔  (1 − t)² ≤ ‖q‖² ≤ (1 + t)².
            norm >= (1.0 - tolerance) * (1.0 - tolerance)
                && norm <= (1.0 + tolerance) * (1.0 + tolerance)
        }
        match self {
            Message::State(s) => unit(&s.orientation),
            Message::Mocap(m) => unit(&m.orientation),
            Message::Status(s) => s.pose.is_none_or(|p| unit(&p.orientation)),
            _ => true,
        }
    }

    /// True if every floating-point field is finite: the protocol carries no NaN or
    /// infinity, so nothing downstream has to guess what they would mean.
    pub fn is_finite(&self) -> bool {
        fn all(values: &[f32]) -> bool {
            values.iter().all(|v| v.is_finite())
        }
        match self {
            Message::Hello(_)
            | Message::StatusQuery(_)
            | Message::Estop(_)
            | Message::Release(_) => true,
            Message::Command(c) => all(&c.targets) && c.gains.iter().all(|g| all(&[g.kp, g.kd])),
            Message::State(s) => {
                all(&s.joint_angles)
                    && all(&s.orientation)
                    && all(&s.angular_rate)
                    && all(&s.linear_acceleration)
                    && all(&s.foot_forces)
                    && s.ir_range.is_none_or(f32::is_finite)
                    && s.battery_voltage.is_finite()
            }
            Message::Mocap(m) => all(&m.position) && all(&m.orientation),
            Message::Behaviour(b) => match b.behaviour {
                Behaviour::Walk(w) | Behaviour::LineFollow(w) => all(&[w.speed, w.steering]),
                Behaviour::Sway(e) | Behaviour::Wiggle(e) => all(&[e.amplitude, e.period]),
                Behaviour::Navigate(g) => all(&[g.x, g.y]),
                Behaviour::Stand | Behaviour::Crouch | Behaviour::Stop => true,
            },
            Message::Status(s) => {
                all(&[s.loop_rate, s.jitter, s.link_loss, s.battery_voltage])
                    && s.pose.is_none_or(|p| {
                        all(&p.position) && all(&p.orientation) && all(&p.position_sigma)
                    })
            }
        }
    }
}
