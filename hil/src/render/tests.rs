//! The renderer against the camera model: where patches, lines, light, boards and boxes land.

use super::*;
use crate::scenario::{CameraSpec, Chessboard, Patch as PatchSpec};

fn renderer() -> Renderer {
    Renderer::new(CameraModel::new(&CameraSpec::default()))
}

/// The body standing 15 cm up at the origin, heading along x.
fn standing() -> na::Isometry3<f64> {
    na::Isometry3::translation(0.0, 0.0, 0.15)
}

/// The pixel a world point lands on.
fn pixel_of(r: &Renderer, body: &na::Isometry3<f64>, p: [f64; 3]) -> [f64; 2] {
    let camera = body * r.model().optical_in_body;
    r.model()
        .project(&camera.inverse_transform_point(&na::Point3::from(p)))
        .expect("in front of the camera")
}

#[test]
fn a_patch_on_the_ground_is_where_the_model_projects_it_with_soft_edges() {
    let r = renderer();
    let scenario = Scenario {
        patch: vec![PatchSpec {
            center: [0.6, 0.0],
            size: [0.2, 0.2],
            yaw: 0.3,
            color: [200, 30, 30],
        }],
        ..Scenario::default()
    };
    let scene = Scene::new(&scenario);
    let image = r.render(&scene, &standing(), None);
    let [u, v] = pixel_of(&r, &standing(), [0.6, 0.0, 0.0]);
    assert_eq!(
        image.pixel(u.round() as u32, v.round() as u32),
        [200, 30, 30]
    );
    // The ground elsewhere.
    let [u, v] = pixel_of(&r, &standing(), [0.6, 0.4, 0.0]);
    assert_eq!(
        image.pixel(u.round() as u32, v.round() as u32),
        [128, 128, 128]
    );
    // Along the patch's near edge (slanted across the rows) the pixels mix the
    // two colours.
    let mut mixed = 0;
    let (c, s) = (0.3f64.cos(), 0.3f64.sin());
    for k in 0..=20 {
        let y = -0.09 + 0.009 * f64::from(k);
        let (ex, ey) = (0.6 + c * -0.1 - s * y, s * -0.1 + c * y);
        let [u, v] = pixel_of(&r, &standing(), [ex, ey, 0.0]);
        mixed += (v.floor() as u32 - 1..v.ceil() as u32 + 2)
            .map(|row| image.pixel(u.round() as u32, row)[1])
            .filter(|g| *g > 30 && *g < 128)
            .count();
    }
    assert!(mixed >= 10, "{mixed} antialiased pixels on the edge");
}

#[test]
fn a_shadow_darkens_the_ground_and_the_line_on_it_and_a_grain_varies_it() {
    let r = renderer();
    let scenario = Scenario {
        ground: crate::scenario::Ground {
            color: [100, 100, 100],
            ..Default::default()
        },
        line: vec![crate::scenario::Line {
            points: vec![[0.3, 0.0], [1.0, 0.0]],
            width: 0.05,
            color: [220, 220, 220],
        }],
        lighting: vec![crate::scenario::Lighting {
            center: [0.5, 0.0],
            size: [0.2, 0.6],
            yaw: 0.0,
            gain: 0.5,
            edge: 0.0,
        }],
        ..Scenario::default()
    };
    let image = r.render(&Scene::new(&scenario), &standing(), None);
    let at = |p: [f64; 2]| {
        let [u, v] = pixel_of(&r, &standing(), [p[0], p[1], 0.0]);
        image.pixel(u.round() as u32, v.round() as u32)
    };
    assert_eq!(at([0.5, 0.15]), [50, 50, 50], "the ground in the shadow");
    assert_eq!(at([0.5, 0.0]), [110, 110, 110], "the line in the shadow");
    assert_eq!(at([0.7, 0.15]), [100, 100, 100], "the ground in the sun");
    assert_eq!(at([0.7, 0.0]), [220, 220, 220], "the line in the sun");
    let grained = Scenario {
        ground: crate::scenario::Ground {
            color: [100, 100, 100],
            texture: 0.2,
            ..Default::default()
        },
        ..Scenario::default()
    };
    let image = r.render(&Scene::new(&grained), &standing(), None);
    let greys: Vec<f64> = (0..image.height)
        .step_by(7)
        .flat_map(|v| (0..image.width).step_by(7).map(move |u| (u, v)))
        .map(|(u, v)| f64::from(image.pixel(u, v)[0]))
        .filter(|&g| g > 0.0)
        .collect();
    let mean = greys.iter().sum::<f64>() / greys.len() as f64;
    let sd = (greys.iter().map(|g| (g - mean).powi(2)).sum::<f64>() / greys.len() as f64).sqrt();
    assert!(
        (mean - 100.0).abs() < 5.0 && sd > 4.0 && sd < 20.0,
        "grain mean {mean}, sd {sd}"
    );
}

#[test]
fn a_chessboard_corner_lies_where_the_model_projects_it() {
    let r = renderer();
    let board = Chessboard {
        inner_corners: [9, 6],
        square: 0.025,
        position: [0.5, -0.1, 0.05],
        // Standing up, facing the robot: its x along world y, its y up.
        rpy: [
            std::f64::consts::FRAC_PI_2,
            0.0,
            std::f64::consts::FRAC_PI_2,
        ],
        body_id: 2,
        waypoint: Vec::new(),
        wave: None,
    };
    let pose = na::Isometry3::from_parts(
        na::Translation3::new(0.5, -0.1, 0.05),
        na::UnitQuaternion::from_euler_angles(board.rpy[0], board.rpy[1], board.rpy[2]),
    );
    let scenario = Scenario {
        chessboard: Some(board),
        ..Scenario::default()
    };
    let scene = Scene::new(&scenario);
    let body = na::Isometry3::from_parts(
        na::Translation3::new(0.0, 0.0, 0.15),
        na::UnitQuaternion::from_euler_angles(0.0, -0.45, 0.0),
    );
    let image = r.render(&scene, &body, Some(&pose));
    // An inner corner: the squares around it alternate dark and light.
    for (i, j) in [(0, 0), (4, 3), (8, 5)] {
        let corner = pose * na::Point3::new(0.025 * f64::from(i), 0.025 * f64::from(j), 0.0);
        let [u, v] = pixel_of(&r, &body, corner.coords.into());
        let at =
            |du: f64, dv: f64| image.pixel((u + du).round() as u32, (v + dv).round() as u32)[0];
        let quadrants = [at(-3.0, -3.0), at(3.0, -3.0), at(3.0, 3.0), at(-3.0, 3.0)];
        let dark = quadrants.map(|q| q < 80);
        assert!(
            dark[0] == dark[2] && dark[1] == dark[3] && dark[0] != dark[1],
            "corner ({i}, {j}) at ({u:.1}, {v:.1}): {quadrants:?}"
        );
    }
}

#[test]
fn a_box_hides_the_ground_behind_it() {
    let r = renderer();
    let scenario = Scenario::parse(
        "[[box]]\ncenter = [0.6, 0.0]\nsize = [0.1, 0.3, 0.1]\ncolor = [40, 160, 40]\n",
        "t",
    )
    .unwrap();
    let scene = Scene::new(&scenario);
    let image = r.render(&scene, &standing(), None);
    let [u, v] = pixel_of(&r, &standing(), [0.55, 0.0, 0.05]);
    let px = image.pixel(u.round() as u32, v.round() as u32);
    assert!(px[1] > px[0] && px[1] > px[2], "the box's face: {px:?}");
}
