//! Safety: every outgoing command is checked, a fall is detected, and a stop reaches
//! the safe crouch from any posture.
//!
//! A command that fails [`check_targets`] is not sent and not clamped: the caller
//! reports the [`Violation`] and keeps the last good command (or stops).

use crate::Real;
use crate::kinematics::{Joint, Leg, RobotGeometry};
use crate::math::{PI, acos, cos, sqrt};
use crate::time::Instant;

/// The crouch: body about 10 cm up, feet under the hips. The robot's own low-level
/// computer uses the same posture for its limp-safe crouch.
pub const CROUCH: [Real; 12] = [
    0.0, 1.2, -2.4, 0.0, 1.2, -2.4, 0.0, -1.2, 2.4, 0.0, -1.2, 2.4,
];

/// Limits the onboard computer holds its own commands to.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SafetyLimits {
    /// Fastest a joint target may move, rad/s.
    pub max_joint_velocity: Real,
    /// Tilt of the body's z axis from vertical beyond which the robot has fallen, rad.
    pub fall_tilt: Real,
    /// Fastest a joint moves on the way to the crouch, rad/s.
    pub stop_joint_velocity: Real,
}

impl Default for SafetyLimits {
    fn default() -> Self {
        SafetyLimits {
            max_joint_velocity: 12.0,
            fall_tilt: 0.7,
            stop_joint_velocity: 2.0,
        }
    }
}

/// Why a command may not go out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Violation {
    /// A target is NaN or infinite.
    NonFinite {
        /// The leg.
        leg: Leg,
        /// The joint.
        joint: Joint,
    },
    /// A target lies outside its joint's limits.
    OutsideLimits {
        /// The leg.
        leg: Leg,
        /// The joint.
        joint: Joint,
    },
    /// A target moves faster than [`SafetyLimits::max_joint_velocity`] from the last.
    TooFast {
        /// The leg.
        leg: Leg,
        /// The joint.
        joint: Joint,
    },
}

/// Checks joint targets against the joint limits and, given the previous targets
/// `dt` seconds ago, against the velocity limit.
pub fn check_targets(
    geometry: &RobotGeometry,
    limits: &SafetyLimits,
    targets: &[Real; 12],
    previous: Option<(&[Real; 12], Real)>,
) -> Result<(), Violation> {
    for (i, &q) in targets.iter().enumerate() {
        let (leg, joint) = (Leg::ALL[i / 3], Joint::ALL[i % 3]);
        if !q.is_finite() {
            return Err(Violation::NonFinite { leg, joint });
        }
        if !geometry.leg(leg).limits[i % 3].contains(q) {
            return Err(Violation::OutsideLimits { leg, joint });
        }
        if let Some((before, dt)) = previous
            && dt > 0.0
            && (q - before[i]).abs() / dt > limits.max_joint_velocity
        {
            return Err(Violation::TooFast { leg, joint });
        }
    }
    Ok(())
}

/// The angle between the body's z axis and the world's, from an orientation
/// quaternion `[w, x, y, z]` (need not be normalised), rad.
pub fn tilt(orientation: [f32; 4]) -> Real {
    let [w, x, y, z] = orientation.map(|v| v as Real);
    let norm_sq = w * w + x * x + y * y + z * z;
    if norm_sq.is_nan() || norm_sq <= 0.0 || norm_sq.is_infinite() {
        return PI;
    }
    // z component of R·ẑ: 1 − 2(x² + y²) for a unit quaternion.
    let up = 1.0 - 2.0 * (x * x + y * y) / norm_sq;
    acos(up.clamp(-1.0, 1.0))
}

/// Latches a fall once the tilt stays beyond the limit for `confirm` samples.
#[derive(Clone, Copy, Debug)]
pub struct FallDetector {
    limit: Real,
    confirm: u32,
    over: u32,
    fallen: bool,
}

impl FallDetector {
    /// A detector for `limit` rad of tilt, confirmed over `confirm` samples.
    pub const fn new(limit: Real, confirm: u32) -> Self {
        FallDetector {
            limit,
            confirm,
            over: 0,
            fallen: false,
        }
    }

    /// Takes a sample; returns whether the robot has fallen (latched).
    pub fn update(&mut self, orientation: [f32; 4]) -> bool {
        if tilt(orientation) > self.limit {
            self.over = self.over.saturating_add(1);
        } else {
            self.over = 0;
        }
        if self.over >= self.confirm.max(1) {
            self.fallen = true;
        }
        self.fallen
    }

    /// Whether a fall was detected.
    pub fn fallen(&self) -> bool {
        self.fallen
    }

    /// Forgets a fall (an operator set the robot back up).
    pub fn reset(&mut self) {
        self.over = 0;
        self.fallen = false;
    }
}

/// A joint-space move from any posture to [`CROUCH`], no joint faster than the stop
/// velocity, smooth at both ends. Joint space is a box, so every posture on the way
/// lies within limits when both ends do.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StopTrajectory {
    from: [Real; 12],
    start: Instant,
    duration: Real,
}

