//! What a recording holds: the channels that both `untether` and the HIL write to
//! their MCAP files, with the JSON Schemas that tell Foxglove (and our replay tools)
//! what each message is.
//!
//! Messages are JSON (MCAP message encoding `json`, schema encoding `jsonschema`):
//! the protocol messages as their serde form, so a replay reads back exactly the
//! values that crossed the link (`f32` is written with the shortest digits that
//! round-trip), and poses as Foxglove's well-known `foxglove.FrameTransform` and
//! `foxglove.PoseInFrame`, which its 3-D panel draws. The views here are plain serde structs; the writers (in the
//! shell and the HIL) do the file I/O. docs/recording.md lists every channel.

use serde::{Deserialize, Serialize};

use crate::protocol::MocapFrame;

/// MCAP message encoding of every channel.
pub const MESSAGE_ENCODING: &str = "json";
/// MCAP schema encoding of every channel.
pub const SCHEMA_ENCODING: &str = "jsonschema";

/// One recorded stream: its topic and the schema of its messages.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Channel {
    /// The MCAP topic.
    pub topic: &'static str,
    /// The schema's name (Foxglove recognises its own `foxglove.*` names).
    pub schema_name: &'static str,
    /// The JSON Schema of a message.
    pub schema: &'static str,
}

/// Robot states as they arrived ([`crate::protocol::State`]).
pub const STATE: Channel = Channel {
    topic: "/robot/state",
    schema_name: "untether.State",
    schema: r#"{"title":"untether.State","description":"The robot's sensors and status (robot to onboard computer, 100 Hz). Joint arrays are leg-major FL, FR, HL, HR; per leg hip roll, hip pitch, knee.","type":"object","properties":{"robot_time":{"type":"integer","description":"robot clock, us"},"sequence":{"type":"integer"},"command_echo":{"type":"integer","description":"sequence of the last command applied"},"joint_angles":{"type":"array","items":{"type":"number"},"minItems":12,"maxItems":12,"description":"motor-side encoder angles, rad"},"orientation":{"type":"array","items":{"type":"number"},"minItems":4,"maxItems":4,"description":"attitude filter, quaternion w x y z, body to world"},"angular_rate":{"type":"array","items":{"type":"number"},"minItems":3,"maxItems":3,"description":"gyro, body frame, rad/s"},"linear_acceleration":{"type":"array","items":{"type":"number"},"minItems":3,"maxItems":3,"description":"accelerometer specific force, body frame, m/s^2"},"foot_forces":{"type":"array","items":{"type":"number"},"minItems":4,"maxItems":4,"description":"single-axis foot force along each lower leg, N"},"ir_range":{"type":["number","null"],"description":"IR proximity, m; null if nothing in range"},"battery_voltage":{"type":"number","description":"V"},"faults":{"type":"integer","description":"fault bit set (docs/protocol.md)"}},"required":["robot_time","sequence","command_echo","joint_angles","orientation","angular_rate","linear_acceleration","foot_forces","ir_range","battery_voltage","faults"]}"#,
};

/// Commands as they were sent ([`crate::protocol::Command`]).
pub const COMMAND: Channel = Channel {
    topic: "/robot/command",
    schema_name: "untether.Command",
    schema: r#"{"title":"untether.Command","description":"Joint position targets for the robot's 1 kHz PD loops (onboard computer to robot, 100 Hz).","type":"object","properties":{"sequence":{"type":"integer"},"sent_at":{"type":"integer","description":"sender's clock, us"},"targets":{"type":"array","items":{"type":"number"},"minItems":12,"maxItems":12,"description":"joint position targets, rad"},"gains":{"type":"array","minItems":12,"maxItems":12,"items":{"type":"object","properties":{"kp":{"type":"number","description":"N m/rad"},"kd":{"type":"number","description":"N m s/rad"}},"required":["kp","kd"]}}},"required":["sequence","sent_at","targets","gains"]}"#,
};

/// Motion-capture frames as they arrived ([`crate::protocol::MocapFrame`]).
pub const MOCAP: Channel = Channel {
    topic: "/mocap",
    schema_name: "untether.MocapFrame",
    schema: r#"{"title":"untether.MocapFrame","description":"One rigid body's pose from motion capture (120 Hz).","type":"object","properties":{"timestamp":{"type":"integer","description":"capture clock, us"},"frame_number":{"type":"integer"},"body_id":{"type":"integer"},"position":{"type":"array","items":{"type":"number"},"minItems":3,"maxItems":3,"description":"world frame, m"},"orientation":{"type":"array","items":{"type":"number"},"minItems":4,"maxItems":4,"description":"quaternion w x y z, body to world"}},"required":["timestamp","frame_number","body_id","position","orientation"]}"#,
};

