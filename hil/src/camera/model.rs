//! The HIL camera's geometry: OpenCV's pinhole model with its distortion
//! (`k1, k2, p1, p2, k3`), exactly, so that a calibration has an exact truth; and
//! where the camera sits on the body.
//!
//! Frames: `camera_link` is REP-103 (x along the optical axis, y left, z up), set in
//! the body by the scenario's `mount_xyz` and `mount_rpy`; the optical frame is
//! OpenCV's (z forward, x right, y down). A point `p` in the optical frame projects
//! to `x = p.x / p.z, y = p.y / p.z`, is distorted
//! (`r² = x² + y²`, radial `1 + k1 r² + k2 r⁴ + k3 r⁶`, tangential `p1`, `p2`),
//! and lands on pixel `u = fx·x_d + cx, v = fy·y_d + cy` (the first pixel's centre
//! is `(0, 0)`).

use nalgebra as na;
use untether_core::camera::optical_in_link;

use crate::scenario::CameraSpec;

/// A camera's intrinsics, distortion and mount.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraModel {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Focal lengths, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// `[k1, k2, p1, p2, k3]`.
    pub distortion: [f64; 5],
    /// The optical frame in the body frame.
    pub optical_in_body: na::Isometry3<f64>,
}

impl CameraModel {
    /// The scenario's camera.
    pub fn new(spec: &CameraSpec) -> CameraModel {
        let [x, y, z] = spec.mount_xyz;
        let [roll, pitch, yaw] = spec.mount_rpy;
        let link = na::Isometry3::from_parts(
            na::Translation3::new(x, y, z),
            na::UnitQuaternion::from_euler_angles(roll, pitch, yaw),
        );
        CameraModel {
            width: spec.width,
            height: spec.height,
            fx: spec.fx,
            fy: spec.fy,
            cx: spec.cx,
            cy: spec.cy,
            distortion: spec.distortion,
            optical_in_body: link
                * na::Isometry3::from_parts(na::Translation3::identity(), optical_in_link()),
        }
    }

    /// Distorts normalised image coordinates.
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let [k1, k2, p1, p2, k3] = self.distortion;
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        (
            x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
        )
    }

    /// Undoes [`CameraModel::distort`] by Newton's method (the model is checked to
    /// be one to one over the image at load), to 1e-12.
    pub fn undistort(&self, xd: f64, yd: f64) -> (f64, f64) {
        let (mut x, mut y) = (xd, yd);
        for _ in 0..50 {
            let (fx, fy) = self.distort(x, y);
            let (ex, ey) = (fx - xd, fy - yd);
            if ex.abs() < 1e-14 && ey.abs() < 1e-14 {
                break;
            }
            // The Jacobian by central differences: the model is smooth.
            let h = 1e-7;
            let (ax, ay) = self.distort(x + h, y);
            let (bx, by) = self.distort(x - h, y);
            let (cx, cy) = self.distort(x, y + h);
            let (dx, dy) = self.distort(x, y - h);
            let (j11, j21) = ((ax - bx) / (2.0 * h), (ay - by) / (2.0 * h));
            let (j12, j22) = ((cx - dx) / (2.0 * h), (cy - dy) / (2.0 * h));
            let det = j11 * j22 - j12 * j21;
            if det.abs() < 1e-12 {
                break;
            }
            x -= (j22 * ex - j12 * ey) / det;
            y -= (-j21 * ex + j11 * ey) / det;
        }
        (x, y)
    }

    /// The pixel a point in the optical frame lands on; `None` behind the camera.
    pub fn project(&self, p: &na::Point3<f64>) -> Option<[f64; 2]> {
        if p.z <= 1e-9 {
            return None;
        }
        let (xd, yd) = self.distort(p.x / p.z, p.y / p.z);
        Some([self.fx * xd + self.cx, self.fy * yd + self.cy])
    }

    /// The unit direction, in the optical frame, of the ray through pixel
    /// coordinates `(u, v)`.
    pub fn ray(&self, u: f64, v: f64) -> na::Vector3<f64> {
        let (x, y) = self.undistort((u - self.cx) / self.fx, (v - self.cy) / self.fy);
        na::Vector3::new(x, y, 1.0).normalize()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> CameraModel {
        CameraModel::new(&CameraSpec {
            distortion: [-0.28, 0.09, 0.001, -0.0005, -0.01],
            ..CameraSpec::default()
        })
    }

    #[test]
    fn a_ray_through_a_pixel_projects_back_onto_it() {
        let m = model();
        for (u, v) in [(0.0, 0.0), (319.5, 239.5), (639.0, 479.0), (12.3, 401.7)] {
            let d = m.ray(u, v);
            let [pu, pv] = m.project(&na::Point3::from(d * 2.0)).unwrap();
            assert!(
                (pu - u).abs() < 1e-6 && (pv - v).abs() < 1e-6,
                "{u},{v}: {pu},{pv}"
            );
        }
    }

    #[test]
    fn the_mount_looks_ahead_and_down_along_the_links_x() {
        let m = CameraModel::new(&CameraSpec::default());
        // The optical axis, in the body: forward and (pitch 0.45) down.
        let axis = m.optical_in_body.rotation * na::Vector3::z();
        assert!((axis - na::Vector3::new(0.45f64.cos(), 0.0, -0.45f64.sin())).norm() < 1e-12);
        // The image's x runs to the body's right, its y down-ish.
        let right = m.optical_in_body.rotation * na::Vector3::x();
        assert!((right - na::Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12);
        assert_eq!(
            m.optical_in_body.translation.vector,
            na::Vector3::new(0.0, 0.0, 0.14)
        );
    }
}
