//! The thesis's line detector (3.3), for a white line on darker ground.
//!
//! A pixel is the line's when it is at least [`LineParams::sigmas`] standard
//! deviations brighter than the ground's intensity in the preceding frames (a
//! running variance over about [`LineParams::memory`] frames). The deviation is
//! the ground's own, robustly: 1.4826 times the median absolute deviation from each
//! row's median, which the line, a bright tail of the row, does not move (a plain
//! standard deviation counts the line in it, and a line wide in the band raises the
//! threshold up to the line's own brightness). Only a band of rows
//! across the image is read (where the line is a little ahead of the robot). So
//! that light that changes between frames or across the view (a cloud, a shadow's
//! edge crossing the band) neither hides the line nor turns the ground into line,
//! intensities are taken relative to their row's median: the line is a small part
//! of a row, so the median is the ground's brightness there.
//!
//! In each row of the band, runs of bright pixels narrower than
//! [`LineParams::max_width`] of the image and at least [`LineParams::min_width_px`]
//! wide are the line's crossings of that row (wider runs are sunlit ground or a
//! line seen end-on); crossings in neighbouring rows that lie close together are
//! one line. A line crossing at least [`LineParams::min_rows`] of the band's rows
//! is seen; a straight line fitted through its crossings gives its offset from the
//! image's centre at the band's middle row, and its slant. Of several lines, the one
//! nearest to where the line was last seen is followed (the nearest to the centre
//! if none was).

use untether_core::camera::PixelFormat;

use super::{Grey, ImageError};
use crate::camera::Frame;

/// The detector's settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LineParams {
    /// The band's middle row, as a fraction of the image's height from the top.
    pub band_centre: f64,
    /// The band's height, a fraction of the image's.
    pub band_height: f64,
    /// How many standard deviations above the running mean a line's pixel is.
    pub sigmas: f64,
    /// The running statistics' memory, frames (an exponential average's time
    /// constant).
    pub memory: f64,
    /// The narrowest run of bright pixels that crosses a row as a line, pixels.
    pub min_width_px: usize,
    /// The widest, as a fraction of the image's width.
    pub max_width: f64,
    /// The fraction of the band's rows a line must cross to be seen.
    pub min_rows: f64,
    /// The least a line's pixel is brighter than its row's median, times (paint
    /// on pavement; the threshold never falls below it, even when the view holds
    /// nothing but ground).
    pub min_contrast: f64,
    /// How far a line's crossings may stray from a straight line, pixels (and a
    /// quarter of its width more).
    pub max_stray_px: f64,
    /// The ground beside a crossing, a crossing's width each side: the darker
    /// side's mean is at least this fraction of the brighter's.
    pub side_balance: f64,
}

impl Default for LineParams {
    fn default() -> Self {
        LineParams {
            band_centre: 0.5,
            band_height: 0.2,
            sigmas: 2.5,
            memory: 30.0,
            min_width_px: 3,
            max_width: 0.25,
            min_rows: 0.5,
            min_contrast: 1.35,
            max_stray_px: 3.0,
            side_balance: 0.7,
        }
    }
}

/// A line seen in a frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Line {
    /// Where it crosses the band's middle row, from the image's centre column,
    /// pixels (positive: right of the centre).
    pub offset_px: f64,
    /// Its slant: pixels it moves right per pixel down the image.
    pub slant: f64,
    /// The band's rows it crosses.
    pub rows: usize,
}

/// What one frame showed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sighting {
    /// The line followed, if one is seen.
    pub line: Option<Line>,
    /// How many lines the band holds.
    pub lines: usize,
    /// The intensity a line's pixel reached in this frame, the band's rows' mean.
    pub threshold: f64,
}

/// Why a frame cannot be read.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum LineError {
    /// The band does not fit the image.
    #[error("a band of rows {top}..{bottom} does not fit an image {height} rows high")]
    Band {
        /// First row.
        top: usize,
        /// Row past the last.
        bottom: usize,
        /// The image's height.
        height: usize,
    },
}

/// The ground's spread relative to each row's median (its brightness there): the
/// variance of `pixel / median`, robustly (from the median absolute deviation).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Relative {
    variance: f64,
}

/// The standard deviation of a normal distribution per unit of its median absolute
/// deviation.
const MAD_TO_SIGMA: f64 = 1.4826;

