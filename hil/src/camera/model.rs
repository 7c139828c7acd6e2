//! The HIL camera's geometry: the scenario's lens (the core's pinhole model with
//! OpenCV's distortion, exactly, so that a calibration has an exact truth) and its
//! mount on the body. The model's equations and frames are documented with
//! [`untether_core::camera::Lens`] and [`untether_core::camera::Mount`].

use nalgebra as na;
use untether_core::camera::{Lens, Mount};

use crate::scenario::CameraSpec;

/// A camera's lens and where it sits.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraModel {
    /// Image size, intrinsics and distortion.
    pub lens: Lens,
    /// The optical frame in the body frame.
    pub optical_in_body: na::Isometry3<f64>,
}

impl CameraModel {
    /// The scenario's camera.
    pub fn new(spec: &CameraSpec) -> CameraModel {
        CameraModel {
            lens: Lens {
                width: spec.width,
                height: spec.height,
                fx: spec.fx,
                fy: spec.fy,
                cx: spec.cx,
                cy: spec.cy,
                distortion: spec.distortion,
            },
            optical_in_body: Mount {
                position_m: spec.mount_xyz,
                rpy_rad: spec.mount_rpy,
            }
            .optical_in_body(),
        }
    }

    /// The pixel a point in the optical frame lands on; `None` behind the camera.
    pub fn project(&self, p: &na::Point3<f64>) -> Option<[f64; 2]> {
        self.lens.project(&p.coords)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_mount_looks_ahead_and_down_from_the_boom() {
        let m = CameraModel::new(&CameraSpec::default());
        // The optical axis, in the body: forward and (pitch 0.45) down.
        let axis = m.optical_in_body.rotation * na::Vector3::z();
        assert!((axis - na::Vector3::new(0.45f64.cos(), 0.0, -0.45f64.sin())).norm() < 1e-12);
        // The image's x runs to the body's right.
        let right = m.optical_in_body.rotation * na::Vector3::x();
        assert!((right - na::Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12);
        assert_eq!(
            m.optical_in_body.translation.vector,
            na::Vector3::new(0.0, 0.0, 0.14)
        );
        assert_eq!((m.lens.width, m.lens.height), (640, 480));
    }
}
