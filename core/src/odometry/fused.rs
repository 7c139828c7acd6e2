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
//!   wander across them, unseen by their encoders. A knee keeps its side (read
//!   from the closure too, it made the flat floor worse) and, coming out on the
//!   other side, has crossed the whole band unseen, `(2h)²`. A joint whose load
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
//!   ([`FusedParams::force_zero_time`]), and is taken off before the comparison. On
//!   the HIL's crawl, the joints' load in place of the sensors took the fused
//!   error from a mean of 3.4 to 2.5 cm, worst 5.5 to 3.3 cm (flat seeds 1–5).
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

use super::{Covariance, Odometry, RollingConstraint, YawDrift, rolling_constraint};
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

/// The noise model of [`Fused`]: the sensors' datasheet figures, from which the
/// filter derives its covariances.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FusedParams {
    /// Gyro white noise per sample, rad/s.
    pub gyro_noise: Real,
    /// Gyro bias random walk, rad/s/√s.
    pub gyro_bias_walk: Real,
    /// Accelerometer white noise per sample, m/s².
    pub accel_noise: Real,
    /// Accelerometer bias random walk, m/s²/√s.
    pub accel_bias_walk: Real,
    /// Encoder noise of one joint angle, rad (quantisation and backlash play).
    pub encoder_noise: Real,
    /// Half the gear backlash of a joint, rad: a loaded joint sits that far from its
    /// motor-side encoder, on the side away from its PD target.
    pub backlash_half_band: Real,
    /// How far a joint's half band may differ from [`FusedParams::backlash_half_band`]
    /// (one standard deviation), rad.
    pub backlash_uncertainty: Real,
    /// How far a joint inside its band moves in a sample, unseen by its encoder, as
    /// a fraction of [`FusedParams::backlash_half_band`] (one standard deviation):
    /// the gear is free there, and the joint drifts from the side it was last
    /// loaded (a planted leg's hips as its closure moves them).
    pub band_motion: Real,
    /// A planted foot's own speed, m/s (rolling the model does not hold, settling,
    /// and what the gears' play leaves in the joint velocities).
    pub foot_speed_noise: Real,
    /// The load along the ground normal at which a planted foot counts half, N
    /// (the joints' PD torques give it; see the module's "Contact").
    pub load_half: Real,
    /// Foot force below which a planted foot may not be loaded, N.
    pub contact_force: Real,
    /// The contact probability of a planted foot reading below that force.
    pub unloaded_probability: Real,
    /// The time constant over which a foot force sensor's offset is averaged from
    /// what it reads while its foot swings, s.
    pub force_zero_time: Real,
    /// Mahalanobis gate of a leg measurement (χ²(3) at 99.9 %: 16.27).
    pub gate: Real,
    /// The time over which a planted foot's innovations are averaged to find a
    /// creeping foot, s.
    pub creep_time: Real,
    /// The robust weighting's scale: a planted foot whose averaged innovation
    /// strays this far (m/s) from the planted feet's mean counts half, twice as far a
    /// fifth (a Cauchy weight, `1 / (1 + d²/c²)`).
    pub creep_speed: Real,
    /// Roll and pitch noise of the robot's attitude filter per sample, rad.
    pub attitude_tilt_noise: Real,
    /// Yaw noise of the robot's attitude filter per sample, rad: what is left of its
    /// slow drift once the drift rate measured standing still is taken out.
    pub attitude_yaw_noise: Real,
    /// The robot stands still while every joint stays this close to where it was
    /// when the four feet were planted, rad ([`YawDrift`]).
    pub still_tolerance: Real,
    /// A still spell measures the attitude filter's drift once it has lasted this
    /// long, s.
    pub still_time: Real,
}

