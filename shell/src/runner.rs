//! The 100 Hz control loop.
//!
//! Ticks run on a monotonic deadline schedule: tick k is due at start + k × 10 ms,
//! whatever the previous tick took, so lateness does not accumulate. Each tick the
//! loop takes the newest robot state, answers operator messages, advances the
//! command-line plan, asks the [`Controller`] for the command and sends it. It
//! measures its own period jitter (how late each tick starts) and counts overruns
//! (ticks whose work ran past the next deadline), and logs a status line once a
//! second.

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant as WallClock};

use untether_core::protocol::{BehaviourKind, Faults, Message, Outcome, Refusal, State, Status};
use untether_core::time::Instant;

use crate::config::Config;
use crate::controller::Controller;
use crate::link::{LinkCounters, RobotLink};
use crate::operator::{OperatorServer, Request};
use crate::plan::{PlanStep, Until};

/// The control period.
pub const PERIOD: Duration = Duration::from_millis(10);

/// What a run did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunSummary {
    /// Ticks run.
    pub ticks: u64,
    /// Ticks whose work ran past the next deadline.
    pub overruns: u64,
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

/// Runs the loop over `link` until `stop` is set, `duration` passes, or the plan's
/// last timed item ends. `observe` sees every tick's state and command (recording,
/// tests).
pub fn run(
    config: &Config,
    link: &mut dyn RobotLink,
    operator: Option<&mut OperatorServer>,
    plan: &[PlanStep],
    duration: Option<Duration>,
    stop: &Arc<AtomicBool>,
    mut observe: impl FnMut(&State, Option<&untether_core::protocol::Command>),
) -> std::io::Result<RunSummary> {
    let mut controller = Controller::new(config.clone());
    let mut operator = operator;
    let started = WallClock::now();
    let mut summary = RunSummary {
        ticks: 0,
        overruns: 0,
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
    loop {
        let due = started + PERIOD * summary.ticks as u32;
        let now_wall = WallClock::now();
        if now_wall < due {
            std::thread::sleep(due - now_wall);
        }
        let woke = WallClock::now();
        let jitter = micros(woke.saturating_duration_since(due));
        summary.worst_jitter_us = summary.worst_jitter_us.max(jitter);
        window.worst_jitter_us = window.worst_jitter_us.max(jitter);
        let now = Instant::from_micros(micros(woke - started));
        if stop.load(Ordering::Relaxed) || duration.is_some_and(|d| woke - started >= d) {
            break;
        }

        while let Some(state) = link.try_receive()? {
            newest = Some(state);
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

        if let Some(server) = operator.as_deref_mut() {
            while let Some((from, request)) = server.poll()? {
                let (request_id, outcome) = match request {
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
                        (0, Outcome::Refused(why))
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
            }
        }

        let mut command = None;
        if let Some(state) = newest.as_ref() {
            if let Some(report) = controller.tick(now, state) {
                link.send(&report.command)?;
                if let Some(why) = report.rejected {
                    tracing::warn!(?why, "command refused by the safety check; stopping");
                }
                if let (Some(sample), Some((at, _))) = (report.gait, step_started) {
                    step_started = Some((at, sample.cycle));
                }
                command = Some(report.command);
            }
            observe(state, command.as_ref());
        }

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
                "status: loop {} Hz, jitter ≤ {} µs, overruns {}, link loss {:.1} %, battery {:.2} V, behaviour {:?}",
                window.ticks,
                window.worst_jitter_us,
                summary.overruns,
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
        if WallClock::now() > started + PERIOD * summary.ticks as u32 {
            summary.overruns += 1;
        }
    }
    Ok(summary)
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

/// Where the operator server listens by default.
pub fn operator_addr(config: &Config) -> SocketAddr {
    SocketAddr::from(([127, 0, 0, 1], config.operator.port))
}
