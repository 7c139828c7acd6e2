//! Image pyramids as OpenCV builds them for its Lucas-Kanade tracker: each level
//! the one below blurred by the 5×5 Gaussian `[1 4 6 4 1] ⊗ [1 4 6 4 1] / 256` and
//! every second pixel kept (`pyrDown`), the sides `(n + 1) / 2`, borders reflected
//! about the edge pixel (OpenCV's `BORDER_REFLECT_101`: `… 2 1 | 0 1 2 …`), the
//! sum rounded to the nearest level. Integer arithmetic throughout: the board's
//! build has no SSE, and the host's OpenCV gives the same bytes.

use super::Grey;

/// The taps of the Gaussian, each side.
const TAPS: [u32; 5] = [1, 4, 6, 4, 1];

/// `i` reflected into `0..n` about the edge pixels (`BORDER_REFLECT_101`).
fn reflect(i: isize, n: usize) -> usize {
    let n = n as isize;
    if n == 1 {
        return 0;
    }
    let period = 2 * (n - 1);
    let m = i.rem_euclid(period);
    (if m < n { m } else { period - m }) as usize
}

/// `image` halved as OpenCV's `pyrDown` halves it; an image of one pixel stays as
/// it is.
pub fn pyr_down(image: &Grey) -> Grey {
    let (w, h) = (image.width, image.height);
    let (dw, dh) = (w.div_ceil(2), h.div_ceil(2));
    // The kept columns whose taps all fall inside the row; the others reflect.
    let inner = if w >= 5 { 1..(w - 3) / 2 + 1 } else { 0..0 };
    // Each source row filtered across at the kept columns.
    let mut rows = vec![0u32; dw * h];
    for y in 0..h {
        let row = &image.pixels[y * w..(y + 1) * w];
        let out = &mut rows[y * dw..(y + 1) * dw];
        let edge = |x: usize| -> u32 {
            let centre = 2 * x as isize;
            TAPS.iter()
                .enumerate()
                .map(|(k, t)| t * u32::from(row[reflect(centre + k as isize - 2, w)]))
                .sum()
        };
        for x in (0..dw).filter(|x| !inner.contains(x)) {
            out[x] = edge(x);
        }
        for x in inner.clone() {
            let c = 2 * x;
            let p = |i: usize| u32::from(row[i]);
            out[x] = p(c - 2) + p(c + 2) + 4 * (p(c - 1) + p(c + 1)) + 6 * p(c);
        }
    }
    // Then down the kept rows, five source rows at a time.
    let mut pixels = vec![0u8; dw * dh];
    for y in 0..dh {
        let centre = 2 * y as isize;
        let at = |k: isize| {
            let r = reflect(centre + k, h);
            &rows[r * dw..(r + 1) * dw]
        };
        let (r0, r1, r2, r3, r4) = (at(-2), at(-1), at(0), at(1), at(2));
        let out = &mut pixels[y * dw..(y + 1) * dw];
        for x in 0..dw {
            let sum = r0[x] + r4[x] + 4 * (r1[x] + r3[x]) + 6 * r2[x];
            out[x] = ((sum + 128) >> 8) as u8;
        }
    }
    Grey {
        width: dw,
        height: dh,
        pixels,
    }
}

/// An image and its halvings, finest first.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Pyramid {
    /// The levels: 0 the image itself.
    pub levels: Vec<Grey>,
}

impl Pyramid {
    /// `image` and up to `above` halvings of it, stopping early at a level that
    /// would be narrower or shorter than `smallest` pixels.
    pub fn build(image: Grey, above: usize, smallest: usize) -> Pyramid {
        let mut levels = vec![image];
        while levels.len() <= above {
            let top = &levels[levels.len() - 1];
            if top.width.div_ceil(2) < smallest || top.height.div_ceil(2) < smallest {
                break;
            }
            levels.push(pyr_down(top));
        }
        Pyramid { levels }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn borders_reflect_about_the_edge_pixel() {
        let got: Vec<usize> = (-3..8).map(|i| reflect(i, 5)).collect();
        assert_eq!(got, vec![3, 2, 1, 0, 1, 2, 3, 4, 3, 2, 1]);
        assert_eq!(reflect(-2, 1), 0);
    }

    #[test]
    fn a_flat_image_stays_flat_and_odd_sides_round_up() {
        let flat = Grey::from_grey(7, 5, vec![93; 35]).unwrap();
        let down = pyr_down(&flat);
        assert_eq!((down.width, down.height), (4, 3));
        assert!(down.pixels.iter().all(|&p| p == 93));
        let p = Pyramid::build(flat, 3, 2);
        let sides: Vec<_> = p.levels.iter().map(|l| (l.width, l.height)).collect();
        assert_eq!(sides, vec![(7, 5), (4, 3), (2, 2)]);
    }

    #[test]
    fn a_step_is_blurred_by_the_gaussian() {
        // A column of 0 | 255 at x = 4 of 8: the kept columns 2 and 4 see the step
        // through taps [1 4 6 4 1].
        let row: Vec<u8> = (0..8).map(|x| if x >= 4 { 255 } else { 0 }).collect();
        let image = Grey::from_grey(8, 1, row).unwrap();
        let down = pyr_down(&image);
        // x = 1 (source 2): 1·255 of 16 → 16; x = 2 (source 4): 11·255/16 → 175.
        assert_eq!(down.pixels, vec![0, 16, 175, 255]);
    }

    /// OpenCV as the reference: a real view's grey and its pyramid, and an odd-sided
    /// crop's, byte for byte.
    #[cfg(feature = "opencv")]
    #[test]
    fn grey_and_halvings_are_opencvs_byte_for_byte() {
        use opencv::core::{Mat, Rect, Size};
        use opencv::prelude::*;
        use opencv::{imgcodecs, imgproc};
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../tests/data/opencv-chessboard-left/left01.jpg");
        let bgr = imgcodecs::imread(path.to_str().unwrap(), imgcodecs::IMREAD_COLOR).unwrap();
        let mut rgb = Mat::default();
        imgproc::cvt_color_def(&bgr, &mut rgb, imgproc::COLOR_BGR2RGB).unwrap();
        let (w, h) = (rgb.cols() as usize, rgb.rows() as usize);
        let ours = Grey::from_rgb(w, h, rgb.data_bytes().unwrap()).unwrap();
        let mut theirs = Mat::default();
        imgproc::cvt_color_def(&rgb, &mut theirs, imgproc::COLOR_RGB2GRAY).unwrap();
        assert_eq!(ours.pixels, theirs.data_bytes().unwrap(), "grey");
        let odd = Mat::roi(&theirs, Rect::new(3, 5, 637, 473))
            .unwrap()
            .try_clone()
            .unwrap();
        let odd_ours = Grey::from_grey(637, 473, odd.data_bytes().unwrap().to_vec()).unwrap();
        for (mut image, mut reference) in [(ours, theirs), (odd_ours, odd)] {
            for level in 1..=4 {
                image = pyr_down(&image);
                let mut down = Mat::default();
                let size = Size::new(image.width as i32, image.height as i32);
                imgproc::pyr_down(&reference, &mut down, size, opencv::core::BORDER_DEFAULT)
                    .unwrap();
                assert_eq!(
                    (image.width, image.height),
                    (down.cols() as usize, down.rows() as usize)
                );
                let differ = image
                    .pixels
                    .iter()
                    .zip(down.data_bytes().unwrap())
                    .filter(|(a, b)| a != b)
                    .count();
                assert_eq!(differ, 0, "level {level} of {size:?}");
                reference = down;
            }
        }
    }
}
