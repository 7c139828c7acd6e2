//! A short excerpt of a recorded run, as fixed-size binary records that every target
//! can replay through the estimators without allocating: the self-test's
//! cross-target check that the same log gives the same numbers everywhere.
//!
//! Layout, little-endian (`untether odometry excerpt` writes it from a recording):
//!
//! | bytes | field |
//! |---|---|
//! | 4 | magic `UOE2` |
//! | 3 × f32 | start position, m (the estimators start here) |
//! | 4 × f32 | start orientation, quaternion `[w, x, y, z]` |
//!
//! then [`RECORD_BYTES`]-byte records, one per robot state:
//!
//! | bytes | field |
//! |---|---|
//! | u64 | `robot_time`, µs |
//! | 12 × f32 | joint angles, rad |
//! | 4 × f32 | attitude filter orientation `[w, x, y, z]` |
//! | 3 × f32 | gyro, rad/s |
//! | 3 × f32 | accelerometer, m/s² |
//! | 4 × f32 | foot forces, N |
//! | u8 | stance set, bit `i` for leg `i` |
//! | u8 | 1 if the command follows (0: none recorded; its 144 bytes are zero) |
//! | 12 × f32 | the PD targets of the command the robot executed, rad |
//! | 12 × 2 × f32 | its gains, `kp` (N·m/rad) then `kd` (N·m·s/rad) of each joint |

use super::{ESTIMATORS, Estimators, FusedParams, feed, from_wxyz};
use crate::kinematics::RobotGeometry;
use crate::protocol::{Command, Faults, JOINTS, LEGS, PdGains, State};
use crate::{Isometry3, Real, Vector3};

/// The excerpt's first four bytes.
pub const MAGIC: [u8; 4] = *b"UOE2";
/// Bytes before the first record.
pub const HEADER_BYTES: usize = 4 + 7 * 4;
/// Bytes of one record.
pub const RECORD_BYTES: usize = 8 + (12 + 4 + 3 + 3 + 4) * 4 + 2 + (12 + 24) * 4;

/// Two seconds of the thesis's crawl on the HIL (flat floor, default sensor errors,
/// seed 1): 200 states with their stance sets and commands, cut from a recording
/// by `untether odometry excerpt` (docs/odometry.md says how).
pub const WALK: &[u8] = include_bytes!("walk.uoe");

/// One state of an excerpt.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Record {
    /// The robot state (the fields the estimators read; the rest zero).
    pub state: State,
    /// The stance set the controller used.
    pub stance: [bool; LEGS],
    /// The command the robot executed (its targets and gains; sequence and time
    /// zero), if recorded.
    pub command: Option<Command>,
}

/// Why bytes are not an excerpt.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExcerptError {
    /// The first four bytes are not [`MAGIC`].
    Magic,
    /// The records do not fill the bytes after the header exactly.
    Length {
        /// Bytes given.
        bytes: usize,
    },
}

impl core::fmt::Display for ExcerptError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ExcerptError::Magic => write!(f, "not an odometry excerpt (no UOE2 magic)"),
            ExcerptError::Length { bytes } => write!(
                f,
                "{bytes} bytes is not a {HEADER_BYTES}-byte header and whole {RECORD_BYTES}-byte records"
            ),
        }
    }
}

/// A parsed excerpt, borrowing its bytes.
#[derive(Clone, Copy, Debug)]
pub struct Excerpt<'a> {
    bytes: &'a [u8],
}

fn f32_at(bytes: &[u8], at: usize) -> f32 {
    f32::from_le_bytes([bytes[at], bytes[at + 1], bytes[at + 2], bytes[at + 3]])
}

fn f32s<const N: usize>(bytes: &[u8], at: usize) -> [f32; N] {
    core::array::from_fn(|i| f32_at(bytes, at + 4 * i))
}

fn put_f32s(out: &mut [u8], at: usize, values: &[f32]) {
    for (i, v) in values.iter().enumerate() {
        out[at + 4 * i..at + 4 * i + 4].copy_from_slice(&v.to_le_bytes());
    }
}

impl<'a> Excerpt<'a> {
    /// Checks the magic and the length.
    pub fn parse(bytes: &'a [u8]) -> Result<Self, ExcerptError> {
        if bytes.len() < HEADER_BYTES || bytes[..4] != MAGIC {
            return Err(ExcerptError::Magic);
        }
        if !(bytes.len() - HEADER_BYTES).is_multiple_of(RECORD_BYTES) {
            return Err(ExcerptError::Length { bytes: bytes.len() });
        }
        Ok(Excerpt { bytes })
    }

    /// The pose the estimators start at.
    pub fn start(&self) -> Isometry3 {
        let p: [f32; 3] = f32s(self.bytes, 4);
        let q: [f32; 4] = f32s(self.bytes, 16);
        Isometry3::from_parts(
            Vector3::new(p[0] as Real, p[1] as Real, p[2] as Real).into(),
            from_wxyz(q),
        )
    }

    /// Records in it.
    pub fn len(&self) -> usize {
        (self.bytes.len() - HEADER_BYTES) / RECORD_BYTES
    }

    /// True if it holds no record.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Its records in order.
    pub fn records(&self) -> impl Iterator<Item = Record> + 'a {
        self.bytes[HEADER_BYTES..]
            .chunks_exact(RECORD_BYTES)
            .map(decode)
    }
}

/// The header of an excerpt starting at `start`.
pub fn header(start: &Isometry3) -> [u8; HEADER_BYTES] {
    let mut out = [0u8; HEADER_BYTES];
    out[..4].copy_from_slice(&MAGIC);
    let p = start.translation.vector;
    let q = start.rotation.quaternion();
    put_f32s(&mut out, 4, &[p.x as f32, p.y as f32, p.z as f32]);
    put_f32s(
        &mut out,
        16,
        &[q.w as f32, q.i as f32, q.j as f32, q.k as f32],
    );
    out
}

