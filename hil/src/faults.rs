//! Seeded link faults for one direction of a datagram link: loss, delay, jitter,
//! duplication, reordering and corruption (smoltcp's `phy/fault_injector.rs` is the
//! model: a wrapper between the sender and the wire, with its own small RNG).
//!
//! Time is passed in (µs, the caller's clock: simulated in lock-step, wall time in
//! real time), so a lock-step run with faults is as repeatable as one without.

use crate::rng::Rng;
use crate::scenario::LinkFaults;

/// What the injector did, counted.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FaultCounters {
    /// Datagrams offered.
    pub offered: u64,
    /// Datagrams lost.
    pub lost: u64,
    /// Extra copies sent.
    pub duplicated: u64,
    /// Datagrams held back behind a later one.
    pub reordered: u64,
    /// Datagrams with a byte changed.
    pub corrupted: u64,
    /// Datagrams delivered (copies included).
    pub delivered: u64,
}

#[derive(Clone, Debug)]
struct Queued<A> {
    due: u64,
    order: u64,
    bytes: Vec<u8>,
    tag: A,
}

/// Longest a datagram is held back for reordering when nothing follows it, µs.
const REORDER_HOLD_LIMIT_US: u64 = 50_000;

/// One direction's fault injector. Each datagram carries a tag `A` (its peer's
/// address, say) through to delivery.
#[derive(Clone, Debug)]
pub struct FaultInjector<A = ()> {
    config: LinkFaults,
    rng: Rng,
    queue: Vec<Queued<A>>,
    held: Option<Queued<A>>,
    order: u64,
    counters: FaultCounters,
}

impl<A: Clone> FaultInjector<A> {
    /// An injector with `config`'s rates, drawing from the stream `name` of `seed`.
    pub fn new(config: &LinkFaults, seed: u64, name: &str) -> Self {
        FaultInjector {
            config: config.clone(),
            rng: Rng::stream(seed, name),
            queue: Vec::new(),
            held: None,
            order: 0,
            counters: FaultCounters::default(),
        }
    }

    /// True if this injector changes nothing (all rates zero).
    pub fn is_transparent(&self) -> bool {
        self.config == LinkFaults::default()
    }

    fn delay(&mut self) -> u64 {
        let jitter = if self.config.jitter_ms > 0.0 {
            self.rng.uniform_in(0.0, self.config.jitter_ms)
        } else {
            0.0
        };
        ((self.config.delay_ms + jitter) * 1000.0).round() as u64
    }

    fn enqueue(&mut self, due: u64, bytes: Vec<u8>, tag: A) {
        self.order += 1;
        self.queue.push(Queued {
            due,
            order: self.order,
            bytes,
            tag,
        });
    }

    /// Offers a datagram sent at `now` (µs).
    pub fn send(&mut self, now: u64, datagram: &[u8], tag: A) {
        self.counters.offered += 1;
        if self.rng.chance(self.config.loss) {
            self.counters.lost += 1;
            return;
        }
        let mut bytes = datagram.to_vec();
        if !bytes.is_empty() && self.rng.chance(self.config.corrupt) {
            let at = (self.rng.next_u64() % bytes.len() as u64) as usize;
            // XOR with a non-zero value always changes the byte.
            bytes[at] ^= 1 + (self.rng.next_u64() % 255) as u8;
            self.counters.corrupted += 1;
        }
        let copies = if self.rng.chance(self.config.duplicate) {
            self.counters.duplicated += 1;
            2
        } else {
            1
        };
        let reorder = self.rng.chance(self.config.reorder);
        for _ in 0..copies {
            let due = now + self.delay();
            if let Some(mut held) = self.held.take() {
                // The held datagram goes out right after this one.
                self.enqueue(due, bytes.clone(), tag.clone());
                held.due = held.due.max(due);
                self.order += 1;
                held.order = self.order;
                self.queue.push(held);
            } else if reorder {
                self.counters.reordered += 1;
                self.order += 1;
                self.held = Some(Queued {
                    due,
                    order: self.order,
                    bytes: bytes.clone(),
                    tag: tag.clone(),
                });
            } else {
                self.enqueue(due, bytes.clone(), tag.clone());
            }
        }
    }