impl FusedParams {
    /// LittleDog's sensors as the HIL models them (docs/scenarios.md defaults).
    pub const LITTLEDOG: FusedParams = FusedParams {
        gyro_noise: 0.005,
        gyro_bias_walk: 1e-4,
        accel_noise: 0.03,
        accel_bias_walk: 1e-3,
        // Resolution 0.01°; the play inside the backlash adds about 0.05° of
        // jitter while a loaded joint sits at one end of it.
        encoder_noise: 0.001,
        // Backlash 1–3° (uniform): half band 1° ± 0.5°, σ = 1°/√12.
        backlash_half_band: core::f64::consts::PI as Real / 180.0,
        backlash_uncertainty: 0.2887 * core::f64::consts::PI as Real / 180.0,
        // Mid-spell the HIL's joints have moved 0.2–0.6 of a half band from where
        // the gear left them (flat seeds 6–12: 0.1: 2.40 / 3.08 cm; 0.3: 1.63 /
        // 2.21; 0.6: 1.68 / 2.35). With the hips following the leg's closure, flat
        // seeds 6–12 / low friction's seeds 4–7, mean: 0.2: 1.93 / 6.16 cm; 0.3:
        // 1.58 / 6.53; 0.4: 1.51 / 6.82; 0.6: 1.75 / 7.17.
        band_motion: 0.3,
        // The planted foot's speed, its load and the creep scale below were chosen
        // together on the flat floor's seeds 6–12, which the evaluation (seeds 1–5)
        // does not use; mean / worst final error there:
        //   the foot force sensors, 1 cm/s, 3 mm/s:        3.87 / 7.08 cm
        //   joints' load at 4 N, 1 cm/s, 3 mm/s:           3.02 / 5.28 cm
        //   (2 / 3 / 6 / 8 N: 3.12 / 3.05 / 3.04 / 3.12 cm mean)
        //   4 N, 1 cm/s, 7 mm/s:                           2.58 / 4.37 cm
        //   (5 / 10 / 15 mm/s: 2.59 / 2.49 / 2.66 cm mean)
        //   6 N, 3 cm/s, 7 mm/s:                           2.10 / 3.50 cm
        //   (2 cm/s: 2.25, 5 cm/s: 2.11; 4 N: 2.21 cm mean)
        // Low friction's seeds 2 and 3 agree (mean 8.1 cm at 4 N, 1 cm/s, 7 mm/s;
        // 7.2 cm at 6 N, 3 cm/s). A foot carries 5–15 N.
        // Chosen again on seeds 6–12 once the HIL's gyro no longer aliased the legs'
        // chatter and a joint inside its band kept its side (the evaluation's start
        // heading from the stand): 6 N, 3 cm/s: 2.74 / 3.60 cm; 1.5 N, 5 cm/s:
        // 1.73 / 2.42; 1 N, 5 cm/s: 1.63 / 2.21 (4 or 6 cm/s: 1.65, 1.70; 0.5 N:
        // 1.57 / 2.01; 2 N: 1.86). Low friction prefers the loads weighed harder (its
        // landing feet slide): seeds 4–7 mean 7.1 cm at 6 N, 3 cm/s; 11.7 cm at 1 N,
        // 5 cm/s.
        foot_speed_noise: 0.05,
        load_half: 1.0,
        contact_force: 1.0,
        unloaded_probability: 0.3,
        // A swing lasts 0.36 s (the crawl's); the sensors drift up to 7.5 N/min.
        force_zero_time: 0.3,
        gate: 16.27,
        // With the foot's speed and load above (first chosen on seeds 6–8 at 3 mm/s,
        // with the foot force sensors weighing contact; then 0.2 s and 7 mm/s). Once
        // the hips followed their legs' closure, chosen again as a pair (a shorter
        // average is noisier, so it needs a wider scale); flat seeds 6–12 mean /
        // worst, low friction's seeds 4–7 mean: 0.2 s, 7 mm/s: 1.58 / 2.30, 6.5 cm;
        // 0.15 s, 7 mm/s: 1.71 / 2.23, 5.8; 0.12 s, 10 mm/s: 1.61 / 2.26, 5.5;
        // 0.1 s, 12 mm/s: 1.59 / 2.31, 5.5; 0.05 s, 20 mm/s: 1.62 / 2.70, 5.9. A
        // slide lasts 0.2–0.4 s after a landing on low friction.
        creep_time: 0.12,
        creep_speed: 0.01,
        attitude_tilt_noise: 0.1 * core::f64::consts::PI as Real / 180.0,
        attitude_yaw_noise: 0.005,
        // 0.11°: a standing robot's encoders stay within a count or two of 0.01°; a
        // landing or a weight shift moves them by degrees.
        still_tolerance: 0.002,
        still_time: 0.5,
    };
}

/// A command's PD loops, in the filter's scalar.
#[derive(Clone, Copy, Debug)]
struct Pd {
    /// Joint targets, rad.
    targets: [Real; 12],
    /// `(kp, kd)` of each joint.
    gains: [(Real, Real); 12],
}

