//! A V4L2 camera read without OpenCV: the board's capture (its OpenCV would be
//! i686 with SSE paths). Memory-mapped buffers through the `v4l` crate; the frame is
//! asked as 640 × 480 YUYV, what commodity USB cameras give, and converted to RGB by
//! OpenCV's integer BT.601 arithmetic (`COLOR_YUV2RGB_YUYV`); a camera that gives
//! RGB or grey is read as it is. The camera (`V4l2Camera`) is the `v4l2` feature's;
//! the conversion is every build's.

#[cfg(feature = "v4l2")]
pub use device::V4l2Camera;

/// `height` rows of `row` bytes each, `stride` apart in `bytes`; none if short.
fn rows(bytes: &[u8], row: usize, height: usize, stride: usize) -> Option<Vec<u8>> {
    if height == 0 || bytes.len() < stride * (height - 1) + row {
        return None;
    }
    let mut out = Vec::with_capacity(row * height);
    for y in 0..height {
        out.extend_from_slice(&bytes[y * stride..y * stride + row]);
    }
    Some(out)
}

/// OpenCV's BT.601 YUV → RGB coefficients, ×2²⁰ (`ITUR_BT_601_*`).
const CY: i32 = 1_220_542;
const CUB: i32 = 2_116_026;
const CUG: i32 = -409_993;
const CVG: i32 = -852_492;
const CVR: i32 = 1_673_527;
const SHIFT: i32 = 20;

/// YUYV (Y0 U Y1 V for each two pixels) rows `stride` bytes apart to RGB8, as
/// OpenCV's `COLOR_YUV2RGB_YUYV`; none if the buffer is short or the width odd.
pub fn yuyv_to_rgb(bytes: &[u8], width: usize, height: usize, stride: usize) -> Option<Vec<u8>> {
    if !width.is_multiple_of(2) {
        return None;
    }
    let packed = rows(bytes, width * 2, height, stride)?;
    let clip = |v: i32| ((v + (1 << (SHIFT - 1))) >> SHIFT).clamp(0, 255) as u8;
    let mut rgb = Vec::with_capacity(width * height * 3);
    for quad in packed.chunks_exact(4) {
        let (u, v) = (i32::from(quad[1]) - 128, i32::from(quad[3]) - 128);
        let (ruv, guv, buv) = (CVR * v, CVG * v + CUG * u, CUB * u);
        for y in [quad[0], quad[2]] {
            let y = (i32::from(y) - 16).max(0) * CY;
            rgb.extend_from_slice(&[clip(y + ruv), clip(y + guv), clip(y + buv)]);
        }
    }
    Some(rgb)
}

#[cfg(feature = "v4l2")]
mod device {
    use std::io;
    use std::time::Duration;

    use untether_core::camera::PixelFormat;
    use v4l::buffer::Type;
    use v4l::io::mmap::Stream;
    use v4l::io::traits::CaptureStream;
    use v4l::video::Capture;
    use v4l::{Device, FourCC};

    use super::super::{CameraError, Frame, FrameSource};
    use super::{rows, yuyv_to_rgb};

    /// The size asked of the camera.
    const ASKED: (u32, u32) = (640, 480);
    /// Buffers the driver fills in turn.
    const BUFFERS: u32 = 4;

    /// What the camera's pixels are.
    #[derive(Clone, Copy, Debug, PartialEq, Eq)]
    enum Layout {
        Yuyv,
        Rgb,
        Grey,
    }

    /// A V4L2 camera, streaming.
    pub struct V4l2Camera {
        name: String,
        stream: Stream<'static>,
        width: u32,
        height: u32,
        stride: usize,
        layout: Layout,
    }

    impl V4l2Camera {
        /// Opens `/dev/video{index}` and starts its stream.
        pub fn open(index: u32) -> Result<V4l2Camera, CameraError> {
            let name = format!("v4l2:{index} (/dev/video{index})");
            let failed = |what: &str, e: io::Error| CameraError::Unusable {
                source_name: name.clone(),
                why: format!("{what}: {e}"),
            };
            let device = Device::new(index as usize).map_err(|e| failed("cannot open it", e))?;
            let mut format = device.format().map_err(|e| failed("its format", e))?;
            (format.width, format.height) = ASKED;
            format.fourcc = FourCC::new(b"YUYV");
            let format = device
                .set_format(&format)
                .map_err(|e| failed("setting its format", e))?;
            let layout = match &format.fourcc.repr {
                b"YUYV" => Layout::Yuyv,
                b"RGB3" => Layout::Rgb,
                b"GREY" => Layout::Grey,
                other => {
                    return Err(CameraError::Unusable {
                        source_name: name,
                        why: format!(
                            "it gives {}, not YUYV, RGB3 or GREY",
                            String::from_utf8_lossy(other)
                        ),
                    });
                }
            };
            let per_pixel = match layout {
                Layout::Yuyv => 2,
                Layout::Rgb => 3,
                Layout::Grey => 1,
            };
            let stride = (format.stride as usize).max(format.width as usize * per_pixel);
            let stream = Stream::with_buffers(&device, Type::VideoCapture, BUFFERS)
                .map_err(|e| failed("mapping its buffers", e))?;
            Ok(V4l2Camera {
                name,
                stream,
                width: format.width,
                height: format.height,
                stride,
                layout,
            })
        }
    }

