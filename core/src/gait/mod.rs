//! Gaits: a statically stable crawl and a trot, with steering (thesis 3.3).
//! (One file past 600 lines: the stance, swing, shift and parameter changes share
//! one cycle's arithmetic; its tests stand apart in `tests.rs`.)
//!
//! A gait is a pure function of time once started: [`Gait::sample`] gives, for any
//! instant, every foot's target in the body frame, which feet are in stance, and the
//! phase. Joint targets follow by the core's inverse kinematics
//! ([`Gait::joint_targets`]). New parameters take effect at the next cycle boundary:
//! a foot planted then is carried from where it was until its swing, and the body
//! shift goes on from where it was, so a change never makes a foot or the body jump.
//!
//! **Stance.** Each foot is planted for part of the cycle. While planted it moves
//! in the body frame as the ground does under a body that advances `step_length` and
//! turns `steering × max_turn` per cycle, through its home position at mid-stance:
//! every planted foot follows the same rigid motion. A new steering is reached by at
//! most [`MAX_STEERING_CHANGE`] a cycle.
//!
//! **Swing.** A foot lifts, moves to where its next stance begins, and lands,
//! following a smooth profile `step_height` high.
//!
//! **Rolling feet.** The plan above is for the feet's contact points. LittleDog's
//! feet are spheres of radius `r` fixed to the shins (thesis 4.2): as a planted
//! shin pitches by `Δφ` the foot rolls, and its centre moves `r Δφ` along the ground
//! relative to where it touches (and `−r Δψ` sideways as the hip rolls by `Δψ`).
//! The targets are therefore the centres of feet rolled that far from their home
//! posture ([`Gait::sample`] solves it by a few fixed-point steps of the inverse
//! kinematics). Planning the centres instead would drag each planted foot by what it
//! rolls: the crawl's shins turn 0.43 rad a stance, so the robot walked 7 % further
//! than its step length, and the planted shins, turning at different rates, pushed
//! their feet against each other by up to 9 mm/s.
//!
//! **Crawl.** One foot in flight at a time, in the order HR, FR, HL, FL, each in the
//! middle of its quarter of the cycle, so that all four stand between swings. At the
//! middle of each swing the body centre is over the support triangle of the other
//! three feet ([`CRAWL_SHIFT_ACROSS`], [`CRAWL_SHIFT_FORE_AFT`] of the way to its
//! centroid), and it moves smoothly from one such point to the next. The
//! [`support_margin`] of the body centre stays above 1 cm for the defaults (tested).
//!
//! **Trot.** Diagonal pairs (FL+HR, FR+HL) swing in alternate halves of the cycle.

use crate::kinematics::{IkError, Leg, RobotGeometry};
use crate::math::{PI, cos, rem_euclid, sin};
use crate::time::Instant;
use crate::{Real, Vector3};

pub mod exercise;
mod support;

pub use support::support_margin;

/// Which gait.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GaitKind {
    /// Statically stable crawl: one foot in flight at a time.
    Crawl,
    /// Trot: diagonal pairs.
    Trot,
}

/// How far across (y) the crawl moves the body toward the support triangle's
/// centroid at mid-swing.
pub const CRAWL_SHIFT_ACROSS: Real = 1.0;
/// How far along (x) the crawl moves the body toward the support triangle's
/// centroid at mid-swing: less than across, since the fore-aft shift reverses every
/// quarter.
pub const CRAWL_SHIFT_FORE_AFT: Real = 0.4;

/// The most the steering changes at one cycle boundary, and the most it changes
/// where the step lengthens there too. A turn reversed at once carries the feet
/// planted then out of their legs' reach (the crawl's front legs, from full left to
/// full right) or drives a joint past the safety check's speed; half the range a
/// cycle, a quarter with a longer step (a search's half step walked on), keeps
/// every change of step length and steering reachable and within it
/// (`gait::tests`).
pub const MAX_STEERING_CHANGE: [Real; 2] = [1.0, 0.5];

