//! Gaits: a statically stable crawl and a trot, with steering (thesis 3.3).
//!
//! A gait is a pure function of time once started: [`Gait::sample`] gives, for any
//! instant, every foot's target in the body frame, which feet are in stance, and the
//! phase. Joint targets follow by the core's inverse kinematics
//! ([`Gait::joint_targets`]). New parameters take effect at the next cycle boundary,
//! so a change never makes a planted foot jump.
//!
//! **Stance.** Each foot is planted for part of the cycle. While planted it moves
//! in the body frame as the ground does under a body that advances `step_length` and
//! turns `steering × max_turn` per cycle, through its home position at mid-stance:
//! every planted foot follows the same rigid motion.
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
        swing_fraction: 0.8,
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

/// Distance of `point` inside the triangle `a, b, c` (negative outside), xy only.
fn triangle_margin(point: Vector3, a: Vector3, b: Vector3, c: Vector3) -> Real {
    let edge = |p: Vector3, q: Vector3, other: Vector3| {
        let (dx, dy) = (q.x - p.x, q.y - p.y);
        let length = crate::math::sqrt(dx * dx + dy * dy);
        if length == 0.0 {
            return Real::NEG_INFINITY;
        }
        let side = |r: Vector3| (dx * (r.y - p.y) - dy * (r.x - p.x)) / length;
        // Positive on the side of the third vertex.
        if side(other) >= 0.0 {
            side(point)
        } else {
            -side(point)
        }
    };
    edge(a, b, c).min(edge(b, c, a)).min(edge(c, a, b))
}

/// Distance of `point` inside the convex polygon `vertices` (in order, either
/// direction), negative outside, xy only.
fn polygon_margin(point: Vector3, vertices: &[Vector3]) -> Real {
    let n = vertices.len();
    let area: Real = (0..n)
        .map(|i| {
            let (p, q) = (vertices[i], vertices[(i + 1) % n]);
            p.x * q.y - q.x * p.y
        })
        .sum();
    let orientation = if area >= 0.0 { 1.0 } else { -1.0 };
    (0..n)
        .map(|i| {
            let (p, q) = (vertices[i], vertices[(i + 1) % n]);
            let (dx, dy) = (q.x - p.x, q.y - p.y);
            let length = crate::math::sqrt(dx * dx + dy * dy);
            if length == 0.0 {
                Real::NEG_INFINITY
            } else {
                orientation * (dx * (point.y - p.y) - dy * (point.x - p.x)) / length
            }
        })
        .fold(Real::INFINITY, Real::min)
}

