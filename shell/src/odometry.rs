//! Odometry evaluation: a recorded run replayed through the core's estimators and
//! judged by the run's motion capture (`untether odometry eval`).
//!
//! The recording (docs/recording.md) holds what the estimators need: every robot
//! state as it arrived (`/robot/state`), the stance set the controller used for it
//! (`/controller`, matched by the state's `robot_time`), and the motion-capture
//! frames (`/mocap`) that serve as the truth, as they did for the thesis. Both are
//! stamped with the onboard computer's clock (log time), which lines the truth up
//! with the states. The estimators start at the recording's first state, at the
//! motion-capture pose then, and run to its end, as the live ones of `untether run`
//! do: the stand before the walk is part of the run (the fused filter measures its
//! attitude filter's drift there). The distance counts from the gait's start.
//!
//! One motion-capture frame's heading is good to about 0.1° (the HIL's; seed 1's
//! first frame is 0.38° off), and a start heading that far off puts a 3.2 m walk
//! 0.6 cm (2.1 cm) sideways at its end: the reference's error, not the estimator's.
//! So each estimator's track is turned about the start, once the run is over, by
//! its mean heading difference from the motion capture over the stand (every frame
//! until the gait starts; the yaw-and-position alignment of visual-inertial
//! evaluations over a first segment, Zhang & Scaramuzza 2018, without the
//! position: the start's is good to half a millimetre).

use std::collections::BTreeMap;
use std::path::Path;

use untether_core::kinematics::RobotGeometry;
use untether_core::odometry::{Estimators, FusedParams};
use untether_core::protocol::{Command, MocapFrame, State};
use untether_core::{Isometry3, Real, UnitQuaternion, Vector3};
use untether_recording::channels::{COMMAND, CONTROLLER, MOCAP, STATE};
use untether_recording::messages::ControllerTick;
use untether_recording::{ReadError, Recording};

use crate::estimate::mocap_pose;

/// Why a recording could not be evaluated.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// The recording could not be read.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// Something the evaluation needs is not in the recording.
    #[error("{path}: {what}")]
    Missing {
        /// The file.
        path: String,
        /// What is missing, and how to record it.
        what: String,
    },
    /// The plot could not be drawn or written.
    #[error("plot {path}: {why}")]
    Plot {
        /// The PNG file.
        path: String,
        /// What failed.
        why: String,
    },
}

pub use untether_core::odometry::ESTIMATORS;

/// One state of the replay, with the controller's stance set and the truth.
#[derive(Clone, Copy, Debug)]
pub struct Sample {
    /// The state.
    pub state: State,
    /// The feet the controller held planted for it.
    pub stance: [bool; 4],
    /// Gait cycles completed, while walking.
    pub cycle: Option<u64>,
    /// When it arrived, onboard clock, ns.
    pub at_ns: u64,
    /// The command the robot was executing (the state's `command_echo`): its joint
    /// targets and gains, if it was recorded.
    pub command: Option<Command>,
}

/// A recorded run, as the evaluation reads it.
pub struct Replay {
    /// States in arrival order, with their stance sets.
    pub samples: Vec<Sample>,
    /// Motion-capture frames of the robot body, in arrival order, with their log
    /// times.
    pub truth: Vec<(u64, MocapFrame)>,
    /// The most gait cycles the controller reported completed.
    pub cycles: u64,
}

