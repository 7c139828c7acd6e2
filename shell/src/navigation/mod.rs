//! Navigation on the HIL across no-step patches, judged by its truth: what
//! `untether navigate eval` runs for each course (thesis 5.3).
//!
//! A course is a scenario with a `[camera]`, `[[patch]]`es and a `[goal]`
//! (`untether-hil gen-course` draws them). The run starts `untether-hil` on it
//! (lock-step by default), maps the goal's area ([`Config::map`], the operator's
//! knowledge of where the robot may walk: nothing of the patches), stands 2 s,
//! then navigates to the goal with the fused odometry's poses until the
//! navigation arrives or says there is no path, or a time limit. The verdict is
//! the HIL's ([`judge()`]): where the body ended, every footfall against the true
//! patches, what the navigation said, and the map's last `/map` against the
//! patches over the ground it saw. [`snapshot`] draws the map as the run saw it
//! (host builds, with plotting).

pub mod judge;
#[cfg(feature = "plot")]
pub mod snapshot;

use std::path::{Path, PathBuf};
use std::time::Duration;

use untether_core::kinematics::LITTLEDOG;
use untether_recording::Recording;
use untether_recording::channels::{CONTROLLER, MAP, TRUTH, TRUTH_COURSE};
use untether_recording::messages::Course;

pub use judge::{NavJudged, TruthTick, judge};

use crate::config::Config;
use crate::link::LinkCounters;
use crate::mapping::{MapScore, score};
use crate::plan::{PlanStep, parse_step};
use crate::runner::{Pace, RunSummary};

/// What to navigate.
#[derive(Clone, Debug)]
pub struct Trip<'a> {
    /// The HIL program.
    pub hil: &'a Path,
    /// The course.
    pub scenario: &'a Path,
    /// The HIL's seed.
    pub seed: u64,
    /// The configuration: its `[camera]` names the calibrations; its `[map]`
    /// area is the course's.
    pub config: &'a Config,
    /// Where the onboard computer's recording goes.
    pub record: &'a Path,
    /// Where the HIL's goes.
    pub truth: &'a Path,
    /// The longest the navigation may take.
    pub limit: Duration,
    /// What paces the loop.
    pub pace: Pace,
}

/// What a trip left.
#[derive(Clone, Debug)]
pub struct Travelled {
    /// The truth's verdict.
    pub judged: NavJudged,
    /// The course, as the HIL recorded it.
    pub course: Course,
    /// Whether the navigation said there is no path.
    pub said_no_path: bool,
    /// Whether it said it arrived.
    pub said_arrived: bool,
    /// The last map against the true patches.
    pub map: Option<MapScore>,
    /// The loop's summary.
    pub summary: RunSummary,
    /// The robot link's counters.
    pub link: LinkCounters,
}

impl Travelled {
    /// Whether the navigation did what the course asks: reached the goal with no
    /// foot on a patch where a path exists, said "no path" where none does.
    pub fn correct(&self) -> bool {
        let path = self.course.goal.is_some_and(|g| g.path);
        if path {
            self.judged.reached && self.judged.violations == 0 && !self.said_no_path
        } else {
            self.said_no_path && self.judged.violations == 0
        }
    }
}

/// Why a trip could not be made or judged.
#[derive(Debug, thiserror::Error)]
pub enum TripError {
    /// The configuration cannot see the ground.
    #[error(
        "the navigation sees through the calibrated camera: the configuration's [camera] must name its intrinsics and extrinsics (hil/calibrations/ has the HIL's default camera's)"
    )]
    Uncalibrated,
    /// The course has no goal, or one the run cannot take.
    #[error("{path}: {why}")]
    Course {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        why: String,
    },
    /// A plan item was refused.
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

/// A course's goal and area, read from its scenario's `[goal]` (and where its
/// `[robot]` starts, which must face +x): in the estimate's world, whose origin
/// is the start.
pub fn course_goal(path: &Path) -> Result<([f64; 2], [[f64; 2]; 2]), TripError> {
    let bad = |why: String| TripError::Course {
        path: path.to_path_buf(),
        why,
    };
    let text = std::fs::read_to_string(path).map_err(|e| bad(e.to_string()))?;
    let value: toml::Table = toml::from_str(&text).map_err(|e| bad(e.to_string()))?;
    let pair = |v: Option<&toml::Value>, what: &str| -> Result<[f64; 2], TripError> {
        let a = v
            .and_then(|v| v.as_array())
            .filter(|a| a.len() == 2)
            .ok_or_else(|| bad(format!("{what}: [x, y], m")))?;
        let f = |v: &toml::Value| v.as_float().or(v.as_integer().map(|i| i as f64));
        match (f(&a[0]), f(&a[1])) {
            (Some(x), Some(y)) if x.is_finite() && y.is_finite() => Ok([x, y]),
            _ => Err(bad(format!("{what}: [x, y], m"))),
        }
    };
    let goal = value
        .get("goal")
        .and_then(|g| g.as_table())
        .ok_or_else(|| bad("no [goal]: nowhere to navigate to".into()))?;
    let position = pair(goal.get("position"), "goal.position")?;
    let area = goal
        .get("area")
        .and_then(|a| a.as_array())
        .filter(|a| a.len() == 2)
        .ok_or_else(|| bad("goal.area: [[x0, y0], [x1, y1]], m".into()))?;
    let (low, high) = (
        pair(Some(&area[0]), "goal.area")?,
        pair(Some(&area[1]), "goal.area")?,
    );
    let robot = value.get("robot").and_then(|r| r.as_table());
    let start = match robot.and_then(|r| r.get("start")) {
        Some(v) => pair(Some(v), "robot.start")?,
        None => [0.0, 0.0],
    };
    let yaw = robot
        .and_then(|r| r.get("yaw"))
        .and_then(|y| y.as_float())
        .unwrap_or(0.0);
    if yaw != 0.0 {
        return Err(bad(format!(
            "robot.yaw {yaw}: a navigation course starts facing +x (its area is a rectangle in the start's frame)"
        )));
    }
    let shift = |p: [f64; 2]| [p[0] - start[0], p[1] - start[1]];
    Ok((shift(position), [shift(low), shift(high)]))
}

