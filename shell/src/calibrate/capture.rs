//! A calibration's capture: the robot carries out a plan (stand, wiggle, sway)
//! while the camera's frames are handed, as they arrive, to what the calibration
//! does with them, until it has enough or the time is up. On the HIL it starts
//! `untether-hil --lockstep` on a scenario itself, so a capture repeats; the camera
//! is read on its own thread, so the control loop never waits for the vision.

use std::io::IsTerminal;
use std::net::SocketAddr;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc;
use std::time::Duration;

use crate::camera::{CameraError, Frame, FrameSource, FreezeWatch, SourceSpec, StreamCamera};
use crate::config::Config;
use crate::estimate::PoseHistory;
use untether_core::protocol::{Message, MocapFrame, State};
use untether_core::time::{ClockMap, Instant};

use crate::link::{LinkCounters, MocapLink, RobotLink, Source, UdpRobotLink};
use crate::lockstep::{HilProcess, WalkError};
use crate::plan::parse_step;
use crate::record::{OffLoop, Recorder};
use crate::runner::{self, Io, Pace, ROBOT_WAIT};

/// Longest a capture waits for a frame before it calls the camera missing.
pub const FRAME_WAIT: Duration = Duration::from_secs(3);
/// Frames the camera thread may hold while the calibration is busy (then it waits,
/// and in lock-step so does the HIL).
const QUEUE: usize = 4;
/// How long the control loop waits for the lock-step HIL's next state: the HIL
/// waits in turn on the camera's reader, which waits on the calibration.
pub const HIL_WAIT: Duration = Duration::from_secs(60);

/// Why a capture failed.
#[derive(Debug, thiserror::Error)]
pub enum CaptureError {
    /// The HIL, its link or the run failed.
    #[error("{0}")]
    Hil(#[from] WalkError),
    /// The scenario has no `[camera]`.
    #[error("{0}: the scenario has no [camera] (docs/scenarios.md)")]
    NoCamera(String),
    /// The camera failed.
    #[error("{0}")]
    Camera(#[from] CameraError),
    /// The camera gave no frame for [`FRAME_WAIT`] ([`HIL_WAIT`] on the HIL).
    #[error("camera {0}: no frame for a long time: it is frozen or gone")]
    Silent(String),
    /// The control loop failed.
    #[error("the control loop: {0}")]
    Loop(std::io::Error),
}

/// Where a capture runs.
#[derive(Clone, Debug)]
pub enum Target<'a> {
    /// `untether-hil --lockstep` on a scenario (it needs a `[camera]`), started for
    /// the capture, so that it repeats.
    Hil {
        /// The HIL program.
        hil: &'a Path,
        /// The scenario.
        scenario: &'a Path,
        /// The HIL's seed.
        seed: u64,
    },
    /// A robot, in real time: its link, its motion capture, and its camera (a
    /// source name: `tcp:HOST:PORT`, `v4l2:N`, ...).
    Robot {
        /// The robot link.
        robot: SocketAddr,
        /// The motion capture, if the calibration needs it.
        mocap: Option<SocketAddr>,
        /// The camera.
        camera: &'a str,
    },
}

/// What a capture runs.
#[derive(Clone, Debug)]
pub struct Capture<'a> {
    /// Where.
    pub target: Target<'a>,
    /// The plan's items (`untether run --plan` syntax).
    pub plan: &'a [String],
    /// The longest the capture runs, s of the robot's clock.
    pub limit_s: f64,
    /// Where the run is recorded (states, motion capture), if anywhere.
    pub record: Option<&'a Path>,
    /// On the HIL: where it records its own run (its truth among it), if anywhere.
    pub hil_record: Option<&'a Path>,
    /// The history the control loop's pose estimates go to (a clone is shared).
    pub poses: PoseHistory,
}

