//! The onboard camera's thread: it reads frames from the source as they come, pairs
//! each with the body pose of its exposure ([`Pairing`]), and records what became
//! of it (`/camera/frame`), the camera's pose then (`/camera/tf`), and at the
//! configured rate the frame itself as JPEG (`/camera/image`) beside the intrinsic
//! calibration (`/camera/calibration`). It never holds up the control loop: it
//! reads the pose history the loop writes, and hands the recorder entries it may
//! drop.
//!
//! (Past 600 lines: the reader, the pairing and what each frame feeds, the line
//! and the ground map, share one loop over the frames.)

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use nalgebra as na;
use untether_core::camera::PixelFormat;
use untether_recording::foxglove::{
    CAMERA_FRAME, CameraCalibration, CompressedImage, FrameTransform, Pose, Time, WORLD_FRAME,
};
use untether_recording::messages::{CameraFrame, LineSeen};

use super::{
    Frame, FrameSource, FreezeWatch, Lens, Mount, Paired, PairedFrame, Pairing, PairingCounts,
    StampLag,
};
use crate::estimate::PoseHistory;
use crate::mapping::{Grid, GroundMap, rectify};
use crate::planning::Clearance;
use crate::record::{CameraEntry, Entry, Sink};
use crate::tick::SharedNavigator;
use crate::vision::follow::{LinePath, on_ground};
use crate::vision::line::{LineDetector, LineParams};
use untether_core::Isometry3;

/// Longest a frame waits for the control loop's estimate to reach its exposure.
pub const POSE_WAIT: Duration = Duration::from_millis(200);

/// What the camera thread runs with.
pub struct OnboardCamera {
    /// Where frames come from.
    pub source: Box<dyn FrameSource>,
    /// How late its stamps are.
    pub lag: StampLag,
    /// Its optics, recorded beside its images.
    pub lens: Option<Lens>,
    /// Where it sits on the body.
    pub mount: Option<Mount>,
    /// Frames recorded a second; 0: none.
    pub record_hz: f64,
    /// Their JPEG quality, 1–100.
    pub jpeg_quality: u8,
    /// Whether a frame waits for a pairing still busy with earlier ones instead of
    /// being dropped: paced by the robot (lock-step) nothing is lost, and the HIL
    /// waits; on the wall clock a late stamp would be worse than a lost frame.
    pub wait_when_busy: bool,
    /// The path the painted line is cast onto, if the camera watches for one (its
    /// lens and mount known): each frame paired with its pose extends it.
    pub line: Option<Arc<Mutex<LinePath>>>,
    /// The band the line is read in: its middle row, a fraction of the image's
    /// height from the top (`camera.line_band`).
    pub line_band: f64,
    /// The ground's height in the estimate's world under the planted feet
    /// ([`crate::estimate::Estimated::ground_z`]), as `f64` bits, kept by the loop:
    /// the plane the line is cast onto.
    pub ground_z: Arc<AtomicU64>,
    /// The onboard clock up to which every frame the source gave has been paired
    /// and looked at, by the source's sync marks (a lock-step HIL's); 0 without.
    pub seen_through: Arc<AtomicU64>,
    /// The ground map the frames are rectified into, if one is drawn (its lens
    /// and mount known).
    pub ground: Option<GroundWatch>,
}

/// What the camera draws the ground map with.
pub struct GroundWatch {
    /// The map, shared with those who plan on it.
    pub map: Arc<Mutex<GroundMap>>,
    /// How far from the camera the ground is mapped, m.
    pub range: f64,
    /// Maps recorded a second (`/map`); 0: none.
    pub record_hz: f64,
    /// The navigation planning on the map, told of each frame blended in.
    pub navigation: Option<SharedNavigator>,
}

/// The ground map drawn from the frames paired with their pose.
struct GroundSight {
    lens: Lens,
    optical: Isometry3,
    map: Arc<Mutex<GroundMap>>,
    grid: Grid,
    range: f64,
    ground_z: Arc<AtomicU64>,
    every_us: Option<u64>,
    last_us: Option<u64>,
    navigation: Option<SharedNavigator>,
}

