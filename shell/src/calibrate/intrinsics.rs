// Kept whole (674 lines): views, fit, rejection and the files written are one calibration, read top to bottom.
//! Intrinsic calibration from chessboard views, with OpenCV: the corners found and
//! refined to a fraction of a pixel in each view, the pinhole and distortion model
//! fitted to all of them (`calibrateCamera`), views that fit far worse than the rest
//! named and left out, and the result written as OpenCV's calibration sample writes
//! it (FileStorage YAML) and as a ROS `camera_info`.
//!
//! One file with its tests (over 600 lines): choosing views, fitting and writing
//! are the steps of one calibration, each used only by the next.

use std::path::{Path, PathBuf};

use opencv::calib3d;
use opencv::core::{self, Mat, Point2f, Point3f, Size, TermCriteria, Vector};
use opencv::prelude::*;

pub use super::board::{Board, find_board, grey};
use super::capture::{self, Capture, CaptureError, FRAME_WAIT, Progress};
use crate::camera::{CameraError, Frame, FrameSource, FreezeWatch};

/// How to fit.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Options {
    /// Hold fx / fy (at 1: square pixels).
    pub fix_aspect_ratio: bool,
    /// Fit k3 too (otherwise k3 = 0).
    pub k3: bool,
    /// Keep every view with a board, however badly it fits.
    pub keep_all: bool,
}

/// Why a calibration could not be made.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    /// The board's description is wrong.
    #[error("board: {0}")]
    BadBoard(String),
    /// The camera could not be read.
    #[error("{0}")]
    Camera(#[from] CameraError),
    /// The capture failed.
    #[error("{0}")]
    Capture(#[from] CaptureError),
    /// The extrinsic calibration failed.
    #[error("{0}")]
    Extrinsics(#[from] super::extrinsics::ExtrinsicsError),
    /// A calibration's file that cannot be used.
    #[error("{what} {path}: {why}")]
    BadFile {
        /// The calibration or file it holds: `"intrinsics"`, `"extrinsics"`, `"latency"`.
        what: &'static str,
        /// The file.
        path: PathBuf,
        /// What is wrong.
        why: String,
    },
    /// A view of another size than the first.
    #[error("{name}: {got:?} pixels, the first view is {expected:?}: one camera's views only")]
    SizeMismatch {
        /// The view.
        name: String,
        /// The first view's size.
        expected: (u32, u32),
        /// This one's.
        got: (u32, u32),
    },
    /// Too few views with the board found.
    #[error("the board ({w}x{h} inner corners) was found in {found} of {views} views; at least {needed} are needed{}", without(.without_board))]
    TooFewViews {
        /// Inner corners along the width.
        w: u32,
        /// … and the height.
        h: u32,
        /// Views with the board.
        found: usize,
        /// Views in all.
        views: usize,
        /// The fewest a calibration takes.
        needed: usize,
        /// The views without it.
        without_board: Vec<String>,
    },
    /// OpenCV refused.
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
    /// The output could not be written.
    #[error("{path}: {why}")]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        why: String,
    },
}

fn without(names: &[String]) -> String {
    if names.is_empty() {
        String::new()
    } else {
        format!(" (no board in {})", names.join(", "))
    }
}

/// The fewest views with a board a calibration takes.
pub const MIN_VIEWS: usize = 5;
/// A view whose reprojection error exceeds this many times the median is an
/// outlier (a blurred view, a board bent or partly misdetected).
pub const OUTLIER_FACTOR: f64 = 2.5;

/// One view with its board's corners, pixels.
#[derive(Clone, Debug)]
pub struct View {
    /// Its name (the file's).
    pub name: String,
    corners: Vector<Point2f>,
}

/// What a calibration found.
#[derive(Clone, Debug, PartialEq)]
pub struct Intrinsics {
    /// The camera's model.
    pub lens: Lens,
    /// RMS reprojection error over the views used, pixels.
    pub rms_px: f64,
    /// Each view used and its RMS reprojection error, pixels.
    pub per_view: Vec<(String, f64)>,
    /// Views left out as outliers.
    pub rejected: Vec<String>,
    /// Views in which no board was found.
    pub without_board: Vec<String>,
    /// Views given.
    pub views: usize,
    /// The board.
    pub board: Board,
    /// OpenCV's calibration flags used.
    pub flags: i32,
    /// Corners found in each third of the image (rows, then columns: top-left first).
    pub coverage: [[u32; 3]; 3],
}

pub use crate::camera::Lens;

/// A lens's camera matrix and distortion, as OpenCV takes them.
pub fn lens_mats(lens: &Lens) -> Result<(Mat, Mat), opencv::Error> {
    let camera = Mat::from_slice_2d(&[
        [lens.fx, 0.0, lens.cx],
        [0.0, lens.fy, lens.cy],
        [0.0, 0.0, 1.0],
    ])?;
    let distortion = Mat::from_slice(&lens.distortion)?.try_clone()?;
    Ok((camera, distortion))
}

/// Which frames of a source become views.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Selection {
    /// Every frame with the board (a folder of chosen images).
    Every,
    /// A frame of a scene held still (it differs from the frame before by at most
    /// [`STILL_LEVELS`]: no motion blur on a real camera), the first of its pose,
    /// with the board, and unlike every view kept (its corners on average more
    /// than [`DISTINCT_PX`] from theirs), until `wanted` are kept (a live camera,
    /// or the HIL's). The board is looked for once per still pose: a view that
    /// does not show it whole takes OpenCV seconds to give up on.
    Still {
        /// Views wanted.
        wanted: usize,
    },
}

