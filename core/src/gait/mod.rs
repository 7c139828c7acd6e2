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
//!
//! **Footholds.** A footstep planner asks where each foot lands in the next cycle
//! ([`Gait::set_footholds`], in the frame that cycle begins in; [`Gait::landings`]
//! are the gait's own, [`cycle_motion`] how one cycle's frame follows the last).
//! Each cycle keeps where its feet stood as it began and where each lands; a
//! planted foot is carried by the one rigid motion of the ground from there, so a
//! foothold holds through its stance and across a change of parameters, and the
//! crawl's body shift follows the feet where they stand.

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
/// cycle, a quarter with a longer step (a search's half step walked on; longer
/// either way, forward or back), keeps
/// every change of step length and steering reachable and within it
/// (`gait::tests`).
pub const MAX_STEERING_CHANGE: [Real; 2] = [1.0, 0.5];

/// How far a crawl's foothold ([`Gait::set_footholds`]) may lie from the gait's
/// own landing, fore-aft and across in the gait frame, keeping the body more than
/// 7 mm inside the support triangle (the steady crawl: 14 mm) and every joint within the safety check's
/// speed (`gait::tests`). Further is reachable but not held to that.
pub const FOOTHOLD_SHIFT: [Real; 2] = [0.01, 0.005];

/// Parameters of a gait, SI units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GaitParams {
    /// Distance the body advances per cycle, m (each foot moves once per cycle);
    /// less than 0 walks it backward (the crawl's body shift keeps it over its
    /// feet either way: a footstep planner's way out of a corner).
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
            (GaitField::StepLength, self.step_length, -0.12, 0.12),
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
    /// `step_length`, allowed [-0.12, 0.12] m (less than 0: backward).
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
            GaitField::StepLength => ("step_length", -0.12, 0.12),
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
/// The stretches a planted foot's way to its lift is checked in
/// ([`Gait::planted_reachable`]).
const PLANTED_SAMPLES: usize = 2;
/// How far the body shift may stand from the steady walk's, m, either way and
/// in x and y, when the cycle before walked other parameters or footholds.
pub const PLANTED_MARGIN: Real = 0.006;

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
    /// This cycle's feet.
    feet: CycleFeet,
    /// The cycle before, its parameters and feet (the body shift leaves it
    /// smoothly); `None` in the first.
    prior: Option<(GaitParams, CycleFeet)>,
    /// Where the feet land in the next cycle, if asked ([`Gait::set_footholds`]).
    footholds: Option<[Option<[Real; 2]>; 4]>,
}

