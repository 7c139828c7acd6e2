//! The fused estimator: an error-state extended Kalman filter that propagates the
//! body with the IMU and corrects it with the stance legs' kinematics.
//!
//! State: position `p` and velocity `v` in the world, orientation `R` (body →
//! world), gyro bias `b_g` and accelerometer bias `b_a`. The error state is
//! `[δp, δv, δθ, δb_g, δb_a]` (15), with `R = R̂ exp(δθ)` (the orientation error in the
//! body frame), as in the error-state filters of Pronto and the MIT Cheetah.
//!
//! - **Propagation** (each state, dt from the robot's clock): `ω = gyro − b_g`,
//!   `a = R (accel − b_a) + g`; `p += v dt + a dt²/2`, `v += a dt`, `R ← R exp(ω dt)`.
//!   Process noise from the IMU's noise densities and bias random walks.
//! - **Leg measurement**, per stance foot: the rolling-contact constraint of the
//!   kinodynamic model, `v_b + lever × ω = b`, measures the body-frame velocity.
//!   With `ω = gyro − b_g` it reads `y = b + lever × gyro = Rᵀ v + [lever]× b_g`:
//!   the legs observe velocity, tilt (through `Rᵀ v` under gravity's pull on `v`)
//!   and, from feet at different levers, all three gyro biases.
//! - **Its covariance is derived, not tuned**: joint velocities are backward
//!   differences of encoder angles with noise σ_q each, so `Σ_q̇ = 2σ_q²/dt² I`
//!   (per joint: see backlash below), and
//!   `Σ_y = J Σ_q̇ Jᵀ + [lever]× Σ_gyro [lever]×ᵀ + σ_foot² I`, where the last term is the foot's own motion in stance (rolling it does not model, settling) and what the gears' play leaves in the joint velocities.
//! - **Backlash**: the encoders are motor-side, behind the gears. Told the PD
//!   targets ([`Odometry::command`]), the filter reads each joint's load direction
//!   (the sign of target − encoder) and puts the joint half a band from its motor,
//!   away from the target; a joint loaded the same way at both samples keeps the
//!   same gear error, which the difference cancels. Inside its band (the motor at
//!   the target, no torque through the gear) a joint stays where the gear left it:
//!   still half a band from the motor on the side it was last loaded, not at the
//!   band's middle (on the HIL's crawl, 0.89–0.99 of a half band at the first
//!   sample inside, 0.4–0.8 mid-spell, and 98 % of hip-roll spells end on the side
//!   they began). So it starts from that side, and its velocity's variance grows by
//!   `(κ h)²` for what it moves within the band ([`FusedParams::band_motion`] κ of
//!   the half band `h`). A free hip joint (roll or pitch) of a planted leg moves
//!   with the leg's closure: it takes the velocity that keeps the foot where the
//!   state moves the body (least squares over its column of the contact Jacobian),
//!   its angle follows within the band, and the leg measures the body along its
//!   other directions only. Where the stance needs little tangential force
//!   (a slippery floor) the hips sit inside their bands for a third of it and
//!   wander across them, unseen by their encoders. A knee keeps its side (its
//!   closure reading does worse: docs/odometry.md) and, coming out on the other
//!   side, has crossed the whole band unseen, `(2h)²`. A joint whose load
//!   flips between two samples changes its gear error by twice the band's
//!   uncertainty.
//! - **Attitude**: the robot's own attitude filter (aligned to the start pose)
//!   measures the orientation error with its tilt noise; its slow yaw drift is
//!   measured whenever the robot stands still ([`YawDrift`]) and taken out, and what
//!   is left counts as noise. Without it the legs' apparent rotation (feet that roll
//!   unevenly) walks the yaw gyro bias away.
//! - **Contact**: the gait's stance set, weighed by the load each planted foot
//!   carries, and its covariance grows by 1/p for a contact probability p. Told the
//!   commands ([`Odometry::command`]: PD targets and gains), the filter reads the
//!   load from the joints: the PD torques `τ = kp (target − encoder) − kd q̇` (the
//!   encoders are motor-side, where the PD acts, so backlash does not enter; zero
//!   for a gear inside its band) hold the foot's ground force,
//!   `f = −Jcᵀ⁻¹ τ` (massless legs; `Jc` the Jacobian of the foot's material point at
//!   the contact), to within the encoders' resolution times kp: a tenth of a newton
//!   where a foot carries 5–15 N. Its load along the ground normal, `f_n`, counts as
//!   `p = f_n² / (f_n² + l²)` with [`FusedParams::load_half`] `l`, and a velocity
//!   spans two samples, so the smaller of the two loads counts (the first sample of a
//!   stance, its foot still landing, counts for nothing); a foot the ground does not
//!   push is not used. Not told the commands, the filter falls back to the foot
//!   force sensors: a planted foot reading below [`FusedParams::contact_force`]
//!   counts with probability [`FusedParams::unloaded_probability`]. They drift
//!   (LittleDog's by newtons a minute, as much as a foot's load): each one's offset
//!   is what it reads in the air, averaged over its swings
//!   ([`FusedParams::force_zero_time`]), and is taken off before the comparison.
//! - **Slip**: a foot whose innovation's Mahalanobis distance exceeds the χ²(3)
//!   gate is not used that tick (counted: [`Fused::rejected`]). A foot that creeps
//!   (millimetres a stance, too slowly for the gate at any one sample) shows in its
//!   innovations averaged over [`FusedParams::creep_time`]: where that average
//!   strays from the other planted feet's, the foot is down-weighted by a Cauchy
//!   weight of scale [`FusedParams::creep_speed`] (the filter's state cannot make
//!   all feet stray at once, so a biased state weighs none of them down).
//! - **Lock-out**: should every planted foot be gated out for 10 ticks in a row, it is the state that is wrong (an IMU shock, a robot carried):
//!   the filter lets its velocity go and takes the next feet ungated
//!   ([`Fused::recoveries`] counts it), rather than run away on the IMU for good.

