//! Fixed vision workloads, a 640 × 480 RGB frame at a time, for counting the
//! instructions a frame costs on the board (`cargo xtask bench-vision` runs them
//! under callgrind) and timing them beside OpenCV doing the same work on the host.
//!
//! The frames are two views of textured pavement with a white line, the second
//! the first moved by a few pixels, played alternately as a stream: the line
//! detector reads each frame's band; the tracker builds each grey frame's pyramid
//! and tracks ten points into it from the frame before; a whole frame's
//! conversion to grey is counted on its own; and the ground rectification casts
//! each frame onto an overhead map's grid (2 cm cells, 3 m ahead and 3 m across)
//! from a camera on the boom.

use crate::mapping::{Grid, rectify};
use crate::vision::Grey;
use crate::vision::line::{LineDetector, LineParams};
use crate::vision::lk::LucasKanade;
use crate::vision::pyramid::Pyramid;

/// The frames' sides, pixels.
pub const WIDTH: usize = 640;
/// The frames' sides, pixels.
pub const HEIGHT: usize = 480;

/// A vision workload.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Work {
    /// The line detector on each frame's band (converted to grey, band only).
    Line,
    /// The pyramid of a grey frame and ten points tracked into it from the frame
    /// before (a camera's YUYV frames are grey for nothing: their Y bytes).
    Track,
    /// A whole RGB frame to grey.
    Grey,
    /// A frame rectified onto the ground's grid ([`crate::mapping::rectify()`]).
    Ground,
}

impl Work {
    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Work::Line => "line",
            Work::Track => "track",
            Work::Grey => "grey",
            Work::Ground => "ground",
        }
    }

    /// The work named `name`.
    pub fn named(name: &str) -> Option<Work> {
        [Work::Line, Work::Track, Work::Grey, Work::Ground]
            .into_iter()
            .find(|w| w.name() == name)
    }
}

/// The points tracked: ten, spread over the view as a corner picker would.
pub const POINTS: [[f32; 2]; 10] = [
    [120.0, 100.0],
    [320.0, 90.0],
    [520.0, 110.0],
    [80.0, 240.0],
    [250.0, 230.0],
    [400.0, 250.0],
    [560.0, 240.0],
    [140.0, 380.0],
    [420.0, 400.0],
    [500.0, 370.0],
];

/// Pavement with a white line, seen from the robot, moved right and down by
/// `shift` pixels: RGB, rows top to bottom.
pub fn pavement(shift: [f64; 2]) -> Vec<u8> {
    let mut rgb = Vec::with_capacity(WIDTH * HEIGHT * 3);
    for y in 0..HEIGHT {
        for x in 0..WIDTH {
            let (u, v) = (x as f64 - shift[0], y as f64 - shift[1]);
            let grain = 18.0 * (u / 7.1).sin() * (v / 5.3).cos()
                + 14.0 * ((u + 2.0 * v) / 11.7).sin()
                + 9.0 * ((3.0 * u - v) / 9.9).cos();
            let line = (u - 300.0 - 0.3 * (v - 240.0)).abs();
            let white = (14.0 - line).clamp(0.0, 1.0);
            let grey = 115.0 + grain + white * (215.0 - 115.0 - grain);
            for tint in [1.0, 0.97, 0.92] {
                rgb.push((grey * tint).round().clamp(0.0, 255.0) as u8);
            }
        }
    }
    rgb
}

/// Why a vision workload could not run.
#[derive(Debug, thiserror::Error)]
pub enum VisionBenchError {
    /// A work name that is not one of [`Work`]'s.
    #[error("no work {name:?}: line, track, grey or ground")]
    UnknownWork {
        /// The name given.
        name: String,
    },
    /// OpenCV refused the reference work.
    #[cfg(feature = "opencv")]
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
}

/// What a run of a workload gave: its checksum, and the wall time a frame took
/// (the views' making not counted).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ran {
    /// The checksum of what it found.
    pub checksum: f64,
    /// Seconds a frame.
    pub per_frame_s: f64,
}

/// Runs the work named `work` on `frames` frames of the stream, ours or (with
/// `opencv`, host builds) OpenCV's.
pub fn run(work: &str, frames: u64, opencv: bool) -> Result<Ran, VisionBenchError> {
    let work = Work::named(work).ok_or_else(|| VisionBenchError::UnknownWork {
        name: work.to_string(),
    })?;
    let views = views();
    let start = std::time::Instant::now();
    #[cfg(feature = "opencv")]
    let checksum = if opencv {
        opencv_frames(work, &views, frames)?
    } else {
        self::frames(work, &views, frames)
    };
    #[cfg(not(feature = "opencv"))]
    let checksum = {
        let _ = opencv;
        self::frames(work, &views, frames)
    };
    Ok(Ran {
        checksum,
        per_frame_s: start.elapsed().as_secs_f64() / frames.max(1) as f64,
    })
}

