//! Where a foot may land: for every point of the map, how far it is from the
//! nearest no-step cell, less what the map is unsure of about that cell.
//!
//! Each obstacle cell is a square of the map's grid, grown by its uncertainty:
//! the cell's own side (a patch's edge may end anywhere in the first cell the map
//! took for ground), a fixed part for the camera's calibration and latency, and
//! the drift of the pose estimate since the cell was last seen (the map is drawn
//! in the estimate's frame, and what was seen long ago is where the estimate was
//! then). A foothold is clear when its distance from every grown square is at
//! least the foot's radius: the foot's disc, seen from above, stays off the patch.
//!
//! The field is a feature transform: a Dijkstra from all obstacle cells at once
//! gives each cell its nearest grown square (out to [`Clearance::FAR`]); a
//! query measures exactly from its point to the squares kept by its own cell and
//! its eight neighbours. Cells the map has not seen are free: the planner plans
//! straight across the unknown and replans as the camera sees it.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use crate::mapping::{Grid, GroundMap};

/// What the clearance takes the map's uncertainty to be.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClearanceParams {
    /// How far an obstacle may lie from where the map puts it however recently
    /// seen (calibration, latency, the cell's own extent beyond its grid square),
    /// m, on top of one cell's side.
    pub base: f64,
    /// How fast that grows with the time since the cell was last seen: the pose
    /// estimate's drift, m/s.
    pub drift_per_s: f64,
}

impl Default for ClearanceParams {
    fn default() -> Self {
        ClearanceParams {
            base: 0.005,
            drift_per_s: 0.0005,
        }
    }
}

/// An obstacle square grown by its uncertainty.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Source {
    centre: [f64; 2],
    grown: f64,
}

/// The distance field of a map's obstacles.
#[derive(Clone, Debug)]
pub struct Clearance {
    grid: Grid,
    sources: Vec<Source>,
    /// Per cell, the index in `sources` of its nearest grown square, if one is
    /// within [`Clearance::FAR`].
    nearest: Vec<Option<u32>>,
    /// Per cell, the distance from its centre to that square (FAR if none).
    centres: Vec<f32>,
}

/// A cell in the Dijkstra's queue: the distance from its centre to a source.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Reached {
    distance: f64,
    cell: usize,
    source: u32,
}

impl Eq for Reached {}

impl Ord for Reached {
    fn cmp(&self, other: &Self) -> Ordering {
        // The nearest first.
        other
            .distance
            .total_cmp(&self.distance)
            .then(other.cell.cmp(&self.cell))
    }
}

impl PartialOrd for Reached {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Clearance {
    /// How far the field reaches, m: a point further than this from every
    /// obstacle reads as this far.
    pub const FAR: f64 = 0.25;

    /// No obstacles over `grid`.
    pub fn empty(grid: Grid) -> Clearance {
        Clearance {
            grid,
            sources: Vec::new(),
            nearest: vec![None; grid.columns() * grid.rows()],
            centres: vec![Self::FAR as f32; grid.columns() * grid.rows()],
        }
    }

    /// The field of `map`'s obstacle layer ([`GroundMap::obstacle`] against the
    /// map's own ground colour), each grown by `params`.
    pub fn from_map(map: &GroundMap, params: &ClearanceParams) -> Clearance {
        let grid = *map.grid();
        let Some(ground) = map.ground_chroma() else {
            return Clearance::empty(grid);
        };
        Clearance::from_cells(grid, |column, row| {
            let known = map.known(column, row)?;
            map.obstacle(column, row, &ground)?
                .then_some(params.base + params.drift_per_s * known.age_s)
        })
    }

