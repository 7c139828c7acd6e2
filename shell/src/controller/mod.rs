// Kept whole (970 lines; navigation in navigation.rs, tests in tests.rs): one state machine, whose behaviours, blends and per-tick checks share its state.
//! The behaviours and the decision of what to command each tick.
//!
//! [`Controller`] is the onboard computer's logic without its sockets or clock: the
//! 100 Hz loop hands it each tick's time and the robot state read in that tick (if
//! one was), and operator requests as they come; it answers with the command to send,
//! if any. What it guarantees:
//!
//! - **Nothing is commanded before a posture is measured.** A behaviour requested
//!   before the first robot state waits for it; every behaviour blends from the
//!   joint targets in force, or the measured joints when none are, to its first
//!   posture no faster than the stop velocity.
//! - **Every command passes the core's safety check**, the first one included
//!   (against the measured posture a period before). A refused command never leaves
//!   the computer: the last good command is held, or, when none was sent, nothing
//!   is; the refusal is reported and the robot stops.
//! - **A stale robot state is noticed**: with no fresh state for [`STATE_HOLD`] the
//!   behaviour stops advancing and the last command is held; for [`STATE_STOP`], the
//!   robot is sent to the crouch. Fresh states within that time resume the behaviour
//!   with a new blend. No behaviour but `stop` and `crouch` starts while the state is
//!   stale.
//! - **The robot's faults are obeyed**: a latched estop ends commanding until an
//!   operator's release; a command the robot rejected stops the robot; the robot's
//!   own crouch (its watchdog) is followed from the measured joints; a low battery
//!   lets a walk finish its cycle, then crouches, and refuses walks.
//! - **A fall stops the robot** and latches; only `stop` and `crouch` are taken until
//!   an operator's release clears it, which it does only once the robot is upright.
//!
//! Whenever the controller switches behaviour by itself it says why ([`Event`]).

use untether_core::gait::{Gait, GaitKind, GaitSample, exercise};
use untether_core::kinematics::{LITTLEDOG, Leg, RobotGeometry};
use untether_core::odometry;
use untether_core::protocol::{
    Behaviour, BehaviourKind, Command, Exercise, Faults, Gait as WireGait, Outcome, PdGains,
    PoseSource, Refusal, State, Walk,
};
use untether_core::safety::{CROUCH, FallDetector, SafetyLimits, Violation, check_targets, tilt};
use untether_core::time::{Duration, Instant};
use untether_core::{Real, Vector3};

use crate::config::Config;
use crate::vision::follow::Steer;

/// Samples a tilt must persist for before a fall is declared (50 ms).
const FALL_CONFIRM_TICKS: u32 = 5;

/// The control period the first command is checked over, s.
const PERIOD_S: Real = 0.01;

/// With no fresh robot state for this long, the behaviour holds its last command.
pub const STATE_HOLD: Duration = Duration::from_millis(50);
/// With no fresh robot state for this long, the robot is sent to the crouch.
pub const STATE_STOP: Duration = Duration::from_millis(250);

#[derive(Clone, Debug)]
enum Running {
    Stand,
    Walk {
        gait: Box<Gait>,
        request: Walk,
        /// The heading the walk holds (rad), from the robot's yaw at its first tick.
        heading: Option<f64>,
        /// Cycles walked before the gait started again (a resume after a stale
        /// state), so the reported count goes on.
        cycles_before: u64,
        /// Whether the line steers it (`line-follow`), not the request.
        follow: bool,
    },
    Sway(Exercise),
    Wiggle(Exercise),
    Crouch,
    Stop,
    Navigate(Box<navigation::Navigation>),
}

impl Running {
    /// The request that starts this behaviour again.
    fn behaviour(&self) -> Behaviour {
        match self {
            Running::Stand => Behaviour::Stand,
            Running::Walk {
                request,
                follow: true,
                ..
            } => Behaviour::LineFollow(*request),
            Running::Walk { request, .. } => Behaviour::Walk(*request),
            Running::Sway(e) => Behaviour::Sway(*e),
            Running::Wiggle(e) => Behaviour::Wiggle(*e),
            Running::Crouch => Behaviour::Crouch,
            Running::Stop => Behaviour::Stop,
            Running::Navigate(n) => Behaviour::Navigate(n.goal),
        }
    }
}

