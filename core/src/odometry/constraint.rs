//! One stance foot's rolling-contact constraint on the body twist (thesis 4.3),
//! which the kinodynamic model solves and the fused filter measures.

use crate::kinematics::{Leg, RobotGeometry};
use crate::{Matrix3, Real, Vector3};

/// One stance foot's rolling-contact constraint on the body twist, body frame:
/// `v + lever × ω = b` (see [`Kinodynamic`]), and the leg Jacobian it came from.
#[derive(Clone, Copy, Debug)]
pub(crate) struct RollingConstraint {
    /// From the body origin to the contact point, `f − r n`.
    pub lever: Vector3,
    /// `−J q̇ + r (Jω q̇) × n`.
    pub b: Vector3,
    /// d(foot centre)/dq of the leg.
    pub jacobian: Matrix3,
    /// d(the foot's material point at the contact)/dq: the centre's, plus the
    /// shin's turn about it, `J + r [n]× Jω`. A force `f` on the foot there loads
    /// the joints by `Jcᵀ f`.
    pub contact_jacobian: Matrix3,
}

/// The constraint of `leg` at joint angles `q` and velocities `dq` (all twelve),
/// with the ground normal `normal` in the body frame.
pub(crate) fn rolling_constraint(
    geometry: &RobotGeometry,
    leg: Leg,
    q: &[Real; 12],
    dq: &[Real; 12],
    normal: Vector3,
) -> RollingConstraint {
    let i = leg.index();
    let g = geometry.leg(leg);
    let ql = [q[3 * i], q[3 * i + 1], q[3 * i + 2]];
    let dql = Vector3::new(dq[3 * i], dq[3 * i + 1], dq[3 * i + 2]);
    let pose = g.pose(ql);
    let jacobian = g.jacobian(ql);
    let angular = Vector3::x() * dql[0] + pose.pitch_axis * (dql[1] + dql[2]);
    let r = geometry.foot_radius;
    let turn = Matrix3::from_columns(&[Vector3::x(), pose.pitch_axis, pose.pitch_axis]);
    RollingConstraint {
        lever: pose.foot_center - normal * r,
        b: -(jacobian * dql) + angular.cross(&normal) * r,
        jacobian,
        contact_jacobian: jacobian + normal.cross_matrix() * turn * r,
    }
}
