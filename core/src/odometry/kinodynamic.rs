//! The kinodynamic rolling-contact model (thesis 4.3): the stance legs' closed-chain
//! velocity constraints, solved each tick for the body twist and integrated.

use crate::kinematics::{Leg, RobotGeometry};
use crate::protocol::{LEGS, State};
use crate::time::Instant;
use crate::{Isometry3, Matrix3, Real, UnitQuaternion, Vector3};

use super::*;

/// How [`Kinodynamic`] turns joint motion into a body motion each tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scheme {
    /// The thesis's: joint velocities by a backward difference, Jacobians at the
    /// tick's end, the twist integrated by a first-order (Euler) step.
    Euler,
    /// Better conditioned: Jacobians and the ground normal at the tick's midpoint
    /// posture (second-order in the tick), the twist integrated exactly on SE(3)
    /// by its exponential, joint steps smoothed over two ticks.
    Midpoint,
}

/// The kinodynamic rolling-contact model (thesis 4.3): the closed-chain velocity
/// constraints of the stance legs, solved each tick for the body's twist.
///
/// A planted spherical foot rolls without slipping, so its contact point does not
/// move. In the body frame, with foot centre `f`, leg Jacobian `J` (centre) and
/// `Jω` (the lower leg's angular velocity), joint velocities `q̇` and ground normal
/// `n`, that is, per stance foot, three equations in the body twist `(v, ω)`:
///
/// `v − [f − r n]× ω = −J q̇ + r (Jω q̇) × n`
///
/// Three stance feet give 9 equations for the 6 unknowns (four give 12): solved by
/// least squares through the normal equations. With fewer than three the rotation
/// about the line through the feet is not determined: the gyro then gives `ω`
/// and the legs `v` alone.
#[derive(Clone, Copy, Debug)]
pub struct Kinodynamic {
    geometry: RobotGeometry,
    scheme: Scheme,
    pose: Isometry3,
    last: Option<([Real; 12], Instant)>,
    /// The previous tick's joint step and stance set (Midpoint's smoothing).
    last_step: Option<([Real; 12], [bool; LEGS])>,
}

impl Kinodynamic {
    /// A model integrating with `scheme`, starting at `start`.
    pub fn new(geometry: RobotGeometry, start: Isometry3, scheme: Scheme) -> Self {
        Kinodynamic {
            geometry,
            scheme,
            pose: start,
            last: None,
            last_step: None,
        }
    }

    /// The body twist `(v, ω)` in the body frame from joint angles `q` and joint
    /// velocities `dq`, the stance set, the body-frame ground normal and the gyro.
    fn twist(
        &self,
        q: &[Real; 12],
        dq: &[Real; 12],
        stance: [bool; LEGS],
        normal: Vector3,
        gyro: Vector3,
    ) -> Option<(Vector3, Vector3)> {
        let mut ata = nalgebra::Matrix6::<Real>::zeros();
        let mut atb = nalgebra::Vector6::<Real>::zeros();
        let mut rows = [(Vector3::zeros(), Vector3::zeros()); LEGS];
        let mut n = 0;
        for leg in Leg::ALL {
            if !stance[leg.index()] {
                continue;
            }
            let c = rolling_constraint(&self.geometry, leg, q, dq, normal);
            rows[n] = (c.lever, c.b);
            n += 1;
        }
        if n == 0 {
            return None;
        }
        if n < 3 {
            // v = b + [lever]× ω, ω from the gyro: the mean over the stance feet.
            let mut v = Vector3::zeros();
            for (lever, b) in &rows[..n] {
                v += b + lever.cross(&gyro) * -1.0;
            }
            return Some((v / n as Real, gyro));
        }
        for (lever, b) in &rows[..n] {
            // A = [I, −[lever]×]; −[lever]× ω = ω × lever.
            let mut a = nalgebra::Matrix3x6::<Real>::zeros();
            a.fixed_view_mut::<3, 3>(0, 0)
                .copy_from(&Matrix3::identity());
            a.fixed_view_mut::<3, 3>(0, 3)
                .copy_from(&(-lever.cross_matrix()));
            ata += a.transpose() * a;
            atb += a.transpose() * b;
        }
        let x = ata.cholesky()?.solve(&atb);
        Some((
            Vector3::new(x[0], x[1], x[2]),
            Vector3::new(x[3], x[4], x[5]),
        ))
    }
}