/// A row's median and its spread relative to it (`MAD_TO_SIGMA` × its median
/// absolute deviation / its median), from its histogram; none for a black row.
fn row_statistics(row: &[u8], histogram: &mut [u32; 256]) -> Option<(f64, f64)> {
    histogram.fill(0);
    for &p in row {
        histogram[usize::from(p)] += 1;
    }
    let half = row.len().div_ceil(2) as u32;
    let (mut below, mut median) = (0u32, 0usize);
    for (level, &count) in histogram.iter().enumerate() {
        below += count;
        median = level;
        if below >= half {
            break;
        }
    }
    if median == 0 {
        return None;
    }
    // The median deviation: levels within `d` of the median hold half the row.
    let (mut within, mut mad) = (histogram[median], 0usize);
    while within < half {
        mad += 1;
        within += histogram.get(median + mad).copied().unwrap_or(0);
        if mad <= median {
            within += histogram[median - mad];
        }
    }
    let m = median as f64;
    Some((m, MAD_TO_SIGMA * mad as f64 / m))
}

/// A run of bright pixels in one row: its centre column and its row.
#[derive(Clone, Copy, Debug)]
struct Crossing {
    row: usize,
    centre: f64,
    width: usize,
}

/// Crossings in neighbouring rows, close together: one line's.
#[derive(Clone, Debug)]
struct Track {
    crossings: Vec<Crossing>,
}

impl Track {
    fn last(&self) -> Crossing {
        self.crossings[self.crossings.len() - 1]
    }

    /// The straight line `x = offset + slant · (row − middle)` through the
    /// crossings, and how far they stray from it (RMS, pixels).
    fn fit(&self, middle: f64) -> (f64, f64, f64) {
        let n = self.crossings.len() as f64;
        let my = self.crossings.iter().map(|c| c.row as f64).sum::<f64>() / n;
        let mx = self.crossings.iter().map(|c| c.centre).sum::<f64>() / n;
        let (mut sxy, mut syy) = (0.0, 0.0);
        for c in &self.crossings {
            let dy = c.row as f64 - my;
            sxy += dy * (c.centre - mx);
            syy += dy * dy;
        }
        let slant = if syy > 0.0 { sxy / syy } else { 0.0 };
        let stray = self
            .crossings
            .iter()
            .map(|c| (c.centre - mx - slant * (c.row as f64 - my)).powi(2))
            .sum::<f64>();
        (mx + slant * (middle - my), slant, (stray / n).sqrt())
    }

    /// The crossings' mean width, pixels.
    fn width(&self) -> f64 {
        self.crossings.iter().map(|c| c.width as f64).sum::<f64>() / self.crossings.len() as f64
    }
}

/// The line detector, with the statistics of the frames it has seen.
#[derive(Clone, Debug)]
pub struct LineDetector {
    params: LineParams,
    running: Option<Relative>,
    last: Option<f64>,
}

impl LineDetector {
    /// A detector that has seen no frame.
    pub fn new(params: LineParams) -> LineDetector {
        LineDetector {
            params,
            running: None,
            last: None,
        }
    }

    /// Its settings.
    pub fn params(&self) -> &LineParams {
        &self.params
    }

    /// The rows of an image `height` high that the band covers.
    pub fn band(&self, height: usize) -> std::ops::Range<usize> {
        let rows = ((self.params.band_height * height as f64).round() as usize).clamp(1, height);
        let centre = (self.params.band_centre * height as f64).round() as usize;
        let top = centre.saturating_sub(rows / 2).min(height - rows);
        top..top + rows
    }

    /// The line in a camera frame, only its band converted to grey (as the board
    /// does: a third of the work of the whole frame's).
    pub fn detect_frame(&mut self, frame: &Frame) -> Result<Sighting, ImageError> {
        let (width, height) = (frame.width as usize, frame.height as usize);
        let per_pixel = match frame.format {
            PixelFormat::Rgb8 => 3,
            PixelFormat::Grey8 => 1,
        };
        super::check(frame.pixels.len(), width, height, per_pixel)?;
        let rows = self.band(height);
        let bytes = &frame.pixels[rows.start * width * per_pixel..rows.end * width * per_pixel];
        let band = match frame.format {
            PixelFormat::Rgb8 => Grey::from_rgb(width, rows.len(), bytes)?,
            PixelFormat::Grey8 => Grey::from_grey(width, rows.len(), bytes.to_vec())?,
        };
        Ok(self
            .detect_band(&band.pixels, width, height, rows.start)
            .expect("the band is cut from the frame"))
    }

