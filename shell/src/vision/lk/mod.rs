//! A pyramidal Lucas-Kanade tracker for a few points (Bouguet's, as OpenCV's
//! `calcOpticalFlowPyrLK` runs it), in plain Rust for the board.
//!
//! Each point is tracked from the coarsest level down: at each level the window
//! around the point in the first image, its Scharr derivatives and their 2 × 2
//! covariance (the spatial gradient matrix) are taken once, then the window in the
//! second image is moved by Newton steps on the intensity difference until a step
//! is shorter than [`LkParams::epsilon`], the steps oscillate, or
//! [`LkParams::max_iterations`] is reached; the result, doubled, starts the next
//! finer level. The arithmetic is OpenCV's: bilinear sampling with 14-bit integer
//! weights, intensities kept ×32, derivatives as 16-bit integers, sums in `f32`,
//! so that on the same frames the two agree to a small fraction of a pixel.
//!
//! Unlike OpenCV, derivatives are computed only inside the windows the points
//! need, not over whole images: ten points cost a few thousand pixels a level, not
//! the frame.
//!
//! A point is lost ([`Lost`]) when its window leaves the image, or when the window
//! has too little texture to fix it (the smaller eigenvalue of the gradient matrix,
//! per pixel, below [`LkParams::min_eigenvalue`]).

use super::pyramid::Pyramid;
use super::{Grey, reflect};

/// The tracker's settings; the defaults are OpenCV's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LkParams {
    /// The window's side, pixels (odd).
    pub window: usize,
    /// Levels above the image (0: the image alone).
    pub levels: usize,
    /// Newton steps a level at most.
    pub max_iterations: u32,
    /// A step shorter than this (pixels) ends a level's iterations.
    pub epsilon: f32,
    /// The smallest eigenvalue of the gradient matrix, per window pixel, in
    /// OpenCV's scale, that still tracks.
    pub min_eigenvalue: f32,
}

impl Default for LkParams {
    fn default() -> Self {
        LkParams {
            window: 21,
            levels: 3,
            max_iterations: 30,
            epsilon: 0.01,
            min_eigenvalue: 1e-4,
        }
    }
}

/// Why a point was not tracked.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Lost {
    /// Its window left the image.
    LeftImage,
    /// Its window has too little texture in some direction to fix it.
    Featureless,
}

/// A point's place in the second image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tracked {
    /// x, y, pixels (pixel centres at integers, as OpenCV's).
    pub at: [f32; 2],
    /// The mean absolute intensity difference over the window at `at`, grey levels.
    pub error: f32,
}

/// The bilinear weights' bits.
const W_BITS: i32 = 14;
/// Converts the sums of 14-bit-weighted, ×32 intensities and their derivatives.
const FLT_SCALE: f32 = 1.0 / (1 << 20) as f32;

/// `(x + half) >> n`, OpenCV's `CV_DESCALE`.
fn descale(x: i32, n: i32) -> i32 {
    (x + (1 << (n - 1))) >> n
}

/// A pixel's neighbour index `i` (one past either end at most) reflected into
/// `0..n`, without [`reflect`]'s division.
fn beside(i: i32, n: i32) -> i32 {
    if i < 0 {
        1.min(n - 1)
    } else if i >= n {
        (n - 2).max(0)
    } else {
        i
    }
}

/// One level's image as the tracker reads it: borders reflected.
struct Level<'a>(&'a Grey);