    /// The field of the cells for which `obstacle(column, row)` gives how far,
    /// m, the obstacle there may lie beyond its square and one cell's side.
    pub fn from_cells(grid: Grid, obstacle: impl Fn(usize, usize) -> Option<f64>) -> Clearance {
        let mut field = Clearance::empty(grid);
        let (columns, rows) = (grid.columns(), grid.rows());
        let mut queue = BinaryHeap::new();
        let mut best = vec![f64::INFINITY; columns * rows];
        for row in 0..rows {
            for column in 0..columns {
                if let Some(more) = obstacle(column, row) {
                    let source = field.sources.len() as u32;
                    field.sources.push(Source {
                        centre: grid.centre(column, row),
                        grown: grid.cell() + more.max(0.0),
                    });
                    let cell = row * columns + column;
                    let distance = field.distance(source, grid.centre(column, row));
                    queue.push(Reached {
                        distance,
                        cell,
                        source,
                    });
                }
            }
        }
        while let Some(Reached {
            distance,
            cell,
            source,
        }) = queue.pop()
        {
            if distance >= best[cell] {
                continue;
            }
            best[cell] = distance;
            field.nearest[cell] = Some(source);
            field.centres[cell] = distance as f32;
            let (column, row) = (cell % columns, cell / columns);
            for (dc, dr) in NEIGHBOURS {
                let (c, r) = (column as isize + dc, row as isize + dr);
                if c < 0 || r < 0 || c as usize >= columns || r as usize >= rows {
                    continue;
                }
                let (c, r) = (c as usize, r as usize);
                let next = r * columns + c;
                let d = field.distance(source, grid.centre(c, r));
                if d < best[next] && d <= Self::FAR {
                    queue.push(Reached {
                        distance: d,
                        cell: next,
                        source,
                    });
                }
            }
        }
        field
    }

    /// The grid it covers.
    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    /// The distance from the centre of cell `(column, row)` to the nearest
    /// grown obstacle, m, at most [`Clearance::FAR`] (a point of the cell is
    /// within half the cell's diagonal of it).
    pub fn at_centre(&self, column: usize, row: usize) -> f64 {
        f64::from(self.centres[row * self.grid.columns() + column])
    }

    /// [`Clearance::at_centre`] of the cell at `index` (`row × columns + column`).
    pub(super) fn at_index(&self, index: usize) -> f64 {
        f64::from(self.centres[index])
    }

    /// Whether `point` is at least `need` from every grown obstacle: read from
    /// its cell's centre where that decides it (the distance moves no faster
    /// than the point), measured exactly ([`Clearance::at`]) where it does not.
    pub fn clear_by(&self, point: [f64; 2], need: f64) -> bool {
        self.room(point, need).is_some()
    }

    /// [`Clearance::clear_by`] and [`Clearance::near`] with one lookup: `None`
    /// where `point` is not `need` clear, else its cell centre's distance.
    pub fn room(&self, point: [f64; 2], need: f64) -> Option<f64> {
        let g = &self.grid;
        let Some((column, row)) = g.cell_of(point[0], point[1]) else {
            return (self.at(point) >= need).then_some(Self::FAR);
        };
        let centre = self.at_centre(column, row);
        let half_diagonal = g.cell() * std::f64::consts::FRAC_1_SQRT_2;
        let clear = if centre >= need + half_diagonal {
            true
        } else if centre < need - half_diagonal {
            false
        } else {
            self.at(point) >= need
        };
        clear.then_some(centre)
    }

    /// How far `point`'s cell's centre is from the nearest grown obstacle, m:
    /// [`Clearance::at`] to within half a cell's diagonal, for the price of a
    /// lookup; off the grid, [`Clearance::FAR`].
    pub fn near(&self, point: [f64; 2]) -> f64 {
        match self.grid.cell_of(point[0], point[1]) {
            Some((column, row)) => self.at_centre(column, row),
            None => Self::FAR,
        }
    }

    /// How many obstacle cells it holds.
    pub fn obstacles(&self) -> usize {
        self.sources.len()
    }

    /// The distance from `point` to a source's grown square (negative inside).
    fn distance(&self, source: u32, point: [f64; 2]) -> f64 {
        let s = &self.sources[source as usize];
        let half = self.grid.cell() / 2.0;
        let dx = ((point[0] - s.centre[0]).abs() - half).max(0.0);
        let dy = ((point[1] - s.centre[1]).abs() - half).max(0.0);
        (dx * dx + dy * dy).sqrt() - s.grown
    }

