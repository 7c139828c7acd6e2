// Kept whole (691 lines, 140 of them tests): the samples, the RANSAC and hand-eye, and the file read back are one calibration.
//! Where the camera sits on the body (thesis 5.2.2), from frames of a chessboard
//! that the motion capture tracks, taken while the robot wiggles in front of it.
//!
//! Each frame gives one estimate of the camera in the body: the body's pose in the
//! world (motion capture, at the frame's exposure), the board's pose in the world
//! (motion capture) and the board's pose in the camera (solvePnP on its corners):
//! `camera in body = (body in world)⁻¹ · (board in world) · (board in camera)⁻¹`.
//! Some frames lie (a stale frame paired with the wrong pose, a motion-capture
//! dropout bridged badly, a board misdetected), so the estimates go through RANSAC:
//! each estimate is a hypothesis; a frame agrees with it when the hypothesis and the
//! frame's own estimate put a test set of points in the camera's view within
//! [`INLIER_M`] of each other; the hypothesis most agree with wins, and fails plainly
//! when fewer than [`MIN_AGREEMENT`] of the frames do. The result is the inliers'
//! mean translation and their quaternion average (the principal eigenvector of
//! Σ q qᵀ, Markley et al. 2007). OpenCV's `calibrateHandEye` on the inlier frames,
//! which uses only the body's and the board-in-camera motions, is the cross-check.
//!
//! One file with its tests (over 600 lines): pairing, RANSAC and hand-eye are the
//! steps of one calibration, each used only by the next.

use nalgebra as na;
use opencv::calib3d;
use opencv::core::{Mat, Vector};
use opencv::prelude::*;

use super::capture::{Capture, Captured, Progress};
use super::intrinsics::{Board, CalibrationError, Lens, find_board, grey, lens_mats};
use crate::estimate::mocap_pose;

/// Mean distance of the test points within which a frame agrees with a hypothesis,
/// m.
pub const INLIER_M: f64 = 0.01;
/// The least share of frames that must agree for a result.
pub const MIN_AGREEMENT: f64 = 0.4;

/// One frame's measurements.
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    /// What to call it in reports.
    pub name: String,
    /// The body in the world at the frame's exposure (motion capture).
    pub body_in_world: na::Isometry3<f64>,
    /// The board in the world (motion capture).
    pub board_in_world: na::Isometry3<f64>,
    /// The board in the camera's optical frame (solvePnP).
    pub board_in_camera: na::Isometry3<f64>,
}

impl Sample {
    /// This frame's estimate of the optical frame in the body.
    pub fn camera_in_body(&self) -> na::Isometry3<f64> {
        self.body_in_world.inverse() * self.board_in_world * self.board_in_camera.inverse()
    }
}

/// Why no extrinsic calibration came out.
#[derive(Debug, thiserror::Error)]
pub enum ExtrinsicsError {
    /// Too few frames.
    #[error(
        "{got} frames with the board and the motion capture's poses; at least {needed} are needed"
    )]
    TooFewFrames {
        /// Frames given.
        got: usize,
        /// The fewest.
        needed: usize,
    },
    /// The frames do not agree.
    #[error(
        "the frames do not agree on where the camera is: at most {best} of {frames} agree \
         within {INLIER_M} m, fewer than {:.0} % (a board that moved, the wrong latency, \
         the wrong intrinsics?)",
        MIN_AGREEMENT * 100.0
    )]
    NoConsensus {
        /// The largest agreeing set.
        best: usize,
        /// Frames in all.
        frames: usize,
    },
    /// OpenCV refused.
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
}

/// The fewest frames an extrinsic calibration takes.
pub const MIN_FRAMES: usize = 10;

pub use crate::camera::Mount;

/// A mount as JSON: `{"position_m": [x, y, z], "rpy_rad": [r, p, y]}`.
pub fn mount_json(mount: &Mount) -> serde_json::Value {
    serde_json::json!({ "position_m": mount.position_m, "rpy_rad": mount.rpy_rad })
}

/// What the calibration found.
#[derive(Clone, Debug, PartialEq)]
pub struct Extrinsics {
    /// Frames given.
    pub frames: usize,
    /// The frames that agreed (by name).
    pub inliers: Vec<String>,
    /// The RANSAC result.
    pub camera_in_body: Mount,
    /// OpenCV's hand-eye calibration on the inliers.
    pub hand_eye: Mount,
    /// The inliers' spread about the result: RMS of the test points' distances, m.
    pub spread_m: f64,
}