/// Most two frames' 8 × 8-pixel block means may differ (mean over the blocks, grey
/// levels) for the scene to be held still between them.
pub const STILL_LEVELS: f64 = 0.75;
/// Least a view's corners must differ from every kept view's, px (mean).
pub const DISTINCT_PX: f64 = 25.0;
/// The side of the blocks frames are compared by, pixels.
const BLOCK: usize = 8;

/// A frame's 8 × 8 block means (of every second pixel of every second row, all
/// channels): small, and nearly free of pixel noise.
fn thumbnail(frame: &Frame) -> Vec<f32> {
    let (w, h) = (frame.width as usize, frame.height as usize);
    let (bw, bh) = (w / BLOCK, h / BLOCK);
    let step = frame.format.bytes();
    let mut blocks = vec![0u32; bw * bh];
    for v in (0..bh * BLOCK).step_by(2) {
        let row = &frame.pixels[v * w * step..(v + 1) * w * step];
        let line = &mut blocks[(v / BLOCK) * bw..(v / BLOCK + 1) * bw];
        for (u, block) in line.iter_mut().enumerate() {
            let mut sum = 0u32;
            for i in (u * BLOCK..(u + 1) * BLOCK).step_by(2) {
                for c in 0..step {
                    sum += u32::from(row[i * step + c]);
                }
            }
            *block += sum;
        }
    }
    let n = (BLOCK * BLOCK / 4 * step) as f32;
    blocks.iter().map(|&b| b as f32 / n).collect()
}

fn mean_abs_difference(a: &[f32], b: &[f32]) -> f64 {
    let n = a.len().max(1) as f64;
    a.iter()
        .zip(b)
        .map(|(x, y)| f64::from((x - y).abs()))
        .sum::<f64>()
        / n
}

/// Views of the board collected from a camera's frames.
pub struct Views {
    board: Board,
    selection: Selection,
    size: Option<(u32, u32)>,
    views: Vec<View>,
    without_board: Vec<String>,
    frames: usize,
    with_board: usize,
    /// The frame before's thumbnail, and whether its pose was looked at already.
    previous: Option<(Vec<f32>, bool)>,
}

fn mean_distance(a: &Vector<Point2f>, b: &Vector<Point2f>) -> f64 {
    let n = a.len().max(1) as f64;
    a.iter()
        .zip(b.iter())
        .map(|(p, q)| f64::from(((p.x - q.x).powi(2) + (p.y - q.y).powi(2)).sqrt()))
        .sum::<f64>()
        / n
}

impl From<crate::camera::BadCalibration> for CalibrationError {
    fn from(e: crate::camera::BadCalibration) -> CalibrationError {
        CalibrationError::BadFile {
            what: e.what,
            path: e.path,
            why: e.why,
        }
    }
}

impl Views {
    /// No views yet of `board`, chosen by `selection`.
    pub fn new(board: Board, selection: Selection) -> Views {
        Views {
            board,
            selection,
            size: None,
            views: Vec::new(),
            without_board: Vec::new(),
            frames: 0,
            with_board: 0,
            previous: None,
        }
    }