impl<'a> Capture<'a> {
    /// `plan` on `target` for at most `limit_s`, nothing recorded.
    pub fn new(target: Target<'a>, plan: &'a [String], limit_s: f64) -> Capture<'a> {
        Capture {
            target,
            plan,
            limit_s,
            record: None,
            hil_record: None,
            poses: PoseHistory::default(),
        }
    }

    /// `plan` on the lock-step HIL on `scenario` with `seed`.
    pub fn on_hil(
        hil: &'a Path,
        scenario: &'a Path,
        seed: u64,
        plan: &'a [String],
        limit_s: f64,
    ) -> Capture<'a> {
        Capture::new(
            Target::Hil {
                hil,
                scenario,
                seed,
            },
            plan,
            limit_s,
        )
    }
}

/// What a capture hands over, each stamped by the onboard clock.
#[derive(Clone, Debug, PartialEq)]
pub enum Captured {
    /// A camera frame (its arrival stamp is in it).
    Frame(Frame),
    /// A robot state.
    State {
        /// Its robot time on the onboard clock (by the least-delayed state), µs.
        onboard_us: u64,
        /// The state.
        state: State,
    },
    /// A motion-capture frame.
    Mocap {
        /// The onboard clock when it arrived, µs.
        onboard_us: u64,
        /// The frame.
        frame: MocapFrame,
    },
}

/// The capture's onboard clock: on a robot, the wall clock's µs since the capture
/// began; on the lock-step HIL, the latest state's robot time (as the loop's), which
/// the camera's clock marks also give.
#[derive(Clone)]
struct Clock {
    started: Option<std::time::Instant>,
    latest: Arc<AtomicU64>,
}

impl Clock {
    fn now_us(&self) -> u64 {
        match self.started {
            Some(started) => started.elapsed().as_micros() as u64,
            None => self.latest.load(Ordering::Relaxed),
        }
    }

    /// A state came: its onboard stamp, the robot's clock mapped onto the onboard
    /// clock by the least-delayed state seen (as the estimator maps it), so that a
    /// control loop that reads late does not move the states' timeline against the
    /// frames'. In lock-step the map is the identity.
    fn state(&self, state: &State, map: &mut ClockMap) -> u64 {
        self.latest.store(state.robot_time, Ordering::Relaxed);
        let now = self.now_us();
        let remote = Instant::from_micros(state.robot_time);
        map.observe(remote, Instant::from_micros(now));
        map.to_local(remote).map_or(now, Instant::micros)
    }
}

/// The robot link, each state also handed to the capture, stamped.
struct TeeLink<'a> {
    link: &'a mut dyn RobotLink,
    clock: Clock,
    map: ClockMap,
    out: mpsc::Sender<Captured>,
}

impl Source<State> for TeeLink<'_> {
    fn try_receive(&mut self) -> std::io::Result<Option<State>> {
        let state = self.link.try_receive()?;
        if let Some(state) = state {
            let _ = self.out.send(Captured::State {
                onboard_us: self.clock.state(&state, &mut self.map),
                state,
            });
        }
        Ok(state)
    }
}

impl RobotLink for TeeLink<'_> {
    fn send(&mut self, message: &Message) -> std::io::Result<()> {
        self.link.send(message)
    }
    fn counters(&self) -> LinkCounters {
        self.link.counters()
    }
    fn take_restart(&mut self) -> bool {
        self.link.take_restart()
    }
}

/// The motion capture, each frame also handed to the capture, stamped with the
/// onboard clock.
struct TeeMocap<'a> {
    source: &'a mut dyn Source<MocapFrame>,
    clock: Clock,
    out: mpsc::Sender<Captured>,
}

impl Source<MocapFrame> for TeeMocap<'_> {
    fn try_receive(&mut self) -> std::io::Result<Option<MocapFrame>> {
        let frame = self.source.try_receive()?;
        if let Some(frame) = frame {
            let _ = self.out.send(Captured::Mocap {
                onboard_us: self.clock.now_us(),
                frame,
            });
        }
        Ok(frame)
    }
}

/// Runs `capture`, handing each frame to `take` until it says it has enough
/// (`Ok(true)`), the plan ends, or the limit is reached; returns the frames handed
/// over.
pub fn run(
    capture: &Capture<'_>,
    mut take: impl FnMut(Frame) -> Result<bool, CaptureError>,
) -> Result<u64, CaptureError> {
    run_with_states(capture, |item| match item {
        Captured::Frame(frame) => take(frame),
        _ => Ok(false),
    })
}