mod legs;
mod params;

use legs::{Foot, Joints, LegTick};
pub use params::FusedParams;

use super::{Covariance, Odometry, YawDrift};
use crate::kinematics::{Leg, RobotGeometry};
use crate::protocol::{Command, LEGS, State};
use crate::time::Instant;
use crate::{Isometry3, Matrix3, Real, UnitQuaternion, Vector3};

type Matrix15 = nalgebra::SMatrix<Real, 15, 15>;
type Matrix15x3 = nalgebra::SMatrix<Real, 15, 3>;
type Vector15 = nalgebra::SVector<Real, 15>;

/// Standard gravity, m/s².
const GRAVITY: Real = 9.81;
/// Ticks in a row with every planted foot gated out before the filter lets its
/// velocity go (0.1 s at 100 Hz).
const LOCKOUT_TICKS: u32 = 10;
/// The velocity's standard deviation after a lock-out, m/s: a walking robot's speed
/// and more.
const LOST_SPEED: Real = 0.5;

/// A command's PD loops, in the filter's scalar.
#[derive(Clone, Copy, Debug)]
struct Pd {
    /// Joint targets, rad.
    targets: [Real; 12],
    /// `(kp, kd)` of each joint.
    gains: [(Real, Real); 12],
}

/// The fused error-state EKF.
#[derive(Clone, Copy, Debug)]
pub struct Fused {
    geometry: RobotGeometry,
    params: FusedParams,
    p: Vector3,
    v: Vector3,
    r: UnitQuaternion,
    bg: Vector3,
    ba: Vector3,
    cov: Matrix15,
    /// The last state's joints and time.
    last: Option<(Joints, Instant)>,
    /// The PD targets and gains in force ([`Odometry::command`]).
    pd: Option<Pd>,
    /// Each planted foot's load along the ground normal at the last state, N (zero
    /// in the air or unknown).
    foot_load: [Real; LEGS],
    /// Turns the attitude filter's orientation into this filter's world frame, as
    /// of when it was aligned.
    imu_to_world: Option<(UnitQuaternion, Instant)>,
    /// The attitude filter's yaw drift, measured while standing still.
    drift: YawDrift,
    rejected: u64,
    /// Ticks in a row with feet planted and every one of them gated out.
    locked_out: u32,
    /// Times the velocity was let go after a lock-out.
    recoveries: u64,
    /// Each planted foot's innovation, averaged over [`FusedParams::creep_time`].
    creep: [Vector3; LEGS],
    /// Each foot force sensor's offset, N: its reading in the air, averaged.
    force_offset: [Real; LEGS],
}

