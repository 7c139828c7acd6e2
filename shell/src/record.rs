//! Recording a run to an MCAP file (docs/recording.md lists the channels).
//!
//! The control loop hands each message to a [`Recorder`], which only copies it into
//! a bounded queue: a writer thread turns it into JSON and writes the file, so the
//! tick never waits for the disk. Should the writer fall behind (a full queue), the
//! message is dropped and counted, never the control tick delayed; should the disk
//! fail, recording ends and the run goes on, and [`Recorder::finish`] reports the
//! error. The file's chunks are closed once a second, so a run that is killed keeps
//! all but its last second (the `mcap recover` tool rebuilds the index).

use std::fs::File;
use std::io::{self, BufWriter};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, SyncSender, TryRecvError, TrySendError, sync_channel};
use std::thread::JoinHandle;

use untether_core::gait::GaitSample;
use untether_core::protocol::{Command, Message, MocapFrame, Refusal, State, Status};
use untether_recording::channels::{
    COMMAND, CONTROLLER, LOG, MOCAP, MOCAP_TRANSFORM, ODOMETRY, ONBOARD, OPERATOR, STATE,
};
pub use untether_recording::default_path;
use untether_recording::foxglove::{FrameTransform, Log, Pose, PoseInFrame, Time};
use untether_recording::messages::{ControllerTick, OperatorExchange};
use untether_recording::{McapWriter, now_ns};

use crate::controller::TickReport;
use crate::odometry::{Estimates, Live};

/// Messages queued for the writer before new ones are dropped (about 3 s of a run).
const QUEUE: usize = 2048;

/// What the loop hands the recorder.
#[derive(Clone, Debug)]
pub enum Entry {
    /// A state as it arrived.
    State(State),
    /// A command as it was sent.
    Command(Command),
    /// The controller's tick, with the `robot_time` of the state it answered.
    Controller {
        /// The controller's clock, µs.
        time_us: u64,
        /// The answered state's robot clock, µs.
        robot_time: u64,
        /// What the controller reported.
        report: TickReport,
    },
    /// A motion-capture frame as it arrived.
    Mocap(MocapFrame),
    /// An operator datagram and its reply.
    Operator {
        /// Who sent it.
        from: SocketAddr,
        /// What it asked, if it could be read.
        request: Option<Message>,
        /// Why it was refused before reaching the controller.
        refused: Option<Refusal>,
        /// The reply.
        reply: Status,
    },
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

/// A message and when it was handed over; `None` closes the file.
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
    /// Messages dropped because the writer was behind or had failed.
    pub dropped: u64,
}

/// A run's MCAP recording in progress.
pub struct Recorder {
    path: PathBuf,
    sender: SyncSender<Queued>,
    writer: Option<JoinHandle<io::Result<u64>>>,
    dropped: u64,
}

impl Recorder {
    /// Creates the file (and its folder) and starts the writer; `library` names the
    /// program in the file's header. With `odometry`, the writer also runs the
    /// estimators on the recorded stream and records their estimates (`/odometry/*`),
    /// off the control loop's thread.
    pub fn create(path: &Path, library: &str, odometry: Option<Live>) -> io::Result<Recorder> {
        let mut file = McapWriter::create(path, library, &ONBOARD)?;
        let (sender, receiver) = sync_channel(QUEUE);
        let writer = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || write_queue(&mut file, &receiver, odometry))?;
        Ok(Recorder {
            path: path.to_path_buf(),
            sender,
            writer: Some(writer),
            dropped: 0,
        })
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Queues a message, stamped now; drops it (counted) if the writer is behind.
    pub fn record(&mut self, entry: Entry) {
        if !queue(&self.sender, entry) {
            if self.dropped == 0 {
                tracing::warn!(
                    "recording {}: dropping messages (the writer is behind or failed)",
                    self.path.display()
                );
            }
            self.dropped += 1;
        }
    }

