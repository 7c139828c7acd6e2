//! One frame's view of the ground, rectified onto an overhead grid (thesis 5.3.1):
//! every cell whose centre the camera saw is projected through the camera model,
//! its distortion included, and sampled from the image there (bilinear), with how
//! finely the camera saw it: the ground one pixel covers at that cell, which a map
//! blending frames weighs them by.
//!
//! A cell counts as seen when its centre lies in front of the camera, within the
//! rectangle of undistorted directions the image's border bounds (so that a
//! distortion polynomial folding far points back into the image cannot paint
//! them), within `range` of the camera, and projects inside the image. Plain Rust
//! over the pixel buffer: the board runs it at frame rate.

use untether_core::Isometry3;
use untether_core::camera::Lens;

use crate::vision::ImageError;

/// A square grid on the ground plane, world x and y: cell `(column, row)` spans
/// `origin + [column, row] · cell` to one cell further.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Grid {
    origin: [f64; 2],
    cell: f64,
    columns: usize,
    rows: usize,
}

/// Why a grid cannot be made.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum GridError {
    /// The cell's side is not a positive length.
    #[error("a grid cell of {0} m: its side is a length above 0")]
    Cell(f64),
    /// The origin is not a point.
    #[error("a grid origin of {0:?}: finite coordinates, m")]
    Origin([f64; 2]),
    /// Too many cells, or none.
    #[error("a grid of {columns} × {rows} cells: 1 to {} a side", Grid::MOST)]
    Size {
        /// Cells along x.
        columns: usize,
        /// Cells along y.
        rows: usize,
    },
}

impl Grid {
    /// The most cells along a side: 4096 (82 m at 2 cm).
    pub const MOST: usize = 4096;

    /// A grid of `columns × rows` cells of side `cell`, m, from `origin`.
    pub fn new(
        origin: [f64; 2],
        cell: f64,
        columns: usize,
        rows: usize,
    ) -> Result<Grid, GridError> {
        if !(cell.is_finite() && cell > 0.0) {
            return Err(GridError::Cell(cell));
        }
        if !origin.iter().all(|v| v.is_finite()) {
            return Err(GridError::Origin(origin));
        }
        if !(1..=Self::MOST).contains(&columns) || !(1..=Self::MOST).contains(&rows) {
            return Err(GridError::Size { columns, rows });
        }
        Ok(Grid {
            origin,
            cell,
            columns,
            rows,
        })
    }

    /// Cells along x.
    pub fn columns(&self) -> usize {
        self.columns
    }

    /// Cells along y.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// A cell's side, m.
    pub fn cell(&self) -> f64 {
        self.cell
    }

    /// The centre of cell `(column, row)`, m.
    pub fn centre(&self, column: usize, row: usize) -> [f64; 2] {
        [
            self.origin[0] + (column as f64 + 0.5) * self.cell,
            self.origin[1] + (row as f64 + 0.5) * self.cell,
        ]
    }

    /// The cell `(x, y)` lies in, if the grid covers it.
    pub fn cell_of(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        // Truncation is the floor here, and cheaper than one (a library call
        // on the board's CPU).
        let at = |v: f64, k: usize, n: usize| {
            let i = (v - self.origin[k]) / self.cell;
            (i >= 0.0 && i < n as f64).then_some(i as usize)
        };
        Some((at(x, 0, self.columns)?, at(y, 1, self.rows)?))
    }

    /// The cells whose centres lie within `range` of `(x, y)`'s column and row
    /// (a square): `(columns, rows)`, empty where the grid does not reach.
    fn around(
        &self,
        x: f64,
        y: f64,
        range: f64,
    ) -> (std::ops::Range<usize>, std::ops::Range<usize>) {
        let span = |v: f64, k: usize, n: usize| {
            let low = ((v - range - self.origin[k]) / self.cell - 0.5)
                .ceil()
                .max(0.0);
            let high = ((v + range - self.origin[k]) / self.cell - 0.5).floor() + 1.0;
            let high = high.clamp(0.0, n as f64);
            (low.min(high) as usize)..(high as usize)
        };
        (span(x, 0, self.columns), span(y, 1, self.rows))
    }
}