    impl FrameSource for V4l2Camera {
        /// Waits up to `wait` for the driver's next buffer; stamped with the driver's
        /// capture time (the kernel's monotonic clock) and counter.
        fn next_frame(
            &mut self,
            onboard_us: &dyn Fn() -> u64,
            wait: Duration,
        ) -> Result<Option<Frame>, CameraError> {
            self.stream
                .set_timeout(wait.clamp(Duration::from_millis(1), Duration::from_secs(60)));
            let (bytes, meta) = match self.stream.next() {
                Ok(got) => got,
                Err(e) if e.kind() == io::ErrorKind::TimedOut => return Ok(None),
                Err(e) => {
                    return Err(CameraError::Unusable {
                        source_name: self.name.clone(),
                        why: format!("reading a frame: {e}"),
                    });
                }
            };
            let arrival_us = onboard_us();
            let used = &bytes[..(meta.bytesused as usize).min(bytes.len())];
            let (width, height) = (self.width as usize, self.height as usize);
            let (format, pixels) = match self.layout {
                Layout::Yuyv => (
                    PixelFormat::Rgb8,
                    yuyv_to_rgb(used, width, height, self.stride),
                ),
                Layout::Rgb => (
                    PixelFormat::Rgb8,
                    rows(used, width * 3, height, self.stride),
                ),
                Layout::Grey => (PixelFormat::Grey8, rows(used, width, height, self.stride)),
            };
            let Some(pixels) = pixels else {
                return Err(CameraError::Unusable {
                    source_name: self.name.clone(),
                    why: format!(
                        "frame {}: {} bytes, short of {width}×{height} {:?} rows {} bytes apart",
                        meta.sequence,
                        used.len(),
                        self.layout,
                        self.stride
                    ),
                });
            };
            let stamp = &meta.timestamp;
            let device_stamp_us = (stamp.sec >= 0 && stamp.usec >= 0)
                .then(|| stamp.sec as u64 * 1_000_000 + stamp.usec as u64);
            Ok(Some(Frame {
                sequence: meta.sequence,
                width: self.width,
                height: self.height,
                format,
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

    /// A device that is not there is named, with why.
    #[test]
    fn a_missing_device_is_named() {
        let e = V4l2Camera::open(63)
            .err()
            .expect("no /dev/video63")
            .to_string();
        assert!(
            e.contains("v4l2:63 (/dev/video63)") && e.contains("cannot open it"),
            "{e}"
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// White, black and mid grey come out as themselves; a row's padding is
    /// skipped; a short buffer or an odd width is refused.
    #[test]
    fn yuyv_becomes_rgb_by_bt601() {
        // Two rows of two pixels, 6 bytes apart (2 of padding).
        let bytes = [235, 128, 16, 128, 0, 0, 126, 128, 126, 128, 0, 0];
        let rgb = yuyv_to_rgb(&bytes, 2, 2, 6).unwrap();
        assert_eq!(rgb, [255, 255, 255, 0, 0, 0, 128, 128, 128, 128, 128, 128]);
        assert_eq!(yuyv_to_rgb(&bytes[..9], 2, 2, 6), None);
        assert_eq!(yuyv_to_rgb(&bytes, 3, 1, 6), None);
    }

    /// Against OpenCV's `cvtColor(COLOR_YUV2RGB_YUYV)` on every level pair.
    #[cfg(feature = "opencv")]
    #[test]
    fn yuyv_agrees_with_opencv() {
        use opencv::core::{Mat, Vec2b};
        use opencv::imgproc;
        use opencv::prelude::*;
        let (width, height) = (256usize, 64usize);
        let mut bytes = vec![0u8; width * 2 * height];
        for (i, b) in bytes.iter_mut().enumerate() {
            *b = ((i * 37 + i / 512 * 11) % 256) as u8;
        }
        let ours = yuyv_to_rgb(&bytes, width, height, width * 2).unwrap();
        let pairs: Vec<Vec2b> = bytes
            .chunks_exact(2)
            .map(|p| Vec2b::from([p[0], p[1]]))
            .collect();
        let packed = Mat::from_slice(&pairs).unwrap();
        let packed = packed.reshape(2, height as i32).unwrap();
        let mut theirs = Mat::default();
        imgproc::cvt_color_def(&packed, &mut theirs, imgproc::COLOR_YUV2RGB_YUYV).unwrap();
        assert_eq!(theirs.data_bytes().unwrap(), &ours[..]);
    }
}