impl Level<'_> {
    fn width(&self) -> i32 {
        self.0.width as i32
    }

    fn height(&self) -> i32 {
        self.0.height as i32
    }

    /// The level at `(x, y)`, reflected inside the image.
    fn at(&self, x: i32, y: i32) -> i32 {
        let (w, h) = (self.width(), self.height());
        let (x, y) = if x >= 0 && x < w && y >= 0 && y < h {
            (x, y)
        } else {
            (
                reflect(x as isize, w as usize) as i32,
                reflect(y as isize, h as usize) as i32,
            )
        };
        i32::from(self.0.pixels[(y * w + x) as usize])
    }

    /// The `side × side` pixels from `(x, y)`: the image's own rows where they lie
    /// inside it, else copied into `spare` (reflected where they leave it).
    fn block<'a>(&'a self, x: i32, y: i32, side: usize, spare: &'a mut Vec<u8>) -> Block<'a> {
        let (w, h) = (self.width(), self.height());
        let n = side as i32;
        if x >= 0 && y >= 0 && x + n <= w && y + n <= h {
            let start = (y * w + x) as usize;
            return Block {
                pixels: &self.0.pixels[start..start + (side - 1) * w as usize + side],
                stride: w as usize,
                side,
            };
        }
        spare.clear();
        for row in y..y + n {
            spare.extend((x..x + n).map(|column| self.at(column, row) as u8));
        }
        Block {
            pixels: spare,
            stride: side,
            side,
        }
    }

    /// The Scharr derivatives at the `side × side` pixels from `(x, y)`, rows top
    /// to bottom, into `grid`: from whole rows where the block and a pixel around it
    /// lie inside the image (as `calcScharrDeriv` runs: the vertical pass, then the
    /// horizontal), pixel by pixel at the borders.
    fn derivatives(&self, x: i32, y: i32, side: usize, grid: &mut Vec<(i32, i32)>) {
        grid.clear();
        let (w, h) = (self.width(), self.height());
        let n = side as i32;
        if x < 1 || y < 1 || x + n >= w || y + n >= h {
            for row in y..y + n {
                grid.extend((x..x + n).map(|column| self.scharr(column, row)));
            }
            return;
        }
        let (mut smooth, mut diff) = (vec![0i32; side + 2], vec![0i32; side + 2]);
        for row in y..y + n {
            let at = |r: i32| {
                let start = (r * w + x - 1) as usize;
                &self.0.pixels[start..start + side + 2]
            };
            let (up, mid, down) = (at(row - 1), at(row), at(row + 1));
            for ((((s, d), &u), &m), &l) in smooth
                .iter_mut()
                .zip(diff.iter_mut())
                .zip(up)
                .zip(mid)
                .zip(down)
            {
                let (u, m, l) = (i32::from(u), i32::from(m), i32::from(l));
                *s = 3 * (u + l) + 10 * m;
                *d = l - u;
            }
            grid.extend(
                smooth
                    .windows(3)
                    .zip(diff.windows(3))
                    .map(|(s, d)| (s[2] - s[0], 3 * (d[0] + d[2]) + 10 * d[1])),
            );
        }
    }

    /// The Scharr derivatives at `(x, y)` (OpenCV's `calcScharrDeriv`: smoothing
    /// `[3 10 3]` across the difference `[-1 0 1]`, reflected borders), zero outside
    /// the image as OpenCV pads them.
    fn scharr(&self, x: i32, y: i32) -> (i32, i32) {
        let (w, h) = (self.width(), self.height());
        if x < 0 || x >= w || y < 0 || y >= h {
            return (0, 0);
        }
        // The neighbours, reflected about the edge (`calcScharrDeriv`'s border).
        let (up, down) = (beside(y - 1, h), beside(y + 1, h));
        let (left, right) = (beside(x - 1, w), beside(x + 1, w));
        let row = |y: i32, x: i32| i32::from(self.0.pixels[(y * w + x) as usize]);
        let smooth = |x: i32| 3 * (row(up, x) + row(down, x)) + 10 * row(y, x);
        let diff = |x: i32| row(down, x) - row(up, x);
        (
            smooth(right) - smooth(left),
            3 * (diff(right) + diff(left)) + 10 * diff(x),
        )
    }
}

/// A square of pixels, rows `stride` apart.
struct Block<'a> {
    pixels: &'a [u8],
    stride: usize,
    side: usize,
}

impl Block<'_> {
    /// Row `y` and the one below it.
    fn rows(&self, y: usize) -> (&[u8], &[u8]) {
        let at = |y: usize| &self.pixels[y * self.stride..y * self.stride + self.side];
        (at(y), at(y + 1))
    }
}

/// The window's `win × win` values ×32, bilinear by `w` from a `(win + 1)²` block.
fn bilinear(block: &Block, win: usize, w: [i32; 4], mut each: impl FnMut(usize, i32)) {
    for y in 0..win {
        let (upper, lower) = block.rows(y);
        for (x, (u, l)) in upper.windows(2).zip(lower.windows(2)).enumerate() {
            let value = i32::from(u[0]) * w[0]
                + i32::from(u[1]) * w[1]
                + i32::from(l[0]) * w[2]
                + i32::from(l[1]) * w[3];
            each(y * win + x, descale(value, W_BITS - 5));
        }
    }
}

/// The 14-bit bilinear weights of the fractions `a`, `b`.
fn weights(a: f32, b: f32) -> [i32; 4] {
    let scale = (1 << W_BITS) as f32;
    let w00 = ((1.0 - a) * (1.0 - b) * scale).round_ties_even() as i32;
    let w01 = (a * (1.0 - b) * scale).round_ties_even() as i32;
    let w10 = ((1.0 - a) * b * scale).round_ties_even() as i32;
    [w00, w01, w10, (1 << W_BITS) - w00 - w01 - w10]
}

/// The pyramidal Lucas-Kanade tracker.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LucasKanade {
    /// Its settings.
    pub params: LkParams,
}

/// The first image's window around a point at one level, and its gradient matrix.
struct Template {
    /// Intensities ×32.
    values: Vec<i16>,
    /// x and y derivatives, interleaved.
    gradients: Vec<i16>,
    a11: f32,
    a12: f32,
    a22: f32,
}

