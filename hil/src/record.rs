//! What a HIL run leaves behind: its MCAP recording (docs/recording.md), with the
//! ground truth the robot link never carries, and optionally the plain CSV truth log
//! ([`crate::truth`]). Both are [`Recorder`]s the server feeds every tick.
//!
//! The HIL writes its MCAP file itself (it may not import the onboard shell); the
//! channels it shares with `untether`'s recordings (states, commands, motion
//! capture) come from `untether_core::recording`, one definition for both.

use std::collections::BTreeMap;
use std::io::{self, Seek, Write};
use std::time::{SystemTime, UNIX_EPOCH};

use serde::Serialize;
use untether_core::protocol::Command;
use untether_core::recording::{
    self, COMMAND, Channel, FrameTransform, MOCAP, MOCAP_TRANSFORM, POSE_IN_FRAME_SCHEMA, Pose,
    PoseInFrame, STATE, Time,
};

use crate::sim::Tick;

/// What the server hands every record it writes.
pub trait Recorder {
    /// A command the robot accepted, at simulated time `time_us`.
    fn command(&mut self, time_us: u64, command: &Command) -> io::Result<()>;
    /// A simulated tick: its state, motion-capture frames and truth.
    fn tick(&mut self, tick: &Tick) -> io::Result<()>;
    /// Writes what is buffered and closes the record.
    fn finish(&mut self) -> io::Result<()>;
}

/// The true body pose, for Foxglove's 3-D panel.
pub const TRUTH_POSE: Channel = Channel {
    topic: "/truth/pose",
    schema_name: "foxglove.PoseInFrame",
    schema: POSE_IN_FRAME_SCHEMA,
};

/// The ground truth of each tick.
pub const TRUTH: Channel = Channel {
    topic: "/truth",
    schema_name: "untether_hil.Truth",
    schema: r#"{"title":"untether_hil.Truth","description":"The HIL's ground truth at the end of a 10 ms tick: what the robot link never carries. World frame: x ahead at start, z up.","type":"object","properties":{"time_us":{"type":"integer","description":"simulated time, us"},"robot_time":{"type":"integer","description":"robot_time of this tick's state, us"},"state_sequence":{"type":"integer","description":"sequence of this tick's state"},"position":{"type":"array","items":{"type":"number"},"minItems":3,"maxItems":3,"description":"body centre, m"},"orientation":{"type":"array","items":{"type":"number"},"minItems":4,"maxItems":4,"description":"quaternion w x y z, body to world"},"linear_velocity":{"type":"array","items":{"type":"number"},"minItems":3,"maxItems":3,"description":"m/s"},"angular_velocity":{"type":"array","items":{"type":"number"},"minItems":3,"maxItems":3,"description":"world frame, rad/s"},"joint_angles":{"type":"array","items":{"type":"number"},"minItems":12,"maxItems":12,"description":"true joint angles, rad"},"feet":{"type":"array","minItems":4,"maxItems":4,"description":"FL FR HL HR","items":{"type":"object","properties":{"contact":{"type":"boolean"},"center":{"type":"array","items":{"type":"number"},"minItems":3,"maxItems":3,"description":"foot sphere centre, m"},"slip":{"type":"number","description":"horizontal speed of the contact point while in contact, m/s"}},"required":["contact","center","slip"]}},"faults":{"type":"integer","description":"fault bits of this tick's state"}},"required":["time_us","robot_time","state_sequence","position","orientation","linear_velocity","angular_velocity","joint_angles","feet","faults"]}"#,
};

/// Every channel a HIL recording holds.
pub const CHANNELS: [Channel; 6] = [STATE, COMMAND, MOCAP, MOCAP_TRANSFORM, TRUTH_POSE, TRUTH];

#[derive(Serialize)]
struct FootView {
    contact: bool,
    center: [f64; 3],
    slip: f64,
}

#[derive(Serialize)]
struct TruthView {
    time_us: u64,
    robot_time: u64,
    state_sequence: u32,
    position: [f64; 3],
    orientation: [f64; 4],
    linear_velocity: [f64; 3],
    angular_velocity: [f64; 3],
    joint_angles: [f64; 12],
    feet: [FootView; 4],
    faults: u32,
}

