//! The naive model (thesis 4.1): stance feet are ball joints fixed where they
//! landed, and the body pose is the rigid fit of their body-frame positions.

use crate::kinematics::RobotGeometry;
use crate::protocol::{LEGS, State};
use crate::rigid::fit_rigid;
use crate::time::Instant;
use crate::{Isometry3, Real, Vector3};

use super::*;

/// The naive model (thesis 4.1): stance feet are ball joints fixed where they landed.
#[derive(Clone, Copy, Debug)]
pub struct Naive {
    geometry: RobotGeometry,
    pose: Isometry3,
    /// World position of each planted foot's centre, recorded when it landed.
    anchors: [Option<Vector3>; LEGS],
    residual: Real,
}

impl Naive {
    /// A model that starts at `start`.
    pub fn new(geometry: RobotGeometry, start: Isometry3) -> Self {
        Naive {
            geometry,
            pose: start,
            anchors: [None; LEGS],
            residual: 0.0,
        }
    }

    /// RMS residual of the last fit, m: how far the feet disagree with a rigid motion.
    pub fn residual(&self) -> Real {
        self.residual
    }
}

impl Odometry for Naive {
    fn update(&mut self, state: &State, stance: [bool; LEGS], _now: Instant) {
        let feet = feet_in_body(&self.geometry, state);
        let mut from = [Vector3::zeros(); LEGS];
        let mut to = [Vector3::zeros(); LEGS];
        let mut n = 0;
        for i in 0..LEGS {
            if let (true, Some(anchor)) = (stance[i], self.anchors[i]) {
                from[n] = feet[i];
                to[n] = anchor;
                n += 1;
            }
        }
        // With fewer than three anchored feet (or a degenerate set) the pose holds.
        if let Ok(fit) = fit_rigid(&from[..n], &to[..n]) {
            self.pose = fit.transform;
            self.residual = fit.rms_residual;
        }
        for i in 0..LEGS {
            if !stance[i] {
                self.anchors[i] = None;
            } else if self.anchors[i].is_none() {
                self.anchors[i] = Some(self.pose.transform_point(&feet[i].into()).coords);
            }
        }
    }

    fn pose(&self) -> Isometry3 {
        self.pose
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::LITTLEDOG;
    use crate::odometry::testing::*;

    /// Moves the body over planted feet: the feet's body-frame positions come from
    /// the encoders; the naive model follows the body exactly (f32 encoders: within
    /// their rounding).
    #[test]
    fn the_naive_model_follows_a_body_moving_over_planted_feet() {
        let (start, feet) = standing();
        let mut model = Naive::new(LITTLEDOG, start);
        let mut body = start;
        for k in 0..100 {
            let t = k as Real * 0.01;
            body = Isometry3::from_parts(
                Vector3::new(0.02 * t, -0.01 * t, 0.15 + 0.01 * t).into(),
                UnitQuaternion::from_euler_angles(0.05 * t, -0.04 * t, 0.1 * t),
            );
            model.update(&state_for(&body, &feet), [true; 4], Instant::ZERO);
        }
        assert!(
            close(&model.pose(), &body, 1e-5),
            "{:?} vs {body:?}",
            model.pose()
        );
        assert!(model.residual() < 1e-5);
    }

    /// A lifted foot is forgotten and anchored again where it lands; with three feet
    /// planted the pose holds through the swing.
    #[test]
    fn the_naive_model_re_anchors_a_foot_that_stepped() {
        let (start, mut feet) = standing();
        let mut model = Naive::new(LITTLEDOG, start);
        model.update(&state_for(&start, &feet), [true; 4], Instant::ZERO);
        // FL swings 5 cm ahead; the body does not move.
        for k in 1..=10 {
            let mut swing = feet;
            swing[0].x += 0.005 * k as Real;
            swing[0].z += 0.02;
            model.update(
                &state_for(&start, &swing),
                [false, true, true, true],
                Instant::ZERO,
            );
        }
        feet[0].x += 0.05;
        model.update(&state_for(&start, &feet), [true; 4], Instant::ZERO);
        // Then the body moves 3 cm ahead over all four.
        let moved = Isometry3::translation(0.03, 0.0, 0.15);
        model.update(&state_for(&moved, &feet), [true; 4], Instant::ZERO);
        assert!(close(&model.pose(), &moved, 1e-5), "{:?}", model.pose());
    }
}
