//! The footstep planner on its own: straight, around patches, walls, bad parameters.
use untether_core::kinematics::LITTLEDOG;

use super::*;
use crate::mapping::Grid;

fn planner() -> FootstepPlanner {
    FootstepPlanner::new(LITTLEDOG, PlannerParams::default()).unwrap()
}

/// A course 3 m long and 1.2 m across, 2 cm cells, with the rectangles
/// `patches` (`[x0, y0, x1, y1]`) as obstacles.
fn course(patches: &[[f64; 4]]) -> Clearance {
    let grid = Grid::new([-0.4, -0.6], 0.02, 170, 60).unwrap();
    Clearance::from_cells(grid, |c, r| {
        let [x, y] = grid.centre(c, r);
        patches
            .iter()
            .any(|p| x > p[0] && x < p[2] && y > p[1] && y < p[3])
            .then_some(0.0)
    })
}

const START: Pose2 = Pose2 {
    x: 0.0,
    y: 0.0,
    yaw: 0.0,
};

/// Every foothold of `plan` is clear, every steering change one the gait
/// makes, each step starts where the one before ends and is one the feet the
/// one before landed can walk, and the plan ends at its goal.
fn check(planner: &FootstepPlanner, plan: &Plan, clearance: &Clearance) {
    let mut before: Option<&Step> = None;
    for (i, step) in plan.steps.iter().enumerate() {
        for f in step.footholds {
            assert!(planner.clear(clearance, f), "step {i}: {f:?}");
        }
        if let Some(b) = before {
            let change = (step.steering - b.steering).abs();
            let longer = step.step_length.abs() > b.step_length.abs();
            let most = MAX_STEERING_CHANGE[usize::from(longer)];
            assert!(change <= most + 1e-9, "step {i}: steering {change}");
            let params = step.params(&planner.params().gait);
            let gait = Gait::new(GaitKind::Crawl, params, LITTLEDOG, Instant::ZERO).unwrap();
            for leg in Leg::ALL {
                let planted = step.start.local(b.footholds[leg.index()]);
                assert!(
                    gait.planted_reachable(leg, planted).is_ok(),
                    "step {i}: {leg:?} cannot walk it from {planted:?}"
                );
            }
            let moved = b
                .start
                .then(cycle_motion(&b.params(&planner.params().gait)));
            assert!((moved.x - step.start.x).abs() < 1e-9 && (moved.y - step.start.y).abs() < 1e-9);
        }
        before = Some(step);
    }
    assert!(plan.end.distance(plan.goal) <= planner.params().goal_tolerance);
}

#[test]
fn on_an_empty_map_the_plan_walks_straight() {
    let planner = planner();
    let clearance = course(&[]);
    let plan = planner
        .plan(&Start::standing(START, 0.08), [2.0, 0.0], &clearance)
        .unwrap();
    check(&planner, &plan, &clearance);
    assert!(plan.steps.iter().all(|s| s.steering == 0.0), "{plan:?}");
    assert_eq!(plan.steps.len(), 25, "2 m less the tolerance in 8 cm steps");
    // The footholds are the gait's own.
    let gait = Gait::new(GaitKind::Crawl, GaitParams::CRAWL, LITTLEDOG, Instant::ZERO).unwrap();
    assert_eq!(plan.steps[3].local, gait.landings());
}

#[test]
fn the_plan_steps_around_a_patch_and_off_none() {
    let planner = planner();
    let clearance = course(&[[0.6, -0.2, 0.9, 0.15], [1.5, -0.05, 1.7, 0.5]]);
    let plan = planner
        .plan(&Start::standing(START, 0.08), [2.5, 0.0], &clearance)
        .unwrap();
    check(&planner, &plan, &clearance);
    assert!(plan.steps.iter().any(|s| s.steering != 0.0), "it turns");
    // The straight plan would have landed on the first patch.
    let straight = planner
        .plan(&Start::standing(START, 0.08), [2.5, 0.0], &course(&[]))
        .unwrap();
    assert_eq!(
        planner.retest(&straight, 0, &clearance).map(|i| i < 15),
        Some(true)
    );
    assert_eq!(planner.retest(&plan, 0, &clearance), None);
}

#[test]
fn a_wall_across_the_course_has_no_path() {
    let planner = FootstepPlanner::new(
        LITTLEDOG,
        PlannerParams {
            max_expansions: 2_000_000,
            ..PlannerParams::default()
        },
    )
    .unwrap();
    let grid = Grid::new([-0.3, -0.3], 0.02, 50, 30).unwrap();
    let clearance = Clearance::from_cells(grid, |c, _| (30..40).contains(&c).then_some(0.0));
    let e = planner
        .plan(&Start::standing(START, 0.08), [0.6, 0.0], &clearance)
        .unwrap_err();
    assert!(matches!(e, PlanError::NoPath { .. }), "{e}");
}

#[test]
fn bad_parameters_are_named() {
    let e = FootstepPlanner::new(
        LITTLEDOG,
        PlannerParams {
            heuristic_weight: 0.5,
            ..PlannerParams::default()
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("heuristic_weight"), "{e}");
}

/// A replan from the middle of a plan reads what may follow from the
/// planner's table, and the table agrees with asking the gait.
#[test]
fn the_cycles_that_may_follow_a_plans_own_are_the_gaits() {
    let planner = planner();
    let clearance = course(&[[0.6, -0.25, 0.9, 0.1], [1.4, -0.1, 1.6, 0.3]]);
    let plan = planner
        .plan(&Start::standing(START, 0.08), [2.5, 0.0], &clearance)
        .unwrap();
    check(&planner, &plan, &clearance);
    for i in 1..plan.steps.len() {
        let from = plan.start_of(i);
        let feet = from.feet.expect("the feet cycle i − 1 landed");
        let known = planner
            .known_follows(&from, &feet)
            .expect("a plan's own cycle");
        let asked = walkable(&planner.actions, |b| {
            Leg::ALL
                .iter()
                .all(|leg| b.gait.planted_reachable(*leg, feet[leg.index()]).is_ok())
        });
        assert_eq!(known, asked);
    }
}
