//! The thesis's latency compensation, measured (5.2.3). The robot walks towards a
//! chessboard lying on the floor; each frame's board corners are cast through the
//! calibrated camera (intrinsics, mount) from the body pose of the fused odometry
//! onto the ground plane, and their centre is a fixed point of the world. Paired
//! with its exposure's pose (the stamp less the calibrated lag, stale frames left
//! out: [`Pairing`]) the point holds still; paired with the pose of its arrival,
//! stale frames and all, it jitters. Both spreads are reported, with the stale
//! frames caught and the exposures' timing against the HIL's truth of each frame.

use std::path::{Path, PathBuf};
use std::time::Duration;

use nalgebra as na;
use opencv::calib3d;
use opencv::core::{Mat, Point2f, Vector};
use untether_core::time::Instant;
use untether_recording::Recording;
use untether_recording::channels::TRUTH_CAMERA;

use super::capture::{Capture, Captured, Progress};
use super::extrinsics::Mount;
use super::intrinsics::{Board, CalibrationError, Lens, find_board, grey, lens_mats};
use crate::camera::{Frame, Paired, Pairing, PairingCounts, StampLag};
use crate::estimate::PoseHistory;

/// Longest a frame waits for the estimate to reach its exposure.
pub const POSE_WAIT: Duration = Duration::from_secs(5);

/// What the measurement runs on the HIL.
#[derive(Clone, Debug)]
pub struct Setup<'a> {
    /// The HIL program.
    pub hil: &'a Path,
    /// The scenario: a camera, and the board lying on the floor ahead.
    pub scenario: &'a Path,
    /// The HIL's seed.
    pub seed: u64,
    /// The plan (`untether run --behaviour` items): a walk towards the board.
    pub plan: &'a [String],
    /// The longest it runs, s of the robot's clock.
    pub limit_s: f64,
    /// The camera's intrinsic calibration.
    pub lens: Lens,
    /// Its extrinsic calibration.
    pub mount: Mount,
    /// Its latency calibration.
    pub lag: StampLag,
    /// The board.
    pub board: Board,
    /// The ground plane's height in the world, m (the board's face on it).
    pub ground_z: f64,
}

/// How far a fixed point cast from frames moved about its mean.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Spread {
    /// Frames that gave the point.
    pub frames: usize,
    /// RMS distance from the mean, m (on the ground: x and y).
    pub rms_m: f64,
    /// Largest distance from the mean, m.
    pub max_m: f64,
}

impl Spread {
    fn of(points: &[na::Vector2<f64>]) -> Spread {
        if points.is_empty() {
            return Spread::default();
        }
        let n = points.len() as f64;
        let mean = points.iter().sum::<na::Vector2<f64>>() / n;
        let d: Vec<f64> = points.iter().map(|p| (p - mean).norm()).collect();
        Spread {
            frames: points.len(),
            rms_m: (d.iter().map(|d| d * d).sum::<f64>() / n).sqrt(),
            max_m: d.iter().copied().fold(0.0, f64::max),
        }
    }

    fn json(&self) -> serde_json::Value {
        serde_json::json!({ "frames": self.frames, "rms_m": self.rms_m, "max_m": self.max_m })
    }
}

/// What the measurement found.
#[derive(Clone, Debug, PartialEq)]
pub struct Compensation {
    /// Frames received.
    pub frames: usize,
    /// What the pairing did with them.
    pub pairing: PairingCounts,
    /// The point's spread from frames paired with their exposure's pose.
    pub compensated: Spread,
    /// … from every frame with the pose of its arrival.
    pub uncompensated: Spread,
    /// Stale frames among those received, by the HIL's truth.
    pub stale_true: usize,
    /// Of them, left out by the pairing.
    pub stale_caught: usize,
    /// Fresh frames left out as stale.
    pub fresh_dropped: usize,
    /// Mean and largest error of the paired frames' exposure times against the
    /// truth, ms.
    pub exposure_error_ms: (f64, f64),
}

