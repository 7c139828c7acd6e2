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
//! A cycle follows another only if the feet the other landed can walk its
//! stance from where they stand ([`Gait::planted_reachable`]: a step lengthened
//! while turning carries a foot landed under the shorter one out of reach):
//! worked out when the planner is made for every kind of cycle, foothold move
//! and next cycle, and from the feet as they stand for a plan's first cycle.
//!
//! The cycles: a full or a half step, a turn on the spot (a cycle without a
//! step) and half a step back, each at five steerings. A cycle costs one, plus
//! a price for stepping back, for turning, for changing the steering, for each
//! foothold moved and for each that lands near an obstacle, so that the plan
//! prefers straight, even steps forward with room to spare (a turn on the spot
//! or a step back gets the robot out of a corner); the
//! heuristic is the straight-line distance to the goal over the longest step,
//! weighted (the search is then within that factor of the cheapest plan, as in
//! ARA*'s first pass) or, where the map's obstacles stand between, the body's
//! way around them ([`Guide`]). States are told apart by where the cycle begins
//! (4 cm, 10°) and its steering: a state that reaches a bin no
//! cheaper than one before it is dropped, as is one whose bin was expanded.
//! When the search runs long, or the guide finds no way, the planner asks
//! whether each foot can reach the goal at all ([`foot_reaches`]): if one
//! cannot, no plan exists ([`PlanError::NoPath`]); if the search then runs out
//! of its budget, it says it gave up ([`PlanError::GaveUp`]).
//!
//! One file over 600 lines: the search, its kinds of cycle and their tables are one algorithm (the pose types are `pose.rs`, the tests `tests.rs`).

use std::collections::hash_map::Entry;
use std::collections::{BinaryHeap, HashMap};
use std::hash::{BuildHasherDefault, Hasher};

use untether_core::gait::{
    FOOTHOLD_SHIFT, Gait, GaitKind, GaitParams, MAX_STEERING_CHANGE, cycle_motion,
};
use untether_core::kinematics::{Leg, RobotGeometry};
use untether_core::time::Instant;

use super::MinFirst;
use super::clearance::Clearance;
use super::guide::{Guide, foot_reaches};

mod pose;
use pose::Frame;
pub use pose::Pose2;

/// Where a plan starts: the cycle's frame as it begins, what the cycle before
/// walked, and where the feet stand then.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Start {
    /// The cycle's frame as it begins.
    pub pose: Pose2,
    /// The steering of the cycle before (the gait's rate limit holds from it).
    pub steering: f64,
    /// The step length of the cycle before, m.
    pub step_length: f64,
    /// Where each foot stands as the cycle begins, in its frame
    /// ([`Gait::planted_feet`]), in [`Leg`] order: the first cycle must be one
    /// they can walk ([`Gait::planted_reachable`]). `None`: a walk that begins
    /// with this cycle, its feet where its gait's steady walk has them.
    pub feet: Option<[[f64; 2]; 4]>,
}

