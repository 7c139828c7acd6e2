//! A fixed set of checks that every target runs: the desktop, the board under
//! emulation, and Cortex-M microcontrollers.
//!
//! Each check passes or fails and carries one well-conditioned number (a foot
//! height, a residual, a byte count), so the outputs of different targets and
//! scalar widths can be compared: they must agree to 1e-5 relative, and the
//! `odometry.*` checks (positions the estimators reach on an embedded walk) to
//! 1e-6 m. [`run`] needs no `std`; the caller prints the results its own way
//! ([`Check`] implements `Display` as the one line every target prints).

use core::fmt;

use crate::history::{History, Orientation};
use crate::kinematics::{LITTLEDOG, Leg};
use crate::odometry::excerpt;
use crate::protocol::cobs::{CobsAccumulator, Feed};
use crate::protocol::{self, MAX_FRAME, MAX_STREAM_FRAME, Message, golden};
use crate::rigid::fit_rigid;
use crate::time::Instant;
use crate::{Isometry3, Real, Vector3, math};

/// The result of one check.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Check {
    /// The check's name, stable across versions.
    pub name: &'static str,
    /// Whether it passed.
    pub passed: bool,
    /// Its number, to compare across targets.
    pub value: Real,
}

impl fmt::Display for Check {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let verdict = if self.passed { "pass" } else { "FAIL" };
        write!(
            f,
            "check {} {} value={:.9e}",
            self.name, verdict, self.value
        )
    }
}

/// Counts of a self-test run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Summary {
    /// Checks that passed.
    pub passed: usize,
    /// Checks that failed.
    pub failed: usize,
}

impl Summary {
    /// True if every check passed.
    pub fn all_passed(&self) -> bool {
        self.failed == 0 && self.passed == CHECKS.len()
    }
}

impl fmt::Display for Summary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "selftest: {} passed, {} failed",
            self.passed, self.failed
        )
    }
}

/// A check: whether it passed, and its number.
pub type CheckFn = fn() -> (bool, Real);

/// The checks, in the order [`run`] reports them.
pub const CHECKS: [(&str, CheckFn); 22] = [
    ("kinematics.fk_ik_round_trip", fk_ik_round_trip),
    ("kinematics.jacobian", jacobian_against_differences),
    ("kinematics.contact_point", contact_point),
    ("rigid.fit", rigid_fit),
    ("protocol.golden", protocol_golden),
    ("protocol.cobs_stream", cobs_stream),
    ("history.interpolation", history_interpolation),
    ("odometry.naive.x", odometry_naive_x),
    ("odometry.naive.y", odometry_naive_y),
    ("odometry.naive.z", odometry_naive_z),
    ("odometry.rolling.x", odometry_rolling_x),
    ("odometry.rolling.y", odometry_rolling_y),
    ("odometry.rolling.z", odometry_rolling_z),
    ("odometry.kinodynamic.x", odometry_kinodynamic_x),
    ("odometry.kinodynamic.y", odometry_kinodynamic_y),
    ("odometry.kinodynamic.z", odometry_kinodynamic_z),
    ("odometry.kinodynamic_euler.x", odometry_kinodynamic_euler_x),
    ("odometry.kinodynamic_euler.y", odometry_kinodynamic_euler_y),
    ("odometry.kinodynamic_euler.z", odometry_kinodynamic_euler_z),
    ("odometry.fused.x", odometry_fused_x),
    ("odometry.fused.y", odometry_fused_y),
    ("odometry.fused.z", odometry_fused_z),
];

/// Runs every check, handing each result to `report`.
pub fn run(mut report: impl FnMut(&Check)) -> Summary {
    let mut summary = Summary::default();
    for (name, check) in CHECKS {
        let (passed, value) = check();
        report(&Check {
            name,
            passed,
            value,
        });
        if passed {
            summary.passed += 1;
        } else {
            summary.failed += 1;
        }
    }
    summary
}

#[cfg(not(feature = "f32"))]
const POSITION_TOLERANCE: Real = 1e-9;
#[cfg(feature = "f32")]
const POSITION_TOLERANCE: Real = 2e-5;

/// Joint angles well inside the limits, where both scalar widths pick one branch.
fn sample_angles(leg: Leg) -> impl Iterator<Item = [Real; 3]> {
    let sign = if leg.is_front() { 1.0 } else { -1.0 };
    (0..5).flat_map(move |i| {
        (0..5).map(move |j| {
            let roll = -0.4 + 0.2 * i as Real;
            let pitch = sign * (0.2 + 0.15 * j as Real);
            let knee = -sign * (0.6 + 0.1 * (i + j) as Real);
            [roll, pitch, knee]
        })
    })
}

