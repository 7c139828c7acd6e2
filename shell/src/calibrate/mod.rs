//! Camera calibration on the host, with OpenCV (the shell's `opencv` feature):
//! intrinsics from chessboard views ([`intrinsics`]). The board's build has none of
//! it: its vision is plain Rust.

pub mod intrinsics;