    /// The line in `image`, reading only its band.
    pub fn detect(&mut self, image: &Grey) -> Sighting {
        let rows = self.band(image.height);
        let band = &image.pixels[rows.start * image.width..rows.end * image.width];
        self.detect_band(band, image.width, image.height, rows.start)
            .expect("the band is cut from the image")
    }

    /// The line in a band of `width`-pixel rows that starts at row `top` of an image
    /// `height` rows high (the band alone converted to grey, as the board does).
    pub fn detect_band(
        &mut self,
        band: &[u8],
        width: usize,
        height: usize,
        top: usize,
    ) -> Result<Sighting, LineError> {
        let rows = band.len() / width.max(1);
        if width == 0 || rows == 0 || band.len() != rows * width || top + rows > height {
            return Err(LineError::Band {
                top,
                bottom: top + rows,
                height,
            });
        }
        // Each row's median, and this frame's statistics relative to them.
        let mut histogram = [0u32; 256];
        let rows_seen: Vec<Option<(f64, f64)>> = band
            .chunks_exact(width)
            .map(|row| row_statistics(row, &mut histogram))
            .collect();
        let lit: Vec<(f64, f64)> = rows_seen.iter().flatten().copied().collect();
        let now = (!lit.is_empty()).then(|| Relative {
            variance: lit.iter().map(|r| r.1 * r.1).sum::<f64>() / lit.len() as f64,
        });
        let before = self.running.or(now);
        let relative = before.map_or(f64::INFINITY, |b| {
            (1.0 + self.params.sigmas * b.variance.sqrt()).max(self.params.min_contrast)
        });
        let max_width = (self.params.max_width * width as f64) as usize;
        let mut tracks: Vec<Track> = Vec::new();
        // Rows a line may skip (where a shadow's edge crosses it, say).
        let max_gap = (rows / 8).max(3);
        let mut threshold = 0.0;
        for (r, (row, seen)) in band.chunks_exact(width).zip(&rows_seen).enumerate() {
            let Some((median, _)) = *seen else {
                continue;
            };
            // A pixel is bright when above this row's threshold, an integer level.
            let row_threshold = median * relative;
            threshold += row_threshold / rows as f64;
            let level = row_threshold.floor().clamp(0.0, 255.0) as u8;
            let mut x = 0;
            while x < width {
                if row[x] <= level {
                    x += 1;
                    continue;
                }
                let start = x;
                while x < width && row[x] > level {
                    x += 1;
                }
                let run = x - start;
                // A line has ground on both sides, alike (a run cut by the image's
                // edge, or bounded by a shadow's, does not).
                let beside = |from: usize, to: usize| {
                    let side = &row[from..to];
                    side.iter().map(|&p| f64::from(p)).sum::<f64>() / side.len().max(1) as f64
                };
                let grounded = start > 0 && x < width && {
                    let (left, right) = (
                        beside(start.saturating_sub(run), start),
                        beside(x, (x + run).min(width)),
                    );
                    left.min(right) >= self.params.side_balance * left.max(right)
                };
                if grounded && run >= self.params.min_width_px && run <= max_width {
                    let crossing = Crossing {
                        row: r,
                        centre: (start + x - 1) as f64 / 2.0,
                        width: run,
                    };
                    join(&mut tracks, crossing, max_gap);
                }
            }
        }
        if let Some(now) = now {
            self.running = Some(match self.running {
                None => now,
                Some(r) => {
                    let a = 1.0 / self.params.memory.max(1.0);
                    Relative {
                        variance: r.variance + a * (now.variance - r.variance),
                    }
                }
            });
        }
        mend(&mut tracks, max_gap);
        let needed = (self.params.min_rows * rows as f64).ceil() as usize;
        let middle = (rows - 1) as f64 / 2.0;
        let centre = (width - 1) as f64 / 2.0;
        let lines: Vec<Line> = tracks
            .iter()
            .filter(|t| t.crossings.len() >= needed.max(2))
            .filter_map(|t| {
                let (x, slant, stray) = t.fit(middle);
                // Painted lines are straight over the band; chains of the ground's
                // bright grain are not.
                (stray <= self.params.max_stray_px + 0.25 * t.width()).then_some(Line {
                    offset_px: x - centre,
                    slant,
                    rows: t.crossings.len(),
                })
            })
            .collect();
        let from = self.last.unwrap_or(0.0);
        let line = lines.iter().copied().min_by(|a, b| {
            (a.offset_px - from)
                .abs()
                .total_cmp(&(b.offset_px - from).abs())
        });
        if let Some(l) = line {
            self.last = Some(l.offset_px);
        }
        Ok(Sighting {
            line,
            lines: lines.len(),
            threshold,
        })
    }
}

