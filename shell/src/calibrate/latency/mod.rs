//! How late a frame's stamp is (thesis 5.2.3): the robot sways side to side in
//! front of a still scene; a few corners near the image centre are tracked from
//! frame to frame with OpenCV's pyramidal Lucas-Kanade (each checked by tracking it
//! back), and their median horizontal travel is one signal, at the frames' stamps; the centroid of the feet in the body
//! frame, from the joint angles of the state stream, and the body's roll and yaw
//! from its attitude are the other, at the states' onboard stamps. Both follow the body's
//! sway, so the frames' signal is the states' (weighted as a least-squares fit
//! finds them) delayed by the stamps' lag: the lag is the shift that fits best,
//! searched every millisecond and refined between milliseconds by a parabola
//! through the peak (a fraction of a frame, not the best whole frame). The
//! confidence is that fit's multiple correlation.

use std::path::Path;

use nalgebra::{Quaternion, UnitQuaternion};
use opencv::core::{Mat, Point2f, Size, TermCriteria, Vector};
use opencv::prelude::*;
use opencv::{core, imgproc, video};
use untether_core::kinematics::LITTLEDOG;
use untether_core::protocol::State;

use super::capture::{Capture, Captured, Progress};
use super::intrinsics::{CalibrationError, grey};
use crate::camera::{Frame, StampKind};

/// Lags searched, either way, ms.
pub const SEARCH_MS: f64 = 400.0;
/// The least peak correlation for a result.
pub const MIN_CONFIDENCE: f64 = 0.9;
/// Corners tracked (the thesis's 10).
pub const CORNERS: i32 = 10;
/// Fewer corners than this left and new ones are found.
const REFILL: usize = 6;
/// How far a corner tracked to the next frame and back may land from where it
/// started, px.
const FORTH_AND_BACK_PX: f64 = 0.5;

/// Why no lag came out.
#[derive(Debug, thiserror::Error)]
pub enum LatencyError {
    /// Too little of either signal.
    #[error(
        "{frames} frames and {states} states tracked; at least 30 frames over 2 s of states are needed"
    )]
    TooShort {
        /// Frames tracked.
        frames: usize,
        /// States.
        states: usize,
    },
    /// The signals do not follow each other.
    #[error(
        "the image's motion and the feet's agree at best to a correlation of {0:.2}, below \
         {MIN_CONFIDENCE}: did the robot sway, and the scene hold still?"
    )]
    NoAgreement(f64),
}

/// A signal: (time s, value), in time order.
pub type Signal = Vec<(f64, f64)>;

/// The lag found.
#[derive(Clone, Debug, PartialEq)]
pub struct LagFit {
    /// How far a frame's stamp follows the exposure, ms (negative: leads).
    pub stamp_lag_ms: f64,
    /// The correlation at the lag, in [0, 1].
    pub confidence: f64,
    /// The correlation at each whole millisecond searched: (lag ms, |r|).
    pub curve: Vec<(f64, f64)>,
}

/// The parts of the body's sway the states give, each a way the camera moves: the
/// feet's centroid across the body (m, from the encoders: the body's sideways
/// travel over its feet), and the body's roll and yaw (rad, from the attitude,
/// relative to the capture's first state), with which the camera on its boom
/// swings sideways and turns. The body rocks and twists on the give of its legs
/// (backlash, a lightly loaded foot sliding), behind the sway, and the encoders do
/// not see it.
pub const SWAY_PARTS: usize = 3;

/// The sway at one state: [`SWAY_PARTS`] values.
pub type Sway = [f64; SWAY_PARTS];

/// The states' signal: (time s, sway), in time order.
pub type States = Vec<(f64, Sway)>;

/// `signal` at `t` (linear between samples), inside its span.
fn sample<const N: usize>(signal: &[(f64, [f64; N])], t: f64) -> Option<[f64; N]> {
    let i = signal.partition_point(|(ts, _)| *ts <= t);
    let (a, b) = (signal.get(i.checked_sub(1)?)?, signal.get(i)?);
    let f = (t - a.0) / (b.0 - a.0);
    Some(std::array::from_fn(|k| a.1[k] + f * (b.1[k] - a.1[k])))
}

/// The image's signal as the sway explains it: an offset plus a weight for each
/// of the sway's parts, fitted by least squares.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Explained {
    offset: f64,
    weights: Sway,
    /// The multiple correlation of the fit, in [0, 1].
    r: f64,
}

