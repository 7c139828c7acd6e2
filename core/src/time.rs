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

#[cfg(test)]
mod tests {
    use super::*;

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