#[derive(Clone, Debug)]
struct Active {
    running: Running,
    kind: BehaviourKind,
    since: Instant,
    from: [Real; 12],
    blend: Real,
}

/// Why a tick's command was not the behaviour's own.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Rejected {
    /// The safety check refused the targets.
    Safety(Violation),
    /// The behaviour's posture has no inverse-kinematics solution.
    NoPosture,
}

/// Why the controller changed what it does by itself this tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Event {
    /// A fall was detected: stopping.
    Fell,
    /// This tick's targets were refused ([`TickReport::rejected`]): stopping.
    Refused,
    /// No fresh robot state for [`STATE_HOLD`]: holding the last command.
    StateStale,
    /// No fresh robot state for [`STATE_STOP`]: stopping.
    StateLost,
    /// Fresh states again after a hold: the behaviour resumes, blended.
    StateResumed,
    /// The robot reports it rejected a command: stopping.
    RobotRejected,
    /// The robot went to its own crouch (its watchdog fired): stopping from where
    /// its joints are.
    RobotCrouched,
    /// The robot's emergency stop is latched: commanding ends until a release.
    RobotEstop,
    /// The battery is low: crouching (a walk finishes its cycle first).
    LowBattery,
    /// A line-follow lost the line and its search did not find it: stopping.
    LineLost,
    /// A navigation reached its goal: standing.
    Arrived,
    /// A navigation found no path to its goal: standing.
    NoPath,
}

impl Event {
    /// Whether the event ends what was running (the plan is abandoned).
    pub fn stops(self) -> bool {
        !matches!(self, Event::StateStale | Event::StateResumed)
    }
}

/// What one tick decided.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TickReport {
    /// The command to send, if any: none before a posture is measured, while an
    /// estop is latched, or when this tick's targets were refused and no good
    /// command was ever sent.
    pub command: Option<Command>,
    /// The behaviour running.
    pub behaviour: BehaviourKind,
    /// The gait's sample, while walking (past the blend).
    pub gait: Option<GaitSample>,
    /// Why this tick's own targets were refused (the command sent holds the last
    /// good ones, and the robot stops).
    pub rejected: Option<Rejected>,
    /// Whether a fall is latched.
    pub fallen: bool,
    /// Why the controller changed what it does by itself this tick.
    pub event: Option<Event>,
}

/// The onboard computer's behaviours.
pub struct Controller {
    config: Config,
    geometry: RobotGeometry,
    limits: SafetyLimits,
    active: Option<Active>,
    /// A behaviour requested before any posture was measured, and when.
    pending: Option<Behaviour>,
    /// The last command's targets (each passed the safety check).
    targets: Option<[Real; 12]>,
    last_tick: Option<Instant>,
    fall: FallDetector,
    sequence: u32,
    violations: u64,
    measured: Option<[Real; 12]>,
    /// The newest state's orientation (for the upright check of a release).
    orientation: Option<[f32; 4]>,
    /// When the last fresh state came.
    fresh_at: Option<Instant>,
    /// Whether the behaviour holds for a stale state.
    holding: bool,
    /// The newest state's faults.
    faults: Faults,
    /// An operator's estop, latched until a release.
    estop: bool,
    /// A low battery asked for the crouch once the walk's cycle `.0` ends.
    crouch_after_cycle: Option<u64>,
    /// Body-frame feet of the standing posture (the crawl's home stance).
    stand: [Vector3; 4],
    /// Whether a line can be followed (a calibrated camera casts it on the ground).
    guided: bool,
    /// Whether a navigation can run (a calibrated camera draws the ground map).
    navigable: bool,
    /// What the line's steering or a navigation decided by itself, for the next
    /// tick's report.
    guide_event: Option<Event>,
    /// The navigations begun: one resumed after a hold goes on with its plan.
    navigations: u64,
    /// The line-follows begun: a follow resumed after a hold (a gap in the
    /// robot's states) goes on, a new one starts its path again.
    follows: u64,
}

fn smooth(s: Real) -> Real {
    let s = s.clamp(0.0, 1.0);
    0.5 - 0.5 * (core::f64::consts::PI * s).cos()
}

/// Steering per radian of heading error. The correction acts a cycle after it is
/// measured (new steering waits for the cycle boundary); at the default turn rate
/// this gain makes that loop critically damped (a quarter of the error per cycle).
const HEADING_GAIN: f64 = 1.0;

