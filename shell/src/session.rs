//! One `untether run` as the program composes it: the recording and the log that
//! feeds it, the operator port, the robot link, the motion-capture subscription,
//! the signals that end a run cleanly, the loop, and its closing report. The binary
//! only maps its arguments onto [`RunOptions`].

use std::io;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use tracing_subscriber::layer::SubscriberExt;
use tracing_subscriber::util::SubscriberInitExt;

use crate::camera::{Lens, Mount, OnboardCamera, SourceSpec, StampLag};
use crate::config::Config;
use crate::link::{LinkCounters, LinkError, MocapLink, RobotLink, Source, UdpRobotLink};
use crate::operator::OperatorServer;
use crate::plan::PlanStep;
use crate::record::{LogLayer, OffLoop, Recorded, Recorder};
use crate::runner::{self, Io, Pace, RunSummary};

/// What a run is asked to do.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// The robot link.
    pub robot: SocketAddr,
    /// The configuration.
    pub config: Config,
    /// The behaviours to run in order.
    pub plan: Vec<PlanStep>,
    /// The operator port, if not the configuration's.
    pub operator_port: Option<u16>,
    /// Stop after this long.
    pub duration: Option<Duration>,
    /// A motion-capture stream to subscribe to.
    pub mocap: Option<SocketAddr>,
    /// The robot's motion-capture body.
    pub mocap_body: u16,
    /// Where to record the run, if at all.
    pub record: Option<PathBuf>,
    /// What clocks the loop.
    pub pace: Pace,
    /// The program's name and version, for the recording's header.
    pub library: &'static str,
    /// The camera source, if not the configuration's (`camera.source`).
    pub camera: Option<String>,
}

/// Why a run could not start or go on.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// The recording could not be created.
    #[error("--record: {0}")]
    Record(io::Error),
    /// The operator port could not be opened.
    #[error("cannot open the operator port: {0}")]
    Operator(io::Error),
    /// The robot link failed to open.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// The motion-capture subscription failed.
    #[error("--mocap: {0}")]
    Mocap(io::Error),
    /// The signal handler could not be installed.
    #[error("cannot install the Ctrl-C handler: {0}")]
    Signal(#[from] ctrlc::Error),
    /// The loop failed (a socket error).
    #[error("the control loop: {0}")]
    Loop(io::Error),
    /// The recording could not be finished.
    #[error("recording: {0}")]
    Recording(io::Error),
    /// The camera or one of its calibrations could not be opened.
    #[error("{0}")]
    Camera(String),
}

/// What a finished run reports.
#[derive(Clone, Debug)]
pub struct Finished {
    /// The loop's summary.
    pub summary: RunSummary,
    /// The robot link's counters.
    pub link: LinkCounters,
    /// The recording, if the run was recorded.
    pub recorded: Option<Recorded>,
}

impl Finished {
    /// The closing line: ticks, loop figures (docs/timing.md), link, refusals.
    pub fn summary_line(&self) -> String {
        summary_line(&self.summary, &self.link)
    }

    /// The recording's line, if the run was recorded.
    pub fn recording_line(&self) -> Option<String> {
        self.recorded.as_ref().map(|r| {
            format!(
                "untether: recorded {} messages to {} ({} dropped)",
                r.messages,
                r.path.display(),
                r.dropped
            )
        })
    }
}

/// A run's closing line: ticks, loop figures (docs/timing.md), link, refusals.
pub fn summary_line(s: &RunSummary, l: &LinkCounters) -> String {
    let percent = |n: u64| 100.0 * n as f64 / s.ticks.max(1) as f64;
    format!(
        "untether: {} ticks, {} overruns ({:.2} %; own work per tick {} µs mean, {} µs worst), {} stalls ({:.2} %), {} slots skipped by late wake-ups, worst jitter {} µs; states {} ({} missing, {} stale), datagrams refused: {}, unexpected {}, robot restarts {}, commands {}, safety refusals {}; ended in {:?}",
        s.ticks,
        s.overruns,
        percent(s.overruns),
        s.total_work_us / s.ticks.max(1),
        s.worst_work_us,
        s.stalls,
        percent(s.stalls),
        s.skipped,
        s.worst_jitter_us,
        l.states,
        l.missing,
        l.stale,
        l.refused,
        l.unexpected,
        l.restarts,
        l.commands,
        s.violations,
        s.behaviour
    )
}