/// The MCAP recording of a HIL run. Log times are the wall clock (Unix ns) when a
/// message was written, as in `untether`'s recordings, so the two files of a run
/// line up; the truth carries the simulated time.
pub struct McapLog<W: Write + Seek> {
    writer: mcap::Writer<W>,
    ids: BTreeMap<&'static str, u16>,
    sequence: u32,
    buffer: Vec<u8>,
    last_flush_us: u64,
}

fn mcap_error(e: mcap::McapError) -> io::Error {
    match e {
        mcap::McapError::Io(e) => e,
        other => io::Error::other(other),
    }
}

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos().min(u128::from(u64::MAX)) as u64)
}

impl<W: Write + Seek> McapLog<W> {
    /// Starts a recording on `out`.
    pub fn new(out: W) -> io::Result<Self> {
        let options = mcap::WriteOptions::new()
            .compression(None)
            .chunk_size(Some(256 * 1024))
            .profile("")
            .library(concat!("untether-hil ", env!("CARGO_PKG_VERSION")));
        let mut writer = mcap::Writer::with_options(out, options).map_err(mcap_error)?;
        let mut ids = BTreeMap::new();
        for c in CHANNELS {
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
            ids.insert(c.topic, id);
        }
        Ok(McapLog {
            writer,
            ids,
            sequence: 0,
            buffer: Vec::with_capacity(2048),
            last_flush_us: 0,
        })
    }

    fn put<T: Serialize>(&mut self, channel: &Channel, message: &T) -> io::Result<()> {
        let channel_id = self.ids[channel.topic];
        self.sequence += 1;
        let at = now_ns();
        self.buffer.clear();
        serde_json::to_writer(&mut self.buffer, message).map_err(io::Error::other)?;
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time: at,
            publish_time: at,
        };
        self.writer
            .write_to_known_channel(&header, &self.buffer)
            .map_err(mcap_error)
    }
}

impl<W: Write + Seek> Recorder for McapLog<W> {
    fn command(&mut self, _time_us: u64, command: &Command) -> io::Result<()> {
        self.put(&COMMAND, command)
    }

    fn tick(&mut self, tick: &Tick) -> io::Result<()> {
        let t = &tick.truth;
        self.put(&STATE, &tick.state)?;
        for frame in &tick.mocap {
            self.put(&MOCAP, frame)?;
            let child = recording::mocap_frame(frame.body_id);
            self.put(&MOCAP_TRANSFORM, &FrameTransform::from_mocap(frame, &child))?;
        }
        let p = t.body.translation.vector;
        let q = t.body.rotation.quaternion();
        let pose = PoseInFrame {
            timestamp: Time::from_micros(t.time_us),
            frame_id: recording::WORLD_FRAME,
            pose: Pose::from_wxyz([p.x, p.y, p.z], [q.w, q.i, q.j, q.k]),
        };
        self.put(&TRUTH_POSE, &pose)?;
        let view = TruthView {
            time_us: t.time_us,
            robot_time: tick.state.robot_time,
            state_sequence: tick.state.sequence,
            position: [p.x, p.y, p.z],
            orientation: [q.w, q.i, q.j, q.k],
            linear_velocity: t.linear_velocity.into(),
            angular_velocity: t.angular_velocity.into(),
            joint_angles: t.joint_angles,
            feet: t.feet.map(|f| FootView {
                contact: f.in_contact,
                center: f.center.into(),
                slip: if f.in_contact {
                    f.contact_velocity.xy().norm()
                } else {
                    0.0
                },
            }),
            faults: tick.state.faults.0,
        };
        self.put(&TRUTH, &view)?;
        // Close a chunk each simulated second: a killed HIL keeps all but the last.
        if t.time_us >= self.last_flush_us + 1_000_000 {
            self.last_flush_us = t.time_us;
            self.writer.flush().map_err(mcap_error)?;
        }
        Ok(())
    }

    fn finish(&mut self) -> io::Result<()> {
        self.writer.finish().map_err(mcap_error)?;
        Ok(())
    }
}