/// The body's yaw from the attitude filter's orientation, rad.
fn yaw_of(state: &State) -> f64 {
    odometry::heading(&odometry::imu_orientation(state)) as f64
}

/// Walks hold their heading with the robot's attitude: the requested steering sets
/// a turn rate, the heading to hold integrates it, and the gait's steering is the
/// request plus a correction toward that heading (in force from the next cycle).
/// Without it, slip and backlash turn an open-loop crawl by degrees per metre.
fn hold_heading(
    gait: &mut Gait,
    request: &Walk,
    heading: &mut Option<f64>,
    state: &State,
    dt: f64,
) {
    let yaw = yaw_of(state);
    let params = gait.next_params();
    let requested = f64::from(request.steering);
    let target = heading.get_or_insert(yaw);
    *target += requested * params.max_turn / params.period * dt;
    let error = (*target - yaw + core::f64::consts::PI).rem_euclid(core::f64::consts::TAU)
        - core::f64::consts::PI;
    let steering = (requested + HEADING_GAIN * error).clamp(-1.0, 1.0);
    if (steering - params.steering).abs() > 0.01 {
        // Within range by the clamp; a refusal would leave the last steering.
        let _ = gait.set_params(untether_core::gait::GaitParams { steering, ..params });
    }
}

impl Controller {
    /// A controller with `config`, for LittleDog.
    pub fn new(config: Config) -> Controller {
        let limits = config.safety_limits();
        let geometry = LITTLEDOG;
        let stand = match Gait::new(
            GaitKind::Crawl,
            config.crawl.params(0.0),
            geometry,
            Instant::ZERO,
        ) {
            Ok(g) => Leg::ALL.map(|l| g.home(l)),
            // A loaded configuration is validated; one built in code may not be, and
            // then the core's defaults stand in.
            Err(_) => Leg::ALL.map(|l| {
                let o = geometry.leg(l).hip_roll_origin;
                Vector3::new(o[0], o[1].signum() * 0.075, -0.15)
            }),
        };
        Controller {
            stand,
            fall: FallDetector::new(limits.fall_tilt, FALL_CONFIRM_TICKS),
            config,
            geometry,
            limits,
            active: None,
            pending: None,
            targets: None,
            last_tick: None,
            sequence: 0,
            violations: 0,
            measured: None,
            orientation: None,
            fresh_at: None,
            holding: false,
            faults: Faults::NONE,
            estop: false,
            crouch_after_cycle: None,
            guided: false,
            navigable: false,
            guide_event: None,
            follows: 0,
            navigations: 0,
        }
    }

    /// Whether a line can be followed: the camera's line is cast on the ground
    /// (without it a `line-follow` is refused, not now).
    pub fn set_guided(&mut self, guided: bool) {
        self.guided = guided;
    }

    /// Whether a navigation can run: the camera draws the ground map (without it
    /// a `navigate` is refused, not now).
    pub fn set_navigable(&mut self, navigable: bool) {
        self.navigable = navigable;
    }

    /// While a line-follow walks: the tightest curvature its gait turns, 1/m, at
    /// the speed asked.
    pub fn following(&self) -> Option<f64> {
        match &self.active {
            Some(Active {
                running:
                    Running::Walk {
                        gait,
                        request,
                        follow: true,
                        ..
                    },
                ..
            }) if !self.holding => {
                let params = gait.next_params();
                let step = f64::from(request.speed) * params.period;
                (step > 0.0).then(|| params.max_turn / step)
            }
            _ => None,
        }
    }

    /// Steers the line-follow that walks at `now` by the line ([`Follower`]): the
    /// curvature becomes the walk's steering (in force from the next cycle, as
    /// any), a search slows it, a lost line stops the robot.
    ///
    /// [`Follower`]: crate::vision::follow::Follower
    pub fn steer(&mut self, now: Instant, steer: Steer) {
        let Some(Active {
            running:
                Running::Walk {
                    gait,
                    request,
                    follow: true,
                    ..
                },
            ..
        }) = &mut self.active
        else {
            return;
        };
        let params = gait.next_params();
        let full = f64::from(request.speed) * params.period;
        let (curvature, step) = match steer {
            Steer::Follow { curvature } => (curvature, full),
            Steer::Search { curvature, speed } => (curvature, full * speed),
            Steer::Lost => {
                self.guide_event = self.switch(Behaviour::Stop, now, Event::LineLost);
                return;
            }
        };
        if params.max_turn > 0.0 {
            request.steering = (curvature * step / params.max_turn).clamp(-1.0, 1.0) as f32;
        }
        if (params.step_length - step).abs() > 1e-9 {
            // Within range: a shorter step of a valid walk; a refusal keeps the last.
            let _ = gait.set_params(untether_core::gait::GaitParams {
                step_length: step,
                ..params
            });
        }
    }