/// Parameters of a gait, SI units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GaitParams {
    /// Distance the body advances per cycle, m (each foot moves once per cycle).
    pub step_length: Real,
    /// Height a swinging foot lifts, m.
    pub step_height: Real,
    /// Duration of one cycle, s.
    pub period: Real,
    /// Body centre above the ground, m.
    pub body_height: Real,
    /// Steering in [-1, 1]: positive turns left.
    pub steering: Real,
    /// Turn per cycle at steering ±1, rad.
    pub max_turn: Real,
    /// Fraction of its quarter (crawl) or half (trot) a foot spends in the air.
    pub swing_fraction: Real,
    /// Half the distance between left and right feet, m.
    pub stance_half_width: Real,
}

impl GaitParams {
    /// The crawl of the thesis's trial: 8 cm steps.
    pub const CRAWL: GaitParams = GaitParams {
        step_length: 0.08,
        step_height: 0.03,
        period: 2.4,
        body_height: 0.15,
        steering: 0.0,
        max_turn: 0.25,
        swing_fraction: 0.6,
        stance_half_width: 0.075,
    };

    /// A trot at 0.1 m/s.
    pub const TROT: GaitParams = GaitParams {
        step_length: 0.05,
        step_height: 0.025,
        period: 0.5,
        body_height: 0.15,
        steering: 0.0,
        max_turn: 0.15,
        swing_fraction: 0.6,
        stance_half_width: 0.075,
    };

    /// The default parameters of a gait.
    pub const fn default_for(kind: GaitKind) -> GaitParams {
        match kind {
            GaitKind::Crawl => GaitParams::CRAWL,
            GaitKind::Trot => GaitParams::TROT,
        }
    }

    /// Walking speed, m/s.
    pub fn speed(&self) -> Real {
        self.step_length / self.period
    }

    /// The first parameter outside its range, if any.
    pub fn validate(&self) -> Result<(), GaitError> {
        let checks: [(GaitField, Real, Real, Real); 8] = [
            (GaitField::StepLength, self.step_length, 0.0, 0.12),
            (GaitField::StepHeight, self.step_height, 0.0, 0.06),
            (GaitField::Period, self.period, 0.2, 20.0),
            (GaitField::BodyHeight, self.body_height, 0.08, 0.17),
            (GaitField::Steering, self.steering, -1.0, 1.0),
            (GaitField::MaxTurn, self.max_turn, 0.0, 0.5),
            (GaitField::SwingFraction, self.swing_fraction, 0.2, 0.95),
            (
                GaitField::StanceHalfWidth,
                self.stance_half_width,
                0.05,
                0.11,
            ),
        ];
        for (field, value, low, high) in checks {
            if !(value.is_finite() && value >= low && value <= high) {
                return Err(GaitError::OutOfRange { field });
            }
        }
        Ok(())
    }
}

/// A gait parameter, to name it in errors.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GaitField {
    /// `step_length`, allowed [0, 0.12] m.
    StepLength,
    /// `step_height`, allowed [0, 0.06] m.
    StepHeight,
    /// `period`, allowed [0.2, 20] s.
    Period,
    /// `body_height`, allowed [0.08, 0.17] m.
    BodyHeight,
    /// `steering`, allowed [-1, 1].
    Steering,
    /// `max_turn`, allowed [0, 0.5] rad.
    MaxTurn,
    /// `swing_fraction`, allowed [0.2, 0.95].
    SwingFraction,
    /// `stance_half_width`, allowed [0.05, 0.11] m.
    StanceHalfWidth,
}