impl Fused {
    /// A filter starting at rest at `start`, with its biases unknown within the
    /// sensors' figures.
    pub fn new(geometry: RobotGeometry, start: Isometry3, params: FusedParams) -> Self {
        let mut cov = Matrix15::zeros();
        let diag = [
            1e-8, 1e-8, 1e-8, // position: the start is given
            1e-4, 1e-4, 1e-4, // velocity: at rest, near enough
            1e-6, 1e-6, 1e-6, // orientation: given
            1e-4, 1e-4, 1e-4, // gyro bias: ±0.01 rad/s
            4e-3, 4e-3, 4e-3, // accelerometer bias: ±0.05 m/s² and tilt
        ];
        for (i, d) in diag.into_iter().enumerate() {
            cov[(i, i)] = d;
        }
        Fused {
            geometry,
            params,
            p: start.translation.vector,
            v: Vector3::zeros(),
            r: start.rotation,
            bg: Vector3::zeros(),
            ba: Vector3::zeros(),
            cov,
            last: None,
            pd: None,
            foot_load: [0.0; LEGS],
            imu_to_world: None,
            drift: YawDrift::new(params.still_tolerance, params.still_time),
            rejected: 0,
            locked_out: 0,
            recoveries: 0,
            creep: [Vector3::zeros(); LEGS],
            force_offset: [0.0; LEGS],
        }
    }

    /// Times the filter found every planted foot gated out for 0.1 s (10 ticks) in
    /// a row (its velocity had run away from the legs: an
    /// IMU fault, a robot carried) and let its velocity go, so that the legs take
    /// it back.
    pub fn recoveries(&self) -> u64 {
        self.recoveries
    }

    /// Leg measurements the slip gate has refused so far.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    /// The estimated velocity, world frame, m/s.
    pub fn velocity(&self) -> Vector3 {
        self.v
    }

    /// The attitude filter's yaw drift rate measured so far while standing still,
    /// rad/s ([`YawDrift`]).
    pub fn attitude_drift(&self) -> Real {
        self.last.map_or(0.0, |(_, now)| self.drift.rate(now))
    }

    /// Each foot force sensor's offset as its swings have shown it, N.
    pub fn force_offsets(&self) -> [Real; LEGS] {
        self.force_offset
    }

    /// The estimated gyro bias, rad/s.
    pub fn gyro_bias(&self) -> Vector3 {
        self.bg
    }

    fn propagate(&mut self, gyro: Vector3, accel: Vector3, dt: Real) {
        let w = gyro - self.bg;
        let f = accel - self.ba;
        let rot = self.r.to_rotation_matrix().into_inner();
        let a = rot * f - Vector3::new(0.0, 0.0, GRAVITY);
        self.p += self.v * dt + a * (0.5 * dt * dt);
        self.v += a * dt;
        self.r *= UnitQuaternion::from_scaled_axis(w * dt);

        // Φ = I + A dt, with A's blocks: δṗ = δv; δv̇ = −R[f]×δθ − R δb_a;
        // δθ̇ = −[ω]×δθ − δb_g. Φ P Φᵀ by its blocks (3 × 3, p v θ b_g b_a): Φ's
        // few non-zero ones are all that is multiplied.
        let b = -(rot * f.cross_matrix()) * dt;
        let d = -rot * dt;
        let c = Matrix3::identity() - w.cross_matrix() * dt;
        let mut cov = self.cov;
        // Rows: M = Φ P, each block row from the ones below it (not yet changed).
        let row = |m: &Matrix15, k: usize| m.fixed_rows::<3>(3 * k).into_owned();
        let (p1, p2, p3, p4) = (row(&cov, 1), row(&cov, 2), row(&cov, 3), row(&cov, 4));
        let r0 = row(&cov, 0) + p1 * dt;
        let r1 = p1 + b * p2 + d * p4;
        let r2 = c * p2 - p3 * dt;
        cov.fixed_rows_mut::<3>(0).copy_from(&r0);
        cov.fixed_rows_mut::<3>(3).copy_from(&r1);
        cov.fixed_rows_mut::<3>(6).copy_from(&r2);
        // Columns: M Φᵀ likewise.
        let col = |m: &Matrix15, k: usize| m.fixed_columns::<3>(3 * k).into_owned();
        let (m1, m2, m3, m4) = (col(&cov, 1), col(&cov, 2), col(&cov, 3), col(&cov, 4));
        let c0 = col(&cov, 0) + m1 * dt;
        let c1 = m1 + m2 * b.transpose() + m4 * d.transpose();
        let c2 = m2 * c.transpose() - m3 * dt;
        cov.fixed_columns_mut::<3>(0).copy_from(&c0);
        cov.fixed_columns_mut::<3>(3).copy_from(&c1);
        cov.fixed_columns_mut::<3>(6).copy_from(&c2);
        // White noise σ on each sample integrates to (σ dt)² per step; bias
        // random walks of density σ_w to σ_w² dt.
        let pr = &self.params;
        let q_acc = (pr.accel_noise * dt) * (pr.accel_noise * dt);
        let q_gyro = (pr.gyro_noise * dt) * (pr.gyro_noise * dt);
        let q_bg = pr.gyro_bias_walk * pr.gyro_bias_walk * dt;
        let q_ba = pr.accel_bias_walk * pr.accel_bias_walk * dt;
        for i in 0..3 {
            cov[(3 + i, 3 + i)] += q_acc;
            cov[(6 + i, 6 + i)] += q_gyro;
            cov[(9 + i, 9 + i)] += q_bg;
            cov[(12 + i, 12 + i)] += q_ba;
        }
        self.cov = cov;
    }