    /// The behaviour running (or waiting for the first measured posture).
    pub fn behaviour(&self) -> BehaviourKind {
        match (&self.active, &self.pending) {
            (Some(a), _) => a.kind,
            (None, Some(b)) => b.kind(),
            (None, None) => BehaviourKind::Idle,
        }
    }

    /// Commands refused by the safety check so far.
    pub fn violations(&self) -> u64 {
        self.violations
    }

    /// Whether a fall is latched.
    pub fn fallen(&self) -> bool {
        self.fall.fallen()
    }

    /// How old the newest fresh state is at `now` (`None` before the first).
    pub fn state_age(&self, now: Instant) -> Option<Duration> {
        self.fresh_at.map(|at| now - at)
    }

    /// Whether an emergency stop is latched: the operator's, or the robot's own.
    pub fn estopped(&self) -> bool {
        self.estop || self.faults.contains(Faults::ESTOP)
    }

    /// The feet the behaviour holds planted at `now`, as the tick at `now` will
    /// report them: the gait's stance set once a walk is past its blend, all four
    /// otherwise (standing, the planted-feet exercises, the crouch, a blend).
    pub fn planned_stance(&self, now: Instant) -> [bool; 4] {
        match &self.active {
            Some(Active {
                running: Running::Walk { gait, .. },
                since,
                blend,
                ..
            }) if !self.holding && (now - *since).secs() >= *blend => gait.stance(now),
            Some(Active {
                running: Running::Navigate(n),
                since,
                blend,
                ..
            }) if !self.holding && (now - *since).secs() >= *blend => {
                n.gait.as_ref().map_or([true; 4], |g| g.stance(now))
            }
            _ => [true; 4],
        }
    }

    fn ik(&self, feet: &[Vector3; 4]) -> Option<[Real; 12]> {
        let mut q = [0.0; 12];
        for leg in Leg::ALL {
            let a = self.geometry.leg(leg).inverse(feet[leg.index()]).ok()?;
            q[leg.index() * 3..leg.index() * 3 + 3].copy_from_slice(&a);
        }
        Some(q)
    }

    /// The operator's emergency stop: commanding ends at once (the caller sends the
    /// robot its Estop) and stays ended until [`Controller::release`].
    pub fn estop(&mut self) {
        self.estop = true;
        self.idle();
    }

    /// The operator's release: ends a latched estop, and clears a latched fall if
    /// the newest state shows the robot upright. `NotNow` (and the fall stays) if it
    /// is not. Nothing new starts until a behaviour is requested.
    pub fn release(&mut self) -> Outcome {
        self.estop = false;
        if self.fall.fallen() {
            match self.orientation {
                Some(q) if tilt(q) <= self.limits.fall_tilt => self.fall.reset(),
                _ => return Outcome::Refused(Refusal::NotNow),
            }
        }
        Outcome::Accepted
    }

    /// The robot restarted (a new session): what it holds is no longer what was
    /// commanded, so the controller forgets its targets and runs nothing; the next
    /// behaviour blends from the robot's measured joints.
    pub fn robot_restarted(&mut self) {
        self.idle();
        self.measured = None;
        self.fresh_at = None;
    }

    fn idle(&mut self) {
        self.active = None;
        self.pending = None;
        self.targets = None;
        self.holding = false;
        self.crouch_after_cycle = None;
    }

