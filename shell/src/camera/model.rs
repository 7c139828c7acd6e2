//! The camera's model as the calibrations give it: its optics ([`Lens`]) and where
//! it sits on the body ([`Mount`]). Plain data, for every build; the host reads and
//! writes them with OpenCV (`crate::calibrate`).

use nalgebra as na;
use untether_core::camera::optical_in_link;

/// A camera's model: what the other calibrations and the vision need of an
/// intrinsic calibration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lens {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point, pixels.
    pub cx: f64,
    /// Principal point, pixels.
    pub cy: f64,
    /// `[k1, k2, p1, p2, k3]`.
    pub distortion: [f64; 5],
}

/// A camera mount in the body frame, as the scenarios and `mount_xyz` / `mount_rpy`
/// give it: `camera_link` (x along the optical axis, y left, z up), roll-pitch-yaw
/// applied z-y-x.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mount {
    /// Position, m.
    pub position_m: [f64; 3],
    /// Roll, pitch, yaw, rad.
    pub rpy_rad: [f64; 3],
}

impl Mount {
    /// The mount of an optical frame given in the body.
    pub fn of_optical(optical_in_body: &na::Isometry3<f64>) -> Mount {
        let link = optical_in_body.rotation * optical_in_link().inverse();
        let (r, p, y) = link.euler_angles();
        let t = optical_in_body.translation.vector;
        Mount {
            position_m: [t.x, t.y, t.z],
            rpy_rad: [r, p, y],
        }
    }

    /// The optical frame in the body.
    pub fn optical_in_body(&self) -> na::Isometry3<f64> {
        let [x, y, z] = self.position_m;
        let [r, p, yaw] = self.rpy_rad;
        na::Isometry3::from_parts(
            na::Translation3::new(x, y, z),
            na::UnitQuaternion::from_euler_angles(r, p, yaw) * optical_in_link(),
        )
    }

    /// As JSON: `{"position_m": [x, y, z], "rpy_rad": [r, p, y]}`.
    pub fn json(&self) -> serde_json::Value {
        serde_json::json!({ "position_m": self.position_m, "rpy_rad": self.rpy_rad })
    }
}