/// FK → IK → FK over a grid; the value is the mean |angle| of the IK solutions.
fn fk_ik_round_trip() -> (bool, Real) {
    let (mut worst, mut angle_sum, mut count) = (0.0 as Real, 0.0 as Real, 0);
    let mut ok = true;
    for leg in Leg::ALL {
        let g = LITTLEDOG.leg(leg);
        for q in sample_angles(leg) {
            let target = g.foot_position(q);
            match g.inverse(target) {
                Ok(solution) => {
                    worst = worst.max((g.foot_position(solution) - target).norm());
                    angle_sum += solution.iter().map(|a| a.abs()).sum::<Real>();
                    count += 3;
                }
                Err(_) => ok = false,
            }
        }
    }
    (ok && worst <= POSITION_TOLERANCE, angle_sum / count as Real)
}

/// The analytic Jacobian against central differences; the value is det(J) of FL.
fn jacobian_against_differences() -> (bool, Real) {
    let h: Real = if cfg!(feature = "f32") { 1e-3 } else { 1e-6 };
    let tolerance: Real = if cfg!(feature = "f32") { 2e-3 } else { 1e-8 };
    let mut worst: Real = 0.0;
    let mut determinant = 0.0;
    for leg in Leg::ALL {
        let g = LITTLEDOG.leg(leg);
        let q = if leg.is_front() {
            [0.1, 0.6, -1.2]
        } else {
            [-0.1, -0.6, 1.2]
        };
        let j = g.jacobian(q);
        if leg == Leg::FrontLeft {
            determinant = j.determinant();
        }
        worst = worst.max((g.numeric_jacobian(q, h) - j).abs().max());
    }
    (worst < tolerance, determinant)
}

/// A standing foot's contact point on tilted ground; the value is its height.
fn contact_point() -> (bool, Real) {
    let center = LITTLEDOG
        .leg(Leg::HindRight)
        .foot_position([-0.1, -0.6, 1.2]);
    let normal = Vector3::new(0.1, -0.05, 1.0);
    match LITTLEDOG.contact_point(center, normal) {
        Ok(p) => {
            let offset = center - p;
            let radius_ok = (offset.norm() - LITTLEDOG.foot_radius).abs() < 1e-6;
            let along_normal = offset.normalize().dot(&normal.normalize()) > 1.0 - 1e-6;
            (radius_ok && along_normal, p.z)
        }
        Err(_) => (false, 0.0),
    }
}

/// A rigid fit of four stance feet moved by a known transform plus fixed
/// millimetre-size offsets; the value is the fitted translation's length (the
/// residual, a small difference of large numbers, is checked but not compared).
fn rigid_fit() -> (bool, Real) {
    let from = [
        Vector3::new(0.11, 0.08, -0.16),
        Vector3::new(0.10, -0.07, -0.15),
        Vector3::new(-0.09, 0.09, -0.17),
        Vector3::new(-0.12, -0.08, -0.16),
    ];
    let offsets = [
        Vector3::new(0.001, -0.0005, 0.0002),
        Vector3::new(-0.0007, 0.0012, -0.0004),
        Vector3::new(0.0003, 0.0008, 0.0011),
        Vector3::new(-0.0009, -0.0006, -0.0003),
    ];
    let truth = Isometry3::new(Vector3::new(1.2, -0.4, 0.16), Vector3::new(0.05, -0.1, 2.3));
    let to: [Vector3; 4] =
        core::array::from_fn(|i| (truth * nalgebra::Point3::from(from[i])).coords + offsets[i]);
    match fit_rigid(&from, &to) {
        Ok(fit) => {
            let error = fit.transform.inverse() * truth;
            let close = error.translation.vector.norm() < 0.003 && error.rotation.angle() < 0.03;
            let residual_ok = fit.rms_residual > 1e-4 && fit.rms_residual < 2e-3;
            (
                close && residual_ok,
                fit.transform.translation.vector.norm(),
            )
        }
        Err(_) => (false, 0.0),
    }
}

/// Every golden vector encodes to its bytes and decodes back; the value is the
/// total number of frame bytes.
fn protocol_golden() -> (bool, Real) {
    let mut ok = true;
    let mut total = 0;
    for example in golden::EXAMPLES {
        let mut buffer = [0u8; MAX_FRAME];
        let encoded_ok = matches!(
            protocol::encode(&example.message, &mut buffer),
            Ok(frame) if frame == example.frame
        );
        let decoded_ok = protocol::decode(example.frame) == Ok(example.message);
        ok &= encoded_ok && decoded_ok;
        total += example.frame.len();
    }
    (ok, total as Real)
}

