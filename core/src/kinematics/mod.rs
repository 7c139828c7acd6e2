//! The LittleDog leg model: forward and inverse kinematics, the leg Jacobian, and the
//! contact point of a spherical foot.
//!
//! Each leg has three revolute joints: hip roll (axis body x), hip pitch and knee
//! (both about the rolled y axis). With joint angles `q = [roll, pitch, knee]` the
//! foot centre in the body frame is
//!
//! ```text
//! foot = hip_roll_origin + Rx(roll) · ( [0, hip_pitch_offset_y, 0]
//!            + Ry(pitch) · ( [0, 0, -upper_leg_length] + Ry(knee) · foot_center ) )
//! ```
//!
//! [`LITTLEDOG`] holds the published geometry (../shared/reference/littledog.toml);
//! configuration may replace it with any [`RobotGeometry`] that passes
//! [`RobotGeometry::validate`]. Inverse kinematics is analytic and returns an
//! [`IkError`] for a target it cannot reach within the joint limits: it never panics
//! and never clamps.

use crate::math::{PI, acos, atan2, cos, sin, sqrt, wrap_angle};
use crate::{Matrix3, Real, Vector3};

/// One of the four legs, in the project's order FL, FR, HL, HR.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Leg {
    /// Front left.
    FrontLeft = 0,
    /// Front right.
    FrontRight = 1,
    /// Hind left.
    HindLeft = 2,
    /// Hind right.
    HindRight = 3,
}

impl Leg {
    /// All legs, in wire and array order.
    pub const ALL: [Leg; 4] = [
        Leg::FrontLeft,
        Leg::FrontRight,
        Leg::HindLeft,
        Leg::HindRight,
    ];

    /// The leg's index in arrays of four (FL, FR, HL, HR).
    pub const fn index(self) -> usize {
        self as usize
    }

    /// True for the two front legs.
    pub const fn is_front(self) -> bool {
        matches!(self, Leg::FrontLeft | Leg::FrontRight)
    }

    /// True for the two left legs.
    pub const fn is_left(self) -> bool {
        matches!(self, Leg::FrontLeft | Leg::HindLeft)
    }

    /// The two-letter name used in files and logs: "FL", "FR", "HL", "HR".
    pub const fn name(self) -> &'static str {
        match self {
            Leg::FrontLeft => "FL",
            Leg::FrontRight => "FR",
            Leg::HindLeft => "HL",
            Leg::HindRight => "HR",
        }
    }
}

/// One of a leg's three joints, in wire and array order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Joint {
    /// Hip roll, about body x.
    HipRoll = 0,
    /// Hip pitch, about the rolled y axis.
    HipPitch = 1,
    /// Knee, about the same axis as hip pitch.
    Knee = 2,
}

impl Joint {
    /// All joints of a leg, in order.
    pub const ALL: [Joint; 3] = [Joint::HipRoll, Joint::HipPitch, Joint::Knee];

    /// The joint's name in files and logs.
    pub const fn name(self) -> &'static str {
        match self {
            Joint::HipRoll => "hip_roll",
            Joint::HipPitch => "hip_pitch",
            Joint::Knee => "knee",
        }
    }
}

/// The range a joint may move in, radians, inclusive.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointLimits {
    /// Lowest allowed angle.
    pub lower: Real,
    /// Highest allowed angle.
    pub upper: Real,
}

impl JointLimits {
    /// True if `angle` lies within the limits.
    pub fn contains(&self, angle: Real) -> bool {
        angle >= self.lower && angle <= self.upper
    }
}

/// Which way a leg's knee points: the inverse-kinematics branch to prefer.
///
/// LittleDog's front knees point backward and its hind knees forward (their joint
/// limits allow mostly that side), so the default picks those branches first.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KneeDirection {
    /// The knee sits behind the hip–foot line.
    Backward,
    /// The knee sits ahead of the hip–foot line.
    Forward,
}

/// The geometry of one leg, in metres and radians.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LegGeometry {
    /// Hip roll joint origin in the body frame.
    pub hip_roll_origin: [Real; 3],
    /// Hip pitch joint origin along y from the hip roll joint (signed: + on the left).
    pub hip_pitch_offset_y: Real,
    /// Knee origin below the hip pitch joint, along -z of the upper leg.
    pub upper_leg_length: Real,
    /// Foot centre in the lower-leg frame, from the knee.
    pub foot_center: [Real; 3],
    /// Joint limits, in [`Joint`] order.
    pub limits: [JointLimits; 3],
    /// Preferred inverse-kinematics branch.
    pub knee_direction: KneeDirection,
}

/// The geometry of the whole robot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RobotGeometry {
    /// The four legs in [`Leg`] order.
    pub legs: [LegGeometry; 4],
    /// Radius of the spherical feet.
    pub foot_radius: Real,
}

