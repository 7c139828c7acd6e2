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

mod drift;
pub mod excerpt;
mod fused;

pub use drift::YawDrift;
pub use fused::{Fused, FusedParams};

use crate::kinematics::{Leg, RobotGeometry};
use crate::protocol::{Command, LEGS, State};
use crate::rigid::fit_rigid;
use crate::time::Instant;
use crate::{Isometry3, Matrix3, Real, Rotation3, UnitQuaternion, Vector3};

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

/// Every estimator of [`ESTIMATORS`], in that order, to be run side by side.
#[derive(Clone, Copy, Debug)]
pub struct Estimators {
    naive: Naive,
    rolling: Rolling,
    kinodynamic: Kinodynamic,
    kinodynamic_euler: Kinodynamic,
    fused: Fused,
}

impl Estimators {
    /// All of them starting at `start`, the fused filter with the sensor figures
    /// `fused`.
    pub fn new(geometry: RobotGeometry, start: Isometry3, fused: FusedParams) -> Self {
        Estimators {
            naive: Naive::new(geometry, start),
            rolling: Rolling::new(geometry, start),
            kinodynamic: Kinodynamic::new(geometry, start, Scheme::Midpoint),
            kinodynamic_euler: Kinodynamic::new(geometry, start, Scheme::Euler),
            fused: Fused::new(geometry, start, fused),
        }
    }

    /// Each of them, in [`ESTIMATORS`] order.
    pub fn each(&mut self) -> [&mut dyn Odometry; ESTIMATORS.len()] {
        [
            &mut self.naive,
            &mut self.rolling,
            &mut self.kinodynamic,
            &mut self.kinodynamic_euler,
            &mut self.fused,
        ]
    }

    /// Every one takes a state ([`feed`]).
    pub fn update(&mut self, state: &State, stance: [bool; LEGS], command: Option<&Command>) {
        for model in self.each() {
            feed(model, state, stance, command);
        }
    }

    /// The fused filter, for what only it keeps (biases, the attitude filter's drift).
    pub fn fused(&self) -> &Fused {
        &self.fused
    }

    /// Their pose estimates, in [`ESTIMATORS`] order.
    pub fn poses(&self) -> [Isometry3; ESTIMATORS.len()] {
        [
            self.naive.pose(),
            self.rolling.pose(),
            self.kinodynamic.pose(),
            self.kinodynamic_euler.pose(),
            self.fused.pose(),
        ]
    }
}

/// One estimator of [`ESTIMATORS`], chosen by its name.
#[derive(Clone, Copy, Debug)]
#[allow(clippy::large_enum_variant)] // one per run, never moved in a loop
pub enum Model {
    /// `naive`.
    Naive(Naive),
    /// `rolling`.
    Rolling(Rolling),
    /// `kinodynamic` and `kinodynamic_euler`.
    Kinodynamic(Kinodynamic),
    /// `fused`.
    Fused(Fused),
}

impl Model {
    /// The estimator called `name`, starting at `start` (the fused filter with the
    /// sensor figures `fused`); `None` for a name not in [`ESTIMATORS`].
    pub fn named(
        name: &str,
        geometry: RobotGeometry,
        start: Isometry3,
        fused: FusedParams,
    ) -> Option<Model> {
        Some(match name {
            "naive" => Model::Naive(Naive::new(geometry, start)),
            "rolling" => Model::Rolling(Rolling::new(geometry, start)),
            "kinodynamic" => {
                Model::Kinodynamic(Kinodynamic::new(geometry, start, Scheme::Midpoint))
            }
            "kinodynamic_euler" => {
                Model::Kinodynamic(Kinodynamic::new(geometry, start, Scheme::Euler))
            }
            "fused" => Model::Fused(Fused::new(geometry, start, fused)),
            _ => return None,
        })
    }

    fn inner(&mut self) -> &mut dyn Odometry {
        match self {
            Model::Naive(m) => m,
            Model::Rolling(m) => m,
            Model::Kinodynamic(m) => m,
            Model::Fused(m) => m,
        }
    }
}

