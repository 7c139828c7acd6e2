//! Navigation to a goal across no-step patches (thesis 5.3.2): the footstep
//! plan kept against the map as the camera draws it, handed to the crawl a cycle
//! at a time.
//!
//! Two threads meet here. The camera's, after each frame it blends into the
//! map, [`Navigator::update`]s it: the map's clearance is made again (at most
//! [`NavParams::clearance_hz`] a second), every footstep not yet handed to the
//! gait is retested against it, and if one now lands on an obstacle the plan is
//! made again from the first of them. The control loop's, late in each crawl
//! cycle, asks for the next cycle's step ([`Navigator::step_for`]) with where the
//! gait will begin that cycle: the plan's footholds are placed in that frame, and
//! handed over if each lies where the crawl can put it (within
//! [`FOOTHOLD_SHIFT`] of the gait's own landing, a little slack for the
//! estimate's drift, and in the leg's reach). Half a cycle earlier the loop has
//! anchored the plan there ([`Navigator::anchor`]: planned again from that frame
//! at the camera's next frame), since the body never walks its plan exactly (the
//! crawl slips, twists with its gears' backlash). If a foothold still does not
//! fit, the crawl stands at the end of its cycle, and walks on once a plan from
//! where it stands has come.
//!
//! All of it runs in the order the frames and states come, so a run paced by the
//! robot repeats.
//!
//! One file over 600 lines: the navigator's few states and the walk-through tests that drive them, a third of it.

use untether_core::gait::{FOOTHOLD_SHIFT, Gait, GaitKind};
use untether_core::kinematics::{Leg, RobotGeometry};
use untether_core::time::Instant;

use std::sync::Arc;

use super::clearance::{Clearance, ClearanceParams};
use super::footsteps::{FootstepPlanner, Plan, PlanError, PlannerParams, Pose2, Start};
use crate::mapping::GroundMap;

/// How the navigation plans and keeps its plan.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NavParams {
    /// The footstep planner's.
    pub planner: PlannerParams,
    /// The clearance's: what the map is unsure of.
    pub clearance: ClearanceParams,
    /// How far past [`FOOTHOLD_SHIFT`] a planned foothold may lie from the
    /// gait's landing in the frame the cycle really begins in, m, before the plan
    /// is made again.
    pub slack: f64,
    /// The most a second the clearance is made again from the map.
    pub clearance_hz: f64,
}

impl Default for NavParams {
    fn default() -> Self {
        NavParams {
            planner: PlannerParams::default(),
            clearance: ClearanceParams::default(),
            slack: 0.004,
            clearance_hz: 5.0,
        }
    }
}

/// Where a navigation stands.
#[derive(Clone, Debug, PartialEq)]
pub enum Status {
    /// No plan yet, or one on its way.
    Planning,
    /// Walking the plan.
    Walking,
    /// The plan's last cycle is handed over: it ends at the goal.
    Arrived,
    /// No path to the goal: why.
    NoPath(String),
}

/// What the crawl does in a cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Next {
    /// Walks this step and lands on these footholds (the cycle's frame, as
    /// [`Gait::set_footholds`] takes them).
    Walk {
        /// m.
        step_length: f64,
        /// [-1, 1].
        steering: f64,
        /// In [`Leg`] order.
        footholds: [[f64; 2]; 4],
    },
    /// No step is ready: stand, the plan is on its way.
    Wait,
    /// The goal is reached.
    Arrived,
    /// No path to the goal.
    NoPath,
}

/// A replan the walk asked for: from the frame a cycle begins in.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Ask {
    cycle: u64,
    start: Start,
}

/// How far the frame a cycle begins in may have moved since the plan was
/// anchored there for it to be walked as planned: m, rad.
const ANCHOR_HOLDS: [f64; 2] = [0.03, 0.1];