/// The joint angles of one state as the filter reads them.
#[derive(Clone, Copy, Debug)]
struct Joints {
    /// Each joint's angle, its encoder's plus [`Joints::gear`], rad.
    q: [Real; 12],
    /// Each joint's angle less its motor-side encoder's, rad: half a band away from
    /// the target while loaded; inside the band, where the last sample left it (a
    /// hip joint then follows its planted leg's closure within the band).
    gear: [Real; 12],
    /// Each joint's load direction: −1, +1, or 0 inside its band (or unknown).
    load: [i8; 12],
    /// The side each gear was last loaded to (0 before it ever was).
    side: [i8; 12],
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

    /// The joint angles with each gear's backlash taken out where its side is
    /// known, their load directions and the gears' sides. A PD joint pressed beyond
    /// its dead band sits half a band from its motor on the side away from the
    /// target; within the band (the encoder reads the target) it stays where the
    /// last sample left it: on the side it was last loaded to, or where its leg's
    /// closure has since moved it ([`Fused::follow_closure`]).
    fn joint_angles(&self, state: &State) -> Joints {
        let m: [Real; 12] = core::array::from_fn(|j| state.joint_angles[j] as Real);
        let last = self.last.map(|(joints, _)| joints);
        let mut joints = Joints {
            q: m,
            gear: [0.0; 12],
            load: [0; 12],
            side: last.map_or([0; 12], |joints| joints.side),
        };
        let Some(Pd { targets, .. }) = self.pd else {
            return joints;
        };
        let h = self.params.backlash_half_band;
        for j in 0..12 {
            let error = targets[j] - m[j];
            if error.abs() > self.params.encoder_noise {
                joints.load[j] = if error > 0.0 { 1 } else { -1 };
                joints.side[j] = joints.load[j];
                joints.gear[j] = -h * Real::from(joints.load[j]);
            } else {
                joints.gear[j] = last.map_or(0.0, |joints| joints.gear[j]);
            }
            joints.q[j] = m[j] + joints.gear[j];
        }
        joints
    }

    /// A planted leg's hip joints inside their bands move unseen: they take the
    /// velocities that keep the foot where the state moves it (least squares over
    /// their columns of the contact Jacobian, `innovation ≈ Jc x`), each within its
    /// band, and the innovation loses what they explain. Their angles move with
    /// them (`joints`); the leg measures the body along its other directions.
    fn follow_closure(
        &self,
        leg: usize,
        contact_jacobian: &Matrix3,
        innovation: &mut Vector3,
        joints: &mut Joints,
        dt: Real,
    ) {
        // The hips (roll, pitch); the knee keeps its side (docs/odometry.md).
        let free = [0, 1].map(|k| joints.load[3 * leg + k] == 0);
        if !free.contains(&true) {
            return;
        }
        // Columns of the loaded joints zeroed and their unknowns pinned to zero.
        let mut a = *contact_jacobian;
        let mut pin = Matrix3::zeros();
        for k in 0..3 {
            if k == 2 || !free[k] {
                a.column_mut(k).fill(0.0);
                pin[(k, k)] = 1.0;
            }
        }
        let Some(normal) = (a.transpose() * a + pin).cholesky() else {
            return;
        };
        let x = normal.solve(&(a.transpose() * *innovation));
        let h = self.params.backlash_half_band;
        for k in (0..2).filter(|&k| free[k]) {
            let j = 3 * leg + k;
            let gear = (joints.gear[j] + x[k] * dt).clamp(-h, h);
            joints.q[j] += gear - joints.gear[j];
            *innovation -= contact_jacobian.column(k) * ((gear - joints.gear[j]) / dt);
            joints.gear[j] = gear;
        }
    }