    /// The robot's attitude filter: its orientation, aligned to this filter's world
    /// at the start, measures `δθ` directly (`H` selects it).
    fn correct_attitude(&mut self, measured: UnitQuaternion) {
        let innovation = (self.r.inverse() * measured).scaled_axis();
        let ph: Matrix15x3 = self.cov.fixed_columns::<3>(6).into_owned();
        let hph = ph.fixed_rows::<3>(6).into_owned();
        let pr = self.params;
        let noise = Matrix3::from_diagonal(&Vector3::new(
            pr.attitude_tilt_noise * pr.attitude_tilt_noise,
            pr.attitude_tilt_noise * pr.attitude_tilt_noise,
            pr.attitude_yaw_noise * pr.attitude_yaw_noise,
        ));
        self.apply(innovation, &ph, hph + noise, None);
    }

    /// The Kalman update of a 3-D measurement, given `P Hᵀ` and its innovation
    /// covariance `H P Hᵀ + N`; gated at `gate` (squared Mahalanobis distance) if
    /// given. False if gated out or singular.
    fn apply(
        &mut self,
        innovation: Vector3,
        ph: &Matrix15x3,
        s: Matrix3,
        gate: Option<Real>,
    ) -> bool {
        let Some(chol) = s.cholesky() else {
            return false;
        };
        if gate.is_some_and(|g| innovation.dot(&chol.solve(&innovation)) > g) {
            return false;
        }
        let k: Matrix15x3 = ph * chol.inverse();
        let dx: Vector15 = k * innovation;
        self.p += Vector3::new(dx[0], dx[1], dx[2]);
        self.v += Vector3::new(dx[3], dx[4], dx[5]);
        self.r *= UnitQuaternion::from_scaled_axis(Vector3::new(dx[6], dx[7], dx[8]));
        self.bg += Vector3::new(dx[9], dx[10], dx[11]);
        self.ba += Vector3::new(dx[12], dx[13], dx[14]);
        // P ← P − K (P Hᵀ)ᵀ = P − K S Kᵀ: symmetric, so the upper triangle is
        // computed and mirrored (rounding cannot make it lopsided).
        for i in 0..15 {
            for j in i..15 {
                let d = k[(i, 0)] * ph[(j, 0)] + k[(i, 1)] * ph[(j, 1)] + k[(i, 2)] * ph[(j, 2)];
                let v = self.cov[(i, j)] - d;
                self.cov[(i, j)] = v;
                self.cov[(j, i)] = v;
            }
        }
        true
    }