    /// Looks for the board in `frame` and keeps it as a view if the selection
    /// wants it; whether it was kept.
    pub fn offer(&mut self, frame: &Frame) -> Result<bool, CalibrationError> {
        self.frames += 1;
        let this = (frame.width, frame.height);
        match self.size {
            Some(first) if first != this => {
                return Err(CalibrationError::SizeMismatch {
                    name: frame.name(),
                    expected: first,
                    got: this,
                });
            }
            _ => self.size = Some(this),
        }
        let quick = match self.selection {
            Selection::Every => false,
            Selection::Still { wanted } => {
                let thumb = thumbnail(frame);
                let still = self
                    .previous
                    .as_ref()
                    .filter(|(before, _)| mean_abs_difference(before, &thumb) <= STILL_LEVELS)
                    .map(|(_, looked)| *looked);
                let look = still == Some(false) && self.views.len() < wanted;
                self.previous = Some((thumb, still.is_some() && (look || still == Some(true))));
                if !look {
                    return Ok(false);
                }
                true
            }
        };
        // A live stream's frames get OpenCV's quick look first.
        let Some(corners) = find_board(&grey(frame)?, &self.board, quick)? else {
            if self.selection == Selection::Every {
                self.without_board.push(frame.name());
            }
            return Ok(false);
        };
        self.with_board += 1;
        let distinct = self
            .views
            .iter()
            .all(|v| mean_distance(&v.corners, &corners) > DISTINCT_PX);
        let keep = self.selection == Selection::Every || distinct;
        if keep {
            self.views.push(View {
                name: frame.name(),
                corners,
            });
        }
        Ok(keep)
    }

    /// Views kept so far.
    pub fn kept(&self) -> usize {
        self.views.len()
    }

    /// Frames looked at, and those with the board.
    pub fn seen(&self) -> (usize, usize) {
        (self.frames, self.with_board)
    }

    /// Views the selection wants (a folder: every frame it has seen).
    pub fn wanted(&self) -> usize {
        match self.selection {
            Selection::Every => self.frames.max(1),
            Selection::Still { wanted } => wanted,
        }
    }

    /// What has been looked at, for a progress line.
    pub fn note(&self) -> String {
        format!(
            "({} frames, {} with the board)",
            self.frames, self.with_board
        )
    }

    /// Whether the selection has all it wants.
    pub fn enough(&self) -> bool {
        match self.selection {
            Selection::Every => false,
            Selection::Still { wanted } => self.views.len() >= wanted,
        }
    }

    /// Fits the camera to the views kept.
    pub fn calibrate(self, options: Options) -> Result<Intrinsics, CalibrationError> {
        let (w, h) = self.size.unwrap_or_default();
        let views = match self.selection {
            Selection::Every => self.frames,
            Selection::Still { .. } => self.views.len(),
        };
        calibrate(
            &self.views,
            self.without_board,
            views,
            Size::new(w as i32, h as i32),
            &self.board,
            options,
        )
    }
}

/// Every frame of `source` offered to `views`, until the source ends or `views` has
/// enough; a live source that gives no frame for [`FRAME_WAIT`] is an error.
pub fn collect(source: &mut dyn FrameSource, views: &mut Views) -> Result<(), CalibrationError> {
    let clock = || 0;
    let mut progress = Progress::new("views", views.wanted());
    let mut freeze = FreezeWatch::default();
    while !views.enough() {
        match source.next_frame(&clock, FRAME_WAIT) {
            Ok(Some(frame)) => {
                if let Err(e) = freeze.watch(&frame, &source.describe()) {
                    progress.finish();
                    return Err(e.into());
                }
                views.offer(&frame)?;
                progress.show(views.kept(), &views.note());
            }
            Ok(None) => {
                progress.finish();
                return Err(CaptureError::Silent(source.describe()).into());
            }
            Err(CameraError::Ended { .. }) => break,
            Err(e) => {
                progress.finish();
                return Err(e.into());
            }
        }
    }
    progress.finish();
    Ok(())
}

/// Views of `board` captured on the HIL: the robot stands while the scenario's
/// chessboard is waved in front of its camera.
pub fn collect_captured(capture: &Capture<'_>, views: &mut Views) -> Result<(), CalibrationError> {
    let mut progress = Progress::new("views", views.wanted());
    let mut failed = None;
    let result = capture::run(capture, |frame| {
        match views.offer(&frame) {
            Ok(_) => {}
            Err(e) => failed = Some(e),
        }
        progress.show(views.kept(), &views.note());
        Ok(failed.is_some() || views.enough())
    });
    progress.finish();
    if let Some(e) = failed {
        return Err(e);
    }
    result.map(|_| ()).map_err(CalibrationError::from)
}

