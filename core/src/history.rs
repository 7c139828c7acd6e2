//! A fixed-capacity ring buffer of timestamped samples, looked up and interpolated at
//! any time inside it.
//!
//! The camera's frames and the motion-capture poses arrive with their own latencies;
//! pairing each with the robot state at its corrected time needs the states of the
//! last second or so at hand. [`History`] keeps the newest `N` samples (the oldest
//! drop out), and [`History::at`] answers with the sample interpolated at a time, or
//! with a [`HistoryError`] that says on which side of the buffer the time fell.
//! Orientation is interpolated by slerp ([`slerp`]), everything else linearly.

use heapless::Deque;

use crate::protocol::State;
use crate::time::Instant;
use crate::{Real, math};

/// A sample that can be interpolated between two neighbours.
pub trait Interpolate: Copy {
    /// The sample `fraction` of the way from `self` (0) to `later` (1).
    fn interpolate(&self, later: &Self, fraction: Real) -> Self;
}

/// Why [`History`] has no sample for a time.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum HistoryError {
    /// Nothing has been recorded.
    Empty,
    /// The time is before the oldest sample kept.
    BeforeOldest {
        /// The oldest sample's time.
        oldest: Instant,
    },
    /// The time is after the newest sample.
    AfterNewest {
        /// The newest sample's time.
        newest: Instant,
    },
    /// [`History::push`] got a time not after the newest sample's.
    NotIncreasing {
        /// The newest sample's time.
        newest: Instant,
    },
}

impl core::fmt::Display for HistoryError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            HistoryError::Empty => write!(f, "no pose yet"),
            HistoryError::BeforeOldest { oldest } => {
                write!(f, "before the oldest pose kept ({} µs)", oldest.micros())
            }
            HistoryError::AfterNewest { newest } => {
                write!(f, "after the newest pose ({} µs)", newest.micros())
            }
            HistoryError::NotIncreasing { newest } => {
                write!(f, "not after the newest pose ({} µs)", newest.micros())
            }
        }
    }
}

/// The newest `N` samples of type `T`, in time order.
#[derive(Clone, Debug)]
pub struct History<T, const N: usize> {
    samples: Deque<(Instant, T), N>,
}

impl<T: Interpolate, const N: usize> Default for History<T, N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: Interpolate, const N: usize> History<T, N> {
    /// An empty history.
    pub const fn new() -> Self {
        History {
            samples: Deque::new(),
        }
    }

    /// Records a sample; times must increase. When full, the oldest sample drops out.
    pub fn push(&mut self, time: Instant, sample: T) -> Result<(), HistoryError> {
        if let Some(&(newest, _)) = self.samples.back()
            && time <= newest
        {
            return Err(HistoryError::NotIncreasing { newest });
        }
        if self.samples.is_full() {
            self.samples.pop_front();
        }
        // Cannot fail: there is room now (or N is 0, and then nothing is kept).
        let _ = self.samples.push_back((time, sample));
        Ok(())
    }

    /// Samples kept.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// True if nothing is kept.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// The oldest sample and its time.
    pub fn oldest(&self) -> Option<(Instant, T)> {
        self.samples.front().copied()
    }

    /// The newest sample and its time.
    pub fn newest(&self) -> Option<(Instant, T)> {
        self.samples.back().copied()
    }

    /// Forgets every sample.
    pub fn clear(&mut self) {
        self.samples.clear();
    }

    /// The samples, oldest first.
    pub fn iter(&self) -> impl Iterator<Item = &(Instant, T)> {
        self.samples.iter()
    }

    /// The sample at `time`: recorded there, or interpolated between its neighbours.
    pub fn at(&self, time: Instant) -> Result<T, HistoryError> {
        let (first, last) = match (self.samples.front(), self.samples.back()) {
            (Some(f), Some(l)) => (f, l),
            _ => return Err(HistoryError::Empty),
        };
        if time < first.0 {
            return Err(HistoryError::BeforeOldest { oldest: first.0 });
        }
        if time > last.0 {
            return Err(HistoryError::AfterNewest { newest: last.0 });
        }
        // The first sample at or after `time`; exists since time <= last.
        let after = self.partition_point(time);
        let Some(&(t1, ref s1)) = self.samples.get(after) else {
            return Err(HistoryError::AfterNewest { newest: last.0 });
        };
        if t1 == time || after == 0 {
            return Ok(*s1);
        }
        let Some(&(t0, ref s0)) = self.samples.get(after - 1) else {
            return Ok(*s1);
        };
        let fraction = (time - t0).secs() / (t1 - t0).secs();
        Ok(s0.interpolate(s1, fraction))
    }

