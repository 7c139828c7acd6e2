//! What a HIL run leaves behind: its MCAP recording (docs/recording.md), with the
//! ground truth the robot link never carries, and optionally the plain CSV truth log
//! ([`crate::truth`]). Both are [`Recorder`]s the server feeds every tick.
//!
//! Its channels, their messages and the writer are `untether-recording`'s, the same
//! definitions `untether` records with (the HIL may not import the onboard shell).

use std::io::{self, Seek, Write};

use untether_core::protocol::Command;
use untether_recording::channels::{
    COMMAND, HIL, MOCAP, MOCAP_TRANSFORM, STATE, TRUTH, TRUTH_CAMERA, TRUTH_COURSE, TRUTH_POSE,
};
use untether_recording::foxglove::{FrameTransform, Pose, PoseInFrame};
use untether_recording::messages::{CameraTruth, Course, FootTruth, Truth};
use untether_recording::{McapWriter, now_ns};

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

/// The MCAP recording of a HIL run ([`HIL`]'s channels). Log times are those of
/// `untether`'s recordings, so the two files of a run line up: the wall clock (Unix
/// ns) when a message was written; or in lock-step, the robot's clock (ns) at the
/// newest state, so a lock-step run records the same times every run. The truth
/// carries the simulated time.
pub struct McapLog<W: Write + Seek> {
    file: McapWriter<W>,
    last_flush_us: u64,
    /// Log times from the robot's clock, the newest state's (µs), if `Some`.
    robot_us: Option<u64>,
}

impl<W: Write + Seek> McapLog<W> {
    /// Starts a recording on `out`, its log times the wall's.
    pub fn new(out: W) -> io::Result<Self> {
        let library = concat!("untether-hil ", env!("CARGO_PKG_VERSION"));
        Ok(McapLog {
            file: McapWriter::new(out, library, &HIL)?,
            last_flush_us: 0,
            robot_us: None,
        })
    }

    /// Its log times from the robot's clock instead (a lock-step run).
    pub fn on_robot_clock(mut self) -> Self {
        self.robot_us = Some(0);
        self
    }

    /// Records the course painted on the ground (before the first tick).
    pub fn course(&mut self, course: &Course) -> io::Result<()> {
        self.file.write(&TRUTH_COURSE, self.now_ns(), course)
    }

    fn now_ns(&self) -> u64 {
        self.robot_us
            .map_or_else(now_ns, |us| us.saturating_mul(1000))
    }
}

impl<W: Write + Seek> Recorder for McapLog<W> {
    fn command(&mut self, _time_us: u64, command: &Command) -> io::Result<()> {
        self.file.write(&COMMAND, self.now_ns(), command)
    }

    fn tick(&mut self, tick: &Tick) -> io::Result<()> {
        let t = &tick.truth;
        if let Some(us) = &mut self.robot_us {
            *us = tick.state.robot_time;
        }
        let at = self.now_ns();
        self.file.write(&STATE, at, &tick.state)?;
        for frame in &tick.mocap {
            self.file.write(&MOCAP, at, frame)?;
            self.file
                .write(&MOCAP_TRANSFORM, at, &FrameTransform::from_mocap(frame))?;
        }
        let p = t.body.translation.vector;
        let q = t.body.rotation.quaternion();
        let pose = Pose::from_wxyz([p.x, p.y, p.z], [q.w, q.i, q.j, q.k]);
        self.file
            .write(&TRUTH_POSE, at, &PoseInFrame::in_world(t.time_us, pose))?;
        let truth = Truth {
            time_us: t.time_us,
            robot_time: tick.state.robot_time,
            state_sequence: tick.state.sequence,
            position: [p.x, p.y, p.z],
            orientation: [q.w, q.i, q.j, q.k],
            linear_velocity: t.linear_velocity.into(),
            angular_velocity: t.angular_velocity.into(),
            joint_angles: t.joint_angles,
            feet: t.feet.map(|f| FootTruth {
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
        self.file.write(&TRUTH, at, &truth)?;
        for c in &tick.camera {
            let p = c.camera.translation.vector;
            let q = c.camera.rotation.quaternion();
            let exposure = CameraTruth {
                sequence: c.sequence,
                exposure_us: c.exposure_us,
                // The state's robot clock runs with simulated time.
                exposure_robot_time: tick.state.robot_time - (t.time_us - c.exposure_us),
                position: [p.x, p.y, p.z],
                orientation: [q.w, q.i, q.j, q.k],
                delivered_us: c.delivered_us,
                replaced_by: c.replaced_by,
            };
            self.file.write(&TRUTH_CAMERA, at, &exposure)?;
        }
        // Close a chunk each simulated second: a killed HIL keeps all but the last.
        if t.time_us >= self.last_flush_us + 1_000_000 {
            self.last_flush_us = t.time_us;
            self.file.flush()?;
        }
        Ok(())
    }

    fn finish(&mut self) -> io::Result<()> {
        self.file.finish().map(drop)
    }
}