impl Compensation {
    /// The result as one JSON object (`untether calibrate compensation --json`).
    pub fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "frames": self.frames,
            "posed": self.pairing.posed,
            "stale": self.pairing.stale,
            "unposed": self.pairing.unposed,
            "compensated": self.compensated.json(),
            "uncompensated": self.uncompensated.json(),
            "stale_true": self.stale_true,
            "stale_caught": self.stale_caught,
            "fresh_dropped": self.fresh_dropped,
            "exposure_error_ms": { "mean": self.exposure_error_ms.0, "max": self.exposure_error_ms.1 },
        })
    }

    /// What it found, for a person.
    pub fn report(&self) -> String {
        let spread = |s: &Spread| {
            format!(
                "RMS {:.1} mm, largest {:.1} mm over {} frames",
                s.rms_m * 1e3,
                s.max_m * 1e3,
                s.frames
            )
        };
        format!(
            "{} frames: {} paired, {} stale left out ({} of the {} stale by the truth; {} fresh), {} without a pose\n\
             the board's centre on the ground, paired with the exposure's pose: {}\n\
             … with the pose of the frame's arrival, stale frames kept: {}\n\
             exposure times against the truth: mean {:.2} ms, largest {:.2} ms\n",
            self.frames,
            self.pairing.posed,
            self.pairing.stale,
            self.stale_caught,
            self.stale_true,
            self.fresh_dropped,
            self.pairing.unposed,
            spread(&self.compensated),
            spread(&self.uncompensated),
            self.exposure_error_ms.0,
            self.exposure_error_ms.1,
        )
    }
}

/// Casts the image points through the camera at `camera` (the optical frame in the
/// world) onto the plane z = `ground_z`; their mean there, or `None` if a ray misses.
fn on_ground(
    undistorted: &[na::Vector2<f64>],
    camera: &na::Isometry3<f64>,
    ground_z: f64,
) -> Option<na::Vector2<f64>> {
    let origin = camera.translation.vector;
    let mut sum = na::Vector2::zeros();
    for p in undistorted {
        let ray = camera.rotation * na::Vector3::new(p.x, p.y, 1.0);
        if ray.z >= -1e-9 {
            return None;
        }
        let s = (ground_z - origin.z) / ray.z;
        let hit = origin + ray * s;
        sum += na::Vector2::new(hit.x, hit.y);
    }
    (!undistorted.is_empty()).then(|| sum / undistorted.len() as f64)
}

/// The board's corners in `frame`, undistorted to the normalised image plane.
fn corners(
    frame: &Frame,
    board: &Board,
    camera: &Mat,
    distortion: &Mat,
) -> Result<Option<Vec<na::Vector2<f64>>>, CalibrationError> {
    let Some(found) = find_board(&grey(frame)?, board, true)? else {
        return Ok(None);
    };
    let mut normal = Vector::<Point2f>::new();
    calib3d::undistort_points(
        &found,
        &mut normal,
        camera,
        distortion,
        &Mat::default(),
        &Mat::default(),
    )?;
    Ok(Some(
        normal
            .iter()
            .map(|p| na::Vector2::new(f64::from(p.x), f64::from(p.y)))
            .collect(),
    ))
}

/// One received frame's outcome, for the comparison with the truth.
struct Seen {
    stale: bool,
    exposure: Option<Instant>,
}

/// Runs the measurement.
pub fn measure(setup: &Setup<'_>) -> Result<Compensation, CalibrationError> {
    let truth_file = temp_recording();
    let poses = PoseHistory::default();
    let capture = Capture {
        record: None,
        hil_record: Some(&truth_file),
        poses: poses.clone(),
        ..Capture::on_hil(
            setup.hil,
            setup.scenario,
            setup.seed,
            setup.plan,
            setup.limit_s,
        )
    };
    let gathered = run(setup, &capture, poses)
        .and_then(|gathered| read_truth(&truth_file).map(|truth| (gathered, truth)));
    let _ = std::fs::remove_file(&truth_file);
    let (gathered, truth) = gathered?;
    let seen = &gathered.seen;
    // The k-th frame received is the k-th handed over (the stream keeps order).
    let mut delivered: Vec<_> = truth
        .iter()
        .filter_map(|t| t.delivered_us.map(|d| (d, t)))
        .collect();
    delivered.sort_by_key(|(d, _)| *d);
    let (mut stale_true, mut stale_caught, mut fresh_dropped) = (0, 0, 0);
    let mut errors = Vec::new();
    for (outcome, (_, t)) in seen.iter().zip(&delivered) {
        let stale = t.replaced_by.is_some();
        stale_true += usize::from(stale);
        stale_caught += usize::from(stale && outcome.stale);
        fresh_dropped += usize::from(!stale && outcome.stale);
        if let (Some(exposure), false) = (outcome.exposure, stale) {
            errors.push((exposure.micros() as f64 - t.exposure_robot_time as f64).abs() * 1e-3);
        }
    }
    let n = errors.len().max(1) as f64;
    Ok(Compensation {
        frames: seen.len(),
        pairing: gathered.pairing,
        compensated: Spread::of(&gathered.compensated),
        uncompensated: Spread::of(&gathered.uncompensated),
        stale_true,
        stale_caught,
        fresh_dropped,
        exposure_error_ms: (
            errors.iter().sum::<f64>() / n,
            errors.iter().copied().fold(0.0, f64::max),
        ),
    })
}

