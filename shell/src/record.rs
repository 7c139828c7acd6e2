//! Recording a run to an MCAP file (docs/recording.md lists the channels).
//!
//! The control loop hands each message to a [`Recorder`], which only copies it into
//! a bounded queue: a writer thread turns it into JSON and writes the file, so the
//! tick never waits for the disk. Should the writer fall behind (a full queue), the
//! message is dropped and counted, never the control tick delayed; should the disk
//! fail, recording ends and the run goes on, and [`Recorder::finish`] reports the
//! error. The file's chunks are closed once a second, so a run that is killed keeps
//! all but its last second (the `mcap recover` tool rebuilds the index).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{self, BufWriter};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, SyncSender, TryRecvError, TrySendError, sync_channel};
use std::thread::JoinHandle;
use std::time::{SystemTime, UNIX_EPOCH};

use serde::Serialize;
use untether_core::gait::GaitSample;
use untether_core::odometry::ESTIMATORS;
use untether_core::protocol::{
    Behaviour, BehaviourKind, Command, Message, MocapFrame, Refusal, State, Status,
};
use untether_core::recording::{
    self, COMMAND, Channel, FrameTransform, LOG_SCHEMA, Log, MOCAP, MOCAP_TRANSFORM,
    POSE_IN_FRAME_SCHEMA, Pose, PoseInFrame, STATE, Time, WORLD_FRAME,
};

use crate::controller::TickReport;
use crate::odometry::{Estimates, Live};

/// The controller's view of each tick it sent a command in.
pub const CONTROLLER: Channel = Channel {
    topic: "/controller",
    schema_name: "untether.ControllerTick",
    schema: r#"{"title":"untether.ControllerTick","description":"The controller's view of one tick: behaviour, stance set and gait phase (odometry replays it).","type":"object","properties":{"time_us":{"type":"integer","description":"controller clock (ticks x 10 ms), us"},"robot_time":{"type":"integer","description":"robot_time of the state the tick answered, us"},"behaviour":{"type":"string","enum":["Idle","Stand","Walk","Sway","Wiggle","Crouch","Stop"]},"stance":{"type":"array","items":{"type":"boolean"},"minItems":4,"maxItems":4,"description":"feet planted, FL FR HL HR"},"phase":{"type":["number","null"],"description":"gait phase in [0, 1) while walking"},"cycle":{"type":["integer","null"],"description":"gait cycles completed while walking"},"fallen":{"type":"boolean"},"rejected":{"type":["string","null"],"description":"why the safety check refused this tick's own targets"}},"required":["time_us","robot_time","behaviour","stance","phase","cycle","fallen","rejected"]}"#,
};

/// Operator messages and the replies they got.
pub const OPERATOR: Channel = Channel {
    topic: "/operator",
    schema_name: "untether.OperatorExchange",
    schema: r#"{"title":"untether.OperatorExchange","description":"One operator datagram and the status it was answered with.","type":"object","properties":{"from":{"type":"string","description":"the operator's address"},"request_id":{"type":"integer"},"behaviour":{"description":"the behaviour asked for; null for a status query or a refused datagram","oneOf":[{"type":"null"},{"type":"string","enum":["Stand","Crouch","Stop"]},{"type":"object","properties":{"Walk":{"type":"object","properties":{"gait":{"type":"string","enum":["Crawl","Trot"]},"speed":{"type":"number"},"steering":{"type":"number"}},"required":["gait","speed","steering"]}},"required":["Walk"]},{"type":"object","properties":{"Sway":{"type":"object","properties":{"amplitude":{"type":"number"},"period":{"type":"number"}},"required":["amplitude","period"]}},"required":["Sway"]},{"type":"object","properties":{"Wiggle":{"type":"object","properties":{"amplitude":{"type":"number"},"period":{"type":"number"}},"required":["amplitude","period"]}},"required":["Wiggle"]}]},"refused":{"type":["string","null"],"description":"why the datagram was refused before reaching the controller"},"reply":{"type":"object","properties":{"request_id":{"type":"integer"},"outcome":{"oneOf":[{"type":"string","enum":["Accepted"]},{"type":"object","properties":{"Refused":{"type":"string"}},"required":["Refused"]}]},"behaviour":{"type":"string"},"loop_rate":{"type":"number"},"jitter":{"type":"number"},"overruns":{"type":"integer"},"link_loss":{"type":"number"},"battery_voltage":{"type":"number"},"faults":{"type":"integer"}},"required":["request_id","outcome","behaviour","loop_rate","jitter","overruns","link_loss","battery_voltage","faults"]}},"required":["from","request_id","behaviour","refused","reply"]}"#,
};

/// The program's log (its tracing events).
pub const LOG: Channel = Channel {
    topic: "/log",
    schema_name: "foxglove.Log",
    schema: LOG_SCHEMA,
};

