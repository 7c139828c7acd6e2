//! The board's own vision: plain Rust over image buffers, integer arithmetic where
//! OpenCV's is, so that the i586 build runs it without SSE and the host checks it
//! against OpenCV pixel for pixel.
//!
//! - [`Grey`]: an 8-bit grey image, from any [`Frame`] by OpenCV's `RGB2GRAY`
//!   arithmetic;
//! - [`pyramid`]: halving by OpenCV's `pyrDown` (5×5 Gaussian, reflected borders),
//!   and the levels of a pyramid;
//! - [`line`](mod@line): the thesis's line detector (bright against the preceding frames'
//!   statistics, in a band across the middle);
//! - [`lk`]: a pyramidal Lucas-Kanade tracker for a few points, OpenCV's arithmetic;
//! - [`follow`]: the line cast onto the ground as a path, and the pure pursuit
//!   that walks it;
//! - `show` (host builds): the line detector on one picture, drawn.

pub mod follow;
pub mod line;
pub mod lk;
pub mod pyramid;
#[cfg(feature = "plot")]
pub mod show;

use untether_core::camera::PixelFormat;

use crate::camera::Frame;

/// An 8-bit grey image, rows top to bottom.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Grey {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// `width × height` levels.
    pub pixels: Vec<u8>,
}

/// Why an image buffer cannot be read.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ImageError {
    /// The buffer is not the size the image's sides and format say.
    #[error("{got} bytes for a {width}×{height} image of {per_pixel} bytes a pixel")]
    Size {
        /// Bytes given.
        got: usize,
        /// Width, pixels.
        width: usize,
        /// Height, pixels.
        height: usize,
        /// Bytes a pixel.
        per_pixel: usize,
    },
}

/// OpenCV's `RGB2GRAY` weights (0.299, 0.587, 0.114) in 14-bit fixed point.
const WEIGHTS: [u32; 3] = [4899, 9617, 1868];
/// The fixed point's shift.
const SHIFT: u32 = 14;

impl Grey {
    /// The grey of `rgb` (three bytes a pixel: red, green, blue), as OpenCV's
    /// `cvtColor(…, COLOR_RGB2GRAY)` rounds it.
    pub fn from_rgb(width: usize, height: usize, rgb: &[u8]) -> Result<Grey, ImageError> {
        check(rgb.len(), width, height, 3)?;
        let mut pixels = vec![0u8; width * height];
        let [wr, wg, wb] = WEIGHTS;
        for (grey, p) in pixels.iter_mut().zip(rgb.chunks_exact(3)) {
            let sum = wr * u32::from(p[0]) + wg * u32::from(p[1]) + wb * u32::from(p[2]);
            *grey = ((sum + (1 << (SHIFT - 1))) >> SHIFT) as u8;
        }
        Ok(Grey {
            width,
            height,
            pixels,
        })
    }

    /// A grey buffer taken as it is.
    pub fn from_grey(width: usize, height: usize, grey: Vec<u8>) -> Result<Grey, ImageError> {
        check(grey.len(), width, height, 1)?;
        Ok(Grey {
            width,
            height,
            pixels: grey,
        })
    }

    /// The grey of a camera frame.
    pub fn of_frame(frame: &Frame) -> Result<Grey, ImageError> {
        let (w, h) = (frame.width as usize, frame.height as usize);
        match frame.format {
            PixelFormat::Rgb8 => Grey::from_rgb(w, h, &frame.pixels),
            PixelFormat::Grey8 => Grey::from_grey(w, h, frame.pixels.clone()),
        }
    }
}

/// `i` reflected into `0..n` about the edge pixels (OpenCV's `BORDER_REFLECT_101`:
/// `… 2 1 | 0 1 2 …`).
pub(crate) fn reflect(i: isize, n: usize) -> usize {
    let n = n as isize;
    if n == 1 {
        return 0;
    }
    let period = 2 * (n - 1);
    let m = i.rem_euclid(period);
    (if m < n { m } else { period - m }) as usize
}

fn check(got: usize, width: usize, height: usize, per_pixel: usize) -> Result<(), ImageError> {
    if width
        .checked_mul(height)
        .and_then(|n| n.checked_mul(per_pixel))
        == Some(got)
    {
        Ok(())
    } else {
        Err(ImageError::Size {
            got,
            width,
            height,
            per_pixel,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grey_weighs_the_channels_as_opencv_does_and_refuses_a_short_buffer() {
        let g = Grey::from_rgb(4, 1, &[255, 0, 0, 0, 255, 0, 0, 0, 255, 255, 255, 255]).unwrap();
        // 0.299 · 255, 0.587 · 255, 0.114 · 255, 255, rounded.
        assert_eq!(g.pixels, vec![76, 150, 29, 255]);
        let e = Grey::from_rgb(4, 2, &[0; 12]).unwrap_err().to_string();
        assert_eq!(e, "12 bytes for a 4×2 image of 3 bytes a pixel");
    }
}