    /// A handle that other threads (the log) can record through.
    pub fn sink(&self) -> Sink {
        Sink(self.sender.clone())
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
pub struct Sink(SyncSender<Queued>);

impl Sink {
    /// Queues a message, stamped now; false if it was dropped.
    pub fn record(&self, entry: Entry) -> bool {
        queue(&self.0, entry)
    }
}

fn queue(sender: &SyncSender<Queued>, entry: Entry) -> bool {
    let message = Queued {
        at_ns: now_ns(),
        entry: Some(entry),
    };
    match sender.try_send(message) {
        Ok(()) => true,
        Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => false,
    }
}

/// How often the writer drains the queue. It polls rather than waits: a waiting
/// receiver would make every message the loop queues a wake-up system call, 500 a
/// second, where polling costs the writer 20 wake-ups and the loop none.
const DRAIN_EVERY: std::time::Duration = std::time::Duration::from_millis(50);

fn write_queue(
    file: &mut McapWriter<BufWriter<File>>,
    queue: &Receiver<Queued>,
    mut odometry: Option<Live>,
) -> io::Result<u64> {
    let mut last_flush_ns = 0u64;
    loop {
        match queue.try_recv() {
            Ok(Queued {
                at_ns,
                entry: Some(entry),
            }) => {
                write_entry(file, at_ns, &entry)?;
                if let Some(live) = &mut odometry
                    && let Some(estimates) = estimate(live, at_ns, &entry)
                {
                    write_estimates(file, &estimates)?;
                }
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

/// Which feet the behaviour holds planted: the gait's stance set while walking, all
/// four otherwise (standing, the planted-feet exercises and the crouch).
fn stance(gait: Option<&GaitSample>) -> [bool; 4] {
    gait.map_or([true; 4], |g| g.stance)
}

/// Feeds the live estimators what they read of an entry; the estimates of a state,
/// once its stance set is known.
fn estimate(live: &mut Live, at_ns: u64, entry: &Entry) -> Option<Estimates> {
    match entry {
        Entry::State(s) => live.state(at_ns, s),
        Entry::Command(c) => {
            live.command(c);
            None
        }
        Entry::Controller {
            robot_time, report, ..
        } => live.tick(*robot_time, stance(report.gait.as_ref())),
        Entry::Mocap(frame) => {
            live.mocap(frame);
            None
        }
        Entry::Operator { .. } | Entry::Log { .. } => None,
    }
}

/// Each estimator's pose, logged at the state's arrival.
fn write_estimates(
    file: &mut McapWriter<BufWriter<File>>,
    (at_ns, robot_time, poses): &Estimates,
) -> io::Result<()> {
    for (channel, pose) in ODOMETRY.iter().zip(poses) {
        let p = pose.translation.vector;
        let q = pose.rotation.quaternion();
        let message = PoseInFrame::in_world(
            *robot_time,
            Pose::from_wxyz(
                [p.x, p.y, p.z].map(f64::from),
                [q.w, q.i, q.j, q.k].map(f64::from),
            ),
        );
        file.write(channel, *at_ns, &message)?;
    }
    Ok(())
}

fn write_entry(file: &mut McapWriter<BufWriter<File>>, at: u64, entry: &Entry) -> io::Result<()> {
    match entry {
        Entry::State(s) => file.write(&STATE, at, s),
        Entry::Command(c) => file.write(&COMMAND, at, c),
        Entry::Controller {
            time_us,
            robot_time,
            report,
        } => {
            let tick = ControllerTick {
                time_us: *time_us,
                robot_time: *robot_time,
                behaviour: report.behaviour,
                stance: stance(report.gait.as_ref()),
                phase: report.gait.map(|g| g.phase),
                cycle: report.gait.map(|g| g.cycle),
                fallen: report.fallen,
                rejected: report.rejected.map(|r| format!("{r:?}")),
            };
            file.write(&CONTROLLER, at, &tick)
        }
        Entry::Mocap(frame) => {
            file.write(&MOCAP, at, frame)?;
            file.write(&MOCAP_TRANSFORM, at, &FrameTransform::from_mocap(frame))
        }
        Entry::Operator {
            from,
            request,
            refused,
            reply,
        } => {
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
mod tests {
    use super::*;

    #[test]
    fn a_recording_holds_every_channel_and_reads_back() {
        use untether_core::protocol::golden;
        let dir = std::env::temp_dir().join(format!("untether-record-{}", std::process::id()));
        let path = dir.join("nested").join("run.mcap");
        let mut recorder = Recorder::create(
            &path,
            "test",
            Some(Live::new(
                untether_core::kinematics::LITTLEDOG,
                untether_core::odometry::FusedParams::LITTLEDOG,
                1,
            )),
        )
        .unwrap();
        let Message::State(state) = golden::EXAMPLES[2].message else {
            unreachable!()
        };
        let Message::Command(command) = golden::EXAMPLES[1].message else {
            unreachable!()
        };
        let Message::Mocap(frame) = golden::EXAMPLES[3].message else {
            unreachable!()
        };
        let Message::Status(reply) = golden::EXAMPLES[7].message else {
            unreachable!()
        };
        recorder.record(Entry::State(state));
        recorder.record(Entry::Command(command));
        recorder.record(Entry::Controller {
            time_us: 10_000,
            robot_time: state.robot_time,
            report: TickReport {
                command,
                behaviour: untether_core::protocol::BehaviourKind::Stand,
                gait: None,
                rejected: None,
                fallen: false,
            },
        });
        recorder.record(Entry::Mocap(MocapFrame {
            body_id: 0,
            ..frame
        }));
        recorder.record(Entry::Operator {
            from: "127.0.0.1:9".parse().unwrap(),
            request: Some(golden::EXAMPLES[5].message),
            refused: None,
            reply,
        });
        recorder.sink().record(Entry::Log {
            level: 2,
            message: "hello".into(),
            name: "t".into(),
            file: "f.rs".into(),
            line: 1,
        });
        let recorded = recorder.finish().unwrap();
        assert_eq!(recorded.messages, ONBOARD.len() as u64, "{recorded:?}");
        assert_eq!(recorded.dropped, 0);

        let recording = untether_recording::Recording::open(&path).unwrap();
        let mut seen = std::collections::BTreeMap::new();
        for message in recording.messages().unwrap() {
            let message = message.unwrap();
            let channel = ONBOARD.iter().find(|c| c.topic == message.topic()).unwrap();
            assert_eq!(message.schema_name(), channel.schema_name);
            assert!(message.value().unwrap().is_object(), "{}", channel.topic);
            *seen.entry(channel.topic).or_insert(0) += 1;
            if let Some(back) = message.decode(&STATE) {
                assert_eq!(back.unwrap(), state);
            }
        }
        for c in ONBOARD {
            assert_eq!(seen.get(c.topic), Some(&1), "{}", c.topic);
        }
        std::fs::remove_dir_all(dir).unwrap();
    }
}