/// Each odometry estimator's pose estimate, per state, in [`ESTIMATORS`] order
/// (`foxglove.PoseInFrame` in the world frame, stamped with the robot's clock).
pub const ODOMETRY: [Channel; ESTIMATORS.len()] = {
    const fn pose(topic: &'static str) -> Channel {
        Channel {
            topic,
            schema_name: "foxglove.PoseInFrame",
            schema: POSE_IN_FRAME_SCHEMA,
        }
    }
    [
        pose("/odometry/naive"),
        pose("/odometry/rolling"),
        pose("/odometry/kinodynamic"),
        pose("/odometry/kinodynamic_euler"),
        pose("/odometry/fused"),
    ]
};

/// Every channel `untether run` records, in the order they are registered.
pub const CHANNELS: [Channel; 12] = [
    STATE,
    COMMAND,
    CONTROLLER,
    MOCAP,
    MOCAP_TRANSFORM,
    OPERATOR,
    LOG,
    ODOMETRY[0],
    ODOMETRY[1],
    ODOMETRY[2],
    ODOMETRY[3],
    ODOMETRY[4],
];

/// Messages queued for the writer before new ones are dropped (about 3 s of a run).
const QUEUE: usize = 2048;
/// Target size of an MCAP chunk; chunks are also closed once a second.
const CHUNK_BYTES: u64 = 256 * 1024;

/// Where a run is recorded by default: `runs/<start time>.mcap`, start time in UTC as
/// `YYYYMMDDTHHMMSSZ` (sortable, no characters a file system dislikes).
pub fn default_path(prefix: &str) -> PathBuf {
    let secs = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    PathBuf::from("runs").join(format!("{prefix}{}.mcap", recording::file_stamp(secs)))
}

/// Nanoseconds since the Unix epoch: MCAP's log time.
fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos().min(u128::from(u64::MAX)) as u64)
}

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
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| {
                io::Error::new(e.kind(), format!("cannot create {}: {e}", dir.display()))
            })?;
        }
        let file = File::create(path).map_err(|e| {
            io::Error::new(e.kind(), format!("cannot create {}: {e}", path.display()))
        })?;
        let mut file = JsonMcap::new(BufWriter::new(file), library, &CHANNELS)?;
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
    file: &mut JsonMcap<BufWriter<File>>,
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

#[derive(Serialize)]
struct ControllerTick<'a> {
    time_us: u64,
    robot_time: u64,
    behaviour: BehaviourKind,
    stance: [bool; 4],
    phase: Option<untether_core::Real>,
    cycle: Option<u64>,
    fallen: bool,
    rejected: Option<&'a str>,
}

#[derive(Serialize)]
struct OperatorExchange<'a> {
    from: &'a str,
    request_id: u32,
    behaviour: Option<Behaviour>,
    refused: Option<Refusal>,
    reply: &'a Status,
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
    file: &mut JsonMcap<BufWriter<File>>,
    (at_ns, robot_time, poses): &Estimates,
) -> io::Result<()> {
    for (channel, pose) in ODOMETRY.iter().zip(poses) {
        let p = pose.translation.vector;
        let q = pose.rotation.quaternion();
        let message = PoseInFrame {
            timestamp: Time::from_micros(*robot_time),
            frame_id: WORLD_FRAME,
            pose: Pose::from_wxyz(
                [p.x, p.y, p.z].map(f64::from),
                [q.w, q.i, q.j, q.k].map(f64::from),
            ),
        };
        file.write(channel, *at_ns, &message)?;
    }
    Ok(())
}

fn write_entry(file: &mut JsonMcap<BufWriter<File>>, at: u64, entry: &Entry) -> io::Result<()> {
    match entry {
        Entry::State(s) => file.write(&STATE, at, s),
        Entry::Command(c) => file.write(&COMMAND, at, c),
        Entry::Controller {
            time_us,
            robot_time,
            report,
        } => {
            let rejected = report.rejected.map(|r| format!("{r:?}"));
            let tick = ControllerTick {
                time_us: *time_us,
                robot_time: *robot_time,
                behaviour: report.behaviour,
                stance: stance(report.gait.as_ref()),
                phase: report.gait.map(|g| g.phase),
                cycle: report.gait.map(|g| g.cycle),
                fallen: report.fallen,
                rejected: rejected.as_deref(),
            };
            file.write(&CONTROLLER, at, &tick)
        }
        Entry::Mocap(frame) => {
            file.write(&MOCAP, at, frame)?;
            let child = recording::mocap_frame(frame.body_id);
            file.write(
                &MOCAP_TRANSFORM,
                at,
                &FrameTransform::from_mocap(frame, &child),
            )
        }
        Entry::Operator {
            from,
            request,
            refused,
            reply,
        } => {
            let from = from.to_string();
            let (request_id, behaviour) = match request {
                Some(Message::Behaviour(b)) => (b.request_id, Some(b.behaviour)),
                Some(Message::StatusQuery(q)) => (q.request_id, None),
                _ => (0, None),
            };
            let exchange = OperatorExchange {
                from: &from,
                request_id,
                behaviour,
                refused: *refused,
                reply,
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
                message,
                name,
                file: source,
                line: *line,
            };
            file.write(&LOG, at, &log)
        }
    }
}

