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

use std::collections::VecDeque;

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

/// A step to a side neighbour and to a diagonal one, in the guide's whole units:
/// 99/70 is √2 to a ten-thousandth, and whole costs let the search take its
/// cells from buckets ([`Buckets`]) instead of a heap.
const STRAIGHT: u32 = 70;
const DIAGONAL: u32 = 99;

/// Dial's queue: a bucket for each cost within the longest step of the least,
/// used round and round; popping takes from the least cost's bucket, so the
/// cells come out cost by cost, as a heap would give them, for a pass along the
/// buckets instead of a logarithm each.
struct Buckets {
    buckets: Vec<Vec<usize>>,
    at: u32,
    len: usize,
}

impl Buckets {
    fn new() -> Buckets {
        Buckets {
            buckets: vec![Vec::new(); DIAGONAL as usize + 1],
            at: 0,
            len: 0,
        }
    }

    /// Queues `item` at `cost`, no less than the last popped and within
    /// [`DIAGONAL`] of it.
    fn push(&mut self, cost: u32, item: usize) {
        let n = self.buckets.len() as u32;
        self.buckets[(cost % n) as usize].push(item);
        self.len += 1;
    }

    /// The item of least cost, with its cost.
    fn pop(&mut self) -> Option<(u32, usize)> {
        if self.len == 0 {
            return None;
        }
        let n = self.buckets.len() as u32;
        loop {
            if let Some(item) = self.buckets[(self.at % n) as usize].pop() {
                self.len -= 1;
                return Some((self.at, item));
            }
            self.at += 1;
        }
    }
}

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
        // Away from the grid's edge by more than any foot's offset, a foot's cell
        // is the body's index moved by a constant.
        let reach = offsets
            .iter()
            .flatten()
            .map(|(dc, dr)| dc.unsigned_abs().max(dr.unsigned_abs()))
            .max()
            .unwrap_or(0);
        let moved: Vec<[isize; 4]> = offsets
            .iter()
            .map(|feet| feet.map(|(dc, dr)| dr * columns as isize + dc))
            .collect();
        let standable = |column: usize, row: usize| {
            let inside =
                column >= reach && row >= reach && column + reach < columns && row + reach < rows;
            if inside {
                let k = (row * columns + column) as isize;
                return moved.iter().any(|feet| {
                    feet.iter()
                        .all(|d| clearance.at_index((k + d) as usize) >= need)
                });
            }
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
        let mut cost = vec![u32::MAX; columns * rows];
        let mut queue = Buckets::new();
        if let Some((c, r)) = g.cell_of(goal[0], goal[1]) {
            queue.push(0, r * columns + c);
        }
        let from = g.cell_of(start[0], start[1]).map(|(c, r)| r * columns + c);
        let mut until = u32::MAX;
        while let Some((d, k)) = queue.pop() {
            if d >= cost[k] {
                continue;
            }
            if d > until {
                break;
            }
            cost[k] = d;
            if Some(k) == from {
                until = d.saturating_add((BEYOND / cell * f64::from(STRAIGHT)) as u32);
            }
            let (column, row) = (k % columns, k / columns);
            for (dc, dr) in NEIGHBOURS {
                let (c, r) = (column as isize + dc, row as isize + dr);
                if c < 0 || r < 0 || c as usize >= columns || r as usize >= rows {
                    continue;
                }
                let next = r as usize * columns + c as usize;
                let step = if dc != 0 && dr != 0 {
                    DIAGONAL
                } else {
                    STRAIGHT
                };
                if d + step < cost[next]
                    && *open[next].get_or_insert_with(|| standable(c as usize, r as usize))
                {
                    queue.push(d + step, next);
                }
            }
        }
        Guide {
            columns,
            rows,
            origin: g.centre(0, 0),
            cell,
            cost: cost
                .into_iter()
                .map(|d| match d {
                    u32::MAX => f32::INFINITY,
                    d => (f64::from(d) * cell / f64::from(STRAIGHT)) as f32,
                })
                .collect(),
        }
    }

    /// The body's way to the goal from `point`, m, if the guide knows one.
    pub fn to_goal(&self, point: [f64; 2]) -> Option<f64> {
        // The cell `point` is in (truncation is the floor where it is not
        // negative).
        let half = self.cell / 2.0;
        let c = (point[0] - self.origin[0] + half) / self.cell;
        let r = (point[1] - self.origin[1] + half) / self.cell;
        if !(c >= 0.0 && r >= 0.0 && c < self.columns as f64 && r < self.rows as f64) {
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