/// A cell as one frame saw it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Seen {
    /// Its colour, red, green, blue in 0–255 (bilinear between the pixels).
    pub rgb: [f32; 3],
    /// The ground one pixel covers there, m: the footprint's longer side (the
    /// distance over the focal length, over the sine of the grazing angle).
    pub footprint: f32,
}

/// One frame rectified onto a grid: its cells row by row (`row · columns +
/// column`), `None` where the camera did not see.
#[derive(Clone, Debug, PartialEq)]
pub struct Overhead {
    /// The grid.
    pub grid: Grid,
    /// What the frame showed of each cell.
    pub cells: Vec<Option<Seen>>,
}

impl Overhead {
    /// What the frame showed of cell `(column, row)`.
    pub fn at(&self, column: usize, row: usize) -> Option<Seen> {
        (column < self.grid.columns && row < self.grid.rows)
            .then(|| self.cells[row * self.grid.columns + column])
            .flatten()
    }

    /// The cells seen.
    pub fn seen(&self) -> usize {
        self.cells.iter().filter(|c| c.is_some()).count()
    }
}

/// Points along each side of the image whose undistorted directions bound the
/// directions a cell may have to be seen.
const BORDER_SAMPLES: usize = 16;

/// The rectangle of normalised (undistorted) image coordinates every direction
/// inside the image's border covers: `[x low, x high, y low, y high]`.
fn view_bounds(lens: &Lens) -> [f64; 4] {
    let (w, h) = (f64::from(lens.width) - 1.0, f64::from(lens.height) - 1.0);
    let normalised = |u: f64, v: f64| {
        let (x, y) = lens.undistort((u - lens.cx) / lens.fx, (v - lens.cy) / lens.fy);
        (x, y)
    };
    let mut bounds = [
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
    ];
    for k in 0..=BORDER_SAMPLES {
        let s = k as f64 / BORDER_SAMPLES as f64;
        bounds[0] = bounds[0].max(normalised(0.0, s * h).0);
        bounds[1] = bounds[1].min(normalised(w, s * h).0);
        bounds[2] = bounds[2].max(normalised(s * w, 0.0).1);
        bounds[3] = bounds[3].min(normalised(s * w, h).1);
    }
    bounds
}

/// Rectifies the RGB image `rgb` (`lens.width × lens.height`, three bytes a
/// pixel) taken by the camera whose optical frame is at `camera` in the world onto
/// `grid` on the ground plane at height `ground_z`, out to `range` m from the
/// camera.
pub fn rectify(
    rgb: &[u8],
    lens: &Lens,
    camera: &Isometry3,
    ground_z: f64,
    grid: &Grid,
    range: f64,
) -> Result<Overhead, ImageError> {
    let (width, height) = (lens.width as usize, lens.height as usize);
    let expected = width
        .checked_mul(height)
        .and_then(|n| n.checked_mul(3))
        .filter(|&n| n == rgb.len() && width >= 2 && height >= 2);
    if expected.is_none() {
        return Err(ImageError::Size {
            got: rgb.len(),
            width,
            height,
            per_pixel: 3,
        });
    }
    let mut cells = vec![None; grid.columns * grid.rows];
    let origin = camera.translation.vector;
    let (ox, oy, oz) = (origin.x, origin.y, origin.z);
    let to_optical = camera.inverse();
    let [x_low, x_high, y_low, y_high] = view_bounds(lens);
    let (fx, fy) = (lens.fx, lens.fy);
    let (columns, rows) = grid.around(ox, oy, range);
    for row in rows {
        for column in columns.clone() {
            let [x, y] = grid.centre(column, row);
            let (dx, dy, dz) = (x - ox, y - oy, ground_z - oz);
            let distance = (dx * dx + dy * dy + dz * dz).sqrt();
            if distance > range || dz >= 0.0 {
                continue;
            }
            let q = optical_of(&to_optical, x, y, ground_z);
            let depth = q.z;
            if depth <= 1e-9 {
                continue;
            }
            let (nx, ny) = (q.x / depth, q.y / depth);
            if nx < x_low || nx > x_high || ny < y_low || ny > y_high {
                continue;
            }
            let Some([u, v]) = lens.project(&q) else {
                continue;
            };
            let (u, v) = (u, v);
            if !(u >= 0.0 && v >= 0.0 && u <= (width - 1) as f64 && v <= (height - 1) as f64) {
                continue;
            }
            // The grazing angle's sine is the ray's steepness.
            let footprint = distance / (fx.min(fy) * (-dz / distance));
            cells[row * grid.columns + column] = Some(Seen {
                rgb: bilinear(rgb, width, height, u, v),
                footprint: footprint as f32,
            });
        }
    }
    Ok(Overhead { grid: *grid, cells })
}

