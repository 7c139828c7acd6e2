//! How late a frame's stamp is (thesis 5.2.3): the robot sways side to side in
//! front of a still scene; a few corners near the image centre are tracked from
//! frame to frame with OpenCV's pyramidal Lucas-Kanade, and their mean horizontal
//! travel is one signal, at the frames' stamps; the centroid of the feet in the body
//! frame, from the joint angles of the state stream, is the other, at the states'
//! onboard stamps. Both follow the body's sway, so the frames' signal is the feet's
//! delayed by the stamps' lag: the lag is the shift that correlates them best,
//! searched every millisecond and refined between milliseconds by a parabola
//! through the peak (a fraction of a frame, not the best whole frame). The
//! confidence is that peak's correlation.

use std::path::Path;

use opencv::core::{Mat, Point2f, Size, TermCriteria, Vector};
use opencv::prelude::*;
use opencv::{core, imgproc, video};
use untether_core::kinematics::LITTLEDOG;
use untether_core::protocol::State;

use super::capture::{Capture, Captured, Progress};
use super::intrinsics::{CalibrationError, grey};
use crate::camera::{Frame, StampKind, StampLag};

/// Lags searched, either way, ms.
pub const SEARCH_MS: f64 = 400.0;
/// The least peak correlation for a result.
pub const MIN_CONFIDENCE: f64 = 0.9;
/// Corners tracked (the thesis's 10).
pub const CORNERS: i32 = 10;
/// Fewer corners than this left and new ones are found.
const REFILL: usize = 6;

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

/// `signal` at `t` (linear between samples), inside its span.
fn sample(signal: &[(f64, f64)], t: f64) -> Option<f64> {
    let i = signal.partition_point(|(ts, _)| *ts <= t);
    let (a, b) = (signal.get(i.checked_sub(1)?)?, signal.get(i)?);
    let f = (t - a.0) / (b.0 - a.0);
    Some(a.1 + f * (b.1 - a.1))
}

/// The correlation of `frames` with `states` shifted by `lag` s: |Pearson r| of
/// each frame's value against the states' at its stamp less the lag.
fn correlation(frames: &[(f64, f64)], states: &[(f64, f64)], lag: f64) -> f64 {
    let pairs: Vec<(f64, f64)> = frames
        .iter()
        .filter_map(|(t, v)| sample(states, t - lag).map(|s| (*v, s)))
        .collect();
    let n = pairs.len() as f64;
    if n < 3.0 {
        return 0.0;
    }
    let (mx, my) = pairs
        .iter()
        .fold((0.0, 0.0), |(a, b), (x, y)| (a + x / n, b + y / n));
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (x, y) in &pairs {
        sxy += (x - mx) * (y - my);
        sxx += (x - mx).powi(2);
        syy += (y - my).powi(2);
    }
    if sxx <= 0.0 || syy <= 0.0 {
        return 0.0;
    }
    (sxy / (sxx * syy).sqrt()).abs()
}

/// The lag of `frames` behind `states` (both in s on one clock).
pub fn fit_lag(frames: &[(f64, f64)], states: &[(f64, f64)]) -> Result<LagFit, LatencyError> {
    let span = |s: &[(f64, f64)]| s.last().map_or(0.0, |l| l.0) - s.first().map_or(0.0, |f| f.0);
    if frames.len() < 30 || span(states) < 2.0 {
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

/// Corners near the image centre tracked from frame to frame; their mean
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
        let mut next = Vector::<Point2f>::new();
        let (mut status, mut error) = (Vector::<u8>::new(), Vector::<f32>::new());
        if !points.is_empty() {
            let criteria =
                TermCriteria::new(core::TermCriteria_COUNT + core::TermCriteria_EPS, 30, 0.01)?;
            video::calc_optical_flow_pyr_lk(
                &before,
                &grey,
                &points,
                &mut next,
                &mut status,
                &mut error,
                Size::new(21, 21),
                3,
                criteria,
                0,
                1e-4,
            )?;
        }
        let kept: Vec<(Point2f, Point2f)> = points
            .iter()
            .zip(next.iter())
            .zip(status.iter())
            .filter(|(_, ok)| *ok == 1)
            .map(|((a, b), _)| (a, b))
            .collect();
        if !kept.is_empty() {
            self.travel_px +=
                kept.iter().map(|(a, b)| f64::from(b.x - a.x)).sum::<f64>() / kept.len() as f64;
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
    pub states: Signal,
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
                    self.states.push((t, feet_centroid_y(&state)));
                }
            }
            Captured::Mocap { .. } => {}
        }
        Ok(())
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

/// Reads the lag a latency calibration wrote (`untether calibrate latency -o`): its
/// `stamp_lag_ms` and `stamp`.
pub fn read_yaml(path: &Path) -> Result<StampLag, CalibrationError> {
    let file = super::stored::Stored::open(path, "latency")?;
    let lag_ms = file.number("stamp_lag_ms")?;
    if lag_ms.abs() > 1000.0 {
        return Err(file.bad(format!("stamp_lag_ms {lag_ms}: more than a second")));
    }
    let name = file.text("stamp")?;
    let stamp = StampKind::parse(&name)
        .ok_or_else(|| file.bad(format!("stamp {name:?}: \"arrival\" or \"device\"")))?;
    Ok(StampLag { lag_ms, stamp })
}