/// Makes `trip` and judges it.
pub fn run(trip: &Trip<'_>) -> Result<Travelled, TripError> {
    let camera = &trip.config.camera;
    if camera.intrinsics.is_none() || camera.extrinsics.is_none() {
        return Err(TripError::Uncalibrated);
    }
    let (goal, area) = course_goal(trip.scenario)?;
    let mut config = trip.config.clone();
    config.map.area = Some(area);
    let go = format!("navigate,x={},y={}", goal[0], goal[1]);
    let plan: Vec<PlanStep> = vec![
        parse_step("stand,for=2", &config)?,
        parse_step(&go, &config)?,
    ];
    let (summary, counters) = crate::hil_run::run(&crate::hil_run::SeenRun {
        hil: trip.hil,
        scenario: trip.scenario,
        seed: trip.seed,
        config: &config,
        plan: &plan,
        record: trip.record,
        truth: trip.truth,
        limit: Duration::from_secs(2) + trip.limit,
        pace: trip.pace,
    })?;

    let (said_arrived, said_no_path, map) = onboard(trip.record)?;
    let (course, ticks) = truth(trip.truth)?;
    let bad = |why: &str| TripError::Recording {
        path: trip.truth.to_path_buf(),
        why: why.into(),
    };
    let goal = course.goal.ok_or_else(|| bad("the course has no goal"))?;
    let judged = judge(&goal, &course.patches, &ticks, LITTLEDOG.foot_radius)
        .ok_or_else(|| bad("no truth"))?;
    let map = map.and_then(|m| score(&m, &course.patches));
    Ok(Travelled {
        judged,
        course,
        said_no_path,
        said_arrived,
        map,
        summary,
        link: counters,
    })
}

/// What the onboard recording says: arrived, no path, the last map.
fn onboard(
    path: &Path,
) -> Result<(bool, bool, Option<untether_recording::foxglove::Grid>), TripError> {
    let bad = |why: String| TripError::Recording {
        path: path.to_path_buf(),
        why,
    };
    let recording = Recording::open(path).map_err(|e| bad(e.to_string()))?;
    let (mut arrived, mut no_path, mut map) = (false, false, None);
    for message in recording.messages().map_err(|e| bad(e.to_string()))? {
        let message = message.map_err(|e| bad(e.to_string()))?;
        if let Some(tick) = message.decode(&CONTROLLER) {
            let tick = tick.map_err(|e| bad(e.to_string()))?;
            match tick.event.as_deref() {
                Some("Arrived") => arrived = true,
                Some("NoPath") => no_path = true,
                _ => {}
            }
        } else if let Some(grid) = message.decode(&MAP) {
            map = Some(grid.map_err(|e| bad(e.to_string()))?);
        }
    }
    Ok((arrived, no_path, map))
}

/// The course and every tick's truth from the HIL's recording.
fn truth(path: &Path) -> Result<(Course, Vec<TruthTick>), TripError> {
    let bad = |why: String| TripError::Recording {
        path: path.to_path_buf(),
        why,
    };
    let recording = Recording::open(path).map_err(|e| bad(e.to_string()))?;
    let (mut course, mut ticks) = (None, Vec::new());
    for message in recording.messages().map_err(|e| bad(e.to_string()))? {
        let message = message.map_err(|e| bad(e.to_string()))?;
        if let Some(c) = message.decode(&TRUTH_COURSE) {
            course = Some(c.map_err(|e| bad(e.to_string()))?);
        } else if let Some(t) = message.decode(&TRUTH) {
            let t = t.map_err(|e| bad(e.to_string()))?;
            ticks.push(TruthTick {
                time_s: t.time_us as f64 * 1e-6,
                body: [t.position[0], t.position[1]],
                feet: t.feet.map(|f| (f.contact, [f.center[0], f.center[1]])),
            });
        }
    }
    let course = course.ok_or_else(|| bad("no course (/truth/course)".into()))?;
    Ok((course, ticks))
}
