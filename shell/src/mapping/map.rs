//! The overhead map frames blend into: per cell a confidence-weighted mean
//! colour, its spread, and when it was last seen. A frame's view of a cell
//! counts by how finely it saw it (its pixel's footprint against the cell: a
//! far, grazing view counts less than a near one), and what a cell knows fades
//! with its age, so that what the camera sees now outweighs what it saw long ago
//! (the estimate drifts, the world may change) and an old, weak cell drops out
//! of the map. Like grid_map's layers, each cell also keeps a variance.
//!
//! No-step patches are told from the ground by chromaticity (each channel's
//! share of the brightness), which a brightness change leaves alone and a slow
//! white-balance drift barely moves: a cell whose colour lies far from the
//! ground's own (the median of the map's) is an obstacle ([`GroundMap::obstacle`]).

use super::rectify::{Grid, Overhead};

/// How the map weighs and forgets.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MapParams {
    /// The time over which a cell's confidence falls to 1/e, s.
    pub fade_s: f64,
    /// The confidence below which a cell is taken as unseen.
    pub least: f32,
    /// The chromaticity distance from the ground's beyond which a cell is an
    /// obstacle (a no-step patch).
    pub chroma: f32,
    /// The brightness (the channels' sum, 0–765) below which a cell has no
    /// chromaticity to tell (a black painted line, a deep shadow): it is taken
    /// for ground.
    pub dark: f32,
}

impl Default for MapParams {
    fn default() -> Self {
        MapParams {
            fade_s: 20.0,
            least: 0.2,
            chroma: 0.2,
            dark: 60.0,
        }
    }
}

/// One cell's knowledge.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Cell {
    /// The views' weights summed, faded with age.
    weight: f32,
    /// The weighted mean colour.
    mean: [f32; 3],
    /// The weighted sum of squared deviations from the mean, per channel.
    spread: [f32; 3],
    /// When it was last seen, µs.
    seen_us: u64,
}

/// What the map knows of a cell.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Known {
    /// The mean colour seen.
    pub rgb: [f32; 3],
    /// The colour's variance across the views, per channel (levels²).
    pub variance: [f32; 3],
    /// The confidence: the views' weights, faded to now.
    pub confidence: f32,
    /// How long ago it was last seen, s.
    pub age_s: f64,
}

/// The overhead map.
#[derive(Clone, Debug, PartialEq)]
pub struct GroundMap {
    grid: Grid,
    params: MapParams,
    cells: Vec<Cell>,
    now_us: u64,
}

impl GroundMap {
    /// An empty map over `grid`.
    pub fn new(grid: Grid, params: MapParams) -> GroundMap {
        GroundMap {
            grid,
            params,
            cells: vec![Cell::default(); grid.columns() * grid.rows()],
            now_us: 0,
        }
    }

    /// Its grid.
    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    /// The latest exposure blended in, µs.
    pub fn now_us(&self) -> u64 {
        self.now_us
    }

    /// The confidence `weight` of a cell last seen at `seen_us` keeps at `now_us`.
    fn faded(&self, weight: f32, seen_us: u64) -> f32 {
        let age = self.now_us.saturating_sub(seen_us) as f64 * 1e-6;
        weight * (-age / self.params.fade_s).exp() as f32
    }

    /// Blends a frame exposed at `exposure_us` (rectified onto this map's grid)
    /// into the map.
    ///
    /// # Panics
    /// If `frame` was rectified onto another grid: a caller's mistake.
    pub fn blend(&mut self, frame: &Overhead, exposure_us: u64) {
        assert_eq!(frame.grid, self.grid, "a frame rectified onto another grid");
        self.now_us = self.now_us.max(exposure_us);
        let side = self.grid.cell() as f32;
        for (k, seen) in frame.cells.iter().enumerate() {
            let Some(seen) = seen else {
                continue;
            };
            // A pixel finer than the cell sees all of it; a coarser one averages
            // the cell with its neighbours.
            let w = (side / seen.footprint.max(1e-6)).min(1.0).powi(2);
            let cell = self.cells[k];
            let kept = self.faded(cell.weight, cell.seen_us);
            let total = kept + w;
            let mut next = Cell {
                weight: total,
                seen_us: exposure_us.max(cell.seen_us),
                ..cell
            };
            for c in 0..3 {
                // West's weighted update of the mean and the squared deviations,
                // the old ones faded with the weight.
                let delta = seen.rgb[c] - cell.mean[c];
                let mean = cell.mean[c] + delta * w / total;
                let spread = if cell.weight > 0.0 {
                    cell.spread[c] * kept / cell.weight
                } else {
                    0.0
                };
                next.mean[c] = mean;
                next.spread[c] = spread + w * delta * (seen.rgb[c] - mean);
            }
            self.cells[k] = next;
        }
    }