/// Fits the camera to `views` of `board` in images of `size`, out of `total` views
/// looked at.
fn calibrate(
    views: &[View],
    without_board: Vec<String>,
    total: usize,
    size: Size,
    board: &Board,
    options: Options,
) -> Result<Intrinsics, CalibrationError> {
    let too_few = |found: usize| CalibrationError::TooFewViews {
        w: board.corners.0,
        h: board.corners.1,
        found,
        views: total,
        needed: MIN_VIEWS,
        without_board: without_board.clone(),
    };
    if views.len() < MIN_VIEWS {
        return Err(too_few(views.len()));
    }
    let mut flags = 0;
    if options.fix_aspect_ratio {
        flags |= calib3d::CALIB_FIX_ASPECT_RATIO;
    }
    if !options.k3 {
        flags |= calib3d::CALIB_FIX_K3;
    }
    let mut used: Vec<&View> = views.iter().collect();
    let mut rejected = Vec::new();
    loop {
        let fit = fit(&used, size, board, flags)?;
        let mut errors: Vec<f64> = fit.per_view.clone();
        errors.sort_by(f64::total_cmp);
        let median = errors[errors.len() / 2];
        let worst = fit
            .per_view
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map(|(i, e)| (i, *e));
        match worst {
            Some((i, e))
                if !options.keep_all && e > OUTLIER_FACTOR * median && used.len() > MIN_VIEWS =>
            {
                rejected.push(used.remove(i).name.clone());
            }
            _ => {
                let k = &fit.camera;
                let d = &fit.distortion;
                let mut coverage = [[0u32; 3]; 3];
                for v in &used {
                    for p in v.corners.iter() {
                        let col = ((f64::from(p.x) / f64::from(size.width) * 3.0) as usize).min(2);
                        let row = ((f64::from(p.y) / f64::from(size.height) * 3.0) as usize).min(2);
                        coverage[row][col] += 1;
                    }
                }
                return Ok(Intrinsics {
                    lens: Lens {
                        width: size.width as u32,
                        height: size.height as u32,
                        fx: k[0],
                        fy: k[4],
                        cx: k[2],
                        cy: k[5],
                        distortion: *d,
                    },
                    rms_px: fit.rms,
                    per_view: used
                        .iter()
                        .map(|v| v.name.clone())
                        .zip(fit.per_view)
                        .collect(),
                    rejected,
                    without_board,
                    views: total,
                    board: *board,
                    flags,
                    coverage,
                });
            }
        }
    }
}

struct Fit {
    camera: [f64; 9],
    distortion: [f64; 5],
    rms: f64,
    per_view: Vec<f64>,
}

fn fit(views: &[&View], size: Size, board: &Board, flags: i32) -> Result<Fit, CalibrationError> {
    let object: Vector<Vector<Point3f>> = views.iter().map(|_| board.points()).collect();
    let image: Vector<Vector<Point2f>> = views.iter().map(|v| v.corners.clone()).collect();
    // With the aspect ratio fixed, OpenCV holds fx / fy at the start's: 1.
    let mut camera = Mat::eye(3, 3, core::CV_64F)?.to_mat()?;
    let mut distortion = Mat::zeros(5, 1, core::CV_64F)?.to_mat()?;
    let (mut rvecs, mut tvecs) = (Vector::<Mat>::new(), Vector::<Mat>::new());
    let (mut sd_in, mut sd_ex, mut per_view) = (Mat::default(), Mat::default(), Mat::default());
    let criteria = TermCriteria::new(
        core::TermCriteria_COUNT + core::TermCriteria_EPS,
        30,
        f64::EPSILON,
    )?;
    let rms = calib3d::calibrate_camera_extended(
        &object,
        &image,
        size,
        &mut camera,
        &mut distortion,
        &mut rvecs,
        &mut tvecs,
        &mut sd_in,
        &mut sd_ex,
        &mut per_view,
        flags,
        criteria,
    )?;
    let mut k = [0.0; 9];
    for (i, v) in k.iter_mut().enumerate() {
        *v = *camera.at_2d::<f64>((i / 3) as i32, (i % 3) as i32)?;
    }
    let mut d = [0.0; 5];
    for (i, v) in d.iter_mut().enumerate() {
        *v = *distortion.at::<f64>(i as i32)?;
    }
    let per_view = (0..views.len())
        .map(|i| per_view.at::<f64>(i as i32).copied())
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Fit {
        camera: k,
        distortion: d,
        rms,
        per_view,
    })
}