/// Runs `options` to their end: prints the start line (the addresses other
/// programs read: `untether_core::banner`) to standard output, logs to standard
/// error and the recording, and ends at the plan's end, the duration, or Ctrl-C or
/// SIGTERM (the recording is closed properly; the robot's watchdog then crouches
/// it, as it does when the computer goes away).
pub fn run(options: RunOptions) -> Result<Finished, SessionError> {
    let RunOptions {
        robot,
        config,
        plan,
        operator_port,
        duration,
        mocap,
        mocap_body,
        record,
        pace,
        library,
        camera,
    } = options;
    let camera = open_camera(&config.camera, camera.as_deref())?;
    let camera_name = camera
        .as_ref()
        .map_or("off".to_string(), |c| c.source.describe());
    let mut recorder = record
        .as_deref()
        .map(|path| Recorder::create(path, library, OffLoop::configured(&config.odometry)))
        .transpose()
        .map_err(SessionError::Record)?;
    log_to_stderr_and(recorder.as_ref());
    let port = operator_port.unwrap_or(config.operator.port);
    let address = config.operator.address;
    let mut server =
        OperatorServer::bind(SocketAddr::new(address, port)).map_err(SessionError::Operator)?;
    if !address.is_loopback() {
        tracing::warn!(
            "the operator port listens on {address}, beyond this computer: the operator link is not authenticated, so anyone who reaches it can command the robot"
        );
    }
    let session = crate::link::random_session();
    let mut link = UdpRobotLink::connect(
        robot,
        Duration::from_secs_f64(config.link.handshake_timeout),
        session,
    )?;
    let mut mocap_link = mocap
        .map(|m| MocapLink::subscribe(m, session))
        .transpose()
        .map_err(SessionError::Mocap)?;
    println!(
        "untether {}: robot {robot} (protocol {}), operator listens on udp {}, mocap {}, camera {camera_name}, recording {}",
        env!("CARGO_PKG_VERSION"),
        untether_core::protocol::VERSION,
        server.local_addr().map_err(SessionError::Operator)?,
        mocap.map_or("off".to_string(), |m| m.to_string()),
        recorder
            .as_ref()
            .map_or("off".to_string(), |r| r.path().display().to_string()),
    );
    let stop = Arc::new(AtomicBool::new(false));
    let on_signal = stop.clone();
    ctrlc::set_handler(move || on_signal.store(true, Ordering::Relaxed))?;
    let io = Io {
        pace,
        operator: Some(&mut server),
        mocap: mocap_link
            .as_mut()
            .map(|m| m as &mut dyn Source<untether_core::protocol::MocapFrame>),
        mocap_body,
        recorder: recorder.as_mut(),
        camera,
        ..Io::robot(&mut link)
    };
    let result = runner::run(&config, io, &plan, duration, &stop);
    // The recording is closed whatever ended the run.
    let recorded = recorder
        .map(Recorder::finish)
        .transpose()
        .map_err(SessionError::Recording);
    let summary = result.map_err(SessionError::Loop)?;
    Ok(Finished {
        summary,
        link: link.counters(),
        recorded: recorded?,
    })
}

/// Logs the program's events to standard error, and to `recorder`'s `/log` if
/// given. A second run in one process (a test) keeps the first's log.
pub fn log_to_stderr_and(recorder: Option<&Recorder>) {
    let _ = tracing_subscriber::registry()
        .with(
            tracing_subscriber::fmt::layer()
                .with_writer(std::io::stderr)
                .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
                .with_target(false),
        )
        .with(recorder.map(|r| LogLayer::new(r.sink())))
        .try_init();
}

/// The configured camera (`[camera]`, its source overridden by `source`), opened,
/// its calibrations read; `None` without a source.
pub fn open_camera(
    config: &crate::config::Camera,
    source: Option<&str>,
) -> Result<Option<OnboardCamera>, SessionError> {
    let Some(source) = source.or(config.source.as_deref()) else {
        return Ok(None);
    };
    let spec = SourceSpec::parse(source).map_err(SessionError::Camera)?;
    let (lens, mount, lag) = calibrations(config)?;
    let source = spec
        .open()
        .map_err(|e| SessionError::Camera(e.to_string()))?;
    Ok(Some(OnboardCamera {
        source,
        lag: lag.unwrap_or(StampLag::NONE),
        lens,
        mount,
        record_hz: config.record_hz,
        jpeg_quality: config.jpeg_quality as u8,
        wait_when_busy: false,
        line: None,
        line_band: config.line_band,
        ground_z: Arc::default(),
        seen_through: Arc::default(),
        ground: None,
    }))
}

type Calibrations = (Option<Lens>, Option<Mount>, Option<StampLag>);

/// The camera's calibration files (OpenCV FileStorage YAML), read in plain Rust:
/// a build without OpenCV (the board's) reads them too.
fn calibrations(config: &crate::config::Camera) -> Result<Calibrations, SessionError> {
    let fail = |e: crate::camera::BadCalibration| SessionError::Camera(format!("camera: {e}"));
    Ok((
        config
            .intrinsics
            .as_deref()
            .map(crate::camera::read_lens)
            .transpose()
            .map_err(fail)?,
        config
            .extrinsics
            .as_deref()
            .map(crate::camera::read_mount)
            .transpose()
            .map_err(fail)?,
        config
            .latency
            .as_deref()
            .map(crate::camera::read_stamp_lag)
            .transpose()
            .map_err(fail)?,
    ))
}