/// The stream's two views, RGB.
pub fn views() -> [Vec<u8>; 2] {
    [pavement([0.0, 0.0]), pavement([3.4, -2.2])]
}

/// The camera the ground is rectified from: 640 × 480, f 550 px, a little barrel
/// distortion (the HIL's default camera's as calibrated, rounded).
pub fn ground_lens() -> untether_core::camera::Lens {
    untether_core::camera::Lens {
        width: WIDTH as u32,
        height: HEIGHT as u32,
        fx: 550.0,
        fy: 550.0,
        cx: 319.5,
        cy: 239.5,
        distortion: [-0.05, 0.02, 0.0, 0.0, 0.0],
    }
}

/// Where the camera is for frame `k`: its optical frame 30 cm up, looking ahead
/// along world x pitched 0.45 rad down, swaying a centimetre from frame to frame.
pub fn ground_camera(k: u64) -> untether_core::Isometry3 {
    use untether_core::{UnitQuaternion, Vector3, camera::optical_in_link};
    let sway = if k.is_multiple_of(2) { 0.0 } else { 0.01 };
    let pitched = UnitQuaternion::from_euler_angles(sway, 0.45, sway);
    untether_core::Isometry3::from_parts(
        Vector3::new(sway, sway, 0.3).into(),
        pitched * optical_in_link(),
    )
}

/// The overhead grid the ground is rectified onto: 2 cm cells, 3 m ahead of the
/// camera and 1.5 m to each side.
pub fn ground_grid() -> Grid {
    // 150 × 150 cells of 2 cm: within Grid::MOST.
    Grid::new([0.0, -1.5], 0.02, 150, 150).unwrap_or_else(|e| unreachable!("{e}"))
}

/// How far out the ground is rectified, m.
pub const GROUND_RANGE: f64 = 3.0;

/// Runs `work` on `frames` frames of the stream of `views`; a checksum of what it
/// found, so that nothing is optimised away.
pub fn frames(work: Work, views: &[Vec<u8>; 2], frames: u64) -> f64 {
    let mut checksum = 0.0;
    match work {
        Work::Line => {
            let mut detector = LineDetector::new(LineParams::default());
            let band = detector.band(HEIGHT);
            for k in 0..frames {
                let rgb = &views[(k % 2) as usize][band.start * WIDTH * 3..band.end * WIDTH * 3];
                let Ok(grey) = Grey::from_rgb(WIDTH, band.len(), rgb) else {
                    return f64::NAN;
                };
                match detector.detect_band(&grey.pixels, WIDTH, HEIGHT, band.start) {
                    Ok(s) => checksum += s.line.map_or(-1.0, |l| l.offset_px) + s.threshold,
                    Err(_) => return f64::NAN,
                }
            }
        }
        Work::Track => {
            let lk = LucasKanade::default();
            let greys: Vec<Grey> = views
                .iter()
                .filter_map(|v| Grey::from_rgb(WIDTH, HEIGHT, v).ok())
                .collect();
            if greys.len() != 2 {
                return f64::NAN;
            }
            let pyramid = |k: u64| -> Pyramid { lk.pyramid(greys[(k % 2) as usize].clone()) };
            let mut previous = pyramid(1);
            for k in 0..frames {
                let next = pyramid(k);
                for t in lk.track(&previous, &next, &POINTS).into_iter().flatten() {
                    checksum += f64::from(t.at[0] + t.at[1]);
                }
                previous = next;
            }
        }
        Work::Grey => {
            for k in 0..frames {
                match Grey::from_rgb(WIDTH, HEIGHT, &views[(k % 2) as usize]) {
                    Ok(g) => checksum += f64::from(g.pixels[(k as usize * 7919) % g.pixels.len()]),
                    Err(_) => return f64::NAN,
                }
            }
        }
        Work::Ground => {
            let (lens, grid) = (ground_lens(), ground_grid());
            for k in 0..frames {
                let camera = ground_camera(k);
                let view = &views[(k % 2) as usize];
                match rectify(view, &lens, &camera, 0.0, &grid, GROUND_RANGE) {
                    Ok(o) => {
                        checksum += o
                            .cells
                            .iter()
                            .flatten()
                            .map(|s| f64::from(s.rgb[1]))
                            .sum::<f64>()
                    }
                    Err(_) => return f64::NAN,
                }
            }
        }
    }
    checksum
}