impl LucasKanade {
    /// A tracker with these settings.
    pub fn new(params: LkParams) -> LucasKanade {
        LucasKanade { params }
    }

    /// `image` and its halvings as the tracker uses them: up to `levels` above it,
    /// none whose sides are not larger than the window (OpenCV's rule).
    pub fn pyramid(&self, image: Grey) -> Pyramid {
        Pyramid::build(image, self.params.levels, self.params.window + 1)
    }

    /// Where `points` of the first image are in the second, each found or lost.
    pub fn track(
        &self,
        first: &Pyramid,
        second: &Pyramid,
        points: &[[f32; 2]],
    ) -> Vec<Result<Tracked, Lost>> {
        let top = (first.levels.len().min(second.levels.len()) - 1).min(self.params.levels);
        points
            .iter()
            .map(|&p| self.track_one(first, second, p, top))
            .collect()
    }

    fn track_one(
        &self,
        first: &Pyramid,
        second: &Pyramid,
        point: [f32; 2],
        top: usize,
    ) -> Result<Tracked, Lost> {
        let win = self.params.window as i32;
        let half = (win - 1) as f32 * 0.5;
        let mut guess = [0.0f32; 2];
        for level in (0..=top).rev() {
            let scale = (1.0 / f64::from(1u32 << level)) as f32;
            let start = [point[0] * scale, point[1] * scale];
            guess = if level == top {
                start
            } else {
                [guess[0] * 2.0, guess[1] * 2.0]
            };
            let j = Level(&second.levels[level]);
            // A level that cannot refine the guess hands it on unchanged; only the
            // image's own level decides whether the point is lost (OpenCV's rule).
            let refined = self
                .template(
                    &Level(&first.levels[level]),
                    [start[0] - half, start[1] - half],
                )
                .ok_or(Lost::LeftImage)
                .and_then(|template| {
                    let inverse_det = self.inverse_det(&template)?;
                    let (corner, outcome) = self.refine(
                        &j,
                        &template,
                        inverse_det,
                        [guess[0] - half, guess[1] - half],
                    );
                    guess = [corner[0] + half, corner[1] + half];
                    outcome.map(|()| template)
                });
            if level == 0 {
                let template = refined?;
                let error = self
                    .mismatch(&j, &template, [guess[0] - half, guess[1] - half])
                    .ok_or(Lost::LeftImage)?;
                return Ok(Tracked { at: guess, error });
            }
        }
        unreachable!("level 0 returns")
    }

    /// The inverse of the gradient matrix's determinant, if the window has texture
    /// enough in every direction.
    fn inverse_det(&self, t: &Template) -> Result<f32, Lost> {
        let win = self.params.window as i32;
        let det = t.a11 * t.a22 - t.a12 * t.a12;
        let spread = ((t.a11 - t.a22).powi(2) + 4.0 * t.a12 * t.a12).sqrt();
        let min_eig = (t.a22 + t.a11 - spread) / (2 * win * win) as f32;
        if min_eig < self.params.min_eigenvalue || det < f32::EPSILON {
            Err(Lost::Featureless)
        } else {
            Ok(1.0 / det)
        }
    }

    /// The window whose top-left corner is at `corner` in `image`, sampled
    /// bilinearly, with its derivatives and their covariance; none if it starts
    /// outside the image by more than a window.
    fn template(&self, image: &Level, corner: [f32; 2]) -> Option<Template> {
        let win = self.params.window as i32;
        let (ix, iy) = (corner[0].floor() as i32, corner[1].floor() as i32);
        if ix < -win || ix >= image.width() || iy < -win || iy >= image.height() {
            return None;
        }
        let w = weights(corner[0] - ix as f32, corner[1] - iy as f32);
        let [w00, w01, w10, w11] = w;
        let (n, side) = (self.params.window, self.params.window + 1);
        let mut spare = Vec::new();
        let block = image.block(ix, iy, side, &mut spare);
        let mut values = vec![0i16; n * n];
        bilinear(&block, n, w, |k, v| values[k] = v as i16);
        // The derivatives at the block's pixels, then bilinear like the values.
        let mut grid = Vec::with_capacity(side * side);
        image.derivatives(ix, iy, side, &mut grid);
        let mut gradients = Vec::with_capacity(2 * n * n);
        // Each row's sums exactly in integers, the rows in f32 (as in `refine`).
        let (mut a11, mut a12, mut a22) = (0.0f32, 0.0f32, 0.0f32);
        for rows in grid.windows(2 * side).step_by(side).take(n) {
            let (upper, lower) = rows.split_at(side);
            let (mut r11, mut r12, mut r22) = (0i32, 0i32, 0i32);
            for (u, l) in upper.windows(2).zip(lower.windows(2)) {
                let dx = descale(
                    u[0].0 * w00 + u[1].0 * w01 + l[0].0 * w10 + l[1].0 * w11,
                    W_BITS,
                );
                let dy = descale(
                    u[0].1 * w00 + u[1].1 * w01 + l[0].1 * w10 + l[1].1 * w11,
                    W_BITS,
                );
                gradients.push(dx as i16);
                gradients.push(dy as i16);
                r11 += dx * dx;
                r12 += dx * dy;
                r22 += dy * dy;
            }
            a11 += r11 as f32;
            a12 += r12 as f32;
            a22 += r22 as f32;
        }
        Some(Template {
            values,
            gradients,
            a11: a11 * FLT_SCALE,
            a12: a12 * FLT_SCALE,
            a22: a22 * FLT_SCALE,
        })
    }