/// The static stability margin of the body centre (the origin of the body frame):
/// its distance inside the support polygon of the feet in stance (their convex
/// hull, xy), negative outside; negative infinity with fewer than three feet.
pub fn support_margin(feet: &[Vector3; 4], stance: &[bool; 4]) -> Real {
    let origin = Vector3::zeros();
    let planted: heapless::Vec<Vector3, 4> = feet
        .iter()
        .zip(stance)
        .filter(|(_, s)| **s)
        .map(|(f, _)| *f)
        .collect();
    match planted.as_slice() {
        [a, b, c] => triangle_margin(origin, *a, *b, *c),
        [a, b, c, d] => {
            let all = [*a, *b, *c, *d];
            // A foot inside the triangle of the other three leaves that triangle as
            // the hull.
            for inner in 0..4 {
                let t: heapless::Vec<Vector3, 3> =
                    (0..4).filter(|&i| i != inner).map(|i| all[i]).collect();
                if triangle_margin(all[inner], t[0], t[1], t[2]) >= 0.0 {
                    return triangle_margin(origin, t[0], t[1], t[2]);
                }
            }
            // Otherwise the hull is the quadrilateral, its corners in angular order.
            let centre = (all[0] + all[1] + all[2] + all[3]) / 4.0;
            let mut ordered = all;
            ordered.sort_unstable_by(|p, q| {
                let angle = |v: &Vector3| crate::math::atan2(v.y - centre.y, v.x - centre.x);
                angle(p).total_cmp(&angle(q))
            });
            polygon_margin(origin, &ordered)
        }
        _ => Real::NEG_INFINITY,
    }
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

    /// New parameters, in force from the next cycle boundary.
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
        if !planted(self.kind, leg, self.params.swing_fraction, phase) {
            let s = since_swing / length;
            let lift = self.stance_point(leg, stance_length / 2.0);
            let land = self.stance_point(leg, -stance_length / 2.0);
            let along = smooth(s);
            let mut p = lift + (land - lift) * along;
            p.z += self.params.step_height * sin(PI * s);
            (p, false)
        } else {
            let tau = since_swing - length - stance_length / 2.0;
            (self.stance_point(leg, tau), true)
        }
    }

    /// The body shift at `phase` (crawl only): at each swing's middle the body
    /// centre sits over the support triangle of the other three feet (fully across,
    /// [`CRAWL_SHIFT_FORE_AFT`] of the way along); between swings it moves smoothly
    /// from one such point to the next, so the body never jerks.
    fn body_shift(&self, phase: Real) -> Vector3 {
        if self.kind != GaitKind::Crawl {
            return Vector3::zeros();
        }
        let target = |quarter: usize| {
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
        };
        // From the middle of swing k to the middle of swing k + 1.
        let q = rem_euclid(phase * 4.0 - 0.5, 4.0);
        let k = (q as usize).min(3);
        let from = target(k);
        let to = target((k + 1) % 4);
        from + (to - from) * smooth(q - k as Real)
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
                at.params = p;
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
        self.cycle_start = at.start;
        self.cycle += at.ended;
        self.params = at.params;
        self.pending = at.pending;
        if switched {
            self.home_angles = self.solve_homes();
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

/// The planted-feet exercises: the body moves, the feet stay where they stand.
///
/// Both return body-frame foot targets for feet standing at `stand` (body frame,
/// body at rest) at time `t` (s) into the exercise. They start and stay continuous
/// from the standing posture at `t = 0`.
pub mod exercise {
    use super::{PI, Real, Vector3, cos, sin};

    /// Side-to-side sway by `amplitude` m with `period` s (latency calibration,
    /// thesis 5.2.3: the camera sees the world move while the legs say how).
    pub fn sway(stand: &[Vector3; 4], t: Real, amplitude: Real, period: Real) -> [Vector3; 4] {
        // Ramp the amplitude in over the first period so the start is smooth.
        let ramp = (t / period).clamp(0.0, 1.0);
        let y = amplitude * ramp * sin(2.0 * PI * t / period);
        stand.map(|f| Vector3::new(f.x, f.y - y, f.z))
    }

    /// Roll, pitch, yaw and height varied together at unrelated rates, scaled by
    /// `amplitude` in (0, 1] (at 1: ±0.12 rad roll, ±0.1 pitch, ±0.12 yaw, ±10 mm
    /// height), one slowest cycle per `period` s (extrinsic calibration, thesis
    /// 5.2.2: the board is seen from many body poses).
    pub fn wiggle(stand: &[Vector3; 4], t: Real, amplitude: Real, period: Real) -> [Vector3; 4] {
        let ramp = (t / period).clamp(0.0, 1.0);
        let a = amplitude * ramp;
        let w = 2.0 * PI * t / period;
        let (roll, pitch, yaw) = (
            0.12 * a * sin(w * 1.7),
            0.1 * a * sin(w * 1.3),
            0.12 * a * sin(w),
        );
        let lift = 0.01 * a * sin(w * 2.3);
        // Body rotation R = Rz(yaw)·Ry(pitch)·Rx(roll); feet in the body frame are
        // Rᵀ·(p − lift ẑ).
        let (sr, cr) = (sin(roll), cos(roll));
        let (sp, cp) = (sin(pitch), cos(pitch));
        let (sy, cy) = (sin(yaw), cos(yaw));
        let r = crate::Matrix3::new(
            cy * cp,
            cy * sp * sr - sy * cr,
            cy * sp * cr + sy * sr,
            sy * cp,
            sy * sp * sr + cy * cr,
            sy * sp * cr - cy * sr,
            -sp,
            cp * sr,
            cp * cr,
        );
        stand.map(|f| r.transpose() * (f - Vector3::new(0.0, 0.0, lift)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::LITTLEDOG;

    #[test]
    fn exercises_keep_the_feet_reachable_and_start_from_the_stance() {
        let gait = Gait::new(GaitKind::Crawl, GaitParams::CRAWL, LITTLEDOG, Instant::ZERO).unwrap();
        let stand = Leg::ALL.map(|l| gait.home(l));
        assert_eq!(exercise::sway(&stand, 0.0, 0.03, 2.0), stand);
        for i in 0..800 {
            let t = i as Real * 0.01;
            for feet in [
                exercise::sway(&stand, t, 0.03, 2.0),
                exercise::wiggle(&stand, t, 1.0, 4.0),
            ] {
                for leg in Leg::ALL {
                    assert!(
                        LITTLEDOG.leg(leg).inverse(feet[leg.index()]).is_ok(),
                        "{leg:?} at {t}"
                    );
                }
            }
        }
        // The wiggle really tilts: some foot rises relative to the body by > 1 cm.
        let w = exercise::wiggle(&stand, 3.1, 1.0, 4.0);
        assert!(w.iter().zip(&stand).any(|(a, b)| (a.z - b.z).abs() > 0.01));
    }

    fn samples(kind: GaitKind, params: GaitParams) -> impl Iterator<Item = GaitSample> {
        let mut gait = Gait::new(kind, params, LITTLEDOG, Instant::ZERO).unwrap();
        let ticks = (params.period * 100.0 * 3.0) as u64;
        (0..ticks).map(move |i| gait.sample(Instant::from_millis(10 * i)))
    }

    #[test]
    fn the_crawl_keeps_three_feet_down_and_the_body_over_them() {
        let mut worst: Real = 1.0;
        for steering in [0.0, 0.5, -1.0] {
            let params = GaitParams {
                steering,
                ..GaitParams::CRAWL
            };
            for s in samples(GaitKind::Crawl, params) {
                assert!(s.stance_count() >= 3, "{s:?}");
                worst = worst.min(support_margin(&s.feet, &s.stance));
            }
        }
        eprintln!("worst stability margin {worst:.4} m");
        assert!(worst > 0.01, "stability margin {worst} m");
    }

    /// The stance set asked for ahead of a sample is the one the sample reports,
    /// across cycle boundaries, parameter changes and a slower period.
    #[test]
    fn the_stance_ahead_of_a_sample_is_the_samples() {
        for (kind, params) in [
            (GaitKind::Crawl, GaitParams::CRAWL),
            (GaitKind::Trot, GaitParams::TROT),
        ] {
            let mut gait = Gait::new(kind, params, LITTLEDOG, Instant::from_millis(500)).unwrap();
            for i in 0..(params.period * 400.0) as u64 {
                let now = Instant::from_millis(7 * i);
                if i % 97 == 0 {
                    let changed = GaitParams {
                        steering: if i % 2 == 0 { 0.5 } else { -0.3 },
                        period: params.period * if i % 3 == 0 { 1.25 } else { 1.0 },
                        ..params
                    };
                    gait.set_params(changed).unwrap();
                }
                let ahead = gait.stance(now);
                assert_eq!(ahead, gait.sample(now).stance, "{kind:?} at {now:?}");
            }
        }
    }

    #[test]
    fn the_trot_swings_diagonal_pairs() {
        for s in samples(GaitKind::Trot, GaitParams::TROT) {
            assert_eq!(s.stance[0], s.stance[3], "FL and HR together");
            assert_eq!(s.stance[1], s.stance[2], "FR and HL together");
            assert!(s.stance_count() >= 2);
        }
    }

    #[test]
    fn every_target_of_both_gaits_is_reachable() {
        for (kind, params) in [
            (GaitKind::Crawl, GaitParams::CRAWL),
            (GaitKind::Trot, GaitParams::TROT),
        ] {
            for steering in [-1.0, 0.0, 1.0] {
                let params = GaitParams { steering, ..params };
                let mut gait = Gait::new(kind, params, LITTLEDOG, Instant::ZERO).unwrap();
                for i in 0..(params.period * 200.0) as u64 {
                    gait.joint_targets(Instant::from_millis(10 * i)).unwrap();
                }
            }
        }
    }

    #[test]
    fn planted_feet_move_back_one_step_per_cycle_and_targets_are_continuous() {
        let params = GaitParams::CRAWL;
        let mut gait = Gait::new(GaitKind::Crawl, params, LITTLEDOG, Instant::ZERO).unwrap();
        let mut last = gait.sample(Instant::ZERO);
        let mut largest_jump: Real = 0.0;
        for i in 1..(params.period * 1000.0) as u64 {
            let s = gait.sample(Instant::from_millis(i));
            for leg in 0..4 {
                largest_jump = largest_jump.max((s.feet[leg] - last.feet[leg]).norm());
            }
            last = s;
        }
        // A foot moves at most ~10 cm in a swing of 0.36 s: under 1 mm per ms.
        assert!(largest_jump < 1e-3, "{largest_jump}");
        assert_eq!(gait.sample(Instant::from_millis(2400)).cycle, 1);
    }

    #[test]
    fn planted_feet_roll_so_their_contact_points_keep_their_distances() {
        // Each planted foot's point of contact is its centre less what the foot has
        // rolled from home (r times the shin's pitch forward, the hip's roll sideways).
        // Rigid ground under a rigid body: while two feet stay planted, their contact
        // points keep their distance, for either gait and any steering. The centres
        // do not: the shins turn at different rates.
        let r = LITTLEDOG.foot_radius;
        let home = |gait: &Gait, leg: Leg| LITTLEDOG.leg(leg).inverse(gait.home(leg)).unwrap();
        let contact = |leg: Leg, h: [Real; 3], centre: Vector3| {
            let q = LITTLEDOG.leg(leg).inverse(centre).unwrap();
            centre - Vector3::new(r * (q[1] + q[2] - h[1] - h[2]), -r * (q[0] - h[0]), 0.0)
        };
        let (mut contacts_moved, mut centres_moved): (Real, Real) = (0.0, 0.0);
        for (kind, params) in [
            (GaitKind::Crawl, GaitParams::CRAWL),
            (GaitKind::Trot, GaitParams::TROT),
        ] {
            for steering in [0.0, 0.7, -1.0] {
                let params = GaitParams { steering, ..params };
                let mut gait = Gait::new(kind, params, LITTLEDOG, Instant::ZERO).unwrap();
                let h = Leg::ALL.map(|leg| home(&gait, leg));
                // For each pair planted together: their distances when it began.
                let mut since: [[Option<(Real, Real)>; 4]; 4] = [[None; 4]; 4];
                for tick in 0..(params.period * 300.0) as u64 {
                    let s = gait.sample(Instant::from_millis(10 * tick));
                    for a in Leg::ALL {
                        for b in Leg::ALL {
                            let (i, j) = (a.index(), b.index());
                            if !(s.stance[i] && s.stance[j]) || i >= j {
                                since[i][j] = None;
                                continue;
                            }
                            let c =
                                (contact(a, h[i], s.feet[i]) - contact(b, h[j], s.feet[j])).norm();
                            let f = (s.feet[i] - s.feet[j]).norm();
                            let (c0, f0) = *since[i][j].get_or_insert((c, f));
                            contacts_moved = contacts_moved.max((c - c0).abs());
                            centres_moved = centres_moved.max((f - f0).abs());
                        }
                    }
                }
            }
        }
        eprintln!(
            "planted pairs: contact points {:.1} µm, centres {:.2} mm",
            contacts_moved * 1e6,
            centres_moved * 1e3
        );
        assert!(
            contacts_moved < 2e-5,
            "contact points moved {contacts_moved} m"
        );
        assert!(
            centres_moved > 1e-3,
            "the feet do not roll: {centres_moved} m"
        );
    }

    #[test]
    fn steering_turns_the_stance_feet() {
        // A planted foot turns clockwise in the body frame when the body turns left.
        let fl = Leg::FrontLeft.index();
        let angle = |v: Vector3| crate::math::atan2(v.y, v.x);
        let turn = |steering| {
            let params = GaitParams {
                steering,
                ..GaitParams::CRAWL
            };
            let mut gait = Gait::new(GaitKind::Crawl, params, LITTLEDOG, Instant::ZERO).unwrap();
            let a = gait.sample(Instant::from_millis(1300));
            let b = gait.sample(Instant::from_millis(1500));
            assert!(a.stance[fl] && b.stance[fl]);
            angle(b.feet[fl]) - angle(a.feet[fl])
        };
        assert!(turn(1.0) < turn(0.0) && turn(0.0) < turn(-1.0));
    }

    #[test]
    fn bad_parameters_are_named_and_new_ones_wait_for_the_cycle() {
        let bad = GaitParams {
            steering: 1.5,
            ..GaitParams::CRAWL
        };
        assert_eq!(
            Gait::new(GaitKind::Crawl, bad, LITTLEDOG, Instant::ZERO).unwrap_err(),
            GaitError::OutOfRange {
                field: GaitField::Steering
            }
        );
        let nan = GaitParams {
            period: Real::NAN,
            ..GaitParams::CRAWL
        };
        assert!(nan.validate().is_err());
        let mut gait =
            Gait::new(GaitKind::Crawl, GaitParams::CRAWL, LITTLEDOG, Instant::ZERO).unwrap();
        let faster = GaitParams {
            period: 1.2,
            ..GaitParams::CRAWL
        };
        gait.set_params(faster).unwrap();
        gait.sample(Instant::from_millis(1000));
        assert_eq!(gait.params().period, 2.4);
        gait.sample(Instant::from_millis(2500));
        assert_eq!(gait.params().period, 1.2);
    }
}