impl GaitField {
    /// The parameter's name and allowed range, as configuration files spell them.
    pub const fn describe(self) -> (&'static str, Real, Real) {
        match self {
            GaitField::StepLength => ("step_length", 0.0, 0.12),
            GaitField::StepHeight => ("step_height", 0.0, 0.06),
            GaitField::Period => ("period", 0.2, 20.0),
            GaitField::BodyHeight => ("body_height", 0.08, 0.17),
            GaitField::Steering => ("steering", -1.0, 1.0),
            GaitField::MaxTurn => ("max_turn", 0.0, 0.5),
            GaitField::SwingFraction => ("swing_fraction", 0.2, 0.95),
            GaitField::StanceHalfWidth => ("stance_half_width", 0.05, 0.11),
        }
    }
}

/// Why a gait could not start or give joint targets.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GaitError {
    /// A parameter is NaN, infinite or outside its range.
    OutOfRange {
        /// Which.
        field: GaitField,
    },
    /// A foot target has no inverse-kinematics solution.
    Unreachable {
        /// The leg.
        leg: Leg,
        /// Why.
        why: IkError,
    },
}

/// Fixed-point steps of the rolling-foot correction: each shrinks its error about
/// 15× (a centre moved by `δ` turns the shin by about `δ / 0.15 m`), so three leave
/// micrometres.
const ROLLING_STEPS: usize = 3;

/// The gait at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GaitSample {
    /// Foot centre targets, body frame, in [`Leg`] order.
    pub feet: [Vector3; 4],
    /// Which feet are planted.
    pub stance: [bool; 4],
    /// Phase within the cycle, [0, 1).
    pub phase: Real,
    /// Cycles completed since the gait started.
    pub cycle: u64,
}

impl GaitSample {
    /// Feet in stance.
    pub fn stance_count(&self) -> usize {
        self.stance.iter().filter(|s| **s).count()
    }
}

/// A running gait.
#[derive(Clone, Copy, Debug)]
pub struct Gait {
    kind: GaitKind,
    params: GaitParams,
    pending: Option<GaitParams>,
    geometry: RobotGeometry,
    /// Each leg's joint angles at its home (for the rolling feet), if reachable.
    home_angles: [Option<[Real; 3]>; 4],
    cycle_start: Instant,
    cycle: u64,
    /// The last change of parameters (it matters in the first cycle after it).
    switch: Option<Switch>,
}

/// A change of parameters at a cycle boundary: the first cycle under the new ones,
/// the ones before, and how far each foot planted at the change is from where the
/// new ones put it (carried until it lifts).
#[derive(Clone, Copy, Debug)]
struct Switch {
    cycle: u64,
    before: GaitParams,
    carry: [Vector3; 4],
}

/// Where each leg's swing starts in the cycle, and how long it lasts (cycle units).
fn swing_window(kind: GaitKind, leg: Leg, swing_fraction: Real) -> (Real, Real) {
    match kind {
        GaitKind::Crawl => {
            let quarter = match leg {
                Leg::HindRight => 0.0,
                Leg::FrontRight => 1.0,
                Leg::HindLeft => 2.0,
                Leg::FrontLeft => 3.0,
            };
            (
                (quarter + (1.0 - swing_fraction) / 2.0) / 4.0,
                swing_fraction / 4.0,
            )
        }
        GaitKind::Trot => {
            let half = match leg {
                Leg::FrontLeft | Leg::HindRight => 0.0,
                Leg::FrontRight | Leg::HindLeft => 0.5,
            };
            (half + 0.25 * (1.0 - swing_fraction), swing_fraction / 2.0)
        }
    }
}

/// A smooth step from 0 (s ≤ 0) to 1 (s ≥ 1), with zero slope at both ends.
/// Whether `leg` is planted at `phase` (outside its swing window).
fn planted(kind: GaitKind, leg: Leg, swing_fraction: Real, phase: Real) -> bool {
    let (start, length) = swing_window(kind, leg, swing_fraction);
    rem_euclid(phase - start, 1.0) >= length
}

/// Where a gait is at a time: see [`Gait::cycle_at`].
#[derive(Clone, Copy, Debug)]
struct CycleAt {
    ended: u64,
    start: Instant,
    params: GaitParams,
    pending: Option<GaitParams>,
    phase: Real,
}