/// Runs `capture`, handing over every frame, state and motion-capture frame as it
/// arrives until `take` says it has enough (`Ok(true)`), the plan ends, or the limit
/// is reached; returns the frames handed over.
pub fn run_with_states(
    capture: &Capture<'_>,
    mut take: impl FnMut(Captured) -> Result<bool, CaptureError>,
) -> Result<u64, CaptureError> {
    let (hil, robot, mocap_at, mut camera, pace, robot_wait, clock) = match capture.target {
        Target::Hil {
            hil,
            scenario,
            seed,
        } => {
            let hil = HilProcess::start_recording(hil, scenario, seed, capture.hil_record)?;
            let at = hil
                .camera
                .ok_or_else(|| CaptureError::NoCamera(scenario.display().to_string()))?;
            let camera: Box<dyn FrameSource> =
                Box::new(StreamCamera::connect(at, Duration::from_secs(5))?);
            let (robot, mocap) = (hil.robot, Some(hil.mocap));
            let clock = Clock {
                started: None,
                latest: Arc::default(),
            };
            (
                Some(hil),
                robot,
                mocap,
                camera,
                Pace::Robot,
                HIL_WAIT,
                clock,
            )
        }
        Target::Robot {
            robot,
            mocap,
            camera,
        } => {
            let camera = SourceSpec::parse(camera)
                .map_err(|why| CameraError::Unusable {
                    source_name: camera.to_string(),
                    why,
                })?
                .open()?;
            let clock = Clock {
                started: Some(std::time::Instant::now()),
                latest: Arc::default(),
            };
            (None, robot, mocap, camera, Pace::Wall, ROBOT_WAIT, clock)
        }
    };
    let config = Config::default();
    let plan = capture
        .plan
        .iter()
        .map(|item| parse_step(item, &config))
        .collect::<Result<Vec<_>, _>>()
        .map_err(WalkError::from)?;
    let session = crate::link::random_session();
    let mut link =
        UdpRobotLink::connect(robot, Duration::from_secs(5), session).map_err(WalkError::from)?;
    let mut mocap = mocap_at
        .map(|at| MocapLink::subscribe(at, session))
        .transpose()
        .map_err(|source| WalkError::Io {
            what: "motion capture",
            source,
        })?;
    let mut recorder = match capture.record {
        Some(path) => Some(
            Recorder::create(
                path,
                concat!("untether ", env!("CARGO_PKG_VERSION")),
                OffLoop::none(),
            )
            .map_err(|source| WalkError::Io {
                what: "recording",
                source,
            })?,
        ),
        None => None,
    };
    let stop = Arc::new(AtomicBool::new(false));
    let (send, frames) = mpsc::sync_channel::<Result<Frame, CameraError>>(QUEUE);
    let (states, stamped) = mpsc::channel::<Captured>();
    let limit = Duration::from_secs_f64(capture.limit_s.max(0.0));
    let handed = std::thread::scope(|scope| {
        let reader_stop = Arc::clone(&stop);
        let source = camera.describe();
        let source_name = source.clone();
        let camera_clock = clock.clone();
        scope.spawn(move || {
            // Frames in lock-step carry their arrival mark: the clock is for a live
            // camera's.
            let clock = || camera_clock.now_us();
            let mut freeze = FreezeWatch::default();
            while !reader_stop.load(Ordering::Relaxed) {
                match camera.next_frame(&clock, Duration::from_millis(50)) {
                    Ok(Some(frame)) => {
                        if let Err(e) = freeze.watch(&frame, &source_name) {
                            let _ = send.send(Err(e));
                            return;
                        }
                        if send.send(Ok(frame)).is_err() {
                            return;
                        }
                    }
                    Ok(None) => {}
                    Err(e) => {
                        let _ = send.send(Err(e));
                        return;
                    }
                }
            }
        });
        let loop_stop = Arc::clone(&stop);
        let control = scope.spawn(move || {
            let mut link = TeeLink {
                link: &mut link,
                clock: clock.clone(),
                map: ClockMap::new(),
                out: states.clone(),
            };
            let mut mocap = mocap.as_mut().map(|m| TeeMocap {
                source: m,
                clock,
                out: states,
            });
            let io = Io {
                pace,
                mocap: mocap.as_mut().map(|m| m as &mut dyn Source<MocapFrame>),
                recorder: recorder.as_mut(),
                robot_wait,
                poses: capture.poses.clone(),
                ..Io::robot(&mut link)
            };
            let result = runner::run(&config, io, &plan, Some(limit), &loop_stop);
            loop_stop.store(true, Ordering::Relaxed);
            let finished = recorder.map_or(Ok(()), |r| r.finish().map(|_| ()));
            result.map(|_| ()).and(finished)
        });
        let mut handed = 0u64;
        let mut silent = 0;
        let outcome = 'capture: loop {
            // What arrived before the frame first (its states are small and many).
            while let Ok(item) = stamped.try_recv() {
                match take(item) {
                    Ok(false) => {}
                    Ok(true) => break 'capture Ok(handed),
                    Err(e) => break 'capture Err(e),
                }
            }
            match frames.recv_timeout(Duration::from_millis(100)) {
                Ok(Ok(frame)) => {
                    silent = 0;
                    handed += 1;
                    match take(Captured::Frame(frame)) {
                        Ok(false) => {}
                        Ok(true) => break Ok(handed),
                        Err(e) => break Err(e),
                    }
                }
                Ok(Err(e)) => break Err(e.into()),
                Err(mpsc::RecvTimeoutError::Timeout) => {
                    if stop.load(Ordering::Relaxed) {
                        break Ok(handed);
                    }
                    silent += 1;
                    if silent * 100 >= robot_wait.as_millis().max(FRAME_WAIT.as_millis()) {
                        break Err(CaptureError::Silent(source.clone()));
                    }
                }
                Err(mpsc::RecvTimeoutError::Disconnected) => break Ok(handed),
            }
        };
        stop.store(true, Ordering::Relaxed);
        // Unblock the reader if it waits on a full queue.
        drop(frames);
        let ran = control
            .join()
            .unwrap_or_else(|_| Err(std::io::Error::other("the control loop panicked")));
        match (outcome, ran) {
            (Err(e), _) => Err(e),
            (Ok(_), Err(e)) => Err(CaptureError::Loop(e)),
            (Ok(n), Ok(())) => Ok(n),
        }
    })?;
    if let (Some(hil), Some(_)) = (hil, capture.hil_record) {
        hil.finish()?;
    }
    Ok(handed)
}