const fn limits(lower: Real, upper: Real) -> JointLimits {
    JointLimits { lower, upper }
}

const HIP_ROLL: JointLimits = limits(-0.6, 0.6);
const FRONT_LIMITS: [JointLimits; 3] = [HIP_ROLL, limits(-3.5, 2.4), limits(-3.1, 1.0)];
const HIND_LIMITS: [JointLimits; 3] = [HIP_ROLL, limits(-2.4, 3.5), limits(-1.0, 3.1)];

const fn littledog_leg(leg: Leg) -> LegGeometry {
    let x = if leg.is_front() { 0.101 } else { -0.101 };
    let side = if leg.is_left() { 1.0 } else { -1.0 };
    LegGeometry {
        hip_roll_origin: [x, side * 0.03625, 0.0],
        // The published model gives 0.0207 for HR and 0.0236 for the others; the
        // robot is built symmetric, so the default uses 0.0236 on every leg.
        hip_pitch_offset_y: side * 0.0236,
        upper_leg_length: 0.0751,
        foot_center: if leg.is_front() {
            [-0.0265, 0.0, -0.0985]
        } else {
            [0.0265, 0.0, -0.0985]
        },
        limits: if leg.is_front() {
            FRONT_LIMITS
        } else {
            HIND_LIMITS
        },
        knee_direction: if leg.is_front() {
            KneeDirection::Backward
        } else {
            KneeDirection::Forward
        },
    }
}

/// LittleDog's published geometry (../shared/reference/littledog.toml).
pub const LITTLEDOG: RobotGeometry = RobotGeometry {
    legs: [
        littledog_leg(Leg::FrontLeft),
        littledog_leg(Leg::FrontRight),
        littledog_leg(Leg::HindLeft),
        littledog_leg(Leg::HindRight),
    ],
    foot_radius: 0.010,
};

impl Default for RobotGeometry {
    fn default() -> Self {
        LITTLEDOG
    }
}

/// What is wrong with a [`RobotGeometry`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum GeometryError {
    /// A length, offset or limit is NaN or infinite.
    NonFinite {
        /// The leg it belongs to (`None` for the foot radius).
        leg: Option<Leg>,
    },
    /// The upper leg length is not positive.
    UpperLegNotPositive {
        /// The leg.
        leg: Leg,
    },
    /// The foot centre coincides with the knee.
    LowerLegZero {
        /// The leg.
        leg: Leg,
    },
    /// A joint's lower limit is above its upper limit.
    EmptyLimits {
        /// The leg.
        leg: Leg,
        /// The joint.
        joint: Joint,
    },
    /// A joint's range spans more than a full turn, so angles are ambiguous.
    LimitsWiderThanTurn {
        /// The leg.
        leg: Leg,
        /// The joint.
        joint: Joint,
    },
    /// The foot radius is negative.
    FootRadiusNegative,
}

/// Why inverse kinematics found no joint angles.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum IkError {
    /// The target has a NaN or infinite coordinate.
    NonFinite,
    /// No joint angles put the foot centre there: too far, too close, or on the roll axis.
    OutOfReach,
    /// The target is reachable only with this joint outside its limits.
    OutsideLimits {
        /// The first joint that would leave its limits on the preferred branch.
        joint: Joint,
    },
}

/// How far outside a joint limit, in radians, an inverse-kinematics solution may
/// fall by rounding alone and still count as at the limit (a few ulps of π).
#[cfg(not(feature = "f32"))]
pub const IK_LIMIT_ROUNDING: Real = 1e-10;
/// How far outside a joint limit, in radians, an inverse-kinematics solution may
/// fall by rounding alone and still count as at the limit (a few ulps of π).
#[cfg(feature = "f32")]
pub const IK_LIMIT_ROUNDING: Real = 1e-5;

/// Points and axes of one leg at given joint angles, in the body frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LegPose {
    /// Hip roll joint origin.
    pub hip_roll_origin: Vector3,
    /// Hip pitch joint origin.
    pub hip_pitch_origin: Vector3,
    /// Knee joint origin.
    pub knee_origin: Vector3,
    /// Foot centre.
    pub foot_center: Vector3,
    /// Axis of hip pitch and knee (unit, the rolled y axis).
    pub pitch_axis: Vector3,
    /// Orientation of the lower-leg frame in the body frame.
    pub lower_leg_rotation: Matrix3,
}