fn smooth(s: Real) -> Real {
    let s = s.clamp(0.0, 1.0);
    0.5 - 0.5 * cos(PI * s)
}

impl Gait {
    /// Starts a gait at `now` for a robot of `geometry`.
    pub fn new(
        kind: GaitKind,
        params: GaitParams,
        geometry: RobotGeometry,
        now: Instant,
    ) -> Result<Gait, GaitError> {
        params.validate()?;
        let mut gait = Gait {
            kind,
            params,
            pending: None,
            geometry,
            home_angles: [None; 4],
            cycle_start: now,
            cycle: 0,
            switch: None,
        };
        gait.home_angles = gait.solve_homes();
        Ok(gait)
    }

    /// Each leg's joint angles at its home under the parameters in force.
    fn solve_homes(&self) -> [Option<[Real; 3]>; 4] {
        Leg::ALL.map(|leg| self.geometry.leg(leg).inverse(self.home(leg)).ok())
    }

    /// When the current cycle began (the gait's start, before its first cycle ends).
    pub fn start(&self) -> Instant {
        self.cycle_start
    }

    /// Which gait this is.
    pub fn kind(&self) -> GaitKind {
        self.kind
    }

    /// The parameters in force.
    pub fn params(&self) -> GaitParams {
        self.params
    }

    /// The parameters the next cycle will use (the pending ones, else those in force).
    pub fn next_params(&self) -> GaitParams {
        self.pending.unwrap_or(self.params)
    }

    /// New parameters, in force from the next cycle boundary; a steering more than
    /// [`MAX_STEERING_CHANGE`] from the one in force is reached by that much a
    /// cycle.
    pub fn set_params(&mut self, params: GaitParams) -> Result<(), GaitError> {
        params.validate()?;
        self.pending = Some(params);
        Ok(())
    }

    /// A foot's home: under its hip, `stance_half_width` out, `body_height` down.
    pub fn home(&self, leg: Leg) -> Vector3 {
        let o = self.geometry.leg(leg).hip_roll_origin;
        let side = if leg.is_left() { 1.0 } else { -1.0 };
        Vector3::new(
            o[0],
            side * self.params.stance_half_width,
            -self.params.body_height,
        )
    }

    /// The centre target of `leg`'s foot whose contact point the plan puts at
    /// `planned` less the foot radius: the foot rolled from its home posture by the
    /// shin's pitch and the hip's roll there (first order in the roll angle). Left as
    /// planned where the inverse kinematics has no solution, which
    /// [`Gait::joint_targets`] then reports.
    fn rolled(&self, leg: Leg, planned: Vector3) -> Vector3 {
        let g = self.geometry.leg(leg);
        let r = self.geometry.foot_radius;
        let Some(home) = self.home_angles[leg.index()] else {
            return planned;
        };
        let mut target = planned;
        for _ in 0..ROLLING_STEPS {
            let Ok(q) = g.inverse(target) else {
                return planned;
            };
            target = planned
                + Vector3::new(
                    r * (q[1] + q[2] - home[1] - home[2]),
                    -r * (q[0] - home[0]),
                    0.0,
                );
        }
        target
    }

    /// Where a planted foot is, `tau` cycles after mid-stance (body frame, before
    /// any body shift): its home carried by the ground's motion under a body that
    /// advances `step_length` and turns `θ = steering × max_turn` a cycle,
    /// `ṗ = −step_length x̂ − θ ẑ × p`, whose solution is
    /// `Rz(−θτ) home − step_length (sin θτ, cos θτ − 1) / θ`. Every planted foot
    /// follows the same rigid motion, whatever its phase.
    fn stance_point(&self, leg: Leg, tau: Real) -> Vector3 {
        let p = &self.params;
        let turn = p.steering * p.max_turn * tau;
        let home = self.home(leg);
        let (s, c) = (sin(turn), cos(turn));
        // sin(a)/a and (cos(a) − 1)/a, by their series near a = 0.
        let (along, across) = if turn.abs() > 1e-4 {
            (s / turn, (c - 1.0) / turn)
        } else {
            (1.0 - turn * turn / 6.0, -turn / 2.0)
        };
        let drift = p.step_length * tau;
        Vector3::new(
            c * home.x + s * home.y - drift * along,
            -s * home.x + c * home.y - drift * across,
            home.z,
        )
    }

