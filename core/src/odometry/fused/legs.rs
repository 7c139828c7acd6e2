//! The leg measurements of the fused filter: each joint as the gears leave it, a
//! free hip following its planted leg's closure, the variance of each joint's
//! velocity, the load each planted foot carries, and each planted foot's
//! rolling-contact velocity, weighed by its creep and gated against slip (the
//! "Backlash", "Contact" and "Slip" parts of the filter's description).

use super::{Fused, Matrix15x3, Pd};
use crate::kinematics::Leg;
use crate::odometry::{RollingConstraint, rolling_constraint};
use crate::protocol::{LEGS, State};
use crate::{Matrix3, Real, Vector3};

/// The joint angles of one state as the filter reads them.
#[derive(Clone, Copy, Debug)]
pub(super) struct Joints {
    /// Each joint's angle, its encoder's plus [`Joints::gear`], rad.
    pub(super) q: [Real; 12],
    /// Each joint's angle less its motor-side encoder's, rad: half a band away from
    /// the target while loaded; inside the band, where the last sample left it (a
    /// hip joint then follows its planted leg's closure within the band).
    pub(super) gear: [Real; 12],
    /// Each joint's load direction: −1, +1, or 0 inside its band (or unknown).
    pub(super) load: [i8; 12],
    /// The side each gear was last loaded to (0 before it ever was).
    pub(super) side: [i8; 12],
}

/// What the tick's legs share: the joint angles and velocities as the tick began, the
/// previous joints, the gyro,
/// the ground normal in the body frame and the time step.
pub(super) struct LegTick {
    pub(super) q: [Real; 12],
    pub(super) dq: [Real; 12],
    pub(super) before: Joints,
    pub(super) gyro: Vector3,
    pub(super) normal: Vector3,
    pub(super) dt: Real,
}

/// What became of one foot in a tick.
pub(super) enum Foot {
    /// In the air: its force sensor was zeroed.
    Swinging,
    /// Planted but carrying nothing: not used.
    Unloaded,
    /// Its measurement corrected the filter.
    Used,
    /// Its measurement failed the slip gate.
    Gated,
}

