//! A recorded map (`/map`) against the truth: how well its no-step layer covers
//! the true patches over the ground it has seen.
//!
//! Each cell the map has seen counts once, by its centre: a no-step cell whose
//! centre lies in a true patch is a hit, one outside a false alarm, a ground cell
//! inside a miss. The score is the intersection over the union of the map's
//! no-step cells and the truth's, both within the seen area.

use untether_recording::foxglove::Grid;
use untether_recording::messages::NoStep;

use super::map::{NO_STEP, UNSEEN};

/// A map's score against the truth.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MapScore {
    /// Cells seen.
    pub seen: usize,
    /// No-step cells inside a true patch.
    pub hits: usize,
    /// No-step cells outside every patch.
    pub false_alarms: usize,
    /// Ground cells inside a patch.
    pub misses: usize,
}

impl MapScore {
    /// Intersection over union of the no-step layer and the true patches over
    /// the seen area; `None` if neither has a cell there.
    pub fn iou(&self) -> Option<f64> {
        let union = self.hits + self.false_alarms + self.misses;
        (union > 0).then(|| self.hits as f64 / union as f64)
    }

    /// Both scores' cells together (maps of different runs, one score).
    pub fn add(&mut self, other: &MapScore) {
        self.seen += other.seen;
        self.hits += other.hits;
        self.false_alarms += other.false_alarms;
        self.misses += other.misses;
    }
}

/// Whether `p` lies in the convex polygon `corners` (either winding).
pub fn inside(corners: &[[f64; 2]; 4], p: [f64; 2]) -> bool {
    let mut sign = 0.0f64;
    for i in 0..4 {
        let (a, b) = (corners[i], corners[(i + 1) % 4]);
        let cross = (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]);
        if cross != 0.0 {
            if sign != 0.0 && cross.signum() != sign {
                return false;
            }
            sign = cross.signum();
        }
    }
    true
}

/// Scores the recorded map `grid` (the layout [`super::GroundMap::to_grid`]
/// writes) against the true `patches`; `None` if the grid is not that layout.
pub fn score(grid: &Grid, patches: &[NoStep]) -> Option<MapScore> {
    let class = grid.fields.iter().find(|f| f.name == "class")?.offset as usize;
    let (stride, row_stride) = (grid.cell_stride as usize, grid.row_stride as usize);
    let columns = grid.column_count as usize;
    if stride <= class || row_stride < columns * stride || row_stride == 0 {
        return None;
    }
    let rows = grid.data.len() / row_stride;
    let (x0, y0) = (grid.pose.position.x, grid.pose.position.y);
    let (cx, cy) = (grid.cell_size.x, grid.cell_size.y);
    let mut s = MapScore::default();
    for row in 0..rows {
        for column in 0..columns {
            let c = grid.data[row * row_stride + column * stride + class];
            if c == UNSEEN {
                continue;
            }
            s.seen += 1;
            let p = [
                x0 + (column as f64 + 0.5) * cx,
                y0 + (row as f64 + 0.5) * cy,
            ];
            let truth = patches.iter().any(|n| inside(&n.corners, p));
            match (c == NO_STEP, truth) {
                (true, true) => s.hits += 1,
                (true, false) => s.false_alarms += 1,
                (false, true) => s.misses += 1,
                (false, false) => {}
            }
        }
    }
    Some(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapping::{Grid as MapGrid, GroundMap, MapParams, Overhead, Seen};

    /// A map that saw a red square exactly scores 1; one that saw it a cell too
    /// far right, the overlap of the two.
    #[test]
    fn a_map_scores_the_overlap_of_its_patches_with_the_truth() {
        let grid = MapGrid::new([0.0, 0.0], 0.02, 20, 20).unwrap();
        let drawn = |shift: usize| {
            let mut map = GroundMap::new(grid, MapParams::default());
            let patch =
                |c: usize, r: usize| (5 + shift..10 + shift).contains(&c) && (5..10).contains(&r);
            map.blend(
                &Overhead {
                    grid,
                    cells: (0..400)
                        .map(|k| {
                            Some(Seen {
                                rgb: if patch(k % 20, k / 20) {
                                    [200.0, 30.0, 30.0]
                                } else {
                                    [120.0, 120.0, 116.0]
                                },
                                footprint: 0.01,
                            })
                        })
                        .collect(),
                },
                0,
            );
            map.to_grid("world")
        };
        // The true patch: cells 5..10 both ways, [0.1, 0.2]².
        let truth = [NoStep {
            corners: [[0.1, 0.1], [0.2, 0.1], [0.2, 0.2], [0.1, 0.2]],
        }];
        let exact = score(&drawn(0), &truth).unwrap();
        assert_eq!(
            (exact.seen, exact.hits, exact.false_alarms, exact.misses),
            (400, 25, 0, 0)
        );
        assert_eq!(exact.iou(), Some(1.0));
        let off = score(&drawn(1), &truth).unwrap();
        assert_eq!((off.hits, off.false_alarms, off.misses), (20, 5, 5));
        assert!((off.iou().unwrap() - 20.0 / 30.0).abs() < 1e-12);
        assert!(inside(&truth[0].corners, [0.15, 0.15]));
        assert!(!inside(&truth[0].corners, [0.25, 0.15]));
    }
}
