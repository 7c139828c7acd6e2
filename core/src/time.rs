//! Time as the core sees it: microseconds passed in by the caller.
//!
//! The core reads no clock. The control loop, the HIL and replay tools each hand in
//! the time they have (a monotonic clock, a simulated clock, a log timestamp), so the
//! same code gives the same answers in all three. Wire timestamps are `u64`
//! microseconds, the same unit.

use core::fmt;
use core::ops::{Add, Sub};

use crate::Real;

/// A point in time, in microseconds since an epoch the caller chooses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Instant {
    micros: u64,
}

/// A signed span of time in microseconds (signed: a camera may lead or lag the state).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Duration {
    micros: i64,
}

impl Instant {
    /// The epoch.
    pub const ZERO: Instant = Instant { micros: 0 };

    /// An instant `micros` microseconds after the epoch.
    pub const fn from_micros(micros: u64) -> Self {
        Instant { micros }
    }

    /// An instant `millis` milliseconds after the epoch.
    pub const fn from_millis(millis: u64) -> Self {
        Instant {
            micros: millis.saturating_mul(1000),
        }
    }

    /// Microseconds since the epoch.
    pub const fn micros(self) -> u64 {
        self.micros
    }

    /// Seconds since the epoch, as a scalar (for interpolation and integration).
    pub fn secs(self) -> Real {
        self.micros as Real * 1e-6
    }

    /// `self - earlier`, or `None` if the difference does not fit an `i64`.
    pub fn checked_since(self, earlier: Instant) -> Option<Duration> {
        let diff = (self.micros as i128) - (earlier.micros as i128);
        i64::try_from(diff).ok().map(Duration::from_micros)
    }

    /// `self + span`, or `None` if that is before the epoch or past `u64::MAX` µs.
    pub fn checked_add(self, span: Duration) -> Option<Instant> {
        let sum = (self.micros as i128) + (span.micros as i128);
        u64::try_from(sum).ok().map(Instant::from_micros)
    }
}

impl Duration {
    /// No time.
    pub const ZERO: Duration = Duration { micros: 0 };

    /// A span of `micros` microseconds.
    pub const fn from_micros(micros: i64) -> Self {
        Duration { micros }
    }

    /// A span of `millis` milliseconds.
    pub const fn from_millis(millis: i64) -> Self {
        Duration {
            micros: millis.saturating_mul(1000),
        }
    }

    /// The span in microseconds.
    pub const fn micros(self) -> i64 {
        self.micros
    }

    /// The span in seconds, as a scalar.
    pub fn secs(self) -> Real {
        self.micros as Real * 1e-6
    }
}

impl Add<Duration> for Instant {
    type Output = Instant;
    /// Saturates at the epoch and at `u64::MAX` µs (585 000 years: never reached).
    fn add(self, span: Duration) -> Instant {
        self.checked_add(span).unwrap_or(if span.micros < 0 {
            Instant::ZERO
        } else {
            Instant::from_micros(u64::MAX)
        })
    }
}

impl Sub<Instant> for Instant {
    type Output = Duration;
    /// Saturates at `i64` bounds (never reached for real clocks).
    fn sub(self, earlier: Instant) -> Duration {
        self.checked_since(earlier).unwrap_or(if self >= earlier {
            Duration::from_micros(i64::MAX)
        } else {
            Duration::from_micros(i64::MIN)
        })
    }
}

impl fmt::Display for Instant {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}.{:06} s",
            self.micros / 1_000_000,
            self.micros % 1_000_000
        )
    }
}

impl fmt::Display for Duration {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} µs", self.micros)
    }
}

/// How much two computers' clocks may drift apart, in parts per million: more than
/// any crystal oscillator's error (tens of ppm), so the map below never holds an
/// offset the clocks have drifted past.
pub const CLOCK_DRIFT_PPM: u64 = 100;

/// Maps another computer's clock (the robot's) onto this one's, from the remote time
/// each message carries and the local time it arrived.
///
/// A message arrives its transport delay after it was stamped, so arrival − remote
/// is the clocks' offset plus a delay that is never negative: the smallest such
/// difference is the best estimate of the offset (the minimum filter of NTP and of
/// ROS drivers' hardware time sync). The estimate is aged by [`CLOCK_DRIFT_PPM`] of
/// the time since the last message, so that a remote clock running slow is followed
/// too. The result is a remote time as the local clock read it when the message left,
/// plus the least delay seen.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ClockMap {
    /// The estimated offset (local − remote, µs) and the local time it was last aged.
    offset: Option<(i64, Instant)>,
}

impl ClockMap {
    /// A map that has seen no message.
    pub const fn new() -> Self {
        ClockMap { offset: None }
    }

    /// A message stamped `remote` arrived at `arrived` (local clock).
    pub fn observe(&mut self, remote: Instant, arrived: Instant) {
        let sample = (arrived - remote).micros();
        let offset = match self.offset {
            Some((offset, since)) => {
                let elapsed = arrived.micros().saturating_sub(since.micros());
                let aged = offset.saturating_add((elapsed * CLOCK_DRIFT_PPM / 1_000_000) as i64);
                aged.min(sample)
            }
            None => sample,
        };
        self.offset = Some((offset, arrived));
    }

    /// The local time of remote time `remote`; `None` before any message.
    pub fn to_local(&self, remote: Instant) -> Option<Instant> {
        self.offset
            .map(|(offset, _)| remote + Duration::from_micros(offset))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A remote clock 5 s behind, its messages delayed 0.3 to 10.3 ms: the map lands
    /// within a millisecond of the least delay; a remote clock 50 ppm slow is
    /// followed within the same.
    #[test]
    fn the_clock_map_takes_the_least_delayed_message_and_follows_drift() {
        for slow_ppm in [0u64, 50] {
            let mut map = ClockMap::new();
            assert_eq!(map.to_local(Instant::ZERO), None);
            let mut worst = 0i64;
            for k in 0..20_000u64 {
                let local_sent = 5_000_000 + k * 10_000;
                let remote = Instant::from_micros(
                    local_sent - 5_000_000 - k * 10_000 * slow_ppm / 1_000_000,
                );
                // Delays scattered over 10 ms that reach their floor (300 µs) about
                // once a second.
                let delay = 300 + (k * 7919) % 101 * 100;
                map.observe(remote, Instant::from_micros(local_sent + delay));
                if k > 200 {
                    let mapped = map.to_local(remote).unwrap().micros() as i64;
                    worst = worst.max((mapped - local_sent as i64 - 300).abs());
                }
            }
            assert!(worst < 1_000, "{slow_ppm} ppm slow: {worst} µs off");
        }
    }

    #[test]
    fn arithmetic_is_signed_and_saturating() {
        let t = Instant::from_millis(10);
        assert_eq!(t + Duration::from_millis(-3), Instant::from_micros(7_000));
        assert_eq!(Instant::from_micros(5) - t, Duration::from_micros(-9_995));
        assert_eq!(t + Duration::from_millis(-20), Instant::ZERO);
        assert_eq!(t.checked_add(Duration::from_millis(-20)), None);
        assert_eq!(
            Instant::from_micros(u64::MAX).checked_since(Instant::ZERO),
            None
        );
        assert!((Instant::from_micros(1_500_000).secs() - 1.5).abs() < 1e-12);
    }
}