impl GroundSight {
    /// Rectifies a posed RGB frame onto the map and blends it in, and tells the
    /// navigation; the map to record when one is due, and the plan when it was
    /// made again.
    fn see(&mut self, paired: &PairedFrame) -> Drawn {
        let mut drawn = Drawn::default();
        let frame = &paired.frame;
        if frame.format != PixelFormat::Rgb8 {
            return drawn;
        }
        let camera = paired.body * self.optical;
        let ground_z = f64::from_bits(self.ground_z.load(Ordering::Relaxed));
        let overhead = match rectify(
            &frame.pixels,
            &self.lens,
            &camera,
            ground_z,
            &self.grid,
            self.range,
        ) {
            Ok(o) => o,
            Err(e) => {
                tracing::warn!("map: frame {}: {e}", frame.sequence);
                return drawn;
            }
        };
        let exposure = paired.exposure.micros();
        let Ok(mut map) = self.map.lock() else {
            return drawn;
        };
        map.blend(&overhead, exposure);
        if let Some(slot) = &self.navigation {
            drawn.plan = navigate(slot, &map, exposure);
        }
        let due = self
            .every_us
            .is_some_and(|every| self.last_us.is_none_or(|last| exposure >= last + every));
        if due {
            self.last_us = Some(exposure);
            drawn.map = Some(map.to_grid(WORLD_FRAME));
        }
        drawn
    }
}

/// Tells the navigation in `slot` of `map`, which took a frame exposed at
/// `exposure` (µs): its clearance made again when due and its plan when needed,
/// both without holding the navigator, which the control loop takes each step
/// from; the plan to record when one was made.
fn navigate(
    slot: &SharedNavigator,
    map: &GroundMap,
    exposure: u64,
) -> Option<untether_recording::foxglove::PosesInFrame> {
    let params = {
        let held = slot.lock().ok()?;
        let navigator = held.as_ref()?;
        navigator
            .clearance_due(exposure)
            .then(|| navigator.params().clearance)
    };
    let fresh = params.map(|p| Clearance::from_map(map, &p));
    let job = slot.lock().ok()?.as_mut()?.replan_job(fresh, exposure)?;
    let planned = job.plan();
    let mut held = slot.lock().ok()?;
    let navigator = held.as_mut()?;
    let r = navigator.replanned(job, planned);
    match &r.outcome {
        Ok(cycles) => tracing::info!(
            "navigate: planned {cycles} cycles to the goal ({}) in {:.1} ms",
            r.why,
            r.seconds * 1e3
        ),
        Err(e) => tracing::warn!("navigate: {e} ({})", r.why),
    }
    Some(navigator.footholds(WORLD_FRAME, exposure))
}

/// What a frame added to the ground map, to record.
#[derive(Default)]
struct Drawn {
    /// The map, when one is due.
    map: Option<untether_recording::foxglove::Grid>,
    /// The plan, when it was made again.
    plan: Option<untether_recording::foxglove::PosesInFrame>,
}

/// The line detector on the frames paired with their pose, and the path on the
/// ground it extends.
struct LineSight {
    detector: LineDetector,
    lens: Lens,
    optical: Isometry3,
    path: Arc<Mutex<LinePath>>,
    ground_z: Arc<AtomicU64>,
}

impl LineSight {
    /// Looks for the line in a posed frame; what it saw, cast onto the ground and
    /// offered to the path.
    fn see(&mut self, paired: &PairedFrame) -> Option<LineSeen> {
        let frame = &paired.frame;
        let sighting = self.detector.detect_frame(frame).ok()?;
        let mut seen = LineSeen {
            lines: sighting.lines,
            threshold: sighting.threshold,
            offset_px: None,
            slant: None,
            rows: None,
            ground: None,
            taken: None,
        };
        let Some(line) = sighting.line else {
            return Some(seen);
        };
        (seen.offset_px, seen.slant, seen.rows) =
            (Some(line.offset_px), Some(line.slant), Some(line.rows));
        let segment = on_ground(
            &line,
            self.detector.band(frame.height as usize),
            frame.width as usize,
            &self.lens,
            &(paired.body * self.optical),
            f64::from_bits(self.ground_z.load(Ordering::Relaxed)),
        );
        if let Some([near, far]) = segment {
            seen.ground = Some([[near.x, near.y], [far.x, far.y]]);
            if let Ok(mut path) = self.path.lock() {
                seen.taken = Some(path.extend(paired.exposure, [near, far]));
            }
        }
        Some(seen)
    }
}

