//! The crawl's footstep planner: A* over sequences of crawl cycles, each cycle a
//! step length and a steering the gait walks (so every body motion planned is one
//! the gait makes, its steering changed no faster than the gait allows) with the
//! four footholds it lands on.
//!
//! A cycle's footholds are the gait's own landings ([`Gait::landings`]) carried
//! to the world by the pose of the cycle's frame; one that is not clear of the
//! obstacles by the foot's radius ([`Clearance`]) moves to the nearest clear
//! point within [`FOOTHOLD_SHIFT`] of it that the leg reaches through its stance
//! ([`Gait::foothold_reachable`], checked once for every candidate when the
//! planner is made), or the cycle is refused. Footholds must lie on the map.
//!
//! A cycle costs one, plus a price for turning, for changing the steering, for
//! each foothold moved and for each that lands near an obstacle, so that the plan
//! prefers straight, even steps with room to spare (a turn on the spot, a cycle
//! without a step, gets the robot out of a corner); the
//! heuristic is the straight-line distance to the goal over the longest step,
//! weighted (the search is then within that factor of the cheapest plan, as in
//! ARA*'s first pass) or, where the map's obstacles stand between, the body's
//! way around them ([`Guide`]). States are told apart by where the cycle begins
//! (4 cm, 10°), its steering and its step: a state reached again costs more and
//! is dropped. When the search runs long, or the guide finds no way, the planner
//! asks whether each foot can reach the goal at all ([`foot_reaches`]): if one
//! cannot, no plan exists ([`PlanError::NoPath`]); if the search then runs out
//! of its budget, it says it gave up ([`PlanError::GaveUp`]).

use std::collections::{BinaryHeap, HashSet};

use untether_core::gait::{
    FOOTHOLD_SHIFT, Gait, GaitKind, GaitParams, MAX_STEERING_CHANGE, cycle_motion,
};
use untether_core::kinematics::{Leg, RobotGeometry};
use untether_core::time::Instant;

use super::MinFirst;
use super::clearance::Clearance;
use super::guide::{Guide, foot_reaches};

/// A pose on the ground: where a crawl cycle's frame (the body frame before the
/// crawl's body shift) is as the cycle begins, world x, y and yaw.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose2 {
    /// m.
    pub x: f64,
    /// m.
    pub y: f64,
    /// rad.
    pub yaw: f64,
}

impl Pose2 {
    /// `p` in this pose's frame, in the world.
    pub fn apply(&self, p: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.yaw.sin_cos();
        [self.x + c * p[0] - s * p[1], self.y + s * p[0] + c * p[1]]
    }

    /// This pose moved by `motion` (`[x, y, yaw]` in its own frame).
    pub fn then(&self, motion: [f64; 3]) -> Pose2 {
        let [x, y] = self.apply([motion[0], motion[1]]);
        Pose2 {
            x,
            y,
            yaw: self.yaw + motion[2],
        }
    }

    fn distance(&self, to: [f64; 2]) -> f64 {
        (self.x - to[0]).hypot(self.y - to[1])
    }
}

/// How the planner searches and what it prefers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlannerParams {
    /// The crawl walked: its step length is the longest step, its steering range
    /// the sharpest turn.
    pub gait: GaitParams,
    /// How close to the goal a cycle must end, m.
    pub goal_tolerance: f64,
    /// The price of a cycle at full steering, in cycles.
    pub turn_cost: f64,
    /// The price of a full change of steering between cycles, in cycles.
    pub change_cost: f64,
    /// The price of a foothold moved the whole of [`FOOTHOLD_SHIFT`], in cycles.
    pub shift_cost: f64,
    /// The price of a foothold right at its clearance, falling to none
    /// [`NEAR`] further from the obstacles, in cycles.
    pub near_cost: f64,
    /// The heuristic's weight, ≥ 1: 1 is A* (the cheapest plan), more finds one
    /// sooner that costs at most that many times as much.
    pub heuristic_weight: f64,
    /// The most states the search expands before it gives up.
    pub max_expansions: usize,
}

impl Default for PlannerParams {
    fn default() -> Self {
        PlannerParams {
            gait: GaitParams::CRAWL,
            goal_tolerance: 0.03,
            turn_cost: 0.3,
            change_cost: 0.3,
            shift_cost: 0.3,
            near_cost: 0.15,
            heuristic_weight: 2.0,
            max_expansions: 200_000,
        }
    }
}

/// One crawl cycle of a plan.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Step {
    /// Where the cycle's frame is as it begins.
    pub start: Pose2,
    /// Its step length, m.
    pub step_length: f64,
    /// Its steering, [-1, 1].
    pub steering: f64,
    /// Where each foot lands, world x, y, in [`Leg`] order.
    pub footholds: [[f64; 2]; 4],
    /// Where each foot lands in the cycle's frame as it begins (what
    /// [`Gait::set_footholds`] takes).
    pub local: [[f64; 2]; 4],
}