/// Every golden message stream-encoded, fed to the COBS accumulator in 7-byte
/// chunks, and decoded; the value is the stream's length.
fn cobs_stream() -> (bool, Real) {
    let mut stream = [0u8; 8 * MAX_STREAM_FRAME];
    let mut len = 0;
    for example in golden::EXAMPLES {
        match protocol::encode_stream(&example.message, &mut stream[len..]) {
            Ok(bytes) => len += bytes.len(),
            Err(_) => return (false, 0.0),
        }
    }
    let mut accumulator = CobsAccumulator::<MAX_STREAM_FRAME>::new();
    let mut decoded = 0;
    let mut ok = true;
    for chunk in stream[..len].chunks(7) {
        let mut window = chunk;
        loop {
            match accumulator.feed(window) {
                Feed::Consumed => break,
                Feed::Frame { frame, rest } => {
                    let expected: Option<&Message> =
                        golden::EXAMPLES.get(decoded).map(|e| &e.message);
                    ok &= protocol::decode(frame).ok().as_ref() == expected;
                    decoded += 1;
                    window = rest;
                }
                Feed::Dropped { rest, .. } => {
                    ok = false;
                    window = rest;
                }
            }
        }
    }
    (ok && decoded == golden::EXAMPLES.len(), len as Real)
}

/// A yaw ramp in a history, looked up between samples; the value is the yaw found.
fn history_interpolation() -> (bool, Real) {
    let yaw_quaternion = |yaw: Real| {
        Orientation([
            math::cos(yaw / 2.0) as f32,
            0.0,
            0.0,
            math::sin(yaw / 2.0) as f32,
        ])
    };
    let mut history = History::<Orientation, 16>::new();
    for i in 0..20u64 {
        let _ = history.push(
            Instant::from_millis(10 * i),
            yaw_quaternion(0.05 * i as Real),
        );
    }
    match history.at(Instant::from_micros(173_000)) {
        Ok(Orientation(q)) => {
            let yaw = 2.0 * math::atan2(q[3] as Real, q[0] as Real);
            let inside = history.at(Instant::from_millis(30)).is_err();
            ((yaw - 0.865).abs() < 1e-5 && inside, yaw)
        }
        Err(_) => (false, 0.0),
    }
}

/// The embedded two-second walk ([`excerpt::WALK`]) through the estimator `name`;
/// the value is one coordinate of where it ends, m (compared across targets to
/// 1e-6 m). Passes if the estimate is finite and within 30 cm of the start.
fn odometry_coordinate(name: &str, axis: usize) -> (bool, Real) {
    let Ok(walk) = excerpt::Excerpt::parse(excerpt::WALK) else {
        return (false, 0.0);
    };
    match excerpt::final_pose(&walk, LITTLEDOG, name) {
        Some(end) => {
            let at = end.translation.vector;
            let moved = (at - walk.start().translation.vector).norm();
            (at[axis].is_finite() && moved < 0.3, at[axis])
        }
        None => (false, 0.0),
    }
}

macro_rules! odometry_checks {
    ($($check:ident: $name:literal, $axis:literal;)*) => {
        $(fn $check() -> (bool, Real) { odometry_coordinate($name, $axis) })*
    };
}

odometry_checks! {
    odometry_naive_x: "naive", 0;
    odometry_naive_y: "naive", 1;
    odometry_naive_z: "naive", 2;
    odometry_rolling_x: "rolling", 0;
    odometry_rolling_y: "rolling", 1;
    odometry_rolling_z: "rolling", 2;
    odometry_kinodynamic_x: "kinodynamic", 0;
    odometry_kinodynamic_y: "kinodynamic", 1;
    odometry_kinodynamic_z: "kinodynamic", 2;
    odometry_kinodynamic_euler_x: "kinodynamic_euler", 0;
    odometry_kinodynamic_euler_y: "kinodynamic_euler", 1;
    odometry_kinodynamic_euler_z: "kinodynamic_euler", 2;
    odometry_fused_x: "fused", 0;
    odometry_fused_y: "fused", 1;
    odometry_fused_z: "fused", 2;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_check_passes_on_the_host() {
        let mut lines = Vec::new();
        let summary = run(|c| lines.push(c.to_string()));
        assert!(summary.all_passed(), "{lines:#?}");
        assert_eq!(lines.len(), CHECKS.len());
        assert!(lines[0].starts_with("check kinematics.fk_ik_round_trip pass value="));
    }
}
