//! Image pyramids as OpenCV builds them for its Lucas-Kanade tracker: each level
//! the one below blurred by the 5×5 Gaussian `[1 4 6 4 1] ⊗ [1 4 6 4 1] / 256` and
//! every second pixel kept (`pyrDown`), the sides `(n + 1) / 2`, borders reflected
//! about the edge pixel (OpenCV's `BORDER_REFLECT_101`: `… 2 1 | 0 1 2 …`), the
//! sum rounded to the nearest level. Integer arithmetic throughout: the board's
//! build has no SSE, and the host's OpenCV gives the same bytes.

use super::{Grey, reflect};

/// `image` halved as OpenCV's `pyrDown` halves it; an image of one pixel stays as
/// it is.
pub fn pyr_down(image: &Grey) -> Grey {
    let (w, h) = (image.width, image.height);
    let (dw, dh) = (w.div_ceil(2), h.div_ceil(2));
    // The kept columns whose taps all fall inside the row; the others reflect.
    let inner = if w >= 5 { 1..(w - 3) / 2 + 1 } else { 0..0 };
    let mut pixels = vec![0u8; dw * dh];
    // The five source rows' weighted sums down each column, the even columns' and
    // the odd columns' apart (a sum is at most 16 · 255: sixteen bits).
    let (mut even, mut odd) = (vec![0u16; w.div_ceil(2)], vec![0u16; w / 2]);
    for (y, out) in pixels.chunks_exact_mut(dw).enumerate() {
        let centre = 2 * y as isize;
        let at = |k: isize| {
            let r = reflect(centre + k, h);
            &image.pixels[r * w..(r + 1) * w]
        };
        let rows = [at(-2), at(-1), at(0), at(1), at(2)];
        down(&rows, &mut even, &mut odd);
        let column = |i: usize| {
            u32::from(if i.is_multiple_of(2) {
                even[i / 2]
            } else {
                odd[i / 2]
            })
        };
        let across = |s: [u32; 5]| s[0] + s[4] + 4 * (s[1] + s[3]) + 6 * s[2];
        let put = |sum: u32| ((sum + 128) >> 8) as u8;
        for x in (0..inner.start.max(1).min(dw)).chain(inner.end.max(1)..dw) {
            let c = 2 * x as isize;
            out[x] = put(across(std::array::from_fn(|k| {
                column(reflect(c + k as isize - 2, w))
            })));
        }
        // Kept column x: even x − 1, x, x + 1 and odd x − 1, x.
        let kept = out[inner.clone()]
            .iter_mut()
            .zip(even.windows(3))
            .zip(odd.windows(2));
        for ((o, e), d) in kept {
            let taps = [e[0], d[0], e[1], d[1], e[2]];
            *o = put(across(taps.map(u32::from)));
        }
    }
    Grey {
        width: dw,
        height: dh,
        pixels,
    }
}

/// Sums `rows` down each column with the taps (even columns into `even`, odd into
/// `odd`), four columns at a time: a little-endian word of four pixels split into
/// its even and its odd bytes, each pair summed in the two halves of a register.
fn down(rows: &[&[u8]; 5], even: &mut [u16], odd: &mut [u16]) {
    const BYTES: u32 = 0x00FF_00FF;
    let w = rows[0].len();
    let words = w / 4;
    let taps = |[a, b, m, d, e]: [u32; 5]| a + e + 4 * (b + d) + 6 * m;
    let [r0, r1, r2, r3, r4] = rows.map(|r| &r[..4 * words]);
    let quads = r0
        .chunks_exact(4)
        .zip(r1.chunks_exact(4))
        .zip(r2.chunks_exact(4))
        .zip(r3.chunks_exact(4))
        .zip(r4.chunks_exact(4));
    let pairs = even.chunks_exact_mut(2).zip(odd.chunks_exact_mut(2));
    for (((((a, b), m), d), e), (ev, od)) in quads.zip(pairs) {
        let word = |q: &[u8]| u32::from_le_bytes([q[0], q[1], q[2], q[3]]);
        let (a, b, m, d, e) = (word(a), word(b), word(m), word(d), word(e));
        let low = (a & BYTES) + (e & BYTES) + 4 * ((b & BYTES) + (d & BYTES)) + 6 * (m & BYTES);
        let (a, b, m, d, e) = (a >> 8, b >> 8, m >> 8, d >> 8, e >> 8);
        let high = (a & BYTES) + (e & BYTES) + 4 * ((b & BYTES) + (d & BYTES)) + 6 * (m & BYTES);
        ev[0] = low as u16;
        ev[1] = (low >> 16) as u16;
        od[0] = high as u16;
        od[1] = (high >> 16) as u16;
    }
    for i in 4 * words..w {
        let sum = taps(rows.map(|r| u32::from(r[i]))) as u16;
        if i.is_multiple_of(2) {
            even[i / 2] = sum;
        } else {
            odd[i / 2] = sum;
        }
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
