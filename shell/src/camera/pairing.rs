//! Each frame paired with the body pose of its exposure (thesis 5.2.3): the frame's
//! stamp corrected by the calibrated lag (`untether calibrate latency`) gives the
//! exposure on the onboard clock, and the estimator's pose history gives the body
//! pose then, interpolated (orientation by slerp). A stale frame (the thesis's
//! driver handing over an old buffer again) is recognised and left unpaired: a
//! counter that does not move on, a device stamp that does not, or the pixels of a
//! recent frame again.

use std::collections::VecDeque;
use std::hash::{Hash, Hasher};
use std::time::Duration;

use untether_core::Isometry3;
use untether_core::history::HistoryError;
use untether_core::time::Instant;

use super::Frame;
use crate::estimate::PoseHistory;

/// Which of a frame's stamps a lag is measured for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StampKind {
    /// The onboard clock when the frame arrived (a USB camera).
    Arrival,
    /// The camera's stamp of its exposure (a Firewire camera).
    Device,
}

impl StampKind {
    /// Its name in the latency calibration's file: `"arrival"` or `"device"`.
    pub fn name(self) -> &'static str {
        match self {
            StampKind::Arrival => "arrival",
            StampKind::Device => "device",
        }
    }

    /// The kind a name stands for.
    pub fn parse(name: &str) -> Option<StampKind> {
        match name {
            "arrival" => Some(StampKind::Arrival),
            "device" => Some(StampKind::Device),
            _ => None,
        }
    }
}

/// How far a frame's stamp follows its exposure (negative: leads), as the latency
/// calibration measured it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StampLag {
    /// The lag, ms.
    pub lag_ms: f64,
    /// The stamp it was measured for.
    pub stamp: StampKind,
}

impl StampLag {
    /// No lag, on arrival stamps: what a program without a calibration assumes.
    pub const NONE: StampLag = StampLag {
        lag_ms: 0.0,
        stamp: StampKind::Arrival,
    };
}

/// Why a frame is taken for stale.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Staleness {
    /// Its counter is not after the last fresh frame's.
    Counter {
        /// Its counter.
        sequence: u32,
        /// The last fresh frame's.
        last: u32,
    },
    /// Its device stamp is not after the last fresh frame's.
    Stamp {
        /// Its stamp, µs.
        stamp_us: u64,
        /// The last fresh frame's, µs.
        last_us: u64,
    },
    /// Its pixels are those of a recent frame.
    Pixels {
        /// That frame's counter.
        as_sequence: u32,
    },
}

impl std::fmt::Display for Staleness {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Staleness::Counter { sequence, last } => {
                write!(f, "frame {sequence} after frame {last}")
            }
            Staleness::Stamp { stamp_us, last_us } => {
                write!(
                    f,
                    "stamped {stamp_us} µs after a frame stamped {last_us} µs"
                )
            }
            Staleness::Pixels { as_sequence } => {
                write!(f, "the pixels of frame {as_sequence} again")
            }
        }
    }
}

/// Frames whose pixels a new frame is compared with (2 s at 30 fps: longer than the
/// thesis's driver kept its old buffers).
pub const RECENT_FRAMES: usize = 60;

/// Recognises stale frames. Each test is one a real source can fail: a V4L2 buffer
/// or the HIL's stream carries the camera's counter, a Firewire camera its stamp;
/// a source that numbers frames itself (a video capture) still gives an old
/// buffer's pixels bit for bit. A camera that sees exactly the same picture twice
/// (no noise, nothing moving) also has its repeat left out, which loses nothing.
#[derive(Clone, Debug, Default)]
pub struct StaleWatch {
    last_sequence: Option<u32>,
    last_stamp: Option<u64>,
    recent: VecDeque<(u64, u32)>,
}