impl Extrinsics {
    /// Writes OpenCV FileStorage YAML: `camera_in_body_position_m`,
    /// `camera_in_body_rpy_rad`, `hand_eye_position_m`, `hand_eye_rpy_rad` (each
    /// 3 × 1), `frames`, `inliers`, `spread_m`.
    pub fn write_yaml(&self, path: &std::path::Path) -> Result<(), CalibrationError> {
        use opencv::core::{FileStorage, FileStorage_Mode};
        let mut fs = FileStorage::new(path, FileStorage_Mode::WRITE as i32, "")?;
        if !fs.is_opened()? {
            return Err(CalibrationError::Write {
                path: path.to_path_buf(),
                why: "cannot be created".into(),
            });
        }
        let column = |v: &[f64; 3]| Mat::from_slice(v).and_then(|m| m.t()?.to_mat());
        fs.write_i32("frames", self.frames as i32)?;
        fs.write_i32("inliers", self.inliers.len() as i32)?;
        fs.write_mat(
            "camera_in_body_position_m",
            &column(&self.camera_in_body.position_m)?,
        )?;
        fs.write_mat(
            "camera_in_body_rpy_rad",
            &column(&self.camera_in_body.rpy_rad)?,
        )?;
        fs.write_mat("hand_eye_position_m", &column(&self.hand_eye.position_m)?)?;
        fs.write_mat("hand_eye_rpy_rad", &column(&self.hand_eye.rpy_rad)?)?;
        fs.write_f64("spread_m", self.spread_m)?;
        fs.release()?;
        Ok(())
    }

    /// What it found, for a person.
    pub fn report(&self) -> String {
        let m = |m: &Mount| {
            format!(
                "position {:.4} {:.4} {:.4} m, roll {:.3}° pitch {:.3}° yaw {:.3}°",
                m.position_m[0],
                m.position_m[1],
                m.position_m[2],
                m.rpy_rad[0].to_degrees(),
                m.rpy_rad[1].to_degrees(),
                m.rpy_rad[2].to_degrees()
            )
        };
        format!(
            "camera in the body from {} of {} frames (RANSAC, {} m test points): {}\nOpenCV's hand-eye calibration on them: {}\ninliers' spread about it: {:.2} mm\n",
            self.inliers.len(),
            self.frames,
            INLIER_M,
            m(&self.camera_in_body),
            m(&self.hand_eye),
            self.spread_m * 1e3
        )
    }

    /// The result as one JSON object (`untether calibrate extrinsics --json`).
    pub fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "frames": self.frames,
            "inliers": self.inliers.len(),
            "camera_in_body": mount_json(&self.camera_in_body),
            "hand_eye": mount_json(&self.hand_eye),
            "spread_m": self.spread_m,
        })
    }
}

/// The test points, in the optical frame: a grid across the view between 0.2 and
/// 1 m ahead, where what the camera measures lies.
fn test_points() -> Vec<na::Point3<f64>> {
    let mut points = Vec::new();
    for z in [0.2, 0.5, 1.0] {
        for x in [-0.4, 0.0, 0.4] {
            for y in [-0.3, 0.0, 0.3] {
                points.push(na::Point3::new(x * z, y * z, z));
            }
        }
    }
    points
}

/// Mean distance between the test points placed by two camera poses, m.
fn disagreement(a: &na::Isometry3<f64>, b: &na::Isometry3<f64>, points: &[na::Point3<f64>]) -> f64 {
    points.iter().map(|p| (a * p - b * p).norm()).sum::<f64>() / points.len() as f64
}

/// The average of rotations close to each other: the principal eigenvector of
/// Σ q qᵀ (sign-free, so q and −q count alike).
pub fn average_rotation(rotations: &[na::UnitQuaternion<f64>]) -> na::UnitQuaternion<f64> {
    let mut m = na::Matrix4::<f64>::zeros();
    for q in rotations {
        let v = q.as_ref().coords;
        m += v * v.transpose();
    }
    let eigen = na::SymmetricEigen::new(m);
    let (best, _) =
        eigen
            .eigenvalues
            .iter()
            .enumerate()
            .fold(
                (0, f64::MIN),
                |(bi, bv), (i, &v)| if v > bv { (i, v) } else { (bi, bv) },
            );
    let v = eigen.eigenvectors.column(best).into_owned();
    na::UnitQuaternion::from_quaternion(na::Quaternion::from(v))
}