/// Every tracked body's motion-capture pose as a transform from the world to a frame
/// named by [`mocap_frame`], for Foxglove's 3-D panel.
pub const MOCAP_TRANSFORM: Channel = Channel {
    topic: "/mocap/tf",
    schema_name: "foxglove.FrameTransform",
    schema: FRAME_TRANSFORM_SCHEMA,
};

/// The JSON Schema of `foxglove.FrameTransform`.
pub const FRAME_TRANSFORM_SCHEMA: &str = r#"{"title":"foxglove.FrameTransform","description":"A transform between two reference frames in 3D space","type":"object","properties":{"timestamp":{"type":"object","title":"time","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}},"required":["sec","nsec"]},"parent_frame_id":{"type":"string"},"child_frame_id":{"type":"string"},"translation":{"type":"object","title":"foxglove.Vector3","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}},"required":["x","y","z"]},"rotation":{"type":"object","title":"foxglove.Quaternion","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}},"required":["x","y","z","w"]}},"required":["timestamp","parent_frame_id","child_frame_id","translation","rotation"]}"#;

/// The JSON Schema of `foxglove.PoseInFrame`.
pub const POSE_IN_FRAME_SCHEMA: &str = r#"{"title":"foxglove.PoseInFrame","description":"A timestamped pose for an object or reference frame in 3D space","type":"object","properties":{"timestamp":{"type":"object","title":"time","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}},"required":["sec","nsec"]},"frame_id":{"type":"string"},"pose":{"type":"object","title":"foxglove.Pose","properties":{"position":{"type":"object","title":"foxglove.Vector3","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}},"required":["x","y","z"]},"orientation":{"type":"object","title":"foxglove.Quaternion","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}},"required":["x","y","z","w"]}},"required":["position","orientation"]}},"required":["timestamp","frame_id","pose"]}"#;

/// The JSON Schema of `foxglove.Log`.
pub const LOG_SCHEMA: &str = r#"{"title":"foxglove.Log","description":"A log message","type":"object","properties":{"timestamp":{"type":"object","title":"time","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}},"required":["sec","nsec"]},"level":{"type":"integer","description":"0 unknown, 1 debug, 2 info, 3 warning, 4 error, 5 fatal","minimum":0,"maximum":5},"message":{"type":"string"},"name":{"type":"string"},"file":{"type":"string"},"line":{"type":"integer","minimum":0}},"required":["timestamp","level","message","name","file","line"]}"#;

/// The frame every world pose is given in.
pub const WORLD_FRAME: &str = "world";

/// A Foxglove timestamp.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Time {
    /// Whole seconds.
    pub sec: u32,
    /// Nanoseconds past `sec`.
    pub nsec: u32,
}

impl Time {
    /// A timestamp `micros` µs after the clock's origin.
    pub const fn from_micros(micros: u64) -> Time {
        Time {
            sec: (micros / 1_000_000) as u32,
            nsec: (micros % 1_000_000) as u32 * 1000,
        }
    }
}

/// A Foxglove 3-vector.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x
    pub x: f64,
    /// y
    pub y: f64,
    /// z
    pub z: f64,
}

/// A Foxglove quaternion (note the order: x, y, z, w).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x
    pub x: f64,
    /// y
    pub y: f64,
    /// z
    pub z: f64,
    /// w
    pub w: f64,
}

/// A Foxglove pose.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position, m.
    pub position: Vector3,
    /// Orientation.
    pub orientation: Quaternion,
}

impl Pose {
    /// A pose from a position and a `[w, x, y, z]` quaternion (the protocol's order).
    pub fn from_wxyz(position: [f64; 3], q: [f64; 4]) -> Pose {
        Pose {
            position: Vector3 {
                x: position[0],
                y: position[1],
                z: position[2],
            },
            orientation: Quaternion {
                x: q[1],
                y: q[2],
                z: q[3],
                w: q[0],
            },
        }
    }
}

/// `foxglove.PoseInFrame`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct PoseInFrame<'a> {
    /// When the pose held.
    pub timestamp: Time,
    /// The frame the pose is given in.
    pub frame_id: &'a str,
    /// The pose.
    pub pose: Pose,
}