/// What the camera thread did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CameraSummary {
    /// Frames read.
    pub frames: u64,
    /// What the pairing made of them.
    pub pairing: PairingCounts,
    /// Frames recorded as images.
    pub images: u64,
    /// Frames dropped on arrival because the pairing was still busy with earlier
    /// ones.
    pub busy: u64,
    /// Why the camera stopped before the run did, if it did.
    pub failed: Option<String>,
}

impl CameraSummary {
    /// One line for the run's summary.
    pub fn line(&self) -> String {
        let mut line = format!(
            "camera: {} frames ({} more dropped while busy), {} paired with their exposure's pose, {} stale left out, {} without a pose, {} recorded",
            self.frames,
            self.busy,
            self.pairing.posed,
            self.pairing.stale,
            self.pairing.unposed,
            self.images
        );
        if let Some(why) = &self.failed {
            line.push_str(&format!("; stopped: {why}"));
        }
        line
    }
}

/// The running camera thread.
pub struct CameraThread {
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<CameraSummary>>,
}

impl CameraThread {
    /// Starts reading `camera`: `onboard_us` reads the onboard clock (the
    /// arrival stamp of a frame without a clock mark), `poses` is the control
    /// loop's history, `sink` the recorder's, if it records.
    pub fn spawn(
        camera: OnboardCamera,
        onboard_us: Arc<dyn Fn() -> u64 + Send + Sync>,
        poses: PoseHistory,
        sink: Option<Sink>,
    ) -> std::io::Result<CameraThread> {
        let stop = Arc::new(AtomicBool::new(false));
        let stopped = Arc::clone(&stop);
        let handle = std::thread::Builder::new()
            .name("camera".into())
            .spawn(move || read(camera, &*onboard_us, poses, sink, &stopped))?;
        Ok(CameraThread {
            stop,
            handle: Some(handle),
        })
    }

    /// Stops the thread and says what it did.
    pub fn finish(mut self) -> CameraSummary {
        self.stop.store(true, Ordering::Relaxed);
        let failed = || CameraSummary {
            failed: Some("the camera thread panicked".into()),
            ..CameraSummary::default()
        };
        match self.handle.take() {
            Some(handle) => handle.join().unwrap_or_else(|_| failed()),
            None => failed(),
        }
    }
}