    /// Why a behaviour may not start now, if it may not.
    fn not_now(&self, behaviour: &Behaviour, now: Instant) -> bool {
        let stopping = matches!(behaviour, Behaviour::Stop | Behaviour::Crouch);
        let stale = self
            .fresh_at
            .is_some_and(|at| (now - at).secs() >= STATE_HOLD.secs());
        self.estopped()
            || (!stopping && (self.fall.fallen() || stale))
            || (matches!(
                behaviour,
                Behaviour::Walk(_) | Behaviour::LineFollow(_) | Behaviour::Navigate(_)
            ) && self.faults.contains(Faults::LOW_BATTERY))
            || (matches!(behaviour, Behaviour::LineFollow(_)) && !self.guided)
            || (matches!(behaviour, Behaviour::Navigate(_)) && !self.navigable)
    }

    /// Checks and starts a behaviour at `now`; requested before the first robot
    /// state, it starts with that state.
    pub fn request(&mut self, behaviour: &Behaviour, now: Instant) -> Outcome {
        if self.not_now(behaviour, now) {
            return Outcome::Refused(Refusal::NotNow);
        }
        let Some(from) = self.targets.or(self.measured) else {
            // Checked against the crouch, so a request that can never start is
            // refused now; it starts from the posture the first state brings.
            return match self.prepare(behaviour, now, CROUCH) {
                Ok(_) => {
                    self.pending = Some(*behaviour);
                    Outcome::Accepted
                }
                Err(refusal) => Outcome::Refused(refusal),
            };
        };
        match self.prepare(behaviour, now, from) {
            Ok(Some(active)) => {
                self.begin(active);
                Outcome::Accepted
            }
            Ok(None) => Outcome::Accepted,
            Err(refusal) => Outcome::Refused(refusal),
        }
    }

    /// The behaviour, ready to start at `now` from `from`; `None` if it changed the
    /// running walk's parameters instead.
    fn prepare(
        &mut self,
        behaviour: &Behaviour,
        now: Instant,
        from: [Real; 12],
    ) -> Result<Option<Active>, Refusal> {
        let running = match *behaviour {
            Behaviour::Navigate(goal) => {
                if !(goal.x.is_finite() && goal.y.is_finite()) {
                    return Err(Refusal::OutOfRange);
                }
                // The camera's frames are placed by the fused estimate's poses.
                if goal.pose == PoseSource::Mocap {
                    return Err(Refusal::NotNow);
                }
                Running::Navigate(Box::new(Navigation {
                    goal,
                    gait: None,
                    cycles_before: 0,
                    asked: None,
                    anchored: None,
                    end_after: None,
                }))
            }
            Behaviour::Stand => Running::Stand,
            Behaviour::Crouch => Running::Crouch,
            Behaviour::Stop => Running::Stop,
            Behaviour::Sway(e) => {
                if !(e.amplitude > 0.0 && e.amplitude <= 0.04 && (0.5..=20.0).contains(&e.period)) {
                    return Err(Refusal::OutOfRange);
                }
                Running::Sway(e)
            }
            Behaviour::Wiggle(e) => {
                if !(e.amplitude > 0.0 && e.amplitude <= 1.0 && (1.0..=60.0).contains(&e.period)) {
                    return Err(Refusal::OutOfRange);
                }
                Running::Wiggle(e)
            }
            Behaviour::Walk(w) | Behaviour::LineFollow(w) => {
                let follows = matches!(behaviour, Behaviour::LineFollow(_));
                let (kind, section) = match w.gait {
                    WireGait::Crawl => (GaitKind::Crawl, &self.config.crawl),
                    WireGait::Trot => (GaitKind::Trot, &self.config.trot),
                };
                let mut params = section.params(f64::from(w.steering));
                params.step_length = f64::from(w.speed) * params.period;
                if params.validate().is_err() || w.speed < 0.0 {
                    return Err(Refusal::OutOfRange);
                }
                // Already walking this gait: new speed and steering from the next cycle.
                if !self.holding
                    && let Some(Active {
                        running:
                            Running::Walk {
                                gait,
                                request,
                                follow,
                                ..
                            },
                        kind: running_kind,
                        ..
                    }) = &mut self.active
                    && gait.kind() == kind
                {
                    return match gait.set_params(params) {
                        Ok(()) => {
                            // A walk that turns into a follow begins one.
                            if follows && !*follow {
                                self.follows += 1;
                            }
                            *request = w;
                            *follow = follows;
                            *running_kind = behaviour.kind();
                            Ok(None)
                        }
                        Err(_) => Err(Refusal::OutOfRange),
                    };
                }
                match Gait::new(kind, params, self.geometry, now) {
                    Ok(gait) => Running::Walk {
                        gait: Box::new(gait),
                        request: w,
                        heading: None,
                        cycles_before: 0,
                        follow: follows,
                    },
                    Err(_) => return Err(Refusal::OutOfRange),
                }
            }
        };
        let mut active = Active {
            running,
            kind: behaviour.kind(),
            since: now,
            from,
            blend: 0.0,
        };
        active.blend = self
            .blend_into(&mut active, now)
            .ok_or(Refusal::OutOfRange)?;
        Self::start_after_blend(&mut active, now);
        Ok(Some(active))
    }

