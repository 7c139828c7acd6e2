//! A fixed planning workload: courses 3 m long and 1.4 m across, on the map's
//! 2 cm grid, each with ten no-step patches of 10–30 cm sides at yaws of their
//! own, spread by a low-discrepancy sequence (the same on every machine, no
//! random numbers); the start at the origin facing the goal 3 m ahead.
//!
//! A plan is the footstep planner from the start to the goal. A replan is what
//! the walk does when the camera sees a patch under a footstep still to come: a
//! third of the way along the course's plan, a new patch lands on the footholds
//! five cycles ahead, and the planner plans again from there on the new map.
//! `cargo bench -p untether-shell --bench footsteps` times both here.

use untether_core::kinematics::LITTLEDOG;

use crate::mapping::Grid;
use crate::planning::{Clearance, FootstepPlanner, Plan, PlanError, PlannerParams, Pose2, Start};

/// A rectangle on the ground: centre, half sides, yaw.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Patch {
    /// Centre, m.
    pub centre: [f64; 2],
    /// Half its sides, m.
    pub half: [f64; 2],
    /// rad.
    pub yaw: f64,
}

impl Patch {
    /// Whether `p` lies inside.
    pub fn contains(&self, p: [f64; 2]) -> bool {
        let (s, c) = self.yaw.sin_cos();
        let (dx, dy) = (p[0] - self.centre[0], p[1] - self.centre[1]);
        (c * dx + s * dy).abs() <= self.half[0] && (-s * dx + c * dy).abs() <= self.half[1]
    }
}

/// The goal, m.
pub const GOAL: [f64; 2] = [3.0, 0.0];

/// The start.
pub const START: Pose2 = Pose2 {
    x: 0.0,
    y: 0.0,
    yaw: 0.0,
};

/// The map every course is planned on: 2 cm cells from 0.3 m behind the start
/// to 0.3 m past the goal, 0.7 m either side.
pub fn grid() -> Grid {
    Grid::new([-0.3, -0.7], 0.02, 180, 70).expect("a valid grid")
}

/// The fractional part.
fn frac(x: f64) -> f64 {
    x - x.floor()
}

/// Course `k`'s patches: none within 0.4 m of the start or the goal.
pub fn patches(k: u64) -> Vec<Patch> {
    // The R4 sequence (the plastic number's powers): well spread in four
    // dimensions, offset per course.
    let g = 1.220_744_084_605_759_5_f64;
    let a = [
        1.0 / g,
        1.0 / (g * g),
        1.0 / (g * g * g),
        1.0 / (g * g * g * g),
    ];
    (0..10)
        .map(|i| {
            let n = (k * 10 + i) as f64 + 0.5;
            let u: [f64; 4] = std::array::from_fn(|d| frac(n * a[d]));
            Patch {
                centre: [0.4 + 2.2 * u[0], -0.6 + 1.2 * u[1]],
                half: [0.05 + 0.1 * u[2], 0.05 + 0.1 * frac(u[3] + 0.5)],
                yaw: std::f64::consts::PI * u[3],
            }
        })
        .collect()
}

/// The clearance of `patches` on [`grid`].
pub fn clearance(patches: &[Patch]) -> Clearance {
    let grid = grid();
    Clearance::from_cells(grid, |c, r| {
        let p = grid.centre(c, r);
        patches.iter().any(|patch| patch.contains(p)).then_some(0.0)
    })
}

/// The planner the workload plans with: the default crawl's.
pub fn planner() -> FootstepPlanner {
    FootstepPlanner::new(LITTLEDOG, PlannerParams::default()).expect("the default planner")
}

/// Plans course `k` from the start.
pub fn plan(planner: &FootstepPlanner, clearance: &Clearance) -> Result<Plan, PlanError> {
    planner.plan(
        &Start::standing(START, planner.params().gait.step_length),
        GOAL,
        clearance,
    )
}

/// The replan of course `k`'s plan `plan`: the patches with one more over the
/// footholds five cycles past a third of the way, and where the replan starts
/// (that cycle, after the one before it). `None` for a plan too short to have
/// them.
pub fn replan_case(patches: &[Patch], plan: &Plan) -> Option<(Vec<Patch>, Start)> {
    let from = plan.steps.len() / 3;
    let under = plan.steps.get(from + 5)?;
    let [x, y] = under.footholds[0];
    let mut more = patches.to_vec();
    more.push(Patch {
        centre: [x, y],
        half: [0.06, 0.06],
        yaw: 0.0,
    });
    Some((more, plan.start_of(from)))
}

/// The courses the workload cycles through.
pub const COURSES: u64 = 20;

/// What a count of [`run`] repeats.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Work {
    /// A course planned from the start.
    Plan,
    /// A course's replan ([`replan_case`]).
    Replan,
}

impl std::str::FromStr for Work {
    type Err = String;

    fn from_str(s: &str) -> Result<Work, String> {
        match s {
            "plan" => Ok(Work::Plan),
            "replan" => Ok(Work::Replan),
            other => Err(format!("{other:?} is not a planning work: plan or replan")),
        }
    }
}

/// The workload that `count` plans (or replans) of `work` cost more than none:
/// the planner made, every course's map and plan (and its replan case) made
/// beforehand; then the plans, course after course. Returns a checksum, so that
/// nothing is optimised away.
pub fn run(work: Work, count: u64) -> f64 {
    let planner = planner();
    let cases: Vec<(Clearance, Start)> = (0..COURSES)
        .filter_map(|k| {
            let p = patches(k);
            let c = clearance(&p);
            let first = plan(&planner, &c).ok()?;
            match work {
                Work::Plan => Some((c, first.start)),
                Work::Replan => {
                    let (more, start) = replan_case(&p, &first)?;
                    Some((clearance(&more), start))
                }
            }
        })
        .collect();
    let mut sum = 0.0;
    for (clearance, start) in cases.iter().cycle().take(count as usize) {
        if let Ok(p) = planner.plan(start, GOAL, clearance) {
            sum += p.steps.len() as f64 + p.end.x;
        }
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The workload's courses are what it says, and its plans and replans run.
    #[test]
    fn the_courses_have_ten_patches_clear_of_the_start_and_goal_and_plan() {
        let planner = planner();
        let mut planned = 0;
        for k in 0..3 {
            let p = patches(k);
            assert_eq!(p.len(), 10);
            for patch in &p {
                assert!(
                    patch.centre[0] >= 0.4 && patch.centre[0] <= 2.6,
                    "{patch:?}"
                );
            }
            let c = clearance(&p);
            assert!(c.obstacles() > 100, "{}", c.obstacles());
            if let Ok(plan) = plan(&planner, &c) {
                planned += 1;
                let (more, start) = replan_case(&p, &plan).unwrap();
                let again = clearance(&more);
                assert!(
                    planner.retest(&plan, 0, &again).is_some(),
                    "the new patch is in the way"
                );
                let replan = planner.plan(&start, GOAL, &again).unwrap();
                assert_eq!(planner.retest(&replan, 0, &again), None);
            }
        }
        assert!(planned >= 2);
    }
}