/// Joins tracks that are one line broken where a few rows lost it (a shadow's
/// edge crossing the band): one ends where the other begins, within `max_gap`
/// rows, and each one's straight line meets the other's end.
fn mend(tracks: &mut Vec<Track>, max_gap: usize) {
    tracks.sort_by_key(|t| t.crossings[0].row);
    'again: loop {
        for i in 0..tracks.len() {
            for j in i + 1..tracks.len() {
                let (a, b) = (&tracks[i], &tracks[j]);
                let (end, begin) = (a.last(), b.crossings[0]);
                if a.crossings.len() < 3
                    || b.crossings.len() < 3
                    || begin.row + 2 < end.row
                    || begin.row > end.row + max_gap
                {
                    continue;
                }
                let reach = a.width().max(b.width()).max(4.0);
                let (a_there, _, _) = a.fit(begin.row as f64);
                let (b_there, _, _) = b.fit(end.row as f64);
                if (a_there - begin.centre).abs() <= reach && (b_there - end.centre).abs() <= reach
                {
                    let b = tracks.remove(j);
                    let end = tracks[i].last().row;
                    tracks[i]
                        .crossings
                        .extend(b.crossings.into_iter().filter(|c| c.row > end));
                    continue 'again;
                }
            }
        }
        return;
    }
}

/// Adds `crossing` to the track whose last crossing, at most `max_gap` rows above,
/// is the latest and then the nearest within reach (the wider crossing's width,
/// and a pixel more for each row between), or starts a track. A crossing a few pixels from a track's
/// crossing in the same row is a piece of it (a line split by a dark speck): the
/// two become one.
fn join(tracks: &mut Vec<Track>, crossing: Crossing, max_gap: usize) {
    let span = |c: &Crossing| {
        let half = (c.width as f64 - 1.0) / 2.0;
        (c.centre - half, c.centre + half)
    };
    let (start, end) = span(&crossing);
    if let Some(piece) = tracks.iter_mut().find_map(|t| {
        let last = t.crossings.last_mut()?;
        let (s, e) = span(last);
        let apart = (start - e).max(s - end);
        let close = (0.25 * last.width.max(crossing.width) as f64).max(4.0);
        (last.row == crossing.row && apart <= close).then_some(last)
    }) {
        let (s, e) = span(piece);
        let (s, e) = (s.min(start), e.max(end));
        piece.centre = (s + e) / 2.0;
        piece.width = (e - s) as usize + 1;
        return;
    }
    let reach = |c: &Crossing| {
        let gap = (crossing.row - c.row) as f64;
        (c.width.max(crossing.width) as f64).max(4.0) + gap - 1.0
    };
    let nearest = tracks
        .iter_mut()
        .filter(|t| {
            let last = t.last();
            last.row < crossing.row
                && crossing.row - last.row <= max_gap
                && (last.centre - crossing.centre).abs() <= reach(&last)
        })
        .min_by(|a, b| {
            // The track extended most recently, then the nearest: a line's
            // crossings stay together rather than alternate with a speck's track.
            let key = |t: &Track| {
                (
                    crossing.row - t.last().row,
                    (t.last().centre - crossing.centre).abs(),
                )
            };
            let (ka, kb) = (key(a), key(b));
            ka.0.cmp(&kb.0).then(ka.1.total_cmp(&kb.1))
        });
    match nearest {
        Some(track) => track.crossings.push(crossing),
        None => tracks.push(Track {
            crossings: vec![crossing],
        }),
    }
}

#[cfg(test)]
mod tests;
