//! Camera calibration on the host, with OpenCV (the shell's `opencv` feature):
//! intrinsics from chessboard views ([`intrinsics`]), captured from a folder of
//! images, a live camera or the HIL ([`capture`]); the camera's place on the body
//! from frames of a motion-capture-tracked board ([`extrinsics`]); how late the
//! frames' stamps are ([`latency`]); and the three at work, frames paired with
//! their exposures' poses ([`compensation`]). The board's build has none of it:
//! its vision is plain Rust.

pub mod board;
pub mod capture;
pub mod compensation;
pub mod extrinsics;
pub mod intrinsics;
pub mod latency;