    /// The nominal foot target and stance flag of `leg` at `phase`, before the body shift.
    fn nominal(&self, leg: Leg, phase: Real) -> (Vector3, bool) {
        let (start, length) = swing_window(self.kind, leg, self.params.swing_fraction);
        let stance_length = 1.0 - length;
        let since_swing = rem_euclid(phase - start, 1.0);
        // A foot planted at a change of parameters is carried until it lifts.
        let carry = match self.switch {
            Some(sw) if sw.cycle == self.cycle && phase < start + length => sw.carry[leg.index()],
            _ => Vector3::zeros(),
        };
        if !planted(self.kind, leg, self.params.swing_fraction, phase) {
            let s = since_swing / length;
            let lift = self.stance_point(leg, stance_length / 2.0) + carry;
            let land = self.stance_point(leg, -stance_length / 2.0);
            let along = smooth(s);
            let mut p = lift + (land - lift) * along;
            p.z += self.params.step_height * sin(PI * s);
            (p, false)
        } else {
            let tau = since_swing - length - stance_length / 2.0;
            (self.stance_point(leg, tau) + carry, true)
        }
    }

    /// The gait with no foot carried: as a cycle ends, or as the next begins.
    fn uncarried(&self) -> Gait {
        Gait {
            switch: None,
            ..*self
        }
    }

    /// The gait as it was before the change of parameters this cycle began with.
    fn before_switch(&self) -> Option<Gait> {
        self.switch
            .filter(|sw| sw.cycle == self.cycle)
            .map(|sw| Gait {
                params: sw.before,
                switch: None,
                cycle: self.cycle.wrapping_sub(1),
                ..*self
            })
    }

    /// The body shift at `phase` (crawl only): at each swing's middle the body
    /// centre sits over the support triangle of the other three feet (fully across,
    /// [`CRAWL_SHIFT_FORE_AFT`] of the way along); between swings it moves smoothly
    /// from one such point to the next, so the body never jerks.
    fn body_shift(&self, phase: Real) -> Vector3 {
        if self.kind != GaitKind::Crawl {
            return Vector3::zeros();
        }
        // From the middle of swing k to the middle of swing k + 1: late in a cycle,
        // to the next cycle's first swing, where no foot is carried. Early in the
        // first cycle after a change, the way on to its first swing starts where
        // the old cycle left the body at the boundary, halfway from its last
        // swing's point to its next first swing's.
        let q = rem_euclid(phase * 4.0 - 0.5, 4.0);
        let k = (q as usize).min(3);
        let late = k == 3 && phase >= 0.5;
        let to = if late {
            self.uncarried().shift_target(0)
        } else {
            self.shift_target((k + 1) % 4)
        };
        let from = match self.before_switch() {
            Some(before) if k == 3 && !late => before.shift_target(3) + before.shift_target(0) - to,
            _ => self.shift_target(k),
        };
        from + (to - from) * smooth(q - k as Real)
    }

    /// Where the body shift is at the middle of swing `quarter` (crawl): over the
    /// support triangle of the other three feet.
    fn shift_target(&self, quarter: usize) -> Vector3 {
        let mid = (quarter as Real + 0.5) / 4.0;
        let mut centroid = Vector3::zeros();
        for leg in Leg::ALL {
            let (p, stance) = self.nominal(leg, mid);
            if stance {
                centroid += p / 3.0;
            }
        }
        Vector3::new(
            centroid.x * CRAWL_SHIFT_FORE_AFT,
            centroid.y * CRAWL_SHIFT_ACROSS,
            0.0,
        )
    }