impl StopTrajectory {
    /// Starts at `now` from joint targets `from`.
    pub fn new(from: [Real; 12], now: Instant, limits: &SafetyLimits) -> Self {
        let largest = from
            .iter()
            .zip(&CROUCH)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, Real::max);
        // A cosine blend peaks at π/2 × distance / duration.
        let duration = (PI / 2.0 * largest / limits.stop_joint_velocity).max(0.5);
        StopTrajectory {
            from,
            start: now,
            duration,
        }
    }

    /// The targets at `now`.
    pub fn targets(&self, now: Instant) -> [Real; 12] {
        let s = ((now - self.start).secs() / self.duration).clamp(0.0, 1.0);
        let blend = 0.5 - 0.5 * cos(PI * s);
        core::array::from_fn(|i| self.from[i] + (CROUCH[i] - self.from[i]) * blend)
    }

    /// Whether the crouch is reached at `now`.
    pub fn done(&self, now: Instant) -> bool {
        (now - self.start).secs() >= self.duration
    }

    /// How long the move takes, s.
    pub fn duration(&self) -> Real {
        self.duration
    }
}

/// Length of a vector of joint differences (for logs and tests).
pub fn joint_distance(a: &[Real; 12], b: &[Real; 12]) -> Real {
    sqrt(a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::LITTLEDOG;

    /// Rounding of the chosen scalar over a few operations on angles of a few rad.
    const ROUNDING: Real = if cfg!(feature = "f32") { 1e-5 } else { 1e-9 };

    const STAND: [Real; 12] = [
        0.0, 0.665, -1.399, 0.0, 0.665, -1.399, 0.0, -0.665, 1.399, 0.0, -0.665, 1.399,
    ];

    #[test]
    fn commands_outside_limits_too_fast_or_nan_are_refused_by_name() {
        let limits = SafetyLimits::default();
        assert_eq!(check_targets(&LITTLEDOG, &limits, &STAND, None), Ok(()));
        let mut bad = STAND;
        bad[5] = 1.5; // FR knee upper limit is 1.0
        assert_eq!(
            check_targets(&LITTLEDOG, &limits, &bad, None),
            Err(Violation::OutsideLimits {
                leg: Leg::FrontRight,
                joint: Joint::Knee
            })
        );
        let mut jump = STAND;
        jump[0] = 0.3; // 0.3 rad in 10 ms is 30 rad/s
        assert_eq!(
            check_targets(&LITTLEDOG, &limits, &jump, Some((&STAND, 0.01))),
            Err(Violation::TooFast {
                leg: Leg::FrontLeft,
                joint: Joint::HipRoll
            })
        );
        assert_eq!(
            check_targets(&LITTLEDOG, &limits, &jump, Some((&STAND, 0.1))),
            Ok(())
        );
        let mut nan = STAND;
        nan[11] = Real::NAN;
        assert!(matches!(
            check_targets(&LITTLEDOG, &limits, &nan, None),
            Err(Violation::NonFinite {
                leg: Leg::HindRight,
                ..
            })
        ));
    }

    #[test]
    fn tilt_and_fall_detection() {
        assert!(tilt([1.0, 0.0, 0.0, 0.0]).abs() < 1e-6);
        let half = (0.25 * PI) as f32;
        let rolled = [libm::cosf(half), libm::sinf(half), 0.0, 0.0]; // 90° roll
        assert!((tilt(rolled) - PI / 2.0).abs() < 1e-5);
        assert_eq!(tilt([0.0; 4]), PI);
        let mut d = FallDetector::new(0.7, 3);
        assert!(!d.update(rolled) && !d.update(rolled));
        assert!(d.update(rolled));
        assert!(d.update([1.0, 0.0, 0.0, 0.0]), "latched");
        d.reset();
        assert!(!d.fallen());
    }

    #[test]
    fn the_stop_reaches_the_crouch_from_any_posture_within_limits_and_speed() {
        let limits = SafetyLimits::default();
        let postures = [
            STAND,
            [
                0.5, -3.0, 0.8, -0.5, 2.0, -3.0, 0.3, 3.0, -0.9, -0.3, -2.0, 3.0,
            ],
        ];
        for from in postures {
            let stop = StopTrajectory::new(from, Instant::ZERO, &limits);
            let mut previous = stop.targets(Instant::ZERO);
            assert_eq!(previous, from);
            let ticks = (stop.duration() * 100.0) as u64 + 2;
            for k in 1..=ticks {
                let now = Instant::from_millis(10 * k);
                let q = stop.targets(now);
                // Within limits and at most the stop velocity (plus rounding).
                assert_eq!(check_targets(&LITTLEDOG, &limits, &q, None), Ok(()));
                for i in 0..12 {
                    assert!(
                        (q[i] - previous[i]).abs() <= limits.stop_joint_velocity * 0.01 + ROUNDING
                    );
                }
                previous = q;
            }
            assert!(stop.done(Instant::from_millis(10 * ticks)));
            assert!(joint_distance(&previous, &CROUCH) < ROUNDING);
        }
    }
}
