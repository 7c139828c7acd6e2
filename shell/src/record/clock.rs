//! The recording's clock: the log time of every message, ns.
//!
//! A run paced by the wall records Unix time, as any recorder does. A run paced by
//! the robot (the HIL in lock-step) records the robot's clock instead, as a
//! simulator's time is recorded (ROS's `use_sim_time`): what a lock-step run reads
//! then carries the same log times every run, so that a recording, and every figure
//! an evaluation takes from it, repeats exactly.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// The log time of what a run records; clones share one clock.
#[derive(Clone, Debug, Default)]
pub struct LogClock(Arc<Shared>);

#[derive(Debug, Default)]
struct Shared {
    /// Whether the robot's clock is followed (else the wall's).
    robot: AtomicBool,
    /// The robot's clock at the newest state read, µs.
    robot_us: AtomicU64,
}

impl LogClock {
    /// A clock that reads the wall (Unix time).
    pub fn wall() -> Self {
        LogClock::default()
    }

    /// From now on, the robot's clock: the newest state read sets the time.
    pub fn follow_robot(&self) {
        self.0.robot.store(true, Ordering::Relaxed);
    }

    /// A state carrying `robot_time` (µs) was read; its log time.
    pub fn read_state(&self, robot_time: u64) -> u64 {
        self.0.robot_us.store(robot_time, Ordering::Relaxed);
        self.now_ns()
    }

    /// The log time now: Unix ns, or the robot's clock at the newest state, ns.
    pub fn now_ns(&self) -> u64 {
        if self.0.robot.load(Ordering::Relaxed) {
            self.0.robot_us.load(Ordering::Relaxed).saturating_mul(1000)
        } else {
            untether_recording::now_ns()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_wall_or_the_robots_clock_at_the_newest_state() {
        let clock = LogClock::wall();
        let before = untether_recording::now_ns();
        assert!(clock.read_state(5_000) >= before);
        let shared = clock.clone();
        clock.follow_robot();
        assert_eq!(shared.now_ns(), 5_000_000);
        assert_eq!(shared.read_state(7_250), 7_250_000);
        assert_eq!(clock.now_ns(), 7_250_000);
    }
}