impl Intrinsics {
    /// The result as one JSON object (`untether calibrate intrinsics --json`).
    pub fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "views": self.views,
            "used": self.per_view.len(),
            "rejected": self.rejected,
            "without_board": self.without_board,
            "rms_px": self.rms_px,
            "fx": self.lens.fx,
            "fy": self.lens.fy,
            "cx": self.lens.cx,
            "cy": self.lens.cy,
            "distortion": self.lens.distortion,
        })
    }

    /// Writes OpenCV FileStorage YAML with the keys of OpenCV's calibration sample.
    pub fn write_yaml(&self, path: &Path) -> Result<(), CalibrationError> {
        let fail = |why: String| CalibrationError::Write {
            path: path.to_path_buf(),
            why,
        };
        let mut fs = core::FileStorage::new(path, core::FileStorage_Mode::WRITE as i32, "")?;
        if !fs.is_opened()? {
            return Err(fail("cannot be created".into()));
        }
        let camera = Mat::from_slice_2d(&[
            [self.lens.fx, 0.0, self.lens.cx],
            [0.0, self.lens.fy, self.lens.cy],
            [0.0, 0.0, 1.0],
        ])?;
        let distortion = Mat::from_slice(&self.lens.distortion)?.t()?.to_mat()?;
        let errors: Vec<f64> = self.per_view.iter().map(|(_, e)| *e).collect();
        let errors = Mat::from_slice(&errors)?.t()?.to_mat()?;
        fs.write_i32("nframes", self.per_view.len() as i32)?;
        fs.write_i32("image_width", self.lens.width as i32)?;
        fs.write_i32("image_height", self.lens.height as i32)?;
        fs.write_i32("board_width", self.board.corners.0 as i32)?;
        fs.write_i32("board_height", self.board.corners.1 as i32)?;
        fs.write_f64("square_size", self.board.square)?;
        fs.write_i32("flags", self.flags)?;
        fs.write_mat("camera_matrix", &camera)?;
        fs.write_mat("distortion_coefficients", &distortion)?;
        fs.write_f64("avg_reprojection_error", self.rms_px)?;
        fs.write_mat("per_view_reprojection_errors", &errors)?;
        fs.release()?;
        Ok(())
    }

    /// Writes a ROS `camera_info` YAML (`camera_calibration_parsers`' layout).
    pub fn write_camera_info(&self, path: &Path, name: &str) -> Result<(), CalibrationError> {
        let row = |v: &[f64]| {
            v.iter()
                .map(|x| format!("{x:.9}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let (fx, fy, cx, cy) = (self.lens.fx, self.lens.fy, self.lens.cx, self.lens.cy);
        let text = format!(
            "image_width: {}\nimage_height: {}\ncamera_name: {name}\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [{}]\ndistortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [{}]\nrectification_matrix:\n  rows: 3\n  cols: 3\n  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]\nprojection_matrix:\n  rows: 3\n  cols: 4\n  data: [{}]\n",
            self.lens.width,
            self.lens.height,
            row(&[fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0]),
            row(&self.lens.distortion),
            row(&[fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0]),
        );
        std::fs::write(path, text).map_err(|e| CalibrationError::Write {
            path: path.to_path_buf(),
            why: e.to_string(),
        })
    }

    /// What the calibration found, for a person: the model, the views, where the
    /// corners fell.
    pub fn report(&self) -> String {
        let mut s = format!(
            "intrinsics from {} of {} views: fx {:.2} fy {:.2} cx {:.2} cy {:.2} px; k1 {:.5} k2 {:.5} p1 {:.5} p2 {:.5} k3 {:.5}; RMS reprojection error {:.3} px\n",
            self.per_view.len(),
            self.views,
            self.lens.fx,
            self.lens.fy,
            self.lens.cx,
            self.lens.cy,
            self.lens.distortion[0],
            self.lens.distortion[1],
            self.lens.distortion[2],
            self.lens.distortion[3],
            self.lens.distortion[4],
            self.rms_px
        );
        for name in &self.rejected {
            s += &format!(
                "rejected as an outlier (its error over {OUTLIER_FACTOR}× the median): {name}\n"
            );
        }
        for name in &self.without_board {
            s += &format!("no board found in {name}\n");
        }
        s += "corners found per third of the image (top row first):\n";
        for row in &self.coverage {
            s += &format!("  {:>5} {:>5} {:>5}\n", row[0], row[1], row[2]);
        }
        if self.coverage.iter().flatten().any(|&n| n == 0) {
            s += "some of the image has no corners: add views with the board there, or the distortion there is a guess\n";
        }
        s
    }
}