/// The ground point `(x, y, z)` in the optical frame (`to_optical`: world →
/// optical).
fn optical_of(to_optical: &Isometry3, x: f64, y: f64, z: f64) -> untether_core::Vector3 {
    (to_optical * nalgebra::Point3::new(x, y, z)).coords
}

/// The colour at `(u, v)` (inside the image), bilinear between its four pixels.
fn bilinear(rgb: &[u8], width: usize, height: usize, u: f64, v: f64) -> [f32; 3] {
    let (u0, v0) = ((u as usize).min(width - 2), (v as usize).min(height - 2));
    let (fu, fv) = ((u - u0 as f64) as f32, (v - v0 as f64) as f32);
    let at = |du: usize, dv: usize, c: usize| f32::from(rgb[3 * ((v0 + dv) * width + u0 + du) + c]);
    std::array::from_fn(|c| {
        let top = at(0, 0, c) * (1.0 - fu) + at(1, 0, c) * fu;
        let bottom = at(0, 1, c) * (1.0 - fu) + at(1, 1, c) * fu;
        top * (1.0 - fv) + bottom * fv
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use untether_core::{UnitQuaternion, Vector3};

    /// A 320 × 240 camera of focal length `f`, pixels.
    fn lens(f: f64, distortion: [f64; 5]) -> Lens {
        Lens {
            width: 320,
            height: 240,
            fx: f,
            fy: f,
            cx: 161.0,
            cy: 118.5,
            distortion,
        }
    }

    /// The optical frame 0.3 m above the origin, looking along world x, pitched
    /// `pitch` rad down (optical z forward, x right, y down).
    fn camera(pitch: f64) -> Isometry3 {
        let pitched = UnitQuaternion::from_euler_angles(0.0, pitch, 0.0);
        Isometry3::from_parts(
            Vector3::new(0.0, 0.0, 0.3).into(),
            pitched * untether_core::camera::optical_in_link(),
        )
    }

    /// The ground's colour at `(x, y)`: linear in both, so bilinear sampling of
    /// a camera's view of it returns it.
    fn pattern(x: f64, y: f64) -> [f64; 3] {
        [40.0 + 80.0 * x, 128.0 + 100.0 * y, 90.0]
    }

    /// What the camera sees of the pattern: each pixel's ray cast onto the ground.
    fn view(lens: &Lens, camera: &Isometry3) -> Vec<u8> {
        let mut rgb = Vec::with_capacity(3 * 320 * 240);
        for v in 0..lens.height {
            for u in 0..lens.width {
                let ray = camera.rotation * lens.ray(f64::from(u), f64::from(v));
                let o = camera.translation.vector;
                let s = -o.z / ray.z;
                let (x, y) = (o.x + s * ray.x, o.y + s * ray.y);
                let colour = if ray.z < 0.0 { pattern(x, y) } else { [0.0; 3] };
                rgb.extend(colour.map(|c| c.round().clamp(0.0, 255.0) as u8));
            }
        }
        rgb
    }

    fn grid() -> Grid {
        Grid::new([-1.0, -1.5], 0.02, 150, 150).unwrap()
    }

    #[test]
    fn every_cell_seen_is_sampled_where_the_camera_model_puts_it() {
        let lens = lens(280.0, [-0.25, 0.08, 0.001, -0.002, 0.0]);
        let camera = camera(0.5);
        let image = view(&lens, &camera);
        let overhead = rectify(&image, &lens, &camera, 0.0, &grid(), 3.0).unwrap();
        assert!(overhead.seen() > 2000, "{} cells seen", overhead.seen());
        let mut worst = 0.0f64;
        for row in 0..overhead.grid.rows() {
            for column in 0..overhead.grid.columns() {
                if let Some(seen) = overhead.at(column, row) {
                    let [x, y] = overhead.grid.centre(column, row);
                    let truth = pattern(x, y);
                    for (got, want) in seen.rgb.iter().zip(truth) {
                        worst = worst.max((f64::from(*got) - want).abs());
                    }
                }
            }
        }
        // The image's own rounding, and the pattern's change across a pixel far off.
        assert!(worst < 1.5, "{worst} levels off the pattern");
        // Ahead and in view; behind; off to the side beyond the view.
        let seen = |x: f64, y: f64| {
            let (c, r) = overhead.grid.cell_of(x, y).unwrap();
            overhead.at(c, r)
        };
        assert!(seen(0.6, 0.0).is_some());
        assert!(seen(-0.3, 0.0).is_none());
        assert!(seen(0.6, 1.2).is_none());
        // Farther ground is seen more coarsely.
        let (near, far) = (seen(0.5, 0.0).unwrap(), seen(1.0, 0.0).unwrap());
        assert!(far.footprint > 2.0 * near.footprint, "{near:?} {far:?}");
        assert!((0.001..0.01).contains(&near.footprint), "{near:?}");
    }

    /// A distortion that folds directions far outside the view back into the image
    /// does not paint the ground there.
    #[test]
    fn ground_outside_the_view_is_not_painted_by_a_folding_distortion() {
        // r_d = r (1 − 0.6 r²) rises to r = 0.75 (the image's corners lie at
        // r_d = 0.44), then falls: a direction at r = 1.35 lands at r_d = −0.12,
        // inside the image on the other side.
        let lens = lens(450.0, [-0.6, 0.0, 0.0, 0.0, 0.0]);
        let camera = camera(0.5);
        let image = view(&lens, &camera);
        let overhead = rectify(&image, &lens, &camera, 0.0, &grid(), 3.0).unwrap();
        let bounds = view_bounds(&lens);
        let g = grid();
        let folded = (0..g.rows())
            .flat_map(|row| (0..g.columns()).map(move |column| g.centre(column, row)))
            .filter(|&[x, y]| {
                let q = optical_of(&camera.inverse(), x, y, 0.0);
                let outside = (q.x / q.z).abs() > bounds[1];
                let inside = lens
                    .project(&q)
                    .is_some_and(|[u, v]| (0.0..319.0).contains(&u) && (0.0..239.0).contains(&v));
                q.z > 0.0 && outside && inside
            })
            .count();
        assert!(
            folded > 100,
            "{folded} cells the distortion folds into view"
        );
        for row in 0..overhead.grid.rows() {
            for column in 0..overhead.grid.columns() {
                if overhead.at(column, row).is_none() {
                    continue;
                }
                let [x, y] = overhead.grid.centre(column, row);
                let q = optical_of(&camera.inverse(), x, y, 0.0);
                let (nx, ny) = ((q.x / q.z), (q.y / q.z));
                assert!(
                    nx >= bounds[0] && nx <= bounds[1] && ny >= bounds[2] && ny <= bounds[3],
                    "({x:.2}, {y:.2}) painted from outside the view"
                );
            }
        }
        assert!(overhead.seen() > 1000);
    }

    #[test]
    fn a_wrong_buffer_and_a_bad_grid_are_named() {
        let lens = lens(280.0, [0.0; 5]);
        assert_eq!(
            rectify(&[0u8; 10], &lens, &camera(0.5), 0.0, &grid(), 3.0),
            Err(ImageError::Size {
                got: 10,
                width: 320,
                height: 240,
                per_pixel: 3
            })
        );
        assert_eq!(Grid::new([0.0; 2], 0.0, 10, 10), Err(GridError::Cell(0.0)));
        assert_eq!(
            Grid::new([f64::NAN, 0.0], 0.02, 10, 10).map_err(|e| e.to_string()),
            Err("a grid origin of [NaN, 0.0]: finite coordinates, m".into())
        );
        assert_eq!(
            Grid::new([0.0; 2], 0.02, 0, 10),
            Err(GridError::Size {
                columns: 0,
                rows: 10
            })
        );
        let g = grid();
        assert_eq!(g.cell_of(-1.0, -1.5), Some((0, 0)));
        assert_eq!(g.cell_of(1.99, 1.49), Some((149, 149)));
        assert_eq!(g.cell_of(2.01, 0.0), None);
        assert_eq!(g.cell_of(0.0, -1.51), None);
    }
}