/// One record's bytes.
pub fn encode(record: &Record) -> [u8; RECORD_BYTES] {
    let mut out = [0u8; RECORD_BYTES];
    let s = &record.state;
    out[..8].copy_from_slice(&s.robot_time.to_le_bytes());
    put_f32s(&mut out, 8, &s.joint_angles);
    put_f32s(&mut out, 56, &s.orientation);
    put_f32s(&mut out, 72, &s.angular_rate);
    put_f32s(&mut out, 84, &s.linear_acceleration);
    put_f32s(&mut out, 96, &s.foot_forces);
    out[112] = (0..LEGS).fold(0, |bits, i| bits | (u8::from(record.stance[i]) << i));
    if let Some(command) = &record.command {
        out[113] = 1;
        put_f32s(&mut out, 114, &command.targets);
        let gains: [f32; 2 * JOINTS] = core::array::from_fn(|k| {
            let g = command.gains[k / 2];
            if k % 2 == 0 { g.kp } else { g.kd }
        });
        put_f32s(&mut out, 162, &gains);
    }
    out
}

fn decode(bytes: &[u8]) -> Record {
    let mut time = [0u8; 8];
    time.copy_from_slice(&bytes[..8]);
    let state = State {
        robot_time: u64::from_le_bytes(time),
        sequence: 0,
        command_echo: 0,
        joint_angles: f32s(bytes, 8),
        orientation: f32s(bytes, 56),
        angular_rate: f32s(bytes, 72),
        linear_acceleration: f32s(bytes, 84),
        foot_forces: f32s(bytes, 96),
        ir_range: None,
        battery_voltage: 0.0,
        faults: Faults::NONE,
    };
    Record {
        state,
        stance: core::array::from_fn(|i| bytes[112] & (1 << i) != 0),
        command: (bytes[113] == 1).then(|| {
            let gains: [f32; 2 * JOINTS] = f32s(bytes, 162);
            Command {
                sequence: 0,
                sent_at: 0,
                targets: f32s(bytes, 114),
                gains: core::array::from_fn(|j| PdGains {
                    kp: gains[2 * j],
                    kd: gains[2 * j + 1],
                }),
            }
        }),
    }
}

/// The pose the estimator named `name` (of [`ESTIMATORS`]) ends at after the
/// excerpt, starting at its start; `None` for an unknown name.
pub fn final_pose(excerpt: &Excerpt<'_>, geometry: RobotGeometry, name: &str) -> Option<Isometry3> {
    let which = ESTIMATORS.iter().position(|n| *n == name)?;
    let mut estimators = Estimators::new(geometry, excerpt.start(), FusedParams::LITTLEDOG);
    let model = estimators.each().into_iter().nth(which)?;
    for record in excerpt.records() {
        feed(model, &record.state, record.stance, record.command.as_ref());
    }
    Some(model.pose())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::LITTLEDOG;

    #[test]
    fn a_record_survives_its_bytes() {
        let record = Record {
            state: State {
                robot_time: 1_234_567,
                sequence: 0,
                command_echo: 0,
                joint_angles: core::array::from_fn(|i| i as f32 * 0.1 - 0.5),
                orientation: [0.9, 0.1, -0.2, 0.3],
                angular_rate: [0.01, -0.02, 0.03],
                linear_acceleration: [0.1, 0.2, 9.8],
                foot_forces: [1.0, 2.0, 3.0, -0.5],
                ir_range: None,
                battery_voltage: 0.0,
                faults: Faults::NONE,
            },
            stance: [true, false, true, true],
            command: Some(Command {
                sequence: 0,
                sent_at: 0,
                targets: core::array::from_fn(|i| i as f32 * -0.05),
                gains: core::array::from_fn(|i| PdGains {
                    kp: 20.0 + i as f32,
                    kd: 0.1 * i as f32,
                }),
            }),
        };
        let start = Isometry3::translation(0.0, 0.0, 0.15);
        let mut bytes = [0u8; HEADER_BYTES + RECORD_BYTES];
        bytes[..HEADER_BYTES].copy_from_slice(&header(&start));
        bytes[HEADER_BYTES..].copy_from_slice(&encode(&record));
        let excerpt = Excerpt::parse(&bytes).unwrap();
        assert_eq!(excerpt.len(), 1);
        assert_eq!(excerpt.records().next(), Some(record));
        assert!((excerpt.start().translation.vector.z - 0.15).abs() < 1e-7);
        assert_eq!(
            Excerpt::parse(&bytes[..bytes.len() - 1]).unwrap_err(),
            ExcerptError::Length {
                bytes: bytes.len() - 1
            }
        );
        assert_eq!(Excerpt::parse(b"UOE1").unwrap_err(), ExcerptError::Magic);
    }

    /// The embedded walk: every estimator moves the body forward, a few centimetres
    /// in two seconds of crawl, and an unknown name is refused.
    #[test]
    fn every_estimator_walks_the_embedded_excerpt_forward() {
        let excerpt = Excerpt::parse(WALK).unwrap();
        assert_eq!(excerpt.len(), 200);
        let start = excerpt.start();
        for name in ESTIMATORS {
            let end = final_pose(&excerpt, LITTLEDOG, name).unwrap();
            let moved = start.inverse() * end;
            let ahead = moved.translation.vector.x;
            assert!(ahead > 0.03 && ahead < 0.15, "{name}: {ahead}");
        }
        assert!(final_pose(&excerpt, LITTLEDOG, "mocap").is_none());
    }
}