/// `foxglove.FrameTransform`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct FrameTransform<'a> {
    /// When the transform held.
    pub timestamp: Time,
    /// The frame it maps into.
    pub parent_frame_id: &'a str,
    /// The frame it maps from.
    pub child_frame_id: &'a str,
    /// The child's origin in the parent frame, m.
    pub translation: Vector3,
    /// The child's orientation in the parent frame.
    pub rotation: Quaternion,
}

/// The frame name of a motion-capture body: `mocap_body_<id>`.
pub fn mocap_frame(body_id: u16) -> heapless::String<16> {
    let mut name = heapless::String::new();
    // "mocap_body_65535" is 16 bytes: it always fits.
    let _ = core::fmt::Write::write_fmt(&mut name, format_args!("mocap_body_{body_id}"));
    name
}

impl<'a> FrameTransform<'a> {
    /// A motion-capture frame as the transform world → `child`, stamped with the
    /// capture clock.
    pub fn from_mocap(frame: &MocapFrame, child: &'a str) -> Self {
        let pose = Pose::from_wxyz(
            frame.position.map(f64::from),
            frame.orientation.map(f64::from),
        );
        FrameTransform {
            timestamp: Time::from_micros(frame.timestamp),
            parent_frame_id: WORLD_FRAME,
            child_frame_id: child,
            translation: pose.position,
            rotation: pose.orientation,
        }
    }
}

/// `foxglove.Log`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Log<'a> {
    /// When it was logged.
    pub timestamp: Time,
    /// 0 unknown, 1 debug, 2 info, 3 warning, 4 error, 5 fatal.
    pub level: u8,
    /// The text.
    pub message: &'a str,
    /// Who logged it.
    pub name: &'a str,
    /// Source file.
    pub file: &'a str,
    /// Source line.
    pub line: u32,
}

/// The start time of a recording as it names the file: `YYYYMMDDTHHMMSSZ`, UTC, from
/// seconds since the Unix epoch (sorts by time; no character a file system dislikes).
pub fn file_stamp(unix_secs: u64) -> heapless::String<16> {
    let days = (unix_secs / 86_400) as i64;
    let rem = unix_secs % 86_400;
    // The civil date of a day count since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    // Years past 9999 (more than 8e12 s from now) would not fit: clamp the name.
    let year = (yoe + era * 400 + i64::from(month <= 2)).min(9999);
    let mut name = heapless::String::new();
    let _ = core::fmt::Write::write_fmt(
        &mut name,
        format_args!(
            "{year:04}{month:02}{day:02}T{:02}{:02}{:02}Z",
            rem / 3600,
            rem / 60 % 60,
            rem % 60
        ),
    );
    name
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::{Message, golden};

    // tests/tests/recording.rs checks every message against its schema.

    #[test]
    fn json_round_trips_a_state_exactly() {
        let Message::State(mut s) = golden::EXAMPLES[2].message else {
            unreachable!()
        };
        s.joint_angles[0] = 0.1;
        s.foot_forces[1] = 1.0 / 3.0;
        s.ir_range = None;
        let text = serde_json::to_string(&s).unwrap();
        let back: crate::protocol::State = serde_json::from_str(&text).unwrap();
        assert_eq!(back, s);
    }

    #[test]
    fn file_stamps_are_utc_calendar_times() {
        assert_eq!(file_stamp(0).as_str(), "19700101T000000Z");
        assert_eq!(file_stamp(951_782_400).as_str(), "20000229T000000Z");
        assert_eq!(file_stamp(1_796_995_815).as_str(), "20261211T133015Z");
        assert_eq!(file_stamp(u64::MAX).len(), 16);
    }

    #[test]
    fn foxglove_time_and_pose_order() {
        assert_eq!(
            Time::from_micros(3_000_250),
            Time {
                sec: 3,
                nsec: 250_000
            }
        );
        let p = Pose::from_wxyz([1.0, 2.0, 3.0], [0.5, 0.1, 0.2, 0.3]);
        assert_eq!(
            (p.orientation.w, p.orientation.x, p.orientation.z),
            (0.5, 0.1, 0.3)
        );
        assert_eq!(p.position.y, 2.0);
        assert_eq!(mocap_frame(u16::MAX).as_str(), "mocap_body_65535");
        assert_eq!(mocap_frame(1).as_str(), "mocap_body_1");
    }
}
