//! The Mobot race on the HIL (thesis 3.3), judged by its truth: what `untether
//! line eval` runs. It starts `untether-hil` on a course, recording its truth
//! (lock-step, or in real time: the frames then come while the loop runs, and the
//! camera thread drops what it cannot keep up with, as on the robot); stands the
//! robot 2 s, then follows the line the calibrated camera sees (the HIL's camera
//! stream) until the follow gives up where the line ends, or a time limit; and
//! judges the body's true track against the course the HIL recorded ([`judge()`]).

pub mod judge;
#[cfg(feature = "plot")]
mod plot;

use std::path::{Path, PathBuf};
use std::time::Duration;

use untether_core::protocol::BehaviourKind;
use untether_recording::Recording;
use untether_recording::channels::{CONTROLLER, TRUTH, TRUTH_COURSE};
use untether_recording::messages::Course;

pub use judge::{Judged, TrackPoint, judge};

use crate::config::Config;
use crate::link::LinkCounters;
use crate::plan::{PlanStep, parse_step};
use crate::runner::{Pace, RunSummary};

/// What to race.
#[derive(Clone, Debug)]
pub struct Race<'a> {
    /// The HIL program.
    pub hil: &'a Path,
    /// The course: a scenario with a camera, lines and gates.
    pub scenario: &'a Path,
    /// The HIL's seed.
    pub seed: u64,
    /// The configuration: its `[camera]` names the calibrations to see through.
    pub config: &'a Config,
    /// The follow: a `line-follow` plan item (`line-follow,gait=trot`).
    pub follow: &'a str,
    /// Where the onboard computer's recording goes.
    pub record: &'a Path,
    /// Where the HIL's (its truth) goes.
    pub truth: &'a Path,
    /// The longest the follow may take.
    pub limit: Duration,
    /// What paces the loop: the robot (the HIL in lock-step) or the wall clock
    /// (the HIL in real time).
    pub pace: Pace,
}

/// What a race left.
#[derive(Clone, Debug)]
pub struct Raced {
    /// The verdict.
    pub judged: Judged,
    /// The course, as the HIL recorded it.
    pub course: Course,
    /// The body's true track, every tick.
    pub track: Vec<TrackPoint>,
    /// When the follow started, the robot's clock, s.
    pub follow_from_s: f64,
    /// The loop's summary.
    pub summary: RunSummary,
    /// The robot link's counters.
    pub link: LinkCounters,
}

