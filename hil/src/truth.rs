//! The ground-truth log every HIL run writes: one CSV row per 10 ms tick with what
//! the robot link never carries (the body's true pose and velocity, true contacts,
//! true foot slip), beside the robot's own clock so that a run's recorded states can
//! be matched to it. docs/truth-log.md documents the columns. The MCAP recording
//! ([`crate::record`]) holds the same truth; this is its plain export, written when
//! asked for with `--truth`; `untether_recording::truth_log` reads it back.

use std::io::{self, Write};

use crate::record::Recorder;
use crate::sim::Tick;

pub use untether_recording::truth_log::HEADER;

/// Writes truth rows to any writer.
pub struct TruthLog<W: Write> {
    out: W,
    rows: u64,
}

impl<W: Write> TruthLog<W> {
    /// A log that writes the header to `out` first.
    pub fn new(mut out: W) -> io::Result<Self> {
        writeln!(out, "{HEADER}")?;
        Ok(TruthLog { out, rows: 0 })
    }

    /// Appends the tick's row; flushes every 100 rows (once a second).
    pub fn write(&mut self, tick: &Tick) -> io::Result<()> {
        let t = &tick.truth;
        let p = t.body.translation.vector;
        let q = t.body.rotation.quaternion();
        let (v, w) = (t.linear_velocity, t.angular_velocity);
        let mut row = format!(
            "{},{},{},{:.6},{:.6},{:.6},{:.7},{:.7},{:.7},{:.7},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5}",
            t.time_us,
            tick.state.robot_time,
            tick.state.sequence,
            p.x,
            p.y,
            p.z,
            q.w,
            q.i,
            q.j,
            q.k,
            v.x,
            v.y,
            v.z,
            w.x,
            w.y,
            w.z
        );
        for f in &t.feet {
            row.push_str(if f.in_contact { ",1" } else { ",0" });
        }
        for f in &t.feet {
            row.push_str(&format!(
                ",{:.6},{:.6},{:.6}",
                f.center.x, f.center.y, f.center.z
            ));
        }
        for f in &t.feet {
            let slip = if f.in_contact {
                f.contact_velocity.xy().norm()
            } else {
                0.0
            };
            row.push_str(&format!(",{slip:.5}"));
        }
        row.push_str(&format!(",{}", tick.state.faults.0));
        writeln!(self.out, "{row}")?;
        self.rows += 1;
        if self.rows.is_multiple_of(100) {
            self.out.flush()?;
        }
        Ok(())
    }

    /// The writer, flushed or not.
    pub fn into_inner(self) -> W {
        self.out
    }

    /// Flushes what is buffered.
    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }
}

impl<W: Write> Recorder for TruthLog<W> {
    fn command(&mut self, _: u64, _: &untether_core::protocol::Command) -> io::Result<()> {
        Ok(())
    }

    fn tick(&mut self, tick: &Tick) -> io::Result<()> {
        self.write(tick)
    }

    fn finish(&mut self) -> io::Result<()> {
        self.flush()
    }
}