    /// The index of the first sample whose time is at or after `time`.
    fn partition_point(&self, time: Instant) -> usize {
        let (mut low, mut high) = (0, self.samples.len());
        while low < high {
            let mid = low + (high - low) / 2;
            match self.samples.get(mid) {
                Some(&(t, _)) if t < time => low = mid + 1,
                _ => high = mid,
            }
        }
        low
    }
}

impl Interpolate for crate::Isometry3 {
    /// Position linearly, orientation by slerp.
    fn interpolate(&self, later: &Self, fraction: Real) -> Self {
        self.lerp_slerp(later, fraction)
    }
}

impl Interpolate for Real {
    fn interpolate(&self, later: &Self, fraction: Real) -> Self {
        self + (later - self) * fraction
    }
}

fn lerp32(a: f32, b: f32, fraction: Real) -> f32 {
    (a as Real + (b as Real - a as Real) * fraction) as f32
}

fn lerp_array<const K: usize>(a: &[f32; K], b: &[f32; K], fraction: Real) -> [f32; K] {
    core::array::from_fn(|i| lerp32(a[i], b[i], fraction))
}

/// Spherical linear interpolation of quaternions `[w, x, y, z]` along the shorter
/// arc. Inputs need not be normalised; the result is. A zero quaternion (no
/// orientation) gives the other input, or zero if both are.
pub fn slerp(a: [f32; 4], b: [f32; 4], fraction: Real) -> [f32; 4] {
    let to_real = |q: [f32; 4]| q.map(|v| v as Real);
    let norm = |q: &[Real; 4]| math::sqrt(q.iter().map(|v| v * v).sum());
    let (qa, qb) = (to_real(a), to_real(b));
    let (na, nb) = (norm(&qa), norm(&qb));
    let usable = |n: Real| n.is_finite() && n > 0.0;
    if !usable(na) || !usable(nb) {
        return if usable(na) { a } else { b };
    }
    let qa = qa.map(|v| v / na);
    let mut qb = qb.map(|v| v / nb);
    let mut dot: Real = qa.iter().zip(&qb).map(|(x, y)| x * y).sum();
    if dot < 0.0 {
        qb = qb.map(|v| -v);
        dot = -dot;
    }
    let (wa, wb) = if dot > 0.9995 {
        // Nearly equal: linear interpolation is exact to rounding, and stable.
        (1.0 - fraction, fraction)
    } else {
        let angle = math::acos(dot.min(1.0));
        let s = math::sin(angle);
        (
            math::sin((1.0 - fraction) * angle) / s,
            math::sin(fraction * angle) / s,
        )
    };
    let q: [Real; 4] = core::array::from_fn(|i| wa * qa[i] + wb * qb[i]);
    let n = norm(&q);
    q.map(|v| (v / n) as f32)
}

/// An orientation as the wire carries it, quaternion `[w, x, y, z]`; interpolates
/// by [`slerp`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Orientation(pub [f32; 4]);

impl Interpolate for Orientation {
    fn interpolate(&self, later: &Self, fraction: Real) -> Self {
        Orientation(slerp(self.0, later.0, fraction))
    }
}

