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

/// `foxglove.PosesInFrame`: timestamped poses in a named frame (Foxglove's 3-D
/// panel draws each as an arrow).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PosesInFrame {
    /// When the poses held.
    pub timestamp: Time,
    /// The frame they are given in.
    pub frame_id: String,
    /// The poses.
    pub poses: Vec<Pose>,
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

/// The frame name of the camera's optical frame (OpenCV's: z forward, x right, y
/// down), which its images and calibration are given in.
pub const CAMERA_FRAME: &str = "camera_optical";

/// `foxglove.CompressedImage`: one camera frame, compressed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct CompressedImage {
    /// The exposure.
    pub timestamp: Time,
    /// The camera's optical frame.
    pub frame_id: String,
    /// The compressed image (base64 in JSON).
    #[serde(with = "base64_bytes")]
    #[schemars(with = "String", extend("contentEncoding" = "base64"))]
    pub data: Vec<u8>,
    /// `jpeg`, `png`, `webp` or `avif`.
    pub format: String,
}

/// `foxglove.CameraCalibration`: the camera's model, ROS `CameraInfo` style, which
/// Foxglove's Image panel draws with and its 3-D panel projects with.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct CameraCalibration {
    /// When it held.
    pub timestamp: Time,
    /// The camera's optical frame.
    pub frame_id: String,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// `plumb_bob`: OpenCV's k1, k2, p1, p2, k3.
    pub distortion_model: String,
    /// The distortion coefficients.
    #[serde(rename = "D")]
    pub d: Vec<f64>,
    /// The camera matrix, row by row.
    #[serde(rename = "K")]
    pub k: [f64; 9],
    /// The rectification (the identity for one camera), row by row.
    #[serde(rename = "R")]
    pub r: [f64; 9],
    /// The projection of the rectified image (K with a zero fourth column), row by
    /// row.
    #[serde(rename = "P")]
    pub p: [f64; 12],
}

impl CameraCalibration {
    /// A single camera's calibration: its size, `[fx, fy, cx, cy]` and OpenCV's five
    /// distortion coefficients, at `micros`.
    pub fn pinhole(
        micros: u64,
        (width, height): (u32, u32),
        [fx, fy, cx, cy]: [f64; 4],
        distortion: [f64; 5],
    ) -> CameraCalibration {
        CameraCalibration {
            timestamp: Time::from_micros(micros),
            frame_id: CAMERA_FRAME.into(),
            width,
            height,
            distortion_model: "plumb_bob".into(),
            d: distortion.to_vec(),
            k: [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
            r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            p: [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
        }
    }
}

/// A 2-vector.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Vector2 {
    /// x
    pub x: f64,
    /// y
    pub y: f64,
}

/// `foxglove.PackedElementField`: one field of each cell of a [`Grid`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PackedElementField {
    /// Its name.
    pub name: String,
    /// Its offset within a cell, bytes.
    pub offset: u32,
    /// Its type: Foxglove's `NumericType` (1 `UINT8`, 7 `FLOAT32`, …).
    #[serde(rename = "type")]
    pub numeric_type: u8,
}

/// Foxglove's `NumericType` of an unsigned byte.
pub const UINT8: u8 = 1;
/// Foxglove's `NumericType` of a little-endian `f32`.
pub const FLOAT32: u8 = 7;

/// `foxglove.Grid`: a 2-D grid of cells in the x-y plane of `pose`, row by row
/// (rows along y, cells along x), each cell the packed `fields`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Grid {
    /// When it held.
    pub timestamp: Time,
    /// The frame it is given in.
    pub frame_id: String,
    /// The grid's corner (its first cell's outer corner) in that frame.
    pub pose: Pose,
    /// Cells along x.
    pub column_count: u32,
    /// A cell's sides, m.
    pub cell_size: Vector2,
    /// Bytes from a row to the next.
    pub row_stride: u32,
    /// Bytes from a cell to the next.
    pub cell_stride: u32,
    /// What each cell holds.
    pub fields: Vec<PackedElementField>,
    /// The cells (base64 in JSON).
    #[serde(with = "base64_bytes")]
    #[schemars(with = "String", extend("contentEncoding" = "base64"))]
    pub data: Vec<u8>,
}

/// Bytes as a base64 string (JSON's encoding of Foxglove's `bytes` fields).
mod base64_bytes {
    use base64::Engine;
    use base64::engine::general_purpose::STANDARD;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(bytes: &[u8], s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&STANDARD.encode(bytes))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u8>, D::Error> {
        let text = String::deserialize(d)?;
        STANDARD.decode(text).map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_image_is_base64_in_json_and_its_calibration_projects_with_k() {
        let image = CompressedImage {
            timestamp: Time::from_micros(1),
            frame_id: CAMERA_FRAME.into(),
            data: vec![0xff, 0xd8, 0xff],
            format: "jpeg".into(),
        };
        let json = serde_json::to_value(&image).unwrap();
        assert_eq!(json["data"], "/9j/");
        assert_eq!(
            serde_json::from_value::<CompressedImage>(json).unwrap(),
            image
        );
        let c = CameraCalibration::pinhole(0, (640, 480), [550.0, 551.0, 319.5, 239.5], [0.0; 5]);
        assert_eq!(
            (c.k[0], c.k[4], c.p[2], c.p[6], c.p[10]),
            (550.0, 551.0, 319.5, 239.5, 1.0)
        );
        assert_eq!(serde_json::to_value(&c).unwrap()["K"][2], 319.5);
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
        assert_eq!(mocap_frame(u16::MAX), "mocap_body_65535");
        assert_eq!(mocap_frame(1), "mocap_body_1");
    }
}