impl Start {
    /// A walk that begins at `pose` from a standstill.
    pub fn standing(pose: Pose2, step_length: f64) -> Start {
        Start {
            pose,
            steering: 0.0,
            step_length,
            feet: None,
        }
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
    /// The price of a step back, in cycles.
    pub back_cost: f64,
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
            back_cost: 0.5,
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
    /// Where it starts.
    pub start: Start,
    /// The cycles, in order.
    pub steps: Vec<Step>,
    /// Where the last cycle ends.
    pub end: Pose2,
    /// The goal planned for.
    pub goal: [f64; 2],
    /// States the search expanded.
    pub expansions: usize,
}

impl Plan {
    /// Where its cycle `i` (< the cycles) starts: the plan's start, or after
    /// cycle `i − 1`, on the feet it landed.
    pub fn start_of(&self, i: usize) -> Start {
        let at = self.steps[i].start;
        match i.checked_sub(1).map(|b| &self.steps[b]) {
            Some(before) => Start {
                pose: at,
                steering: before.steering,
                step_length: before.step_length,
                feet: Some(before.footholds.map(|f| at.local(f))),
            },
            None => self.start,
        }
    }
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
    /// Per leg and move (as in `shifts`), the actions (a bit each, by index)
    /// whose stance the foot landed there walks the next cycle.
    follows: [Vec<u32>; 4],
    /// The gait of the cycle, made from a standstill.
    gait: Gait,
}

/// A cycle's footholds in the world and in its own frame, and their price.
type Landed = ([[f64; 2]; 4], [[f64; 2]; 4], f64, u32);

/// How far past its clearance a foothold is free of [`PlannerParams::near_cost`], m.
pub const NEAR: f64 = 0.03;

/// The steerings a plan uses.
const STEERINGS: [f64; 5] = [-1.0, -0.5, 0.0, 0.5, 1.0];
/// The step lengths, as shares of the gait's (none: a turn on the spot; less
/// than none: a step back).
const STEPS: [f64; 4] = [1.0, 0.5, 0.0, -0.5];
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
    geometry: RobotGeometry,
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
    /// The actions the cycle after this one may walk (a bit each).
    follows: u32,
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
            ("back_cost", params.back_cost),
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
                    follows: Default::default(),
                    gait,
                });
            }
        }
        // Which cycle may follow which: a foot landed under one cycle is carried
        // into the next one's stance from where it stands.
        if actions.len() > 32 {
            return bad("at most 32 kinds of cycle");
        }
        let follows: Vec<[Vec<u32>; 4]> = actions
            .iter()
            .map(|a| {
                let end = Pose2::ORIGIN.then(a.motion);
                Leg::ALL.map(|leg| {
                    let at = a.landings[leg.index()];
                    a.shifts[leg.index()]
                        .iter()
                        .map(|(m, _)| {
                            let planted = end.local([at[0] + m[0], at[1] + m[1]]);
                            walkable(&actions, |b| b.gait.planted_reachable(leg, planted).is_ok())
                        })
                        .collect()
                })
            })
            .collect();
        for (a, f) in actions.iter_mut().zip(follows) {
            a.follows = f;
        }
        Ok(FootstepPlanner {
            params,
            geometry,
            foot_radius: geometry.foot_radius,
            homes,
            actions,
        })
    }

    /// Its parameters.
    pub fn params(&self) -> &PlannerParams {
        &self.params
    }

    /// The robot it plans for.
    pub fn geometry(&self) -> RobotGeometry {
        self.geometry
    }

    /// Whether a foot may land at `point`: on the map and the foot's radius
    /// clear of every grown obstacle.
    pub fn clear(&self, clearance: &Clearance, point: [f64; 2]) -> bool {
        self.room(clearance, point).is_some()
    }

    /// [`FootstepPlanner::clear`], with how far the foothold's cell centre is
    /// from the obstacles ([`Clearance::room`]).
    fn room(&self, clearance: &Clearance, point: [f64; 2]) -> Option<f64> {
        let g = clearance.grid();
        let [x0, y0] = g.centre(0, 0);
        let half = g.cell() / 2.0;
        let (x1, y1) = (
            x0 - half + g.columns() as f64 * g.cell(),
            y0 - half + g.rows() as f64 * g.cell(),
        );
        let r = self.foot_radius;
        let on = point[0] >= x0 - half + r
            && point[0] <= x1 - r
            && point[1] >= y0 - half + r
            && point[1] <= y1 - r;
        if on { clearance.room(point, r) } else { None }
    }

    /// A cycle of `action` from `pose`: its footholds (world, and in the cycle's
    /// frame), their price and the cycles that may follow, if every foot finds
    /// one clear.
    fn footholds(&self, action: &Action, pose: &Frame, clearance: &Clearance) -> Option<Landed> {
        let mut world = [[0.0; 2]; 4];
        let mut local = [[0.0; 2]; 4];
        let mut price = 0.0;
        let mut follows = u32::MAX;
        for leg in 0..4 {
            let at = action.landings[leg];
            let (k, (m, cost), room) =
                action.shifts[leg]
                    .iter()
                    .enumerate()
                    .find_map(|(k, shift @ (m, _))| {
                        let room =
                            self.room(clearance, pose.apply([at[0] + m[0], at[1] + m[1]]))?;
                        Some((k, shift, room))
                    })?;
            follows &= action.follows[leg][k];
            local[leg] = [at[0] + m[0], at[1] + m[1]];
            world[leg] = pose.apply(local[leg]);
            // A foothold near an obstacle costs more: the walk drifts from its plan.
            let spare = room - self.foot_radius;
            price += cost + self.params.near_cost * (1.0 - spare / NEAR).clamp(0.0, 1.0);
        }
        Some((world, local, price, follows))
    }

    /// Plans from `from` to within the goal tolerance of `goal`.
    pub fn plan(
        &self,
        from: &Start,
        goal: [f64; 2],
        clearance: &Clearance,
    ) -> Result<Plan, PlanError> {
        let start = from.pose;
        let p = &self.params;
        let longest = p.gait.step_length;
        let nearest = |values: &[f64], v: f64| {
            (0..values.len())
                .min_by(|a, b| (values[*a] - v).abs().total_cmp(&(values[*b] - v).abs()))
                .unwrap_or(0)
        };
        let first = Node {
            pose: start,
            step: nearest(&STEPS.map(|s| s * longest), from.step_length),
            steering: nearest(&STEERINGS, from.steering),
            follows: self.first_follows(from),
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
        // Per bin, the least cost a state reached it at, or −∞ once expanded: a
        // state no cheaper than its bin's is neither queued nor expanded.
        let mut best: HashMap<u64, f64, BuildHasherDefault<Mix>> = HashMap::default();
        best.insert(key(&first), 0.0);
        let mut expansions = 0;
        while let Some(MinFirst(_, index)) = open.pop() {
            let node = nodes[index];
            match best.get_mut(&key(&node)) {
                Some(least) if node.cost <= *least => *least = f64::NEG_INFINITY,
                _ => continue,
            }
            if node.pose.distance(goal) <= p.goal_tolerance {
                return Ok(self.unwind(from, &nodes, index, goal, expansions));
            }
            if expansions >= p.max_expansions {
                break;
            }
            if expansions == PROOF_AFTER && !self.feet_reach(&start, goal, clearance) {
                return Err(PlanError::NoPath { expansions });
            }
            expansions += 1;
            let frame = node.pose.frame();
            for (a, action) in self.actions.iter().enumerate() {
                if node.follows & (1 << a) == 0 {
                    continue;
                }
                let change = STEERINGS[action.steering] - STEERINGS[node.steering];
                let longer = STEPS[action.step].abs() > STEPS[node.step].abs();
                if change.abs() > MAX_STEERING_CHANGE[usize::from(longer)] + 1e-9 {
                    continue;
                }
                let Some((footholds, local, shifted, follows)) =
                    self.footholds(action, &frame, clearance)
                else {
                    continue;
                };
                let pose = frame.then(action.motion);
                let back = if STEPS[action.step] < 0.0 {
                    p.back_cost
                } else {
                    0.0
                };
                let cost = node.cost
                    + 1.0
                    + back
                    + p.turn_cost * action.params.steering.abs()
                    + p.change_cost * change.abs()
                    + shifted;
                let next = Node {
                    pose,
                    step: action.step,
                    steering: action.steering,
                    follows,
                    cost,
                    parent: Some(index),
                    footholds,
                    local,
                };
                match best.entry(key(&next)) {
                    Entry::Occupied(o) if *o.get() <= cost => continue,
                    Entry::Occupied(mut o) => *o.get_mut() = cost,
                    Entry::Vacant(v) => {
                        v.insert(cost);
                    }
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

    /// The cycles (a bit each) the feet as `from` has them can walk: from the
    /// table when they stand where a cycle of the planner's landed them, else
    /// asked of the gait; every one for a walk that begins with the cycle.
    fn first_follows(&self, from: &Start) -> u32 {
        let Some(feet) = &from.feet else {
            return u32::MAX;
        };
        self.known_follows(from, feet).unwrap_or_else(|| {
            walkable(&self.actions, |b| {
                Leg::ALL
                    .iter()
                    .all(|leg| b.gait.planted_reachable(*leg, feet[leg.index()]).is_ok())
            })
        })
    }

    /// Whether the feet as `from` has them can walk a cycle of `step_length`
    /// and `steering` ([`Gait::planted_reachable`], from the table when it
    /// can); `false` for a cycle the planner does not make.
    pub fn walkable(&self, from: &Start, step_length: f64, steering: f64) -> bool {
        let Some(a) = self.action_of(step_length, steering) else {
            return false;
        };
        let Some(feet) = &from.feet else {
            return true;
        };
        match self.known_follows(from, feet) {
            Some(follows) => follows & (1 << a) != 0,
            None => Leg::ALL.iter().all(|leg| {
                self.actions[a]
                    .gait
                    .planted_reachable(*leg, feet[leg.index()])
                    .is_ok()
            }),
        }
    }

    /// The index of the planner's cycle of `step_length` and `steering`.
    fn action_of(&self, step_length: f64, steering: f64) -> Option<usize> {
        const SAME: f64 = 1e-9;
        let longest = self.params.gait.step_length;
        self.actions.iter().position(|a| {
            (STEPS[a.step] * longest - step_length).abs() < SAME
                && (STEERINGS[a.steering] - steering).abs() < SAME
        })
    }

    /// The cycles that may follow the one before `from` from its table, if the
    /// feet stand where it landed them (a plan's own cycle, as a replan from
    /// the middle of one starts): the check the table holds, without its cost.
    fn known_follows(&self, from: &Start, feet: &[[f64; 2]; 4]) -> Option<u32> {
        const SAME: f64 = 1e-9;
        let before = &self.actions[self.action_of(from.step_length, from.steering)?];
        let end = Pose2::ORIGIN.then(before.motion);
        let mut follows = u32::MAX;
        for (leg, foot) in feet.iter().enumerate() {
            let at = before.landings[leg];
            let k = before.shifts[leg].iter().position(|(m, _)| {
                let p = end.local([at[0] + m[0], at[1] + m[1]]);
                (p[0] - foot[0]).abs() < SAME && (p[1] - foot[1]).abs() < SAME
            })?;
            follows &= before.follows[leg][k];
        }
        Some(follows)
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
    fn unwind(
        &self,
        start: &Start,
        nodes: &[Node],
        last: usize,
        goal: [f64; 2],
        expansions: usize,
    ) -> Plan {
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
            start: *start,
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

/// The actions (a bit each) for which `can` holds.
fn walkable(actions: &[Action], can: impl Fn(&Action) -> bool) -> u32 {
    actions
        .iter()
        .enumerate()
        .filter(|(_, b)| can(b))
        .fold(0, |mask, (k, _)| mask | 1 << k)
}

/// The bin a state falls in, packed: x and y in 20 bits each, yaw in 6 and
/// the steering in 3 (the step walked into it is left out: states that differ
/// by it alone lead on alike but for the steering rate limit and where the
/// feet stand, and telling them apart would more than double the search).
fn key(n: &Node) -> u64 {
    // The nearest whole number by truncation of a positive value (`f64::round`
    // is a library call on the board's CPU); ±2^19 bins of 4 cm is ±20 km.
    const OFFSET: f64 = (1 << 19) as f64;
    let bin = |v: f64| ((v + 0.5 + OFFSET) as u64) & 0xf_ffff;
    let turns = (std::f64::consts::TAU / YAW_BIN).round() as u64;
    let yaw = n.pose.yaw.rem_euclid(std::f64::consts::TAU) / YAW_BIN;
    bin(n.pose.x / BIN)
        | bin(n.pose.y / BIN) << 20
        | ((yaw + 0.5) as u64 % turns) << 40
        | (n.steering as u64) << 46
}

/// The states' hash: a key is already spread over its bits, so a cheap mix
/// (splitmix64's) serves where the standard SipHash costs a tenth of a search.
#[derive(Default)]
struct Mix(u64);

impl Hasher for Mix {
    fn finish(&self) -> u64 {
        self.0
    }

    fn write(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.write_u64(u64::from(*b));
        }
    }

    fn write_u64(&mut self, v: u64) {
        let mut z = (self.0 ^ v).wrapping_add(0x9e37_79b9_7f4a_7c15);
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        self.0 = z ^ (z >> 31);
    }
}

#[cfg(test)]
mod tests;