/// The camera in the body from `samples`: RANSAC over their estimates, then
/// OpenCV's hand-eye calibration on the inliers.
pub fn calibrate(samples: &[Sample]) -> Result<Extrinsics, ExtrinsicsError> {
    if samples.len() < MIN_FRAMES {
        return Err(ExtrinsicsError::TooFewFrames {
            got: samples.len(),
            needed: MIN_FRAMES,
        });
    }
    let points = test_points();
    let estimates: Vec<na::Isometry3<f64>> = samples.iter().map(Sample::camera_in_body).collect();
    // Every estimate is tried as the hypothesis: a few hundred frames make this
    // exhaustive and repeatable, where random draws are neither.
    let agreeing = |h: &na::Isometry3<f64>| -> Vec<usize> {
        (0..estimates.len())
            .filter(|&j| disagreement(h, &estimates[j], &points) <= INLIER_M)
            .collect()
    };
    let best = estimates
        .iter()
        .map(agreeing)
        .max_by_key(Vec::len)
        .unwrap_or_default();
    if (best.len() as f64) < MIN_AGREEMENT * samples.len() as f64 {
        return Err(ExtrinsicsError::NoConsensus {
            best: best.len(),
            frames: samples.len(),
        });
    }
    let mean = |set: &[usize]| {
        let t = set
            .iter()
            .map(|&i| estimates[i].translation.vector)
            .sum::<na::Vector3<f64>>()
            / set.len() as f64;
        let rotations: Vec<_> = set.iter().map(|&i| estimates[i].rotation).collect();
        na::Isometry3::from_parts(t.into(), average_rotation(&rotations))
    };
    // Refit once: the inliers of the mean, which sits closer to the truth than any
    // one frame.
    let first = mean(&best);
    let refit = agreeing(&first);
    let inliers = if refit.len() >= best.len() {
        refit
    } else {
        best
    };
    let result = mean(&inliers);
    let spread_m = (inliers
        .iter()
        .map(|&i| disagreement(&result, &estimates[i], &points).powi(2))
        .sum::<f64>()
        / inliers.len() as f64)
        .sqrt();
    let chosen: Vec<&Sample> = inliers.iter().map(|&i| &samples[i]).collect();
    let hand_eye = hand_eye(&chosen)?;
    Ok(Extrinsics {
        frames: samples.len(),
        inliers: chosen.iter().map(|s| s.name.clone()).collect(),
        camera_in_body: Mount::of_optical(&result),
        hand_eye: Mount::of_optical(&hand_eye),
        spread_m,
    })
}

/// The board's pose in the camera's optical frame, and its corners in the image.
pub type Seen = (na::Isometry3<f64>, Vector<opencv::core::Point2f>);

/// The board's pose in the camera's optical frame, if the board is whole in `grey`:
/// its corners refined, then OpenCV's `solvePnP` (iterative, from IPPE's planar
/// start) through `lens`.
pub fn board_in_camera(
    grey: &Mat,
    board: &Board,
    lens: &Lens,
) -> Result<Option<Seen>, CalibrationError> {
    let Some(corners) = find_board(grey, board, true)? else {
        return Ok(None);
    };
    let (camera, distortion) = lens_mats(lens)?;
    let (mut rvec, mut tvec) = (Mat::default(), Mat::default());
    let object = board.points();
    // IPPE's planar solution, then refined from it.
    for (refine, method) in [
        (false, calib3d::SOLVEPNP_IPPE),
        (true, calib3d::SOLVEPNP_ITERATIVE),
    ] {
        let solved = calib3d::solve_pnp(
            &object,
            &corners,
            &camera,
            &distortion,
            &mut rvec,
            &mut tvec,
            refine,
            method,
        )?;
        if !solved {
            return Ok(None);
        }
    }
    let r = na::Vector3::new(
        *rvec.at::<f64>(0)?,
        *rvec.at::<f64>(1)?,
        *rvec.at::<f64>(2)?,
    );
    let t = na::Vector3::new(
        *tvec.at::<f64>(0)?,
        *tvec.at::<f64>(1)?,
        *tvec.at::<f64>(2)?,
    );
    let pose = na::Isometry3::from_parts(t.into(), na::UnitQuaternion::from_scaled_axis(r));
    Ok(Some((pose, corners)))
}

/// How far apart two motion-capture frames may be for a pose between them to be
/// interpolated (a dropout of a few frames is bridged, a longer one is not), µs.
pub const MAX_MOCAP_GAP_US: u64 = 50_000;

/// A tracked body's motion-capture poses, by capture time.
#[derive(Clone, Debug, Default)]
struct Track(Vec<(u64, na::Isometry3<f64>)>);