/// Why a race could not be run or judged.
#[derive(Debug, thiserror::Error)]
pub enum RaceError {
    /// The configuration cannot see the line.
    #[error(
        "the race sees through the calibrated camera: the configuration's [camera] must name its intrinsics and extrinsics (untether calibrate; hil/calibrations/ has the HIL's default camera's)"
    )]
    Uncalibrated,
    /// The follow asked for is not a line-follow.
    #[error("{0:?}: the race's behaviour is a line-follow (`line-follow,gait=crawl`)")]
    NotAFollow(String),
    /// The plan item was refused.
    #[error("{0}")]
    Plan(#[from] crate::plan::PlanError),
    /// The run on the HIL failed.
    #[error("{0}")]
    Run(#[from] crate::hil_run::SeenRunError),
    /// A recording could not be read back, or lacks what the verdict needs.
    #[error("{path}: {why}")]
    Recording {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        why: String,
    },
}

/// Runs `race` and judges it.
pub fn run(race: &Race<'_>) -> Result<Raced, RaceError> {
    let camera = &race.config.camera;
    if camera.intrinsics.is_none() || camera.extrinsics.is_none() {
        return Err(RaceError::Uncalibrated);
    }
    let follow = parse_step(race.follow, race.config)?;
    if follow.behaviour.kind() != BehaviourKind::LineFollow {
        return Err(RaceError::NotAFollow(race.follow.to_string()));
    }
    let plan: Vec<PlanStep> = vec![parse_step("stand,for=2", race.config)?, follow];

    // Stand, then the follow: the limit is the follow's.
    let (summary, counters) = crate::hil_run::run(&crate::hil_run::SeenRun {
        hil: race.hil,
        scenario: race.scenario,
        seed: race.seed,
        config: race.config,
        plan: &plan,
        record: race.record,
        truth: race.truth,
        limit: Duration::from_secs(2) + race.limit,
        pace: race.pace,
    })?;

    let follow_from_s = follow_start(race.record)?;
    let (course, track) = truth(race.truth)?;
    let judged = judge(&course, &track, follow_from_s).ok_or_else(|| RaceError::Recording {
        path: race.truth.to_path_buf(),
        why: "no truth after the follow started".into(),
    })?;
    Ok(Raced {
        judged,
        course,
        track,
        follow_from_s,
        summary,
        link: counters,
    })
}

/// When the onboard recording's controller first ran the line-follow, the robot's
/// clock, s.
fn follow_start(path: &Path) -> Result<f64, RaceError> {
    let bad = |why: String| RaceError::Recording {
        path: path.to_path_buf(),
        why,
    };
    let recording = Recording::open(path).map_err(|e| bad(e.to_string()))?;
    for message in recording.messages().map_err(|e| bad(e.to_string()))? {
        let message = message.map_err(|e| bad(e.to_string()))?;
        if let Some(tick) = message.decode(&CONTROLLER) {
            let tick = tick.map_err(|e| bad(e.to_string()))?;
            if tick.behaviour == BehaviourKind::LineFollow {
                return Ok(tick.robot_time as f64 * 1e-6);
            }
        }
    }
    Err(bad(
        "the line-follow never ran (its log says why: a camera without a calibration?)".into(),
    ))
}

/// The course and the body's true track from the HIL's recording.
fn truth(path: &Path) -> Result<(Course, Vec<TrackPoint>), RaceError> {
    let bad = |why: String| RaceError::Recording {
        path: path.to_path_buf(),
        why,
    };
    let recording = Recording::open(path).map_err(|e| bad(e.to_string()))?;
    let (mut course, mut track) = (None, Vec::new());
    for message in recording.messages().map_err(|e| bad(e.to_string()))? {
        let message = message.map_err(|e| bad(e.to_string()))?;
        if let Some(c) = message.decode(&TRUTH_COURSE) {
            course = Some(c.map_err(|e| bad(e.to_string()))?);
        } else if let Some(t) = message.decode(&TRUTH) {
            let t = t.map_err(|e| bad(e.to_string()))?;
            let [w, x, y, z] = t.orientation;
            track.push(TrackPoint {
                time_s: t.robot_time as f64 * 1e-6,
                xy: [t.position[0], t.position[1]],
                // The body's z axis in the world, its z component.
                upright: 1.0 - 2.0 * (x * x + y * y) / (w * w + x * x + y * y + z * z),
            });
        }
    }
    let course = course.ok_or_else(|| {
        bad("no course (/truth/course): the scenario has no [[line]] or [[gate]]".into())
    })?;
    Ok((course, track))
}

/// Whether this build draws the track ([`plot`]).
pub const PLOTTING: bool = cfg!(feature = "plot");

/// Draws the course and the body's track on it as a PNG.
#[cfg(feature = "plot")]
pub fn plot(raced: &Raced, path: &Path, title: &str) -> Result<(), RaceError> {
    plot::draw(raced, path, title).map_err(|why| RaceError::Recording {
        path: path.to_path_buf(),
        why,
    })
}

/// Without the `plot` feature there is nothing to draw with.
#[cfg(not(feature = "plot"))]
pub fn plot(_: &Raced, path: &Path, _: &str) -> Result<(), RaceError> {
    Err(RaceError::Recording {
        path: path.to_path_buf(),
        why: "this untether was built without plotting (the `plot` feature)".into(),
    })
}