    /// Where the gait is at `now` without advancing it: the cycles that ended by
    /// then, when the current one began, the parameters in force (pending ones take
    /// over at the first boundary) and the phase (a time before the start counts as
    /// the start).
    fn cycle_at(&self, now: Instant) -> CycleAt {
        let mut at = CycleAt {
            ended: 0,
            start: self.cycle_start,
            params: self.params,
            pending: self.pending,
            phase: 0.0,
        };
        loop {
            let period_us = ((at.params.period * 1e6) as u64).max(1);
            if now.micros().saturating_sub(at.start.micros()) < period_us {
                let elapsed = now.micros().saturating_sub(at.start.micros());
                at.phase = (elapsed as Real / period_us as Real).clamp(0.0, 1.0 - Real::EPSILON);
                return at;
            }
            at.start = Instant::from_micros(at.start.micros() + period_us);
            at.ended += 1;
            if let Some(p) = at.pending.take() {
                let change = p.steering - at.params.steering;
                let most = MAX_STEERING_CHANGE[usize::from(p.step_length > at.params.step_length)];
                if change.abs() <= most {
                    at.params = p;
                } else {
                    // On toward the steering asked, a step a cycle.
                    at.params = GaitParams {
                        steering: at.params.steering + most.copysign(change),
                        ..p
                    };
                    at.pending = Some(p);
                }
            }
        }
    }

    /// The feet the gait holds planted at `now`: [`Gait::sample`]'s stance set,
    /// without advancing the gait or solving any leg.
    pub fn stance(&self, now: Instant) -> [bool; 4] {
        let at = self.cycle_at(now);
        Leg::ALL.map(|leg| planted(self.kind, leg, at.params.swing_fraction, at.phase))
    }

    /// The gait at `now` (a time before the start counts as the start).
    pub fn sample(&mut self, now: Instant) -> GaitSample {
        let at = self.cycle_at(now);
        let switched = at.params != self.params;
        // The old cycle as it ended: every foot has swung in it, none is carried.
        let before = self.uncarried();
        self.cycle_start = at.start;
        self.cycle += at.ended;
        self.params = at.params;
        self.pending = at.pending;
        if switched {
            self.home_angles = self.solve_homes();
            self.switch = None;
            // Each foot planted at the boundary stays where the old cycle left it.
            let carry = Leg::ALL.map(|leg| match before.nominal(leg, 0.0) {
                (was, true) => was - self.nominal(leg, 0.0).0,
                _ => Vector3::zeros(),
            });
            self.switch = Some(Switch {
                cycle: self.cycle,
                before: before.params,
                carry,
            });
        }
        let phase = at.phase;
        let shift = self.body_shift(phase);
        let mut feet = [Vector3::zeros(); 4];
        let mut stance = [false; 4];
        for leg in Leg::ALL {
            let (p, planted) = self.nominal(leg, phase);
            feet[leg.index()] = self.rolled(leg, p - shift);
            stance[leg.index()] = planted;
        }
        GaitSample {
            feet,
            stance,
            phase,
            cycle: self.cycle,
        }
    }

    /// Joint targets at `now` (wire order), with the sample they come from.
    pub fn joint_targets(&mut self, now: Instant) -> Result<([Real; 12], GaitSample), GaitError> {
        let sample = self.sample(now);
        let mut q = [0.0; 12];
        for leg in Leg::ALL {
            let angles = self
                .geometry
                .leg(leg)
                .inverse(sample.feet[leg.index()])
                .map_err(|why| GaitError::Unreachable { leg, why })?;
            q[leg.index() * 3..leg.index() * 3 + 3].copy_from_slice(&angles);
        }
        Ok((q, sample))
    }
}

#[cfg(test)]
mod tests;
