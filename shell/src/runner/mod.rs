//! The 100 Hz control loop: a short sequence of named stages a tick.
//!
//! 1. *wait* for the tick ([`schedule`]: the wall clock, the robot, or a test's);
//! 2. *read* every source (the robot's states, motion capture) into the tick's record;
//! 3. *plan*: start the command line's next behaviour when one ends;
//! 4. *take* operator requests (a request switches the behaviour this tick);
//! 5. *estimate and control* ([`Tick`]): the fused filter takes every state read,
//!    then the controller decides the command, which is sent;
//! 6. *answer* the operators with a status that carries the pose;
//! 7. *hand on* the record to the recorder, and count the tick ([`stats`]).
//!
//! A source is anything that implements [`Source`]; a new one is read in stage 2
//! and lands in the record without touching the other stages.

pub mod schedule;
pub mod stats;

use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use untether_core::kinematics::LITTLEDOG;
use untether_core::protocol::{
    BehaviourKind, Estop, Message, MocapFrame, Outcome, Peer, Refusal, Release, Status,
};
use untether_core::time::Instant;

pub use schedule::{OnboardClock, Pace, ROBOT_WAIT, Schedule, Wake};
pub use stats::RunSummary;
use stats::{Marks, Stats};

use crate::camera::{CameraThread, GroundWatch, OnboardCamera};
use crate::config::Config;
use crate::controller::{Controller, Event};
use crate::estimate::{Estimation, PoseHistory};
use crate::link::{RobotLink, Source};
use crate::mapping::GroundMap;
use crate::operator::{OperatorServer, Request};
use crate::plan::{Next, PlanStep, Sequence};
use crate::planning::{NavParams, PlannerParams};
use crate::record::{Entry, Exchange, LogClock, Recorder};
use crate::tick::SharedNavigator;
use crate::tick::{Read, ReadState, Tick, TickRecord};
use crate::vision::follow::{FollowParams, LinePath};

/// The control period.
pub const PERIOD: Duration = Duration::from_millis(10);

/// What the loop talks to: the robot, and optionally operators, a motion-capture
/// stream and a recording of it all; what clocks it; and where its poses go.
pub struct Io<'a> {
    /// What clocks the loop.
    pub pace: Pace,
    /// The robot.
    pub link: &'a mut dyn RobotLink,
    /// Where operator messages arrive.
    pub operator: Option<&'a mut OperatorServer>,
    /// A motion-capture stream (recorded; the estimate starts at its pose of the
    /// robot).
    pub mocap: Option<&'a mut dyn Source<MocapFrame>>,
    /// The robot's motion-capture body.
    pub mocap_body: u16,
    /// Where the run is recorded.
    pub recorder: Option<&'a mut Recorder>,
    /// The history the estimated poses go to (clone it first to read it from
    /// another thread).
    pub poses: PoseHistory,
    /// How long a robot-paced loop waits for a state before it decides the robot
    /// has gone.
    pub robot_wait: Duration,
    /// The onboard camera, read on a thread of its own, if there is one.
    pub camera: Option<OnboardCamera>,
    /// Whether the run ends when the controller stops the robot by itself (a lost
    /// line, a fall, a refused command): a judged run's end. Otherwise the robot
    /// stands and waits for its operator.
    pub end_when_stopped: bool,
}

impl<'a> Io<'a> {
    /// The robot alone, on the wall clock.
    pub fn robot(link: &'a mut dyn RobotLink) -> Self {
        Io {
            pace: Pace::Wall,
            link,
            operator: None,
            mocap: None,
            mocap_body: 1,
            recorder: None,
            poses: PoseHistory::default(),
            robot_wait: ROBOT_WAIT,
            camera: None,
            end_when_stopped: false,
        }
    }
}

/// An operator datagram taken this tick, to be answered at its end.
struct Asked {
    from: SocketAddr,
    request: Request,
    request_id: u32,
    outcome: Outcome,
    /// What goes on to the robot (an estop, a release).
    forward: Option<Message>,
}