/// An MCAP file of JSON channels: the writing half that `untether` shares with its
/// tools (the HIL writes its own, for it may not import the shell).
pub struct JsonMcap<W: io::Write + io::Seek> {
    writer: mcap::Writer<W>,
    channels: BTreeMap<&'static str, (u16, u32)>,
    buffer: Vec<u8>,
    written: u64,
}

fn mcap_error(e: mcap::McapError) -> io::Error {
    match e {
        mcap::McapError::Io(e) => e,
        other => io::Error::other(other),
    }
}

impl<W: io::Write + io::Seek> JsonMcap<W> {
    /// Starts a file with these channels.
    pub fn new(out: W, library: &str, channels: &[Channel]) -> io::Result<Self> {
        let options = mcap::WriteOptions::new()
            .compression(None)
            .chunk_size(Some(CHUNK_BYTES))
            .emit_message_indexes(false)
            .profile("")
            .library(library);
        let mut writer = mcap::Writer::with_options(out, options).map_err(mcap_error)?;
        let mut ids = BTreeMap::new();
        for c in channels {
            let schema = writer
                .add_schema(
                    c.schema_name,
                    recording::SCHEMA_ENCODING,
                    c.schema.as_bytes(),
                )
                .map_err(mcap_error)?;
            let id = writer
                .add_channel(
                    schema,
                    c.topic,
                    recording::MESSAGE_ENCODING,
                    &BTreeMap::new(),
                )
                .map_err(mcap_error)?;
            ids.insert(c.topic, (id, 0));
        }
        Ok(JsonMcap {
            writer,
            channels: ids,
            buffer: Vec::with_capacity(1024),
            written: 0,
        })
    }

    /// Writes `message` as JSON on `channel` at log time `at_ns`.
    pub fn write<T: Serialize>(
        &mut self,
        channel: &Channel,
        at_ns: u64,
        message: &T,
    ) -> io::Result<()> {
        let Some((id, sequence)) = self.channels.get_mut(channel.topic) else {
            return Err(io::Error::other(format!(
                "{} is not a channel of this file",
                channel.topic
            )));
        };
        *sequence += 1;
        let header = mcap::records::MessageHeader {
            channel_id: *id,
            sequence: *sequence,
            log_time: at_ns,
            publish_time: at_ns,
        };
        self.buffer.clear();
        serde_json::to_writer(&mut self.buffer, message).map_err(io::Error::other)?;
        self.writer
            .write_to_known_channel(&header, &self.buffer)
            .map_err(mcap_error)?;
        self.written += 1;
        Ok(())
    }

    /// Closes the current chunk and flushes it to the file.
    pub fn flush(&mut self) -> io::Result<()> {
        self.writer.flush().map_err(mcap_error)
    }

    /// Writes the summary and footer; returns the messages written.
    pub fn finish(&mut self) -> io::Result<u64> {
        self.writer.finish().map_err(mcap_error)?;
        Ok(self.written)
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
                behaviour: BehaviourKind::Stand,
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
        assert_eq!(recorded.messages, CHANNELS.len() as u64, "{recorded:?}");
        assert_eq!(recorded.dropped, 0);

        let bytes = std::fs::read(&path).unwrap();
        let mut seen = BTreeMap::new();
        for message in mcap::MessageStream::new(&bytes).unwrap() {
            let message = message.unwrap();
            let schema = message.channel.schema.as_ref().unwrap();
            assert_eq!(schema.encoding, "jsonschema");
            assert_eq!(message.channel.message_encoding, "json");
            let channel = CHANNELS
                .iter()
                .find(|c| c.topic == message.channel.topic)
                .unwrap();
            assert_eq!(schema.name, channel.schema_name);
            let value: serde_json::Value = serde_json::from_slice(&message.data).unwrap();
            assert!(value.is_object(), "{}", channel.topic);
            *seen.entry(message.channel.topic.clone()).or_insert(0) += 1;
            if channel.topic == STATE.topic {
                let back: State = serde_json::from_slice(&message.data).unwrap();
                assert_eq!(back, state);
            }
        }
        for c in CHANNELS {
            assert_eq!(seen.get(c.topic), Some(&1), "{}", c.topic);
        }
        std::fs::remove_dir_all(dir).unwrap();
    }
}
