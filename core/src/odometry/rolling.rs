//! The rolling-contact model (thesis 4.2): spherical feet roll on the plane through
//! the stance feet; the attitude filter gives the orientation.

use crate::kinematics::{Leg, RobotGeometry};
use crate::protocol::{LEGS, State};
use crate::time::Instant;
use crate::{Isometry3, Real, Rotation3, UnitQuaternion, Vector3};

use super::*;

/// The rolling-contact model (thesis 4.2).
#[derive(Clone, Copy, Debug)]
pub struct Rolling {
    geometry: RobotGeometry,
    position: Vector3,
    orientation: UnitQuaternion,
    /// Turns the attitude filter's orientation into the world frame of the start
    /// pose (its yaw origin is its own).
    imu_to_world: Option<UnitQuaternion>,
    start: Isometry3,
    /// World position of each planted foot's centre, rolled along.
    centres: [Option<Vector3>; LEGS],
    /// World orientation of each planted foot's lower leg at the last update.
    shins: [Option<UnitQuaternion>; LEGS],
    /// Unit ground normal, world frame.
    normal: Vector3,
}

impl Rolling {
    /// A model that starts at `start`, on level ground.
    pub fn new(geometry: RobotGeometry, start: Isometry3) -> Self {
        Rolling {
            geometry,
            position: start.translation.vector,
            orientation: start.rotation,
            imu_to_world: None,
            start,
            centres: [None; LEGS],
            shins: [None; LEGS],
            normal: Vector3::z(),
        }
    }

    /// The ground normal the model uses, world frame.
    pub fn ground_normal(&self) -> Vector3 {
        self.normal
    }

    /// A plane through the planted feet's centres, in polygon order (FL, FR, HR, HL):
    /// Newell's normal, which for three points is their cross product and for four is
    /// the least-squares plane's of a planar quadrilateral. `None` below three.
    fn plane_normal(&self) -> Option<Vector3> {
        const POLYGON: [usize; 4] = [0, 1, 3, 2];
        let mut points = [Vector3::zeros(); LEGS];
        let mut n = 0;
        for &i in &POLYGON {
            if let Some(c) = self.centres[i] {
                points[n] = c;
                n += 1;
            }
        }
        if n < 3 {
            return None;
        }
        let mut normal = Vector3::zeros();
        for k in 0..n {
            let (a, b) = (points[k], points[(k + 1) % n]);
            normal += Vector3::new(
                (a.y - b.y) * (a.z + b.z),
                (a.z - b.z) * (a.x + b.x),
                (a.x - b.x) * (a.y + b.y),
            );
        }
        let norm = normal.norm();
        if !(norm.is_finite() && norm > 1e-12) {
            return None;
        }
        // Polygon order runs clockwise seen from above: the sum points down.
        let normal = normal / norm;
        Some(if normal.z < 0.0 { -normal } else { normal })
    }
}