/// Fits each frame's value by the sway at its stamp less `lag` s.
fn explain(frames: &[(f64, f64)], states: &[(f64, Sway)], lag: f64) -> Option<Explained> {
    use nalgebra::{SMatrix, SVector};
    let pairs: Vec<(f64, Sway)> = frames
        .iter()
        .filter_map(|(t, v)| sample(states, t - lag).map(|s| (*v, s)))
        .collect();
    let n = pairs.len() as f64;
    if n < (SWAY_PARTS + 2) as f64 {
        return None;
    }
    let my = pairs.iter().map(|p| p.0).sum::<f64>() / n;
    let mx: Sway = std::array::from_fn(|k| pairs.iter().map(|p| p.1[k]).sum::<f64>() / n);
    // The centred normal equations sxx · w = sxy.
    let mut sxx = SMatrix::<f64, SWAY_PARTS, SWAY_PARTS>::zeros();
    let (mut sxy, mut syy) = (SVector::<f64, SWAY_PARTS>::zeros(), 0.0);
    for (y, x) in &pairs {
        let dx = SVector::<f64, SWAY_PARTS>::from_fn(|k, _| x[k] - mx[k]);
        let dy = y - my;
        syy += dy * dy;
        sxy += dx * dy;
        sxx += dx * dx.transpose();
    }
    if syy <= 0.0 {
        return None;
    }
    // Solved on the parts' scales made equal, with a whisker of ridge: a part that
    // does not move (a body that does not rock) gets no weight
    // instead of a singular system.
    let scale = SVector::<f64, SWAY_PARTS>::from_fn(|k, _| {
        let d = sxx[(k, k)];
        if d > 0.0 { 1.0 / d.sqrt() } else { 0.0 }
    });
    let scaled = SMatrix::<f64, SWAY_PARTS, SWAY_PARTS>::from_fn(|i, j| {
        sxx[(i, j)] * scale[i] * scale[j] + if i == j { 1e-9 } else { 0.0 }
    });
    let solved = scaled.cholesky()?.solve(&sxy.component_mul(&scale));
    let weights: Sway = std::array::from_fn(|k| solved[k] * scale[k]);
    let explained: f64 = (0..SWAY_PARTS).map(|k| weights[k] * sxy[k]).sum();
    Some(Explained {
        offset: my - (0..SWAY_PARTS).map(|k| weights[k] * mx[k]).sum::<f64>(),
        weights,
        r: (explained / syy).clamp(0.0, 1.0).sqrt(),
    })
}

/// How well `frames` follow `states` shifted by `lag` s: the multiple correlation
/// of [`explain`]'s fit, in [0, 1].
fn correlation(frames: &[(f64, f64)], states: &[(f64, Sway)], lag: f64) -> f64 {
    explain(frames, states, lag).map_or(0.0, |e| e.r)
}

/// The lag of `frames` behind `states` (both in s on one clock).
pub fn fit_lag(frames: &[(f64, f64)], states: &[(f64, Sway)]) -> Result<LagFit, LatencyError> {
    let span = states.last().map_or(0.0, |l| l.0) - states.first().map_or(0.0, |f| f.0);
    if frames.len() < 30 || span < 2.0 {
        return Err(LatencyError::TooShort {
            frames: frames.len(),
            states: states.len(),
        });
    }
    let steps = SEARCH_MS as i64;
    let curve: Vec<(f64, f64)> = (-steps..=steps)
        .map(|ms| {
            let lag = ms as f64;
            (lag, correlation(frames, states, lag * 1e-3))
        })
        .collect();
    let (i, &(lag, peak)) = curve
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.1.total_cmp(&b.1.1))
        .expect("the search has lags");
    // A parabola through the peak and its neighbours puts it between milliseconds.
    let refined = match (
        i.checked_sub(1).and_then(|j| curve.get(j)),
        curve.get(i + 1),
    ) {
        (Some(&(_, before)), Some(&(_, after))) => {
            let bend = before - 2.0 * peak + after;
            if bend < 0.0 {
                lag + 0.5 * (before - after) / bend
            } else {
                lag
            }
        }
        _ => lag,
    };
    let confidence = correlation(frames, states, refined * 1e-3);
    if confidence < MIN_CONFIDENCE {
        return Err(LatencyError::NoAgreement(confidence));
    }
    Ok(LagFit {
        stamp_lag_ms: refined,
        confidence,
        curve,
    })
}

