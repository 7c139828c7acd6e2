//! The ground as the camera sees it, for the footstep planner (thesis 5.3): each
//! frame, paired with the body's pose at its exposure, is rectified onto an
//! overhead grid ([`rectify`](mod@rectify)), which the [`map`] blends frame by
//! frame, weighing each view by how finely it saw a cell and fading what it saw
//! long ago, and in which no-step patches are told by their colour.

pub mod map;
pub mod rectify;

pub use map::{GroundMap, Known, MapParams};
pub use rectify::{Grid, GridError, Overhead, Seen, rectify};
