//! The robot's attitude filter's yaw drift, measured while the robot stands still.
//!
//! The on-robot attitude filter levels itself on gravity but has nothing to hold its
//! heading: its yaw turns away from the body's at a slow, steady rate (LittleDog's
//! drifts about 1° a minute, 4.5 cm sideways over the thesis's 40-step walk). While
//! the robot stands still (four feet planted, every joint within a tolerance of
//! where it was when the stillness began, for long enough) its body does not turn,
//! so whatever turn the attitude filter reports is its drift: a least-squares line
//! through those yaw readings against time measures the rate. Still spells pool,
//! each with its own intercept, so a stop later in a run refines what the stand
//! before it measured. Pronto's "yaw lock" rests on the same fact: a standing robot
//! does not turn.

use crate::protocol::{JOINTS, LEGS, State};
use crate::time::Instant;
use crate::{Real, UnitQuaternion};

/// A still spell under way: where it started and its sums (time since its start, s;
/// yaw turned since its start, rad).
#[derive(Clone, Copy, Debug)]
struct Spell {
    joints: [f32; JOINTS],
    start: Instant,
    attitude: UnitQuaternion,
    n: Real,
    t: Real,
    yaw: Real,
    tt: Real,
    t_yaw: Real,
}

impl Spell {
    /// Its centred sums `Σ(t − t̄)²` and `Σ(t − t̄)(ψ − ψ̄)`.
    fn centred(&self) -> (Real, Real) {
        if self.n < 2.0 {
            return (0.0, 0.0);
        }
        (
            self.tt - self.t * self.t / self.n,
            self.t_yaw - self.t * self.yaw / self.n,
        )
    }
}

/// The attitude filter's yaw drift rate, from the still spells seen so far.
#[derive(Clone, Copy, Debug)]
pub struct YawDrift {
    /// A joint moving more than this from the spell's first angles ends it, rad.
    tolerance: Real,
    /// A spell counts once it has lasted this long, s.
    least: Real,
    spell: Option<Spell>,
    /// The centred sums of the spells that ended, long enough to count.
    tt: Real,
    t_yaw: Real,
}

impl YawDrift {
    /// Spells end when a joint moves `tolerance` (rad) and count after `least` (s).
    pub fn new(tolerance: Real, least: Real) -> Self {
        YawDrift {
            tolerance,
            least,
            spell: None,
            tt: 0.0,
            t_yaw: 0.0,
        }
    }

    /// Takes a state with the gait's stance set, stamped `now`, and the attitude
    /// filter's orientation in it.
    pub fn update(
        &mut self,
        state: &State,
        stance: [bool; LEGS],
        attitude: &UnitQuaternion,
        now: Instant,
    ) {
        let planted = stance.iter().all(|s| *s);
        let tolerance = self.tolerance;
        let still = |spell: &Spell| {
            spell
                .joints
                .iter()
                .zip(&state.joint_angles)
                .all(|(a, b)| Real::from((a - b).abs()) <= tolerance)
        };
        match self.spell.as_mut() {
            Some(spell) if planted && still(spell) => {
                let Some(t) = now.checked_since(spell.start).map(|d| d.secs()) else {
                    self.spell = None;
                    return;
                };
                // The turn about the world's vertical since the spell began.
                let yaw = (attitude * spell.attitude.inverse()).scaled_axis().z;
                spell.n += 1.0;
                spell.t += t;
                spell.yaw += yaw;
                spell.tt += t * t;
                spell.t_yaw += t * yaw;
            }
            _ => {
                if let Some(ended) = self.spell.take().filter(|s| self.counts(s, now)) {
                    let (tt, t_yaw) = ended.centred();
                    self.tt += tt;
                    self.t_yaw += t_yaw;
                }
                self.spell = planted.then_some(Spell {
                    joints: state.joint_angles,
                    start: now,
                    attitude: *attitude,
                    n: 1.0,
                    t: 0.0,
                    yaw: 0.0,
                    tt: 0.0,
                    t_yaw: 0.0,
                });
            }
        }
    }

    /// Whether `spell` has lasted long enough to count by `now`.
    fn counts(&self, spell: &Spell, now: Instant) -> bool {
        now.checked_since(spell.start)
            .is_some_and(|d| d.secs() >= self.least)
    }

    /// The drift rate, rad/s about the vertical (positive: the attitude filter's
    /// heading turns left of the body's); zero until a spell has counted.
    pub fn rate(&self, now: Instant) -> Real {
        let (mut tt, mut t_yaw) = (self.tt, self.t_yaw);
        if let Some(spell) = self.spell.filter(|s| self.counts(s, now)) {
            let (a, b) = spell.centred();
            tt += a;
            t_yaw += b;
        }
        if tt > 0.0 { t_yaw / tt } else { 0.0 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Vector3;

    /// A robot standing on its feet (the odometry tests' pose).
    fn standing() -> State {
        let (body, feet) = crate::odometry::testing::standing();
        crate::odometry::testing::state_for(&body, &feet)
    }

    fn at(ms: u64) -> Instant {
        Instant::from_micros(ms * 1000)
    }

    fn turned(yaw: Real) -> UnitQuaternion {
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
    }

    #[test]
    fn a_still_robot_measures_the_drift_and_a_moving_one_does_not() {
        let rate = 2.9e-4; // 1°/min
        let mut drift = YawDrift::new(0.002, 0.5);
        let mut state = standing();
        // Standing still 1 s: the attitude turns by the drift alone.
        for k in 0..100 {
            let t = at(10 * k);
            drift.update(&state, [true; 4], &turned(0.3 + rate * 0.01 * k as Real), t);
        }
        let measured = drift.rate(at(990));
        assert!((measured - rate).abs() < 1e-6, "{measured}");
        // Walking: the joints move, the body turns fast; the rate stays.
        for k in 100..300 {
            state.joint_angles[4] = 0.01 * (k - 100) as f32;
            drift.update(
                &state,
                [k % 2 == 0; 4],
                &turned(0.02 * k as Real),
                at(10 * k),
            );
        }
        let kept = drift.rate(at(2990));
        assert!((kept - rate).abs() < 1e-6, "{kept}");
    }

    #[test]
    fn a_short_pause_does_not_count() {
        let mut drift = YawDrift::new(0.002, 0.5);
        let state = standing();
        for k in 0..30 {
            drift.update(&state, [true; 4], &turned(0.001 * k as Real), at(10 * k));
        }
        assert_eq!(drift.rate(at(290)), 0.0);
    }

    #[test]
    fn spells_pool_with_their_own_intercepts() {
        let rate = -2.9e-4;
        let mut drift = YawDrift::new(0.002, 0.5);
        let mut state = standing();
        let mut k = 0;
        for spell in 0..2 {
            // A different heading at each stop: the intercept is the spell's own.
            state.joint_angles[0] = 0.1 * spell as f32;
            for _ in 0..80 {
                let yaw = 1.0 * spell as Real + rate * 0.01 * k as Real;
                drift.update(&state, [true; 4], &turned(yaw), at(10 * k));
                k += 1;
            }
        }
        let measured = drift.rate(at(10 * k));
        assert!((measured - rate).abs() < 1e-6, "{measured}");
    }
}