impl Replay {
    /// Reads a recording of `untether run`; `body_id` is the robot's motion-capture
    /// body.
    pub fn read(path: &Path, body_id: u16) -> Result<Replay, EvalError> {
        let name = path.display().to_string();
        let recording = Recording::open(path)?;
        let mut states = Vec::new();
        let mut ticks: BTreeMap<u64, ControllerTick> = BTreeMap::new();
        let mut max_cycle: Option<u64> = None;
        let mut truth = Vec::new();
        let mut commands: BTreeMap<u32, Command> = BTreeMap::new();
        for message in recording.messages()? {
            let message = message?;
            if let Some(state) = message.decode(&STATE) {
                states.push((message.log_time(), state?));
            } else if let Some(tick) = message.decode(&CONTROLLER) {
                let tick = tick?;
                // A tick that found no newer state answers the same one again (the
                // loop reuses the newest state): the stance set is the first's, the
                // one in force when the state arrived; cycles count from all.
                max_cycle = max_cycle.max(tick.cycle);
                ticks.entry(tick.robot_time).or_insert(tick);
            } else if let Some(command) = message.decode(&COMMAND) {
                let command = command?;
                commands.insert(command.sequence, command);
            } else if let Some(frame) = message.decode(&MOCAP) {
                let frame = frame?;
                if frame.body_id == body_id {
                    truth.push((message.log_time(), frame));
                }
            }
        }
        let missing = |what: String| EvalError::Missing {
            path: name.clone(),
            what,
        };
        if states.is_empty() {
            return Err(missing("no robot states (/robot/state)".into()));
        }
        if ticks.is_empty() {
            return Err(missing(
                "no controller ticks (/controller): record with `untether run`".into(),
            ));
        }
        // Interpolation needs the truth in time order; a recording need not be.
        truth.sort_by_key(|(t, _)| *t);
        if truth.is_empty() {
            return Err(missing(format!(
                "no motion capture of body {body_id} (/mocap): run `untether run` with --mocap"
            )));
        }
        // A state the controller did not answer (it arrived in the same tick as a
        // newer one) keeps the stance set in force.
        let mut stance = [true; 4];
        let mut cycle = None;
        let samples = states
            .into_iter()
            .map(|(at_ns, state)| {
                if let Some(t) = ticks.get(&state.robot_time) {
                    stance = t.stance;
                    cycle = t.cycle;
                }
                Sample {
                    state,
                    stance,
                    cycle,
                    at_ns,
                    command: commands.get(&state.command_echo).copied(),
                }
            })
            .collect();
        Ok(Replay {
            samples,
            truth,
            cycles: max_cycle.unwrap_or(0),
        })
    }

    /// The motion-capture pose at log time `at_ns`, interpolated between the frames
    /// around it (held at the ends).
    pub fn truth_at(&self, at_ns: u64) -> Isometry3 {
        let after = self.truth.partition_point(|(t, _)| *t < at_ns);
        if after == 0 {
            return mocap_pose(&self.truth[0].1);
        }
        let Some((t1, f1)) = self.truth.get(after) else {
            return mocap_pose(&self.truth[after - 1].1);
        };
        let (t0, f0) = &self.truth[after - 1];
        let s = (at_ns - t0) as Real / (t1 - t0).max(1) as Real;
        mocap_pose(f0).lerp_slerp(&mocap_pose(f1), s)
    }
}

/// What the evaluation found.
#[derive(Clone, Debug)]
pub struct Evaluation {
    /// Gait cycles walked.
    pub steps: u64,
    /// Distance the body covered by the truth: its path through the positions at
    /// the start of each gait cycle (the crawl's sway within a cycle is not
    /// distance), m.
    pub distance_m: f64,
    /// Each estimator's position error at the end, m, in [`ESTIMATORS`] order (its
    /// track turned to the stand's heading: see the module's introduction).
    pub final_error_m: [f64; ESTIMATORS.len()],
    /// Each estimator's heading error at the end (its yaw less the truth's, wrapped),
    /// degrees, in [`ESTIMATORS`] order (turned like the position).
    pub final_heading_deg: [f64; ESTIMATORS.len()],
    /// The attitude filter's yaw drift the fused filter measured standing still,
    /// rad/s.
    pub attitude_drift: f64,
    /// Seconds since the first state, and each estimator's position error then
    /// (turned like [`Evaluation::final_error_m`]).
    pub series: Vec<(f64, [f64; ESTIMATORS.len()])>,
}

impl Evaluation {
    /// Final error as a percentage of the distance.
    pub fn drift_percent(&self) -> [f64; ESTIMATORS.len()] {
        self.final_error_m
            .map(|e| 100.0 * e / self.distance_m.max(f64::MIN_POSITIVE))
    }

    /// The plot's title for the recording `log`.
    pub fn plot_title(&self, log: &Path) -> String {
        format!(
            "position error, {} crawl steps, {:.2} m: {}",
            self.steps,
            self.distance_m,
            log.file_name()
                .map_or(String::new(), |n| n.to_string_lossy().into_owned())
        )
    }

