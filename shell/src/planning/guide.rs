//! What the footstep search knows of the map before it starts: how far the goal
//! is for the body around the obstacles (its heuristic), and whether a foot can
//! reach the goal at all (its proof that no plan exists).
//!
//! **The guide.** A Dijkstra from the goal over the map's cells where the body
//! can stand: some yaw (of twelve) puts every foot's home clear of the grown
//! obstacles, give or take what a foothold may move. Its distance over the
//! longest step is the search's heuristic; where it has none (the body stands
//! nowhere near, or only by straddling a patch more closely than the guide
//! allows), the straight line's.
//!
//! **The proof.** Every foot walks from where it stands to near the goal on
//! clear footholds, none further from the last than a cycle carries a foot (the
//! step, the turn at the foot's distance from the body's centre, a foothold's
//! move at both ends, and the cells' quantisation). If no chain of such
//! footholds joins a foot's start to the ring around the goal its home makes,
//! no plan can exist, whatever the search has tried.

use std::collections::{BinaryHeap, VecDeque};

use super::MinFirst;
use super::clearance::{Clearance, NEIGHBOURS};

/// The guide's distances to the goal, m, per cell.
#[derive(Clone, Debug)]
pub struct Guide {
    columns: usize,
    rows: usize,
    origin: [f64; 2],
    cell: f64,
    cost: Vec<f32>,
}

/// How much further than the start the guide reaches, m.
pub const BEYOND: f64 = 0.6;

/// The yaws the guide tries a stance at.
const YAWS: usize = 12;

impl Guide {
    /// The guide to `goal` over `clearance`, for a robot whose feet stand at
    /// `feet` (body frame x, y) with radius `foot_radius`, each allowed within
    /// `slack` of its home; out to [`BEYOND`] further than `start` is (a search
    /// from there seldom goes further), all of it if `start` is not reached.
    pub fn new(
        clearance: &Clearance,
        feet: &[[f64; 2]; 4],
        foot_radius: f64,
        slack: f64,
        goal: [f64; 2],
        start: [f64; 2],
    ) -> Guide {
        let g = *clearance.grid();
        let (columns, rows, cell) = (g.columns(), g.rows(), g.cell());
        let offsets: Vec<[(isize, isize); 4]> = (0..YAWS)
            .map(|k| {
                let yaw = k as f64 * std::f64::consts::TAU / YAWS as f64;
                let (s, c) = yaw.sin_cos();
                feet.map(|[x, y]| {
                    (
                        ((c * x - s * y) / cell).round() as isize,
                        ((s * x + c * y) / cell).round() as isize,
                    )
                })
            })
            .collect();
        let need = foot_radius - slack;
        let standable = |column: usize, row: usize| {
            offsets.iter().any(|feet| {
                feet.iter().all(|(dc, dr)| {
                    let (c, r) = (column as isize + dc, row as isize + dr);
                    c >= 0
                        && r >= 0
                        && (c as usize) < columns
                        && (r as usize) < rows
                        && clearance.at_centre(c as usize, r as usize) >= need
                })
            })
        };
        let mut open = vec![None::<bool>; columns * rows];
        let mut cost = vec![f32::INFINITY; columns * rows];
        let mut queue = BinaryHeap::new();
        if let Some((c, r)) = g.cell_of(goal[0], goal[1]) {
            queue.push(MinFirst(0.0, r * columns + c));
        }
        let diagonal = (cell * std::f64::consts::SQRT_2) as f32;
        let from = g.cell_of(start[0], start[1]).map(|(c, r)| r * columns + c);
        let mut until = f32::INFINITY;
        while let Some(MinFirst(d, k)) = queue.pop() {
            let d = d as f32;
            if d >= cost[k] {
                continue;
            }
            if d > until {
                break;
            }
            cost[k] = d;
            if Some(k) == from {
                until = d + BEYOND as f32;
            }
            let (column, row) = (k % columns, k / columns);
            for (dc, dr) in NEIGHBOURS {
                let (c, r) = (column as isize + dc, row as isize + dr);
                if c < 0 || r < 0 || c as usize >= columns || r as usize >= rows {
                    continue;
                }
                let next = r as usize * columns + c as usize;
                let free = *open[next].get_or_insert_with(|| standable(c as usize, r as usize));
                let step = if dc != 0 && dr != 0 {
                    diagonal
                } else {
                    cell as f32
                };
                if free && d + step < cost[next] {
                    queue.push(MinFirst(f64::from(d + step), next));
                }
            }
        }
        Guide {
            columns,
            rows,
            origin: g.centre(0, 0),
            cell,
            cost,
        }
    }

    /// The body's way to the goal from `point`, m, if the guide knows one.
    pub fn to_goal(&self, point: [f64; 2]) -> Option<f64> {
        let c = ((point[0] - self.origin[0]) / self.cell).round();
        let r = ((point[1] - self.origin[1]) / self.cell).round();
        if c < 0.0 || r < 0.0 || c as usize >= self.columns || r as usize >= self.rows {
            return None;
        }
        let d = self.cost[r as usize * self.columns + c as usize];
        d.is_finite().then_some(f64::from(d))
    }
}

/// Whether a foot standing at `from` can reach, on footholds of `clearance` at
/// least `foot_radius` clear (give or take the cells' quantisation), each at
/// most `reach` from the last, some point within `ring` of `goal`.
pub fn foot_reaches(
    clearance: &Clearance,
    foot_radius: f64,
    from: [f64; 2],
    reach: f64,
    goal: [f64; 2],
    ring: f64,
) -> bool {
    let g = *clearance.grid();
    let (columns, rows, cell) = (g.columns(), g.rows(), g.cell());
    let half_diagonal = cell * std::f64::consts::FRAC_1_SQRT_2;
    // A cell holds a clear foothold only if its centre is within half a diagonal
    // of being clear; the jumps between cells' centres grow by a diagonal.
    let clear = |c: usize, r: usize| clearance.at_centre(c, r) >= foot_radius - half_diagonal;
    let jump = ((reach + 2.0 * half_diagonal) / cell).floor() as isize;
    let mut seen = vec![false; columns * rows];
    let mut queue = VecDeque::new();
    let Some((c0, r0)) = g.cell_of(from[0], from[1]) else {
        return false;
    };
    seen[r0 * columns + c0] = true;
    queue.push_back((c0, r0));
    let ring = ring + half_diagonal;
    while let Some((column, row)) = queue.pop_front() {
        let [x, y] = g.centre(column, row);
        if (x - goal[0]).hypot(y - goal[1]) <= ring {
            return true;
        }
        for dr in -jump..=jump {
            for dc in -jump..=jump {
                if ((dc * dc + dr * dr) as f64).sqrt() * cell > reach + 2.0 * half_diagonal {
                    continue;
                }
                let (c, r) = (column as isize + dc, row as isize + dr);
                if c < 0 || r < 0 || c as usize >= columns || r as usize >= rows {
                    continue;
                }
                let (c, r) = (c as usize, r as usize);
                if !seen[r * columns + c] && clear(c, r) {
                    seen[r * columns + c] = true;
                    queue.push_back((c, r));
                }
            }
        }
    }
    false
}