impl Track {
    /// The pose at capture time `t` (µs), interpolated (slerp) between the frames
    /// either side, if they are close enough.
    fn at(&self, t: f64) -> Option<na::Isometry3<f64>> {
        let i = self.0.partition_point(|(ts, _)| (*ts as f64) <= t);
        let (a, b) = (self.0.get(i.checked_sub(1)?)?, self.0.get(i)?);
        if b.0 - a.0 > MAX_MOCAP_GAP_US {
            return None;
        }
        let f = (t - a.0 as f64) / (b.0 - a.0) as f64;
        let translation = a.1.translation.vector.lerp(&b.1.translation.vector, f);
        let rotation = a.1.rotation.slerp(&b.1.rotation, f);
        Some(na::Isometry3::from_parts(translation.into(), rotation))
    }
}

/// A capture's frames and motion capture, gathered for the calibration: each frame's
/// board pose in the camera (solvePnP), and each tracked body's motion.
pub struct Collector {
    board: Board,
    lens: Lens,
    lag_us: f64,
    robot_body: u16,
    board_body: u16,
    wanted: usize,
    detections: Vec<(String, u64, na::Isometry3<f64>)>,
    robot: Track,
    tracked_board: Track,
    /// The least (onboard arrival − capture time) of the motion capture's frames:
    /// the offset of its clock from the onboard clock, µs.
    mocap_offset: Option<i64>,
    frames: usize,
}

impl Collector {
    /// Gathers frames of `board` through `lens` whose stamps follow their exposure
    /// by `lag_ms` (the latency calibration's), with the robot and the board
    /// tracked as `robot_body` and `board_body`, until `wanted` frames show the
    /// board.
    pub fn new(
        board: Board,
        lens: Lens,
        lag_ms: f64,
        (robot_body, board_body): (u16, u16),
        wanted: usize,
    ) -> Collector {
        Collector {
            board,
            lens,
            lag_us: lag_ms * 1e3,
            robot_body,
            board_body,
            wanted,
            detections: Vec::new(),
            robot: Track::default(),
            tracked_board: Track::default(),
            mocap_offset: None,
            frames: 0,
        }
    }

    /// Takes what a capture handed over; whether enough frames show the board.
    pub fn take(&mut self, item: Captured) -> Result<bool, CalibrationError> {
        match item {
            Captured::Frame(frame) => {
                self.frames += 1;
                if (frame.width, frame.height) != (self.lens.width, self.lens.height) {
                    return Err(CalibrationError::SizeMismatch {
                        name: frame.name(),
                        expected: (self.lens.width, self.lens.height),
                        got: (frame.width, frame.height),
                    });
                }
                if let Some((pose, _)) = board_in_camera(&grey(&frame)?, &self.board, &self.lens)? {
                    self.detections.push((frame.name(), frame.arrival_us, pose));
                }
            }
            Captured::Mocap { onboard_us, frame } => {
                let offset = onboard_us as i64 - frame.timestamp as i64;
                self.mocap_offset = Some(self.mocap_offset.map_or(offset, |o| o.min(offset)));
                let track = if frame.body_id == self.robot_body {
                    &mut self.robot
                } else if frame.body_id == self.board_body {
                    &mut self.tracked_board
                } else {
                    return Ok(false);
                };
                if track.0.last().is_none_or(|(t, _)| *t < frame.timestamp) {
                    track.0.push((frame.timestamp, mocap_pose(&frame)));
                }
            }
            Captured::State { .. } => {}
        }
        Ok(self.detections.len() >= self.wanted)
    }

    /// Frames looked at, and those that showed the board.
    pub fn seen(&self) -> (usize, usize) {
        (self.frames, self.detections.len())
    }

    /// Each frame with the board, paired with the motion capture at its exposure
    /// (its stamp less the lag); frames the motion capture does not cover are
    /// left out.
    pub fn samples(&self) -> Vec<Sample> {
        let Some(offset) = self.mocap_offset else {
            return Vec::new();
        };
        self.detections
            .iter()
            .filter_map(|(name, arrival, board_in_camera)| {
                let t = *arrival as f64 - self.lag_us - offset as f64;
                Some(Sample {
                    name: name.clone(),
                    body_in_world: self.robot.at(t)?,
                    board_in_world: self.tracked_board.at(t)?,
                    board_in_camera: *board_in_camera,
                })
            })
            .collect()
    }
}