    /// The gait starts when the blend into its first posture ends.
    fn start_after_blend(active: &mut Active, now: Instant) {
        let gait = match &mut active.running {
            Running::Walk { gait, .. } => Some(&mut **gait),
            Running::Navigate(n) => n.gait.as_mut(),
            _ => None,
        };
        if let Some(gait) = gait
            && let Some(start) = now.checked_add(Duration::from_micros((active.blend * 1e6) as i64))
        {
            gait.start_at(start);
        }
    }

    /// The blend from `from` into `active`'s first posture: as long as the largest
    /// joint change takes at the stop's joint speed, half a second at least;
    /// `None` if it has no posture.
    fn blend_into(&self, active: &mut Active, now: Instant) -> Option<Real> {
        let (first, _) = self.posture(active, now, true)?;
        let largest = active
            .from
            .iter()
            .zip(&first)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, Real::max);
        Some((core::f64::consts::FRAC_PI_2 * largest / self.limits.stop_joint_velocity).max(0.5))
    }

    /// Switches to `behaviour` by itself, for `event`.
    fn switch(&mut self, behaviour: Behaviour, now: Instant, event: Event) -> Option<Event> {
        let from = self.targets.or(self.measured).unwrap_or(CROUCH);
        if let Ok(Some(active)) = self.prepare(&behaviour, now, from) {
            self.begin(active);
            self.crouch_after_cycle = None;
        }
        Some(event)
    }

    /// Starts `active` (asked for, or switched to by itself).
    fn begin(&mut self, active: Active) {
        if active.kind == BehaviourKind::LineFollow {
            self.follows += 1;
        }
        if active.kind == BehaviourKind::Navigate {
            self.navigations += 1;
        }
        self.active = Some(active);
        self.holding = false;
    }

    /// How many line-follows have begun: the one running is new when this
    /// changed (not when it resumes after a hold).
    pub fn follows(&self) -> u64 {
        self.follows
    }

    /// The behaviour's posture at `now` (past the blend), or its first posture; a
    /// walk's with the gait's sample it comes from.
    fn posture(
        &self,
        active: &mut Active,
        now: Instant,
        first: bool,
    ) -> Option<([Real; 12], Option<GaitSample>)> {
        let t = if first {
            0.0
        } else {
            ((now - active.since).secs() - active.blend).max(0.0)
        };
        let stand = self.stand;
        let q = match &mut active.running {
            Running::Stand => self.ik(&stand),
            Running::Crouch | Running::Stop => Some(CROUCH),
            Running::Sway(e) => self.ik(&exercise::sway(
                &stand,
                t,
                f64::from(e.amplitude),
                f64::from(e.period),
            )),
            Running::Wiggle(e) => self.ik(&exercise::wiggle(
                &stand,
                t,
                f64::from(e.amplitude),
                f64::from(e.period),
            )),
            Running::Walk { gait, .. } => {
                let at = if first { gait.start() } else { now };
                return gait.joint_targets(at).ok().map(|(q, s)| (q, Some(s)));
            }
            Running::Navigate(n) => match &mut n.gait {
                Some(gait) => {
                    let at = if first { gait.start() } else { now };
                    return gait.joint_targets(at).ok().map(|(q, s)| (q, Some(s)));
                }
                None => self.ik(&stand),
            },
        };
        q.map(|q| (q, None))
    }

    fn gains(&self, kind: BehaviourKind) -> PdGains {
        let g = &self.config.gains;
        match kind {
            BehaviourKind::Walk | BehaviourKind::LineFollow | BehaviourKind::Navigate => {
                g.walk.wire()
            }
            BehaviourKind::Crouch | BehaviourKind::Stop => g.crouch.wire(),
            _ => g.stand.wire(),
        }
    }

    /// Takes a fresh state's joints, attitude and faults; the event of a fault or
    /// fall it reacts to.
    fn take_state(&mut self, now: Instant, state: &State) -> Option<Event> {
        self.measured = Some(state.joint_angles.map(f64::from));
        self.orientation = Some(state.orientation);
        self.fresh_at = Some(now);
        let before = self.faults;
        self.faults = state.faults;
        let rose = |f: Faults| state.faults.contains(f) && !before.contains(f);
        if rose(Faults::ESTOP) {
            self.idle();
            return Some(Event::RobotEstop);
        }
        let stopping = matches!(
            self.behaviour(),
            BehaviourKind::Stop | BehaviourKind::Crouch | BehaviourKind::Idle
        );
        let fell_now = !self.fall.fallen() && self.fall.update(state.orientation);
        if fell_now && !stopping {
            return self.switch(Behaviour::Stop, now, Event::Fell);
        }
        if rose(Faults::COMMAND_REJECTED) && self.active.is_some() {
            return self.switch(Behaviour::Stop, now, Event::RobotRejected);
        }
        if rose(Faults::LIMP) && !state.faults.contains(Faults::ESTOP) && self.active.is_some() {
            // The robot crouches by itself: what it holds is not our targets.
            self.targets = None;
            return self.switch(Behaviour::Stop, now, Event::RobotCrouched);
        }
        if rose(Faults::LOW_BATTERY) && !stopping {
            if let Some(Active {
                running: Running::Walk { gait, .. },
                ..
            }) = &mut self.active
            {
                self.crouch_after_cycle = Some(gait.sample(now).cycle);
                return Some(Event::LowBattery);
            }
            return self.switch(Behaviour::Crouch, now, Event::LowBattery);
        }
        if self.holding {
            // Started again from the held targets (a walk with a new gait, its
            // cycles counted on).
            if let Some(a) = &mut self.active {
                let again = a.running.behaviour();
                let walked = match &mut a.running {
                    Running::Walk {
                        gait,
                        cycles_before,
                        ..
                    } => *cycles_before + gait.sample(now).cycle,
                    Running::Navigate(n) => {
                        n.cycles_before + n.gait.as_mut().map_or(0, |g| g.sample(now).cycle + 1)
                    }
                    _ => 0,
                };
                let from = self.targets.or(self.measured).unwrap_or(CROUCH);
                if let Ok(Some(mut active)) = self.prepare(&again, now, from) {
                    match &mut active.running {
                        Running::Walk { cycles_before, .. } => *cycles_before = walked,
                        Running::Navigate(n) => n.cycles_before = walked,
                        _ => {}
                    }
                    self.active = Some(active);
                }
            }
            self.holding = false;
            return Some(Event::StateResumed);
        }
        None
    }

    /// Decides the tick at `now`, given the robot state read this tick (`None` if
    /// none came). `None` while there is nothing to command.
    pub fn tick(&mut self, now: Instant, fresh: Option<&State>) -> Option<TickReport> {
        let mut event = match fresh {
            Some(state) => self.take_state(now, state),
            None => None,
        }
        .or(self.guide_event.take());
        self.measured?;
        if self.estopped() {
            self.idle();
            self.last_tick = Some(now);
            return event.map(|e| self.report(None, None, None, Some(e)));
        }
        if let Some(b) = self.pending.take() {
            let _ = self.request(&b, now);
        }
        let stale = self.fresh_at.map_or(Duration::ZERO, |at| now - at);
        let dt = self.last_tick.map(|t| (now - t).secs());
        self.last_tick = Some(now);
        if stale.secs() >= STATE_STOP.secs() && self.behaviour() != BehaviourKind::Stop {
            event = event.or(self.switch(Behaviour::Stop, now, Event::StateLost));
        } else if stale.secs() >= STATE_HOLD.secs()
            && !self.holding
            && !matches!(self.behaviour(), BehaviourKind::Stop | BehaviourKind::Idle)
        {
            self.holding = true;
            event = event.or(Some(Event::StateStale));
        }
        if self.holding {
            let command = self.targets.map(|q| self.command(now, q));
            return Some(self.report(command, None, None, event));
        }
        let mut active = self.active.take()?;
        let elapsed = (now - active.since).secs();
        let mut sample = None;
        let targets = if elapsed < active.blend {
            // The heading a walk holds is the robot's when the walk began: the blend
            // into the gait can turn the body (legs twisted by a stand that dragged
            // its feet unevenly unwind), and the hold is to steer that back.
            if let (Running::Walk { heading, .. }, Some(state)) = (&mut active.running, fresh) {
                heading.get_or_insert_with(|| yaw_of(state));
            }
            let first = self.posture(&mut active, now, true);
            first.map(|(to, _)| {
                let s = smooth(elapsed / active.blend);
                std::array::from_fn(|i| active.from[i] + (to[i] - active.from[i]) * s)
            })
        } else {
            if let (
                Running::Walk {
                    gait,
                    request,
                    heading,
                    follow,
                    ..
                },
                Some(state),
            ) = (&mut active.running, fresh)
            {
                if *follow {
                    // A line-follow's pursuit closes the loop on the body's pose:
                    // a heading integrated beside it would only wind up in a turn
                    // the gait takes late, and overshoot.
                    *heading = Some(yaw_of(state));
                }
                hold_heading(gait, request, heading, state, dt.unwrap_or(0.0));
            }
            let posture = self.posture(&mut active, now, false);
            sample = match (&posture, &mut active.running) {
                (Some((_, walked)), _) => *walked,
                // No joint targets: the stance set is still the gait's.
                (None, Running::Walk { gait, .. }) => Some(gait.sample(now)),
                (None, _) => None,
            };
            match (&mut sample, &active.running) {
                (Some(s), Running::Walk { cycles_before, .. }) => s.cycle += *cycles_before,
                (Some(s), Running::Navigate(n)) => s.cycle += n.cycles_before,
                _ => {}
            }
            posture.map(|(q, _)| q)
        };
        let kind = active.kind;
        self.active = Some(active);
        // The first command is checked against the posture measured a period before.
        let previous = match (self.targets.as_ref(), dt) {
            (Some(q), Some(dt)) => Some((q, dt)),
            (Some(q), None) => Some((q, PERIOD_S)),
            (None, _) => self.measured.as_ref().map(|q| (q, PERIOD_S)),
        };
        let mut rejected = None;
        let chosen = match targets {
            Some(q) => match check_targets(&self.geometry, &self.limits, &q, previous) {
                Ok(()) => Some(q),
                Err(v) => {
                    rejected = Some(Rejected::Safety(v));
                    self.targets
                }
            },
            None => {
                rejected = Some(Rejected::NoPosture);
                self.targets
            }
        };
        if rejected.is_some() {
            self.violations += 1;
            if !matches!(kind, BehaviourKind::Stop) {
                self.targets = chosen;
                event = event.or(self.switch(Behaviour::Stop, now, Event::Refused));
            }
        }
        if let Some(s) = sample
            && let Some(Active {
                running: Running::Navigate(n),
                ..
            }) = &self.active
            && let Some((cycle, said)) = n.end_after
            && s.cycle > cycle
        {
            self.targets = chosen.or(self.targets);
            event = event.or(self.end_crawl(now, said, s.cycle));
        }
        if let (Some(cycle), Some(s)) = (self.crouch_after_cycle, sample)
            && s.cycle > cycle
        {
            self.targets = chosen.or(self.targets);
            event = event.or(self.switch(Behaviour::Crouch, now, Event::LowBattery));
        }
        self.targets = chosen;
        let command = chosen.map(|q| self.command(now, q));
        Some(self.report(command, sample, rejected, event))
    }

    fn command(&mut self, now: Instant, targets: [Real; 12]) -> Command {
        self.sequence = self.sequence.wrapping_add(1);
        Command {
            sequence: self.sequence,
            sent_at: now.micros(),
            targets: targets.map(|v| v as f32),
            gains: [self.gains(self.behaviour()); 12],
        }
    }

    fn report(
        &self,
        command: Option<Command>,
        gait: Option<GaitSample>,
        rejected: Option<Rejected>,
        event: Option<Event>,
    ) -> TickReport {
        TickReport {
            command,
            behaviour: self.behaviour(),
            gait,
            rejected,
            fallen: self.fall.fallen(),
            event,
        }
    }
}

mod navigation;
pub use navigation::NavNeed;
use navigation::Navigation;

#[cfg(test)]
mod tests;