/// Runs the loop until `stop` is set, `duration` passes, the plan's last timed
/// item ends, or (`end_when_stopped`) the controller stops the robot by itself.
pub fn run(
    config: &Config,
    io: Io<'_>,
    plan: &[PlanStep],
    duration: Option<Duration>,
    stop: &Arc<AtomicBool>,
) -> std::io::Result<RunSummary> {
    let Io {
        pace,
        link,
        mut operator,
        mut mocap,
        mocap_body,
        mut recorder,
        poses,
        robot_wait,
        camera,
        end_when_stopped,
    } = io;
    let camera_poses = poses.clone();
    let estimation =
        Estimation::with_history(LITTLEDOG, config.odometry.fused(), mocap_body, poses);
    let mut tick = Tick::new(Controller::new(config.clone()), estimation);
    let mut schedule = Schedule::new(pace, duration).with_robot_wait(robot_wait);
    let mut sequence = Sequence::new(plan);
    let mut stats = Stats::new(link.counters());
    let mut states: Vec<ReadState> = Vec::new();
    // The recording's clock: paced by the robot, its clock (a lock-step run records
    // the same log times every run).
    let log = recorder
        .as_deref()
        .map_or_else(LogClock::wall, |r| r.clock().clone());
    if pace != Pace::Wall {
        log.follow_robot();
    }
    // The camera stamps a frame without a clock mark by the onboard clock: the wall's
    // since the start, or paced by the robot, the newest state's robot time.
    let newest_robot_us = Arc::new(AtomicU64::new(0));
    // Paced by the robot, how far the camera thread has seen the frames.
    let mut seen_through = None;
    // The ground under the planted feet, for the camera to cast the line onto.
    let mut ground_z = None;
    let camera = match camera {
        Some(mut camera) => {
            camera.wait_when_busy = pace != Pace::Wall;
            // A calibrated camera casts the line it sees onto the ground, for a
            // line-follow to steer by.
            if camera.lens.is_some() && camera.mount.is_some() {
                let path = Arc::new(Mutex::new(LinePath::new()));
                camera.line = Some(Arc::clone(&path));
                ground_z = Some(Arc::clone(&camera.ground_z));
                tick.guide(path, FollowParams::default());
                // With an area to map, it draws the ground map too, and a
                // navigation plans on it.
                if let Some(grid) = config.map.grid() {
                    let navigation = SharedNavigator::default();
                    tick.navigate(
                        Arc::clone(&navigation),
                        NavParams {
                            planner: PlannerParams {
                                gait: config.crawl.params(0.0),
                                ..PlannerParams::default()
                            },
                            ..NavParams::default()
                        },
                    )
                    .map_err(|e| std::io::Error::other(format!("navigation: {e}")))?;
                    camera.ground = Some(GroundWatch {
                        map: Arc::new(Mutex::new(GroundMap::new(grid, config.map.params()))),
                        range: config.map.range,
                        record_hz: config.map.record_hz,
                        navigation: Some(navigation),
                    });
                }
                if pace != Pace::Wall {
                    seen_through = Some(Arc::clone(&camera.seen_through));
                }
            }
            let onboard_us: Arc<dyn Fn() -> u64 + Send + Sync> = match pace {
                Pace::Wall => {
                    let clock = schedule.clock();
                    Arc::new(move || clock.wall_us())
                }
                Pace::Robot | Pace::Stepped => {
                    let newest = Arc::clone(&newest_robot_us);
                    Arc::new(move || newest.load(Ordering::Relaxed))
                }
            };
            let sink = recorder.as_deref().map(Recorder::sink);
            Some(CameraThread::spawn(camera, onboard_us, camera_poses, sink)?)
        }
        None => None,
    };
    loop {
        states.clear();
        let clock = schedule.clock();
        let Some(wake) = schedule.wait(|| read_states(link, &clock, &log, &mut states))? else {
            break;
        };
        stats.woke(&wake);
        // The tick's CPU time is read twice (a system call each); where it went, by
        // the wall clock from `woke` (the vDSO's, no system call), only matters when
        // it overran.
        let work = cpu_time::ThreadTime::now();
        let mut record = TickRecord::new(wake.now);
        // What a robot-paced wait read is kept, whatever ends the run now.
        let last = |tick: &mut Tick, mut record: TickRecord, states: &[ReadState]| {
            let in_force = tick.stance_in_force();
            tick.estimate(&mut record, states, in_force);
            record
        };
        if stop.load(Ordering::Relaxed) {
            hand_on(recorder.as_deref_mut(), last(&mut tick, record, &states));
            break;
        }
        let mut marks = Marks {
            receive: wake.woke.elapsed(),
            ..Marks::default()
        };
        read_states(link, &clock, &log, &mut states)?;
        if let Some(newest) = states.last() {
            newest_robot_us.store(newest.state.robot_time, Ordering::Relaxed);
        }
        if link.take_restart() {
            tracing::warn!(
                "the robot restarted: nothing is commanded until a behaviour is requested again"
            );
            tick.controller().robot_restarted();
            sequence.abandon();
        }
        if let Some(source) = mocap.as_deref_mut() {
            while let Some(frame) = source.try_receive()? {
                record.mocap.push(Read {
                    message: frame,
                    log_ns: log.now_ns(),
                });
            }
        }

        match sequence.advance(wake.now) {
            Next::Start(behaviour) => {
                let outcome = tick.controller().request(&behaviour, wake.now);
                tracing::info!(?behaviour, ?outcome, "plan");
            }
            Next::Done => {
                hand_on(recorder.as_deref_mut(), last(&mut tick, record, &states));
                break;
            }
            Next::Hold => {}
        }

        marks.operator = wake.woke.elapsed();
        let mut asked = Vec::new();
        if let Some(server) = operator.as_deref_mut() {
            while let Some((from, request)) = server.poll()? {
                let a = take_request(from, request, &mut tick, &mut sequence, wake.now);
                // An estop or release goes on to the robot at once, this tick.
                if let Some(message) = a.forward {
                    link.send(&message)?;
                }
                asked.push(a);
            }
        }

        marks.control = wake.woke.elapsed();
        let planned = tick.controller_state().planned_stance(record.time);
        tick.estimate(&mut record, &states, planned);
        if let (Some(seen), Some(state)) = (&seen_through, states.last())
            && !saw_in_time(seen, state.state.robot_time)
        {
            tracing::warn!(
                "the camera thread did not see the frames up to the state in {VISION_WAIT:?}: \
                 the run goes on without waiting for it (and no longer repeats)"
            );
            seen_through = None;
        }
        // The ground the camera casts the line onto, once it has seen the frames up
        // to this state (paced by the robot, each frame is cast onto the same
        // ground every run).
        if let (Some(ground), Some(z)) = (
            &ground_z,
            tick.estimation()
                .newest()
                .and_then(|e| e.ground_z(&LITTLEDOG)),
        ) {
            ground.store(z.to_bits(), Ordering::Relaxed);
        }
        let mut stopped = false;
        if let Some(control) = tick.control(&mut record, planned) {
            if let Some(command) = control.report.command {
                link.send(&Message::Command(command))?;
                if let Some(c) = &mut record.control {
                    c.sent_log_ns = log.now_ns();
                }
            }
            if let Some(why) = control.report.rejected {
                tracing::warn!(?why, "command refused by the safety check; stopping");
            }
            if let Some(event) = control.report.event {
                report_event(event, control.report.behaviour);
                if event.stops() {
                    sequence.abandon();
                    stopped = end_when_stopped;
                }
            }
            if let Some(sample) = control.report.gait {
                sequence.walked(sample.cycle);
            }
        }
        if let Some(server) = operator.as_deref_mut() {
            for a in asked {
                let status = stats.status(a.request_id, a.outcome, &tick, link.counters());
                server.reply(a.from, &status)?;
                if let Some(r) = recorder.as_deref_mut() {
                    r.record(exchange(a.from, a.request, status));
                }
            }
        }
        hand_on(recorder.as_deref_mut(), record);

        marks.status = wake.woke.elapsed();
        stats.counted(&wake, &schedule, &tick, link.counters());
        stats.timed(&wake, work.elapsed(), &marks);
        if stopped {
            break;
        }
    }
    let mut summary = stats.summary();
    summary.camera = camera.map(CameraThread::finish);
    Ok(summary)
}

