//! The camera as a device: it exposes at its frame rate (on the physics' 1 ms
//! steps, from the body's true pose at that step), adds what a real camera adds to
//! the exact image (slow brightness and white-balance changes, pixel noise), and
//! hands each frame over `latency_ms ± jitter_ms` later, in order; or drops it; or,
//! as the thesis's driver did, hands over an older frame again in its place, with
//! that frame's sequence number and stamp. Every exposure's truth (its true time and
//! camera pose, whether it was dropped, which frame went out in its place) is kept
//! for the HIL's recording; none of it reaches the onboard computer.
//!
//! Each kind of randomness has its own stream of the run's seed (timing, faults,
//! pixels, lighting), so a lock-step run repeats its frames bit for bit.
//!
//! The pixels are developed on the camera's own thread (the darkroom), in the
//! order exposed, while the physics goes on: as on the robot, a frame exposing
//! does not hold up the states. A frame is waited for only if it is due before
//! its pixels are done (its latency is tens of milliseconds, a frame's render
//! about ten).

use std::collections::VecDeque;
use std::sync::mpsc::{Receiver, Sender};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use nalgebra as na;

use super::CameraModel;
use crate::render::{Image, Renderer, Scene};
use crate::rng::Rng;
use crate::scenario::{CameraSpec, Scenario, Stamp};

/// A frame on its way to the onboard computer.
#[derive(Clone, Debug, PartialEq)]
pub struct Captured {
    /// The camera's frame counter, as the frame carries it.
    pub sequence: u32,
    /// The device stamp it carries (`stamp = "device"`): the camera's clock at its
    /// exposure, µs.
    pub device_stamp_us: Option<u64>,
    /// Its pixels.
    pub image: Arc<Image>,
    /// When it is handed over, simulated µs.
    pub deliver_us: u64,
}

/// The truth of one exposure.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraTruth {
    /// The exposure's frame counter.
    pub sequence: u32,
    /// When it was exposed, simulated µs.
    pub exposure_us: u64,
    /// The optical frame's pose in the world then.
    pub camera: na::Isometry3<f64>,
    /// When a frame went out for it, simulated µs; `None` if it was dropped.
    pub delivered_us: Option<u64>,
    /// The older frame that went out in its place (the stale duplicate), if any.
    pub replaced_by: Option<u32>,
}

/// A slow change over the image and in time: a few low-frequency waves with
/// seeded directions, periods and phases.
#[derive(Clone, Copy, Debug)]
struct Wave {
    ku: f64,
    kv: f64,
    period_s: f64,
    phase: f64,
    weight: f64,
}

impl Wave {
    fn at(&self, u: f64, v: f64, t: f64) -> f64 {
        self.weight
            * (std::f64::consts::TAU * (self.ku * u + self.kv * v + t / self.period_s) + self.phase)
                .sin()
    }
}

/// The camera device.
pub struct CameraFeed {
    spec: CameraSpec,
    model: CameraModel,
    robot_clock_offset_us: u64,
    timing: Rng,
    faults: Rng,
    exposures: u64,
    sequence: u32,
    /// Frames exposed in the last `stale_max_ms` (the duplicates' pool).
    recent: VecDeque<(u64, Exposed)>,
    /// Frames to hand over, in order.
    queue: VecDeque<Exposed>,
    last_delivery_us: u64,
    truth: Vec<CameraTruth>,
    /// Exposures for the darkroom to develop, in order; `None` once dropped.
    develop: Option<Sender<Exposure>>,
    darkroom: Option<JoinHandle<()>>,
}

/// A frame exposed, its pixels still on their way from the darkroom.
#[derive(Clone)]
struct Exposed {
    sequence: u32,
    device_stamp_us: Option<u64>,
    pixels: Arc<Developed>,
    deliver_us: u64,
}

/// Where the darkroom leaves a frame's pixels.
#[derive(Default)]
struct Developed {
    image: Mutex<Option<Arc<Image>>>,
    done: Condvar,
}