    /// The text `untether odometry eval` prints of the recording `log`: the walk,
    /// each estimator's final position and heading error, and the attitude filter's
    /// drift the fused filter measured; `plot` is where its figure went.
    pub fn report(&self, log: &Path, plot: Option<&Path>) -> String {
        use std::fmt::Write;
        let mut text = format!(
            "odometry eval {}: {} steps, {:.3} m travelled by the motion capture; final position error (plot {}):\n",
            log.display(),
            self.steps,
            self.distance_m,
            plot.map_or("none".to_string(), |p| p.display().to_string())
        );
        let drift = self.drift_percent();
        for (i, name) in ESTIMATORS.iter().enumerate() {
            let _ = writeln!(
                text,
                "  {name:<18} {:.3} m ({:.2} % of the distance), heading {:+.2}°",
                self.final_error_m[i], drift[i], self.final_heading_deg[i]
            );
        }
        let _ = writeln!(
            text,
            "  the attitude filter's yaw drift, measured standing still: {:+.3}°/min",
            self.attitude_drift.to_degrees() * 60.0
        );
        text
    }

    /// The one JSON object `untether odometry eval --json` prints.
    pub fn to_json(&self) -> serde_json::Value {
        let keyed = |values: [f64; ESTIMATORS.len()]| {
            ESTIMATORS
                .iter()
                .zip(values)
                .map(|(k, v)| ((*k).to_string(), serde_json::json!(v)))
                .collect::<serde_json::Map<_, _>>()
        };
        serde_json::json!({
            "steps": self.steps,
            "distance_m": self.distance_m,
            "final_error_m": keyed(self.final_error_m),
            "drift_percent": keyed(self.drift_percent()),
        })
    }
}

/// Replays `replay` through every estimator from its first state, the fused filter
/// with the sensor figures `fused`, and judges each one's track turned to the
/// motion capture's heading over the stand.
pub fn evaluate(
    replay: &Replay,
    geometry: RobotGeometry,
    fused: FusedParams,
    path: &Path,
) -> Result<Evaluation, EvalError> {
    let walked = replay
        .samples
        .iter()
        .position(|s| s.cycle.is_some())
        .ok_or_else(|| EvalError::Missing {
            path: path.display().to_string(),
            what: "the controller never walked (no gait cycle in /controller)".into(),
        })?;
    let samples = &replay.samples;
    let origin = replay.truth_at(samples[0].at_ns);
    let mut estimators = Estimators::new(geometry, origin, fused);
    let mut poses = Vec::with_capacity(samples.len());
    let mut truths = Vec::with_capacity(samples.len());
    let mut cycle_starts = Vec::new();
    for (k, s) in samples.iter().enumerate() {
        estimators.update(&s.state, s.stance, s.command.as_ref());
        let truth = replay.truth_at(s.at_ns);
        poses.push(estimators.poses());
        truths.push(truth);
        if k == walked || (k > walked && s.cycle != samples[k - 1].cycle && s.cycle.is_some()) {
            cycle_starts.push(truth.translation.vector);
        }
    }
    // The start's heading, from the stand's frames rather than the first one's.
    let stand = walked.max(1);
    let turns: [UnitQuaternion; ESTIMATORS.len()] = std::array::from_fn(|e| {
        heading_turn((0..stand).map(|k| (poses[k][e].rotation, truths[k].rotation)))
    });
    let start = origin.translation.vector;
    let aligned = |k: usize, e: usize| {
        let pose = poses[k][e];
        let p = start + turns[e] * (pose.translation.vector - start);
        Isometry3::from_parts(p.into(), turns[e] * pose.rotation)
    };
    let series: Vec<(f64, [f64; ESTIMATORS.len()])> = (0..samples.len())
        .map(|k| {
            // Signed: a recording's log times need not increase.
            let t = (samples[k].at_ns as f64 - samples[0].at_ns as f64) * 1e-9;
            let truth = truths[k].translation.vector;
            (
                t,
                std::array::from_fn(|e| (aligned(k, e).translation.vector - truth).norm()),
            )
        })
        .collect();
    let last = samples.len() - 1;
    let end = truths[last];
    cycle_starts.push(end.translation.vector);
    let distance_m = cycle_starts.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
    let final_heading_deg =
        std::array::from_fn(|e| heading_error_deg(&end.rotation, &aligned(last, e).rotation));
    Ok(Evaluation {
        steps: replay.cycles,
        distance_m,
        final_error_m: series[last].1,
        final_heading_deg,
        attitude_drift: estimators.fused().attitude_drift(),
        series,
    })
}

