//! Recording a run to an MCAP file (docs/recording.md lists the channels).
//!
//! The control loop hands the recorder each tick's record whole ([`TickRecord`]),
//! operator exchanges and log lines; the recorder only moves them into a bounded
//! queue, and a writer thread turns them into JSON and writes the file, so the tick
//! never waits for the disk. Should the writer fall behind (a full queue), the
//! entry is dropped and counted, never the control tick delayed; should the disk
//! fail, recording ends and the run goes on, and [`Recorder::finish`] reports the
//! error. The file's chunks are closed once a second, so a run that is killed keeps
//! all but its last second (the `mcap recover` tool rebuilds the index).
//!
//! The live fused estimate comes with each state in the record (`/odometry/fused`).
//! The other estimators, if the configuration asks for them
//! (`odometry.recorded`), run on the writer thread, off the loop, on the same
//! states, stance sets and commands.

mod clock;

pub use clock::LogClock;

use std::fs::File;
use std::io::{self, BufWriter};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, SyncSender, TryRecvError, TrySendError, sync_channel};
use std::thread::JoinHandle;

use untether_core::kinematics::RobotGeometry;
use untether_core::odometry::{self, FusedParams, Model, Odometry};
use untether_core::protocol::{Message, Refusal, Status};
use untether_core::{Isometry3, Real};
use untether_recording::channels::{
    self, CAMERA_CALIBRATION, CAMERA_FRAME, CAMERA_IMAGE, CAMERA_TRANSFORM, COMMAND, CONTROLLER,
    FUSED_ODOMETRY, LOG, MAP, MOCAP, MOCAP_TRANSFORM, ONBOARD, OPERATOR, PLAN, STATE,
};
pub use untether_recording::default_path;
use untether_recording::foxglove::{
    CameraCalibration, CompressedImage, FrameTransform, Grid, Log, Pose, PoseInFrame, PosesInFrame,
    Time,
};
use untether_recording::messages::{CameraFrame, ControllerTick, OperatorExchange};
use untether_recording::{Channel, McapWriter};

use crate::tick::TickRecord;

/// Entries queued for the writer before new ones are dropped (about 5 s of ticks).
const QUEUE: usize = 512;

/// What the loop hands the recorder.
#[derive(Clone, Debug)]
pub enum Entry {
    /// One tick: its states with their estimates, motion capture, command and the
    /// controller's view.
    Tick(Box<TickRecord>),
    /// An operator datagram and its reply.
    Operator(Box<Exchange>),
    /// What the camera thread records.
    Camera(Box<CameraEntry>),
    /// A log line.
    Log {
        /// 1 debug … 5 fatal (foxglove.Log).
        level: u8,
        /// The text.
        message: String,
        /// Where it was logged: module path, file, line.
        name: String,
        /// Source file.
        file: String,
        /// Source line.
        line: u32,
    },
}

/// One of the camera thread's messages.
#[derive(Clone, Debug)]
pub enum CameraEntry {
    /// A frame, compressed (`/camera/image`).
    Image(CompressedImage),
    /// The intrinsics beside it (`/camera/calibration`).
    Calibration(CameraCalibration),
    /// What became of a frame (`/camera/frame`).
    Frame(CameraFrame),
    /// The camera's pose at a paired exposure (`/camera/tf`).
    Transform(FrameTransform),
    /// The ground map (`/map`).
    Map(Grid),
    /// A navigation's footstep plan (`/plan/footholds`).
    Plan(PosesInFrame),
}

/// An operator datagram and the reply it got.
#[derive(Clone, Debug)]
pub struct Exchange {
    /// Who sent it.
    pub from: SocketAddr,
    /// What it asked, if it could be read.
    pub request: Option<Message>,
    /// Why it was refused before reaching the controller.
    pub refused: Option<Refusal>,
    /// The reply.
    pub reply: Status,
}

/// An entry and when it was handed over; `None` closes the file.
struct Queued {
    at_ns: u64,
    entry: Option<Entry>,
}

