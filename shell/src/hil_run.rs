//! A plan run on the HIL through the calibrated camera, recorded with the HIL's
//! truth: what `untether line eval` and `untether navigate eval` share. It
//! starts `untether-hil` on the scenario (lock-step, or on the wall clock),
//! opens its camera stream and robot link, runs the plan in the loop until the
//! plan ends, the controller stops by itself, or the time limit, and stops the
//! HIL, its recording closed.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use crate::config::Config;
use crate::link::{LinkCounters, LinkError, RobotLink, UdpRobotLink};
use crate::lockstep::{HilProcess, WalkError};
use crate::plan::PlanStep;
use crate::record::{OffLoop, Recorder};
use crate::runner::{self, Io, Pace, RunSummary};

/// What to run.
#[derive(Clone, Debug)]
pub struct SeenRun<'a> {
    /// The HIL program.
    pub hil: &'a Path,
    /// The scenario: one with a `[camera]`.
    pub scenario: &'a Path,
    /// The HIL's seed.
    pub seed: u64,
    /// The configuration: its `[camera]` names the calibrations.
    pub config: &'a Config,
    /// The plan.
    pub plan: &'a [PlanStep],
    /// Where the onboard computer's recording goes.
    pub record: &'a Path,
    /// Where the HIL's, with its truth, goes.
    pub truth: &'a Path,
    /// The longest the run may take.
    pub limit: Duration,
    /// What paces the loop.
    pub pace: Pace,
}

/// Why a run could not be made.
#[derive(Debug, thiserror::Error)]
pub enum SeenRunError {
    /// The HIL did not start, or did not stop.
    #[error("{0}")]
    Hil(#[from] WalkError),
    /// The scenario has no camera.
    #[error("{0}: the scenario has no [camera] to see with")]
    NoCamera(PathBuf),
    /// The camera could not be opened.
    #[error("{0}")]
    Camera(String),
    /// The robot link failed.
    #[error("robot link: {0}")]
    Link(#[from] LinkError),
    /// The loop or a recording failed.
    #[error("{what}: {source}")]
    Io {
        /// Which.
        what: &'static str,
        /// Why.
        source: std::io::Error,
    },
}

/// Runs `run`; the loop's summary and the robot link's counters.
pub fn run(run: &SeenRun<'_>) -> Result<(RunSummary, LinkCounters), SeenRunError> {
    let hil = HilProcess::start_paced(run.hil, run.scenario, run.seed, Some(run.truth), run.pace)?;
    let address = hil
        .camera
        .ok_or_else(|| SeenRunError::NoCamera(run.scenario.to_path_buf()))?;
    let camera = crate::session::open_camera(&run.config.camera, Some(&format!("tcp:{address}")))
        .map_err(|e| SeenRunError::Camera(e.to_string()))?;
    let session = crate::link::random_session();
    let mut link = UdpRobotLink::connect(hil.robot, Duration::from_secs(5), session)?;
    let mut recorder = Recorder::create(
        run.record,
        concat!("untether ", env!("CARGO_PKG_VERSION")),
        OffLoop::none(),
    )
    .map_err(|source| SeenRunError::Io {
        what: "recording",
        source,
    })?;
    crate::session::log_to_stderr_and(Some(&recorder));
    let io = Io {
        pace: run.pace,
        recorder: Some(&mut recorder),
        camera,
        end_when_stopped: true,
        ..Io::robot(&mut link)
    };
    let result = runner::run(
        run.config,
        io,
        run.plan,
        Some(run.limit),
        &Arc::new(AtomicBool::new(false)),
    );
    let finished = recorder.finish();
    let counters = link.counters();
    let stopped = hil.finish();
    let summary = result.map_err(|source| SeenRunError::Io {
        what: "the control loop",
        source,
    })?;
    finished.map_err(|source| SeenRunError::Io {
        what: "recording",
        source,
    })?;
    stopped?;
    Ok((summary, counters))
}