impl StaleWatch {
    /// Checks `frame`; a fresh frame becomes the one later frames are held to.
    pub fn check(&mut self, frame: &Frame) -> Result<(), Staleness> {
        if let Some(last) = self.last_sequence
            && frame.sequence <= last
        {
            return Err(Staleness::Counter {
                sequence: frame.sequence,
                last,
            });
        }
        if let (Some(stamp_us), Some(last_us)) = (frame.device_stamp_us, self.last_stamp)
            && stamp_us <= last_us
        {
            return Err(Staleness::Stamp { stamp_us, last_us });
        }
        let mut hasher = std::collections::hash_map::DefaultHasher::new();
        frame.pixels.hash(&mut hasher);
        let hash = hasher.finish();
        if let Some(&(_, as_sequence)) = self.recent.iter().find(|(h, _)| *h == hash) {
            return Err(Staleness::Pixels { as_sequence });
        }
        self.last_sequence = Some(frame.sequence);
        self.last_stamp = frame.device_stamp_us.or(self.last_stamp);
        if self.recent.len() == RECENT_FRAMES {
            self.recent.pop_front();
        }
        self.recent.push_back((hash, frame.sequence));
        Ok(())
    }
}

/// A frame with the body pose of its exposure.
#[derive(Clone, Debug, PartialEq)]
pub struct PairedFrame {
    /// The frame.
    pub frame: Frame,
    /// Its exposure on the onboard clock: its stamp less the lag.
    pub exposure: Instant,
    /// The body's pose in the world then.
    pub body: Isometry3,
}

/// What became of a frame.
#[derive(Clone, Debug, PartialEq)]
pub enum Paired {
    /// Paired with its exposure's pose.
    Posed(PairedFrame),
    /// Stale: left out.
    Stale(Frame, Staleness),
    /// No pose for its exposure (before the history's oldest, or the estimate did
    /// not reach it in time).
    Unposed(Frame, HistoryError),
}

/// How many frames went which way.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PairingCounts {
    /// Paired with a pose.
    pub posed: u64,
    /// Left out as stale.
    pub stale: u64,
    /// Without a pose.
    pub unposed: u64,
}

/// Pairs frames with the poses of their exposures.
#[derive(Clone, Debug)]
pub struct Pairing {
    lag: StampLag,
    history: PoseHistory,
    stale: StaleWatch,
    counts: PairingCounts,
}

impl Pairing {
    /// Pairs by `lag` against the poses in `history`.
    pub fn new(lag: StampLag, history: PoseHistory) -> Pairing {
        Pairing {
            lag,
            history,
            stale: StaleWatch::default(),
            counts: PairingCounts::default(),
        }
    }

    /// The lag it corrects by.
    pub fn lag(&self) -> StampLag {
        self.lag
    }

    /// `frame`'s exposure on the onboard clock: the stamp the lag was measured for
    /// (the arrival's when a device stamp is missing), less the lag.
    pub fn exposure(&self, frame: &Frame) -> Instant {
        let stamp = match self.lag.stamp {
            StampKind::Device => frame.device_stamp_us.unwrap_or(frame.arrival_us),
            StampKind::Arrival => frame.arrival_us,
        };
        let lag_us = (self.lag.lag_ms * 1e3).round() as i64;
        Instant::from_micros(stamp.saturating_add_signed(-lag_us))
    }

    /// Pairs `frame`, waiting up to `wait` for the estimate to reach its exposure.
    pub fn pair(&mut self, frame: Frame, wait: Duration) -> Paired {
        if let Err(why) = self.stale.check(&frame) {
            self.counts.stale += 1;
            return Paired::Stale(frame, why);
        }
        let exposure = self.exposure(&frame);
        let pose = self.history.wait_for(exposure, wait);
        match pose {
            Ok(body) => {
                self.counts.posed += 1;
                Paired::Posed(PairedFrame {
                    frame,
                    exposure,
                    body,
                })
            }
            Err(why) => {
                self.counts.unposed += 1;
                Paired::Unposed(frame, why)
            }
        }
    }