/// The same work done by OpenCV on the host (its `cvtColor`, `meanStdDev` and
/// `threshold` on the band; `cvtColor`, `buildOpticalFlowPyramid` and
/// `calcOpticalFlowPyrLK`), for timing beside [`frames`].
#[cfg(feature = "opencv")]
pub fn opencv_frames(work: Work, views: &[Vec<u8>; 2], frames: u64) -> opencv::Result<f64> {
    use opencv::core::{Mat, Point2f, Rect, Scalar, Size, TermCriteria, Vector};
    use opencv::prelude::*;
    use opencv::{imgproc, video};
    let views: Vec<Mat> = views
        .iter()
        .map(|rgb| {
            Mat::new_rows_cols_with_data(HEIGHT as i32, (WIDTH * 3) as i32, rgb)
                .and_then(|m| m.reshape(3, HEIGHT as i32).and_then(|m| m.try_clone()))
        })
        .collect::<opencv::Result<_>>()?;
    let mut checksum = 0.0;
    match work {
        Work::Line => {
            let band = LineDetector::new(LineParams::default()).band(HEIGHT);
            let rows = Rect::new(0, band.start as i32, WIDTH as i32, band.len() as i32);
            for k in 0..frames {
                let roi = Mat::roi(&views[(k % 2) as usize], rows)?;
                let (mut grey, mut bright) = (Mat::default(), Mat::default());
                imgproc::cvt_color_def(&roi, &mut grey, imgproc::COLOR_RGB2GRAY)?;
                let (mut mean, mut sd) = (Scalar::default(), Scalar::default());
                opencv::core::mean_std_dev(&grey, &mut mean, &mut sd, &opencv::core::no_array())?;
                let level = mean[0] + 2.5 * sd[0];
                imgproc::threshold(&grey, &mut bright, level, 255.0, imgproc::THRESH_BINARY)?;
                checksum += f64::from(opencv::core::count_non_zero(&bright)?);
            }
        }
        Work::Track => {
            let window = Size::new(21, 21);
            let greys = views
                .iter()
                .map(|v| {
                    let mut grey = Mat::default();
                    imgproc::cvt_color_def(v, &mut grey, imgproc::COLOR_RGB2GRAY).map(|()| grey)
                })
                .collect::<opencv::Result<Vec<Mat>>>()?;
            let pyramid = |k: u64| -> opencv::Result<Vector<Mat>> {
                let mut levels = Vector::<Mat>::new();
                video::build_optical_flow_pyramid_def(
                    &greys[(k % 2) as usize],
                    &mut levels,
                    window,
                    3,
                )?;
                Ok(levels)
            };
            let points: Vector<Point2f> = POINTS.iter().map(|p| Point2f::new(p[0], p[1])).collect();
            let criteria = TermCriteria::new(
                opencv::core::TermCriteria_COUNT + opencv::core::TermCriteria_EPS,
                30,
                0.01,
            )?;
            let mut previous = pyramid(1)?;
            for k in 0..frames {
                let next = pyramid(k)?;
                let mut found = Vector::<Point2f>::new();
                let (mut status, mut err) = (Vector::<u8>::new(), Vector::<f32>::new());
                video::calc_optical_flow_pyr_lk(
                    &previous,
                    &next,
                    &points,
                    &mut found,
                    &mut status,
                    &mut err,
                    window,
                    3,
                    criteria,
                    0,
                    1e-4,
                )?;
                checksum += found.iter().map(|p| f64::from(p.x + p.y)).sum::<f64>();
                previous = next;
            }
        }
        Work::Grey => {
            for k in 0..frames {
                let mut grey = Mat::default();
                imgproc::cvt_color_def(
                    &views[(k % 2) as usize],
                    &mut grey,
                    imgproc::COLOR_RGB2GRAY,
                )?;
                checksum += f64::from(*grey.at_2d::<u8>(240, (k % 640) as i32)?);
            }
        }
        Work::Ground => checksum = opencv_ground(&views, frames)?,
    }
    Ok(checksum)
}

