//! The ground-truth log every HIL run writes: one CSV row per 10 ms tick with what
//! the robot link never carries (the body's true pose and velocity, true contacts,
//! true foot slip), beside the robot's own clock so that a run's recorded states can
//! be matched to it. docs/truth-log.md documents the columns. The MCAP recording
//! ([`crate::record`]) holds the same truth; this is its plain export, written when
//! asked for with `--truth`.

use std::io::{self, Write};

use crate::record::Recorder;
use crate::sim::Tick;

/// The header row.
pub const HEADER: &str = "time_us,robot_time_us,state_sequence,x,y,z,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz,\
contact_fl,contact_fr,contact_hl,contact_hr,\
foot_fl_x,foot_fl_y,foot_fl_z,foot_fr_x,foot_fr_y,foot_fr_z,\
foot_hl_x,foot_hl_y,foot_hl_z,foot_hr_x,foot_hr_y,foot_hr_z,\
slip_fl,slip_fr,slip_hl,slip_hr,faults";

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

/// One row of a truth log, as read back.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TruthRow {
    /// Simulated time, s.
    pub time: f64,
    /// Body position, m.
    pub position: [f64; 3],
    /// Body yaw, rad.
    pub yaw: f64,
    /// Body tilt from vertical, rad.
    pub tilt: f64,
    /// The state's fault bits.
    pub faults: u32,
}

/// Reads a truth log (complete rows only: the HIL may be writing it still).
pub fn read(path: &std::path::Path) -> Vec<TruthRow> {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let columns = HEADER.split(',').count();
    text.lines()
        .skip(1)
        .filter_map(|line| {
            let v: Vec<&str> = line.split(',').collect();
            if v.len() != columns {
                return None;
            }
            let f = |i: usize| v[i].parse::<f64>().ok();
            let (qw, qx, qy, qz) = (f(6)?, f(7)?, f(8)?, f(9)?);
            let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                qw, qx, qy, qz,
            ));
            Some(TruthRow {
                time: f(0)? * 1e-6,
                position: [f(3)?, f(4)?, f(5)?],
                yaw: q.euler_angles().2,
                tilt: (q * nalgebra::Vector3::z()).z.clamp(-1.0, 1.0).acos(),
                faults: v[columns - 1].parse().ok()?,
            })
        })
        .collect()
}

/// Heading change along rows, unwrapped, degrees.
pub fn heading_change(rows: &[TruthRow]) -> f64 {
    rows.windows(2)
        .map(|w| {
            let d = w[1].yaw - w[0].yaw + std::f64::consts::PI;
            d.rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
        })
        .sum::<f64>()
        .to_degrees()
}
