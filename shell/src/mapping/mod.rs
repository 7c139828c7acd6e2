//! The ground as the camera sees it, for the footstep planner (thesis 5.3): each
//! frame, paired with the body's pose at its exposure, is rectified onto an
//! overhead grid ([`rectify`](mod@rectify)), which the [`map`] blends frame by
//! frame, weighing each view by how finely it saw a cell and fading what it saw
//! long ago, and in which no-step patches are told by their colour. A recorded
//! map is scored against the truth by [`judge`].

pub mod judge;
pub mod map;
pub mod rectify;

pub use judge::{MapScore, score};
pub use map::{GROUND, GroundMap, Known, MapParams, NO_STEP, UNSEEN};
pub use rectify::{Grid, GridError, Overhead, Seen, rectify};
