//! The allocation-free core of untether, the onboard software of a LittleDog-class
//! quadruped.
//!
//! Everything here runs unchanged on the PC/104 board (i586), a desktop, a Cortex-M
//! microcontroller and in replay, because the core:
//! - uses no `std` and no allocator (`#![no_std]`, no `alloc`): capacities are fixed;
//! - reads no clock and does no I/O: time ([`time::Instant`]) and data are passed in;
//! - never panics on outside input: decoders and solvers return typed errors.
//!
//! The `schema` feature derives the wire messages' JSON Schemas for the recordings
//! (`untether-recording`, std only); `f32` makes [`Real`] single precision.
//!
//! Modules:
//! - [`kinematics`]: the leg model, forward and inverse kinematics, the leg Jacobian,
//!   the contact point of a spherical foot (thesis 4.2);
//! - [`rigid`]: best-fit rigid transforms between stance-foot sets (thesis 4.1);
//! - [`odometry`]: dead reckoning from the legs (thesis 4) and the fused EKF;
//! - [`safety`]: command checks, fall detection, the stop to a safe crouch;
//! - [`protocol`]: the wire messages of the whole system, their frames and COBS;
//! - [`gait`]: the crawl and the trot, with steering, as foot and joint targets;
//! - [`history`]: a ring buffer of timestamped states with interpolation;
//! - [`selftest`]: a fixed set of checks every target runs;
//! - [`banner`]: reading the addresses the programs' start lines print.
#![cfg_attr(not(test), no_std)]
#![forbid(unsafe_code)]
#![warn(missing_docs)]
// Casts between `Real` and the wire's `f32` are real with f64 and no-ops with f32.
#![cfg_attr(feature = "f32", allow(clippy::unnecessary_cast))]

pub mod banner;
pub mod camera;
pub mod gait;
pub mod history;
pub mod kinematics;
pub mod math;
pub mod odometry;
pub mod protocol;
pub mod rigid;
pub mod safety;
pub mod selftest;
pub mod time;

/// The scalar of all geometry and estimation: `f64`, or `f32` with the `f32` feature.
#[cfg(not(feature = "f32"))]
pub type Real = f64;
/// The scalar of all geometry and estimation: `f64`, or `f32` with the `f32` feature.
#[cfg(feature = "f32")]
pub type Real = f32;

/// A 3-vector of [`Real`] (metres, radians, ... as the name of the value says).
pub type Vector3 = nalgebra::Vector3<Real>;
/// A 3×3 matrix of [`Real`].
pub type Matrix3 = nalgebra::Matrix3<Real>;
/// A unit quaternion of [`Real`]: an orientation.
pub type UnitQuaternion = nalgebra::UnitQuaternion<Real>;
/// A rotation matrix of [`Real`].
pub type Rotation3 = nalgebra::Rotation3<Real>;
/// A rigid transform (rotation then translation) of [`Real`].
pub type Isometry3 = nalgebra::Isometry3<Real>;
