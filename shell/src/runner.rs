//! The 100 Hz control loop.
//!
//! Ticks run on a monotonic deadline schedule: slot k is due at start + k × 10 ms,
//! whatever the previous tick took, so lateness does not accumulate. Each tick the
//! loop takes the newest robot state, answers operator messages, advances the
//! command-line plan, asks the [`Controller`] for the command and sends it.
//!
//! It measures itself four ways: *jitter*, how late each tick starts after its
//! deadline; *overruns*, ticks whose own work (the loop thread's CPU time) took longer
//! than the period, so the computer is too slow for the loop; *stalls*, ticks that
//! took longer than the period from wake-up to end on the wall clock while their own
//! work did not (the operating system preempted the loop mid-tick, or a system call
//! blocked); and *skipped* slots, deadlines that passed while the operating system
//! had not woken the loop (a late wake-up of more than a period runs one tick, not a
//! burst of stale ones). The worst own work of a tick is kept too. The controller's clock counts
//! ticks, so a late wake-up pauses the behaviour rather than making it jump. It logs
//! a status line once a second.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant as WallClock};

use untether_core::protocol::{BehaviourKind, Faults, Message, Outcome, Refusal, State, Status};
use untether_core::time::Instant;

use crate::config::Config;
use crate::controller::Controller;
use crate::link::{LinkCounters, MocapLink, RobotLink};
use crate::operator::{OperatorServer, Request};
use crate::plan::{PlanStep, Until};
use crate::record::{Entry, Recorder};

/// The control period.
pub const PERIOD: Duration = Duration::from_millis(10);

/// What a run did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunSummary {
    /// Ticks run.
    pub ticks: u64,
    /// Ticks whose own work (CPU time of the loop thread) took longer than the period.
    pub overruns: u64,
    /// Ticks longer than the period on the wall clock whose own work was not.
    pub stalls: u64,
    /// The most CPU time one tick took, µs.
    pub worst_work_us: u64,
    /// CPU time of all ticks, µs.
    pub total_work_us: u64,
    /// Deadlines skipped because the loop was woken more than a period late.
    pub skipped: u64,
    /// Latest start of a tick after its deadline, µs.
    pub worst_jitter_us: u64,
    /// The link's counters.
    pub link: LinkCounters,
    /// Commands the safety check refused.
    pub violations: u64,
    /// The behaviour running at the end.
    pub behaviour: BehaviourKind,
}

/// Per-second statistics for the status line and status replies.
#[derive(Clone, Copy, Debug, Default)]
struct Window {
    ticks: u64,
    worst_jitter_us: u64,
    states_before: u64,
    missing_before: u64,
}

/// What clocks the loop.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Pace {
    /// The wall clock: a tick every 10 ms (a robot, or the HIL in real time).
    #[default]
    Wall,
    /// The robot: a tick for each state that arrives, as fast as it comes (the HIL
    /// in lock-step, which waits for each command; evaluations and replays).
    Robot,
}

/// How long a robot-paced loop waits for a state before it decides the robot has
/// gone.
pub const ROBOT_WAIT: Duration = Duration::from_secs(2);

/// What the loop talks to: the robot, and optionally operators, a motion-capture
/// stream and a recording of it all; and what clocks it.
pub struct Io<'a> {
    /// What clocks the loop.
    pub pace: Pace,
    /// The robot.
    pub link: &'a mut dyn RobotLink,
    /// Where operator messages arrive.
    pub operator: Option<&'a mut OperatorServer>,
    /// A motion-capture subscription (recorded; the controller does not use it).
    pub mocap: Option<&'a mut MocapLink>,
    /// Where the run is recorded.
    pub recorder: Option<&'a mut Recorder>,
}

impl<'a> Io<'a> {
    /// The robot alone.
    pub fn robot(link: &'a mut dyn RobotLink) -> Self {
        Io {
            pace: Pace::Wall,
            link,
            operator: None,
            mocap: None,
            recorder: None,
        }
    }
}

