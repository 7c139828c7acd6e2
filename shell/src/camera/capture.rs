//! Frame sources read with OpenCV: a folder of images (sorted by name), a video file
//! and a V4L2 camera. Every frame is handed over as RGB8.

use std::path::{Path, PathBuf};
use std::time::Duration;

use opencv::core::Mat;
use opencv::prelude::*;
use opencv::{imgcodecs, imgproc, videoio};
use untether_core::camera::PixelFormat;

use super::{CameraError, Frame, FrameSource};

/// The image files OpenCV reads, by extension.
pub const IMAGE_EXTENSIONS: [&str; 8] = ["png", "jpg", "jpeg", "bmp", "pgm", "ppm", "tif", "tiff"];

/// An 8-bit BGR (or grey) image as RGB8 pixels.
fn rgb_pixels(image: &Mat) -> Result<(u32, u32, Vec<u8>), opencv::Error> {
    let mut rgb = Mat::default();
    let code = if image.channels() == 1 {
        imgproc::COLOR_GRAY2RGB
    } else {
        imgproc::COLOR_BGR2RGB
    };
    imgproc::cvt_color_def(image, &mut rgb, code)?;
    let size = rgb.size()?;
    let pixels = rgb.data_bytes()?.to_vec();
    Ok((size.width as u32, size.height as u32, pixels))
}

/// The images in a folder, one frame each, sorted by file name.
pub struct ImageFolder {
    dir: PathBuf,
    files: Vec<PathBuf>,
    next: usize,
}

impl ImageFolder {
    /// The images in `dir` (by extension: [`IMAGE_EXTENSIONS`]); an error if it
    /// cannot be read or holds none.
    pub fn open(dir: &Path) -> Result<ImageFolder, CameraError> {
        let unusable = |why: String| CameraError::Unusable {
            source_name: dir.display().to_string(),
            why,
        };
        let entries = std::fs::read_dir(dir).map_err(|e| unusable(e.to_string()))?;
        let mut files: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.extension()
                    .and_then(|e| e.to_str())
                    .is_some_and(|e| IMAGE_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
            })
            .collect();
        files.sort();
        if files.is_empty() {
            return Err(unusable(format!(
                "no images ({})",
                IMAGE_EXTENSIONS.map(|e| format!(".{e}")).join(", ")
            )));
        }
        Ok(ImageFolder {
            dir: dir.to_path_buf(),
            files,
            next: 0,
        })
    }

    /// The files, in the order they are handed over.
    pub fn files(&self) -> &[PathBuf] {
        &self.files
    }
}

impl FrameSource for ImageFolder {
    fn next_frame(
        &mut self,
        onboard_us: &dyn Fn() -> u64,
        _wait: Duration,
    ) -> Result<Option<Frame>, CameraError> {
        let Some(path) = self.files.get(self.next).cloned() else {
            return Err(CameraError::Ended {
                source_name: self.describe(),
            });
        };
        self.next += 1;
        let unreadable = || CameraError::Unusable {
            source_name: path.display().to_string(),
            why: "not an image OpenCV can read".into(),
        };
        let image = imgcodecs::imread(&path, imgcodecs::IMREAD_COLOR).map_err(|_| unreadable())?;
        if image.empty() {
            return Err(unreadable());
        }
        let (width, height, pixels) = rgb_pixels(&image).map_err(|_| unreadable())?;
        Ok(Some(Frame {
            sequence: self.next as u32,
            width,
            height,
            format: PixelFormat::Rgb8,
            pixels,
            arrival_us: onboard_us(),
            device_stamp_us: None,
            file: Some(path),
        }))
    }

    fn describe(&self) -> String {
        format!("images in {}", self.dir.display())
    }
}

/// A video file or a V4L2 camera, through OpenCV's `VideoCapture`.
pub struct VideoCapture {
    name: String,
    capture: videoio::VideoCapture,
    file: bool,
    frames: u32,
}

impl VideoCapture {
    /// A video file.
    pub fn file(path: &Path) -> Result<VideoCapture, CameraError> {
        let name = path.display().to_string();
        let capture = videoio::VideoCapture::from_file(path, videoio::CAP_ANY).map_err(|e| {
            CameraError::Unusable {
                source_name: name.clone(),
                why: e.to_string(),
            }
        })?;
        VideoCapture::opened(name, capture, true, "not a video OpenCV can read")
    }

    /// The V4L2 camera `/dev/video{index}`.
    pub fn v4l2(index: u32) -> Result<VideoCapture, CameraError> {
        let name = format!("/dev/video{index}");
        let capture = videoio::VideoCapture::new(index as i32, videoio::CAP_V4L2).map_err(|e| {
            CameraError::Unusable {
                source_name: name.clone(),
                why: e.to_string(),
            }
        })?;
        VideoCapture::opened(name, capture, false, "no V4L2 camera there, or it is busy")
    }

    fn opened(
        name: String,
        capture: videoio::VideoCapture,
        file: bool,
        why: &str,
    ) -> Result<VideoCapture, CameraError> {
        if !capture.is_opened().unwrap_or(false) {
            return Err(CameraError::Unusable {
                source_name: name,
                why: why.into(),
            });
        }
        Ok(VideoCapture {
            name,
            capture,
            file,
            frames: 0,
        })
    }
}

