//! The robot's camera in the HIL: its exact optics and mount ([`model`]); the
//! device ([`feed`]): when it exposes, what it sees with the errors a real camera
//! adds, and when (and whether) each frame reaches the onboard computer; and the
//! TCP stream that carries the frames there ([`stream`]).

pub mod feed;
pub mod model;
pub mod stream;

pub use feed::{CameraFeed, CameraTruth, Captured};
pub use model::CameraModel;