/// Logs what the controller did by itself, and why.
fn report_event(event: Event, behaviour: BehaviourKind) {
    let why = match event {
        Event::Fell => "the robot fell: stopping",
        Event::Refused => "command refused by the safety check: stopping",
        Event::StateStale => "no fresh robot state for 50 ms: holding the last command",
        Event::StateLost => "no fresh robot state for 250 ms: stopping",
        Event::StateResumed => "robot states again: resuming with a blend",
        Event::RobotRejected => "the robot rejected a command: stopping",
        Event::RobotCrouched => "the robot went to its own crouch (watchdog): stopping",
        Event::RobotEstop => "the robot's emergency stop is latched: commanding ends",
        Event::LowBattery => "low battery: crouching (a walk finishes its cycle first)",
        Event::LineLost => "the line is lost and the search did not find it: stopping",
        Event::Arrived => "the navigation reached its goal: standing",
        Event::NoPath => "the navigation found no path to its goal: standing",
    };
    if event.stops() {
        tracing::warn!(?behaviour, "{why}");
    } else {
        tracing::info!(?behaviour, "{why}");
    }
}

/// Longest a robot-paced tick waits for the camera thread to see its frames.
const VISION_WAIT: std::time::Duration = std::time::Duration::from_secs(2);

/// Paced by the robot: waits until the camera thread has seen (paired, and looked
/// at for the line) every frame up to the state at `robot_us`, by the source's sync
/// marks, so the line a tick steers by is the same every run; false if it did not
/// within [`VISION_WAIT`]. A source that gives no sync marks is not waited for.
fn saw_in_time(seen: &AtomicU64, robot_us: u64) -> bool {
    if seen.load(Ordering::Acquire) == 0 {
        return true;
    }
    let until = std::time::Instant::now() + VISION_WAIT;
    while seen.load(Ordering::Acquire) < robot_us {
        if std::time::Instant::now() >= until {
            return false;
        }
        std::thread::sleep(std::time::Duration::from_micros(50));
    }
    true
}

