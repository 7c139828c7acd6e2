//! What clocks the loop ([`Pace`]), and the onboard clock its messages are read by.
//!
//! On the wall clock, slot k is due at start + k × 10 ms, whatever the previous tick
//! took, so lateness does not accumulate; a wake-up more than a period late runs one
//! tick in the current slot (the slots passed are counted as *skipped*), not a burst
//! of stale ones. Paced by the robot, a tick runs for each state as fast as states
//! come (the HIL in lock-step waits for each command). Stepped, ticks run back to
//! back on a clock of their own: a test's.
//!
//! The controller's clock counts ticks run (one period each), so a late wake-up
//! pauses the behaviour instead of making it jump (a jump would move a swinging foot
//! centimetres in one command).

use std::io;
use std::time::{Duration, Instant as WallClock};

use untether_core::protocol::State;
use untether_core::time::Instant;

use super::PERIOD;

/// What clocks the loop.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Pace {
    /// The wall clock: a tick every 10 ms (a robot, or the HIL in real time).
    #[default]
    Wall,
    /// The robot: a tick for each state that arrives, as fast as it comes (the HIL
    /// in lock-step, which waits for each command; evaluations and replays).
    Robot,
    /// Back to back, without waiting for the clock or the robot (tests).
    Stepped,
}

/// How long a robot-paced loop waits for a state before it decides the robot has
/// gone.
pub const ROBOT_WAIT: Duration = Duration::from_secs(2);

/// The clock the onboard computer reads its messages by: µs since the run started on
/// the wall clock's pace; otherwise the robot's own clock stands in (a lock-step run
/// has no other time, and its replays stay repeatable).
#[derive(Clone, Copy, Debug)]
pub struct OnboardClock {
    pace: Pace,
    started: WallClock,
}

impl OnboardClock {
    /// The wall clock's µs since the run started.
    pub fn wall_us(&self) -> u64 {
        micros(self.started.elapsed())
    }

    /// The onboard time of `state`, read now.
    pub fn read(&self, state: &State) -> Instant {
        match self.pace {
            Pace::Wall => Instant::from_micros(micros(self.started.elapsed())),
            Pace::Robot | Pace::Stepped => Instant::from_micros(state.robot_time),
        }
    }
}

/// A tick's start.
#[derive(Clone, Copy, Debug)]
pub struct Wake {
    /// The wall clock when the loop woke.
    pub woke: WallClock,
    /// The controller's clock.
    pub now: Instant,
    /// How late the tick started after its deadline, µs (the wall clock's pace).
    pub jitter_us: u64,
}

/// The loop's schedule.
#[derive(Debug)]
pub struct Schedule {
    pace: Pace,
    started: WallClock,
    duration: Option<Duration>,
    slot: u32,
    ticks: u64,
    skipped: u64,
    robot_wait: Duration,
}

impl Schedule {
    /// A schedule paced by `pace` that ends after `duration` (wall-clock time on the
    /// wall clock's pace, the controller's clock otherwise), starting now.
    pub fn new(pace: Pace, duration: Option<Duration>) -> Self {
        Schedule {
            pace,
            started: WallClock::now(),
            duration,
            slot: 0,
            ticks: 0,
            skipped: 0,
            robot_wait: ROBOT_WAIT,
        }
    }

    /// Waits up to `wait` for a state before a robot-paced loop decides the robot
    /// has gone (a lock-step HIL held up by a slow camera reader, say).
    pub fn with_robot_wait(mut self, wait: Duration) -> Self {
        self.robot_wait = wait;
        self
    }

    /// Slots skipped because the loop was woken more than a period late.
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// When the run started, on the wall clock.
    pub fn started(&self) -> WallClock {
        self.started
    }

    /// The onboard clock of this run.
    pub fn clock(&self) -> OnboardClock {
        OnboardClock {
            pace: self.pace,
            started: self.started,
        }
    }

    /// Waits for the next tick; `None` when the run's time is up, or the robot went
    /// away from a robot-paced loop. Paced by the robot, `read_states` is asked until
    /// it has read a state (it keeps what it reads for the tick).
    pub fn wait(
        &mut self,
        mut read_states: impl FnMut() -> io::Result<bool>,
    ) -> io::Result<Option<Wake>> {
        let now = Instant::from_micros(self.ticks * micros(PERIOD));
        let wake = match self.pace {
            Pace::Wall => {
                let due = self.started + PERIOD * self.slot;
                let before = WallClock::now();
                if before < due {
                    std::thread::sleep(due - before);
                }
                let woke = WallClock::now();
                let current = ((woke - self.started).as_micros() / PERIOD.as_micros()) as u32;
                if current > self.slot {
                    self.skipped += u64::from(current - self.slot);
                    self.slot = current;
                }
                self.slot += 1;
                if self.duration.is_some_and(|d| woke - self.started >= d) {
                    return Ok(None);
                }
                Wake {
                    woke,
                    now,
                    jitter_us: micros(woke.saturating_duration_since(due)),
                }
            }
            Pace::Robot => {
                if self.duration.is_some_and(|d| now.micros() >= micros(d)) {
                    return Ok(None);
                }
                let until = WallClock::now() + self.robot_wait;
                while !read_states()? {
                    if WallClock::now() >= until {
                        tracing::warn!(
                            "no robot state for {:?}: the robot has gone",
                            self.robot_wait
                        );
                        return Ok(None);
                    }
                    std::thread::sleep(Duration::from_micros(200));
                }
                Wake {
                    woke: WallClock::now(),
                    now,
                    jitter_us: 0,
                }
            }
            Pace::Stepped => {
                if self.duration.is_some_and(|d| now.micros() >= micros(d)) {
                    return Ok(None);
                }
                Wake {
                    woke: WallClock::now(),
                    now,
                    jitter_us: 0,
                }
            }
        };
        self.ticks += 1;
        Ok(Some(wake))
    }
}

/// A duration in whole µs, saturating.
pub(crate) fn micros(d: Duration) -> u64 {
    d.as_micros().min(u128::from(u64::MAX)) as u64
}