/// The turn about the world's vertical that best brings the estimates' headings to
/// the truth's, over `(estimate, truth)` pairs: their mean heading difference (a
/// circular mean, so that ±180° does not average to 0).
fn heading_turn(pairs: impl Iterator<Item = (UnitQuaternion, UnitQuaternion)>) -> UnitQuaternion {
    let (sin, cos) = pairs.fold((0.0, 0.0), |(sin, cos), (estimate, truth)| {
        let d = heading_error_deg(&estimate, &truth).to_radians();
        (sin + d.sin(), cos + d.cos())
    });
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), Real::atan2(sin, cos))
}

/// How far `estimate` is turned from `truth` about the world's vertical, degrees
/// (positive: to the left).
fn heading_error_deg(truth: &UnitQuaternion, estimate: &UnitQuaternion) -> f64 {
    // The difference as a rotation vector in the world frame; its vertical part.
    let turn = truth * (truth.inverse() * estimate).scaled_axis();
    turn.z.to_degrees()
}

/// Cuts `ticks` states from `replay`, starting `from_s` seconds after the gait
/// started, as an odometry excerpt (`untether_core::odometry::excerpt`'s layout):
/// the estimators start at the motion-capture pose there, moved to above the world
/// origin (so that a single-precision target keeps its resolution).
pub fn excerpt(
    replay: &Replay,
    from_s: f64,
    ticks: usize,
    path: &Path,
) -> Result<Vec<u8>, EvalError> {
    use untether_core::odometry::excerpt::{Record, encode, header};
    let missing = |what: String| EvalError::Missing {
        path: path.display().to_string(),
        what,
    };
    let walk = replay
        .samples
        .iter()
        .position(|s| s.cycle.is_some())
        .ok_or_else(|| {
            missing("the controller never walked (no gait cycle in /controller)".into())
        })?;
    let t0 = replay.samples[walk].at_ns;
    let first = walk
        + replay.samples[walk..]
            .iter()
            .position(|s| s.at_ns.saturating_sub(t0) as f64 * 1e-9 >= from_s)
            .ok_or_else(|| missing(format!("the walk is shorter than {from_s} s")))?;
    let end = first.saturating_add(ticks);
    let samples = replay.samples.get(first..end).ok_or_else(|| {
        missing(format!(
            "only {} states from {from_s} s on, not {ticks}",
            replay.samples.len() - first
        ))
    })?;
    let truth = replay.truth_at(samples[0].at_ns);
    let mut start = truth;
    start.translation.vector.x = 0.0;
    start.translation.vector.y = 0.0;
    let mut bytes = header(&start).to_vec();
    for s in samples {
        bytes.extend_from_slice(&encode(&Record {
            state: s.state,
            stance: s.stance,
            // The record keeps the targets and gains (docs/odometry.md).
            command: s.command,
        }));
    }
    Ok(bytes)
}

/// Whether this build draws plots (the `plot` feature).
pub const PLOTTING: bool = cfg!(feature = "plot");

/// The font the plot's text is drawn in: DejaVu Sans (its licence beside it in
/// shell/assets/), embedded so that a plot needs no system fonts.
#[cfg(feature = "plot")]
pub(crate) const FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Without the `plot` feature there is nothing to draw with.
#[cfg(not(feature = "plot"))]
pub fn plot(_: &Evaluation, path: &Path, _: &str) -> Result<(), EvalError> {
    Err(EvalError::Plot {
        path: path.display().to_string(),
        why: "this untether was built without plotting (the `plot` feature)".into(),
    })
}