    /// How far `point` (world x, y) is from the nearest grown obstacle, m
    /// (negative inside one), at most [`Clearance::FAR`]; off the grid, as far
    /// as the cells at its edge say.
    pub fn at(&self, point: [f64; 2]) -> f64 {
        let g = &self.grid;
        // The cell `point` is in, or the nearest at the grid's edge (truncation
        // is the floor of the clamped value).
        let [x0, y0] = g.centre(0, 0);
        let half = g.cell() / 2.0;
        let index = |v: f64, origin: f64, n: usize| {
            ((v - origin + half) / g.cell()).clamp(0.0, (n - 1) as f64) as isize
        };
        let column = index(point[0], x0, g.columns()) as usize;
        let row = index(point[1], y0, g.rows()) as usize;
        // The cell and its neighbours on the grid.
        let columns = column.saturating_sub(1)..(column + 2).min(g.columns());
        let rows = row.saturating_sub(1)..(row + 2).min(g.rows());
        let (mut least, mut last) = (Self::FAR, None);
        for r in rows {
            let cells = &self.nearest[r * g.columns()..(r + 1) * g.columns()];
            for &source in cells[columns.clone()].iter().flatten() {
                // Neighbours mostly share their nearest source: once is enough.
                if last != Some(source) {
                    least = least.min(self.distance(source, point));
                    last = Some(source);
                }
            }
        }
        least
    }
}

/// A cell's eight neighbours.
pub(super) const NEIGHBOURS: [(isize, isize); 8] = [
    (-1, -1),
    (0, -1),
    (1, -1),
    (-1, 0),
    (1, 0),
    (-1, 1),
    (0, 1),
    (1, 1),
];

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> Grid {
        Grid::new([0.0, 0.0], 0.02, 50, 40).unwrap()
    }

    /// Against the exact distance to a block of obstacle cells grown by their
    /// uncertainty, everywhere around it.
    #[test]
    fn the_field_is_the_distance_to_the_grown_obstacles() {
        // Cells 20..25 × 15..20: the square [0.40, 0.50] × [0.30, 0.40].
        let block = |c: usize, r: usize| (20..25).contains(&c) && (15..20).contains(&r);
        let field = Clearance::from_cells(grid(), |c, r| block(c, r).then_some(0.01));
        assert_eq!(field.obstacles(), 25);
        // The grown square: one cell's side and 1 cm beyond the block.
        let grown = 0.03;
        let mut worst: f64 = 0.0;
        for i in 0..100 {
            for j in 0..80 {
                let p = [i as f64 * 0.01 + 0.003, j as f64 * 0.01 + 0.007];
                let dx = (p[0] - 0.45).abs() - 0.05;
                let dy = (p[1] - 0.35).abs() - 0.05;
                let outside = (dx.max(0.0).powi(2) + dy.max(0.0).powi(2)).sqrt();
                let want = if outside > 0.0 {
                    outside - grown
                } else {
                    dx.max(dy) - grown
                };
                let got = field.at(p);
                if want < Clearance::FAR - 0.03 {
                    // Inside the block, only the cell under the point answers.
                    let tolerance = if dx < 0.0 && dy < 0.0 { 0.05 } else { 1e-9 };
                    assert!(
                        got <= want + tolerance && got >= want - 1e-9,
                        "{p:?}: {got} against {want}"
                    );
                    if outside > 0.0 {
                        worst = worst.max((got - want).abs());
                    }
                }
            }
        }
        assert!(worst < 1e-9, "{worst}");
        assert_eq!(
            Clearance::empty(grid()).at([0.3, 0.3]),
            Clearance::FAR,
            "nothing near"
        );
    }

    /// The map's old obstacles grow with the drift since they were seen.
    #[test]
    fn an_obstacle_seen_long_ago_grows() {
        use crate::mapping::{MapParams, Overhead, Seen};
        let g = grid();
        let patch = |c: usize, r: usize| (20..25).contains(&c) && (15..20).contains(&r);
        let frame = |keep: &dyn Fn(usize, usize) -> bool| Overhead {
            grid: g,
            cells: (0..g.rows())
                .flat_map(|r| (0..g.columns()).map(move |c| (c, r)))
                .map(|(c, r)| {
                    keep(c, r).then(|| Seen {
                        rgb: if patch(c, r) {
                            [200.0, 30.0, 30.0]
                        } else {
                            [120.0, 120.0, 116.0]
                        },
                        footprint: 0.01,
                    })
                })
                .collect(),
        };
        let mut map = GroundMap::new(g, MapParams::default());
        map.blend(&frame(&|_, _| true), 0);
        let params = ClearanceParams {
            base: 0.005,
            drift_per_s: 0.001,
        };
        let fresh = Clearance::from_map(&map, &params);
        assert_eq!(fresh.obstacles(), 25);
        let beside = [0.55, 0.35];
        assert!((fresh.at(beside) - (0.05 - 0.02 - 0.005)).abs() < 1e-9);
        // Ten seconds on, seeing only the left half again: the patch is 1 cm
        // less certain.
        map.blend(&frame(&|c, _| c < 10), 10_000_000);
        let later = Clearance::from_map(&map, &params);
        assert!((later.at(beside) - (0.05 - 0.02 - 0.015)).abs() < 1e-6);
    }
}