impl Odometry for Kinodynamic {
    fn update(&mut self, state: &State, stance: [bool; LEGS], now: Instant) {
        let q: [Real; 12] = core::array::from_fn(|j| state.joint_angles[j] as Real);
        let Some((before, then)) = self.last.replace((q, now)) else {
            return;
        };
        let dt = match now.checked_since(then) {
            Some(d) if d.secs() > 0.0 => d.secs(),
            _ => return,
        };
        let gyro = Vector3::new(
            state.angular_rate[0] as Real,
            state.angular_rate[1] as Real,
            state.angular_rate[2] as Real,
        );
        let step: [Real; 12] = core::array::from_fn(|j| q[j] - before[j]);
        let (at, step) = match self.scheme {
            Scheme::Euler => (q, step),
            Scheme::Midpoint => {
                let mid = core::array::from_fn(|j| 0.5 * (q[j] + before[j]));
                // Backlash and quantisation make single steps jumpy: average this
                // step with the last one (a two-tick moving average of q̇), for the
                // legs that were planted then too (a landing leg's last step was
                // its swing).
                let smoothed = match self.last_step {
                    Some((last, planted)) => core::array::from_fn(|j| {
                        if planted[j / 3] {
                            0.5 * (step[j] + last[j])
                        } else {
                            step[j]
                        }
                    }),
                    None => step,
                };
                self.last_step = Some((step, stance));
                (mid, smoothed)
            }
        };
        let dq = step.map(|s| s / dt);
        let normal = self.pose.rotation.inverse() * Vector3::z();
        let Some((v, w)) = self.twist(&at, &dq, stance, normal, gyro) else {
            return;
        };
        let increment = match self.scheme {
            Scheme::Euler => Isometry3::from_parts(
                (v * dt).into(),
                UnitQuaternion::from_quaternion(nalgebra::Quaternion::from_parts(
                    1.0,
                    w * (0.5 * dt),
                )),
            ),
            Scheme::Midpoint => se3_exp(v * dt, w * dt),
        };
        self.pose *= increment;
    }

    fn pose(&self) -> Isometry3 {
        self.pose
    }
}

/// The exponential of a body twist (`rho` translation part, `phi` rotation part).
fn se3_exp(rho: Vector3, phi: Vector3) -> Isometry3 {
    let angle = phi.norm();
    let rotation = UnitQuaternion::from_scaled_axis(phi);
    let k = phi.cross_matrix();
    // V = I + (1 − cos θ)/θ² K + (θ − sin θ)/θ³ K²; its series near θ = 0.
    let (a, b) = if angle > 1e-4 {
        let a2 = angle * angle;
        (
            (1.0 - crate::math::cos(angle)) / a2,
            (angle - crate::math::sin(angle)) / (a2 * angle),
        )
    } else {
        (
            0.5 - angle * angle / 24.0,
            1.0 / 6.0 - angle * angle / 120.0,
        )
    };
    let v = Matrix3::identity() + k * a + k * k * b;
    Isometry3::from_parts((v * rho).into(), rotation)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::LITTLEDOG;
    use crate::odometry::testing::*;

    /// The kinodynamic model on a rolling motion with exact encoders and gyro: both
    /// schemes follow it (they differ on noisy encoders, which the HIL has).
    #[test]
    fn the_kinodynamic_model_follows_rolling_feet() {
        let (start, mut feet) = standing();
        let mut euler = Kinodynamic::new(LITTLEDOG, start, Scheme::Euler);
        let mut midpoint = Kinodynamic::new(LITTLEDOG, start, Scheme::Midpoint);
        let mut body = start;
        for k in 0..=200 {
            let t = k as Real / 200.0;
            let next = Isometry3::from_parts(
                Vector3::new(0.04 * t, 0.01 * t, 0.15 - 0.01 * t).into(),
                UnitQuaternion::from_euler_angles(0.02 * t, 0.05 * t, 0.1 * t),
            );
            feet = roll_feet(&body, &next, &feet, [true; 4]);
            body = next;
            let mut state = state_for(&body, &feet);
            let now = Instant::from_micros(10_000 * k as u64);
            // The gyro: the body's angular rate in its own frame.
            let rate = UnitQuaternion::from_euler_angles(0.02, 0.05, 0.1).scaled_axis() / 2.0;
            state.angular_rate = [rate.x as f32, rate.y as f32, rate.z as f32];
            euler.update(&state, [true; 4], now);
            midpoint.update(&state, [true; 4], now);
        }
        let error = |m: &dyn Odometry| {
            (m.pose().translation.vector - body.translation.vector).norm()
                + m.pose().rotation.angle_to(&body.rotation) * 0.1
        };
        std::eprintln!(
            "euler {:.2e}, midpoint {:.2e}",
            error(&euler),
            error(&midpoint)
        );
        assert!(
            error(&midpoint) < 2e-4,
            "midpoint off by {}",
            error(&midpoint)
        );
        assert!(error(&euler) < 2e-4, "euler off by {}", error(&euler));
    }
}