/// The ground's rectification by OpenCV: the grid's cell centres projected
/// through the camera (`projectPoints`, its distortion), the cells outside the
/// image or behind the camera marked, then `remap` (bilinear) onto the grid.
#[cfg(feature = "opencv")]
fn opencv_ground(views: &[opencv::core::Mat], frames: u64) -> opencv::Result<f64> {
    use opencv::core::{Mat, Point2f, Point3f, Scalar, Vector};
    use opencv::prelude::*;
    use opencv::{calib3d, imgproc};
    let (lens, grid) = (ground_lens(), ground_grid());
    let (columns, rows) = (grid.columns(), grid.rows());
    let centres: Vector<Point3f> = (0..rows)
        .flat_map(|r| (0..columns).map(move |c| (c, r)))
        .map(|(c, r)| {
            let [x, y] = grid.centre(c, r);
            Point3f::new(x as f32, y as f32, 0.0)
        })
        .collect();
    let k = Mat::from_slice_2d(&[
        [lens.fx, 0.0, lens.cx],
        [0.0, lens.fy, lens.cy],
        [0.0, 0.0, 1.0],
    ])?;
    let distortion = Mat::from_slice(&lens.distortion)?;
    let mut checksum = 0.0;
    for f in 0..frames {
        let to_optical = ground_camera(f).inverse();
        let r = to_optical.rotation.to_rotation_matrix();
        let m = r.matrix();
        let rotation = Mat::from_slice_2d(&[
            [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
            [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
            [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
        ])?;
        let mut rvec = Mat::default();
        calib3d::rodrigues_def(&rotation, &mut rvec)?;
        let t = to_optical.translation.vector;
        let t = [t.x, t.y, t.z];
        let tvec = Mat::from_slice(&t)?;
        let mut pixels = Vector::<Point2f>::new();
        calib3d::project_points_def(&centres, &rvec, &tvec, &k, &distortion, &mut pixels)?;
        // Cells left at −1 map outside the image: remap's border, black.
        let unmapped = || {
            Mat::new_rows_cols_with_default(
                rows as i32,
                columns as i32,
                opencv::core::CV_32F,
                Scalar::all(-1.0),
            )
        };
        let (mut map_x, mut map_y) = (unmapped()?, unmapped()?);
        let at = ground_camera(f).translation.vector;
        for (i, p) in pixels.iter().enumerate() {
            let [x, y] = grid.centre(i % columns, i / columns);
            // In front of the camera and within its reach (projectPoints maps
            // the ground behind it into the image too).
            let q = to_optical * nalgebra::Point3::new(x, y, 0.0);
            let (dx, dy) = (x - at.x, y - at.y);
            let ahead = q.z > 0.0 && (dx * dx + dy * dy + at.z * at.z).sqrt() <= GROUND_RANGE;
            if ahead {
                *map_x.at_2d_mut::<f32>((i / columns) as i32, (i % columns) as i32)? = p.x;
                *map_y.at_2d_mut::<f32>((i / columns) as i32, (i % columns) as i32)? = p.y;
            }
        }
        let mut overhead = Mat::default();
        imgproc::remap(
            &views[(f % 2) as usize],
            &mut overhead,
            &map_x,
            &map_y,
            imgproc::INTER_LINEAR,
            opencv::core::BORDER_CONSTANT,
            Scalar::all(0.0),
        )?;
        checksum += opencv::core::sum_elems(&overhead)?[1];
    }
    Ok(checksum)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_workloads_see_the_line_and_track_the_points() {
        let mut detector = LineDetector::new(LineParams::default());
        let grey = Grey::from_rgb(WIDTH, HEIGHT, &pavement([0.0, 0.0])).unwrap();
        let line = detector.detect(&grey).line.expect("the line is seen");
        // Drawn through column 300 at row 240, the band's middle.
        assert!((line.offset_px - (300.0 - 319.5)).abs() < 1.0, "{line:?}");
        let lk = LucasKanade::default();
        let first = lk.pyramid(grey);
        let second = lk.pyramid(Grey::from_rgb(WIDTH, HEIGHT, &pavement([3.4, -2.2])).unwrap());
        for (p, t) in POINTS.iter().zip(lk.track(&first, &second, &POINTS)) {
            let t = t.unwrap();
            let moved = [t.at[0] - p[0], t.at[1] - p[1]];
            assert!(
                (moved[0] - 3.4).abs() < 0.1 && (moved[1] + 2.2).abs() < 0.1,
                "{p:?}: {moved:?}"
            );
        }
        let views = views();
        assert!(frames(Work::Line, &views, 4).is_finite());
        assert!(frames(Work::Track, &views, 4).is_finite());
        assert_eq!(Work::named("track"), Some(Work::Track));
        assert_eq!(Work::named("edges"), None);
        let e = run("edges", 1, false).unwrap_err().to_string();
        assert_eq!(e, "no work \"edges\": line, track, grey or ground");
        // The rectified ground: most of the grid ahead is in view.
        let o = rectify(
            &views[0],
            &ground_lens(),
            &ground_camera(0),
            0.0,
            &ground_grid(),
            GROUND_RANGE,
        )
        .unwrap();
        assert!(o.seen() > 5000, "{} cells seen", o.seen());
        assert!(frames(Work::Ground, &views, 2).is_finite());
    }
}