    /// What the map knows of cell `(column, row)` now, if it is known well enough.
    pub fn known(&self, column: usize, row: usize) -> Option<Known> {
        if column >= self.grid.columns() || row >= self.grid.rows() {
            return None;
        }
        let cell = &self.cells[row * self.grid.columns() + column];
        let confidence = self.faded(cell.weight, cell.seen_us);
        (cell.weight > 0.0 && confidence >= self.params.least).then(|| Known {
            rgb: cell.mean,
            variance: cell.spread.map(|s| s / cell.weight),
            confidence,
            age_s: self.now_us.saturating_sub(cell.seen_us) as f64 * 1e-6,
        })
    }

    /// The ground's chromaticity: the median, channel by channel, of the known
    /// cells' bright enough to tell; `None` before any.
    pub fn ground_chroma(&self) -> Option<[f32; 3]> {
        let mut shares: [Vec<f32>; 3] = Default::default();
        for row in 0..self.grid.rows() {
            for column in 0..self.grid.columns() {
                if let Some(k) = self.known(column, row)
                    && let Some(c) = chroma(&k.rgb, self.params.dark)
                {
                    for (share, value) in shares.iter_mut().zip(c) {
                        share.push(value);
                    }
                }
            }
        }
        if shares[0].is_empty() {
            return None;
        }
        Some(shares.map(|mut s| {
            let middle = s.len() / 2;
            *s.select_nth_unstable_by(middle, f32::total_cmp).1
        }))
    }

    /// Whether cell `(column, row)` is a no-step patch against the ground's
    /// chromaticity `ground` ([`GroundMap::ground_chroma`]); `None` if the map
    /// does not know the cell.
    pub fn obstacle(&self, column: usize, row: usize, ground: &[f32; 3]) -> Option<bool> {
        let known = self.known(column, row)?;
        Some(chroma(&known.rgb, self.params.dark).is_some_and(|c| {
            let d2: f32 = c.iter().zip(ground).map(|(a, b)| (a - b) * (a - b)).sum();
            d2.sqrt() > self.params.chroma
        }))
    }
}

/// What a cell of the recorded map (`/map`) is: unseen, ground, no-step.
pub const UNSEEN: u8 = 0;
/// See [`UNSEEN`].
pub const GROUND: u8 = 1;
/// See [`UNSEEN`].
pub const NO_STEP: u8 = 2;

impl GroundMap {
    /// The map as Foxglove's grid in `frame_id`, at the latest exposure blended:
    /// per cell its mean colour (`red`, `green`, `blue`), what it is (`class`:
    /// [`UNSEEN`], [`GROUND`], [`NO_STEP`]) and its `confidence`.
    pub fn to_grid(&self, frame_id: &str) -> untether_recording::foxglove::Grid {
        use untether_recording::foxglove::{
            FLOAT32, Grid as Foxglove, PackedElementField, Pose, Time, UINT8, Vector2,
        };
        const STRIDE: usize = 8;
        let g = &self.grid;
        let ground = self.ground_chroma();
        let mut data = vec![0u8; g.columns() * g.rows() * STRIDE];
        for row in 0..g.rows() {
            for column in 0..g.columns() {
                let at = (row * g.columns() + column) * STRIDE;
                let Some(k) = self.known(column, row) else {
                    continue;
                };
                for c in 0..3 {
                    data[at + c] = k.rgb[c].round().clamp(0.0, 255.0) as u8;
                }
                let obstacle = ground.and_then(|gc| self.obstacle(column, row, &gc));
                data[at + 3] = if obstacle == Some(true) {
                    NO_STEP
                } else {
                    GROUND
                };
                data[at + 4..at + 8].copy_from_slice(&k.confidence.to_le_bytes());
            }
        }
        let [x, y] = g.centre(0, 0);
        let half = g.cell() / 2.0;
        let field = |name: &str, offset: u32, numeric_type: u8| PackedElementField {
            name: name.into(),
            offset,
            numeric_type,
        };
        Foxglove {
            timestamp: Time::from_micros(self.now_us),
            frame_id: frame_id.into(),
            pose: Pose::from_wxyz([x - half, y - half, 0.0], [1.0, 0.0, 0.0, 0.0]),
            column_count: g.columns() as u32,
            cell_size: Vector2 {
                x: g.cell(),
                y: g.cell(),
            },
            row_stride: (g.columns() * STRIDE) as u32,
            cell_stride: STRIDE as u32,
            fields: vec![
                field("red", 0, UINT8),
                field("green", 1, UINT8),
                field("blue", 2, UINT8),
                field("class", 3, UINT8),
                field("confidence", 4, FLOAT32),
            ],
            data,
        }
    }
}

