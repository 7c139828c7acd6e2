//! The motion-capture system: poses of tracked bodies at its own frame rate, with
//! small noise and occasional dropouts, as the core's `MocapFrame`.

use nalgebra as na;
use untether_core::protocol::MocapFrame;

use crate::rng::Rng;
use crate::scenario::Mocap;

/// Emulates the capture system: call [`MocapEmulator::poll`] every physics step.
#[derive(Clone, Debug)]
pub struct MocapEmulator {
    config: Mocap,
    rng: Rng,
    frame_number: u32,
}

impl MocapEmulator {
    /// A capture system as `config` describes, drawing noise from `seed`.
    pub fn new(config: &Mocap, seed: u64) -> Self {
        MocapEmulator {
            config: config.clone(),
            rng: Rng::stream(seed, "mocap"),
            frame_number: 0,
        }
    }

    /// Frames due by time `now_us` (µs), for bodies at the given true poses. A body
    /// that drops out of a frame is simply missing from it.
    pub fn poll(&mut self, now_us: u64, bodies: &[(u16, na::Isometry3<f64>)]) -> Vec<MocapFrame> {
        let period_us = 1e6 / self.config.rate_hz;
        let due = (now_us as f64 / period_us).floor() as u64;
        let mut frames = Vec::new();
        while u64::from(self.frame_number) <= due {
            let timestamp = (f64::from(self.frame_number) * period_us).round() as u64;
            for &(body_id, pose) in bodies {
                if self.rng.chance(self.config.dropout) {
                    continue;
                }
                frames.push(self.measure(timestamp, body_id, &pose));
            }
            self.frame_number += 1;
        }
        frames
    }

    fn measure(&mut self, timestamp: u64, body_id: u16, pose: &na::Isometry3<f64>) -> MocapFrame {
        let sigma = self.config.position_noise;
        let t = pose.translation.vector;
        let position = [0, 1, 2].map(|i| (t[i] + self.rng.gaussian(sigma)) as f32);
        let angle = self.config.angle_noise_deg.to_radians();
        let noise = na::UnitQuaternion::from_scaled_axis(na::Vector3::new(
            self.rng.gaussian(angle),
            self.rng.gaussian(angle),
            self.rng.gaussian(angle),
        ));
        let q = (pose.rotation * noise).into_inner();
        MocapFrame {
            timestamp,
            frame_number: self.frame_number,
            body_id,
            position,
            orientation: [q.w as f32, q.i as f32, q.j as f32, q.k as f32],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_come_at_the_rate_with_small_noise_and_some_dropouts() {
        let config = Mocap::default();
        let mut m = MocapEmulator::new(&config, 3);
        let pose = na::Isometry3::translation(1.0, 2.0, 0.16);
        let mut frames = Vec::new();
        for ms in 0..10_000u64 {
            frames.extend(m.poll(ms * 1000, &[(1, pose)]));
        }
        // 10 s at 120 Hz (frames 0..=1199), 1 % dropouts.
        assert!((1150..=1200).contains(&frames.len()), "{}", frames.len());
        assert!(frames.windows(2).all(|w| w[0].timestamp < w[1].timestamp));
        let worst = frames
            .iter()
            .map(|f| (f64::from(f.position[0]) - 1.0).abs())
            .fold(0.0, f64::max);
        assert!(worst < 0.003 && worst > 0.0, "{worst}");
    }
}