fn rot_x(angle: Real) -> Matrix3 {
    let (s, c) = (sin(angle), cos(angle));
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

fn rot_y(angle: Real) -> Matrix3 {
    let (s, c) = (sin(angle), cos(angle));
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

fn vec3(v: [Real; 3]) -> Vector3 {
    Vector3::new(v[0], v[1], v[2])
}

fn finite(v: Real) -> bool {
    v.is_finite()
}

impl LegGeometry {
    /// Every point and axis of the leg at joint angles `q` (forward kinematics).
    pub fn pose(&self, q: [Real; 3]) -> LegPose {
        let roll = rot_x(q[0]);
        let upper = roll * rot_y(q[1]);
        let lower = upper * rot_y(q[2]);
        let hip_roll_origin = vec3(self.hip_roll_origin);
        let hip_pitch_origin =
            hip_roll_origin + roll * Vector3::new(0.0, self.hip_pitch_offset_y, 0.0);
        let knee_origin = hip_pitch_origin + upper * Vector3::new(0.0, 0.0, -self.upper_leg_length);
        let foot_center = knee_origin + lower * vec3(self.foot_center);
        LegPose {
            hip_roll_origin,
            hip_pitch_origin,
            knee_origin,
            foot_center,
            pitch_axis: roll * Vector3::y(),
            lower_leg_rotation: lower,
        }
    }

    /// The foot centre in the body frame at joint angles `q`.
    pub fn foot_position(&self, q: [Real; 3]) -> Vector3 {
        self.pose(q).foot_center
    }

    /// The 3×3 Jacobian d(foot centre)/d(q) in the body frame; column `i` is joint `i`.
    pub fn jacobian(&self, q: [Real; 3]) -> Matrix3 {
        let p = self.pose(q);
        let roll = Vector3::x().cross(&(p.foot_center - p.hip_roll_origin));
        let pitch = p.pitch_axis.cross(&(p.foot_center - p.hip_pitch_origin));
        let knee = p.pitch_axis.cross(&(p.foot_center - p.knee_origin));
        Matrix3::from_columns(&[roll, pitch, knee])
    }

    /// The Jacobian by central differences with step `h` (rad): a check on
    /// [`LegGeometry::jacobian`], which is analytic.
    pub fn numeric_jacobian(&self, q: [Real; 3], h: Real) -> Matrix3 {
        let columns = [0, 1, 2].map(|i| {
            let (mut plus, mut minus) = (q, q);
            plus[i] += h;
            minus[i] -= h;
            (self.foot_position(plus) - self.foot_position(minus)) / (2.0 * h)
        });
        Matrix3::from_columns(&columns)
    }

    /// True if every joint angle lies within its limits.
    pub fn within_limits(&self, q: [Real; 3]) -> bool {
        q.iter().zip(&self.limits).all(|(a, l)| l.contains(*a))
    }

    /// Joint angles that put the foot centre at `target` (body frame), within limits.
    ///
    /// Of the up to four analytic solutions (foot below or above the hip, knee forward
    /// or backward) the first within limits is returned, in the order: foot below,
    /// knee on [`LegGeometry::knee_direction`]'s side; foot below, other knee; then the
    /// same with the foot above. Pitch angles are tried in their limits modulo a turn.
    pub fn inverse(&self, target: Vector3) -> Result<[Real; 3], IkError> {
        if !target.iter().all(|v| v.is_finite()) {
            return Err(IkError::NonFinite);
        }
        let d = target - vec3(self.hip_roll_origin);
        // Ry leaves y alone, so the foot's offset along the rolled y axis is constant.
        let lateral = self.hip_pitch_offset_y + self.foot_center[1];
        let r_yz_sq = d.y * d.y + d.z * d.z;
        let vertical_sq = r_yz_sq - lateral * lateral;
        if vertical_sq < 0.0 {
            return Err(IkError::OutOfReach);
        }
        // The lower leg seen in the pitch plane: straight down at κ = 0.
        let (fx, fz) = (self.foot_center[0], self.foot_center[2]);
        let lower_len = sqrt(fx * fx + fz * fz);
        let upper_len = self.upper_leg_length;
        // foot_center = Ry(ψ)·[0, 0, -lower_len]: the knee angle offset of the bent shin.
        let psi = atan2(-fx, -fz);
        let knee_sign = match self.knee_direction {
            KneeDirection::Backward => -1.0,
            KneeDirection::Forward => 1.0,
        };
        let mut first_violation = None;
        for below in [true, false] {
            let vertical = if below {
                -sqrt(vertical_sq)
            } else {
                sqrt(vertical_sq)
            };
            // Roll: Rx(roll)·[lateral, vertical] = [d.y, d.z] in the y–z plane.
            let roll = wrap_angle(atan2(d.z, d.y) - atan2(vertical, lateral));
            let (x, z) = (d.x, vertical);
            let reach_sq = x * x + z * z;
            let cos_knee = (reach_sq - upper_len * upper_len - lower_len * lower_len)
                / (2.0 * upper_len * lower_len);
            if !(-1.0..=1.0).contains(&cos_knee) {
                // Same reach on both roll branches: nothing further can succeed.
                return Err(first_violation.map_or(IkError::OutOfReach, |joint| {
                    IkError::OutsideLimits { joint }
                }));
            }
            let bend = acos(cos_knee);
            for sign in [knee_sign, -knee_sign] {
                let kappa = sign * bend;
                let knee = wrap_angle(kappa - psi);
                // The pitch-plane vector hip pitch → foot before pitching.
                let vx = -lower_len * sin(kappa);
                let vz = -upper_len - lower_len * cos(kappa);
                let pitch = wrap_angle(atan2(x, z) - atan2(vx, vz));
                match self.fit_limits([roll, pitch, knee]) {
                    Ok(q) => return Ok(q),
                    Err(joint) => {
                        first_violation.get_or_insert(joint);
                    }
                }
            }
        }
        Err(IkError::OutsideLimits {
            joint: first_violation.unwrap_or(Joint::HipRoll),
        })
    }

    /// `q` with each angle moved by a whole turn where that brings it within its
    /// limits, or the first joint no turn brings within.
    ///
    /// An angle within [`IK_LIMIT_ROUNDING`] outside a limit is a rounding error of
    /// the solution of a target that FK produced at that very limit: it is returned
    /// as the limit itself, so the result always lies within limits.
    fn fit_limits(&self, q: [Real; 3]) -> Result<[Real; 3], Joint> {
        let mut fitted = q;
        for ((angle, limits), joint) in fitted.iter_mut().zip(&self.limits).zip(Joint::ALL) {
            let turn = 2.0 * PI;
            let near = |a: &Real| {
                *a >= limits.lower - IK_LIMIT_ROUNDING && *a <= limits.upper + IK_LIMIT_ROUNDING
            };
            let found = [*angle, *angle - turn, *angle + turn]
                .into_iter()
                .find(near)
                .ok_or(joint)?;
            *angle = found.max(limits.lower).min(limits.upper);
        }
        Ok(fitted)
    }

    /// What is wrong with this leg's geometry, if anything.
    pub fn validate(&self, leg: Leg) -> Result<(), GeometryError> {
        let numbers = self
            .hip_roll_origin
            .iter()
            .chain(&self.foot_center)
            .chain([&self.hip_pitch_offset_y, &self.upper_leg_length])
            .chain(self.limits.iter().flat_map(|l| [&l.lower, &l.upper]));
        if !numbers.copied().all(finite) {
            return Err(GeometryError::NonFinite { leg: Some(leg) });
        }
        if self.upper_leg_length <= 0.0 {
            return Err(GeometryError::UpperLegNotPositive { leg });
        }
        if self.foot_center[0] == 0.0 && self.foot_center[2] == 0.0 {
            return Err(GeometryError::LowerLegZero { leg });
        }
        for (joint, l) in Joint::ALL.into_iter().zip(&self.limits) {
            if l.lower > l.upper {
                return Err(GeometryError::EmptyLimits { leg, joint });
            }
            if l.upper - l.lower >= 2.0 * PI {
                return Err(GeometryError::LimitsWiderThanTurn { leg, joint });
            }
        }
        Ok(())
    }
}

impl RobotGeometry {
    /// The geometry of one leg.
    pub fn leg(&self, leg: Leg) -> &LegGeometry {
        &self.legs[leg.index()]
    }

    /// What is wrong with this geometry, if anything.
    pub fn validate(&self) -> Result<(), GeometryError> {
        if !self.foot_radius.is_finite() {
            return Err(GeometryError::NonFinite { leg: None });
        }
        if self.foot_radius < 0.0 {
            return Err(GeometryError::FootRadiusNegative);
        }
        for leg in Leg::ALL {
            self.leg(leg).validate(leg)?;
        }
        Ok(())
    }

    /// Where a foot touches the ground: the point of the foot sphere furthest along
    /// `-ground_normal` (thesis 4.2: rolling contact). `foot_center` and
    /// `ground_normal` are in the same frame; the normal need not be unit length.
    pub fn contact_point(
        &self,
        foot_center: Vector3,
        ground_normal: Vector3,
    ) -> Result<Vector3, ContactError> {
        foot_contact_point(foot_center, ground_normal, self.foot_radius)
    }
}

/// Why a foot contact point could not be computed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum ContactError {
    /// The ground normal is zero, NaN or infinite.
    BadNormal,
}

/// The contact point of a sphere of `radius` centred at `foot_center` resting on a
/// plane with normal `ground_normal` (pointing away from the ground).
pub fn foot_contact_point(
    foot_center: Vector3,
    ground_normal: Vector3,
    radius: Real,
) -> Result<Vector3, ContactError> {
    let norm = ground_normal.norm();
    if !(norm.is_finite() && norm > 0.0) {
        return Err(ContactError::BadNormal);
    }
    Ok(foot_center - ground_normal * (radius / norm))
}

#[cfg(test)]
mod tests;