/// Each channel's share of a colour's brightness; `None` for one too dark to
/// tell (below `dark`, the channels' sum).
fn chroma(rgb: &[f32; 3], dark: f32) -> Option<[f32; 3]> {
    let sum: f32 = rgb.iter().sum();
    (sum >= dark.max(1e-3)).then(|| rgb.map(|c| c / sum))
}

#[cfg(test)]
mod tests {
    use super::super::rectify::Seen;
    use super::*;

    fn grid() -> Grid {
        Grid::new([0.0, 0.0], 0.02, 10, 10).unwrap()
    }

    /// A frame of the grid that saw `rgb(column, row)` at `footprint` in every
    /// cell.
    fn frame(rgb: impl Fn(usize, usize) -> [f32; 3], footprint: f32) -> Overhead {
        let g = grid();
        Overhead {
            grid: g,
            cells: (0..g.rows())
                .flat_map(|r| (0..g.columns()).map(move |c| (c, r)))
                .map(|(c, r)| {
                    Some(Seen {
                        rgb: rgb(c, r),
                        footprint,
                    })
                })
                .collect(),
        }
    }

    #[test]
    fn views_blend_by_how_finely_they_saw_and_fade_with_age() {
        let mut map = GroundMap::new(grid(), MapParams::default());
        assert_eq!(map.known(0, 0), None, "unseen");
        map.blend(&frame(|_, _| [100.0; 3], 0.01), 0);
        let k = map.known(3, 3).unwrap();
        assert_eq!(k.rgb, [100.0; 3]);
        assert_eq!(k.variance, [0.0; 3]);
        assert!((k.confidence - 1.0).abs() < 1e-6);
        // A coarse view (a pixel of 4 cm over 2 cm cells) counts a quarter.
        map.blend(&frame(|_, _| [200.0; 3], 0.04), 0);
        let k = map.known(3, 3).unwrap();
        assert!((k.rgb[0] - 120.0).abs() < 1e-3, "{k:?}");
        assert!((k.confidence - 1.25).abs() < 1e-6);
        // ((100 − 120)² + 0.25 (200 − 120)²) / 1.25.
        assert!((k.variance[0] - 1600.0).abs() < 1e-2, "{k:?}");
        // 20 s later the old views count 1/e: a new view weighs more.
        map.blend(&frame(|_, _| [50.0; 3], 0.01), 20_000_000);
        let k = map.known(3, 3).unwrap();
        let old = 1.25 / std::f32::consts::E;
        assert!((k.confidence - (old + 1.0)).abs() < 1e-4, "{k:?}");
        assert!((k.rgb[0] - (120.0 * old + 50.0) / (old + 1.0)).abs() < 1e-3);
        // A cell seen once, long ago, has dropped out.
        let mut map = GroundMap::new(grid(), MapParams::default());
        map.blend(&frame(|_, _| [100.0; 3], 0.04), 0);
        map.blend(
            &Overhead {
                cells: vec![None; 100],
                grid: grid(),
            },
            60_000_000,
        );
        assert_eq!(map.known(3, 3), None, "faded below the least confidence");
    }

    /// A red patch on grey ground is an obstacle however the light changes: a
    /// shadow halving the brightness, a white balance 5 % warmer.
    #[test]
    fn patches_are_told_by_chromaticity_through_brightness_and_white_balance() {
        let mut map = GroundMap::new(grid(), MapParams::default());
        let patch = |c: usize, r: usize| (3..6).contains(&c) && (2..5).contains(&r);
        map.blend(
            &frame(
                |c, r| {
                    let (light, warm) = if c < 5 { (0.5, 1.05) } else { (1.2, 1.0) };
                    let rgb = if patch(c, r) {
                        [200.0, 30.0, 30.0]
                    } else {
                        [120.0, 120.0, 116.0]
                    };
                    [rgb[0] * light * warm, rgb[1] * light, rgb[2] * light / warm]
                },
                0.01,
            ),
            0,
        );
        let ground = map.ground_chroma().unwrap();
        for r in 0..10 {
            for c in 0..10 {
                assert_eq!(map.obstacle(c, r, &ground), Some(patch(c, r)), "({c}, {r})");
            }
        }
        // Too dark to tell, even a red cell is ground.
        let mut dark = GroundMap::new(grid(), MapParams::default());
        dark.blend(&frame(|_, _| [30.0, 5.0, 5.0], 0.01), 0);
        assert_eq!(dark.obstacle(0, 0, &ground), Some(false));
    }
}
