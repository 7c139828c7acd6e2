//! Foxglove's well-known messages, as its JSON schemas name them (`foxglove.*`):
//! Foxglove's 3-D panel draws poses and transforms, its Log panel shows logs.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use untether_core::protocol::MocapFrame;

/// The frame every world pose is given in.
pub const WORLD_FRAME: &str = "world";

/// A timestamp.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct Time {
    /// Whole seconds.
    pub sec: u32,
    /// Nanoseconds past `sec`.
    #[schemars(range(max = 999_999_999))]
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

/// A 3-vector.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Vector3 {
    /// x
    pub x: f64,
    /// y
    pub y: f64,
    /// z
    pub z: f64,
}

/// A quaternion (note the order: x, y, z, w).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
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

/// A position and orientation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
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

/// `foxglove.PoseInFrame`: a timestamped pose in a named frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PoseInFrame {
    /// When the pose held.
    pub timestamp: Time,
    /// The frame the pose is given in.
    pub frame_id: String,
    /// The pose.
    pub pose: Pose,
}

impl PoseInFrame {
    /// `pose` in the [`WORLD_FRAME`] at `micros`.
    pub fn in_world(micros: u64, pose: Pose) -> Self {
        PoseInFrame {
            timestamp: Time::from_micros(micros),
            frame_id: WORLD_FRAME.into(),
            pose,
        }
    }
}

/// `foxglove.FrameTransform`: where one frame is in another.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct FrameTransform {
    /// When the transform held.
    pub timestamp: Time,
    /// The frame it maps into.
    pub parent_frame_id: String,
    /// The frame it maps from.
    pub child_frame_id: String,
    /// The child's origin in the parent frame, m.
    pub translation: Vector3,
    /// The child's orientation in the parent frame.
    pub rotation: Quaternion,
}

/// The frame name of a motion-capture body: `mocap_body_<id>`.
pub fn mocap_frame(body_id: u16) -> String {
    format!("mocap_body_{body_id}")
}

impl FrameTransform {
    /// A motion-capture frame as the transform world → [`mocap_frame`], stamped with
    /// the capture clock.
    pub fn from_mocap(frame: &MocapFrame) -> Self {
        let pose = Pose::from_wxyz(
            frame.position.map(f64::from),
            frame.orientation.map(f64::from),
        );
        FrameTransform {
            timestamp: Time::from_micros(frame.timestamp),
            parent_frame_id: WORLD_FRAME.into(),
            child_frame_id: mocap_frame(frame.body_id),
            translation: pose.position,
            rotation: pose.orientation,
        }
    }
}

/// `foxglove.Log`: one log line.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Log {
    /// When it was logged.
    pub timestamp: Time,
    /// 0 unknown, 1 debug, 2 info, 3 warning, 4 error, 5 fatal.
    #[schemars(range(max = 5))]
    pub level: u8,
    /// The text.
    pub message: String,
    /// Who logged it.
    pub name: String,
    /// Source file.
    pub file: String,
    /// Source line.
    pub line: u32,
}

#[cfg(test)]
mod tests {
    use super::*;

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
        assert_eq!(mocap_frame(u16::MAX), "mocap_body_65535");
        assert_eq!(mocap_frame(1), "mocap_body_1");
    }
}