    /// One foot's measurement `y = Rᵀ v + [lever]× b_g`: its innovation, `P Hᵀ`
    /// and `H P Hᵀ`, with `H = [0, Rᵀ, [Rᵀv]×, [lever]×, 0]` multiplied by its
    /// blocks.
    fn leg_innovation(&self, y: Vector3, lever: Vector3) -> (Vector3, Matrix15x3, Matrix3) {
        let rt = self.r.to_rotation_matrix().into_inner().transpose();
        let vb = rt * self.v;
        let predicted = vb + lever.cross(&self.bg);
        let (hv, ht, hb) = (rt, vb.cross_matrix(), lever.cross_matrix());
        let ph: Matrix15x3 = self.cov.fixed_columns::<3>(3) * hv.transpose()
            + self.cov.fixed_columns::<3>(6) * ht.transpose()
            + self.cov.fixed_columns::<3>(9) * hb.transpose();
        let hph =
            hv * ph.fixed_rows::<3>(3) + ht * ph.fixed_rows::<3>(6) + hb * ph.fixed_rows::<3>(9);
        (y - predicted, ph, hph)
    }
}

/// The ground's force on a planted foot, body frame, N, from its leg's joint torques
/// `torque` (what the motors apply): with massless legs the motors hold the ground's
/// push, `τ + Jcᵀ f = 0`. `None` at a singular leg.
fn foot_force(c: &RollingConstraint, torque: &Vector3) -> Option<Vector3> {
    c.contact_jacobian
        .transpose()
        .try_inverse()
        .map(|inverse| -(inverse * torque))
}

impl Odometry for Fused {
    fn command(&mut self, command: &Command) {
        self.pd = Some(Pd {
            targets: command.targets.map(|t| t as Real),
            gains: command.gains.map(|g| (g.kp as Real, g.kd as Real)),
        });
    }

    fn update(&mut self, state: &State, stance: [bool; LEGS], now: Instant) {
        let pr = self.params;
        let attitude = super::imu_orientation(state);
        self.drift.update(state, stance, &attitude, now);
        let mut joints = self.joint_angles(state);
        let Some((before, then)) = self.last.replace((joints, now)) else {
            return;
        };
        let q = joints.q;
        let dt = match now.checked_since(then) {
            Some(d) if d.secs() > 0.0 && d.secs() < 0.5 => d.secs(),
            _ => return,
        };
        let gyro = Vector3::from(state.angular_rate.map(|v| v as Real));
        let accel = Vector3::from(state.linear_acceleration.map(|v| v as Real));
        self.propagate(gyro, accel, dt);
        let start = self.r;
        let (imu_to_world, aligned) = *self
            .imu_to_world
            .get_or_insert_with(|| (super::attitude_alignment(&start, &attitude), now));
        // The drift since the alignment, about the vertical, taken back out.
        let since = now.checked_since(aligned).map_or(0.0, |d| d.secs());
        let undrift =
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -self.drift.rate(now) * since);
        self.correct_attitude(undrift * imu_to_world * attitude);