impl Interpolate for State {
    /// Continuous fields are interpolated (orientation by [`slerp`]); counters and
    /// flags come from the nearer sample.
    fn interpolate(&self, later: &Self, fraction: Real) -> Self {
        let nearer = if fraction < 0.5 { self } else { later };
        let span = later.robot_time as Real - self.robot_time as Real;
        State {
            robot_time: (self.robot_time as Real + span * fraction) as u64,
            sequence: nearer.sequence,
            command_echo: nearer.command_echo,
            joint_angles: lerp_array(&self.joint_angles, &later.joint_angles, fraction),
            orientation: slerp(self.orientation, later.orientation, fraction),
            angular_rate: lerp_array(&self.angular_rate, &later.angular_rate, fraction),
            linear_acceleration: lerp_array(
                &self.linear_acceleration,
                &later.linear_acceleration,
                fraction,
            ),
            foot_forces: lerp_array(&self.foot_forces, &later.foot_forces, fraction),
            ir_range: match (self.ir_range, later.ir_range) {
                (Some(a), Some(b)) => Some(lerp32(a, b, fraction)),
                _ => nearer.ir_range,
            },
            battery_voltage: lerp32(self.battery_voltage, later.battery_voltage, fraction),
            faults: nearer.faults,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::Message;
    use crate::protocol::golden;

    fn state() -> State {
        match golden::EXAMPLES[2].message {
            Message::State(s) => s,
            _ => unreachable!(),
        }
    }

    fn yaw_quaternion(yaw: Real) -> [f32; 4] {
        [
            math::cos(yaw / 2.0) as f32,
            0.0,
            0.0,
            math::sin(yaw / 2.0) as f32,
        ]
    }

    #[test]
    fn lookup_inside_interpolates_and_outside_says_where() {
        let mut h = History::<Real, 4>::new();
        assert_eq!(h.at(Instant::ZERO), Err(HistoryError::Empty));
        for (t, v) in [(10, 1.0), (20, 3.0), (40, 7.0)] {
            h.push(Instant::from_millis(t), v).unwrap();
        }
        assert_eq!(h.at(Instant::from_millis(20)), Ok(3.0));
        assert_eq!(h.at(Instant::from_millis(15)), Ok(2.0));
        assert_eq!(h.at(Instant::from_millis(30)), Ok(5.0));
        assert_eq!(h.at(Instant::from_millis(10)), Ok(1.0));
        assert_eq!(
            h.at(Instant::from_millis(9)),
            Err(HistoryError::BeforeOldest {
                oldest: Instant::from_millis(10)
            })
        );
        assert_eq!(
            h.at(Instant::from_millis(41)),
            Err(HistoryError::AfterNewest {
                newest: Instant::from_millis(40)
            })
        );
        assert_eq!(
            h.push(Instant::from_millis(40), 0.0),
            Err(HistoryError::NotIncreasing {
                newest: Instant::from_millis(40)
            })
        );
    }

    #[test]
    fn a_full_history_drops_the_oldest() {
        let mut h = History::<Real, 3>::new();
        for t in 0..10u64 {
            h.push(Instant::from_millis(t * 10), t as Real).unwrap();
        }
        assert_eq!(h.len(), 3);
        assert_eq!(h.oldest(), Some((Instant::from_millis(70), 7.0)));
        assert!(matches!(
            h.at(Instant::from_millis(60)),
            Err(HistoryError::BeforeOldest { .. })
        ));
        assert_eq!(h.at(Instant::from_millis(85)), Ok(8.5));
    }

    #[test]
    fn states_interpolate_with_slerp_for_orientation() {
        let (mut a, mut b) = (state(), state());
        a.robot_time = 1_000_000;
        b.robot_time = 1_010_000;
        a.orientation = yaw_quaternion(0.0);
        b.orientation = yaw_quaternion(1.0);
        a.joint_angles[4] = 0.5;
        b.joint_angles[4] = 0.7;
        b.sequence = a.sequence + 1;
        let mut h = History::<State, 8>::new();
        h.push(Instant::from_micros(a.robot_time), a).unwrap();
        h.push(Instant::from_micros(b.robot_time), b).unwrap();
        let mid = h.at(Instant::from_micros(1_002_500)).unwrap();
        assert_eq!(mid.robot_time, 1_002_500);
        assert!((mid.joint_angles[4] - 0.55).abs() < 1e-6);
        let yaw = 2.0 * math::atan2(mid.orientation[3] as Real, mid.orientation[0] as Real);
        assert!((yaw - 0.25).abs() < 1e-6, "{yaw}");
        assert_eq!(mid.sequence, a.sequence);
    }

    #[test]
    fn slerp_takes_the_short_way_and_survives_degenerate_input() {
        let a = yaw_quaternion(0.2);
        let b = yaw_quaternion(0.6).map(|v| -v); // same rotation, other hemisphere
        let q = slerp(a, b, 0.5);
        let yaw = 2.0 * math::atan2(q[3] as Real, q[0] as Real);
        assert!((yaw - 0.4).abs() < 1e-6, "{yaw}");
        assert_eq!(slerp([0.0; 4], a, 0.3), a);
        assert_eq!(slerp([0.0; 4], [0.0; 4], 0.3), [0.0; 4]);
        let half_turn = slerp(yaw_quaternion(0.0), yaw_quaternion(crate::math::PI), 0.5);
        assert!(half_turn.iter().all(|v| v.is_finite()));
    }
}