/// The feet's centroid across the body (y, body frame, m) from a state's joint
/// angles.
pub fn feet_centroid_y(state: &State) -> f64 {
    let q = &state.joint_angles;
    (0..4)
        .map(|leg| {
            let angles = [q[3 * leg], q[3 * leg + 1], q[3 * leg + 2]].map(f64::from);
            LITTLEDOG.legs[leg].foot_position(angles).y
        })
        .sum::<f64>()
        / 4.0
}

/// Corners near the image centre tracked from frame to frame; their median
/// horizontal travel, summed over the frames, is the image's signal.
pub struct Tracker {
    previous: Option<(Mat, Vector<Point2f>)>,
    travel_px: f64,
    last_sequence: Option<u32>,
    /// Frames skipped as duplicates (a sequence number not after the last).
    pub duplicates: u64,
}

impl Default for Tracker {
    fn default() -> Self {
        Tracker::new()
    }
}

impl Tracker {
    /// Nothing tracked yet.
    pub fn new() -> Tracker {
        Tracker {
            previous: None,
            travel_px: 0.0,
            last_sequence: None,
            duplicates: 0,
        }
    }

    /// Corners worth tracking in the middle third of `grey`.
    fn corners(grey: &Mat) -> Result<Vector<Point2f>, opencv::Error> {
        let (w, h) = (grey.cols(), grey.rows());
        let mut mask = Mat::zeros(h, w, core::CV_8UC1)?.to_mat()?;
        imgproc::rectangle(
            &mut mask,
            core::Rect::new(w / 3, h / 3, w / 3, h / 3),
            core::Scalar::all(255.0),
            -1,
            imgproc::LINE_8,
            0,
        )?;
        let mut found = Vector::<Point2f>::new();
        imgproc::good_features_to_track(
            grey, &mut found, CORNERS, 0.01, 10.0, &mask, 3, false, 0.04,
        )?;
        Ok(found)
    }

    /// Where each of `points` went from `from` to `to` (pyramidal Lucas-Kanade),
    /// and whether it was found.
    fn flow(
        from: &Mat,
        to: &Mat,
        points: &Vector<Point2f>,
    ) -> Result<Vec<(Point2f, bool)>, opencv::Error> {
        if points.is_empty() {
            return Ok(Vec::new());
        }
        let mut next = Vector::<Point2f>::new();
        let (mut status, mut error) = (Vector::<u8>::new(), Vector::<f32>::new());
        let criteria =
            TermCriteria::new(core::TermCriteria_COUNT + core::TermCriteria_EPS, 30, 0.01)?;
        video::calc_optical_flow_pyr_lk(
            from,
            to,
            points,
            &mut next,
            &mut status,
            &mut error,
            Size::new(21, 21),
            3,
            criteria,
            0,
            1e-4,
        )?;
        Ok(next
            .iter()
            .zip(status.iter())
            .map(|(p, ok)| (p, ok == 1))
            .collect())
    }

    /// The image's signal after `frame`, px; `None` for a duplicate (an older
    /// frame again) or a frame with nothing to track.
    pub fn track(&mut self, frame: &Frame) -> Result<Option<f64>, CalibrationError> {
        if self.last_sequence.is_some_and(|s| frame.sequence <= s) {
            self.duplicates += 1;
            return Ok(None);
        }
        self.last_sequence = Some(frame.sequence);
        let grey = grey(frame)?;
        let Some((before, points)) = self.previous.take() else {
            let points = Tracker::corners(&grey)?;
            let tracked = !points.is_empty();
            self.previous = Some((grey, points));
            return Ok(tracked.then_some(self.travel_px));
        };
        let next = Tracker::flow(&before, &grey, &points)?;
        // Tracked back again, a corner must come home (within FORTH_AND_BACK_PX):
        // on a chessboard's repeating pattern a corner can slip to its neighbour.
        let back = Tracker::flow(&grey, &before, &next.iter().map(|(b, _)| *b).collect())?;
        let kept: Vec<(Point2f, Point2f)> = points
            .iter()
            .zip(next.iter().zip(back.iter()))
            .filter(|(a, ((_, ahead), (home, back)))| {
                *ahead && *back && (*home - *a).norm() <= FORTH_AND_BACK_PX
            })
            .map(|(a, ((b, _), _))| (a, *b))
            .collect();
        if !kept.is_empty() {
            // The median travel: one corner gone astray does not move the signal.
            let mut travel: Vec<f64> = kept.iter().map(|(a, b)| f64::from(b.x - a.x)).collect();
            travel.sort_by(f64::total_cmp);
            let mid = travel.len() / 2;
            self.travel_px += if travel.len() % 2 == 1 {
                travel[mid]
            } else {
                0.5 * (travel[mid - 1] + travel[mid])
            };
        }
        let mut points: Vector<Point2f> = kept.iter().map(|(_, b)| *b).collect();
        if points.len() < REFILL {
            points = Tracker::corners(&grey)?;
        }
        self.previous = Some((grey, points));
        Ok((!kept.is_empty()).then_some(self.travel_px))
    }
}