impl Odometry for Model {
    fn update(&mut self, state: &State, stance: [bool; LEGS], now: Instant) {
        self.inner().update(state, stance, now);
    }
    fn command(&mut self, command: &Command) {
        self.inner().command(command);
    }
    fn pose(&self) -> Isometry3 {
        match self {
            Model::Naive(m) => m.pose(),
            Model::Rolling(m) => m.pose(),
            Model::Kinodynamic(m) => m.pose(),
            Model::Fused(m) => m.pose(),
        }
    }
    fn covariance(&self) -> Option<Covariance> {
        match self {
            Model::Naive(m) => m.covariance(),
            Model::Rolling(m) => m.covariance(),
            Model::Kinodynamic(m) => m.covariance(),
            Model::Fused(m) => m.covariance(),
        }
    }
}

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
fn heading(q: &UnitQuaternion) -> Real {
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
    use crate::protocol::{Faults, JOINTS, PdGains};

    /// A command holding `targets` with the walking gains.
    fn walking(targets: [f32; JOINTS]) -> Command {
        Command {
            sequence: 0,
            sent_at: 0,
            targets,
            gains: [PdGains { kp: 20.0, kd: 0.1 }; JOINTS],
        }
    }

    /// A state whose encoders read the joint angles that put each foot centre at
    /// `feet` (world) with the body at `body`, and whose IMU reads `body`'s rotation.
    pub(super) fn state_for(body: &Isometry3, feet: &[Vector3; LEGS]) -> State {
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
    pub(super) fn standing() -> (Isometry3, [Vector3; LEGS]) {
        let body = Isometry3::translation(0.0, 0.0, 0.15);
        let feet = Leg::ALL.map(|leg| {
            let hip = LITTLEDOG.leg(leg).hip_roll_origin;
            let side = if leg.is_left() { 0.06 } else { -0.06 };
            Vector3::new(hip[0], hip[1] + side, LITTLEDOG.foot_radius)
        });
        (body, feet)
    }

    fn close(a: &Isometry3, b: &Isometry3, tolerance: Real) -> bool {
        (a.translation.vector - b.translation.vector).norm() < tolerance
            && a.rotation.angle_to(&b.rotation) < tolerance
    }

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

    /// The true motion of a spherical foot rolling without slip: its centre moves by
    /// r (Δθ × n) as its lower leg turns by Δθ. Built by fixed-point iteration of the
    /// leg's inverse kinematics, so the test does not reuse the model's own update.
    fn roll_feet(
        before: &Isometry3,
        after: &Isometry3,
        feet: &[Vector3; LEGS],
        planted: [bool; LEGS],
    ) -> [Vector3; LEGS] {
        let shin = |body: &Isometry3, leg: Leg, centre: Vector3| {
            let local = body.inverse_transform_point(&centre.into()).coords;
            let q = LITTLEDOG.leg(leg).inverse(local).expect("reachable");
            let lower =
                Rotation3::from_matrix_unchecked(LITTLEDOG.leg(leg).pose(q).lower_leg_rotation);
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

    /// Standing still with a biased gyro and accelerometer: the fused filter learns
    /// the gyro bias from the legs and the attitude filter, and holds its pose.
    #[test]
    fn the_fused_filter_learns_a_gyro_bias_standing_still() {
        let (start, feet) = standing();
        let mut model = Fused::new(LITTLEDOG, start, FusedParams::LITTLEDOG);
        let bias = Vector3::new(0.008, -0.006, 0.004);
        let mut state = state_for(&start, &feet);
        state.angular_rate = [bias.x as f32, bias.y as f32, bias.z as f32];
        state.linear_acceleration = [0.02, -0.01, 9.81];
        for k in 0..3000 {
            model.update(&state, [true; 4], Instant::from_micros(10_000 * k));
        }
        let error = (model.pose().translation.vector - start.translation.vector).norm();
        let bias_error = (model.gyro_bias() - bias).norm();
        std::eprintln!("fused standing 30 s: {error:.2e} m off, gyro bias off by {bias_error:.2e}");
        assert!(error < 2e-3, "{error}");
        assert!(bias_error < 1e-3, "{:?}", model.gyro_bias());
        assert!(model.pose().rotation.angle_to(&start.rotation) < 2e-3);
        assert!(model.covariance().is_some());
    }

    /// A foot force sensor that has drifted by −10 N reads that in the air: after a
    /// few swings the fused filter holds that offset (and takes it off the foot's
    /// readings in stance), the sensors that did not drift stay at zero.
    #[test]
    fn the_fused_filter_zeroes_a_drifting_foot_force_sensor_in_swing() {
        let (start, feet) = standing();
        let mut model = Fused::new(LITTLEDOG, start, FusedParams::LITTLEDOG);
        let mut state = state_for(&start, &feet);
        for k in 0..400 {
            // FR swings for 0.4 s of every second, reading its −10 N offset.
            let swinging = k % 100 < 40;
            state.foot_forces = [7.0, if swinging { -10.0 } else { -3.0 }, 7.0, 7.0];
            model.update(
                &state,
                [true, !swinging, true, true],
                Instant::from_micros(10_000 * k),
            );
        }
        let offsets = model.force_offsets();
        assert!((offsets[1] + 10.0).abs() < 0.5, "{offsets:?}");
        assert_eq!([offsets[0], offsets[2], offsets[3]], [0.0; 3]);
    }

    /// Standing a minute while the robot's attitude filter turns away at 1°/min:
    /// the fused filter measures that drift (the legs say the body is still) and
    /// keeps the body's heading; a filter that never counts a still spell follows the
    /// attitude filter away.
    #[test]
    fn the_fused_filter_takes_the_attitude_filters_yaw_drift_out() {
        let (start, feet) = standing();
        let rate = (1.0 as Real).to_radians() / 60.0;
        let heading_after_a_minute = |params: FusedParams| {
            let mut model = Fused::new(LITTLEDOG, start, params);
            let mut state = state_for(&start, &feet);
            for k in 0..6000 {
                let drift =
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rate * k as Real * 0.01);
                let q = (drift * start.rotation).quaternion().coords;
                state.orientation = [q.w as f32, q.x as f32, q.y as f32, q.z as f32];
                model.update(&state, [true; 4], Instant::from_micros(10_000 * k));
            }
            model.pose().rotation.angle_to(&start.rotation).to_degrees()
        };
        let measured = heading_after_a_minute(FusedParams::LITTLEDOG);
        let never_still = heading_after_a_minute(FusedParams {
            still_time: Real::INFINITY,
            ..FusedParams::LITTLEDOG
        });
        std::eprintln!(
            "heading off after a minute: {measured:.3}° measured, {never_still:.3}° not"
        );
        assert!(measured < 0.05, "{measured}");
        assert!(never_still > 0.7, "{never_still}");
    }

    /// A command whose PD targets make each leg's motors push its foot down on the
    /// ground by `loads` (N, along the body's z) at the joint angles of `state`:
    /// `τ = −Jcᵀ f`, held by targets `τ / kp` beyond the encoders.
    fn holding(state: &State, loads: [Real; LEGS]) -> Command {
        let q = state.joint_angles.map(|a| a as Real);
        let mut targets = state.joint_angles;
        for leg in Leg::ALL {
            let i = leg.index();
            let c = rolling_constraint(&LITTLEDOG, leg, &q, &[0.0; 12], Vector3::z());
            let torque = -(c.contact_jacobian.transpose() * Vector3::new(0.0, 0.0, loads[i]));
            for k in 0..3 {
                targets[3 * i + k] += (torque[k] / 20.0) as f32;
            }
        }
        walking(targets)
    }

    /// A standing robot, four feet planted by the gait, whose front-right foot slides
    /// 2 cm forward in a second: told by the joints' torques that the ground does not
    /// push that foot, the fused filter does not believe it and stays put; told it
    /// carries its share, the filter is dragged along.
    #[test]
    fn the_fused_filter_ignores_a_planted_foot_the_ground_does_not_push() {
        let (start, feet) = standing();
        let drift = |fr_load: Real| {
            let mut model = Fused::new(LITTLEDOG, start, FusedParams::LITTLEDOG);
            for k in 0..200u64 {
                let mut moved = feet;
                let s = (k as Real / 100.0 - 0.5).clamp(0.0, 1.0);
                moved[Leg::FrontRight.index()].x += 0.02 * s;
                let state = state_for(&start, &moved);
                model.command(&holding(&state, [7.0, fr_load, 7.0, 7.0]));
                model.update(&state, [true; 4], Instant::from_micros(10_000 * k));
            }
            (model.pose().translation.vector - start.translation.vector).norm()
        };
        let (unloaded, loaded) = (drift(0.0), drift(7.0));
        std::eprintln!("a sliding planted foot: {unloaded:.2e} m unloaded, {loaded:.2e} m loaded");
        assert!(unloaded < 2e-4, "{unloaded}");
        assert!(loaded > 10.0 * unloaded, "{loaded} vs {unloaded}");
    }

    /// A standing robot whose knees' PD targets sweep across the joints (the motors
    /// cross their gears' dead bands while the joints stay put: the encoders move by
    /// a whole band): told the targets, the fused filter takes the band out and
    /// stays where it is; not told, it reads the sweep as motion.
    #[test]
    fn the_fused_filter_takes_a_gear_changing_sides_for_no_motion() {
        let (start, feet) = standing();
        let truth = state_for(&start, &feet);
        let h = FusedParams::LITTLEDOG.backlash_half_band as f32;
        let knees = [2, 5, 8, 11];
        let drift = |told: bool| {
            let mut model = Fused::new(LITTLEDOG, start, FusedParams::LITTLEDOG);
            for k in 0..400u64 {
                // The target from 3 half bands above the joint to 3 below, over
                // 0.6 s from 1 s on; the motor follows it within the band
                // (the HIL's backlash model).
                let s = ((k as f32 - 100.0) / 60.0).clamp(0.0, 1.0);
                let offset = 3.0 * h * (1.0 - 2.0 * s);
                let mut state = truth;
                let mut targets = truth.joint_angles;
                for &j in &knees {
                    targets[j] += offset;
                    state.joint_angles[j] += offset.clamp(-h, h);
                }
                if told {
                    model.command(&walking(targets));
                }
                model.update(&state, [true; 4], Instant::from_micros(10_000 * k));
            }
            (model.pose().translation.vector - start.translation.vector).norm()
        };
        let (told, blind) = (drift(true), drift(false));
        std::eprintln!("gears change sides: {told:.2e} m told the targets, {blind:.2e} m not");
        assert!(told < 5e-4, "{told}");
        assert!(blind > 4.0 * told, "{blind} vs {told}");
    }

    /// A standing robot whose front-left foot creeps forward at 2 cm/s for 2 s (too
    /// slowly for the χ² gate to see at any one sample): the filter's creep
    /// weighting, which compares each foot's averaged innovation with the other
    /// planted feet's, lets the body follow it less than half as far as without it
    /// (a third as far with the earlier 0.2 s average and 7 mm/s scale).
    #[test]
    fn the_fused_filter_discounts_a_creeping_foot() {
        let (start, feet) = standing();
        let drift = |params: FusedParams| {
            let mut model = Fused::new(LITTLEDOG, start, params);
            for k in 0..200u64 {
                let mut moved = feet;
                moved[0].x += 0.02 * k as Real * 0.01;
                let state = state_for(&start, &moved);
                model.update(&state, [true; 4], Instant::from_micros(10_000 * k));
            }
            (model.pose().translation.vector - start.translation.vector).norm()
        };
        let weighted = drift(FusedParams::LITTLEDOG);
        let plain = drift(FusedParams {
            creep_speed: 1e3,
            ..FusedParams::LITTLEDOG
        });
        std::eprintln!(
            "a foot creeping 4 cm: body off by {weighted:.2e} m weighted, {plain:.2e} m not"
        );
        assert!(plain > 2e-3, "{plain}");
        assert!(weighted < plain / 2.0, "{weighted} vs {plain}");
    }

    /// One accelerometer sample of a 30 g shock throws the fused filter's velocity
    /// 3 m/s off: every planted foot is then gated out, and after 10 ticks of that
    /// the filter lets its velocity go and the legs take it back, instead of the
    /// estimate running away for good.
    #[test]
    fn the_fused_filter_recovers_from_a_shock_that_gates_out_every_foot() {
        let (start, feet) = standing();
        let state = state_for(&start, &feet);
        let mut model = Fused::new(LITTLEDOG, start, FusedParams::LITTLEDOG);
        let mut at_half_second = None;
        for k in 0..400u64 {
            let mut s = state;
            if k == 100 {
                s.linear_acceleration[0] = 300.0;
            }
            model.update(&s, [true; 4], Instant::from_micros(10_000 * k));
            if k == 150 {
                at_half_second = Some(model.pose().translation.vector);
            }
        }
        let settled = at_half_second.unwrap();
        let end = model.pose().translation.vector;
        std::eprintln!(
            "shock: {} recoveries, velocity {:.2e} m/s after 3 s, moved {:.2e} m in the last 2.5 s",
            model.recoveries(),
            model.velocity().norm(),
            (end - settled).norm()
        );
        assert_eq!(model.recoveries(), 1);
        assert!(model.velocity().norm() < 0.01, "{:?}", model.velocity());
        assert!((end - settled).norm() < 0.01, "{settled:?} -> {end:?}");
    }
}