/// Hands the tick's record to the recorder, if the run is recorded.
fn hand_on(recorder: Option<&mut Recorder>, record: TickRecord) {
    if let Some(r) = recorder {
        r.record(Entry::Tick(Box::new(record)));
    }
}

/// Reads every state waiting on the robot link into `states`; true if any is there.
fn read_states(
    link: &mut dyn RobotLink,
    clock: &OnboardClock,
    log: &LogClock,
    states: &mut Vec<ReadState>,
) -> std::io::Result<bool> {
    while let Some(state) = link.try_receive()? {
        states.push(ReadState {
            state,
            read_at: clock.read(&state),
            log_ns: log.read_state(state.robot_time),
        });
    }
    Ok(!states.is_empty())
}

/// Carries out an operator's request at `now`: a behaviour request goes to the
/// controller (and, accepted, ends the plan); an estop ends commanding and the plan
/// and goes on to the robot, as a release does (which the controller may refuse for
/// a fall while the robot is not upright); a status query is simply answered.
fn take_request(
    from: SocketAddr,
    request: Request,
    tick: &mut Tick,
    sequence: &mut Sequence<'_>,
    now: Instant,
) -> Asked {
    let mut forward = None;
    let (request_id, outcome) = match &request {
        Request::Message(Message::Estop(e)) => {
            tick.controller().estop();
            sequence.abandon();
            tracing::warn!(%from, source = ?e.source, "emergency stop from an operator");
            forward = Some(Message::Estop(Estop {
                sent_at: now.micros(),
                source: Peer::Onboard,
            }));
            (0, Outcome::Accepted)
        }
        Request::Message(Message::Release(r)) => {
            let outcome = tick.controller().release();
            tracing::info!(%from, source = ?r.source, ?outcome, "release from an operator");
            forward = Some(Message::Release(Release {
                sent_at: now.micros(),
                source: Peer::Onboard,
            }));
            (0, outcome)
        }
        Request::Message(Message::Behaviour(b)) => {
            let outcome = tick.controller().request(&b.behaviour, now);
            tracing::info!(behaviour = ?b.behaviour, ?outcome, %from, "operator");
            if outcome == Outcome::Accepted {
                sequence.abandon();
            }
            (b.request_id, outcome)
        }
        Request::Message(Message::StatusQuery(q)) => (q.request_id, Outcome::Accepted),
        Request::Message(_) => (0, Outcome::Refused(Refusal::UnexpectedKind)),
        Request::Refused(why) => {
            tracing::warn!(%from, ?why, "operator message refused");
            (0, Outcome::Refused(*why))
        }
    };
    Asked {
        from,
        request,
        request_id,
        outcome,
        forward,
    }
}

/// An operator exchange, as the recorder takes it.
fn exchange(from: SocketAddr, request: Request, reply: Status) -> Entry {
    let (request, refused) = match request {
        Request::Message(m) => (Some(m), None),
        Request::Refused(why) => (None, Some(why)),
    };
    Entry::Operator(Box::new(Exchange {
        from,
        request,
        refused,
        reply,
    }))
}

#[cfg(test)]
mod tests;