/// Where a cycle's feet stand, in the gait frame (the body frame before the body
/// shift), each carried by the ground's motion.
#[derive(Clone, Copy, Debug, PartialEq)]
struct CycleFeet {
    /// Where each foot stands as the cycle begins (every foot is planted then).
    start: [Vector3; 4],
    /// Where each foot lands this cycle, as the point it passes at mid-stance
    /// under this cycle's motion: its home, or a foothold asked for.
    landing: [Vector3; 4],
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

/// Where the ground point at `p` (gait frame) is `tau` cycles later under a body
/// that advances `step_length` and turns `θ = steering × max_turn` a cycle:
/// `ṗ = −step_length x̂ − θ ẑ × p`, whose solution is
/// `Rz(−θτ) p − step_length (sin θτ, cos θτ − 1) / θ`. Every planted foot follows
/// this one rigid motion, whatever its phase; negative `tau` runs it back.
fn carried(params: &GaitParams, p: Vector3, tau: Real) -> Vector3 {
    let turn = params.steering * params.max_turn * tau;
    let (s, c) = (sin(turn), cos(turn));
    // sin(a)/a and (cos(a) − 1)/a, by their series near a = 0.
    let (along, across) = if turn.abs() > 1e-4 {
        (s / turn, (c - 1.0) / turn)
    } else {
        (1.0 - turn * turn / 6.0, -turn / 2.0)
    };
    let drift = params.step_length * tau;
    Vector3::new(
        c * p.x + s * p.y - drift * along,
        -s * p.x + c * p.y - drift * across,
        p.z,
    )
}

/// How the gait frame moves over one cycle, in its own frame at the cycle's
/// start: `[x, y, yaw]` (the arc of `step_length` turning `steering × max_turn`).
pub fn cycle_motion(params: &GaitParams) -> [Real; 3] {
    motion(params, 1.0)
}

/// How the gait frame moves over `tau` cycles, in its own frame at their start.
fn motion(params: &GaitParams, tau: Real) -> [Real; 3] {
    // The new frame's origin is the ground point the motion carries to zero:
    // `step_length τ (sin θτ / θτ, (1 − cos θτ) / θτ)`.
    let ahead = carried(params, Vector3::zeros(), tau);
    [-ahead.x, ahead.y, params.steering * params.max_turn * tau]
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
            feet: CycleFeet {
                start: [Vector3::zeros(); 4],
                landing: [Vector3::zeros(); 4],
            },
            prior: None,
            footholds: None,
        };
        gait.home_angles = gait.solve_homes();
        gait.feet = gait.steady_feet();
        Ok(gait)
    }

    /// Each leg's joint angles at its home under the parameters in force.
    fn solve_homes(&self) -> [Option<[Real; 3]>; 4] {
        Leg::ALL.map(|leg| self.geometry.leg(leg).inverse(self.home(leg)).ok())
    }

    /// Starts the gait at `start` instead of when it was made (before its first
    /// sample: a gait that waits for a blend into its first posture).
    pub fn start_at(&mut self, start: Instant) {
        self.cycle_start = start;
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

    /// Where each foot lands in the next cycle (the one that begins at the next
    /// boundary), `[x, y]` in the gait frame as that cycle begins (the body frame
    /// before the body shift); `None` lands a foot where the gait would
    /// ([`Gait::landings`]). A foot keeps its foothold through its stance, carried
    /// by the ground's motion like any planted foot, and the crawl's body shift
    /// follows the feet where they stand. Asked again before the boundary, the
    /// last ask holds; a foothold out of the leg's reach shows as
    /// [`GaitError::Unreachable`] from [`Gait::joint_targets`]
    /// ([`Gait::foothold_reachable`] tells beforehand).
    pub fn set_footholds(&mut self, footholds: [Option<[Real; 2]>; 4]) {
        self.footholds = Some(footholds);
    }

    /// Where each foot lands in the cycle under way, for a gait no foot of which
    /// has lifted yet (one just made): as [`Gait::set_footholds`] takes them, in
    /// the frame the cycle began in. Later in a cycle it changes the landings
    /// still to come, which may make a planted foot jump: a caller's mistake.
    pub fn set_first_footholds(&mut self, footholds: [Option<[Real; 2]>; 4]) {
        self.feet.landing = Leg::ALL.map(|leg| self.landing(leg, footholds[leg.index()]));
    }

    /// Where `leg` lands in a cycle of this gait's parameters at `foothold` (the
    /// cycle's start frame) or its home, as the point it passes at mid-stance
    /// ([`CycleFeet::landing`]).
    fn landing(&self, leg: Leg, foothold: Option<[Real; 2]>) -> Vector3 {
        let home = self.home(leg);
        match foothold {
            Some([x, y]) => {
                let (land, half) = self.landing_phase(leg);
                carried(&self.params, Vector3::new(x, y, home.z), land + half)
            }
            None => home,
        }
    }

    /// The cycles ended since the last sample and the phase at `now`, without
    /// advancing the gait.
    pub fn phase_at(&self, now: Instant) -> (u64, Real) {
        let at = self.cycle_at(now);
        (self.cycle + at.ended, at.phase)
    }

    /// Where the next cycle's frame will be as it begins, `[x, y, yaw]` in the
    /// body frame at `now` (within the cycle of the last sample): the gait frame
    /// now, the body less the crawl's shift, carried on by the ground's motion
    /// through the rest of the cycle. A footstep planner places the next cycle's
    /// footholds ([`Gait::set_footholds`]) in that frame.
    pub fn next_frame(&self, now: Instant) -> [Real; 3] {
        let at = self.cycle_at(now);
        let phase = if at.ended > 0 { 0.0 } else { at.phase };
        let shift = self.body_shift(phase);
        let [x, y, yaw] = motion(&self.params, 1.0 - phase);
        [x - shift.x, y - shift.y, yaw]
    }

    /// Where each foot lands in a cycle of this gait's parameters if no foothold is
    /// asked: `[x, y]` in the gait frame as the cycle begins, in [`Leg`] order.
    pub fn landings(&self) -> [[Real; 2]; 4] {
        Leg::ALL.map(|leg| {
            let (land, half) = self.landing_phase(leg);
            let at = carried(&self.params, self.home(leg), -half - land);
            [at.x, at.y]
        })
    }

    /// Whether `leg` can land at `foothold` (as [`Gait::set_footholds`] takes it,
    /// under this gait's parameters) and walk its stance from there: the inverse
    /// kinematics of the foot where it lands, at mid-stance and where it lifts,
    /// less the steady walk's body shift then, with the feet rolled.
    pub fn foothold_reachable(&self, leg: Leg, foothold: [Real; 2]) -> Result<(), GaitError> {
        let (land, half) = self.landing_phase(leg);
        let at = self.landing(leg, Some(foothold));
        let steady = self.with_feet(self.steady_feet());
        for tau in [-half, 0.0, half] {
            let phase = rem_euclid(land + half + tau, 1.0);
            let target = carried(&self.params, at, tau) - steady.body_shift(phase);
            self.geometry
                .leg(leg)
                .inverse(self.rolled(leg, target))
                .map_err(|why| GaitError::Unreachable { leg, why })?;
        }
        Ok(())
    }

    /// Whether `leg`'s foot, planted at `at` as a cycle of this gait's parameters
    /// begins (`[x, y]` in that cycle's frame: where the cycle before left it,
    /// [`Gait::planted_feet`]), stays in reach until it lifts: the inverse
    /// kinematics where it stands as the cycle begins, halfway to its lift and
    /// at its lift, less the steady walk's body shift give or take
    /// [`PLANTED_MARGIN`] (the body shifts over the feet where they stand), with
    /// the feet rolled. A foot landed under a shorter step or another steering stands
    /// elsewhere than this cycle's own landing would have put it, so
    /// [`Gait::foothold_reachable`] of the cycle before does not tell.
    pub fn planted_reachable(&self, leg: Leg, at: [Real; 2]) -> Result<(), GaitError> {
        let (lift, _) = swing_window(self.kind, leg, self.params.swing_fraction);
        let steady = self.with_feet(self.steady_feet());
        let p = Vector3::new(at[0], at[1], self.home(leg).z);
        for k in 0..=PLANTED_SAMPLES {
            let tau = lift * k as Real / PLANTED_SAMPLES as Real;
            let target = carried(&self.params, p, tau) - steady.body_shift(tau);
            // Where it stands, and the corner of the body shift's margin that
            // takes it furthest from the hip.
            let o = self.geometry.leg(leg).hip_roll_origin;
            let m = PLANTED_MARGIN;
            let far = Vector3::new(
                m.copysign(target.x - o[0]),
                m.copysign(target.y - o[1]),
                0.0,
            );
            for at in [target, target + far] {
                self.geometry
                    .leg(leg)
                    .inverse(self.rolled(leg, at))
                    .map_err(|why| GaitError::Unreachable { leg, why })?;
            }
        }
        Ok(())
    }

    /// Where each foot stands as the next cycle begins, `[x, y]` in that cycle's
    /// frame (as [`Gait::set_footholds`] takes footholds), in [`Leg`] order: in a
    /// crawl or a trot every foot has landed by then.
    pub fn planted_feet(&self) -> [[Real; 2]; 4] {
        Leg::ALL.map(|leg| {
            let p = self.nominal(leg, 1.0).0;
            [p.x, p.y]
        })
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

    /// The feet of a cycle in the steady walk: each planted at the start where the
    /// last cycle's home landing has carried it, each landing at its home.
    fn steady_feet(&self) -> CycleFeet {
        CycleFeet {
            start: Leg::ALL.map(|leg| {
                let (start, length) = swing_window(self.kind, leg, self.params.swing_fraction);
                // Mid-stance of its last landing was this long before the cycle began.
                let tau = 1.0 - start - length / 2.0 - 0.5;
                carried(&self.params, self.home(leg), tau)
            }),
            landing: Leg::ALL.map(|leg| self.home(leg)),
        }
    }

    /// The phase at which `leg` lands, and the cycles from its landing to its
    /// stance's middle.
    fn landing_phase(&self, leg: Leg) -> (Real, Real) {
        let (start, length) = swing_window(self.kind, leg, self.params.swing_fraction);
        (start + length, (1.0 - length) / 2.0)
    }

    /// The feet of the cycle after this one under `params`: each starts where this
    /// cycle leaves it and lands at `footholds` (the next cycle's start frame) or
    /// its home.
    fn next_feet(
        &self,
        params: GaitParams,
        footholds: Option<[Option<[Real; 2]>; 4]>,
    ) -> CycleFeet {
        let next = Gait { params, ..*self };
        CycleFeet {
            start: Leg::ALL.map(|leg| self.nominal(leg, 1.0).0),
            landing: Leg::ALL.map(|leg| next.landing(leg, footholds.and_then(|f| f[leg.index()]))),
        }
    }

    /// The nominal foot target and stance flag of `leg` at `phase`, before the
    /// body shift: planted where the cycle began until its swing, then swinging
    /// to its landing, then planted there, each carried by the ground's motion.
    fn nominal(&self, leg: Leg, phase: Real) -> (Vector3, bool) {
        let p = &self.params;
        let (start, length) = swing_window(self.kind, leg, p.swing_fraction);
        let half = (1.0 - length) / 2.0;
        let i = leg.index();
        if phase < start {
            (carried(p, self.feet.start[i], phase), true)
        } else if phase < start + length {
            let s = (phase - start) / length;
            let lift = carried(p, self.feet.start[i], start);
            let land = carried(p, self.feet.landing[i], -half);
            let mut at = lift + (land - lift) * smooth(s);
            at.z += p.step_height * sin(PI * s);
            (at, false)
        } else {
            let tau = phase - start - length - half;
            (carried(p, self.feet.landing[i], tau), true)
        }
    }

    /// This gait with `feet` for its cycle and no cycle before.
    fn with_feet(&self, feet: CycleFeet) -> Gait {
        Gait {
            feet,
            prior: None,
            ..*self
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
        // From the middle of swing k to the middle of swing k + 1: late in a cycle,
        // to the next cycle's first swing as this cycle would go on (no new
        // parameters or footholds: those would make the shift jump when set).
        // Early in a cycle, the way on to its first swing starts where the cycle
        // before left the body at the boundary, halfway from its last swing's point
        // to the first swing it foresaw.
        let q = rem_euclid(phase * 4.0 - 0.5, 4.0);
        let k = (q as usize).min(3);
        let late = k == 3 && phase >= 0.5;
        let to = if late {
            self.with_feet(self.next_feet(self.params, None))
                .shift_target(0)
        } else {
            self.shift_target((k + 1) % 4)
        };
        let from = match self.prior {
            Some((params, feet)) if k == 3 && !late => {
                let before = Gait {
                    params,
                    ..self.with_feet(feet)
                };
                let foreseen = before.with_feet(before.next_feet(params, None));
                before.shift_target(3) + foreseen.shift_target(0) - to
            }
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
                let longer = p.step_length.abs() > at.params.step_length.abs();
                let most = MAX_STEERING_CHANGE[usize::from(longer)];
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
        if at.ended > 0 {
            let switched = at.params != self.params;
            let footholds = self.footholds.take();
            // Every foot planted at the boundary stays where the old cycle left it
            // (after a gap of more than a cycle, where a steady walk would).
            let feet = if at.ended == 1 {
                self.next_feet(at.params, footholds)
            } else {
                Gait {
                    params: at.params,
                    ..*self
                }
                .steady_feet()
            };
            self.prior = Some((self.params, self.feet));
            self.feet = feet;
            self.params = at.params;
            if switched {
                self.home_angles = self.solve_homes();
            }
        }
        self.cycle_start = at.start;
        self.cycle += at.ended;
        self.pending = at.pending;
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
