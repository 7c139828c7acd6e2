//! One tick of the onboard stack without its I/O ([`Tick`]: estimate every state
//! read, then control), and the record of it ([`TickRecord`]): what the sources
//! read, the estimate of each state, the controller's command. The runner builds the
//! record stage by stage and hands it on whole, to the recorder and the operator's
//! status reply; nothing downstream joins messages again by time or sequence.

use untether_core::Isometry3;
use untether_core::protocol::{MocapFrame, State};
use untether_core::time::Instant;

use std::sync::{Arc, Mutex};

use crate::controller::{Controller, TickReport};
use crate::estimate::{Estimated, Estimation};
use crate::planning::{FootstepPlanner, NavParams, Navigator, Next, PlanError, Pose2, Start};
use crate::vision::follow::{FollowParams, Follower, LinePath};

/// A message and when it was read, on the recording's clock ([`LogClock`]).
///
/// [`LogClock`]: crate::record::LogClock
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Read<T> {
    /// The message.
    pub message: T,
    /// When it was read, the recording's log time, ns.
    pub log_ns: u64,
}

/// What the controller decided in a tick it commanded the robot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Control {
    /// The report: the command, behaviour, gait sample, refusal, fall.
    pub report: TickReport,
    /// The `robot_time` of the state it answered (the newest).
    pub answered: u64,
    /// The feet held planted for that state, as the estimate took them.
    pub stance: [bool; 4],
    /// When the command was sent, the recording's log time, ns.
    pub sent_log_ns: u64,
}

/// One tick.
#[derive(Clone, Debug, PartialEq)]
pub struct TickRecord {
    /// The controller's clock: one period per tick run.
    pub time: Instant,
    /// Every robot state read this tick, in order, as the estimation stage took it,
    /// with when it was read (the recording's log time).
    pub states: Vec<Read<Estimated>>,
    /// Motion-capture frames read this tick.
    pub mocap: Vec<Read<MocapFrame>>,
    /// Where the estimate started, in the tick it started.
    pub started: Option<Isometry3>,
    /// What the controller decided, once a behaviour runs and a state has arrived.
    pub control: Option<Control>,
}

impl TickRecord {
    /// An empty record of the tick at `time`.
    pub fn new(time: Instant) -> Self {
        TickRecord {
            time,
            states: Vec::new(),
            mocap: Vec::new(),
            started: None,
            control: None,
        }
    }

    /// The newest state read this tick.
    pub fn newest_state(&self) -> Option<&State> {
        self.states.last().map(|s| &s.message.state)
    }
}

/// A state as a source read it, before it is estimated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReadState {
    /// The state.
    pub state: State,
    /// When it was read, on the onboard clock.
    pub read_at: Instant,
    /// When it was read, the recording's log time, ns.
    pub log_ns: u64,
}

/// The onboard stack's work in a tick: the estimation stage, then the controller.
pub struct Tick {
    estimation: Estimation,
    controller: Controller,
    /// The stance set the last estimated state was taken with.
    in_force: [bool; 4],
    newest: Option<State>,
    /// The line the camera casts on the ground, and its follower (`line-follow`).
    guide: Option<(Arc<Mutex<LinePath>>, Follower)>,
    /// The line-follows begun as of the last tick ([`Controller::follows`]).
    follows: u64,
    /// The navigation the camera thread maps and plans for (`navigate`), how
    /// it plans, and its footstep planner (made once: its tables take long).
    navigation: Option<(SharedNavigator, NavParams, Arc<FootstepPlanner>)>,
    /// The navigations begun as of the last tick ([`Controller::navigations`]).
    navigations: u64,
}

/// The running navigation, shared by the control loop (which hands its steps to
/// the crawl) and the camera thread (which maps and plans): none before a
/// `navigate` begins.
pub type SharedNavigator = Arc<Mutex<Option<Navigator>>>;

impl Tick {
    /// The stages, none of which has run.
    pub fn new(controller: Controller, estimation: Estimation) -> Self {
        Tick {
            estimation,
            controller,
            in_force: [true; 4],
            newest: None,
            guide: None,
            follows: 0,
            navigation: None,
            navigations: 0,
        }
    }

    /// Hands a navigation's steps to the crawl from `navigator` (the camera
    /// thread maps and plans for it), made with `params` when one begins;
    /// without it a `navigate` is refused. Its footstep planner is made here,
    /// before the loop runs: an error names a parameter it cannot plan with.
    pub fn navigate(
        &mut self,
        navigator: SharedNavigator,
        params: NavParams,
    ) -> Result<(), PlanError> {
        let planner = FootstepPlanner::new(untether_core::kinematics::LITTLEDOG, params.planner)?;
        self.navigation = Some((navigator, params, Arc::new(planner)));
        self.controller.set_navigable(true);
        Ok(())
    }

    /// Steers a line-follow along `path` (the camera thread extends it) with
    /// `params`; without it a line-follow is refused.
    pub fn guide(&mut self, path: Arc<Mutex<LinePath>>, params: FollowParams) {
        self.guide = Some((path, Follower::new(params)));
        self.controller.set_guided(true);
    }

    /// The controller, to hand it requests.
    pub fn controller(&mut self) -> &mut Controller {
        &mut self.controller
    }