/// What a recording holds, once finished.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Recorded {
    /// The file.
    pub path: PathBuf,
    /// Messages written.
    pub messages: u64,
    /// Entries dropped because the writer was behind or had failed.
    pub dropped: u64,
}

/// The estimators recorded beside the live fused one, run on the writer thread.
#[derive(Clone, Debug)]
pub struct OffLoop {
    /// The robot.
    pub geometry: RobotGeometry,
    /// The fused filter's noise model, should `fused` be named again.
    pub fused: FusedParams,
    /// Their names ([`odometry::ESTIMATORS`]), each at most once, `fused` not among
    /// them (it is live).
    pub names: Vec<&'static str>,
}

impl OffLoop {
    /// The estimators the configuration names (`odometry.recorded`), for LittleDog.
    pub fn configured(odometry: &crate::config::Odometry) -> Self {
        OffLoop {
            geometry: untether_core::kinematics::LITTLEDOG,
            fused: odometry.fused(),
            names: odometry.recorded_names(),
        }
    }

    /// None: the recording holds the live fused estimate only.
    pub fn none() -> Self {
        OffLoop {
            geometry: untether_core::kinematics::LITTLEDOG,
            fused: FusedParams::LITTLEDOG,
            names: Vec::new(),
        }
    }
}

/// A run's MCAP recording in progress.
pub struct Recorder {
    path: PathBuf,
    sender: SyncSender<Queued>,
    writer: Option<JoinHandle<io::Result<u64>>>,
    dropped: u64,
    clock: LogClock,
}