impl FrameSource for VideoCapture {
    /// A camera's read blocks until its next frame (one frame time); a file's does
    /// not wait at all.
    fn next_frame(
        &mut self,
        onboard_us: &dyn Fn() -> u64,
        _wait: Duration,
    ) -> Result<Option<Frame>, CameraError> {
        let failed = |e: opencv::Error| CameraError::Unusable {
            source_name: self.name.clone(),
            why: e.to_string(),
        };
        let mut image = Mat::default();
        let got = self.capture.read(&mut image).map_err(failed)?;
        let arrival_us = onboard_us();
        if !got || image.empty() {
            return Err(CameraError::Ended {
                source_name: self.name.clone(),
            });
        }
        // A file's frames carry their presentation time; a camera's OpenCV stamp
        // is not the exposure's on any clock we can name, so none is given.
        let device_stamp_us = if self.file {
            let ms = self
                .capture
                .get(videoio::CAP_PROP_POS_MSEC)
                .map_err(failed)?;
            (ms.is_finite() && ms >= 0.0).then(|| (ms * 1e3).round() as u64)
        } else {
            None
        };
        let (width, height, pixels) = rgb_pixels(&image).map_err(failed)?;
        self.frames += 1;
        Ok(Some(Frame {
            sequence: self.frames,
            width,
            height,
            format: PixelFormat::Rgb8,
            pixels,
            arrival_us,
            device_stamp_us,
            file: None,
        }))
    }

    fn describe(&self) -> String {
        self.name.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::core::{Scalar, Size, Vector};

    fn folder(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("untether-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn a_folder_gives_its_images_in_name_order_as_rgb() {
        let dir = folder("images");
        for (name, bgr) in [("b.png", [255.0, 0.0, 0.0]), ("a.png", [0.0, 0.0, 255.0])] {
            let image = Mat::new_size_with_default(
                Size::new(4, 3),
                opencv::core::CV_8UC3,
                Scalar::new(bgr[0], bgr[1], bgr[2], 0.0),
            )
            .unwrap();
            imgcodecs::imwrite(dir.join(name).to_str().unwrap(), &image, &Vector::new()).unwrap();
        }
        std::fs::write(dir.join("notes.txt"), "not an image").unwrap();
        let mut source = ImageFolder::open(&dir).unwrap();
        let clock = || 5;
        let a = source.next_frame(&clock, Duration::ZERO).unwrap().unwrap();
        assert_eq!(a.name(), "a.png");
        assert_eq!((a.width, a.height, a.arrival_us), (4, 3, 5));
        assert_eq!(&a.pixels[..3], &[255, 0, 0], "red, as RGB");
        let b = source.next_frame(&clock, Duration::ZERO).unwrap().unwrap();
        assert_eq!(
            (b.name(), &b.pixels[..3]),
            ("b.png".into(), &[0u8, 0, 255][..])
        );
        assert!(matches!(
            source.next_frame(&clock, Duration::ZERO),
            Err(CameraError::Ended { .. })
        ));
        // A file that only looks like an image is named.
        std::fs::write(dir.join("c.png"), "not a png").unwrap();
        let mut source = ImageFolder::open(&dir).unwrap();
        source.next = 2;
        let e = source
            .next_frame(&clock, Duration::ZERO)
            .unwrap_err()
            .to_string();
        assert!(e.contains("c.png") && e.contains("not an image"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn an_empty_folder_or_a_missing_video_or_camera_is_named() {
        let dir = folder("empty");
        let e = ImageFolder::open(&dir).err().unwrap().to_string();
        assert!(e.contains("no images"), "{e}");
        let e = VideoCapture::file(&dir.join("none.avi"))
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("none.avi"), "{e}");
        let e = VideoCapture::v4l2(63).err().unwrap().to_string();
        assert!(e.contains("/dev/video63"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_video_file_gives_its_frames_with_their_presentation_times() {
        let dir = folder("video");
        let path = dir.join("clip.avi");
        let fourcc = videoio::VideoWriter::fourcc('M', 'J', 'P', 'G').unwrap();
        let mut writer = videoio::VideoWriter::new(
            path.to_str().unwrap(),
            fourcc,
            10.0,
            Size::new(32, 24),
            true,
        )
        .unwrap();
        assert!(writer.is_opened().unwrap(), "OpenCV writes MJPG AVI");
        for i in 0..5 {
            let grey = f64::from(i * 40);
            let image = Mat::new_size_with_default(
                Size::new(32, 24),
                opencv::core::CV_8UC3,
                Scalar::new(grey, grey, grey, 0.0),
            )
            .unwrap();
            writer.write(&image).unwrap();
        }
        writer.release().unwrap();
        let mut source = VideoCapture::file(&path).unwrap();
        let mut stamps = Vec::new();
        loop {
            match source.next_frame(&|| 0, Duration::ZERO) {
                Ok(Some(f)) => {
                    assert_eq!((f.width, f.height, f.format), (32, 24, PixelFormat::Rgb8));
                    stamps.push(f.device_stamp_us);
                }
                Ok(None) => panic!("a file does not make one wait"),
                Err(CameraError::Ended { .. }) => break,
                Err(e) => panic!("{e}"),
            }
        }
        assert_eq!(stamps.len(), 5);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