impl Step {
    /// The gait parameters the cycle walks with.
    pub fn params(&self, gait: &GaitParams) -> GaitParams {
        GaitParams {
            step_length: self.step_length,
            steering: self.steering,
            ..*gait
        }
    }
}

/// A plan: the cycles from the start to the goal.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// The cycles, in order.
    pub steps: Vec<Step>,
    /// Where the last cycle ends.
    pub end: Pose2,
    /// The goal planned for.
    pub goal: [f64; 2],
    /// States the search expanded.
    pub expansions: usize,
}

/// Why no plan.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// No sequence of the crawl's cycles reaches the goal: a foot cannot reach
    /// it on clear footholds, or every state the footholds allow was searched.
    #[error("no path to the goal ({expansions} states searched)")]
    NoPath {
        /// States expanded.
        expansions: usize,
    },
    /// The search gave up before it found one.
    #[error("no path found in {expansions} states (the most the planner searches)")]
    GaveUp {
        /// States expanded.
        expansions: usize,
    },
    /// A parameter the planner cannot plan with.
    #[error("planner: {0}")]
    Params(String),
}

/// One kind of cycle: a step length and a steering, with what the gait makes of
/// them.
#[derive(Clone, Debug)]
struct Action {
    step: usize,
    steering: usize,
    params: GaitParams,
    motion: [f64; 3],
    landings: [[f64; 2]; 4],
    /// Per leg, the moves of its landing it reaches through its stance, the
    /// smallest first, with their prices.
    shifts: [Vec<([f64; 2], f64)>; 4],
}

/// A cycle's footholds in the world and in its own frame, and their price.
type Landed = ([[f64; 2]; 4], [[f64; 2]; 4], f64);

/// How far past its clearance a foothold is free of [`PlannerParams::near_cost`], m.
pub const NEAR: f64 = 0.03;

/// The steerings a plan uses.
const STEERINGS: [f64; 5] = [-1.0, -0.5, 0.0, 0.5, 1.0];
/// The step lengths, as shares of the gait's (none: a turn on the spot).
const STEPS: [f64; 3] = [1.0, 0.5, 0.0];
/// How far the guide lets a foot stand from its home, m: half a step and a
/// foothold's move.
const GUIDE_SLACK: f64 = 0.02;
/// The states searched before the planner asks whether any plan can exist (a
/// few milliseconds' proof, [`FootstepPlanner::feet_reach`], that most searches
/// finish without).
const PROOF_AFTER: usize = 5_000;
/// State bins: position, m; yaw, rad.
const BIN: f64 = 0.04;
const YAW_BIN: f64 = 10.0 * std::f64::consts::PI / 180.0;

/// The footstep planner for a robot.
#[derive(Clone, Debug)]
pub struct FootstepPlanner {
    params: PlannerParams,
    foot_radius: f64,
    /// The feet's homes, body frame x, y.
    homes: [[f64; 2]; 4],
    actions: Vec<Action>,
}

/// A searched state.
#[derive(Clone, Copy, Debug)]
struct Node {
    pose: Pose2,
    step: usize,
    steering: usize,
    cost: f64,
    parent: Option<usize>,
    footholds: [[f64; 2]; 4],
    local: [[f64; 2]; 4],
}