/// What the darkroom develops: the exact view from the camera's true pose at the
/// exposure, then what the sensor adds.
struct Exposure {
    now_us: u64,
    body: na::Isometry3<f64>,
    board: Option<na::Isometry3<f64>>,
    into: Arc<Developed>,
}

/// The camera's own thread: the render and the sensor's errors, its randomness
/// drawn in the order the frames were exposed.
struct Darkroom {
    renderer: Renderer,
    scene: Scene,
    spec: CameraSpec,
    pixels: Rng,
    brightness: [Wave; 3],
    white_balance: [Wave; 3],
}

/// How long a frame due for hand-over waits for its pixels before the darkroom is
/// taken for dead: far past any frame's render.
const DEVELOP_WAIT: Duration = Duration::from_secs(60);

impl CameraFeed {
    /// The scenario's camera (`None` without one), its randomness drawn from
    /// `seed`; `robot_clock_offset_us` is the robot's clock at simulated time 0
    /// (device stamps are the robot's clock plus `device_offset_ms`).
    pub fn new(scenario: &Scenario, seed: u64, robot_clock_offset_us: u64) -> Option<CameraFeed> {
        let spec = scenario.camera.clone()?;
        let mut lighting = Rng::stream(seed, "camera.lighting");
        let mut wave = |weight: f64| Wave {
            ku: lighting.uniform_in(-1.5, 1.5),
            kv: lighting.uniform_in(-1.5, 1.5),
            period_s: lighting.uniform_in(4.0, 20.0),
            phase: lighting.uniform_in(0.0, std::f64::consts::TAU),
            weight,
        };
        let brightness = [wave(0.5), wave(0.3), wave(0.2)];
        let white_balance = [wave(1.0), wave(1.0), wave(1.0)].map(|mut w| {
            // Over time only: a channel's gain is the same over the image.
            w.ku = 0.0;
            w.kv = 0.0;
            w
        });
        let model = CameraModel::new(&spec);
        let darkroom = Darkroom {
            renderer: Renderer::new(model.clone()),
            scene: Scene::new(scenario),
            spec: spec.clone(),
            pixels: Rng::stream(seed, "camera.pixels"),
            brightness,
            white_balance,
        };
        let (develop, exposures) = std::sync::mpsc::channel();
        // As std::thread::spawn: a process that cannot start a thread is done.
        let darkroom = std::thread::Builder::new()
            .name("camera darkroom".into())
            .spawn(move || darkroom.run(&exposures))
            .expect("the system starts the camera's thread");
        Some(CameraFeed {
            model,
            robot_clock_offset_us,
            timing: Rng::stream(seed, "camera.timing"),
            faults: Rng::stream(seed, "camera.faults"),
            exposures: 0,
            sequence: 0,
            recent: VecDeque::new(),
            queue: VecDeque::new(),
            last_delivery_us: 0,
            truth: Vec::new(),
            spec,
            develop: Some(develop),
            darkroom: Some(darkroom),
        })
    }

    /// The camera's model.
    pub fn model(&self) -> &CameraModel {
        &self.model
    }

    /// When the next exposure is due, simulated µs (on the physics' 1 ms grid).
    fn next_exposure_us(&self) -> u64 {
        let exact = self.exposures as f64 * 1e6 / self.spec.fps;
        (exact / 1000.0).ceil() as u64 * 1000
    }

