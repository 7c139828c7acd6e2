//! A camera's model, for every program that needs one: the HIL renders through it
//! (so that a calibration has an exact truth), the onboard computer pairs and casts
//! frames through what the calibrations found of it.
//!
//! [`Lens`] is OpenCV's pinhole model with its distortion (`k1, k2, p1, p2, k3`). A
//! point `p` in the optical frame projects to `x = p.x / p.z, y = p.y / p.z`, is
//! distorted (`r² = x² + y²`, radial `1 + k1 r² + k2 r⁴ + k3 r⁶`, tangential `p1`,
//! `p2`), and lands on pixel `u = fx·x_d + cx, v = fy·y_d + cy` (the first pixel's
//! centre is `(0, 0)`).
//!
//! [`Mount`] is where it sits on the body. Frames: `camera_link` is REP-103 (x along
//! the optical axis, y left, z up), set in the body by a position and roll-pitch-yaw
//! (the scenarios' `mount_xyz` and `mount_rpy`, the extrinsic calibration's result);
//! the optical frame is OpenCV's (z forward, x right, y down).

use crate::{Isometry3, Matrix3, Real, UnitQuaternion, Vector3};

/// The optical frame (z forward, x right, y down: OpenCV's) in `camera_link` (x
/// along the optical axis, y left, z up: REP-103's), in which a camera's mount is
/// given.
pub fn optical_in_link() -> UnitQuaternion {
    // Columns: the optical axes in link coordinates.
    let m = Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0);
    UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(m))
}

/// A camera's optics: image size, pinhole and distortion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lens {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Focal length along x, pixels.
    pub fx: Real,
    /// Focal length along y, pixels.
    pub fy: Real,
    /// Principal point x, pixels.
    pub cx: Real,
    /// Principal point y, pixels.
    pub cy: Real,
    /// `[k1, k2, p1, p2, k3]`.
    pub distortion: [Real; 5],
}

impl Lens {
    /// Distorts normalised image coordinates.
    pub fn distort(&self, x: Real, y: Real) -> (Real, Real) {
        let [k1, k2, p1, p2, k3] = self.distortion;
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        (
            x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
        )
    }

    /// Undoes [`Lens::distort`] by Newton's method, for a lens that is one to one
    /// over the image (the HIL checks its scenarios' at load).
    pub fn undistort(&self, xd: Real, yd: Real) -> (Real, Real) {
        let tolerance = Real::EPSILON * 64.0;
        // The step of the Jacobian's differences: about the cube root of epsilon.
        let h: Real = if cfg!(feature = "f32") { 1e-3 } else { 1e-7 };
        let (mut x, mut y) = (xd, yd);
        for _ in 0..50 {
            let (fx, fy) = self.distort(x, y);
            let (ex, ey) = (fx - xd, fy - yd);
            if ex.abs() < tolerance && ey.abs() < tolerance {
                break;
            }
            // The Jacobian by central differences: the model is smooth.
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
    pub fn project(&self, p: &Vector3) -> Option<[Real; 2]> {
        if p.z <= 1e-9 {
            return None;
        }
        let (xd, yd) = self.distort(p.x / p.z, p.y / p.z);
        Some([self.fx * xd + self.cx, self.fy * yd + self.cy])
    }

    /// The unit direction, in the optical frame, of the ray through pixel
    /// coordinates `(u, v)`.
    pub fn ray(&self, u: Real, v: Real) -> Vector3 {
        let (x, y) = self.undistort((u - self.cx) / self.fx, (v - self.cy) / self.fy);
        Vector3::new(x, y, 1.0).normalize()
    }
}

/// A camera's mount in the body frame: `camera_link`'s position and its roll,
/// pitch, yaw (applied z-y-x).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mount {
    /// Position, m.
    pub position_m: [Real; 3],
    /// Roll, pitch, yaw, rad.
    pub rpy_rad: [Real; 3],
}

impl Mount {
    /// The mount of an optical frame given in the body.
    pub fn of_optical(optical_in_body: &Isometry3) -> Mount {
        let link = optical_in_body.rotation * optical_in_link().inverse();
        let (r, p, y) = link.euler_angles();
        let t = optical_in_body.translation.vector;
        Mount {
            position_m: [t.x, t.y, t.z],
            rpy_rad: [r, p, y],
        }
    }

    /// The optical frame in the body.
    pub fn optical_in_body(&self) -> Isometry3 {
        let [x, y, z] = self.position_m;
        let [r, p, yaw] = self.rpy_rad;
        Isometry3::from_parts(
            nalgebra::Translation3::new(x, y, z),
            UnitQuaternion::from_euler_angles(r, p, yaw) * optical_in_link(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LENS: Lens = Lens {
        width: 640,
        height: 480,
        fx: 550.0,
        fy: 550.0,
        cx: 319.5,
        cy: 239.5,
        distortion: [-0.28, 0.09, 0.001, -0.0005, -0.01],
    };

    #[test]
    fn a_ray_through_a_pixel_projects_back_onto_it() {
        let close = if cfg!(feature = "f32") { 1e-2 } else { 1e-6 };
        for (u, v) in [(0.0, 0.0), (319.5, 239.5), (639.0, 479.0), (12.3, 401.7)] {
            let d = LENS.ray(u, v);
            let [pu, pv] = LENS.project(&(d * 2.0)).unwrap();
            assert!(
                (pu - u).abs() < close && (pv - v).abs() < close,
                "{u},{v}: {pu},{pv}"
            );
        }
        assert_eq!(LENS.project(&Vector3::new(0.0, 0.0, -1.0)), None);
    }

    #[test]
    fn a_mount_looks_along_its_links_x_and_comes_back_from_its_optical_frame() {
        let mount = Mount {
            position_m: [0.0, 0.0, 0.14],
            rpy_rad: [0.0, 0.45, 0.0],
        };
        let optical = mount.optical_in_body();
        // The optical axis, in the body: forward and (pitch 0.45) down.
        let axis = optical.rotation * Vector3::z();
        let down = Vector3::new(crate::math::cos(0.45), 0.0, -crate::math::sin(0.45));
        assert!((axis - down).norm() < 1e-6);
        // The image's x runs to the body's right.
        assert!((optical.rotation * Vector3::x() - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-6);
        let back = Mount::of_optical(&optical);
        for k in 0..3 {
            assert!((back.position_m[k] - mount.position_m[k]).abs() < 1e-6);
            assert!((back.rpy_rad[k] - mount.rpy_rad[k]).abs() < 1e-6);
        }
    }
}