    /// The Newton steps that move the window's corner in `image` onto `template`,
    /// from `corner`; the corner where they end, and whether the window stayed in
    /// the image.
    fn refine(
        &self,
        image: &Level,
        template: &Template,
        inverse_det: f32,
        mut corner: [f32; 2],
    ) -> ([f32; 2], Result<(), Lost>) {
        let win = self.params.window as i32;
        let epsilon = f64::from(self.params.epsilon) * f64::from(self.params.epsilon);
        let mut previous = [0.0f32; 2];
        let mut spare = Vec::new();
        for step in 0..self.params.max_iterations {
            let (ix, iy) = (corner[0].floor() as i32, corner[1].floor() as i32);
            if ix < -win || ix >= image.width() || iy < -win || iy >= image.height() {
                return (corner, Err(Lost::LeftImage));
            }
            let w = weights(corner[0] - ix as f32, corner[1] - iy as f32);
            let block = image.block(ix, iy, win as usize + 1, &mut spare);
            // Each row's products summed exactly in integers (21 of them fit 31
            // bits), the rows in f32 as OpenCV sums.
            let (mut b1, mut b2) = (0.0f32, 0.0f32);
            let wanted = template.values.chunks_exact(win as usize);
            let slopes = template.gradients.chunks_exact(2 * win as usize);
            for (y, (wanted, slopes)) in wanted.zip(slopes).enumerate() {
                let (upper, lower) = block.rows(y);
                let (mut r1, mut r2) = (0i32, 0i32);
                let pixels = upper.windows(2).zip(lower.windows(2));
                for (((u, l), &was), g) in pixels.zip(wanted).zip(slopes.chunks_exact(2)) {
                    let value = i32::from(u[0]) * w[0]
                        + i32::from(u[1]) * w[1]
                        + i32::from(l[0]) * w[2]
                        + i32::from(l[1]) * w[3];
                    let diff = descale(value, W_BITS - 5) - i32::from(was);
                    r1 += diff * i32::from(g[0]);
                    r2 += diff * i32::from(g[1]);
                }
                b1 += r1 as f32;
                b2 += r2 as f32;
            }
            let (b1, b2) = (b1 * FLT_SCALE, b2 * FLT_SCALE);
            let delta = [
                (template.a12 * b2 - template.a22 * b1) * inverse_det,
                (template.a12 * b1 - template.a11 * b2) * inverse_det,
            ];
            corner = [corner[0] + delta[0], corner[1] + delta[1]];
            let length = f64::from(delta[0]).powi(2) + f64::from(delta[1]).powi(2);
            if length <= epsilon {
                break;
            }
            if step > 0
                && (delta[0] + previous[0]).abs() < 0.01
                && (delta[1] + previous[1]).abs() < 0.01
            {
                // Oscillating about the answer: take the middle.
                corner = [corner[0] - delta[0] * 0.5, corner[1] - delta[1] * 0.5];
                break;
            }
            previous = delta;
        }
        (corner, Ok(()))
    }

    /// The mean absolute difference between `template` and the window at `corner`
    /// of `image`, grey levels; none if the window left the image.
    fn mismatch(&self, image: &Level, template: &Template, corner: [f32; 2]) -> Option<f32> {
        let win = self.params.window as i32;
        let (ix, iy) = (corner[0].floor() as i32, corner[1].floor() as i32);
        if ix < -win || ix >= image.width() || iy < -win || iy >= image.height() {
            return None;
        }
        let w = weights(corner[0] - ix as f32, corner[1] - iy as f32);
        let mut spare = Vec::new();
        let block = image.block(ix, iy, win as usize + 1, &mut spare);
        let mut sum = 0.0f32;
        bilinear(&block, win as usize, w, |k, value| {
            sum += ((value - i32::from(template.values[k])) as f32).abs();
        });
        Some(sum / (32 * win * win) as f32)
    }
}

#[cfg(test)]
mod tests;
