//! The course generator's rulings against the footstep planner: on a map that
//! knows every patch exactly (the scenario's rectangles on the 2 cm grid), the
//! crawl's planner finds a plan on every generated course that has a path (and
//! on patches.toml), and proves there is none on every one that has not.

use untether_core::kinematics::LITTLEDOG;
use untether_hil::course::{CourseSpec, generate};
use untether_hil::scenario::Scenario;
use untether_shell::mapping::Grid;
use untether_shell::planning::{
    Clearance, ClearanceParams, FootstepPlanner, PlanError, PlannerParams, Pose2, Start,
};

#[test]
fn the_planner_agrees_with_every_ruling_of_twenty_courses() {
    let planner = FootstepPlanner::new(LITTLEDOG, PlannerParams::default()).unwrap();
    let uncertainty = ClearanceParams::default().base;
    let shipped =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../hil/scenarios/patches.toml");
    let scenarios = std::iter::once((
        "patches.toml".to_string(),
        Scenario::load(&shipped).unwrap(),
    ))
    .chain((1..=20).map(|seed| {
        let course = generate(CourseSpec {
            seed,
            ..CourseSpec::default()
        })
        .unwrap();
        (
            format!("seed {seed}"),
            Scenario::parse(&course.to_toml(), "generated").unwrap(),
        )
    }));
    for (seed, scenario) in scenarios {
        let goal = scenario.goal.clone().unwrap();
        let course = Ruled {
            area: goal.area,
            goal: goal.position,
            path: goal.path,
            patches: scenario.patch,
        };
        let [[x0, y0], [x1, y1]] = course.area;
        let grid = Grid::new(
            [x0, y0],
            0.02,
            ((x1 - x0) / 0.02).round() as usize,
            ((y1 - y0) / 0.02).round() as usize,
        )
        .unwrap();
        // A cell is an obstacle where its centre lies in a patch (as a map that
        // saw it would have it).
        let clearance = Clearance::from_cells(grid, |c, r| {
            let p = grid.centre(c, r);
            course
                .patches
                .iter()
                .any(|patch| patch.distance(p) == 0.0)
                .then_some(uncertainty)
        });
        let start = Pose2 {
            x: 0.0,
            y: 0.0,
            yaw: 0.0,
        };
        let planned = planner.plan(&Start::standing(start, 0.08), course.goal, &clearance);
        match (&planned, course.path) {
            (Ok(plan), true) => {
                // No foothold's disc touches a true patch.
                for step in &plan.steps {
                    for f in step.footholds {
                        for patch in &course.patches {
                            assert!(
                                patch.distance(f) > LITTLEDOG.foot_radius,
                                "{seed}: a foothold {f:?} on {patch:?}"
                            );
                        }
                    }
                }
            }
            (Err(PlanError::NoPath { .. }), false) => {}
            (other, path) => panic!("{seed}: path {path}, planned {other:?}"),
        }
        eprintln!(
            "{seed}: path {}, {}",
            course.path,
            match &planned {
                Ok(p) => format!("{} cycles, {} states", p.steps.len(), p.expansions),
                Err(e) => e.to_string(),
            }
        );
    }
}

/// A scenario's goal and patches.
struct Ruled {
    area: [[f64; 2]; 2],
    goal: [f64; 2],
    path: bool,
    patches: Vec<untether_hil::scenario::Patch>,
}
