//! The tracker on shifted textures, at the image's borders, and against OpenCV's.

use super::*;

/// A smooth texture of blobs, shifted by `(dx, dy)`: each pixel the pattern's
/// value at its centre, so a shift moves every point by exactly that.
fn texture(width: usize, height: usize, dx: f64, dy: f64) -> Grey {
    let mut pixels = Vec::with_capacity(width * height);
    for y in 0..height {
        for x in 0..width {
            let (u, v) = (x as f64 - dx, y as f64 - dy);
            let value = 128.0
                + 50.0 * (u / 7.0).sin() * (v / 9.0).cos()
                + 40.0 * ((u + 2.0 * v) / 13.0).sin()
                + 20.0 * ((3.0 * u - v) / 5.0).cos();
            pixels.push(value.round().clamp(0.0, 255.0) as u8);
        }
    }
    Grey::from_grey(width, height, pixels).unwrap()
}

#[test]
fn a_shifted_texture_is_tracked_to_a_twentieth_of_a_pixel() {
    let lk = LucasKanade::default();
    let first = lk.pyramid(texture(160, 120, 0.0, 0.0));
    let (dx, dy) = (6.3, -4.7);
    let second = lk.pyramid(texture(160, 120, dx, dy));
    let points = [[40.0, 40.0], [80.5, 60.25], [120.0, 80.0], [60.0, 90.0]];
    for (p, t) in points.iter().zip(lk.track(&first, &second, &points)) {
        let t = t.unwrap();
        let moved = [t.at[0] - p[0], t.at[1] - p[1]];
        assert!(
            (f64::from(moved[0]) - dx).abs() < 0.05 && (f64::from(moved[1]) - dy).abs() < 0.05,
            "{p:?} moved {moved:?}"
        );
        assert!(t.error < 3.0, "error {}", t.error);
    }
}

#[test]
fn derivatives_from_whole_rows_are_the_pixel_by_pixels() {
    let image = texture(40, 30, 0.3, 0.0);
    let level = Level(&image);
    let mut grid = Vec::new();
    for (x, y) in [(1, 1), (5, 7), (17, 6), (-3, 2), (30, 20)] {
        level.derivatives(x, y, 9, &mut grid);
        let one_by_one: Vec<_> = (y..y + 9)
            .flat_map(|r| (x..x + 9).map(move |c| (c, r)))
            .map(|(c, r)| level.scharr(c, r))
            .collect();
        assert_eq!(grid, one_by_one, "block at ({x}, {y})");
    }
}

#[test]
fn points_on_a_flat_patch_or_outside_the_image_are_lost() {
    let lk = LucasKanade::default();
    let mut flat = texture(160, 120, 0.0, 0.0);
    for y in 0..60 {
        flat.pixels[y * 160..y * 160 + 60].fill(90);
    }
    let first = lk.pyramid(flat.clone());
    let second = lk.pyramid(flat);
    let got = lk.track(
        &first,
        &second,
        &[[25.0, 25.0], [500.0, 30.0], [100.0, 80.0]],
    );
    assert_eq!(got[0], Err(Lost::Featureless));
    assert_eq!(got[1], Err(Lost::LeftImage));
    assert!(got[2].is_ok());
}

/// OpenCV as the reference: the corners OpenCV picks in a real view, tracked into
/// that view turned, shifted and re-exposed, by both trackers.
#[cfg(feature = "opencv")]
#[test]
fn on_the_same_frames_it_agrees_with_opencvs_tracker_within_a_tenth_of_a_pixel() {
    use opencv::core::{Mat, Point2f, Scalar, Size, TermCriteria, Vector};
    use opencv::prelude::*;
    use opencv::{imgcodecs, imgproc, video};
    let data = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/data");
    let grey = |m: &Mat| {
        Grey::from_grey(
            m.cols() as usize,
            m.rows() as usize,
            m.data_bytes().unwrap().to_vec(),
        )
        .unwrap()
    };
    let (mut compared, mut worst) = (0, 0.0f32);
    for (name, angle, shift, gain) in [
        ("opencv-chessboard-left/left01.jpg", 1.5, (4.3, -2.6), 1.0),
        ("opencv-chessboard-left/left05.jpg", -3.0, (-9.7, 6.2), 1.1),
        ("opencv-chessboard-left/left12.jpg", 0.5, (15.2, 11.9), 0.95),
    ] {
        let path = data.join(name);
        let first = imgcodecs::imread(path.to_str().unwrap(), imgcodecs::IMREAD_GRAYSCALE).unwrap();
        let centre = Point2f::new(first.cols() as f32 / 2.0, first.rows() as f32 / 2.0);
        let mut turn = imgproc::get_rotation_matrix_2d(centre, angle, 1.0).unwrap();
        *turn.at_2d_mut::<f64>(0, 2).unwrap() += shift.0;
        *turn.at_2d_mut::<f64>(1, 2).unwrap() += shift.1;
        let mut warped = Mat::default();
        imgproc::warp_affine(
            &first,
            &mut warped,
            &turn,
            first.size().unwrap(),
            imgproc::INTER_LINEAR,
            opencv::core::BORDER_REFLECT_101,
            Scalar::default(),
        )
        .unwrap();
        let mut second = Mat::default();
        warped.convert_to(&mut second, -1, gain, 0.0).unwrap();
        let mut corners = Vector::<Point2f>::new();
        imgproc::good_features_to_track(
            &first,
            &mut corners,
            10,
            0.05,
            30.0,
            &opencv::core::no_array(),
            3,
            false,
            0.04,
        )
        .unwrap();
        let mut theirs = Vector::<Point2f>::new();
        let mut status = Vector::<u8>::new();
        let mut err = Vector::<f32>::new();
        video::calc_optical_flow_pyr_lk(
            &first,
            &second,
            &corners,
            &mut theirs,
            &mut status,
            &mut err,
            Size::new(21, 21),
            3,
            TermCriteria::new(
                opencv::core::TermCriteria_COUNT + opencv::core::TermCriteria_EPS,
                30,
                0.01,
            )
            .unwrap(),
            0,
            1e-4,
        )
        .unwrap();
        let lk = LucasKanade::default();
        let points: Vec<[f32; 2]> = corners.iter().map(|p| [p.x, p.y]).collect();
        let ours = lk.track(
            &lk.pyramid(grey(&first)),
            &lk.pyramid(grey(&second)),
            &points,
        );
        for (k, ours) in ours.iter().enumerate() {
            let t = theirs.get(k).unwrap();
            match ours {
                Ok(o) if status.get(k).unwrap() == 1 => {
                    let d = ((o.at[0] - t.x).powi(2) + (o.at[1] - t.y).powi(2)).sqrt();
                    assert!(d < 0.1, "{name} point {k}: ours {:?}, OpenCV's {t:?}", o.at);
                    assert!(
                        (o.error - err.get(k).unwrap()).abs() < 0.5,
                        "{name} {k} error"
                    );
                    compared += 1;
                    worst = worst.max(d);
                }
                other => assert_eq!(
                    other.is_ok(),
                    status.get(k).unwrap() == 1,
                    "{name} point {k}: ours {other:?}, OpenCV's status {}",
                    status.get(k).unwrap()
                ),
            }
        }
    }
    eprintln!("{compared} points: ours within {worst:.2e} px of OpenCV's");
    assert!(compared >= 25, "{compared} points compared");
}