/// What a run gathered: each frame's outcome, and the board's centre on the floor
/// from the frames paired each way.
struct Gathered {
    seen: Vec<Seen>,
    compensated: Vec<na::Vector2<f64>>,
    uncompensated: Vec<na::Vector2<f64>>,
    pairing: PairingCounts,
}

fn run(
    setup: &Setup<'_>,
    capture: &Capture<'_>,
    poses: PoseHistory,
) -> Result<Gathered, CalibrationError> {
    let (camera, distortion) = lens_mats(&setup.lens)?;
    let optical = setup.mount.optical_in_body();
    let mut pairing = Pairing::new(setup.lag, poses.clone());
    let (mut compensated, mut uncompensated) = (Vec::new(), Vec::new());
    let mut seen = Vec::new();
    let mut failed = None;
    let expected = (setup.limit_s * 15.0) as usize;
    let mut progress = Progress::new("frames", expected.max(1));
    let result = super::capture::run_with_states(capture, |item| {
        let Captured::Frame(frame) = item else {
            return Ok(false);
        };
        let step = || -> Result<Seen, CalibrationError> {
            let found = corners(&frame, &setup.board, &camera, &distortion)?;
            // Without compensation: the pose when the frame came, whatever it is.
            let arrival = Instant::from_micros(frame.arrival_us);
            if let (Some(found), Ok(body)) = (
                &found,
                poses.wait_for(arrival, POSE_WAIT).map(|p| p.cast::<f64>()),
            ) {
                uncompensated.extend(on_ground(found, &(body * optical), setup.ground_z));
            }
            Ok(match pairing.pair(frame, POSE_WAIT) {
                Paired::Posed(p) => {
                    if let Some(found) = &found {
                        let body = p.body.cast::<f64>();
                        compensated.extend(on_ground(found, &(body * optical), setup.ground_z));
                    }
                    Seen {
                        stale: false,
                        exposure: Some(p.exposure),
                    }
                }
                Paired::Stale(..) => Seen {
                    stale: true,
                    exposure: None,
                },
                Paired::Unposed(..) => Seen {
                    stale: false,
                    exposure: None,
                },
            })
        };
        match step() {
            Ok(s) => seen.push(s),
            Err(e) => {
                failed = Some(e);
                return Ok(true);
            }
        }
        progress.show(
            seen.len(),
            &format!("({} with the board)", uncompensated.len()),
        );
        Ok(false)
    });
    progress.finish();
    if let Some(e) = failed {
        return Err(e);
    }
    result?;
    Ok(Gathered {
        seen,
        compensated,
        uncompensated,
        pairing: pairing.counts(),
    })
}

fn temp_recording() -> PathBuf {
    std::env::temp_dir().join(format!(
        "untether-compensation-{}-{}.mcap",
        std::process::id(),
        crate::link::random_session()
    ))
}

fn read_truth(
    path: &Path,
) -> Result<Vec<untether_recording::messages::CameraTruth>, CalibrationError> {
    let bad = |why: String| CalibrationError::BadFile {
        what: "the HIL's recording",
        path: path.to_path_buf(),
        why,
    };
    let recording = Recording::open(path).map_err(|e| bad(e.to_string()))?;
    let mut truth = Vec::new();
    for message in recording.messages().map_err(|e| bad(e.to_string()))? {
        let message = message.map_err(|e| bad(e.to_string()))?;
        if let Some(t) = message.decode(&TRUTH_CAMERA) {
            truth.push(t.map_err(|e| bad(e.to_string()))?);
        }
    }
    Ok(truth)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rays_meet_the_ground_where_the_camera_looks() {
        // A camera 1 m up looking straight down (optical z along −z, x along x).
        let down = na::Isometry3::from_parts(
            na::Translation3::new(0.5, 0.0, 1.0),
            na::UnitQuaternion::from_axis_angle(&na::Vector3::x_axis(), std::f64::consts::PI),
        );
        let centre = on_ground(
            &[na::Vector2::new(0.1, 0.0), na::Vector2::new(-0.1, 0.2)],
            &down,
            0.0,
        )
        .unwrap();
        // x right stays x; y down turns into −y when looking down.
        assert!(
            (centre - na::Vector2::new(0.5, -0.1)).norm() < 1e-12,
            "{centre}"
        );
        // Looking up, nothing meets the ground.
        let up = na::Isometry3::translation(0.0, 0.0, 1.0);
        assert_eq!(on_ground(&[na::Vector2::zeros()], &up, 0.0), None);
    }

    #[test]
    fn a_spread_is_about_the_mean() {
        let s = Spread::of(&[na::Vector2::new(1.0, 0.0), na::Vector2::new(-1.0, 0.0)]);
        assert_eq!((s.frames, s.rms_m, s.max_m), (2, 1.0, 1.0));
        assert_eq!(Spread::of(&[]).frames, 0);
    }
}