/// What the capture's first seconds hold (the stand, the settling, the sway's
/// ramp), left out of the signals, s.
pub const SETTLE_S: f64 = 3.0;

/// A capture's two signals, gathered from [`SETTLE_S`] after its first state.
pub struct Collector {
    tracker: Tracker,
    start: Option<f64>,
    /// The frames' signal: (stamp s, px).
    pub frames: Signal,
    /// The feet's signal: (onboard stamp s, m).
    pub states: States,
    /// The first state's attitude: the sway's roll and yaw are taken from it.
    first: Option<UnitQuaternion<f64>>,
    device: Option<bool>,
}

impl Default for Collector {
    fn default() -> Self {
        Collector::new()
    }
}

impl Collector {
    /// Nothing gathered yet.
    pub fn new() -> Collector {
        Collector {
            tracker: Tracker::new(),
            start: None,
            frames: Vec::new(),
            states: Vec::new(),
            first: None,
            device: None,
        }
    }

    /// Takes what a capture handed over.
    pub fn take(&mut self, item: Captured) -> Result<(), CalibrationError> {
        match item {
            Captured::Frame(frame) => {
                // The camera's own stamp when it gives one, else the arrival's.
                let stamp = frame.device_stamp_us.unwrap_or(frame.arrival_us);
                self.device.get_or_insert(frame.device_stamp_us.is_some());
                let t = stamp as f64 * 1e-6;
                // Tracked from the start, so the image's travel is continuous.
                if let Some(v) = self.tracker.track(&frame)?
                    && self.settled(t)
                {
                    self.frames.push((t, v));
                }
            }
            Captured::State { onboard_us, state } => {
                let t = onboard_us as f64 * 1e-6;
                self.start.get_or_insert(t);
                if self.settled(t) && self.states.last().is_none_or(|(last, _)| *last < t) {
                    let sway = self.sway(&state);
                    self.states.push((t, sway));
                }
            }
            Captured::Mocap { .. } => {}
        }
        Ok(())
    }

    /// The sway a state gives.
    fn sway(&mut self, state: &State) -> Sway {
        let [w, x, y, z] = state.orientation.map(f64::from);
        let attitude = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
        // The turn since the first state, in the body frame of that state.
        let turn = self.first.get_or_insert(attitude).inverse() * attitude;
        let (roll, _, yaw) = turn.euler_angles();
        [feet_centroid_y(state), roll, yaw]
    }

    /// Whether `t` (s, onboard) is past the settling.
    fn settled(&self, t: f64) -> bool {
        self.start.is_some_and(|s| t >= s + SETTLE_S)
    }

    /// Which stamps the frames carried.
    pub fn stamp(&self) -> StampKind {
        if self.device == Some(true) {
            StampKind::Device
        } else {
            StampKind::Arrival
        }
    }

    /// Duplicate frames skipped.
    pub fn duplicates(&self) -> u64 {
        self.tracker.duplicates
    }
}

/// The two signals captured on the HIL while the robot sways, with a progress bar
/// on a terminal (frames tracked against the limit's).
pub fn collect_captured(
    capture: &Capture<'_>,
    collector: &mut Collector,
) -> Result<(), CalibrationError> {
    let expected = (capture.limit_s * 15.0) as usize;
    let mut progress = Progress::new("frames tracked", expected.max(1));
    let mut failed = None;
    let result = super::capture::run_with_states(capture, |item| {
        if let Err(e) = collector.take(item) {
            failed = Some(e);
            return Ok(true);
        }
        progress.show(collector.frames.len(), "");
        Ok(false)
    });
    progress.finish();
    if let Some(e) = failed {
        return Err(e);
    }
    result.map(|_| ()).map_err(CalibrationError::from)
}

/// The result as one JSON object (`untether calibrate latency --json`).
pub fn json(fit: &LagFit, collector: &Collector) -> serde_json::Value {
    serde_json::json!({
        "frames": collector.frames.len(),
        "stamp_lag_ms": fit.stamp_lag_ms,
        "confidence": fit.confidence,
        "stamp": collector.stamp().name(),
        "duplicates": collector.duplicates(),
    })
}

