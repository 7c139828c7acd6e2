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
pub use footsteps::{FootstepPlanner, Plan, PlanError, PlannerParams, Pose2, Step};
pub use navigate::{NavParams, Navigator, Next, Status};