    /// The controller, to read it.
    pub fn controller_state(&self) -> &Controller {
        &self.controller
    }

    /// The estimation stage.
    pub fn estimation(&self) -> &Estimation {
        &self.estimation
    }

    /// The newest state read so far (this tick's or an earlier one's).
    pub fn newest_state(&self) -> Option<&State> {
        self.newest.as_ref()
    }

    /// Runs the tick on what the sources read: [`Tick::estimate`], then
    /// [`Tick::control`].
    pub fn run(&mut self, record: &mut TickRecord, states: &[ReadState]) -> Option<Control> {
        let planned = self.controller.planned_stance(record.time);
        self.estimate(record, states, planned);
        self.control(record, planned)
    }

    /// The estimation stage: the frames in `record.mocap` and every state read
    /// (`states`, in order) go to the estimator, and each state's estimate into
    /// `record`. The newest state is taken with `planned`, the stance set the
    /// behaviour holds for this tick ([`Controller::planned_stance`]), the others
    /// with the one in force when they arrived.
    pub fn estimate(&mut self, record: &mut TickRecord, states: &[ReadState], planned: [bool; 4]) {
        for frame in &record.mocap {
            self.estimation.mocap(&frame.message);
        }
        let started = self.estimation.start().is_some();
        for (k, read) in states.iter().enumerate() {
            let stance = if k + 1 == states.len() {
                planned
            } else {
                self.in_force
            };
            let estimated = self.estimation.state(&read.state, read.read_at, stance);
            record.states.push(Read {
                message: estimated,
                log_ns: read.log_ns,
            });
        }
        if let Some(last) = states.last() {
            self.in_force = planned;
            self.newest = Some(last.state);
        }
        if !started {
            record.started = self.estimation.start();
        }
    }

    /// A line-follow's steering at `now`: its follower on the path, from the newest
    /// estimate of the body.
    fn pilot(&mut self, now: Instant) {
        // A new follow starts the path again; one resumed after a hold (a gap in
        // the robot's states) goes on with it and the line it has walked.
        if self.controller.follows() != self.follows {
            self.follows = self.controller.follows();
            if let Some((path, follower)) = &mut self.guide {
                *follower = Follower::new(*follower.params());
                if let Ok(mut path) = path.lock() {
                    path.clear();
                }
            }
        }
        let (Some((path, follower)), Some(tightest), Some(body)) = (
            &mut self.guide,
            self.controller.following(),
            self.estimation.newest().map(|e| e.pose),
        ) else {
            return;
        };
        let Ok(mut path) = path.lock() else {
            return;
        };
        let steer = follower.steer(now, &body, &mut path, tightest);
        drop(path);
        self.controller.steer(now, steer);
    }

    /// A navigation's step, when it needs one: a new navigation's navigator
    /// made, then the step of the cycle it asks for, placed from the newest
    /// estimate of the body.
    fn navigate_pilot(&mut self, now: Instant) {
        let Some((slot, params, planner)) = &self.navigation else {
            return;
        };
        if self.controller.navigations() != self.navigations {
            self.navigations = self.controller.navigations();
            if let Some(goal) = self.controller.navigation_goal()
                && let Ok(mut held) = slot.lock()
            {
                *held = Navigator::with_planner(
                    Arc::clone(planner),
                    [f64::from(goal.x), f64::from(goal.y)],
                    *params,
                )
                .map_err(|e| tracing::error!("navigate: {e}"))
                .ok();
            }
        }
        let (Some(need), Some(body)) = (
            self.controller.navigation_need(now),
            self.estimation.newest().map(|e| e.pose),
        ) else {
            return;
        };
        let (_, _, yaw) = body.rotation.euler_angles();
        let t = body.translation.vector;
        let frame = Pose2 {
            x: t.x,
            y: t.y,
            yaw,
        }
        .then(need.frame);
        let start = Start {
            pose: frame,
            steering: need.steering,
            step_length: need.step_length,
            feet: need.feet,
        };
        let next = match slot.lock() {
            Ok(mut held) => match held.as_mut() {
                Some(navigator) if need.ahead => {
                    navigator.anchor(need.cycle, start);
                    return;
                }
                Some(navigator) => navigator.step_for(need.cycle, start),
                None => Next::NoPath,
            },
            Err(_) => Next::NoPath,
        };
        self.controller.navigation_step(now, &need, next);
    }

    /// The stance set in force: the one the last state was estimated with (what a
    /// tick that will not control takes its states with).
    pub fn stance_in_force(&self) -> [bool; 4] {
        self.in_force
    }

    /// The control stage: the controller's decision on the newest state, written
    /// into `record` with `planned`, the stance set its state was estimated with;
    /// the command to send, once a behaviour runs.
    pub fn control(&mut self, record: &mut TickRecord, planned: [bool; 4]) -> Option<Control> {
        self.pilot(record.time);
        self.navigate_pilot(record.time);
        let fresh = record.newest_state().copied();
        let report = self.controller.tick(record.time, fresh.as_ref())?;
        let state = self.newest?;
        if let Some(command) = &report.command {
            self.estimation.command(command);
        }
        let control = Control {
            report,
            answered: state.robot_time,
            stance: planned,
            sent_log_ns: 0,
        };
        record.control = Some(control);
        Some(control)
    }
}
