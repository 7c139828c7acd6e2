//! Dead reckoning of the body pose from the legs (thesis chapter 4).
//!
//! Each model is its own type behind one small trait, [`Odometry`]: it takes every
//! robot state with the stance set the gait reports and the time, and keeps a body
//! pose estimate (body → world). They need no storage beyond their own fields and
//! read no clock, so a recorded run replays through them to the same numbers on
//! every target.
//!
//! - [`Naive`] (thesis 4.1): stance feet are fixed ball joints. A foot's world
//!   position is recorded when it lands; the body pose is the rigid-transform fit of
//!   the stance feet's body-frame positions (forward kinematics) to those recorded
//!   world positions, with three stance feet or more.
//! - [`Rolling`] (thesis 4.2): the feet are spheres that roll on the ground. The body
//!   orientation comes from the robot's attitude filter (the IMU); the ground normal
//!   from a plane through the stance feet; each stance foot's centre moves as the
//!   sphere rolls on the plane (its contact point travels along the arc), and the body
//!   position is the least-squares fit over all stance feet, so one stance foot is
//!   enough.
//! - [`Kinodynamic`] (thesis 4.3): the stance legs' closed-chain velocity
//!   constraints under rolling contact, solved each tick for the body twist and
//!   integrated, by the thesis's Euler [`Scheme`] or a better-conditioned one.
//! - [`Fused`]: an error-state EKF, IMU propagation corrected by the legs'
//!   rolling-contact velocity, with derived covariances, contact weighting by foot
//!   force, a slip gate and gyro and accelerometer biases.

mod constraint;
mod drift;
mod estimators;
pub mod excerpt;
mod fused;
mod kinodynamic;
mod naive;
mod rolling;
#[cfg(test)]
mod testing;

pub(crate) use constraint::{RollingConstraint, rolling_constraint};
pub use drift::YawDrift;
pub use estimators::{Estimators, Model};
pub use fused::{Fused, FusedParams};
pub use kinodynamic::{Kinodynamic, Scheme};
pub use naive::Naive;
pub use rolling::Rolling;

use crate::kinematics::{Leg, RobotGeometry};
use crate::protocol::{Command, LEGS, State};
use crate::time::Instant;
use crate::{Isometry3, Real, UnitQuaternion, Vector3};

/// The estimators by the names evaluations and benchmarks report them under, in
/// that order: `kinodynamic` is [`Kinodynamic`] with [`Scheme::Midpoint`],
/// `kinodynamic_euler` with the thesis's [`Scheme::Euler`]; `fused` is [`Fused`].
pub const ESTIMATORS: [&str; 5] = [
    "naive",
    "rolling",
    "kinodynamic",
    "kinodynamic_euler",
    "fused",
];

/// Hands `model` a state as recordings and the loop have it: the command it echoes
/// (PD targets and gains), if known, then the state with its stance set, stamped with
/// the robot's clock.
pub fn feed(
    model: &mut dyn Odometry,
    state: &State,
    stance: [bool; LEGS],
    command: Option<&Command>,
) {
    if let Some(command) = command {
        model.command(command);
    }
    model.update(state, stance, Instant::from_micros(state.robot_time));
}

/// A 6×6 covariance: rotation (rad, as a rotation vector) then position (m).
pub type Covariance = nalgebra::Matrix6<Real>;

/// What every odometry model does.
pub trait Odometry {
    /// Takes one robot state, with the feet the gait holds planted and the time.
    fn update(&mut self, state: &State, stance: [bool; LEGS], now: Instant);
    /// The command the robot's PD loops execute while the next states are sampled
    /// (the one [`State::command_echo`] names), for models that read each gear's
    /// load direction and each leg's load from its targets and gains. The others
    /// ignore it.
    fn command(&mut self, _command: &Command) {}
    /// The body pose estimate, body → world.
    fn pose(&self) -> Isometry3;
    /// The covariance of [`Odometry::pose`], if the model keeps one.
    fn covariance(&self) -> Option<Covariance> {
        None
    }
}

/// The robot's joint angles in the core's scalar, per leg.
fn leg_angles(state: &State, leg: Leg) -> [Real; 3] {
    let i = 3 * leg.index();
    [0, 1, 2].map(|j| state.joint_angles[i + j] as Real)
}

/// A wire quaternion `[w, x, y, z]` as a unit quaternion (normalised).
pub fn from_wxyz(q: [f32; 4]) -> UnitQuaternion {
    let [w, x, y, z] = q.map(|v| v as Real);
    UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z))
}

/// The attitude filter's orientation, body → world.
pub fn imu_orientation(state: &State) -> UnitQuaternion {
    from_wxyz(state.orientation)
}

/// The heading of an orientation (body → world): the angle of the body's x axis
/// about the world's z, rad.
pub fn heading(q: &UnitQuaternion) -> Real {
    let x = q * Vector3::x();
    crate::math::atan2(x.y, x.x)
}

/// The rotation that turns the attitude filter's frame into the world's, given both
/// orientations at one instant: about z only. The filter measures roll and pitch
/// against gravity, as the world is; only its heading has an arbitrary zero (and
/// one sample's tilt noise would otherwise stay in every later estimate).
pub fn attitude_alignment(world: &UnitQuaternion, attitude: &UnitQuaternion) -> UnitQuaternion {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), heading(world) - heading(attitude))
}

/// Foot centres in the body frame, by forward kinematics, in [`Leg`] order.
pub fn feet_in_body(geometry: &RobotGeometry, state: &State) -> [Vector3; LEGS] {
    Leg::ALL.map(|leg| geometry.leg(leg).foot_position(leg_angles(state, leg)))
}