        let dq: [Real; 12] = core::array::from_fn(|j| (q[j] - before.q[j]) / dt);
        // Each joint velocity's variance: the two angles' encoder errors; a gear on
        // the same side at both keeps the same backlash error, which cancels. Inside
        // the band the joint moves unseen; a knee coming out on the other side has
        // crossed the whole band (a hip's crossing its closure followed); flipping
        // sides between two loaded samples changes the error by twice the band's
        // uncertainty.
        let commanded = self.pd.is_some();
        let (loads, sides) = (joints.load, joints.side);
        let variance = |j: usize| -> Real {
            let mut v = 2.0 * pr.encoder_noise * pr.encoder_noise;
            let (load, was) = (loads[j], before.load[j]);
            if commanded && !(load != 0 && load == was) {
                let h = pr.backlash_half_band;
                let b = pr.backlash_uncertainty;
                if load == 0 || was == 0 {
                    v += (pr.band_motion * h) * (pr.band_motion * h);
                }
                if sides[j] != before.side[j] {
                    v += 4.0 * b * b;
                    if was == 0 && j % 3 == 2 {
                        v += 4.0 * h * h;
                    }
                }
            }
            v / (dt * dt)
        };
        let normal = self.r.inverse() * Vector3::z();
        let sigma_gyro2 = pr.gyro_noise * pr.gyro_noise;
        // Creep: each planted foot's innovation averaged over the creep time, against
        // the planted feet's mean of those averages (the last tick's).
        let alpha = (dt / pr.creep_time).min(1.0);
        let mut planted = 0;
        let mut mean = Vector3::zeros();
        for (creep, _) in self.creep.iter().zip(stance).filter(|(_, s)| *s) {
            mean += creep;
            planted += 1;
        }
        if planted > 0 {
            mean /= planted as Real;
        }
        // Every planted foot refused, tick after tick: the state, not the feet, is
        // wrong. Its velocity is let go (its covariance reset to LOST_SPEED², its
        // correlations dropped) and this tick's feet are taken ungated.
        let ungated = self.locked_out >= LOCKOUT_TICKS;
        if ungated {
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
        }
        let mut used = 0;
        let mut unloaded = 0;
        for leg in Leg::ALL {
            let i = leg.index();
            if !stance[i] {
                self.foot_load[i] = 0.0;
                self.creep[i] = Vector3::zeros();
                // In the air the foot carries nothing: the reading is the offset.
                let zero = (dt / pr.force_zero_time).min(1.0);
                let offset = &mut self.force_offset[i];
                *offset += (state.foot_forces[i] as Real - *offset) * zero;
                continue;
            }
            let c = rolling_constraint(&self.geometry, leg, &q, &dq, normal);
            let y = c.b + c.lever.cross(&gyro);
            let lx = c.lever.cross_matrix();
            let spread = Matrix3::from_diagonal(&Vector3::new(
                variance(3 * i),
                variance(3 * i + 1),
                variance(3 * i + 2),
            ));
            let mut noise = c.jacobian * spread * c.jacobian.transpose()
                + lx * lx.transpose() * sigma_gyro2
                + Matrix3::identity() * (pr.foot_speed_noise * pr.foot_speed_noise);
            // The load along the normal the foot carried over the two samples (the
            // sensor's fallback does not tell; it counts as carried).
            let mut carried = Real::INFINITY;
            if let Some(Pd { targets, gains }) = &self.pd {
                let torque = Vector3::from(core::array::from_fn(|k| {
                    let j = 3 * i + k;
                    let (kp, kd) = gains[j];
                    let motor = state.joint_angles[j] as Real;
                    if joints.load[j] == 0 {
                        0.0
                    } else {
                        kp * (targets[j] - motor) - kd * dq[j]
                    }
                }));
                let now_load = foot_force(&c, &torque).map_or(0.0, |f| f.dot(&normal));
                carried = now_load.min(self.foot_load[i]);
                self.foot_load[i] = now_load;
                let half = pr.load_half / carried.max(Real::EPSILON);
                noise *= 1.0 + half * half;
            } else if (state.foot_forces[i] as Real) - self.force_offset[i] < pr.contact_force {
                noise /= pr.unloaded_probability;
            }
            // The innovation, less what the free hips explain, joins the foot's
            // average; the noise grows by 1 + d²/c², d how far that average strays
            // from the planted feet's.
            let (mut innovation, ph, hph) = self.leg_innovation(y, c.lever);
            if commanded {
                self.follow_closure(i, &c.contact_jacobian, &mut innovation, &mut joints, dt);
            }
            self.creep[i] = self.creep[i] * (1.0 - alpha) + innovation * alpha;
            if carried <= 0.0 {
                // Carrying nothing, the foot is not used; its motion still counts
                // towards its average, as a foot that has just landed settles.
                unloaded += 1;
                continue;
            }
            let weight =
                1.0 + (self.creep[i] - mean).norm_squared() / (pr.creep_speed * pr.creep_speed);
            let gate = (!ungated).then_some(pr.gate);
            if self.apply(innovation, &ph, hph + noise * weight, gate) {
                used += 1;
            } else {
                self.rejected += 1;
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
mod tests {
    use super::*;
    use crate::kinematics::LITTLEDOG;
    use crate::odometry::tests::{standing, state_for};
    use crate::protocol::{JOINTS, PdGains};

    /// A gear pressed one way and then unloaded (the motor at its target, inside
    /// the band) stays on the side it was pressed to: the joint is read half a band
    /// from the motor there, not at the band's middle; pressed the other way, it
    /// changes sides.
    #[test]
    fn a_joint_inside_its_band_stays_on_the_side_it_was_loaded() {
        let (start, feet) = standing();
        let state = state_for(&start, &feet);
        let h = FusedParams::LITTLEDOG.backlash_half_band;
        let mut model = Fused::new(LITTLEDOG, start, FusedParams::LITTLEDOG);
        let knee = 2;
        let read = |model: &mut Fused, offset: f32, at: u64| {
            let mut targets = state.joint_angles;
            targets[knee] += offset;
            model.command(&Command {
                sequence: 0,
                sent_at: 0,
                targets,
                gains: [PdGains { kp: 20.0, kd: 0.1 }; JOINTS],
            });
            let joints = model.joint_angles(&state);
            model.update(&state, [true; 4], Instant::from_micros(10_000 * at));
            (
                joints.q[knee] - state.joint_angles[knee] as Real,
                joints.load[knee],
            )
        };
        let unloaded = 1e-5;
        // Single precision rounds the angles (an f32 build of the core).
        let close = |a: Real, b: Real| (a - b).abs() < 1e-6;
        assert_eq!(
            read(&mut model, 0.0, 0),
            (0.0, 0),
            "never loaded: at the motor"
        );
        let (q, load) = read(&mut model, 0.05, 1);
        assert!(close(q, -h) && load == 1, "{q} {load}");
        let (q, load) = read(&mut model, unloaded, 2);
        assert!(close(q, -h) && load == 0, "inside the band: {q} {load}");
        let (q, load) = read(&mut model, -0.05, 3);
        assert!(close(q, h) && load == -1, "the other side: {q} {load}");
        let (q, load) = read(&mut model, -unloaded, 4);
        assert!(close(q, h) && load == 0, "{q} {load}");
    }

    /// A body creeping forward over four planted feet, one hip pitch inside its band
    /// (its encoder, at the target, stays where it was): that hip follows the leg's
    /// closure, so its angle tracks the true one within the band, and then stays at
    /// the band's edge.
    #[test]
    fn a_hip_inside_its_band_follows_the_leg_closure() {
        let (start, feet) = standing();
        let h = FusedParams::LITTLEDOG.backlash_half_band;
        // Point feet: the states below keep the feet's centres planted, as a foot
        // that does not roll.
        let geometry = RobotGeometry {
            foot_radius: 0.0,
            ..LITTLEDOG
        };
        let mut model = Fused::new(geometry, start, FusedParams::LITTLEDOG);
        let pitch = 1; // the front-left hip pitch
        // Pressed up to sample 100, inside the band after it; checked at 150.
        let (pressed, checked) = (100, 150);
        let mut frozen = 0.0;
        let mut entry = (0.0, 0.0);
        let mut gear = 0.0;
        for k in 0..500 {
            // Up to 4 mm/s from rest over 0.4 s (a cosine ramp), as the
            // accelerometer says: long enough pressed for the filter to have it.
            let (t, ramp, speed) = (0.01 * k as Real, 0.4, 0.004);
            let pi = core::f64::consts::PI as Real;
            let (x, a) = if t < ramp {
                let phase = pi * t / ramp;
                let x = 0.5 * speed * (t - ramp / pi * crate::math::sin(phase));
                (x, 0.5 * speed * pi / ramp * crate::math::sin(phase))
            } else {
                (speed * (t - 0.5 * ramp), 0.0)
            };
            let body = Isometry3::translation(x, 0.0, 0.15);
            let mut state = state_for(&body, &feet);
            state.linear_acceleration[0] = a as f32;
            state.robot_time = 10_000 * k as u64;
            let truth = state.joint_angles[pitch] as Real;
            let mut targets = state.joint_angles.map(|q| q + 0.05);
            if k == pressed {
                frozen = state.joint_angles[pitch];
            }
            if k > pressed {
                state.joint_angles[pitch] = frozen;
                targets[pitch] = frozen;
            }
            model.command(&Command {
                sequence: 0,
                sent_at: 0,
                targets,
                gains: [PdGains { kp: 20.0, kd: 0.1 }; JOINTS],
            });
            model.update(&state, [true; 4], Instant::from_micros(state.robot_time));
            gear = model.last.expect("updated").0.gear[pitch];
            if k == pressed {
                entry = (truth, gear);
                assert!(
                    (gear + h).abs() < 1e-6,
                    "pressed up, half a band below: {gear}"
                );
            }
            if k == checked {
                let (moved, followed) = (truth - entry.0, gear - entry.1);
                assert!(moved > 0.3 * h, "the hip turned {moved} rad");
                assert!(
                    (followed - moved).abs() < 0.2 * moved,
                    "followed {followed} rad of {moved}"
                );
            }
        }
        assert!((gear - h).abs() < 1e-6, "at the band's edge: {gear}");
    }
}