    /// A physics step ended at `now_us` with the body at `body` and the chessboard
    /// at `board`: exposes a frame if one is due.
    pub fn step(
        &mut self,
        now_us: u64,
        body: &na::Isometry3<f64>,
        board: Option<&na::Isometry3<f64>>,
    ) {
        if now_us < self.next_exposure_us() {
            return;
        }
        self.exposures += 1;
        self.sequence = self.sequence.wrapping_add(1);
        let sequence = self.sequence;
        let pixels = Arc::new(Developed::default());
        if let Some(develop) = &self.develop {
            // A darkroom gone (it panicked) is reported when its frame is due.
            let _ = develop.send(Exposure {
                now_us,
                body: *body,
                board: board.copied(),
                into: Arc::clone(&pixels),
            });
        }
        let latency = self.spec.latency_ms * 1e3 + self.timing.gaussian(self.spec.jitter_ms * 1e3);
        // Handed over in order, never before the exposure.
        let deliver_us = (now_us + latency.max(0.0) as u64).max(self.last_delivery_us);
        let device_stamp_us = (self.spec.stamp == Stamp::Device).then(|| {
            let stamp =
                (self.robot_clock_offset_us + now_us) as f64 + self.spec.device_offset_ms * 1e3;
            stamp.max(0.0) as u64
        });
        let fresh = Exposed {
            sequence,
            device_stamp_us,
            pixels,
            deliver_us,
        };
        let max_age = (self.spec.stale_max_ms * 1e3) as u64;
        while self
            .recent
            .front()
            .is_some_and(|(at, _)| now_us.saturating_sub(*at) > max_age)
        {
            self.recent.pop_front();
        }
        let dropped = self.faults.chance(self.spec.drop_probability);
        let stale =
            !dropped && !self.recent.is_empty() && self.faults.chance(self.spec.stale_probability);
        let mut truth = CameraTruth {
            sequence,
            exposure_us: now_us,
            camera: body * self.model().optical_in_body,
            delivered_us: None,
            replaced_by: None,
        };
        if stale {
            let pick = (self.faults.uniform() * self.recent.len() as f64) as usize;
            let (_, old) = &self.recent[pick.min(self.recent.len() - 1)];
            truth.replaced_by = Some(old.sequence);
            truth.delivered_us = Some(deliver_us);
            self.queue.push_back(Exposed {
                deliver_us,
                ..old.clone()
            });
        } else if !dropped {
            truth.delivered_us = Some(deliver_us);
            self.queue.push_back(fresh.clone());
        }
        if truth.delivered_us.is_some() {
            self.last_delivery_us = deliver_us;
        }
        self.recent.push_back((now_us, fresh));
        self.truth.push(truth);
    }

    /// The frames handed over by `now_us`, in order (waiting for the darkroom if
    /// one is not developed yet).
    pub fn due(&mut self, now_us: u64) -> Vec<Captured> {
        let mut out = Vec::new();
        while self.queue.front().is_some_and(|f| f.deliver_us <= now_us) {
            let Some(f) = self.queue.pop_front() else {
                break;
            };
            out.push(Captured {
                sequence: f.sequence,
                device_stamp_us: f.device_stamp_us,
                image: f.pixels.wait(),
                deliver_us: f.deliver_us,
            });
        }
        out
    }

    /// The truth of every exposure since the last call.
    pub fn take_truth(&mut self) -> Vec<CameraTruth> {
        std::mem::take(&mut self.truth)
    }
}

impl Drop for CameraFeed {
    /// Closes the darkroom: it develops what it was given and ends.
    fn drop(&mut self) {
        self.develop = None;
        if let Some(darkroom) = self.darkroom.take() {
            let _ = darkroom.join();
        }
    }
}

impl Developed {
    /// The pixels, once developed.
    fn wait(&self) -> Arc<Image> {
        // A poisoned lock is the darkroom's panic, reported below.
        let mut image = self
            .image
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        loop {
            if let Some(done) = image.as_ref() {
                return Arc::clone(done);
            }
            let (next, waited) = self
                .done
                .wait_timeout(image, DEVELOP_WAIT)
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            assert!(
                !waited.timed_out() || next.is_some(),
                "the camera's darkroom thread did not develop a frame in {DEVELOP_WAIT:?}: it has died"
            );
            image = next;
        }
    }
}

impl Darkroom {
    /// Develops each exposure as it comes, until the feed closes.
    fn run(mut self, exposures: &Receiver<Exposure>) {
        while let Ok(e) = exposures.recv() {
            let exact = self.renderer.render(&self.scene, &e.body, e.board.as_ref());
            let image = Arc::new(self.degrade(exact, e.now_us));
            let mut slot = e
                .into
                .image
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            *slot = Some(image);
            e.into.done.notify_all();
        }
    }

