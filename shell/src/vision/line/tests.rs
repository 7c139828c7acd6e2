//! The line detector on drawn frames: offsets, no line, two lines, brightness steps.

use super::*;

/// A camera frame's band converted alone is seen as the whole grey image is;
/// a frame whose pixels do not fill it is an error, not a panic.
#[test]
fn a_frame_is_read_by_its_band_alone() {
    let grey = frame(&[(-40.0, 0.3, 10.0)], 110.0, 1.0, 7);
    let rgb: Vec<u8> = grey.pixels.iter().flat_map(|&v| [v, v, v]).collect();
    let mut camera = Frame {
        sequence: 1,
        width: grey.width as u32,
        height: grey.height as u32,
        format: PixelFormat::Rgb8,
        pixels: rgb,
        arrival_us: 0,
        device_stamp_us: None,
        file: None,
    };
    let whole = LineDetector::new(LineParams::default()).detect(&grey);
    let banded = LineDetector::new(LineParams::default())
        .detect_frame(&camera)
        .unwrap();
    assert_eq!(banded, whole);
    assert!(whole.line.is_some());
    camera.pixels.truncate(100);
    assert!(
        LineDetector::new(LineParams::default())
            .detect_frame(&camera)
            .is_err()
    );
}

/// A frame of textured ground (`ground` ± noise) with white lines (centre
/// column at the band's middle row, slant, width), lit by `light`.
fn frame(lines: &[(f64, f64, f64)], ground: f64, light: f64, seed: u64) -> Grey {
    let (w, h) = (320usize, 240usize);
    let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let mut noise = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state % 1000) as f64 / 1000.0 - 0.5
    };
    let middle = 119.5;
    let mut pixels = Vec::with_capacity(w * h);
    for y in 0..h {
        for x in 0..w {
            let mut value = ground + 30.0 * (noise() + noise());
            for &(centre, slant, width) in lines {
                let at = (w - 1) as f64 / 2.0 + centre + slant * (y as f64 - middle);
                let cover = (width / 2.0 + 0.5 - (x as f64 - at).abs()).clamp(0.0, 1.0);
                value += cover * (215.0 - value);
            }
            pixels.push((value * light).round().clamp(0.0, 255.0) as u8);
        }
    }
    Grey::from_grey(w, h, pixels).unwrap()
}

fn settled(detector: &mut LineDetector, ground: f64) {
    for seed in 0..10 {
        detector.detect(&frame(&[(0.0, 0.0, 10.0)], ground, 1.0, 100 + seed));
    }
}

#[test]
fn a_line_is_found_where_it_is_drawn() {
    let mut d = LineDetector::new(LineParams::default());
    settled(&mut d, 110.0);
    for (k, &(offset, slant)) in [(0.0, 0.0), (-52.3, 0.2), (71.6, -0.45), (-120.0, 0.8)]
        .iter()
        .enumerate()
    {
        let s = d.detect(&frame(&[(offset, slant, 10.0)], 110.0, 1.0, k as u64));
        let line = s
            .line
            .unwrap_or_else(|| panic!("offset {offset}: not seen"));
        assert!((line.offset_px - offset).abs() < 1.0, "{offset}: {line:?}");
        assert!((line.slant - slant).abs() < 0.05, "{slant}: {line:?}");
        assert_eq!(s.lines, 1);
    }
}

#[test]
fn ground_alone_shows_no_line() {
    let mut d = LineDetector::new(LineParams::default());
    settled(&mut d, 110.0);
    for seed in 0..20 {
        let s = d.detect(&frame(&[], 110.0, 1.0, seed));
        assert_eq!((s.line, s.lines), (None, 0), "seed {seed}");
    }
}

#[test]
fn of_two_lines_the_one_followed_is_kept() {
    let mut d = LineDetector::new(LineParams::default());
    settled(&mut d, 110.0);
    // Followed at the centre, a second line appears to the right and the first
    // drifts left: the first is kept.
    for (k, left) in [-5.0, -15.0, -30.0, -45.0].iter().enumerate() {
        let s = d.detect(&frame(
            &[(*left, 0.1, 10.0), (60.0, -0.1, 10.0)],
            110.0,
            1.0,
            k as u64,
        ));
        assert_eq!(s.lines, 2);
        assert!((s.line.unwrap().offset_px - left).abs() < 1.0, "{s:?}");
    }
    // A detector that has followed none takes the nearer to the centre.
    let mut fresh = LineDetector::new(LineParams::default());
    let s = fresh.detect(&frame(
        &[(-80.0, 0.0, 10.0), (30.0, 0.0, 10.0)],
        110.0,
        1.0,
        7,
    ));
    assert!((s.line.unwrap().offset_px - 30.0).abs() < 1.0, "{s:?}");
}

#[test]
fn a_step_in_brightness_neither_hides_the_line_nor_paints_the_ground() {
    for light in [1.4, 0.6] {
        let mut d = LineDetector::new(LineParams::default());
        settled(&mut d, 110.0);
        for seed in 0..5 {
            let s = d.detect(&frame(&[(25.0, 0.0, 10.0)], 110.0, light, 50 + seed));
            assert_eq!(s.lines, 1, "light {light}: {s:?}");
            assert!(
                (s.line.unwrap().offset_px - 25.0).abs() < 1.0,
                "light {light}: {s:?}"
            );
            let s = d.detect(&frame(&[], 110.0, light, 60 + seed));
            assert_eq!(s.lines, 0, "light {light}, no line: {s:?}");
        }
    }
}

#[test]
fn a_band_that_does_not_fit_is_refused() {
    let mut d = LineDetector::new(LineParams::default());
    let e = d.detect_band(&[0; 640], 320, 240, 239).unwrap_err();
    assert_eq!(
        e.to_string(),
        "a band of rows 239..241 does not fit an image 240 rows high"
    );
}