    /// The attitude filter's orientation in this filter's world: aligned by heading
    /// at the first state, less the yaw drift measured since ([`YawDrift`]).
    fn undrifted(&mut self, attitude: UnitQuaternion, now: Instant) -> UnitQuaternion {
        let start = self.r;
        let (imu_to_world, aligned) = *self
            .imu_to_world
            .get_or_insert_with(|| (super::attitude_alignment(&start, &attitude), now));
        let since = now.checked_since(aligned).map_or(0.0, |d| d.secs());
        let undrift =
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -self.drift.rate(now) * since);
        undrift * imu_to_world * attitude
    }

    /// The planted feet's mean of their averaged innovations (the last tick's), and
    /// how many feet are planted.
    fn creep_mean(&self, stance: [bool; LEGS]) -> (Vector3, usize) {
        let mut planted = 0;
        let mut mean = Vector3::zeros();
        for (creep, _) in self.creep.iter().zip(stance).filter(|(_, s)| *s) {
            mean += creep;
            planted += 1;
        }
        if planted > 0 {
            mean /= planted as Real;
        }
        (mean, planted)
    }

    /// Every planted foot refused, tick after tick: the state, not the feet, is
    /// wrong. Its velocity is let go (its covariance reset to `LOST_SPEED²`, its
    /// correlations dropped) and this tick's feet are taken ungated (true).
    fn recover_if_locked_out(&mut self) -> bool {
        if self.locked_out < LOCKOUT_TICKS {
            return false;
        }
        for i in 0..15 {
            for j in 3..6 {
                self.cov[(i, j)] = 0.0;
                self.cov[(j, i)] = 0.0;
            }
        }
        for j in 3..6 {
            self.cov[(j, j)] = LOST_SPEED * LOST_SPEED;
        }
        self.locked_out = 0;
        self.recoveries += 1;
        true
    }
}

impl Odometry for Fused {
    fn command(&mut self, command: &Command) {
        self.pd = Some(Pd {
            targets: command.targets.map(|t| t as Real),
            gains: command.gains.map(|g| (g.kp as Real, g.kd as Real)),
        });
    }

    fn update(&mut self, state: &State, stance: [bool; LEGS], now: Instant) {
        let attitude = super::imu_orientation(state);
        self.drift.update(state, stance, &attitude, now);
        let mut joints = self.joint_angles(state);
        let Some((before, then)) = self.last.replace((joints, now)) else {
            return;
        };
        let dt = match now.checked_since(then) {
            Some(d) if d.secs() > 0.0 && d.secs() < 0.5 => d.secs(),
            _ => return,
        };
        let gyro = Vector3::from(state.angular_rate.map(|v| v as Real));
        let accel = Vector3::from(state.linear_acceleration.map(|v| v as Real));
        self.propagate(gyro, accel, dt);
        let measured = self.undrifted(attitude, now);
        self.correct_attitude(measured);
        let tick = LegTick {
            q: joints.q,
            dq: core::array::from_fn(|j| (joints.q[j] - before.q[j]) / dt),
            before,
            gyro,
            normal: self.r.inverse() * Vector3::z(),
            dt,
        };
        let (mean, planted) = self.creep_mean(stance);
        let ungated = self.recover_if_locked_out();
        let (mut used, mut unloaded) = (0, 0);
        for leg in Leg::ALL {
            match self.correct_leg(leg, state, stance, &tick, &mut joints, mean, ungated) {
                Foot::Swinging => {}
                Foot::Unloaded => unloaded += 1,
                Foot::Used => used += 1,
                Foot::Gated => self.rejected += 1,
            }
        }
        // The free hips' angles, as the closure moved them.
        if let Some((last, _)) = self.last.as_mut() {
            *last = joints;
        }
        self.locked_out = if planted > unloaded && used == 0 {
            self.locked_out + 1
        } else {
            0
        };
    }

    fn pose(&self) -> Isometry3 {
        Isometry3::from_parts(self.p.into(), self.r)
    }

    fn covariance(&self) -> Option<Covariance> {
        // Rotation then position, as [`Covariance`] orders them.
        let mut c = Covariance::zeros();
        c.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&self.cov.fixed_view::<3, 3>(6, 6));
        c.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&self.cov.fixed_view::<3, 3>(0, 0));
        c.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&self.cov.fixed_view::<3, 3>(6, 0));
        c.fixed_view_mut::<3, 3>(3, 0)
            .copy_from(&self.cov.fixed_view::<3, 3>(0, 6));
        Some(c)
    }
}

#[cfg(test)]
mod tests;