    /// The exact image as the sensor delivers it: a slow gain field over the image
    /// and in time, a white balance drifting per channel, then pixel noise.
    fn degrade(&mut self, mut image: Image, now_us: u64) -> Image {
        let t = now_us as f64 * 1e-6;
        let (w, h) = (f64::from(image.width), f64::from(image.height));
        let a = self.spec.brightness_variation;
        let wb = self.spec.white_balance_variation;
        let channel: [f64; 3] =
            std::array::from_fn(|c| 1.0 + wb * self.white_balance[c].at(0.0, 0.0, t));
        let sigma = self.spec.noise_sigma as f32;
        // The gain field is smooth: evaluated on a coarse grid, interpolated.
        const CELL: usize = 16;
        let (gw, gh) = (
            image.width as usize / CELL + 2,
            image.height as usize / CELL + 2,
        );
        let grid: Vec<f32> = (0..gh * gw)
            .map(|i| {
                let (gu, gv) = ((i % gw * CELL) as f64 / w, (i / gw * CELL) as f64 / h);
                let field: f64 = self.brightness.iter().map(|b| b.at(gu, gv, t)).sum();
                (1.0 + a * field) as f32
            })
            .collect();
        let width = image.width as usize;
        for (i, px) in image.rgb.chunks_exact_mut(3).enumerate() {
            let (u, v) = (i % width, i / width);
            let (cu, cv) = (u / CELL, v / CELL);
            let (fu, fv) = (
                (u % CELL) as f32 / CELL as f32,
                (v % CELL) as f32 / CELL as f32,
            );
            let g = |du: usize, dv: usize| grid[(cv + dv) * gw + cu + du];
            let gain = (g(0, 0) * (1.0 - fu) + g(1, 0) * fu) * (1.0 - fv)
                + (g(0, 1) * (1.0 - fu) + g(1, 1) * fu) * fv;
            for (c, value) in px.iter_mut().enumerate() {
                let noise = if sigma > 0.0 {
                    sigma * self.fast_normal()
                } else {
                    0.0
                };
                let level = f32::from(*value) * gain * channel[c] as f32 + noise;
                *value = crate::render::to_level(level);
            }
        }
        image
    }