/// A one-line progress bar on standard error, drawn only on a terminal.
pub struct Progress {
    what: &'static str,
    total: usize,
    shown: Option<usize>,
    terminal: bool,
}

impl Progress {
    /// A bar counting `what` up to `total`.
    pub fn new(what: &'static str, total: usize) -> Progress {
        Progress {
            what,
            total: total.max(1),
            shown: None,
            terminal: std::io::stderr().is_terminal(),
        }
    }

    /// The bar's text at `done`, with a note (frames seen, say).
    pub fn line(&self, done: usize, note: &str) -> String {
        const WIDTH: usize = 30;
        let filled = (done.min(self.total) * WIDTH) / self.total;
        format!(
            "[{}{}] {done}/{} {} {note}",
            "#".repeat(filled),
            "-".repeat(WIDTH - filled),
            self.total,
            self.what
        )
    }

    /// Redraws the bar if `done` changed.
    pub fn show(&mut self, done: usize, note: &str) {
        if self.terminal && self.shown != Some(done) {
            eprint!("\r{}\x1b[K", self.line(done, note));
            self.shown = Some(done);
        }
    }

    /// Ends the bar's line.
    pub fn finish(&mut self) {
        if self.terminal && self.shown.is_some() {
            eprintln!();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_progress_bar_fills_with_the_count() {
        let p = Progress::new("views", 20);
        assert_eq!(
            p.line(10, "(300 frames)"),
            format!(
                "[{}{}] 10/20 views (300 frames)",
                "#".repeat(15),
                "-".repeat(15)
            )
        );
        assert!(p.line(25, "").starts_with(&format!("[{}]", "#".repeat(30))));
    }
}