    /// The frames paired, left out and unposed so far.
    pub fn counts(&self) -> PairingCounts {
        self.counts
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use untether_core::camera::PixelFormat;

    fn frame(sequence: u32, arrival_us: u64, device: Option<u64>, fill: u8) -> Frame {
        Frame {
            sequence,
            width: 2,
            height: 1,
            format: PixelFormat::Grey8,
            pixels: vec![fill, sequence as u8],
            arrival_us,
            device_stamp_us: device,
            file: None,
        }
    }

    #[test]
    fn an_old_counter_an_old_stamp_or_old_pixels_is_stale() {
        let mut watch = StaleWatch::default();
        assert_eq!(watch.check(&frame(5, 0, Some(1000), 1)), Ok(()));
        assert_eq!(
            watch.check(&frame(5, 0, Some(2000), 2)),
            Err(Staleness::Counter {
                sequence: 5,
                last: 5
            })
        );
        assert_eq!(
            watch.check(&frame(6, 0, Some(1000), 3)),
            Err(Staleness::Stamp {
                stamp_us: 1000,
                last_us: 1000
            })
        );
        // A source that counts for itself: only the pixels tell.
        let mut old = frame(5, 0, None, 1);
        old.sequence = 9;
        old.pixels = frame(5, 0, None, 1).pixels;
        assert_eq!(watch.check(&old), Err(Staleness::Pixels { as_sequence: 5 }));
        assert_eq!(watch.check(&frame(7, 0, Some(3000), 4)), Ok(()));
    }

    #[test]
    fn a_frame_is_paired_with_the_pose_at_its_stamp_less_the_lag() {
        let history = PoseHistory::default();
        let at = |x: f64| Isometry3::translation(x, 0.0, 0.0);
        for ms in 0..=100u64 {
            history
                .push(Instant::from_micros(ms * 1000), at(ms as f64 * 0.01))
                .unwrap();
        }
        let lag = StampLag {
            lag_ms: 60.0,
            stamp: StampKind::Arrival,
        };
        let mut pairing = Pairing::new(lag, history.clone());
        let Paired::Posed(p) = pairing.pair(frame(1, 90_500, None, 0), Duration::ZERO) else {
            panic!("not paired")
        };
        assert_eq!(p.exposure, Instant::from_micros(30_500));
        assert!((p.body.translation.vector.x - 0.305).abs() < 1e-9);
        // A device stamp leading its exposure by 30 ms.
        let lead = StampLag {
            lag_ms: -30.0,
            stamp: StampKind::Device,
        };
        let mut pairing = Pairing::new(lead, history);
        let Paired::Posed(p) = pairing.pair(frame(1, 99_000, Some(10_000), 0), Duration::ZERO)
        else {
            panic!("not paired")
        };
        assert_eq!(p.exposure, Instant::from_micros(40_000));
        // Past the newest pose, with no time to wait: unposed, and counted.
        let late = pairing.pair(frame(2, 0, Some(90_000), 0), Duration::ZERO);
        assert!(matches!(
            late,
            Paired::Unposed(_, HistoryError::AfterNewest { .. })
        ));
        let stale = pairing.pair(frame(2, 0, Some(95_000), 9), Duration::ZERO);
        assert!(matches!(stale, Paired::Stale(..)), "{stale:?}");
        assert_eq!(
            pairing.counts(),
            PairingCounts {
                posed: 1,
                stale: 1,
                unposed: 1
            }
        );
    }

    #[test]
    fn a_pose_that_arrives_while_the_frame_waits_is_used() {
        let history = PoseHistory::default();
        history
            .push(Instant::from_micros(0), Isometry3::identity())
            .unwrap();
        let writer = history.clone();
        let late = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(20));
            writer
                .push(
                    Instant::from_micros(20_000),
                    Isometry3::translation(1.0, 0.0, 0.0),
                )
                .unwrap();
        });
        let mut pairing = Pairing::new(StampLag::NONE, history);
        let paired = pairing.pair(frame(1, 10_000, None, 0), Duration::from_secs(5));
        late.join().unwrap();
        let Paired::Posed(p) = paired else {
            panic!("{paired:?}")
        };
        assert!((p.body.translation.vector.x - 0.5).abs() < 1e-9);
    }
}
