//! The painted lines' strokes, and a grid over the ground that finds the few a
//! point may lie on, instead of testing all of a course's for every ray.

use super::colour;
use crate::scenario::Line;

/// One straight stroke of a painted line.
pub(super) struct Segment {
    a: [f32; 2],
    b: [f32; 2],
    half_width: f32,
    pub(super) color: [f32; 3],
    /// The scenario's `[[line]]` it is a stroke of.
    pub(super) line: u32,
    /// The box the painted stroke lies in, `[x low, y low, x high, y high]`: most
    /// of the ground is outside it, told by four comparisons.
    bounds: [f32; 4],
}

/// The painted strokes by where they lie: a grid over their bounds, each cell
/// listing (in the scenario's order, so the first painted wins as before) the
/// strokes whose bounds overlap it. A ground point looks at its cell's few
/// strokes instead of all of a course's.
pub(super) struct Strokes {
    segments: Vec<Segment>,
    /// The grid's low corner, m.
    origin: [f32; 2],
    /// Its cells' side, m.
    cell: f32,
    columns: usize,
    rows: usize,
    /// Cell `k`'s strokes: `listed[starts[k]..starts[k + 1]]`, row-major.
    starts: Vec<u32>,
    listed: Vec<u32>,
}

impl Strokes {
    /// The finest cell, m: a stroke is a few centimetres wide.
    const CELL: f32 = 0.1;
    /// At most this many cells along a side, however far the strokes reach.
    const MOST: usize = 256;

    /// The strokes of the scenario's painted `lines`: each polyline's segments.
    pub(super) fn painted(lines: &[Line]) -> Strokes {
        let segments = lines
            .iter()
            .enumerate()
            .flat_map(|(line, l)| {
                l.points.windows(2).map(move |w| {
                    let (a, b) = (w[0].map(|v| v as f32), w[1].map(|v| v as f32));
                    let half_width = 0.5 * l.width as f32;
                    Segment {
                        a,
                        b,
                        half_width,
                        color: colour(l.color),
                        line: line as u32,
                        bounds: [
                            a[0].min(b[0]) - half_width,
                            a[1].min(b[1]) - half_width,
                            a[0].max(b[0]) + half_width,
                            a[1].max(b[1]) + half_width,
                        ],
                    }
                })
            })
            .collect();
        Strokes::new(segments)
    }

    fn new(segments: Vec<Segment>) -> Strokes {
        let mut low = [f32::INFINITY; 2];
        let mut high = [f32::NEG_INFINITY; 2];
        for s in &segments {
            for k in 0..2 {
                low[k] = low[k].min(s.bounds[k]);
                high[k] = high[k].max(s.bounds[k + 2]);
            }
        }
        let (columns, rows, cell) = if segments.is_empty() {
            (0, 0, Self::CELL)
        } else {
            let extent = (high[0] - low[0]).max(high[1] - low[1]);
            let cell = Self::CELL.max(extent / Self::MOST as f32);
            let count = |k: usize| (((high[k] - low[k]) / cell) as usize + 1).min(Self::MOST);
            (count(0), count(1), cell)
        };
        let mut strokes = Strokes {
            segments: Vec::new(),
            origin: low,
            cell,
            columns,
            rows,
            starts: Vec::new(),
            listed: Vec::new(),
        };
        let mut cells = vec![Vec::new(); columns * rows];
        for (i, s) in segments.iter().enumerate() {
            let (c0, r0) = strokes.cell_of(s.bounds[0], s.bounds[1]);
            let (c1, r1) = strokes.cell_of(s.bounds[2], s.bounds[3]);
            for r in r0..=r1 {
                for c in c0..=c1 {
                    cells[r * columns + c].push(i as u32);
                }
            }
        }
        strokes.starts.push(0);
        for listed in cells {
            strokes.listed.extend(listed);
            strokes.starts.push(strokes.listed.len() as u32);
        }
        strokes.segments = segments;
        strokes
    }

    /// The cell `(x, y)` falls in, clamped to the grid.
    fn cell_of(&self, x: f32, y: f32) -> (usize, usize) {
        let at = |v: f32, k: usize, n: usize| {
            (((v - self.origin[k]) / self.cell).max(0.0) as usize).min(n.saturating_sub(1))
        };
        (at(x, 0, self.columns), at(y, 1, self.rows))
    }

    /// The first stroke painted over `(x, y)`, if any.
    pub(super) fn at(&self, x: f32, y: f32) -> Option<&Segment> {
        if self.segments.is_empty()
            || x < self.origin[0]
            || y < self.origin[1]
            || x > self.origin[0] + self.cell * self.columns as f32
            || y > self.origin[1] + self.cell * self.rows as f32
        {
            return None;
        }
        let (c, r) = self.cell_of(x, y);
        let k = r * self.columns + c;
        let listed = &self.listed[self.starts[k] as usize..self.starts[k + 1] as usize];
        listed
            .iter()
            .map(|&i| &self.segments[i as usize])
            .find(|s| s.covers(x, y))
    }
}

impl Segment {
    /// Whether its stroke covers `(x, y)`.
    fn covers(&self, x: f32, y: f32) -> bool {
        let [x0, y0, x1, y1] = self.bounds;
        if x < x0 || x > x1 || y < y0 || y > y1 {
            return false;
        }
        let (dx, dy) = (self.b[0] - self.a[0], self.b[1] - self.a[1]);
        let (px, py) = (x - self.a[0], y - self.a[1]);
        let length2 = dx * dx + dy * dy;
        let t = if length2 > 0.0 {
            ((px * dx + py * dy) / length2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let (ex, ey) = (px - t * dx, py - t * dy);
        ex * ex + ey * ey <= self.half_width * self.half_width
    }
}
