//! Camera frames on the onboard computer: the frame every source hands over
//! ([`Frame`]) and the one interface every source has ([`FrameSource`]): the HIL's
//! camera stream ([`StreamCamera`]: docs/camera.md, over TCP), a V4L2 camera (the
//! board's without OpenCV, `V4l2Camera`, the `v4l2` feature; else OpenCV's), and,
//! with OpenCV (the `opencv` feature), a video file and a folder of images. Each frame
//! carries the onboard clock's reading when it arrived, and the camera's own stamp of
//! its exposure where the source has one.
//!
//! A source is named by one string ([`SourceSpec::parse`]): `tcp:HOST:PORT` (a camera
//! stream), `v4l2:N` or `/dev/videoN` (a V4L2 camera), a folder (its images, sorted
//! by name) or a file (a video).

use std::fmt;
use std::io;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::Duration;

use untether_core::camera::{HeaderError, PixelFormat};

mod onboard;
mod pairing;
mod stored;
mod stream;
mod v4l2;

#[cfg(feature = "opencv")]
mod capture;

#[cfg(feature = "opencv")]
pub use capture::{IMAGE_EXTENSIONS, ImageFolder, VideoCapture};
pub use onboard::{CameraSummary, CameraThread, GroundWatch, OnboardCamera, calibration, jpeg};
pub use pairing::{
    Paired, PairedFrame, Pairing, PairingCounts, RECENT_FRAMES, StaleWatch, Staleness, StampKind,
    StampLag,
};
pub use stored::{BadCalibration, read_lens, read_mount, read_stamp_lag};
pub use stream::StreamCamera;
pub use untether_core::camera::{Lens, Mount};
#[cfg(feature = "v4l2")]
pub use v4l2::V4l2Camera;
pub use v4l2::yuyv_to_rgb;

/// One camera frame, as the camera gave it, stamped on arrival.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Frame {
    /// The camera's frame counter (a stale duplicate repeats an old one); a file
    /// source counts from 1.
    pub sequence: u32,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// The pixel layout.
    pub format: PixelFormat,
    /// The pixels, rows top to bottom.
    pub pixels: Vec<u8>,
    /// The onboard clock when the frame arrived, µs.
    pub arrival_us: u64,
    /// The exposure's stamp on the camera's clock, µs, if the camera gives one (a
    /// video file: its presentation time).
    pub device_stamp_us: Option<u64>,
    /// The file it was read from (a folder of images), to name it in reports.
    pub file: Option<PathBuf>,
}

impl Frame {
    /// A name for reports: the file's name, else the frame's counter.
    pub fn name(&self) -> String {
        match self.file.as_ref().and_then(|f| f.file_name()) {
            Some(name) => name.to_string_lossy().into_owned(),
            None => format!("frame {}", self.sequence),
        }
    }
}

/// Why a camera gave no frame.
#[derive(Debug, thiserror::Error)]
pub enum CameraError {
    /// A read or a socket operation failed.
    #[error("camera {source_name}: {error}")]
    Io {
        /// The source.
        source_name: String,
        /// Why.
        error: io::Error,
    },
    /// A frame header broke the format: the stream cannot be followed past it.
    #[error("camera {source_name}: frame {after} is not a camera frame: {why}")]
    BadFrame {
        /// The source.
        source_name: String,
        /// Frames read before it.
        after: u64,
        /// What is wrong.
        why: HeaderError,
    },
    /// The camera cannot be opened, or gave something that is not a frame.
    #[error("camera {source_name}: {why}")]
    Unusable {
        /// The source.
        source_name: String,
        /// What is wrong.
        why: String,
    },
    /// The camera closed its stream, or a file source has no more frames.
    #[error("camera {source_name}: the stream ended")]
    Ended {
        /// The source.
        source_name: String,
    },
}