/// Writes the result as OpenCV FileStorage YAML: `stamp_lag_ms`, `confidence`,
/// `frames`, `stamp`.
pub fn write_yaml(
    path: &Path,
    fit: &LagFit,
    frames: usize,
    stamp: StampKind,
) -> Result<(), CalibrationError> {
    let mut fs = core::FileStorage::new(path, core::FileStorage_Mode::WRITE as i32, "")?;
    if !fs.is_opened()? {
        return Err(CalibrationError::Write {
            path: path.to_path_buf(),
            why: "cannot be created".into(),
        });
    }
    fs.write_f64("stamp_lag_ms", fit.stamp_lag_ms)?;
    fs.write_f64("confidence", fit.confidence)?;
    fs.write_i32("frames", frames as i32)?;
    fs.write_str("stamp", stamp.name())?;
    fs.release()?;
    Ok(())
}

#[cfg(feature = "plot")]
mod plot;
#[cfg(feature = "plot")]
pub use plot::plot;

#[cfg(test)]
mod tests {
    use super::*;

    /// A sway seen by the states at 100 Hz and by frames at `fps`, whose stamps
    /// follow the motion by `lag_ms`, with a little noise; the body also rocks and
    /// twists, `give` rad at the sway's peak and 150 ms and 100 ms behind it,
    /// which the image sees as the camera swinging on its boom and turning.
    fn signals(fps: f64, lag_ms: f64, give: f64) -> (Signal, States) {
        let motion = |t: f64| {
            (std::f64::consts::TAU * t / 2.0).sin() + 0.3 * (std::f64::consts::TAU * t / 0.7).sin()
        };
        let roll = |t: f64| give * motion(t - 0.15);
        let yaw = |t: f64| 0.5 * give * motion(t - 0.1);
        let states = (0..1000).map(|i| {
            let t = i as f64 * 0.01;
            (t, [-0.03 * motion(t), roll(t), yaw(t)])
        });
        let mut noise = 0x2545_f491_4f6c_dd1d_u64;
        let frames = (0..(10.0 * fps) as usize).map(|i| {
            let exposure = i as f64 / fps;
            noise ^= noise << 13;
            noise ^= noise >> 7;
            noise ^= noise << 17;
            let n = (noise >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
            let px = 40.0 * motion(exposure) + 600.0 * roll(exposure) - 500.0 * yaw(exposure);
            (exposure + lag_ms * 1e-3, px + 0.2 * n)
        });
        (frames.collect(), states.collect())
    }

    #[test]
    fn the_lag_is_found_between_frames_either_way() {
        for (fps, lag) in [(15.0, 60.0), (30.0, -30.0), (15.0, 63.4)] {
            let (frames, states) = signals(fps, lag, 0.0);
            let fit = fit_lag(&frames, &states).unwrap();
            assert!(
                (fit.stamp_lag_ms - lag).abs() < 0.5,
                "{fps} fps, {lag} ms: found {}",
                fit.stamp_lag_ms
            );
            assert!(fit.confidence > 0.99, "{}", fit.confidence);
        }
    }

    #[test]
    fn a_rock_and_a_twist_the_encoders_miss_are_taken_from_the_attitude() {
        let (frames, states) = signals(15.0, 60.0, 0.04);
        let fit = fit_lag(&frames, &states).unwrap();
        assert!(
            (fit.stamp_lag_ms - 60.0).abs() < 1.0,
            "{}",
            fit.stamp_lag_ms
        );
        // The feet's centroid alone takes the give's delay for the camera's.
        let feet_only: States = states.iter().map(|(t, x)| (*t, [x[0], 0.0, 0.0])).collect();
        let biased = fit_lag(&frames, &feet_only).unwrap();
        assert!(
            (biased.stamp_lag_ms - 60.0).abs() > 3.0,
            "{}",
            biased.stamp_lag_ms
        );
    }

    #[test]
    fn unrelated_or_short_signals_are_refused() {
        let (frames, states) = signals(15.0, 60.0, 0.0);
        let e = fit_lag(&frames[..10], &states).unwrap_err().to_string();
        assert!(e.contains("10 frames"), "{e}");
        let flat: Signal = frames.iter().map(|(t, _)| (*t, (t * 77.0).sin())).collect();
        let e = fit_lag(&flat, &states).unwrap_err().to_string();
        assert!(e.contains("did the robot sway"), "{e}");
    }
}