/// Draws the thesis's figure 5.5: both signals, normalised, against time, the
/// frames' shifted back by the lag; and the correlation against the lag.
#[cfg(feature = "plot")]
pub fn plot(path: &Path, collector: &Collector, fit: &LagFit) -> Result<(), CalibrationError> {
    use plotters::prelude::*;
    let fail = |why: String| CalibrationError::Write {
        path: path.to_path_buf(),
        why,
    };
    let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, crate::odometry::FONT);
    let normalised = |s: &[(f64, f64)]| -> Vec<(f64, f64)> {
        let n = s.len().max(1) as f64;
        let mean = s.iter().map(|p| p.1).sum::<f64>() / n;
        let sd = (s.iter().map(|p| (p.1 - mean).powi(2)).sum::<f64>() / n)
            .sqrt()
            .max(1e-12);
        s.iter().map(|(t, v)| (*t, (v - mean) / sd)).collect()
    };
    let t0 = collector.states.first().map_or(0.0, |s| s.0);
    let lag = fit.stamp_lag_ms * 1e-3;
    let feet = normalised(&collector.states);
    let mut image = normalised(&collector.frames);
    // The image's sign follows the feet's.
    let sign = {
        let r: f64 = image
            .iter()
            .filter_map(|(t, v)| sample(&feet, t - lag).map(|f| f * v))
            .sum();
        if r < 0.0 { -1.0 } else { 1.0 }
    };
    image.iter_mut().for_each(|p| p.1 *= sign);
    let t_end = feet.last().map_or(1.0, |s| s.0 - t0).max(1e-3);
    let root = BitMapBackend::new(path, (1000, 700)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| fail(e.to_string()))?;
    let (top, bottom) = root.split_vertically(450);
    let mut chart = ChartBuilder::on(&top)
        .caption(
            format!(
                "stamp lag {:.1} ms (correlation {:.3}): the feet's centroid and the image's motion",
                fit.stamp_lag_ms, fit.confidence
            ),
            ("sans-serif", 20),
        )
        .margin(14)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..t_end, -3.0..3.0)
        .map_err(|e| fail(e.to_string()))?;
    chart
        .configure_mesh()
        .x_desc("onboard time, s")
        .y_desc("normalised")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| fail(e.to_string()))?;
    let series: [(&str, Signal, RGBColor); 3] = [
        (
            "feet centroid across the body (states)",
            feet.iter().map(|(t, v)| (t - t0, *v)).collect(),
            BLUE,
        ),
        (
            "image motion at the frames' stamps",
            image.iter().map(|(t, v)| (t - t0, *v)).collect(),
            RED,
        ),
        (
            "image motion, stamps less the lag",
            image.iter().map(|(t, v)| (t - t0 - lag, *v)).collect(),
            GREEN,
        ),
    ];
    for (label, points, colour) in series {
        chart
            .draw_series(LineSeries::new(points, colour.stroke_width(2)))
            .map_err(|e| fail(e.to_string()))?
            .label(label)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 24, y)], colour.stroke_width(2))
            });
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font(("sans-serif", 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|e| fail(e.to_string()))?;
    let mut lower = ChartBuilder::on(&bottom)
        .margin(14)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(-SEARCH_MS..SEARCH_MS, 0.0..1.0)
        .map_err(|e| fail(e.to_string()))?;
    lower
        .configure_mesh()
        .x_desc("lag, ms")
        .y_desc("|correlation|")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| fail(e.to_string()))?;
    lower
        .draw_series(LineSeries::new(
            fit.curve.iter().copied(),
            BLACK.stroke_width(2),
        ))
        .map_err(|e| fail(e.to_string()))?;
    root.present().map_err(|e| fail(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A sway seen by the states at 100 Hz and by frames at `fps`, whose stamps
    /// follow the motion by `lag_ms`, with a little noise.
    fn signals(fps: f64, lag_ms: f64) -> (Signal, Signal) {
        let motion = |t: f64| {
            (std::f64::consts::TAU * t / 2.0).sin() + 0.3 * (std::f64::consts::TAU * t / 0.7).sin()
        };
        let states = (0..1000).map(|i| {
            let t = i as f64 * 0.01;
            (t, -0.03 * motion(t))
        });
        let mut noise = 0x2545_f491_4f6c_dd1d_u64;
        let frames = (0..(10.0 * fps) as usize).map(|i| {
            let exposure = i as f64 / fps;
            noise ^= noise << 13;
            noise ^= noise >> 7;
            noise ^= noise << 17;
            let n = (noise >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
            (exposure + lag_ms * 1e-3, 40.0 * motion(exposure) + 0.2 * n)
        });
        (frames.collect(), states.collect())
    }

    #[test]
    fn the_lag_is_found_between_frames_either_way() {
        for (fps, lag) in [(15.0, 60.0), (30.0, -30.0), (15.0, 63.4)] {
            let (frames, states) = signals(fps, lag);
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
    fn unrelated_or_short_signals_are_refused() {
        let (frames, states) = signals(15.0, 60.0);
        let e = fit_lag(&frames[..10], &states).unwrap_err().to_string();
        assert!(e.contains("10 frames"), "{e}");
        let flat: Signal = frames.iter().map(|(t, _)| (*t, (t * 77.0).sin())).collect();
        let e = fit_lag(&flat, &states).unwrap_err().to_string();
        assert!(e.contains("did the robot sway"), "{e}");
    }
}
