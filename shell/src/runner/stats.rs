//! How the loop measures itself, four ways: *jitter*, how late each tick starts
//! after its deadline; *overruns*, ticks whose own work (the loop thread's CPU time)
//! took longer than the period, so the computer is too slow for the loop; *stalls*,
//! ticks that took longer than the period from wake-up to end on the wall clock
//! while their own work did not (the operating system preempted the loop mid-tick,
//! or a system call blocked); and *skipped* slots ([`super::schedule`]). The worst
//! own work of a tick is kept too. A status line goes to the log once a second, and
//! an overrun is logged with where its time went.

use std::time::Duration;

use untether_core::protocol::{BehaviourKind, BodyPose, Faults, Outcome, Status};

use super::PERIOD;
use super::schedule::{Schedule, Wake, micros};
use crate::link::LinkCounters;
use crate::tick::Tick;

/// What a run did.
#[derive(Clone, Debug, PartialEq)]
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
    /// The last body pose estimate, if any state was estimated.
    pub pose: Option<BodyPose>,
    /// What the camera thread did, if the run had a camera.
    pub camera: Option<crate::camera::CameraSummary>,
}

/// One second's statistics, for the status line and status replies.
#[derive(Clone, Copy, Debug, Default)]
struct Window {
    ticks: u64,
    /// Ticks whose newest state was older than [`STARVED`] (or that had none).
    starved: u64,
    worst_jitter_us: u64,
    states_before: u64,
    missing_before: u64,
}

/// A tick whose newest state is this old went without: the robot streams a state
/// per period, and scheduling wobble shifts one by less than a period.
const STARVED: untether_core::time::Duration = untether_core::time::Duration::from_millis(20);

impl Window {
    /// The fraction of states lost since the window began: by the gaps in their
    /// sequence numbers, or by the ticks that went without one when none came at all
    /// (a robot gone quiet leaves no gaps), whichever is larger.
    fn loss(&self, link: LinkCounters) -> f64 {
        let received = link.states.saturating_sub(self.states_before);
        let missing = link.missing.saturating_sub(self.missing_before);
        let by_sequence = if received + missing > 0 {
            missing as f64 / (received + missing) as f64
        } else {
            0.0
        };
        let by_time = if self.ticks > 0 {
            self.starved as f64 / self.ticks as f64
        } else {
            0.0
        };
        by_sequence.max(by_time)
    }
}

/// Where a tick's time went, by the wall clock from its wake-up: the time at which
/// each stage began.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Marks {
    pub receive: Duration,
    pub operator: Duration,
    pub control: Duration,
    pub status: Duration,
}

/// The loop's statistics while it runs.
pub(super) struct Stats {
    summary: RunSummary,
    window: Window,
    last_window: Window,
    last_status_s: u64,
}

impl Stats {
    pub fn new(link: LinkCounters) -> Self {
        Stats {
            summary: RunSummary {
                ticks: 0,
                overruns: 0,
                stalls: 0,
                worst_work_us: 0,
                total_work_us: 0,
                skipped: 0,
                worst_jitter_us: 0,
                link,
                violations: 0,
                behaviour: BehaviourKind::Idle,
                pose: None,
                camera: None,
            },
            window: Window::default(),
            last_window: Window::default(),
            last_status_s: 0,
        }
    }

    pub fn summary(&self) -> RunSummary {
        self.summary.clone()
    }

    /// A tick started.
    pub fn woke(&mut self, wake: &Wake) {
        self.summary.worst_jitter_us = self.summary.worst_jitter_us.max(wake.jitter_us);
        self.window.worst_jitter_us = self.window.worst_jitter_us.max(wake.jitter_us);
    }

    /// A tick's work is done: counts it, and logs the status line once a second of
    /// the run.
    pub fn counted(&mut self, wake: &Wake, schedule: &Schedule, tick: &Tick, link: LinkCounters) {
        let controller = tick.controller_state();
        let battery = tick.newest_state().map_or(0.0, |s| s.battery_voltage);
        let pose = tick.estimation().newest().map(|e| e.body_pose());
        let (started, skipped) = (schedule.started(), schedule.skipped());
        let s = &mut self.summary;
        s.ticks += 1;
        s.skipped = skipped;
        s.behaviour = controller.behaviour();
        s.violations = controller.violations();
        s.link = link;
        s.pose = pose.or(s.pose);
        self.window.ticks += 1;
        if controller
            .state_age(wake.now)
            .is_none_or(|age| age >= STARVED)
        {
            self.window.starved += 1;
        }
        let seconds = (wake.woke - started).as_secs();
        if seconds > self.last_status_s {
            self.last_status_s = seconds;
            tracing::info!(
                "status: loop {} Hz, jitter ≤ {} µs, overruns {}, stalls {}, skipped {}, link loss {:.1} %, refused {}, battery {:.2} V, behaviour {:?}{}",
                self.window.ticks,
                self.window.worst_jitter_us,
                s.overruns,
                s.stalls,
                s.skipped,
                100.0 * self.window.loss(link),
                link.refused.total(),
                battery,
                s.behaviour,
                s.pose.map_or(String::new(), |p| format!(
                    ", pose ({:.3}, {:.3}, {:.3}) m",
                    p.position[0], p.position[1], p.position[2]
                )),
            );
            self.last_window = self.window;
            self.window = Window {
                states_before: link.states,
                missing_before: link.missing,
                ..Window::default()
            };
        }
    }

    /// The tick took `work` of the loop thread's CPU time, and ended now.
    pub fn timed(&mut self, wake: &Wake, work: Duration, marks: &Marks) {
        let s = &mut self.summary;
        let ended = wake.woke.elapsed();
        s.worst_work_us = s.worst_work_us.max(micros(work));
        s.total_work_us += micros(work);
        if work > PERIOD {
            s.overruns += 1;
            tracing::warn!(
                "overrun: tick {} took {} µs of CPU; by the wall clock, µs: {} before the robot link, {} receiving and planning, {} answering operators, {} estimating, controlling, sending and recording, {} on statistics",
                s.ticks,
                micros(work),
                micros(marks.receive),
                micros(marks.operator.saturating_sub(marks.receive)),
                micros(marks.control.saturating_sub(marks.operator)),
                micros(marks.status.saturating_sub(marks.control)),
                micros(ended.saturating_sub(marks.status)),
            );
        } else if ended > PERIOD {
            s.stalls += 1;
        }
    }

    /// The status reply to an operator: the last full second's loop figures, the
    /// newest state's battery and faults, and the body pose estimate.
    pub fn status(
        &self,
        request_id: u32,
        outcome: Outcome,
        tick: &Tick,
        link: LinkCounters,
    ) -> Status {
        let state = tick.newest_state();
        Status {
            request_id,
            outcome,
            behaviour: tick.controller_state().behaviour(),
            loop_rate: self.last_window.ticks as f32,
            jitter: self.last_window.worst_jitter_us as f32,
            overruns: self.summary.overruns.min(u64::from(u32::MAX)) as u32,
            link_loss: self.last_window.loss(link) as f32,
            battery_voltage: state.map_or(0.0, |s| s.battery_voltage),
            faults: state.map_or(Faults::NONE, |s| s.faults),
            pose: tick.estimation().newest().map(|e| e.body_pose()),
        }
    }
}