    /// A standard normal, approximately (the sum of four uniforms, rescaled): a
    /// pixel's noise needs its spread, not its tails, and a million a frame.
    fn fast_normal(&mut self) -> f32 {
        let bits = self.pixels.next_u64();
        let sum: u32 = (0..4).map(|k| ((bits >> (16 * k)) & 0xFFFF) as u32).sum();
        // Four U(0, 1): mean 2, variance 4/12.
        (sum as f32 / 65_535.0 - 2.0) * (3.0f32).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn feed(camera: &str, seed: u64) -> CameraFeed {
        let scenario = Scenario::parse(&format!("[camera]\n{camera}"), "t").unwrap();
        CameraFeed::new(&scenario, seed, 5_000_000).unwrap()
    }

    /// A thumbnail camera, for tests of timing that render hundreds of frames.
    const SMALL: &str = "width = 64\nheight = 48\nfx = 55\nfy = 55\ncx = 31.5\ncy = 23.5\n";

    /// Steps the feed over `seconds` with the body still; every frame handed over.
    fn run(feed: &mut CameraFeed, seconds: f64) -> Vec<Captured> {
        let body = na::Isometry3::translation(0.0, 0.0, 0.15);
        let mut out = Vec::new();
        for ms in 1..=(seconds * 1000.0) as u64 {
            feed.step(ms * 1000, &body, None);
            out.extend(feed.due(ms * 1000));
        }
        out
    }

    #[test]
    fn frames_come_at_the_frame_rate_and_the_latency_late() {
        let mut f = feed(
            &format!("{SMALL}fps = 15\nlatency_ms = 60\njitter_ms = 0\n"),
            1,
        );
        let frames = run(&mut f, 2.0);
        let truth = f.take_truth();
        assert_eq!(truth.len(), 31, "15 fps: at k/15 s for k = 0 … 30");
        for t in &truth {
            // On the first 1 ms step at or after k/15 s.
            let exact = f64::from(t.sequence - 1) * 1e6 / 15.0;
            assert!(t.exposure_us as f64 - exact <= 1000.0 && t.exposure_us as f64 >= exact);
            if let Some(at) = t.delivered_us {
                assert_eq!(at - t.exposure_us, 60_000);
            }
        }
        assert_eq!(frames.len(), 30, "the last is still on its way");
        assert!(
            frames
                .windows(2)
                .all(|w| w[1].sequence == w[0].sequence + 1)
        );
        assert!(
            frames.iter().all(|f| f.device_stamp_us.is_none()),
            "arrival stamps"
        );
    }

    #[test]
    fn device_stamps_are_the_exposure_on_the_cameras_clock() {
        let mut f = feed(
            &format!("{SMALL}stamp = \"device\"\ndevice_offset_ms = 30\n"),
            1,
        );
        let frames = run(&mut f, 1.0);
        let truth = f.take_truth();
        for frame in &frames {
            let t = truth.iter().find(|t| t.sequence == frame.sequence).unwrap();
            assert_eq!(
                frame.device_stamp_us,
                Some(5_000_000 + t.exposure_us + 30_000)
            );
        }
    }

    #[test]
    fn drops_and_stale_duplicates_come_at_their_rates_and_the_truth_marks_them() {
        let mut f = feed(
            &format!(
                "{SMALL}fps = 30\ndrop_probability = 0.1\nstale_probability = 0.1\nstale_max_ms = 500\n"
            ),
            3,
        );
        let frames = run(&mut f, 20.0);
        let truth = f.take_truth();
        let dropped = truth.iter().filter(|t| t.delivered_us.is_none()).count();
        let stale = truth.iter().filter(|t| t.replaced_by.is_some()).count();
        let n = truth.len() as f64;
        assert!((dropped as f64 / n - 0.1).abs() < 0.03, "{dropped} of {n}");
        assert!((stale as f64 / n - 0.09).abs() < 0.03, "{stale} of {n}");
        // A duplicate carries its old sequence number; never older than allowed.
        let mut newest = 0;
        let mut repeats = 0;
        for frame in &frames {
            if frame.sequence <= newest {
                repeats += 1;
                let original = truth.iter().find(|t| t.sequence == frame.sequence).unwrap();
                assert!(frame.deliver_us - original.exposure_us <= 500_000 + 60_000 + 20_000);
            }
            newest = newest.max(frame.sequence);
        }
        assert!(repeats > 0 && repeats <= stale);
    }

    #[test]
    fn the_same_seed_gives_the_same_frames_and_another_seed_other_noise() {
        let a = run(&mut feed(SMALL, 7), 0.5);
        let b = run(&mut feed(SMALL, 7), 0.5);
        let c = run(&mut feed(SMALL, 8), 0.5);
        assert_eq!(a, b);
        assert_ne!(a[0].image, c[0].image);
    }

    #[test]
    fn without_errors_the_frame_is_the_exact_render() {
        let spec = format!(
            "{SMALL}noise_sigma = 0\nbrightness_variation = 0\nwhite_balance_variation = 0\n"
        );
        let mut f = feed(&spec, 1);
        let frames = run(&mut f, 0.2);
        let scenario = Scenario::parse(&format!("[camera]\n{spec}"), "t").unwrap();
        let renderer = Renderer::new(CameraModel::new(scenario.camera.as_ref().unwrap()));
        let exact = renderer.render(
            &Scene::new(&scenario),
            &na::Isometry3::translation(0.0, 0.0, 0.15),
            None,
        );
        assert_eq!(*frames[0].image, exact);
        // With noise, the spread is the configured one.
        let mut f = feed(
            &format!(
                "{SMALL}noise_sigma = 4\nbrightness_variation = 0\nwhite_balance_variation = 0\n"
            ),
            1,
        );
        let noisy = run(&mut f, 0.2);
        let diffs: Vec<f64> = noisy[0]
            .image
            .rgb
            .iter()
            .zip(&exact.rgb)
            .map(|(a, b)| f64::from(*a) - f64::from(*b))
            .collect();
        let sd = (diffs.iter().map(|d| d * d).sum::<f64>() / diffs.len() as f64).sqrt();
        assert!((sd - 4.0).abs() < 0.3, "noise {sd}");
    }
}
