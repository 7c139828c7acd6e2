//! The board's line detector on the HIL's camera frames of the Mobot course
//! (`hil/scenarios/mobot.toml`: grained pavement, a shadow, brighter and dimmer
//! stretches; the camera's own noise and changes of brightness and white balance),
//! judged by the truth: where the painted line's centre projects through the
//! camera model onto the band's middle row.

use nalgebra as na;
use untether_hil::camera::feed::CameraFeed;
use untether_hil::camera::model::CameraModel;
use untether_hil::scenario::Scenario;
use untether_shell::vision::Grey;
use untether_shell::vision::line::{LineDetector, LineParams};

fn course() -> Scenario {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../hil/scenarios/mobot.toml");
    Scenario::load(std::path::Path::new(path)).expect("the course loads")
}

/// The body standing 15 cm up at `(x, y)`, heading `yaw`.
fn body(x: f64, y: f64, yaw: f64) -> na::Isometry3<f64> {
    na::Isometry3::new(na::Vector3::new(x, y, 0.15), na::Vector3::z() * yaw)
}

/// Where the painted line's centre crosses image row `row`, from the image's centre
/// column, pixels: the polyline sampled every millimetre and projected.
fn truth(
    model: &CameraModel,
    scenario: &Scenario,
    pose: &na::Isometry3<f64>,
    row: f64,
) -> Option<f64> {
    let camera = pose * model.optical_in_body;
    let mut crossings = Vec::new();
    for line in &scenario.line {
        let mut previous: Option<[f64; 2]> = None;
        for w in line.points.windows(2) {
            let (a, b) = (na::Vector2::from(w[0]), na::Vector2::from(w[1]));
            let n = ((b - a).norm() / 0.001).ceil() as usize;
            for k in 0..=n {
                let p = a + (b - a) * (k as f64 / n as f64);
                let seen =
                    model.project(&camera.inverse_transform_point(&na::Point3::new(p.x, p.y, 0.0)));
                if let (Some(at), Some(before)) = (seen, previous)
                    && (before[1] - row) * (at[1] - row) <= 0.0
                    && (at[1] - before[1]).abs() > 1e-9
                {
                    let t = (row - before[1]) / (at[1] - before[1]);
                    crossings.push(before[0] + t * (at[0] - before[0]));
                }
                previous = seen;
            }
        }
    }
    let width = f64::from(model.lens.width);
    let inside: Vec<f64> = crossings
        .into_iter()
        .filter(|u| (0.0..width).contains(u))
        .collect();
    inside.first().map(|u| u - (width - 1.0) / 2.0)
}

#[test]
fn the_line_is_found_on_the_course_where_the_truth_puts_it() {
    // The band across the middle, and the one the follow reads (`camera.line_band`).
    for seed in 1..=3 {
        for band in [0.5, untether_shell::config::Camera::default().line_band] {
            judged_on(seed, band);
        }
    }
}

fn judged_on(seed: u64, band_centre: f64) {
    let mut scenario = course();
    let camera = scenario.camera.as_mut().expect("a camera");
    // Every frame fresh: each is judged against the pose it was exposed at.
    (camera.stale_probability, camera.drop_probability) = (0.0, 0.0);
    let model = CameraModel::new(camera);
    let mut feed = CameraFeed::new(&scenario, seed, 0).expect("a camera");
    let mut detector = LineDetector::new(LineParams {
        band_centre,
        ..LineParams::default()
    });
    let band = detector.band(model.lens.height as usize);
    let middle = (band.start + band.end - 1) as f64 / 2.0;
    let mut exposures = 0u64;
    let mut frame = |pose: &na::Isometry3<f64>| {
        // A second apart, so that the light has time to change.
        exposures += 1;
        feed.step(exposures * 1_000_000, pose, None);
        let captured = feed.due(u64::MAX).pop().expect("a frame");
        let image = &captured.image;
        Grey::from_rgb(image.width as usize, image.height as usize, &image.rgb).unwrap()
    };
    // Walking the first straight, off the line and turned, into and out of the
    // shadow, up to where the band meets the first turn.
    let mut worst: f64 = 0.0;
    let mut judged = 0;
    for k in 0..8 {
        let x = 0.1 * k as f64 - 0.2;
        let (y, yaw) = (0.06 * (k as f64 * 0.7).sin(), 0.2 * (k as f64 * 0.45).cos());
        let pose = body(x, y, yaw);
        let sighting = detector.detect(&frame(&pose));
        let expected = truth(&model, &scenario, &pose, middle);
        match (sighting.line, expected) {
            (Some(line), Some(truth)) => {
                let off = (line.offset_px - truth).abs();
                assert!(
                    off < 3.0,
                    "seed {seed}, band {band_centre}, x {x:.2}: seen at {:.1} px, the truth {truth:.1} px",
                    line.offset_px
                );
                worst = worst.max(off);
                judged += 1;
            }
            (seen, truth) => panic!(
                "seed {seed}, band {band_centre}, x {x:.2}: seen {seen:?}, the truth {truth:?}"
            ),
        }
    }
    eprintln!(
        "seed {seed}, band {band_centre}: {judged} frames of the course, the line within {worst:.2} px of the truth"
    );
    // Facing away from the course: pavement only.
    for k in 0..5 {
        let pose = body(0.5 + 0.1 * k as f64, -0.6, -1.4);
        assert_eq!(truth(&model, &scenario, &pose, middle), None);
        let s = detector.detect(&frame(&pose));
        assert_eq!(
            (s.line, s.lines),
            (None, 0),
            "seed {seed}, band {band_centre}, facing away, {k}: {s:?}"
        );
    }
}