/// Frames of the board captured on the HIL while the robot wiggles, gathered by
/// `collector`, with a progress bar on a terminal.
pub fn collect_captured(
    capture: &Capture<'_>,
    collector: &mut Collector,
) -> Result<(), CalibrationError> {
    let mut progress = Progress::new("frames with the board", collector.wanted);
    let mut failed = None;
    let result = super::capture::run_with_states(capture, |item| {
        let frame = matches!(item, Captured::Frame(_));
        let enough = match collector.take(item) {
            Ok(enough) => enough,
            Err(e) => {
                failed = Some(e);
                true
            }
        };
        if frame {
            let (seen, with) = collector.seen();
            progress.show(with, &format!("({seen} frames)"));
        }
        Ok(enough)
    });
    progress.finish();
    if let Some(e) = failed {
        return Err(e);
    }
    result.map(|_| ()).map_err(CalibrationError::from)
}

fn rotation_mat(r: &na::UnitQuaternion<f64>) -> Result<Mat, opencv::Error> {
    let m = r.to_rotation_matrix().into_inner();
    Mat::from_slice_2d(&[
        [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
        [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
        [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
    ])
}

fn vector_mat(v: &na::Vector3<f64>) -> Result<Mat, opencv::Error> {
    Mat::from_slice_2d(&[[v.x], [v.y], [v.z]])
}

/// OpenCV's hand-eye calibration (Tsai's method): the body is the "gripper", the
/// world the "base", the board the "target".
fn hand_eye(samples: &[&Sample]) -> Result<na::Isometry3<f64>, ExtrinsicsError> {
    let (mut r_body, mut t_body) = (Vector::<Mat>::new(), Vector::<Mat>::new());
    let (mut r_board, mut t_board) = (Vector::<Mat>::new(), Vector::<Mat>::new());
    for s in samples {
        r_body.push(rotation_mat(&s.body_in_world.rotation)?);
        t_body.push(vector_mat(&s.body_in_world.translation.vector)?);
        r_board.push(rotation_mat(&s.board_in_camera.rotation)?);
        t_board.push(vector_mat(&s.board_in_camera.translation.vector)?);
    }
    let (mut r, mut t) = (Mat::default(), Mat::default());
    calib3d::calibrate_hand_eye(
        &r_body,
        &t_body,
        &r_board,
        &t_board,
        &mut r,
        &mut t,
        calib3d::HandEyeCalibrationMethod::CALIB_HAND_EYE_TSAI,
    )?;
    let mut m = na::Matrix3::zeros();
    for i in 0..3 {
        for j in 0..3 {
            m[(i, j)] = *r.at_2d::<f64>(i as i32, j as i32)?;
        }
    }
    let t = na::Vector3::new(*t.at::<f64>(0)?, *t.at::<f64>(1)?, *t.at::<f64>(2)?);
    let rotation = na::UnitQuaternion::from_matrix(&m);
    Ok(na::Isometry3::from_parts(t.into(), rotation))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::read_lens;

    /// The default HIL camera's mount: 14 cm up the boom, 0.45 rad down.
    const MOUNT: Mount = Mount {
        position_m: [0.0, 0.0, 0.14],
        rpy_rad: [0.0, 0.45, 0.0],
    };

    /// Frames of a board 0.4 m ahead, the body wiggling: exact but for `bad`
    /// frames, whose board-in-camera comes from another frame (a stale frame).
    fn samples(n: usize, bad: &[usize]) -> Vec<Sample> {
        let camera = MOUNT.optical_in_body();
        let board = na::Isometry3::from_parts(
            na::Translation3::new(0.4, 0.1, 0.05),
            na::UnitQuaternion::from_euler_angles(1.12, 0.0, -1.57),
        );
        let body = |i: usize| {
            let t = i as f64 * 0.1;
            na::Isometry3::from_parts(
                na::Translation3::new(0.01 * t.sin(), 0.0, 0.16 + 0.01 * (2.3 * t).sin()),
                na::UnitQuaternion::from_euler_angles(
                    0.12 * (1.7 * t).sin(),
                    0.1 * (1.3 * t).sin(),
                    0.12 * t.sin(),
                ),
            )
        };
        (0..n)
            .map(|i| {
                let seen = if bad.contains(&i) { i + 7 } else { i };
                Sample {
                    name: format!("frame {i}"),
                    body_in_world: body(i),
                    board_in_world: board,
                    board_in_camera: (body(seen) * camera).inverse() * board,
                }
            })
            .collect()
    }

    fn close(a: &Mount, b: &Mount, metres: f64, radians: f64) -> bool {
        (0..3).all(|k| {
            (a.position_m[k] - b.position_m[k]).abs() <= metres
                && (a.rpy_rad[k] - b.rpy_rad[k]).abs() <= radians
        })
    }

    #[test]
    fn exact_frames_give_the_mount_and_so_does_hand_eye() {
        let found = calibrate(&samples(60, &[])).unwrap();
        assert_eq!(found.inliers.len(), 60);
        assert!(
            close(&found.camera_in_body, &MOUNT, 1e-9, 1e-9),
            "{found:?}"
        );
        assert!(close(&found.hand_eye, &MOUNT, 1e-4, 1e-4), "{found:?}");
        assert!(found.spread_m < 1e-9);
    }

    #[test]
    fn lying_frames_are_outvoted_and_too_many_are_an_error() {
        let bad: Vec<usize> = (0..60).filter(|i| i % 5 == 2).collect();
        let found = calibrate(&samples(60, &bad)).unwrap();
        assert_eq!(found.inliers.len(), 60 - bad.len(), "{:?}", found.inliers);
        assert!(!found.inliers.contains(&"frame 2".to_string()));
        assert!(close(&found.camera_in_body, &MOUNT, 1e-9, 1e-9));
        let most: Vec<usize> = (0..60).filter(|i| i % 5 != 0).collect();
        let e = calibrate(&samples(60, &most)).unwrap_err().to_string();
        assert!(e.contains("frames do not agree"), "{e}");
        let e = calibrate(&samples(5, &[])).unwrap_err().to_string();
        assert!(e.contains("5 frames") && e.contains("at least 10"), "{e}");
    }

    #[test]
    fn the_boards_pose_in_a_real_view_reprojects_onto_its_corners() {
        let data = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../tests/data/opencv-chessboard-left");
        let lens = read_lens(&data.join("left_intrinsics.yml")).unwrap();
        assert!((lens.fx - 535.9).abs() < 0.1 && (lens.width, lens.height) == (640, 480));
        let grey =
            opencv::imgcodecs::imread_def(data.join("left01.jpg").to_str().unwrap()).unwrap();
        let mut g = Mat::default();
        opencv::imgproc::cvt_color_def(&grey, &mut g, opencv::imgproc::COLOR_BGR2GRAY).unwrap();
        let board = Board::parse("9x6", 0.025).unwrap();
        let (pose, corners) = board_in_camera(&g, &board, &lens)
            .unwrap()
            .expect("the board");
        // In front of the camera, a few tens of centimetres away.
        let z = pose.translation.vector.z;
        assert!((0.1..1.0).contains(&z), "{pose}");
        let (camera, distortion) = lens_mats(&lens).unwrap();
        let scaled = pose.rotation.scaled_axis();
        let t = pose.translation.vector;
        let rvec = Mat::from_slice(&[scaled.x, scaled.y, scaled.z])
            .unwrap()
            .try_clone()
            .unwrap();
        let tvec = Mat::from_slice(&[t.x, t.y, t.z])
            .unwrap()
            .try_clone()
            .unwrap();
        let mut projected = Vector::<opencv::core::Point2f>::new();
        calib3d::project_points_def(
            &board.points(),
            &rvec,
            &tvec,
            &camera,
            &distortion,
            &mut projected,
        )
        .unwrap();
        let rms = (projected
            .iter()
            .zip(corners.iter())
            .map(|(p, c)| f64::from((p.x - c.x).powi(2) + (p.y - c.y).powi(2)))
            .sum::<f64>()
            / corners.len() as f64)
            .sqrt();
        assert!(rms < 0.5, "reprojection RMS {rms} px");
        // A file that is not a calibration is named.
        let e = read_lens(&data.join("left01.jpg")).unwrap_err().to_string();
        assert!(e.contains("left01.jpg"), "{e}");
        let e = read_lens(&data.join("none.yml")).unwrap_err().to_string();
        assert!(e.contains("none.yml: no such file"), "{e}");
    }

    #[test]
    fn the_rotation_average_ignores_the_quaternions_sign() {
        let a = na::UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3);
        let b = na::UnitQuaternion::from_euler_angles(0.1, 0.2, 0.32);
        let flipped = na::UnitQuaternion::new_unchecked(-b.into_inner());
        let mean = average_rotation(&[a, flipped]);
        let mid = na::UnitQuaternion::from_euler_angles(0.1, 0.2, 0.31);
        assert!(mean.angle_to(&mid) < 1e-3, "{}", mean.angle_to(&mid));
    }
}