impl Fused {
    /// The joint angles with each gear's backlash taken out where its side is
    /// known, their load directions and the gears' sides. A PD joint pressed beyond
    /// its dead band sits half a band from its motor on the side away from the
    /// target; within the band (the encoder reads the target) it stays where the
    /// last sample left it: on the side it was last loaded to, or where its leg's
    /// closure has since moved it ([`Fused::follow_closure`]).
    pub(super) fn joint_angles(&self, state: &State) -> Joints {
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
    pub(super) fn follow_closure(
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

    /// The variance of joint `j`'s velocity over the tick: the two angles' encoder
    /// errors; a gear on the same side at both keeps the same backlash error, which
    /// cancels. Inside the band the joint moves unseen; a knee coming out on the
    /// other side has crossed the whole band (a hip's crossing its closure
    /// followed); flipping sides between two loaded samples changes the error by
    /// twice the band's uncertainty.
    pub(super) fn velocity_variance(
        &self,
        j: usize,
        joints: &Joints,
        before: &Joints,
        dt: Real,
    ) -> Real {
        let pr = &self.params;
        let mut v = 2.0 * pr.encoder_noise * pr.encoder_noise;
        let (load, was) = (joints.load[j], before.load[j]);
        if self.pd.is_some() && !(load != 0 && load == was) {
            let h = pr.backlash_half_band;
            let b = pr.backlash_uncertainty;
            if load == 0 || was == 0 {
                v += (pr.band_motion * h) * (pr.band_motion * h);
            }
            if joints.side[j] != before.side[j] {
                v += 4.0 * b * b;
                if was == 0 && j % 3 == 2 {
                    v += 4.0 * h * h;
                }
            }
        }
        v / (dt * dt)
    }

    /// A swinging foot carries nothing: its force sensor's reading is the offset.
    pub(super) fn zero_force_sensor(&mut self, i: usize, state: &State, dt: Real) {
        self.foot_load[i] = 0.0;
        self.creep[i] = Vector3::zeros();
        let zero = (dt / self.params.force_zero_time).min(1.0);
        let offset = &mut self.force_offset[i];
        *offset += (state.foot_forces[i] as Real - *offset) * zero;
    }

    /// The load along the normal a planted foot carried over the tick's two samples,
    /// from its joints' PD torques; the foot's noise grows by `1 + (l / load)²`.
    /// Without the commands, the foot force sensor's fallback: a foot reading
    /// little counts as unloaded with some probability, and as carried.
    pub(super) fn carried_load(
        &mut self,
        c: &RollingConstraint,
        i: usize,
        state: &State,
        joints: &Joints,
        tick: &LegTick,
        noise: &mut Matrix3,
    ) -> Real {
        let pr = self.params;
        if let Some(Pd { targets, gains }) = &self.pd {
            let torque = Vector3::from(core::array::from_fn(|k| {
                let j = 3 * i + k;
                let (kp, kd) = gains[j];
                let motor = state.joint_angles[j] as Real;
                if joints.load[j] == 0 {
                    0.0
                } else {
                    kp * (targets[j] - motor) - kd * tick.dq[j]
                }
            }));
            let now_load = foot_force(c, &torque).map_or(0.0, |f| f.dot(&tick.normal));
            let carried = now_load.min(self.foot_load[i]);
            self.foot_load[i] = now_load;
            let half = pr.load_half / carried.max(Real::EPSILON);
            *noise *= 1.0 + half * half;
            carried
        } else {
            if (state.foot_forces[i] as Real) - self.force_offset[i] < pr.contact_force {
                *noise /= pr.unloaded_probability;
            }
            Real::INFINITY
        }
    }

    /// One foot's part of the tick: a swinging foot zeroes its force sensor; a
    /// planted one measures the body's velocity by its rolling-contact constraint,
    /// with the noise its joints, the gyro, its own motion and its load give, less
    /// what its free hips explain, weighed down as it creeps from the others, and
    /// gated against slip.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn correct_leg(
        &mut self,
        leg: Leg,
        state: &State,
        stance: [bool; LEGS],
        tick: &LegTick,
        joints: &mut Joints,
        mean: Vector3,
        ungated: bool,
    ) -> Foot {
        let pr = self.params;
        let i = leg.index();
        if !stance[i] {
            self.zero_force_sensor(i, state, tick.dt);
            return Foot::Swinging;
        }
        let c = rolling_constraint(&self.geometry, leg, &tick.q, &tick.dq, tick.normal);
        let y = c.b + c.lever.cross(&tick.gyro);
        let lx = c.lever.cross_matrix();
        let spread = Matrix3::from_diagonal(&Vector3::new(
            self.velocity_variance(3 * i, joints, &tick.before, tick.dt),
            self.velocity_variance(3 * i + 1, joints, &tick.before, tick.dt),
            self.velocity_variance(3 * i + 2, joints, &tick.before, tick.dt),
        ));
        let mut noise = c.jacobian * spread * c.jacobian.transpose()
            + lx * lx.transpose() * (pr.gyro_noise * pr.gyro_noise)
            + Matrix3::identity() * (pr.foot_speed_noise * pr.foot_speed_noise);
        let carried = self.carried_load(&c, i, state, joints, tick, &mut noise);
        // The innovation, less what the free hips explain, joins the foot's
        // average; the noise grows by 1 + d²/c², d how far that average strays from
        // the planted feet's.
        let (mut innovation, ph, hph) = self.leg_innovation(y, c.lever);
        if self.pd.is_some() {
            self.follow_closure(i, &c.contact_jacobian, &mut innovation, joints, tick.dt);
        }
        let alpha = (tick.dt / pr.creep_time).min(1.0);
        self.creep[i] = self.creep[i] * (1.0 - alpha) + innovation * alpha;
        if carried <= 0.0 {
            // Carrying nothing, the foot is not used; its motion still counts towards
            // its average, as a foot that has just landed settles.
            return Foot::Unloaded;
        }
        let weight =
            1.0 + (self.creep[i] - mean).norm_squared() / (pr.creep_speed * pr.creep_speed);
        let gate = (!ungated).then_some(pr.gate);
        if self.apply(innovation, &ph, hph + noise * weight, gate) {
            Foot::Used
        } else {
            Foot::Gated
        }
    }

    /// One foot's measurement `y = Rᵀ v + [lever]× b_g`: its innovation, `P Hᵀ`
    /// and `H P Hᵀ`, with `H = [0, Rᵀ, [Rᵀv]×, [lever]×, 0]` multiplied by its
    /// blocks.
    pub(super) fn leg_innovation(
        &self,
        y: Vector3,
        lever: Vector3,
    ) -> (Vector3, Matrix15x3, Matrix3) {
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