impl From<CameraError> for io::Error {
    fn from(e: CameraError) -> io::Error {
        let kind = match &e {
            CameraError::Io { error, .. } => error.kind(),
            CameraError::BadFrame { .. } | CameraError::Unusable { .. } => {
                io::ErrorKind::InvalidData
            }
            CameraError::Ended { .. } => io::ErrorKind::UnexpectedEof,
        };
        io::Error::new(kind, e)
    }
}

/// Consecutive frames with one counter and the same pixels after which a camera is
/// frozen (3 s at 15 fps).
pub const FROZEN_FRAMES: u32 = 45;

/// Notices a frozen camera: one that hands over the same frame again and again.
#[derive(Clone, Debug, Default)]
pub struct FreezeWatch {
    last: Option<(u32, u64)>,
    repeats: u32,
}

impl FreezeWatch {
    /// Watches `frame`; an error once the same frame came [`FROZEN_FRAMES`] times
    /// in a row.
    pub fn watch(&mut self, frame: &Frame, source: &str) -> Result<(), CameraError> {
        use std::hash::{Hash, Hasher};
        let mut h = std::collections::hash_map::DefaultHasher::new();
        frame.pixels.hash(&mut h);
        let this = (frame.sequence, h.finish());
        if self.last == Some(this) {
            self.repeats += 1;
        } else {
            self.repeats = 1;
            self.last = Some(this);
        }
        if self.repeats >= FROZEN_FRAMES {
            return Err(CameraError::Unusable {
                source_name: source.to_string(),
                why: format!(
                    "frozen: frame {} came {} times in a row",
                    frame.sequence, self.repeats
                ),
            });
        }
        Ok(())
    }
}

/// What every camera source does: hand over its next frame.
pub trait FrameSource: Send {
    /// The next frame, waiting up to `wait` for it; `Ok(None)` if none came in time,
    /// [`CameraError::Ended`] once there will be no more. `onboard_us` reads the
    /// onboard clock: a frame's arrival stamp is its reading when the frame is in.
    fn next_frame(
        &mut self,
        onboard_us: &dyn Fn() -> u64,
        wait: Duration,
    ) -> Result<Option<Frame>, CameraError>;

    /// What the source is, for messages.
    fn describe(&self) -> String;

    /// The onboard clock up to which the source has handed over every frame it
    /// will give, if it says (a lock-step HIL's sync marks): `next_frame` returns at
    /// each such mark. `None` for a camera that does not know (any real one).
    fn synced(&self) -> Option<u64> {
        None
    }
}

/// Where frames come from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum SourceSpec {
    /// A camera stream (docs/camera.md): the HIL's camera, or an adapter's.
    Stream(SocketAddr),
    /// A V4L2 camera by index (`/dev/videoN`).
    V4l2(u32),
    /// A video file.
    Video(PathBuf),
    /// A folder of images, sorted by name.
    Images(PathBuf),
}

impl fmt::Display for SourceSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SourceSpec::Stream(at) => write!(f, "tcp:{at}"),
            SourceSpec::V4l2(n) => write!(f, "v4l2:{n}"),
            SourceSpec::Video(p) => write!(f, "video {}", p.display()),
            SourceSpec::Images(p) => write!(f, "images in {}", p.display()),
        }
    }
}

impl SourceSpec {
    /// Reads a source's name: `tcp:HOST:PORT`, `v4l2:N`, `/dev/videoN`, a folder, or
    /// a file.
    pub fn parse(text: &str) -> Result<SourceSpec, String> {
        if let Some(at) = text.strip_prefix("tcp:") {
            return at.parse().map(SourceSpec::Stream).map_err(|_| {
                format!("camera {text:?}: expected tcp:HOST:PORT, e.g. tcp:127.0.0.1:7702")
            });
        }
        let index = text
            .strip_prefix("v4l2:")
            .or_else(|| text.strip_prefix("/dev/video"));
        if let Some(n) = index {
            return n.parse().map(SourceSpec::V4l2).map_err(|_| {
                format!("camera {text:?}: expected v4l2:N or /dev/videoN, N a device number")
            });
        }
        let path = Path::new(text);
        if path.is_dir() {
            Ok(SourceSpec::Images(path.to_path_buf()))
        } else if path.is_file() {
            Ok(SourceSpec::Video(path.to_path_buf()))
        } else {
            Err(format!(
                "camera {text:?}: no such folder or file (a source is tcp:HOST:PORT, \
                 v4l2:N, /dev/videoN, a folder of images or a video file)"
            ))
        }
    }