/// Runs the loop until `stop` is set, `duration` passes, or the plan's last timed
/// item ends.
pub fn run(
    config: &Config,
    io: Io<'_>,
    plan: &[PlanStep],
    duration: Option<Duration>,
    stop: &Arc<AtomicBool>,
) -> std::io::Result<RunSummary> {
    let mut controller = Controller::new(config.clone());
    let Io {
        pace,
        link,
        mut operator,
        mut mocap,
        mut recorder,
    } = io;
    let mut record = |entry: Entry| {
        if let Some(r) = recorder.as_deref_mut() {
            r.record(entry);
        }
    };
    let started = WallClock::now();
    let mut summary = RunSummary {
        ticks: 0,
        overruns: 0,
        stalls: 0,
        worst_work_us: 0,
        total_work_us: 0,
        skipped: 0,
        worst_jitter_us: 0,
        link: link.counters(),
        violations: 0,
        behaviour: BehaviourKind::Idle,
    };
    let mut newest: Option<State> = None;
    let mut step = 0usize;
    let mut step_started: Option<(Instant, u64)> = None;
    let mut window = Window::default();
    let mut last_status = 0u64;
    let mut last_window = Window::default();
    let mut slot: u32 = 0;
    loop {
        // The controller's clock advances one period per tick run: when the system
        // wakes the loop late, behaviours pause for the gap instead of jumping
        // ahead (a jump would move a swinging foot centimetres in one command).
        let now = Instant::from_micros(summary.ticks * micros(PERIOD));
        let woke = match pace {
            Pace::Wall => {
                let due = started + PERIOD * slot;
                let now_wall = WallClock::now();
                if now_wall < due {
                    std::thread::sleep(due - now_wall);
                }
                let woke = WallClock::now();
                // Woken more than a period late: run this tick in the current slot.
                let current = ((woke - started).as_micros() / PERIOD.as_micros()) as u32;
                if current > slot {
                    summary.skipped += u64::from(current - slot);
                    slot = current;
                }
                slot += 1;
                let jitter = micros(woke.saturating_duration_since(due));
                summary.worst_jitter_us = summary.worst_jitter_us.max(jitter);
                window.worst_jitter_us = window.worst_jitter_us.max(jitter);
                if duration.is_some_and(|d| woke - started >= d) {
                    break;
                }
                woke
            }
            Pace::Robot => {
                if duration.is_some_and(|d| now.micros() >= micros(d)) {
                    break;
                }
                let Some(state) = wait_for_state(link)? else {
                    tracing::warn!("no robot state for {ROBOT_WAIT:?}: the robot has gone");
                    break;
                };
                record(Entry::State(state));
                newest = Some(state);
                WallClock::now()
            }
        };
        // The tick's CPU time is read twice (a system call each); where it went, by
        // the wall clock from `woke` (the vDSO's, no system call), only matters when
        // it overran.
        let work = cpu_time::ThreadTime::now();
        if stop.load(Ordering::Relaxed) {
            break;
        }

        let t_receive = woke.elapsed();
        while let Some(state) = link.try_receive()? {
            record(Entry::State(state));
            newest = Some(state);
        }
        if let Some(m) = mocap.as_deref_mut() {
            while let Some(frame) = m.try_receive()? {
                record(Entry::Mocap(frame));
            }
        }

        // The plan: start the first item, and the next when one ends.
        if step < plan.len() {
            let ended = match (step_started, plan[step].until) {
                (None, _) => false,
                (Some(_), Until::Switched) => false,
                (Some((at, _)), Until::Elapsed(d)) => (now - at).secs() >= d.as_secs_f64(),
                (Some((_, cycles)), Until::Steps(n)) => cycles >= n,
            };
            if step_started.is_none() || ended {
                if ended {
                    step += 1;
                }
                if let Some(item) = plan.get(step) {
                    let outcome = controller.request(&item.behaviour, now);
                    tracing::info!(behaviour = ?item.behaviour, ?outcome, "plan");
                    step_started = Some((now, 0));
                } else if plan.last().is_some_and(|p| p.until != Until::Switched) {
                    // The last item was timed: the plan is done.
                    break;
                }
            }
        }

        let t_operator = woke.elapsed();
        if let Some(server) = operator.as_deref_mut() {
            while let Some((from, request)) = server.poll()? {
                let (request_id, outcome) = match &request {
                    Request::Message(Message::Behaviour(b)) => {
                        let outcome = controller.request(&b.behaviour, now);
                        tracing::info!(behaviour = ?b.behaviour, ?outcome, %from, "operator");
                        if outcome == Outcome::Accepted {
                            // An operator's choice ends the plan.
                            step = plan.len();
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
                let status = status_reply(
                    request_id,
                    outcome,
                    &controller,
                    newest.as_ref(),
                    &summary,
                    &last_window,
                    link.counters(),
                );
                server.reply(from, &status)?;
                let (request, refused) = match request {
                    Request::Message(m) => (Some(m), None),
                    Request::Refused(why) => (None, Some(why)),
                };
                record(Entry::Operator {
                    from,
                    request,
                    refused,
                    reply: status,
                });
            }
        }

        let t_control = woke.elapsed();
        if let Some(state) = newest.as_ref()
            && let Some(report) = controller.tick(now, state)
        {
            link.send(&report.command)?;
            record(Entry::Command(report.command));
            if let Some(why) = report.rejected {
                tracing::warn!(?why, "command refused by the safety check; stopping");
            }
            if let (Some(sample), Some((at, _))) = (report.gait, step_started) {
                step_started = Some((at, sample.cycle));
            }
            record(Entry::Controller {
                time_us: now.micros(),
                robot_time: state.robot_time,
                report,
            });
        }

        let t_status = woke.elapsed();
        summary.ticks += 1;
        window.ticks += 1;
        summary.behaviour = controller.behaviour();
        summary.violations = controller.violations();
        summary.link = link.counters();
        let seconds = (woke - started).as_secs();
        if seconds > last_status {
            last_status = seconds;
            let l = link.counters();
            let received = l.states - window.states_before;
            let missing = l.missing - window.missing_before;
            let loss = if received + missing > 0 {
                missing as f64 / (received + missing) as f64
            } else {
                0.0
            };
            tracing::info!(
                "status: loop {} Hz, jitter ≤ {} µs, overruns {}, stalls {}, skipped {}, link loss {:.1} %, battery {:.2} V, behaviour {:?}",
                window.ticks,
                window.worst_jitter_us,
                summary.overruns,
                summary.stalls,
                summary.skipped,
                100.0 * loss,
                newest.as_ref().map_or(0.0, |s| s.battery_voltage),
                controller.behaviour()
            );
            last_window = window;
            window = Window {
                states_before: l.states,
                missing_before: l.missing,
                ..Window::default()
            };
        }
        let work = work.elapsed();
        let t_end = woke.elapsed();
        summary.worst_work_us = summary.worst_work_us.max(micros(work));
        summary.total_work_us += micros(work);
        if work > PERIOD {
            summary.overruns += 1;
            tracing::warn!(
                "overrun: tick {} took {} µs of CPU; by the wall clock, µs: {} before the robot link, {} receiving and planning, {} answering operators, {} controlling, sending and recording, {} on statistics",
                summary.ticks,
                micros(work),
                micros(t_receive),
                micros(t_operator.saturating_sub(t_receive)),
                micros(t_control.saturating_sub(t_operator)),
                micros(t_status.saturating_sub(t_control)),
                micros(t_end.saturating_sub(t_status)),
            );
        } else if woke.elapsed() > PERIOD {
            summary.stalls += 1;
        }
    }
    Ok(summary)
}

/// The next state, waiting up to [`ROBOT_WAIT`] for it (robot pace).
fn wait_for_state(link: &mut dyn RobotLink) -> std::io::Result<Option<State>> {
    let until = WallClock::now() + ROBOT_WAIT;
    loop {
        if let Some(state) = link.try_receive()? {
            return Ok(Some(state));
        }
        if WallClock::now() >= until {
            return Ok(None);
        }
        std::thread::sleep(Duration::from_micros(200));
    }
}

fn micros(d: Duration) -> u64 {
    d.as_micros().min(u128::from(u64::MAX)) as u64
}

fn status_reply(
    request_id: u32,
    outcome: Outcome,
    controller: &Controller,
    state: Option<&State>,
    summary: &RunSummary,
    window: &Window,
    link: LinkCounters,
) -> Status {
    let loss = {
        let received = link.states.saturating_sub(window.states_before);
        let missing = link.missing.saturating_sub(window.missing_before);
        if received + missing > 0 {
            missing as f32 / (received + missing) as f32
        } else {
            0.0
        }
    };
    Status {
        request_id,
        outcome,
        behaviour: controller.behaviour(),
        loop_rate: window.ticks as f32,
        jitter: window.worst_jitter_us as f32,
        overruns: summary.overruns.min(u64::from(u32::MAX)) as u32,
        link_loss: loss,
        battery_voltage: state.map_or(0.0, |s| s.battery_voltage),
        faults: state.map_or(Faults::NONE, |s| s.faults),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;
    use untether_core::protocol::{Behaviour, BehaviourRequest, Command, golden};

    /// A robot that answers every tick with the same state and keeps the commands.
    struct MockLink {
        state: State,
        fresh: bool,
        commands: Arc<Mutex<Vec<Command>>>,
    }

    impl RobotLink for MockLink {
        fn send(&mut self, command: &Command) -> std::io::Result<()> {
            self.commands.lock().unwrap().push(*command);
            self.fresh = true;
            Ok(())
        }
        fn try_receive(&mut self) -> std::io::Result<Option<State>> {
            if self.fresh || self.state.sequence == 0 {
                self.fresh = false;
                self.state.sequence += 1;
                return Ok(Some(self.state));
            }
            Ok(None)
        }
        fn counters(&self) -> LinkCounters {
            LinkCounters::default()
        }
    }

    #[test]
    fn an_operator_request_takes_effect_within_two_ticks() {
        let Message::State(mut state) = golden::EXAMPLES[2].message else {
            unreachable!()
        };
        state.sequence = 0;
        state.faults = Faults::NONE;
        let commands = Arc::new(Mutex::new(Vec::new()));
        let mut link = MockLink {
            state,
            fresh: false,
            commands: commands.clone(),
        };
        let mut server = OperatorServer::bind("127.0.0.1:0".parse().unwrap()).unwrap();
        let to = server.local_addr().unwrap();
        let plan = [crate::plan::parse_step("stand", &Config::default()).unwrap()];
        let sent_after = Arc::new(Mutex::new(None));
        let (watch, mark) = (commands.clone(), sent_after.clone());
        let operator = std::thread::spawn(move || {
            while watch.lock().unwrap().len() < 50 {
                std::thread::sleep(Duration::from_millis(1));
            }
            // Record how many commands had gone out, then ask, all under the lock so
            // no tick slips between the two.
            let guard = watch.lock().unwrap();
            *mark.lock().unwrap() = Some(guard.len());
            let request = Message::Behaviour(BehaviourRequest {
                request_id: 5,
                behaviour: Behaviour::Crouch,
            });
            let mut buffer = [0u8; untether_core::protocol::MAX_FRAME];
            let frame = untether_core::protocol::encode(&request, &mut buffer).unwrap();
            let socket = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
            socket.send_to(frame, to).unwrap();
            drop(guard);
        });
        let stop = Arc::new(AtomicBool::new(false));
        let io = Io {
            operator: Some(&mut server),
            ..Io::robot(&mut link)
        };
        run(
            &Config::default(),
            io,
            &plan,
            Some(Duration::from_secs(2)),
            &stop,
        )
        .unwrap();
        operator.join().unwrap();
        let before = sent_after.lock().unwrap().expect("the request was sent");
        let commands = commands.lock().unwrap();
        let crouch_kp = Config::default().gains.crouch.kp as f32;
        let switched = commands
            .iter()
            .position(|c| c.gains[0].kp == crouch_kp)
            .expect("switched to crouch");
        // The command at index `before` is the first tick after the request left.
        assert!(
            switched <= before + 1,
            "switched {} ticks after the request",
            switched + 1 - before
        );
    }
}
