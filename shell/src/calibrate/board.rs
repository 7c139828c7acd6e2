//! The chessboard: its pattern, and its corners found in an image, refined, and put
//! in the board's own order (so that a pose from them is in the board's frame).

use opencv::core::{self, Mat, Point2f, Point3f, Size, TermCriteria, Vector};
use opencv::prelude::*;
use opencv::{calib3d, imgproc};
use untether_core::camera::PixelFormat;

use super::intrinsics::CalibrationError;
use crate::camera::Frame;

/// A chessboard: its inner corners along its two sides, and its squares' side.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Board {
    /// Inner corners along the board's width and height (OpenCV's pattern size).
    pub corners: (u32, u32),
    /// A square's side, m.
    pub square: f64,
}

impl Board {
    /// Parses `9x6` (inner corners) and a square side.
    pub fn parse(pattern: &str, square: f64) -> Result<Board, CalibrationError> {
        let bad = || {
            CalibrationError::BadBoard(format!("{pattern:?}: expected WxH inner corners, e.g. 9x6"))
        };
        let (w, h) = pattern.split_once(['x', 'X']).ok_or_else(bad)?;
        let (w, h): (u32, u32) = (
            w.trim().parse().map_err(|_| bad())?,
            h.trim().parse().map_err(|_| bad())?,
        );
        if w < 2 || h < 2 || w > 64 || h > 64 {
            return Err(CalibrationError::BadBoard(format!(
                "{pattern:?}: each side 2 … 64 inner corners"
            )));
        }
        if !(square.is_finite() && square > 0.0 && square < 1.0) {
            return Err(CalibrationError::BadBoard(format!(
                "--square {square}: a square's side in metres, in (0, 1)"
            )));
        }
        Ok(Board {
            corners: (w, h),
            square,
        })
    }

    fn size(&self) -> Size {
        Size::new(self.corners.0 as i32, self.corners.1 as i32)
    }

    /// The inner corners on the board, m (z = 0), row by row as OpenCV finds them.
    pub(crate) fn points(&self) -> Vector<Point3f> {
        let (w, h) = self.corners;
        (0..h)
            .flat_map(|j| (0..w).map(move |i| (i, j)))
            .map(|(i, j)| {
                Point3f::new(
                    (f64::from(i) * self.square) as f32,
                    (f64::from(j) * self.square) as f32,
                    0.0,
                )
            })
            .collect()
    }
}

/// A frame's pixels as an 8-bit grey image.
pub fn grey(frame: &Frame) -> Result<Mat, CalibrationError> {
    let flat = Mat::from_slice(&frame.pixels)?;
    let channels = frame.format.bytes() as i32;
    let shaped = flat.reshape(channels, frame.height as i32)?;
    let mut grey = Mat::default();
    match frame.format {
        PixelFormat::Grey8 => shaped.copy_to(&mut grey)?,
        PixelFormat::Rgb8 => imgproc::cvt_color_def(&shaped, &mut grey, imgproc::COLOR_RGB2GRAY)?,
    }
    Ok(grey)
}

/// The board's corners in a grey image, refined to a fraction of a pixel; `quick`
/// gives up at once on an image that does not look like a board at all (OpenCV's
/// fast check: milliseconds instead of seconds on a frame without it).
pub fn find_board(
    grey: &Mat,
    board: &Board,
    quick: bool,
) -> Result<Option<Vector<Point2f>>, CalibrationError> {
    let mut corners = Vector::<Point2f>::new();
    let mut flags = calib3d::CALIB_CB_ADAPTIVE_THRESH | calib3d::CALIB_CB_NORMALIZE_IMAGE;
    if quick {
        flags |= calib3d::CALIB_CB_FAST_CHECK;
    }
    if !calib3d::find_chessboard_corners(grey, board.size(), &mut corners, flags)? {
        return Ok(None);
    }
    let criteria = TermCriteria::new(core::TermCriteria_EPS + core::TermCriteria_COUNT, 30, 0.001)?;
    imgproc::corner_sub_pix(
        grey,
        &mut corners,
        Size::new(11, 11),
        Size::new(-1, -1),
        criteria,
    )?;
    Ok(Some(in_board_order(grey, board, corners)?))
}

/// The corners in the board's own order, so that its pose comes out in the board's
/// own frame: OpenCV may start at any corner of the pattern and run either way. The
/// board's frame has its origin at the inner corner whose outer diagonal square is
/// dark, x along its side of `w` inner corners, y along the other, and z out of the
/// printed face (seen from the front, x to the right and y up). Without the dark
/// square to tell the ends apart (both sides' square counts even or both odd), the
/// origin is whichever end OpenCV gave.
fn in_board_order(
    grey: &Mat,
    board: &Board,
    corners: Vector<Point2f>,
) -> Result<Vector<Point2f>, CalibrationError> {
    let (w, h) = (board.corners.0 as usize, board.corners.1 as usize);
    if corners.len() != w * h {
        return Ok(corners);
    }
    let mut p: Vec<(f64, f64)> = corners
        .iter()
        .map(|c| (f64::from(c.x), f64::from(c.y)))
        .collect();
    // Seen from the front, x then y turn counter-clockwise on the screen (whose
    // rows run down): reverse the rows' order if they turn the other way.
    let (a, b) = (
        (p[1].0 - p[0].0, p[1].1 - p[0].1),
        (p[w].0 - p[0].0, p[w].1 - p[0].1),
    );
    if a.0 * b.1 - a.1 * b.0 > 0.0 {
        p = (0..h)
            .rev()
            .flat_map(|j| p[j * w..(j + 1) * w].to_vec())
            .collect();
    }
    if (w + h) % 2 == 1 {
        // The centre of the outer square diagonal to corner `c`, away from its
        // neighbours `a` (along the row) and `b` (along the column).
        let outside = |c: (f64, f64), a: (f64, f64), b: (f64, f64)| {
            (
                c.0 - 0.5 * (a.0 - c.0) - 0.5 * (b.0 - c.0),
                c.1 - 0.5 * (a.1 - c.1) - 0.5 * (b.1 - c.1),
            )
        };
        let last = w * h - 1;
        let first = outside(p[0], p[1], p[w]);
        let other = outside(p[last], p[last - 1], p[last - w]);
        let level = |(x, y): (f64, f64)| -> Result<Option<f64>, CalibrationError> {
            let (u, v) = (x.round() as i32, y.round() as i32);
            if u < 1 || v < 1 || u + 1 >= grey.cols() || v + 1 >= grey.rows() {
                return Ok(None);
            }
            let mut sum = 0.0;
            for dv in -1..=1 {
                for du in -1..=1 {
                    sum += f64::from(*grey.at_2d::<u8>(v + dv, u + du)?);
                }
            }
            Ok(Some(sum / 9.0))
        };
        if let (Some(a), Some(b)) = (level(first)?, level(other)?)
            && a > b
        {
            p.reverse();
        }
    }
    Ok(p.into_iter()
        .map(|(x, y)| Point2f::new(x as f32, y as f32))
        .collect())
}