impl Drop for CameraThread {
    /// A run that ends by an error still stops its camera thread.
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

/// Frames read but not yet paired: a slow pairing or compression drops the newest
/// (counted) rather than stamping the later frames late.
const READ_QUEUE: usize = 8;

fn read(
    camera: OnboardCamera,
    onboard_us: &(dyn Fn() -> u64 + Sync),
    poses: PoseHistory,
    sink: Option<Sink>,
    stop: &AtomicBool,
) -> CameraSummary {
    let OnboardCamera {
        mut source,
        lag,
        lens,
        mount,
        record_hz,
        jpeg_quality,
        wait_when_busy,
        line,
        line_band,
        ground_z,
        seen_through,
        ground,
    } = camera;
    let name = source.describe();
    let (send, frames) = std::sync::mpsc::sync_channel(READ_QUEUE);
    let busy = std::sync::atomic::AtomicU64::new(0);
    std::thread::scope(|scope| {
        // The reader stamps each frame as it comes, whatever the pairing is doing.
        scope.spawn(|| {
            let mut synced = None;
            while !stop.load(Ordering::Relaxed) {
                match source.next_frame(onboard_us, Duration::from_millis(50)) {
                    Ok(Some(frame)) if wait_when_busy => {
                        if send.send(Ok(Read::Frame(frame))).is_err() {
                            return;
                        }
                    }
                    Ok(Some(frame)) => match send.try_send(Ok(Read::Frame(frame))) {
                        Ok(()) => {}
                        Err(std::sync::mpsc::TrySendError::Full(_)) => {
                            busy.fetch_add(1, Ordering::Relaxed);
                        }
                        Err(std::sync::mpsc::TrySendError::Disconnected(_)) => return,
                    },
                    Ok(None) => {}
                    Err(e) => {
                        let _ = send.send(Err(e));
                        return;
                    }
                }
                // A sync mark goes after the frames before it, and is never dropped.
                if source.synced() != synced {
                    synced = source.synced();
                    if let Some(t) = synced
                        && send.send(Ok(Read::Synced(t))).is_err()
                    {
                        return;
                    }
                }
            }
        });
        // Taken by value: once the pairing ends, the reader's next hand-over fails
        // and it stops too, even when it waits on a full queue.
        let mut summary = pair_and_record(
            frames,
            &name,
            Pairing::new(lag, poses),
            (lens, mount, record_hz, jpeg_quality),
            LineWatch {
                path: line,
                band: line_band,
                ground_z,
                seen_through,
                ground,
            },
            sink,
            stop,
        );
        summary.busy = busy.load(Ordering::Relaxed);
        summary
    })
}

/// What the reader hands the pairing, in order.
enum Read {
    /// A frame.
    Frame(Frame),
    /// The source's sync mark: every frame up to this onboard clock was handed.
    Synced(u64),
}

/// What the pairing watches the line with, and how far it has looked.
struct LineWatch {
    /// The path to cast the line onto, if the camera looks for one.
    path: Option<Arc<Mutex<LinePath>>>,
    /// The band's middle row, a fraction of the height.
    band: f64,
    /// The ground's height, `f64` bits.
    ground_z: Arc<AtomicU64>,
    /// The onboard clock up to which every frame was looked at.
    seen_through: Arc<AtomicU64>,
    /// The ground map to draw, if any.
    ground: Option<GroundWatch>,
}

fn pair_and_record(
    frames: std::sync::mpsc::Receiver<Result<Read, super::CameraError>>,
    name: &str,
    mut pairing: Pairing,
    (lens, mount, record_hz, jpeg_quality): (Option<Lens>, Option<Mount>, f64, u8),
    watch: LineWatch,
    sink: Option<Sink>,
    stop: &AtomicBool,
) -> CameraSummary {
    let mut freeze = FreezeWatch::default();
    let LineWatch {
        path: line,
        band: line_band,
        ground_z,
        seen_through,
        ground,
    } = watch;
    let mut ground = match (ground, lens, mount) {
        (Some(g), Some(lens), Some(mount)) => {
            let grid = g.map.lock().map(|m| *m.grid()).ok();
            grid.map(|grid| GroundSight {
                lens,
                optical: mount.optical_in_body(),
                map: g.map,
                grid,
                range: g.range,
                ground_z: Arc::clone(&ground_z),
                every_us: (g.record_hz > 0.0).then(|| (1e6 / g.record_hz) as u64),
                last_us: None,
                navigation: g.navigation,
            })
        }
        _ => None,
    };
    let mut sight = match (line, lens, mount) {
        (Some(path), Some(lens), Some(mount)) => Some(LineSight {
            detector: LineDetector::new(LineParams {
                band_centre: line_band,
                ..LineParams::default()
            }),
            lens,
            optical: mount.optical_in_body(),
            path,
            ground_z,
        }),
        _ => None,
    };
    let mut summary = CameraSummary::default();
    let mut last_image: Option<u64> = None;
    let optical = mount.map(|m| m.optical_in_body());
    let every_us = (record_hz > 0.0).then(|| (1e6 / record_hz) as u64);
    let mut frozen = false;
    while !stop.load(Ordering::Relaxed) {
        let frame = match frames.recv_timeout(Duration::from_millis(50)) {
            Ok(Ok(Read::Frame(frame))) => frame,
            Ok(Ok(Read::Synced(t))) => {
                seen_through.store(t, Ordering::Release);
                continue;
            }
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => continue,
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => break,
            Ok(Err(e)) => {
                tracing::error!("{e}: the run goes on without the camera");
                summary.failed = Some(e.to_string());
                break;
            }
        };
        summary.frames += 1;
        match freeze.watch(&frame, name) {
            Err(e) if !frozen => {
                tracing::warn!("{e}");
                frozen = true;
            }
            Err(_) => {}
            Ok(()) => frozen = false,
        }
        let exposure = pairing.exposure(&frame).micros();
        let paired = pairing.pair(frame, POSE_WAIT);
        let line = match (&mut sight, &paired) {
            (Some(sight), Paired::Posed(p)) => sight.see(p),
            _ => None,
        };
        let drawn = match (&mut ground, &paired) {
            (Some(ground), Paired::Posed(p)) => ground.see(p),
            _ => Drawn::default(),
        };
        let Some(sink) = &sink else {
            continue;
        };
        if let Some(grid) = drawn.map {
            sink.record(Entry::Camera(Box::new(CameraEntry::Map(grid))));
        }
        if let Some(plan) = drawn.plan {
            sink.record(Entry::Camera(Box::new(CameraEntry::Plan(plan))));
        }
        let (frame, outcome, why, body) = match paired {
            Paired::Posed(p) => (p.frame, "posed", None, Some(p.body.cast::<f64>())),
            Paired::Stale(frame, why) => (frame, "stale", Some(why.to_string()), None),
            Paired::Unposed(frame, why) => (frame, "unposed", Some(why.to_string()), None),
        };
        let camera_pose = body.zip(optical).map(|(b, o)| b * o);
        sink.record(Entry::Camera(Box::new(CameraEntry::Frame(CameraFrame {
            sequence: frame.sequence,
            arrival_us: frame.arrival_us,
            device_stamp_us: frame.device_stamp_us,
            exposure_us: exposure,
            outcome: outcome.into(),
            why,
            body: body.as_ref().map(pose),
            camera: camera_pose.as_ref().map(pose),
            line,
        }))));
        if let Some(c) = &camera_pose {
            let p = pose(c);
            sink.record(Entry::Camera(Box::new(CameraEntry::Transform(
                FrameTransform {
                    timestamp: Time::from_micros(exposure),
                    parent_frame_id: WORLD_FRAME.into(),
                    child_frame_id: CAMERA_FRAME.into(),
                    translation: p.position,
                    rotation: p.orientation,
                },
            ))));
        }
        let due =
            every_us.is_some_and(|every| last_image.is_none_or(|last| exposure >= last + every));
        if due && outcome == "posed" {
            match jpeg(&frame, jpeg_quality) {
                Ok(data) => {
                    last_image = Some(exposure);
                    summary.images += 1;
                    sink.record(Entry::Camera(Box::new(CameraEntry::Image(
                        CompressedImage {
                            timestamp: Time::from_micros(exposure),
                            frame_id: CAMERA_FRAME.into(),
                            data,
                            format: "jpeg".into(),
                        },
                    ))));
                    if let Some(lens) = &lens {
                        sink.record(Entry::Camera(Box::new(CameraEntry::Calibration(
                            calibration(lens, exposure),
                        ))));
                    }
                }
                Err(e) => tracing::warn!("camera {name}: frame {}: {e}", frame.sequence),
            }
        }
    }
    summary.pairing = pairing.counts();
    summary
}

/// A pose as Foxglove gives it.
fn pose(p: &na::Isometry3<f64>) -> Pose {
    let t = p.translation.vector;
    let q = p.rotation.quaternion();
    Pose::from_wxyz([t.x, t.y, t.z], [q.w, q.i, q.j, q.k])
}

/// The intrinsics as Foxglove's camera calibration, at `micros`.
pub fn calibration(lens: &Lens, micros: u64) -> CameraCalibration {
    CameraCalibration::pinhole(
        micros,
        (lens.width, lens.height),
        [lens.fx, lens.fy, lens.cx, lens.cy],
        lens.distortion,
    )
}

/// The frame as a JPEG.
pub fn jpeg(frame: &Frame, quality: u8) -> Result<Vec<u8>, String> {
    let (Ok(w), Ok(h)) = (u16::try_from(frame.width), u16::try_from(frame.height)) else {
        return Err(format!(
            "{} × {} pixels: larger than a JPEG holds",
            frame.width, frame.height
        ));
    };
    let color = match frame.format {
        PixelFormat::Rgb8 => jpeg_encoder::ColorType::Rgb,
        PixelFormat::Grey8 => jpeg_encoder::ColorType::Luma,
    };
    let mut out = Vec::new();
    jpeg_encoder::Encoder::new(&mut out, quality)
        .encode(&frame.pixels, w, h, color)
        .map_err(|e| format!("JPEG: {e}"))?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_becomes_a_jpeg_of_its_size() {
        let frame = Frame {
            sequence: 1,
            width: 16,
            height: 8,
            format: PixelFormat::Rgb8,
            pixels: (0..16 * 8 * 3).map(|i| (i % 251) as u8).collect(),
            arrival_us: 0,
            device_stamp_us: None,
            file: None,
        };
        let data = jpeg(&frame, 80).unwrap();
        assert_eq!(&data[..2], &[0xff, 0xd8], "a JPEG's start of image");
        // The frame header (SOF0) carries the height and width.
        let sof = data.windows(2).position(|w| w == [0xff, 0xc0]).unwrap();
        assert_eq!(&data[sof + 5..sof + 9], &[0, 8, 0, 16]);
    }
}