    /// The datagrams due by `now` (µs), with their tags, in delivery order.
    pub fn due(&mut self, now: u64) -> Vec<(A, Vec<u8>)> {
        if let Some(held) = &self.held
            && now >= held.due + REORDER_HOLD_LIMIT_US
        {
            let held = self.held.take().expect("just seen");
            self.queue.push(held);
        }
        let mut ready: Vec<Queued<A>> = Vec::new();
        let mut waiting = Vec::with_capacity(self.queue.len());
        for q in self.queue.drain(..) {
            if q.due <= now {
                ready.push(q);
            } else {
                waiting.push(q);
            }
        }
        self.queue = waiting;
        ready.sort_by_key(|q| (q.due, q.order));
        self.counters.delivered += ready.len() as u64;
        ready.into_iter().map(|q| (q.tag, q.bytes)).collect()
    }

    /// The earliest time something is due, if anything waits.
    pub fn next_due(&self) -> Option<u64> {
        let queued = self.queue.iter().map(|q| q.due).min();
        let held = self.held.as_ref().map(|h| h.due + REORDER_HOLD_LIMIT_US);
        match (queued, held) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }

    /// What it did so far.
    pub fn counters(&self) -> FaultCounters {
        self.counters
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(config: LinkFaults, n: u64) -> (Vec<u8>, FaultCounters) {
        let mut f = FaultInjector::new(&config, 5, "test");
        let mut out = Vec::new();
        for i in 0..n {
            f.send(i * 10_000, &[i as u8 + 1], ());
            for (_, d) in f.due(i * 10_000) {
                out.push(d[0]);
            }
        }
        for (_, d) in f.due(u64::MAX / 2) {
            out.push(d[0]);
        }
        (out, f.counters())
    }

    #[test]
    fn a_transparent_injector_passes_everything_in_order() {
        let (out, c) = run(LinkFaults::default(), 100);
        assert_eq!(out, (1..=100).collect::<Vec<u8>>());
        assert_eq!((c.offered, c.delivered, c.lost), (100, 100, 0));
    }

    #[test]
    fn loss_duplication_reordering_and_corruption_happen_at_their_rates() {
        let config = LinkFaults {
            loss: 0.2,
            duplicate: 0.1,
            reorder: 0.1,
            corrupt: 0.1,
            ..LinkFaults::default()
        };
        let mut f = FaultInjector::new(&config, 9, "test");
        let n = 20_000u64;
        let mut out = Vec::new();
        for i in 0..n {
            f.send(i * 10_000, &i.to_le_bytes(), ());
            out.extend(f.due(i * 10_000).into_iter().map(|(_, d)| d));
        }
        out.extend(f.due(u64::MAX / 2).into_iter().map(|(_, d)| d));
        let c = f.counters();
        let rate = |k: u64| k as f64 / n as f64;
        assert!((rate(c.lost) - 0.2).abs() < 0.015, "{c:?}");
        assert!((rate(c.duplicated) - 0.08).abs() < 0.015, "{c:?}");
        assert!((rate(c.reordered) - 0.08).abs() < 0.02, "{c:?}");
        assert!((rate(c.corrupted) - 0.08).abs() < 0.015, "{c:?}");
        assert_eq!(c.delivered, out.len() as u64);
        let values: Vec<u64> = out
            .iter()
            .map(|b| u64::from_le_bytes(b[..].try_into().unwrap()))
            .collect();
        assert!(
            values.windows(2).any(|w| w[1] < w[0]),
            "something came out of order"
        );
        assert!(
            values.windows(2).any(|w| w[1] == w[0]),
            "something came twice"
        );
    }

    #[test]
    fn delay_and_jitter_hold_datagrams_back() {
        let config = LinkFaults {
            delay_ms: 3.0,
            jitter_ms: 5.0,
            ..LinkFaults::default()
        };
        let mut f = FaultInjector::new(&config, 1, "test");
        f.send(0, b"a", ());
        assert!(f.due(2_999).is_empty());
        let due = f.next_due().unwrap();
        assert!((3_000..=8_000).contains(&due), "{due}");
        assert_eq!(f.due(8_000), vec![((), b"a".to_vec())]);
    }
}
