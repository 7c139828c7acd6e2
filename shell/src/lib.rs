//! The std side of untether's onboard stack.
//!
//! Built on the allocation-free `untether-core`, this crate holds everything of the
//! onboard computer that needs an operating system:
//! - [`runner`]: the 100 Hz loop as a short sequence of named stages, on a
//!   [`runner::Schedule`] (the wall clock, the robot, or a test's);
//! - [`tick`]: one tick's work without its I/O (estimate, then control) and the
//!   record of it that the recorder and the operator's status reply are handed;
//! - [`estimate`]: the live fused odometry and the history of its poses, which any
//!   thread can ask for the body pose at an onboard time;
//! - [`controller`]: the behaviours and the safety check of every command;
//! - [`link`]: the sources (a [`link::Source`] trait; the robot link and the
//!   motion-capture subscription over UDP);
//! - [`operator`]: operator messages over UDP, both ends;
//! - [`record`]: the run's MCAP recording, written off the loop;
//! - [`session`]: one `untether run` as the program composes it;
//! - [`config`], [`plan`]: the TOML configuration and behaviour sequences;
//! - [`odometry`], [`lockstep`]: recorded runs replayed through the core's
//!   estimators and judged by their motion capture, and lock-step walks to judge;
//! - [`race`]: the Mobot race (line following) run lock-step on the HIL and
//!   judged by its truth;
//! - [`bench`](mod@bench): a fixed workload of ticks for instruction counts;
//! - [`vision`]: the board's own image processing, plain Rust (no OpenCV);
//! - [`mapping`]: the ground the camera saw, rectified onto an overhead grid.
//!
//! It must not contain the world: `untether-hil` is reached only over sockets, never
//! imported, exactly as the real robot is. Algorithms that a microcontroller could
//! run belong in `untether-core`, not here.
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod bench;
#[cfg(feature = "opencv")]
pub mod calibrate;
pub mod camera;
pub mod config;
pub mod controller;
pub mod estimate;
pub mod hil_run;
pub mod link;
pub mod lockstep;
pub mod mapping;
pub mod navigation;
pub mod odometry;
pub mod operator;
pub mod plan;
pub mod planning;
pub mod race;
pub mod record;
pub mod runner;
pub mod session;
pub mod tick;
pub mod vision;

use untether_core::selftest::{self, Check, Summary};

/// Runs the core's self-test and writes one line per check, then the summary line,
/// to `out`: the format every target prints and the CI compares.
pub fn write_selftest(out: &mut impl std::io::Write) -> std::io::Result<Summary> {
    let mut failure = None;
    let summary = selftest::run(|check: &Check| {
        if failure.is_none()
            && let Err(e) = writeln!(out, "{check}")
        {
            failure = Some(e);
        }
    });
    if let Some(e) = failure {
        return Err(e);
    }
    writeln!(out, "{summary}")?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn selftest_report_has_a_line_per_check_and_a_summary() {
        let mut out = Vec::new();
        let summary = write_selftest(&mut out).unwrap();
        assert!(summary.all_passed());
        let text = String::from_utf8(out).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), selftest::CHECKS.len() + 1);
        let summary = format!("selftest: {} passed, 0 failed", selftest::CHECKS.len());
        assert_eq!(lines.last(), Some(&summary.as_str()));
    }
}