impl Recorder {
    /// Creates the file (and its folder) and starts the writer; `library` names the
    /// program in the file's header; `off_loop` are the estimators the writer runs.
    pub fn create(path: &Path, library: &str, off_loop: OffLoop) -> io::Result<Recorder> {
        let mut file = McapWriter::create(path, library, &ONBOARD)?;
        let (sender, receiver) = sync_channel(QUEUE);
        let writer = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || write_queue(&mut file, &receiver, off_loop))?;
        Ok(Recorder {
            path: path.to_path_buf(),
            sender,
            writer: Some(writer),
            dropped: 0,
            clock: LogClock::wall(),
        })
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The clock its log times are read from (the wall's until the run follows the
    /// robot's).
    pub fn clock(&self) -> &LogClock {
        &self.clock
    }

    /// Queues an entry, stamped now; drops it (counted) if the writer is behind.
    pub fn record(&mut self, entry: Entry) {
        if !queue(&self.sender, &self.clock, entry) {
            if self.dropped == 0 {
                tracing::warn!(
                    "recording {}: dropping entries (the writer is behind or failed)",
                    self.path.display()
                );
            }
            self.dropped += 1;
        }
    }

    /// A handle that other threads (the log) can record through.
    pub fn sink(&self) -> Sink {
        Sink(self.sender.clone(), self.clock.clone())
    }

    /// Writes what is queued, closes the file and reports what it holds.
    pub fn finish(mut self) -> io::Result<Recorded> {
        // Blocks only if the queue is full: the writer is draining it.
        let _ = self.sender.send(Queued {
            at_ns: 0,
            entry: None,
        });
        let written = match self.writer.take().map(JoinHandle::join) {
            Some(Ok(result)) => result?,
            Some(Err(_)) => return Err(io::Error::other("the recorder's writer panicked")),
            None => 0,
        };
        Ok(Recorded {
            path: self.path.clone(),
            messages: written,
            dropped: self.dropped,
        })
    }
}

/// Records from another thread: see [`Recorder::sink`].
#[derive(Clone)]
pub struct Sink(SyncSender<Queued>, LogClock);

impl Sink {
    /// Queues an entry, stamped now; false if it was dropped.
    pub fn record(&self, entry: Entry) -> bool {
        queue(&self.0, &self.1, entry)
    }
}

fn queue(sender: &SyncSender<Queued>, clock: &LogClock, entry: Entry) -> bool {
    let message = Queued {
        at_ns: clock.now_ns(),
        entry: Some(entry),
    };
    match sender.try_send(message) {
        Ok(()) => true,
        Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => false,
    }
}

/// How often the writer drains the queue. It polls rather than waits: a waiting
/// receiver would make every entry the loop queues a wake-up system call, 100 a
/// second, where polling costs the writer 20 wake-ups and the loop none.
const DRAIN_EVERY: std::time::Duration = std::time::Duration::from_millis(50);

/// The file the writer thread writes.
type RunFile = McapWriter<BufWriter<File>>;

fn write_queue(file: &mut RunFile, queue: &Receiver<Queued>, off_loop: OffLoop) -> io::Result<u64> {
    let mut last_flush_ns = 0u64;
    let mut models: Vec<(Channel<PoseInFrame>, Model)> = Vec::new();
    loop {
        match queue.try_recv() {
            Ok(Queued {
                at_ns,
                entry: Some(entry),
            }) => {
                write_entry(file, at_ns, &entry, &off_loop, &mut models)?;
                if at_ns.saturating_sub(last_flush_ns) >= 1_000_000_000 {
                    file.flush()?;
                    last_flush_ns = at_ns;
                }
            }
            // A sender outlives the loop (the log's sink): stop at the close, not at
            // hang-up.
            Ok(Queued { entry: None, .. }) | Err(TryRecvError::Disconnected) => break,
            Err(TryRecvError::Empty) => std::thread::sleep(DRAIN_EVERY),
        }
    }
    file.finish()
}

/// The off-loop estimators, each with its channel, started at `start`.
fn start_models(off_loop: &OffLoop, start: Isometry3) -> Vec<(Channel<PoseInFrame>, Model)> {
    off_loop
        .names
        .iter()
        .filter_map(|name| {
            let channel = channels::odometry(name)?;
            let model = Model::named(name, off_loop.geometry, start, off_loop.fused)?;
            Some((channel, model))
        })
        .collect()
}

/// A pose on the world frame, stamped with a robot time.
fn world_pose(robot_time: u64, pose: &Isometry3) -> PoseInFrame {
    let p = pose.translation.vector;
    let q = pose.rotation.quaternion();
    PoseInFrame::in_world(
        robot_time,
        Pose::from_wxyz(
            [p.x, p.y, p.z].map(f64::from),
            [q.w, q.i, q.j, q.k].map(f64::from),
        ),
    )
}

/// A tick's messages: its states (each with the live estimate, and the off-loop
/// ones), its motion capture, its command and the controller's view.
fn write_tick(
    file: &mut RunFile,
    at: u64,
    tick: &TickRecord,
    models: &mut [(Channel<PoseInFrame>, Model)],
) -> io::Result<()> {
    for read in &tick.states {
        let e = &read.message;
        file.write(&STATE, read.log_ns, &e.state)?;
        file.write(
            &FUSED_ODOMETRY,
            read.log_ns,
            &world_pose(e.state.robot_time, &e.pose),
        )?;
        for (channel, model) in models.iter_mut() {
            odometry::feed(model, &e.state, e.stance, e.command.as_ref());
            file.write(
                channel,
                read.log_ns,
                &world_pose(e.state.robot_time, &model.pose()),
            )?;
        }
    }
    for read in &tick.mocap {
        file.write(&MOCAP, read.log_ns, &read.message)?;
        file.write(
            &MOCAP_TRANSFORM,
            read.log_ns,
            &FrameTransform::from_mocap(&read.message),
        )?;
    }
    if let Some(control) = &tick.control {
        let report = &control.report;
        let at = match (&report.command, tick.states.last()) {
            (Some(command), _) => {
                file.write(&COMMAND, control.sent_log_ns, command)?;
                control.sent_log_ns
            }
            (None, Some(read)) => read.log_ns,
            (None, None) => at,
        };
        let view = ControllerTick {
            time_us: tick.time.micros(),
            robot_time: control.answered,
            behaviour: report.behaviour,
            stance: control.stance,
            phase: report.gait.map(|g| g.phase as Real),
            cycle: report.gait.map(|g| g.cycle),
            fallen: report.fallen,
            rejected: report.rejected.map(|r| format!("{r:?}")),
            event: report.event.map(|e| format!("{e:?}")),
            commanded: report.command.is_some(),
        };
        file.write(&CONTROLLER, at, &view)?;
    }
    Ok(())
}

/// An entry's messages; a tick that started the estimate starts the off-loop
/// estimators (`models`) at its pose.
fn write_entry(
    file: &mut RunFile,
    at: u64,
    entry: &Entry,
    off_loop: &OffLoop,
    models: &mut Vec<(Channel<PoseInFrame>, Model)>,
) -> io::Result<()> {
    match entry {
        Entry::Tick(tick) => {
            if let Some(start) = tick.started {
                *models = start_models(off_loop, start);
            }
            write_tick(file, at, tick, models)
        }
        Entry::Operator(exchange) => {
            let Exchange {
                from,
                request,
                refused,
                reply,
            } = exchange.as_ref();
            let (request_id, behaviour) = match request {
                Some(Message::Behaviour(b)) => (b.request_id, Some(b.behaviour)),
                Some(Message::StatusQuery(q)) => (q.request_id, None),
                _ => (0, None),
            };
            let exchange = OperatorExchange {
                from: from.to_string(),
                request_id,
                behaviour,
                refused: *refused,
                reply: *reply,
            };
            file.write(&OPERATOR, at, &exchange)
        }
        Entry::Camera(camera) => match camera.as_ref() {
            CameraEntry::Image(image) => file.write(&CAMERA_IMAGE, at, image),
            CameraEntry::Calibration(c) => file.write(&CAMERA_CALIBRATION, at, c),
            CameraEntry::Frame(frame) => file.write(&CAMERA_FRAME, at, frame),
            CameraEntry::Transform(t) => file.write(&CAMERA_TRANSFORM, at, t),
            CameraEntry::Map(grid) => file.write(&MAP, at, grid),
            CameraEntry::Plan(plan) => file.write(&PLAN, at, plan),
        },
        Entry::Log {
            level,
            message,
            name,
            file: source,
            line,
        } => {
            let log = Log {
                timestamp: Time::from_micros(at / 1000),
                level: *level,
                message: message.clone(),
                name: name.clone(),
                file: source.clone(),
                line: *line,
            };
            file.write(&LOG, at, &log)
        }
    }
}

/// A tracing layer that records every event on the `/log` channel.
pub struct LogLayer {
    sink: Sink,
}

impl LogLayer {
    /// Records through `sink` (see [`Recorder::sink`]).
    pub fn new(sink: Sink) -> Self {
        LogLayer { sink }
    }
}

/// Collects an event's fields as `message key=value ...`.
struct Fields(String);

impl tracing::field::Visit for Fields {
    fn record_debug(&mut self, field: &tracing::field::Field, value: &dyn std::fmt::Debug) {
        use std::fmt::Write;
        if !self.0.is_empty() {
            self.0.push(' ');
        }
        if field.name() == "message" {
            let _ = write!(self.0, "{value:?}");
        } else {
            let _ = write!(self.0, "{}={value:?}", field.name());
        }
    }
}

impl<S: tracing::Subscriber> tracing_subscriber::Layer<S> for LogLayer {
    fn on_event(&self, event: &tracing::Event<'_>, _: tracing_subscriber::layer::Context<'_, S>) {
        let meta = event.metadata();
        let level = match *meta.level() {
            tracing::Level::ERROR => 4,
            tracing::Level::WARN => 3,
            tracing::Level::INFO => 2,
            _ => 1,
        };
        let mut fields = Fields(String::new());
        event.record(&mut fields);
        self.sink.record(Entry::Log {
            level,
            message: fields.0,
            name: meta.target().to_string(),
            file: meta.file().unwrap_or_default().to_string(),
            line: meta.line().unwrap_or_default(),
        });
    }
}

#[cfg(test)]
mod tests;