    /// Opens the source.
    pub fn open(&self) -> Result<Box<dyn FrameSource>, CameraError> {
        match self {
            SourceSpec::Stream(at) => Ok(Box::new(StreamCamera::connect(
                *at,
                Duration::from_secs(5),
            )?)),
            #[cfg(feature = "v4l2")]
            SourceSpec::V4l2(n) => Ok(Box::new(V4l2Camera::open(*n)?)),
            #[cfg(all(feature = "opencv", not(feature = "v4l2")))]
            SourceSpec::V4l2(n) => Ok(Box::new(VideoCapture::v4l2(*n)?)),
            #[cfg(feature = "opencv")]
            SourceSpec::Video(path) => Ok(Box::new(VideoCapture::file(path)?)),
            #[cfg(feature = "opencv")]
            SourceSpec::Images(dir) => Ok(Box::new(ImageFolder::open(dir)?)),
            #[cfg(not(feature = "opencv"))]
            other => Err(CameraError::Unusable {
                source_name: other.to_string(),
                why: "this build has no OpenCV (the `opencv` feature) to read it".into(),
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sources_are_named_by_one_string() {
        assert_eq!(
            SourceSpec::parse("tcp:127.0.0.1:7702"),
            Ok(SourceSpec::Stream("127.0.0.1:7702".parse().unwrap()))
        );
        assert_eq!(SourceSpec::parse("v4l2:2"), Ok(SourceSpec::V4l2(2)));
        assert_eq!(SourceSpec::parse("/dev/video0"), Ok(SourceSpec::V4l2(0)));
        let dir = std::env::temp_dir();
        assert_eq!(
            SourceSpec::parse(dir.to_str().unwrap()),
            Ok(SourceSpec::Images(dir.clone()))
        );
        let e = SourceSpec::parse("tcp:nowhere").unwrap_err();
        assert!(e.contains("expected tcp:HOST:PORT"), "{e}");
        let e = SourceSpec::parse("/no/such/thing").unwrap_err();
        assert!(e.contains("no such folder or file"), "{e}");
        assert!(
            SourceSpec::parse("v4l2:x")
                .unwrap_err()
                .contains("device number")
        );
    }

    #[test]
    fn a_camera_repeating_one_frame_is_frozen_and_stale_duplicates_are_not() {
        let frame = |sequence: u32, v: u8| Frame {
            sequence,
            width: 1,
            height: 1,
            format: PixelFormat::Grey8,
            pixels: vec![v],
            arrival_us: 0,
            device_stamp_us: None,
            file: None,
        };
        let mut watch = FreezeWatch::default();
        for i in 0..100 {
            // A stale duplicate now and then, between fresh frames.
            watch.watch(&frame(i, 1), "cam").unwrap();
            watch.watch(&frame(i.saturating_sub(3), 1), "cam").unwrap();
        }
        for _ in 1..FROZEN_FRAMES {
            watch.watch(&frame(500, 9), "cam").unwrap();
        }
        let e = watch.watch(&frame(500, 9), "cam").unwrap_err().to_string();
        assert!(
            e.contains("camera cam: frozen: frame 500 came 45 times"),
            "{e}"
        );
    }

    #[test]
    fn a_frame_is_named_by_its_file_or_its_counter() {
        let mut f = Frame {
            sequence: 7,
            width: 1,
            height: 1,
            format: PixelFormat::Grey8,
            pixels: vec![0],
            arrival_us: 0,
            device_stamp_us: None,
            file: None,
        };
        assert_eq!(f.name(), "frame 7");
        f.file = Some(PathBuf::from("/a/left02.jpg"));
        assert_eq!(f.name(), "left02.jpg");
    }
}
