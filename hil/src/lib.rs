//! untether's hardware-in-the-loop emulator: everything outside the onboard computer.
//!
//! This crate will stand in for the robot's closed low-level computer (1 kHz PD
//! loops, a watchdog, the 100 Hz UDP link with seeded fault injection), the robot's
//! body on terrain (rapier3d multibody physics of LittleDog), its sensors with their
//! error models (encoders with backlash, IMU, foot force, IR range, battery), the
//! motion-capture system (120 Hz poses over UDP) and the camera, all driven by
//! scenario files, in lock-step or real time.
//!
//! It must not contain the onboard software: `untether-shell` is reached only over
//! sockets, never imported, so that everything the onboard stack does against the
//! HIL it would do against the robot. Messages come from `untether_core::protocol`,
//! the one definition both sides share.
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod board;
pub mod camera;
pub mod course;
pub mod faults;
pub mod lowlevel;
pub mod mocap;
pub mod physics;
pub mod record;
pub mod render;
pub mod rng;
pub mod scenario;
pub mod sensors;
pub mod server;
pub mod sim;
pub mod truth;