impl Odometry for Rolling {
    fn update(&mut self, state: &State, stance: [bool; LEGS], _now: Instant) {
        let imu = imu_orientation(state);
        let imu_to_world = *self
            .imu_to_world
            .get_or_insert_with(|| attitude_alignment(&self.start.rotation, &imu));
        self.orientation = imu_to_world * imu;
        let rotation = self.orientation.to_rotation_matrix();
        let r = self.geometry.foot_radius;
        let mut feet = [Vector3::zeros(); LEGS];
        let mut shins = [UnitQuaternion::identity(); LEGS];
        for leg in Leg::ALL {
            let i = leg.index();
            let pose = self.geometry.leg(leg).pose(leg_angles(state, leg));
            feet[i] = pose.foot_center;
            // As a quaternion: its rotation vector stays finite in f32 for the tiny
            // turns of one tick, where the matrix's trace can round past 3.
            let shin = Rotation3::from_matrix_unchecked(pose.lower_leg_rotation);
            shins[i] = self.orientation * UnitQuaternion::from_rotation_matrix(&shin);
        }
        // Roll each planted foot: its centre moves by r (Δθ × n), Δθ the foot's
        // rotation since the last update, so that the contact point stays put.
        for i in 0..LEGS {
            if let (true, Some(centre), Some(before)) = (stance[i], self.centres[i], self.shins[i])
            {
                let turn = (shins[i] * before.inverse()).scaled_axis();
                self.centres[i] = Some(centre + turn.cross(&self.normal) * r);
            }
        }
        // Body position: least squares over the planted feet, the orientation known.
        let mut sum = Vector3::zeros();
        let mut n = 0;
        for i in 0..LEGS {
            if let (true, Some(centre)) = (stance[i], self.centres[i]) {
                sum += centre - rotation * feet[i];
                n += 1;
            }
        }
        if n > 0 {
            self.position = sum / n as Real;
        }
        for i in 0..LEGS {
            if !stance[i] {
                self.centres[i] = None;
                self.shins[i] = None;
            } else {
                if self.centres[i].is_none() {
                    self.centres[i] = Some(self.position + rotation * feet[i]);
                }
                self.shins[i] = Some(shins[i]);
            }
        }
        if let Some(normal) = self.plane_normal() {
            self.normal = normal;
        }
    }

    fn pose(&self) -> Isometry3 {
        Isometry3::from_parts(self.position.into(), self.orientation)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::LITTLEDOG;
    use crate::odometry::testing::*;

    #[test]
    fn the_rolling_model_follows_rolling_feet_and_the_naive_one_does_not() {
        let (start, mut feet) = standing();
        let mut rolling = Rolling::new(LITTLEDOG, start);
        let mut naive = Naive::new(LITTLEDOG, start);
        rolling.update(&state_for(&start, &feet), [true; 4], Instant::ZERO);
        naive.update(&state_for(&start, &feet), [true; 4], Instant::ZERO);
        let mut body = start;
        for k in 1..=200 {
            // The body moves 4 cm ahead and pitches 3°: the shins turn, the feet roll.
            let t = k as Real / 200.0;
            let next = Isometry3::from_parts(
                Vector3::new(0.04 * t, 0.0, 0.15).into(),
                UnitQuaternion::from_euler_angles(0.0, 0.05 * t, 0.0),
            );
            feet = roll_feet(&body, &next, &feet, [true; 4]);
            body = next;
            let state = state_for(&body, &feet);
            rolling.update(&state, [true; 4], Instant::ZERO);
            naive.update(&state, [true; 4], Instant::ZERO);
        }
        let error =
            |m: &dyn Odometry| (m.pose().translation.vector - body.translation.vector).norm();
        let rolled = (feet[0] - standing().1[0]).norm();
        assert!(rolled > 5e-4, "the feet rolled {rolled} m");
        assert!(error(&rolling) < 2e-5, "rolling off by {}", error(&rolling));
        assert!(
            error(&naive) > 10.0 * error(&rolling),
            "naive off by {}",
            error(&naive)
        );
        assert!((rolling.ground_normal() - Vector3::z()).norm() < 1e-6);
    }

    /// One planted foot is enough: the orientation comes from the IMU.
    #[test]
    fn the_rolling_model_needs_only_one_stance_foot() {
        let (start, feet) = standing();
        let mut model = Rolling::new(LITTLEDOG, start);
        model.update(&state_for(&start, &feet), [true; 4], Instant::ZERO);
        // The body sinks 1 cm on its hind right foot alone.
        let moved = Isometry3::translation(0.0, 0.0, 0.14);
        let hind_right = [false, false, false, true];
        let mut body = start;
        let mut feet = feet;
        for k in 1..=50 {
            let next = Isometry3::translation(0.0, 0.0, 0.15 - 0.0002 * k as Real);
            feet = roll_feet(&body, &next, &feet, hind_right);
            body = next;
            model.update(&state_for(&body, &feet), hind_right, Instant::ZERO);
        }
        let error = (model.pose().translation.vector - moved.translation.vector).norm();
        assert!(error < 2e-5, "{error}");
    }
}
