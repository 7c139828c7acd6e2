//! Fixtures the odometry models' tests share: states for a body over given feet,
//! feet rolled without slip, walking commands.

use crate::kinematics::{LITTLEDOG, Leg};
use crate::protocol::{Command, Faults, JOINTS, LEGS, PdGains, State};
use crate::{Isometry3, Real, Rotation3, UnitQuaternion, Vector3};

/// A command holding `targets` with the walking gains.
pub(crate) fn walking(targets: [f32; JOINTS]) -> Command {
    Command {
        sequence: 0,
        sent_at: 0,
        targets,
        gains: [PdGains { kp: 20.0, kd: 0.1 }; JOINTS],
    }
}

/// A state whose encoders read the joint angles that put each foot centre at
/// `feet` (world) with the body at `body`, and whose IMU reads `body`'s rotation.
pub(crate) fn state_for(body: &Isometry3, feet: &[Vector3; LEGS]) -> State {
    let mut joint_angles = [0.0f32; JOINTS];
    for leg in Leg::ALL {
        let local = body
            .inverse_transform_point(&feet[leg.index()].into())
            .coords;
        let q = LITTLEDOG.leg(leg).inverse(local).expect("reachable");
        for j in 0..3 {
            joint_angles[3 * leg.index() + j] = q[j] as f32;
        }
    }
    let q = body.rotation.quaternion();
    State {
        robot_time: 0,
        sequence: 0,
        command_echo: 0,
        joint_angles,
        orientation: [q.w as f32, q.i as f32, q.j as f32, q.k as f32],
        angular_rate: [0.0; 3],
        linear_acceleration: [0.0, 0.0, 9.81],
        foot_forces: [7.0; LEGS],
        ir_range: None,
        battery_voltage: 8.4,
        faults: Faults::NONE,
    }
}

/// The stance feet's centres under a body at the origin, 15 cm up.
pub(crate) fn standing() -> (Isometry3, [Vector3; LEGS]) {
    let body = Isometry3::translation(0.0, 0.0, 0.15);
    let feet = Leg::ALL.map(|leg| {
        let hip = LITTLEDOG.leg(leg).hip_roll_origin;
        let side = if leg.is_left() { 0.06 } else { -0.06 };
        Vector3::new(hip[0], hip[1] + side, LITTLEDOG.foot_radius)
    });
    (body, feet)
}

pub(crate) fn close(a: &Isometry3, b: &Isometry3, tolerance: Real) -> bool {
    (a.translation.vector - b.translation.vector).norm() < tolerance
        && a.rotation.angle_to(&b.rotation) < tolerance
}

/// The true motion of a spherical foot rolling without slip: its centre moves by
/// r (Δθ × n) as its lower leg turns by Δθ. Built by fixed-point iteration of the
/// leg's inverse kinematics, so the test does not reuse the model's own update.
pub(crate) fn roll_feet(
    before: &Isometry3,
    after: &Isometry3,
    feet: &[Vector3; LEGS],
    planted: [bool; LEGS],
) -> [Vector3; LEGS] {
    let shin = |body: &Isometry3, leg: Leg, centre: Vector3| {
        let local = body.inverse_transform_point(&centre.into()).coords;
        let q = LITTLEDOG.leg(leg).inverse(local).expect("reachable");
        let lower = Rotation3::from_matrix_unchecked(LITTLEDOG.leg(leg).pose(q).lower_leg_rotation);
        body.rotation * UnitQuaternion::from_rotation_matrix(&lower)
    };
    let mut out = *feet;
    for leg in Leg::ALL {
        let i = leg.index();
        if !planted[i] {
            continue;
        }
        let from = shin(before, leg, feet[i]);
        let mut centre = feet[i];
        for _ in 0..20 {
            let turn = (shin(after, leg, centre) * from.inverse()).scaled_axis();
            centre = feet[i] + turn.cross(&Vector3::z()) * LITTLEDOG.foot_radius;
        }
        out[i] = centre;
    }
    out
}
