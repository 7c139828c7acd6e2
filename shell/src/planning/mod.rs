//! Footstep planning on the ground map (thesis 5.3): the map's obstacles as a
//! distance field grown by what the map is unsure of ([`clearance`]), and the
//! crawl's footstep planner over it ([`footsteps`]), guided by the body's way
//! around the obstacles ([`guide`]); and the navigation that keeps the plan
//! against the map as it grows and hands it to the crawl ([`navigate`]).

pub mod clearance;
pub mod footsteps;
pub mod guide;
pub mod navigate;

pub use clearance::{Clearance, ClearanceParams};
pub use footsteps::{FootstepPlanner, Plan, PlanError, PlannerParams, Pose2, Start, Step};
pub use navigate::{NavParams, Navigator, Next, Planned, Replan, Replanned, Status};

/// A search's queue entry ordered for a min-first `BinaryHeap`: its key, then
/// its index (the older first among equal keys, so every search repeats).
#[derive(Clone, Copy, Debug, PartialEq)]
struct MinFirst(f64, usize);

impl Eq for MinFirst {}

impl Ord for MinFirst {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        other.0.total_cmp(&self.0).then(other.1.cmp(&self.1))
    }
}

impl PartialOrd for MinFirst {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