impl FootstepPlanner {
    /// A planner for `geometry`'s crawl.
    pub fn new(geometry: RobotGeometry, params: PlannerParams) -> Result<Self, PlanError> {
        let bad = |what: &str| Err(PlanError::Params(what.to_string()));
        if !(params.heuristic_weight.is_finite() && params.heuristic_weight >= 1.0) {
            return bad("heuristic_weight is at least 1");
        }
        if !(params.goal_tolerance.is_finite() && params.goal_tolerance > 0.0) {
            return bad("goal_tolerance is a length above 0");
        }
        for (name, v) in [
            ("turn_cost", params.turn_cost),
            ("change_cost", params.change_cost),
            ("shift_cost", params.shift_cost),
            ("near_cost", params.near_cost),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(&format!("{name} is at least 0"));
            }
        }
        if params.gait.step_length <= 0.0 {
            return bad("the gait's step length is above 0");
        }
        let [dx, dy] = FOOTHOLD_SHIFT;
        let mut moves: Vec<[f64; 2]> = [-1.0, -0.5, 0.0, 0.5, 1.0]
            .into_iter()
            .flat_map(|a| [-1.0, 0.0, 1.0].map(|b| [a * dx, b * dy]))
            .collect();
        let size = |m: &[f64; 2]| (m[0] / dx).hypot(if dy > 0.0 { m[1] / dy } else { 0.0 });
        moves.sort_by(|a, b| size(a).total_cmp(&size(b)));
        moves.dedup();
        let homes = Gait::new(GaitKind::Crawl, params.gait, geometry, Instant::ZERO)
            .map_err(|e| PlanError::Params(format!("the crawl: {e:?}")))?;
        let homes = Leg::ALL.map(|leg| {
            let h = homes.home(leg);
            [h.x, h.y]
        });
        let mut actions = Vec::new();
        for (step, share) in STEPS.iter().enumerate() {
            for (steering, s) in STEERINGS.iter().enumerate() {
                if *share == 0.0 && *s == 0.0 {
                    // A cycle that goes nowhere.
                    continue;
                }
                let p = GaitParams {
                    step_length: params.gait.step_length * share,
                    steering: *s,
                    ..params.gait
                };
                let gait = Gait::new(GaitKind::Crawl, p, geometry, Instant::ZERO)
                    .map_err(|e| PlanError::Params(format!("the crawl: {e:?}")))?;
                let landings = gait.landings();
                let shifts = Leg::ALL.map(|leg| {
                    let at = landings[leg.index()];
                    moves
                        .iter()
                        .filter(|m| {
                            gait.foothold_reachable(leg, [at[0] + m[0], at[1] + m[1]])
                                .is_ok()
                        })
                        .map(|m| (*m, params.shift_cost * size(m) / 2f64.sqrt()))
                        .collect()
                });
                actions.push(Action {
                    step,
                    steering,
                    params: p,
                    motion: cycle_motion(&p),
                    landings,
                    shifts,
                });
            }
        }
        Ok(FootstepPlanner {
            params,
            foot_radius: geometry.foot_radius,
            homes,
            actions,
        })
    }

    /// Its parameters.
    pub fn params(&self) -> &PlannerParams {
        &self.params
    }

    /// Whether a foot may land at `point`: on the map and the foot's radius
    /// clear of every grown obstacle.
    pub fn clear(&self, clearance: &Clearance, point: [f64; 2]) -> bool {
        let g = clearance.grid();
        let [x0, y0] = g.centre(0, 0);
        let half = g.cell() / 2.0;
        let (x1, y1) = (
            x0 - half + g.columns() as f64 * g.cell(),
            y0 - half + g.rows() as f64 * g.cell(),
        );
        let r = self.foot_radius;
        point[0] >= x0 - half + r
            && point[0] <= x1 - r
            && point[1] >= y0 - half + r
            && point[1] <= y1 - r
            && clearance.clear_by(point, r)
    }

    /// A cycle of `action` from `pose`: its footholds (world, and in the cycle's
    /// frame) and their price, if every foot finds one clear.
    fn footholds(&self, action: &Action, pose: &Pose2, clearance: &Clearance) -> Option<Landed> {
        let mut world = [[0.0; 2]; 4];
        let mut local = [[0.0; 2]; 4];
        let mut price = 0.0;
        for leg in 0..4 {
            let at = action.landings[leg];
            let (m, cost) = action.shifts[leg]
                .iter()
                .find(|(m, _)| self.clear(clearance, pose.apply([at[0] + m[0], at[1] + m[1]])))?;
            local[leg] = [at[0] + m[0], at[1] + m[1]];
            world[leg] = pose.apply(local[leg]);
            // A foothold near an obstacle costs more: the walk drifts from its plan.
            let spare = clearance.near(world[leg]) - self.foot_radius;
            price += cost + self.params.near_cost * (1.0 - spare / NEAR).clamp(0.0, 1.0);
        }
        Some((world, local, price))
    }

    /// Plans from the cycle that begins at `start`, the cycle before it walked with
    /// `steering` and `step_length` (the gait's rate limit on steering holds from
    /// there), to within the goal tolerance of `goal`.
    pub fn plan(
        &self,
        start: Pose2,
        steering: f64,
        step_length: f64,
        goal: [f64; 2],
        clearance: &Clearance,
    ) -> Result<Plan, PlanError> {
        let p = &self.params;
        let longest = p.gait.step_length;
        let nearest = |values: &[f64], v: f64| {
            (0..values.len())
                .min_by(|a, b| (values[*a] - v).abs().total_cmp(&(values[*b] - v).abs()))
                .unwrap_or(0)
        };
        let first = Node {
            pose: start,
            step: nearest(&STEPS.map(|s| s * longest), step_length),
            steering: nearest(&STEERINGS, steering),
            cost: 0.0,
            parent: None,
            footholds: [[0.0; 2]; 4],
            local: [[0.0; 2]; 4],
        };
        let guide = Guide::new(
            clearance,
            &self.homes,
            self.foot_radius,
            GUIDE_SLACK,
            goal,
            [start.x, start.y],
        );
        if guide.to_goal([start.x, start.y]).is_none() && !self.feet_reach(&start, goal, clearance)
        {
            return Err(PlanError::NoPath { expansions: 0 });
        }
        let heuristic = |pose: &Pose2| {
            let way = guide
                .to_goal([pose.x, pose.y])
                .unwrap_or_else(|| pose.distance(goal));
            p.heuristic_weight * (way - p.goal_tolerance).max(0.0) / longest
        };
        let mut nodes = vec![first];
        let mut open = BinaryHeap::new();
        open.push(MinFirst(heuristic(&start), 0));
        let mut closed = HashSet::new();
        let mut expansions = 0;
        while let Some(MinFirst(_, index)) = open.pop() {
            let node = nodes[index];
            if !closed.insert(key(&node)) {
                continue;
            }
            if node.pose.distance(goal) <= p.goal_tolerance {
                return Ok(self.unwind(&nodes, index, goal, expansions));
            }
            if expansions >= p.max_expansions {
                break;
            }
            if expansions == PROOF_AFTER && !self.feet_reach(&start, goal, clearance) {
                return Err(PlanError::NoPath { expansions });
            }
            expansions += 1;
            for action in &self.actions {
                let change = STEERINGS[action.steering] - STEERINGS[node.steering];
                let longer = STEPS[action.step] > STEPS[node.step];
                if change.abs() > MAX_STEERING_CHANGE[usize::from(longer)] + 1e-9 {
                    continue;
                }
                let Some((footholds, local, shifted)) =
                    self.footholds(action, &node.pose, clearance)
                else {
                    continue;
                };
                let pose = node.pose.then(action.motion);
                let cost = node.cost
                    + 1.0
                    + p.turn_cost * action.params.steering.abs()
                    + p.change_cost * change.abs()
                    + shifted;
                let next = Node {
                    pose,
                    step: action.step,
                    steering: action.steering,
                    cost,
                    parent: Some(index),
                    footholds,
                    local,
                };
                if closed.contains(&key(&next)) {
                    continue;
                }
                nodes.push(next);
                open.push(MinFirst(cost + heuristic(&pose), nodes.len() - 1));
            }
        }
        // Out of states, or out of budget where a foot could still get there.
        if expansions < p.max_expansions || !self.feet_reach(&start, goal, clearance) {
            Err(PlanError::NoPath { expansions })
        } else {
            Err(PlanError::GaveUp { expansions })
        }
    }

    /// Whether every foot, from its home at `start`, can reach the ring around
    /// `goal` where it stands when the body is there, on clear footholds no
    /// further apart than a cycle carries a foot ([`foot_reaches`]): if one
    /// cannot, no plan exists.
    fn feet_reach(&self, start: &Pose2, goal: [f64; 2], clearance: &Clearance) -> bool {
        let g = &self.params.gait;
        let shift = FOOTHOLD_SHIFT[0].hypot(FOOTHOLD_SHIFT[1]);
        self.homes.iter().all(|home| {
            let out = home[0].hypot(home[1]);
            let reach = g.step_length + g.max_turn * (out + g.step_length) + 2.0 * shift;
            let ring = out + g.step_length / 2.0 + shift + self.params.goal_tolerance;
            foot_reaches(
                clearance,
                self.foot_radius,
                start.apply(*home),
                reach,
                goal,
                ring,
            )
        })
    }

    /// The plan that ends at `nodes[last]`.
    fn unwind(&self, nodes: &[Node], last: usize, goal: [f64; 2], expansions: usize) -> Plan {
        let mut steps = Vec::new();
        let mut at = last;
        while let Some(parent) = nodes[at].parent {
            let n = &nodes[at];
            steps.push(Step {
                start: nodes[parent].pose,
                step_length: STEPS[n.step] * self.params.gait.step_length,
                steering: STEERINGS[n.steering],
                footholds: n.footholds,
                local: n.local,
            });
            at = parent;
        }
        steps.reverse();
        Plan {
            steps,
            end: nodes[last].pose,
            goal,
            expansions,
        }
    }

    /// The first of `plan`'s steps from `from` with a foothold no longer clear in
    /// `clearance` (the map has changed under it), if any.
    pub fn retest(&self, plan: &Plan, from: usize, clearance: &Clearance) -> Option<usize> {
        (from..plan.steps.len()).find(|&i| {
            plan.steps[i]
                .footholds
                .iter()
                .any(|f| !self.clear(clearance, *f))
        })
    }
}

/// The bin a state falls in.
fn key(n: &Node) -> (i64, i64, i64, usize, usize) {
    let yaw = n.pose.yaw.rem_euclid(std::f64::consts::TAU);
    (
        (n.pose.x / BIN).round() as i64,
        (n.pose.y / BIN).round() as i64,
        ((yaw / YAW_BIN).round() as i64) % ((std::f64::consts::TAU / YAW_BIN).round() as i64),
        n.step,
        n.steering,
    )
}

#[cfg(test)]
mod tests;