/// Draws each estimator's position error against time as a PNG (the thesis's
/// figure 4.5), 1000 × 600 pixels.
#[cfg(feature = "plot")]
pub fn plot(evaluation: &Evaluation, path: &Path, title: &str) -> Result<(), EvalError> {
    use plotters::prelude::*;
    let fail = |why: String| EvalError::Plot {
        path: path.display().to_string(),
        why,
    };
    // Registering twice (a second plot in one process) is harmless.
    let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    let root = BitMapBackend::new(path, (1000, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| fail(e.to_string()))?;
    let t_end = evaluation.series.last().map_or(1.0, |(t, _)| *t).max(1e-3);
    let e_max = evaluation
        .series
        .iter()
        .flat_map(|(_, e)| e.iter().copied())
        .fold(0.0f64, f64::max)
        .max(1e-3)
        * 1.05;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(16)
        .x_label_area_size(44)
        .y_label_area_size(64)
        .build_cartesian_2d(0.0..t_end, 0.0..e_max)
        .map_err(|e| fail(e.to_string()))?;
    chart
        .configure_mesh()
        .x_desc("time since the run started, s")
        .y_desc("position error, m")
        .label_style(("sans-serif", 15))
        .draw()
        .map_err(|e| fail(e.to_string()))?;
    for (i, name) in ESTIMATORS.iter().enumerate() {
        let colour = Palette99::pick(i).stroke_width(2);
        let label = format!("{name} ({:.3} m)", evaluation.final_error_m[i]);
        chart
            .draw_series(LineSeries::new(
                evaluation.series.iter().map(|(t, e)| (*t, e[i])),
                colour,
            ))
            .map_err(|e| fail(e.to_string()))?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], colour));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .label_font(("sans-serif", 15))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|e| fail(e.to_string()))?;
    root.present().map_err(|e| fail(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(x: f32, yaw: f32) -> MocapFrame {
        let (s, c) = ((yaw / 2.0).sin(), (yaw / 2.0).cos());
        MocapFrame {
            timestamp: 0,
            frame_number: 0,
            body_id: 1,
            position: [x, 0.0, 0.15],
            orientation: [c, 0.0, 0.0, s],
        }
    }

    #[test]
    fn the_heading_error_is_the_turn_about_the_vertical() {
        let truth = UnitQuaternion::from_euler_angles(0.1, -0.05, 1.0);
        let left = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 2f64.to_radians()) * truth;
        assert!((heading_error_deg(&truth, &left) - 2.0).abs() < 1e-9);
        let tilted = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.05) * truth;
        assert!(heading_error_deg(&truth, &tilted).abs() < 1e-9);
    }

    /// An estimator started 0.4° off (one noisy frame) and the truth's frames
    /// scattered about the real heading: the stand's mean turn takes the 0.4° back
    /// out, also across ±180°.
    #[test]
    fn the_stand_turns_a_track_by_its_mean_heading_difference() {
        for real in [0.3f64, 180.0] {
            let yaw =
                |deg: f64| UnitQuaternion::from_axis_angle(&Vector3::z_axis(), deg.to_radians());
            let pairs = (0..100).map(|k| {
                let noise = if k % 2 == 0 { 0.1 } else { -0.1 };
                (yaw(real + 0.4), yaw(real + noise))
            });
            let turn = heading_turn(pairs);
            let turned = heading_error_deg(&yaw(real), &(turn * yaw(real + 0.4)));
            assert!(turned.abs() < 1e-9, "{real}: {turned}");
        }
    }

    #[test]
    fn the_truth_is_interpolated_between_frames_and_held_at_the_ends() {
        let replay = Replay {
            samples: Vec::new(),
            truth: vec![(1_000, frame(0.0, 0.0)), (2_000, frame(0.1, 0.2))],
            cycles: 0,
        };
        let mid = replay.truth_at(1_500);
        assert!((mid.translation.vector.x - 0.05).abs() < 1e-7);
        assert!((mid.rotation.angle() - 0.1).abs() < 1e-6);
        assert_eq!(replay.truth_at(0).translation.vector.x, 0.0);
        assert!((replay.truth_at(9_000).translation.vector.x - 0.1).abs() < 1e-7);
    }

    #[test]
    fn times_that_go_back_and_huge_counts_are_errors_not_panics() {
        let untether_core::protocol::Message::State(state) =
            untether_core::protocol::golden::EXAMPLES[2].message
        else {
            unreachable!()
        };
        let sample = |at_ns| Sample {
            state,
            stance: [true; 4],
            cycle: Some(1),
            at_ns,
            command: None,
        };
        let replay = Replay {
            samples: vec![sample(5_000), sample(1_000), sample(9_000)],
            truth: vec![(1_000, frame(0.0, 0.0)), (2_000, frame(0.1, 0.2))],
            cycles: 1,
        };
        let path = Path::new("run.mcap");
        for ticks in [4, usize::MAX] {
            let e = excerpt(&replay, 0.0, ticks, path).unwrap_err().to_string();
            assert!(e.contains("only 3 states"), "{e}");
        }
        assert!(excerpt(&replay, 1e9, 2, path).is_err());
    }
}
