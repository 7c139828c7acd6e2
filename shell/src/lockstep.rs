//! A walk on the HIL in lock-step, recorded: what `untether odometry eval
//! --scenario` evaluates. It starts `untether-hil --lockstep` on a scenario, reads
//! the addresses from its start line, walks the controller over it (stand 2 s, N
//! crawl steps, stand 1 s) in a loop paced by the robot's states, recording the run
//! with motion capture, and stops the HIL.

use std::io::{self, BufRead};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use untether_core::banner;

use crate::config::Config;
use crate::link::{LinkError, MocapLink, UdpRobotLink};
use crate::plan::parse_step;
use crate::record::{OffLoop, Recorder};
use crate::runner::{self, Io, Pace};

/// What to walk.
#[derive(Clone, Debug)]
pub struct Walk<'a> {
    /// The HIL program.
    pub hil: &'a Path,
    /// The scenario file.
    pub scenario: &'a Path,
    /// Crawl cycles.
    pub steps: u64,
    /// The HIL's random seed.
    pub seed: u64,
    /// The recording to write.
    pub record: &'a Path,
}

/// Why a walk failed.
#[derive(Debug, thiserror::Error)]
pub enum WalkError {
    /// The HIL did not start.
    #[error("cannot start {hil}: {source}")]
    Start {
        /// The program.
        hil: PathBuf,
        /// Why.
        source: io::Error,
    },
    /// Its start line did not say where it listens.
    #[error("untether-hil did not start: it printed {line:?}")]
    Banner {
        /// What it printed.
        line: String,
    },
    /// The plan (built here) was refused: a bug, reported rather than hidden.
    #[error("the walk's plan: {0}")]
    Plan(#[from] crate::plan::PlanError),
    /// The robot link failed.
    #[error("robot link: {0}")]
    Link(#[from] LinkError),
    /// The motion-capture subscription, the loop or the recording failed.
    #[error("{what}: {source}")]
    Io {
        /// Which.
        what: &'static str,
        /// Why.
        source: io::Error,
    },
}

/// The program `untether-hil`: beside the running program (a build's target
/// folder, an install's bin), else on `PATH`.
pub fn hil_beside_this_program() -> PathBuf {
    std::env::current_exe()
        .ok()
        .and_then(|exe| exe.parent().map(|d| d.join("untether-hil")))
        .filter(|p| p.exists())
        .unwrap_or_else(|| PathBuf::from("untether-hil"))
}

/// `untether-hil` on a scenario (lock-step, or in real time), killed however the
/// run ends.
pub struct HilProcess {
    child: Child,
    /// Its robot link.
    pub robot: std::net::SocketAddr,
    /// Its motion capture.
    pub mocap: std::net::SocketAddr,
    /// Its camera stream, if the scenario has a camera.
    pub camera: Option<std::net::SocketAddr>,
}

/// How long a HIL asked to stop may take to close its recording.
const FINISH_WAIT: Duration = Duration::from_secs(20);

impl HilProcess {
    /// Stops the HIL as Ctrl-C would (SIGTERM), so that it closes its recording,
    /// and waits for it to exit.
    pub fn finish(mut self) -> Result<(), WalkError> {
        let fail = |why: String| WalkError::Io {
            what: "stopping untether-hil",
            source: io::Error::other(why),
        };
        let signalled = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status()
            .map_err(|e| fail(format!("kill: {e}")))?;
        if !signalled.success() {
            return Err(fail(format!("kill -TERM: {signalled}")));
        }
        let until = std::time::Instant::now() + FINISH_WAIT;
        while std::time::Instant::now() < until {
            match self.child.try_wait() {
                Ok(Some(_)) => return Ok(()),
                Ok(None) => std::thread::sleep(Duration::from_millis(20)),
                Err(e) => return Err(fail(e.to_string())),
            }
        }
        Err(fail(format!("it did not exit within {FINISH_WAIT:?}")))
    }
}

impl Drop for HilProcess {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl HilProcess {
    /// Starts `hil` on `scenario` with `seed`, on ports of the system's choosing,
    /// and reads where it listens from its start line.
    pub fn start(hil: &Path, scenario: &Path, seed: u64) -> Result<HilProcess, WalkError> {
        HilProcess::start_recording(hil, scenario, seed, None)
    }

    /// As [`HilProcess::start`], the HIL recording to `record` if given (its truth
    /// among it: [`HilProcess::finish`] closes the file).
    pub fn start_recording(
        hil: &Path,
        scenario: &Path,
        seed: u64,
        record: Option<&Path>,
    ) -> Result<HilProcess, WalkError> {
        HilProcess::start_paced(hil, scenario, seed, record, Pace::Robot)
    }

    /// As [`HilProcess::start_recording`], for a loop paced by `pace`: the HIL in
    /// lock-step with a loop paced by the robot, in real time with one paced by
    /// the wall clock.
    pub fn start_paced(
        hil: &Path,
        scenario: &Path,
        seed: u64,
        record: Option<&Path>,
        pace: Pace,
    ) -> Result<HilProcess, WalkError> {
        let mut command = Command::new(hil);
        command.arg("--scenario").arg(scenario);
        match record {
            Some(path) => command.arg("--record").arg(path),
            None => command.arg("--no-record"),
        };
        if pace != Pace::Wall {
            command.arg("--lockstep");
        }
        let mut child = command
            .args([
                "--robot-port",
                "0",
                "--mocap-port",
                "0",
                "--camera-port",
                "0",
            ])
            .args(["--seed", &seed.to_string()])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .map_err(|source| WalkError::Start {
                hil: hil.to_path_buf(),
                source,
            })?;
        let mut line = String::new();
        let read = match child.stdout.take() {
            Some(out) => io::BufReader::new(out).read_line(&mut line).map(|_| ()),
            None => Ok(()),
        };
        let found = |what: &str| banner::listens_on(&line, what).and_then(|a| a.parse().ok());
        let (robot, mocap, camera) = (
            found(banner::ROBOT_LINK),
            found(banner::MOCAP),
            found(banner::CAMERA),
        );
        match (read, robot, mocap) {
            (Ok(()), Some(robot), Some(mocap)) => Ok(HilProcess {
                child,
                robot,
                mocap,
                camera,
            }),
            (read, _, _) => {
                let _ = child.kill();
                let _ = child.wait();
                Err(match read {
                    Err(source) => WalkError::Io {
                        what: "reading untether-hil's start line",
                        source,
                    },
                    Ok(()) => WalkError::Banner { line },
                })
            }
        }
    }
}

/// Walks `walk` and records it to `walk.record`.
pub fn walk(walk: &Walk<'_>) -> Result<(), WalkError> {
    let hil = HilProcess::start(walk.hil, walk.scenario, walk.seed)?;
    let (robot, mocap) = (hil.robot, hil.mocap);

    let config = Config::default();
    let plan = [
        "stand,for=2",
        &format!("walk,gait=crawl,steps={}", walk.steps),
        "stand,for=1",
    ]
    .iter()
    .map(|item| parse_step(item, &config))
    .collect::<Result<Vec<_>, _>>()?;
    let session = crate::link::random_session();
    let mut link = UdpRobotLink::connect(robot, Duration::from_secs(5), session)?;
    let mut mocap = MocapLink::subscribe(mocap, session).map_err(|source| WalkError::Io {
        what: "motion capture",
        source,
    })?;
    let mut recorder = Recorder::create(
        walk.record,
        concat!("untether ", env!("CARGO_PKG_VERSION")),
        OffLoop::none(),
    )
    .map_err(|source| WalkError::Io {
        what: "recording",
        source,
    })?;
    let io = Io {
        pace: Pace::Robot,
        mocap: Some(&mut mocap),
        recorder: Some(&mut recorder),
        ..Io::robot(&mut link)
    };
    let result = runner::run(&config, io, &plan, None, &Arc::new(AtomicBool::new(false)));
    let finished = recorder.finish();
    result.map_err(|source| WalkError::Io {
        what: "the control loop",
        source,
    })?;
    finished.map_err(|source| WalkError::Io {
        what: "recording",
        source,
    })?;
    Ok(())
}