/// Whether `a` and `b` are the same frame within [`ANCHOR_HOLDS`].
fn near(a: &Pose2, b: &Pose2) -> bool {
    let yaw = (a.yaw - b.yaw + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
        - std::f64::consts::PI;
    (a.x - b.x).hypot(a.y - b.y) <= ANCHOR_HOLDS[0] && yaw.abs() <= ANCHOR_HOLDS[1]
}

/// What an update did.
#[derive(Clone, Debug, PartialEq)]
pub struct Replanned {
    /// Why: the walk asked, or the map changed under a footstep.
    pub why: &'static str,
    /// How long the plan took, s.
    pub seconds: f64,
    /// The plan's cycles, or why none.
    pub outcome: Result<usize, PlanError>,
}

/// A navigation to a goal.
#[derive(Clone, Debug)]
pub struct Navigator {
    planner: Arc<FootstepPlanner>,
    params: NavParams,
    goal: [f64; 2],
    /// The plan walked, in the estimate's world.
    plan: Option<Plan>,
    /// The walk's cycle the plan's first step is walked in.
    first_cycle: u64,
    /// The plan's steps before this one are handed to the gait.
    next: usize,
    asked: Option<Ask>,
    clearance: Option<Arc<Clearance>>,
    clearance_at_us: Option<u64>,
    status: Status,
    replans: u64,
    geometry: RobotGeometry,
}

impl Navigator {
    /// A navigation of `geometry`'s crawl to `goal` (the estimate's world x, y).
    pub fn new(
        geometry: RobotGeometry,
        goal: [f64; 2],
        params: NavParams,
    ) -> Result<Navigator, PlanError> {
        let planner = FootstepPlanner::new(geometry, params.planner)?;
        Navigator::with_planner(Arc::new(planner), goal, params)
    }

    /// A navigation to `goal` planned by `planner` (made for `params.planner`:
    /// making one takes a while, so one serves every navigation of a run).
    pub fn with_planner(
        planner: Arc<FootstepPlanner>,
        goal: [f64; 2],
        params: NavParams,
    ) -> Result<Navigator, PlanError> {
        if planner.params() != &params.planner {
            return Err(PlanError::Params(
                "the planner was made for other parameters".into(),
            ));
        }
        if !goal.iter().all(|v| v.is_finite()) {
            return Err(PlanError::Params(format!("a goal of {goal:?}: finite, m")));
        }
        if !(params.slack.is_finite() && (0.0..=0.05).contains(&params.slack)) {
            return Err(PlanError::Params("slack: in [0, 0.05] m".into()));
        }
        if !(params.clearance_hz.is_finite() && params.clearance_hz > 0.0) {
            return Err(PlanError::Params("clearance_hz: above 0".into()));
        }
        let geometry = planner.geometry();
        Ok(Navigator {
            planner,
            params,
            goal,
            plan: None,
            first_cycle: 0,
            next: 0,
            asked: None,
            clearance: None,
            clearance_at_us: None,
            status: Status::Planning,
            replans: 0,
            geometry,
        })
    }

    /// The goal.
    pub fn goal(&self) -> [f64; 2] {
        self.goal
    }

    /// Where it stands.
    pub fn status(&self) -> &Status {
        &self.status
    }

    /// The plan it walks, if any, and how many of its steps are handed over.
    pub fn plan(&self) -> Option<(&Plan, usize)> {
        self.plan.as_ref().map(|p| (p, self.next))
    }

    /// Plans made so far.
    pub fn replans(&self) -> u64 {
        self.replans
    }

    /// The footholds still to come, cycle by cycle (the feet in leg order),
    /// each as a pose on the ground facing the way its cycle heads, in `frame_id`
    /// at `micros`: what `/plan/footholds` records.
    pub fn footholds(
        &self,
        frame_id: &str,
        micros: u64,
    ) -> untether_recording::foxglove::PosesInFrame {
        use untether_recording::foxglove::{Pose, PosesInFrame, Time};
        let poses = self
            .plan
            .iter()
            .flat_map(|p| p.steps.iter().skip(self.next))
            .flat_map(|step| {
                let (s, c) = (step.start.yaw / 2.0).sin_cos();
                step.footholds
                    .map(|[x, y]| Pose::from_wxyz([x, y, 0.0], [c, 0.0, 0.0, s]))
            })
            .collect();
        PosesInFrame {
            timestamp: Time::from_micros(micros),
            frame_id: frame_id.into(),
            poses,
        }
    }

    /// How it navigates.
    pub fn params(&self) -> &NavParams {
        &self.params
    }

    /// The clearance it last planned on.
    pub fn clearance(&self) -> Option<&Clearance> {
        self.clearance.as_deref()
    }

    /// Plans again, at the camera's next frame, from where the walk's cycle
    /// `cycle` will begin (`frame`, the world pose of its gait frame), the cycle
    /// before walking `steering` and `step_length`: asked half a cycle ahead, so
    /// that the plan the cycle's step is taken from starts where the walk really
    /// is, whatever it drifted from the plan before.
    pub fn anchor(&mut self, cycle: u64, start: Start) {
        if matches!(self.status, Status::Planning | Status::Walking) {
            self.asked = Some(Ask { cycle, start });
        }
    }

    /// The step of the walk's cycle `cycle`, which begins at `frame` (the world
    /// pose of the gait frame then), the cycle before having walked `steering`
    /// and `step_length`.
    pub fn step_for(&mut self, cycle: u64, start: Start) -> Next {
        match &self.status {
            Status::Arrived => return Next::Arrived,
            Status::NoPath(_) => return Next::NoPath,
            Status::Planning | Status::Walking => {}
        }
        let frame = start.pose;
        let ask = Ask { cycle, start };
        let Some(plan) = &self.plan else {
            self.asked = Some(ask);
            return Next::Wait;
        };
        let index = cycle.checked_sub(self.first_cycle).map(|i| i as usize);
        match index {
            Some(i) if i < plan.steps.len() => {
                let step = plan.steps[i];
                // A plan anchored at this cycle's frame a moment ago is walked as
                // made: the frame's two predictions differ by the body's sway
                // more than by its drift.
                let anchored = (i == 0 && near(&step.start, &frame)).then_some(step.local);
                let placed = anchored.or_else(|| self.place(&step, &frame));
                let walkable = self
                    .planner
                    .walkable(&start, step.step_length, step.steering);
                match placed.filter(|_| walkable) {
                    Some(footholds) => {
                        self.next = i + 1;
                        self.status = Status::Walking;
                        Next::Walk {
                            step_length: step.step_length,
                            steering: step.steering,
                            footholds,
                        }
                    }
                    None => {
                        self.asked = Some(ask);
                        self.status = Status::Planning;
                        Next::Wait
                    }
                }
            }
            Some(i) if i == plan.steps.len() && self.next == i => {
                self.status = Status::Arrived;
                Next::Arrived
            }
            _ => {
                self.asked = Some(ask);
                self.status = Status::Planning;
                Next::Wait
            }
        }
    }

    /// `step`'s footholds in `frame`, if the crawl can land on each there.
    fn place(&self, step: &super::Step, frame: &Pose2) -> Option<[[f64; 2]; 4]> {
        let params = step.params(&self.params.planner.gait);
        let gait = Gait::new(GaitKind::Crawl, params, self.geometry, Instant::ZERO).ok()?;
        let landings = gait.landings();
        let mut local = [[0.0; 2]; 4];
        for leg in Leg::ALL {
            let l = frame.local(step.footholds[leg.index()]);
            let [lx, ly] = landings[leg.index()];
            let slack = self.params.slack;
            if (l[0] - lx).abs() > FOOTHOLD_SHIFT[0] + slack
                || (l[1] - ly).abs() > FOOTHOLD_SHIFT[1] + slack
                || gait.foothold_reachable(leg, l).is_err()
            {
                return None;
            }
            local[leg.index()] = l;
        }
        Some(local)
    }

    /// The camera's map has taken a frame exposed at `now_us`: the clearance is
    /// made again (at most [`NavParams::clearance_hz`] a second), and the plan
    /// again if the walk asked or a footstep to come now lands on an obstacle.
    /// [`Navigator::clearance_due`], [`Navigator::replan_job`],
    /// [`Replan::plan`] and [`Navigator::replanned`] in turn, for a caller who
    /// holds the navigator the whole time.
    pub fn update(&mut self, map: &GroundMap, now_us: u64) -> Option<Replanned> {
        let fresh = self
            .clearance_due(now_us)
            .then(|| Clearance::from_map(map, &self.params.clearance));
        let job = self.replan_job(fresh, now_us)?;
        let planned = job.plan();
        Some(self.replanned(job, planned))
    }

    /// Whether the clearance is due to be made again from the map at `now_us`.
    pub fn clearance_due(&self, now_us: u64) -> bool {
        let every_us = (1e6 / self.params.clearance_hz) as u64;
        self.clearance.is_none()
            || self
                .clearance_at_us
                .is_none_or(|at| now_us >= at.saturating_add(every_us))
    }

    /// The map's `fresh` clearance (made at `now_us`, when due) taken in, and the
    /// plan to make again, if the walk asked or the map changed under a
    /// footstep to come: made by [`Replan::plan`] without the navigator, which
    /// the walk goes on taking steps from meanwhile.
    pub fn replan_job(&mut self, fresh: Option<Clearance>, now_us: u64) -> Option<Replan> {
        if let Some(c) = fresh {
            self.clearance = Some(Arc::new(c));
            self.clearance_at_us = Some(now_us);
        }
        if matches!(self.status, Status::Arrived | Status::NoPath(_)) {
            return None;
        }
        let clearance = Arc::clone(self.clearance.as_ref()?);
        let (ask, why) = match (self.asked.take(), &self.plan) {
            (Some(ask), _) => (ask, "the walk asked"),
            (None, Some(plan)) => {
                let broken = self.planner.retest(plan, self.next, &clearance)?;
                // From the first step not yet handed over (the one that broke, or
                // an earlier one).
                let from = self.next.min(broken);
                (
                    Ask {
                        cycle: self.first_cycle + from as u64,
                        start: plan.start_of(from),
                    },
                    "the map changed under a footstep",
                )
            }
            (None, None) => return None,
        };
        Some(Replan {
            ask,
            why,
            planner: Arc::clone(&self.planner),
            clearance,
            goal: self.goal,
        })
    }

    /// `job`'s plan taken in: walked from its first cycle on (less the cycles
    /// the walk took from the plan before while it was made), or, without one,
    /// the navigation has no path.
    pub fn replanned(&mut self, job: Replan, planned: Planned) -> Replanned {
        self.replans += 1;
        let outcome = match planned.plan {
            Ok(plan) => {
                let cycles = plan.steps.len();
                let handed = self.first_cycle + self.next as u64;
                self.next = handed.saturating_sub(job.ask.cycle) as usize;
                self.first_cycle = job.ask.cycle;
                self.plan = Some(plan);
                Ok(cycles)
            }
            Err(e) => {
                self.plan = None;
                self.status = Status::NoPath(e.to_string());
                Err(e)
            }
        };
        Replanned {
            why: job.why,
            seconds: planned.seconds,
            outcome,
        }
    }
}

/// A plan to make again ([`Navigator::replan_job`]): what it starts from and
/// plans on.
#[derive(Debug)]
pub struct Replan {
    ask: Ask,
    why: &'static str,
    planner: Arc<FootstepPlanner>,
    clearance: Arc<Clearance>,
    goal: [f64; 2],
}

/// What [`Replan::plan`] made, and how long it took.
#[derive(Debug)]
pub struct Planned {
    plan: Result<Plan, PlanError>,
    seconds: f64,
}

impl Replan {
    /// Plans.
    pub fn plan(&self) -> Planned {
        let started = std::time::Instant::now();
        let plan = self
            .planner
            .plan(&self.ask.start, self.goal, &self.clearance);
        Planned {
            plan,
            seconds: started.elapsed().as_secs_f64(),
        }
    }
}

#[cfg(test)]
mod tests {
    use untether_core::gait::{GaitParams, cycle_motion};
    use untether_core::kinematics::LITTLEDOG;

    use super::*;
    use crate::mapping::{Grid, MapParams, Overhead, Seen};

    fn grid() -> Grid {
        Grid::new([-0.3, -0.6], 0.02, 120, 60).unwrap()
    }

    /// A map that has seen the whole grid, red where `patch` says.
    fn map(patch: impl Fn([f64; 2]) -> bool, at_us: u64) -> GroundMap {
        let g = grid();
        let mut m = GroundMap::new(g, MapParams::default());
        m.blend(
            &Overhead {
                grid: g,
                cells: (0..g.rows())
                    .flat_map(|r| (0..g.columns()).map(move |c| (c, r)))
                    .map(|(c, r)| {
                        Some(Seen {
                            rgb: if patch(g.centre(c, r)) {
                                [200.0, 30.0, 30.0]
                            } else {
                                [120.0, 120.0, 116.0]
                            },
                            footprint: 0.01,
                        })
                    })
                    .collect(),
            },
            at_us,
        );
        m
    }

    const START: Pose2 = Pose2 {
        x: 0.0,
        y: 0.0,
        yaw: 0.0,
    };

    /// Walks the navigator's plan as an ideal crawl would (each cycle's frame
    /// where the plan says, or `drift` off it), for at most `cycles`; the
    /// footholds handed over, and how it ended.
    fn walk(nav: &mut Navigator, m: &GroundMap, cycles: u64) -> (Vec<[[f64; 2]; 4]>, Next) {
        let mut start = Start::standing(START, 0.08);
        let mut landed = Vec::new();
        for cycle in 0..cycles {
            let mut next = nav.step_for(cycle, start);
            if next == Next::Wait {
                nav.update(m, cycle * 2_400_000);
                next = nav.step_for(cycle, start);
            }
            match next {
                Next::Walk {
                    step_length,
                    steering: s,
                    footholds,
                } => {
                    let world = footholds.map(|f| start.pose.apply(f));
                    landed.push(world);
                    let params = GaitParams {
                        step_length,
                        steering: s,
                        ..GaitParams::CRAWL
                    };
                    let pose = start.pose.then(cycle_motion(&params));
                    start = Start {
                        pose,
                        steering: s,
                        step_length,
                        feet: Some(world.map(|f| pose.local(f))),
                    };
                }
                other => return (landed, other),
            }
        }
        (landed, Next::Wait)
    }

    #[test]
    fn it_walks_around_a_patch_to_the_goal_and_says_it_arrived() {
        let patch = |p: [f64; 2]| (0.5..0.8).contains(&p[0]) && (-0.2..0.1).contains(&p[1]);
        let m = map(patch, 0);
        let mut nav = Navigator::new(LITTLEDOG, [1.6, 0.0], NavParams::default()).unwrap();
        assert_eq!(
            nav.step_for(0, Start::standing(START, 0.08)),
            Next::Wait,
            "no plan yet"
        );
        let (landed, end) = walk(&mut nav, &m, 60);
        assert_eq!(end, Next::Arrived);
        assert_eq!(nav.status(), &Status::Arrived);
        for feet in &landed {
            for f in feet {
                assert!(!patch(*f), "a foothold {f:?} on the patch");
            }
        }
        assert!(landed.len() >= 19, "{}", landed.len());
    }

    #[test]
    fn a_patch_seen_under_a_footstep_to_come_makes_it_plan_again() {
        let mut nav = Navigator::new(LITTLEDOG, [1.6, 0.0], NavParams::default()).unwrap();
        let empty = map(|_| false, 0);
        nav.step_for(0, Start::standing(START, 0.08));
        let first = nav.update(&empty, 0).unwrap();
        assert_eq!(first.why, "the walk asked");
        assert_eq!(first.outcome, Ok(20));
        // Straight ahead, nothing to retest on the same map.
        assert_eq!(nav.update(&empty, 100_000), None);
        let seen = map(
            |p| (0.7..0.9).contains(&p[0]) && (-0.15..0.15).contains(&p[1]),
            1_000_000,
        );
        let again = nav.update(&seen, 1_000_000).unwrap();
        assert_eq!(again.why, "the map changed under a footstep");
        assert!(again.outcome.is_ok());
        let (plan, _) = nav.plan().unwrap();
        assert!(plan.steps.iter().any(|s| s.steering != 0.0), "it turns now");
    }

    #[test]
    fn a_walk_off_its_plan_waits_for_a_new_one() {
        let mut nav = Navigator::new(LITTLEDOG, [1.6, 0.0], NavParams::default()).unwrap();
        let empty = map(|_| false, 0);
        nav.step_for(0, Start::standing(START, 0.08));
        nav.update(&empty, 0);
        assert!(matches!(
            nav.step_for(0, Start::standing(START, 0.08)),
            Next::Walk { .. }
        ));
        // The second cycle begins 3 cm left of where the plan has it.
        let drifted = Pose2 {
            x: 0.08,
            y: 0.03,
            yaw: 0.0,
        };
        assert_eq!(nav.step_for(1, Start::standing(drifted, 0.08)), Next::Wait);
        let r = nav.update(&empty, 10_000).unwrap();
        assert_eq!(r.why, "the walk asked");
        let Next::Walk { footholds, .. } = nav.step_for(1, Start::standing(drifted, 0.08)) else {
            panic!("a step from where it is");
        };
        let gait = Gait::new(GaitKind::Crawl, GaitParams::CRAWL, LITTLEDOG, Instant::ZERO).unwrap();
        for (f, l) in footholds.iter().zip(gait.landings()) {
            assert!((f[0] - l[0]).abs() <= 0.01 + 1e-9 && (f[1] - l[1]).abs() <= 0.005 + 1e-9);
        }
    }

    #[test]
    fn no_path_is_said_and_kept() {
        let wall = |p: [f64; 2]| (0.6..0.9).contains(&p[0]);
        let m = map(wall, 0);
        let mut nav = Navigator::new(LITTLEDOG, [1.6, 0.0], NavParams::default()).unwrap();
        let (landed, end) = walk(&mut nav, &m, 10);
        assert!(landed.is_empty());
        assert_eq!(end, Next::NoPath);
        assert!(matches!(nav.status(), Status::NoPath(why) if why.contains("no path")));
        assert_eq!(nav.step_for(0, Start::standing(START, 0.08)), Next::NoPath);
    }

    /// A plan made without the navigator while the walk takes a step from the
    /// plan before is walked from the cycle after that step.
    #[test]
    fn a_plan_made_while_the_walk_steps_on_goes_on_from_the_next_cycle() {
        let mut nav = Navigator::new(LITTLEDOG, [1.6, 0.0], NavParams::default()).unwrap();
        let empty = map(|_| false, 0);
        nav.step_for(0, Start::standing(START, 0.08));
        nav.update(&empty, 0).unwrap();
        // The walk asks again for cycle 0; the plan is made while it takes it.
        nav.anchor(0, Start::standing(START, 0.08));
        let job = nav.replan_job(None, 10_000).unwrap();
        let Next::Walk { .. } = nav.step_for(0, Start::standing(START, 0.08)) else {
            panic!("the plan before hands its step");
        };
        let planned = job.plan();
        assert_eq!(nav.replanned(job, planned).outcome, Ok(20));
        let (plan, next) = nav.plan().unwrap();
        assert_eq!(next, 1, "cycle 0 was walked");
        let second = plan.steps[1].start;
        let Next::Walk { .. } = nav.step_for(1, Start::standing(second, 0.08)) else {
            panic!("cycle 1 from the new plan");
        };
    }
}
