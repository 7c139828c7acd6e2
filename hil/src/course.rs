//! Navigation courses, drawn at random from a seed (`untether-hil gen-course`):
//! flat ground with red no-step patches between a start and a goal, the robot's
//! camera on, and a `[goal]` that says where the robot may walk and whether a
//! path exists (docs/scenarios.md).
//!
//! The area is `length` long and `width` across: from 0.3 m behind the start (at
//! the origin, facing +x) to 0.3 m past the goal (`length` ahead). Patches have
//! sides of 10–30 cm and any yaw; none comes within 0.35 m of the start or the
//! goal. One course in five (and only where there are patches enough) has a
//! wall: a row of overlapping 24 cm deep patches across the whole area, at
//! 35–65 % of the way, which no foot can step across.
//!
//! The ruling. A course has a path when a disc of radius [`PASS_RADIUS`] (the
//! crawl's footprint, its feet and their clearance, with room to turn) can move
//! from the start to the goal without touching a patch or leaving the area. A
//! course with a wall has none. A course that has neither (the disc is stopped,
//! yet no wall stands: a robot might or might not squeeze through) is
//! ambiguous, and its patches are drawn again from the same seed's stream, so
//! that every course's ruling holds for any robot of LittleDog's size.

use std::fmt::Write as _;

use crate::rng::Rng;
use crate::scenario::Patch;

/// The radius of the disc a path must let through, m.
pub const PASS_RADIUS: f64 = 0.22;
/// The share of courses with a wall.
pub const WALL_CHANCE: f64 = 0.2;
/// How close a patch may come to the start or the goal, m.
pub const KEEP_CLEAR: f64 = 0.35;
/// The most times an ambiguous course is drawn again.
const DRAWS: u32 = 200;

/// What course to draw.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CourseSpec {
    /// The seed.
    pub seed: u64,
    /// How many patches.
    pub patches: usize,
    /// From the start to the goal, m.
    pub length: f64,
    /// Across the area, m.
    pub width: f64,
}

impl Default for CourseSpec {
    fn default() -> Self {
        CourseSpec {
            seed: 1,
            patches: 10,
            length: 3.0,
            width: 1.6,
        }
    }
}

/// Why no course.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum CourseError {
    /// A length or width the generator cannot lay a course on.
    #[error("{what}: must be {range}, got {value}")]
    OutOfRange {
        /// Which.
        what: &'static str,
        /// Its range.
        range: &'static str,
        /// What was given.
        value: f64,
    },
    /// Too many patches.
    #[error("--patches: at most 200, got {0}")]
    Patches(usize),
    /// Every draw was ambiguous.
    #[error(
        "seed {seed}: {DRAWS} draws of {patches} patches all left it unclear whether a path exists; fewer patches or a wider course"
    )]
    Ambiguous {
        /// The seed.
        seed: u64,
        /// The patches asked for.
        patches: usize,
    },
}

/// A drawn course.
#[derive(Clone, Debug, PartialEq)]
pub struct Course {
    /// What was asked.
    pub spec: CourseSpec,
    /// The patches.
    pub patches: Vec<Patch>,
    /// The area the robot may walk in, `[[x0, y0], [x1, y1]]`.
    pub area: [[f64; 2]; 2],
    /// The goal.
    pub goal: [f64; 2],
    /// Whether it has a wall.
    pub wall: bool,
    /// Whether a path exists (the ruling).
    pub path: bool,
    /// How many draws were ambiguous before this one.
    pub redrawn: u32,
}

/// Draws the course `spec` asks for.
pub fn generate(spec: CourseSpec) -> Result<Course, CourseError> {
    let range = |what, range, value: f64, ok: bool| {
        if ok && value.is_finite() {
            Ok(())
        } else {
            Err(CourseError::OutOfRange { what, range, value })
        }
    };
    range(
        "--length",
        "1 to 20 m",
        spec.length,
        (1.0..=20.0).contains(&spec.length),
    )?;
    range(
        "--width",
        "0.8 to 5 m",
        spec.width,
        (0.8..=5.0).contains(&spec.width),
    )?;
    if spec.patches > 200 {
        return Err(CourseError::Patches(spec.patches));
    }
    let (l, w) = (spec.length, spec.width);
    let area = [[-0.3, -w / 2.0], [l + 0.3, w / 2.0]];
    let goal = [l, 0.0];
    let mut rng = Rng::stream(spec.seed, "course");
    let wall_patches = ((w + 0.2) / 0.26).ceil() as usize;
    let wall = spec.patches >= wall_patches && rng.chance(WALL_CHANCE);
    for redrawn in 0..DRAWS {
        let mut patches = Vec::with_capacity(spec.patches);
        if wall {
            let x = rng.uniform_in(0.35 * l, 0.65 * l);
            let span = w + 0.2;
            let step = span / wall_patches as f64;
            for i in 0..wall_patches {
                patches.push(red(
                    [x, -span / 2.0 + step * (i as f64 + 0.5)],
                    [0.24, step + 0.04],
                    0.0,
                ));
            }
        }
        while patches.len() < spec.patches {
            let p = red(
                [rng.uniform_in(0.0, l), rng.uniform_in(-w / 2.0, w / 2.0)],
                [rng.uniform_in(0.1, 0.3), rng.uniform_in(0.1, 0.3)],
                rng.uniform_in(0.0, std::f64::consts::PI),
            );
            if p.distance([0.0, 0.0]) >= KEEP_CLEAR && p.distance(goal) >= KEEP_CLEAR {
                patches.push(p);
            }
        }
        let passes = disc_passes(&patches, area, [0.0, 0.0], goal, PASS_RADIUS);
        if wall || passes {
            debug_assert!(!(wall && passes), "a wall lets no disc through");
            return Ok(Course {
                spec,
                patches,
                area,
                goal,
                wall,
                path: passes,
                redrawn,
            });
        }
    }
    Err(CourseError::Ambiguous {
        seed: spec.seed,
        patches: spec.patches,
    })
}

fn red(center: [f64; 2], size: [f64; 2], yaw: f64) -> Patch {
    Patch {
        center,
        size,
        yaw,
        color: [200, 30, 30],
    }
}

/// Whether a disc of `radius` moves from `start` to `goal` inside `area`
/// without touching a patch: a search over a 2 cm grid of its centre's places.
pub fn disc_passes(
    patches: &[Patch],
    area: [[f64; 2]; 2],
    start: [f64; 2],
    goal: [f64; 2],
    radius: f64,
) -> bool {
    const CELL: f64 = 0.02;
    let [[x0, y0], [x1, y1]] = area;
    let columns = ((x1 - x0) / CELL).ceil() as usize;
    let rows = ((y1 - y0) / CELL).ceil() as usize;
    let centre = |c: usize, r: usize| [x0 + (c as f64 + 0.5) * CELL, y0 + (r as f64 + 0.5) * CELL];
    let free = |p: [f64; 2]| {
        p[0] - x0 >= radius
            && x1 - p[0] >= radius
            && p[1] - y0 >= radius
            && y1 - p[1] >= radius
            && patches.iter().all(|patch| patch.distance(p) > radius)
    };
    let cell_of = |p: [f64; 2]| {
        (
            (((p[0] - x0) / CELL) as usize).min(columns - 1),
            (((p[1] - y0) / CELL) as usize).min(rows - 1),
        )
    };
    let (from, to) = (cell_of(start), cell_of(goal));
    let mut seen = vec![false; columns * rows];
    let mut queue = std::collections::VecDeque::from([from]);
    seen[from.1 * columns + from.0] = true;
    while let Some((c, r)) = queue.pop_front() {
        if (c, r) == to {
            return true;
        }
        for (dc, dr) in [(-1, 0), (1, 0), (0, -1), (0, 1)] {
            let (nc, nr) = (c as isize + dc, r as isize + dr);
            if nc < 0 || nr < 0 || nc as usize >= columns || nr as usize >= rows {
                continue;
            }
            let (nc, nr) = (nc as usize, nr as usize);
            if !seen[nr * columns + nc] && free(centre(nc, nr)) {
                seen[nr * columns + nc] = true;
                queue.push_back((nc, nr));
            }
        }
    }
    false
}

impl Course {
    /// The course as a scenario file (docs/scenarios.md).
    pub fn to_toml(&self) -> String {
        let s = &self.spec;
        let mut t = String::new();
        let _ = writeln!(
            t,
            "# Drawn by `untether-hil gen-course --seed {} --patches {} --length {} --width {}`.",
            s.seed, s.patches, s.length, s.width
        );
        let _ = writeln!(t, "name = \"course-{}\"", s.seed);
        let ruling = match (self.path, self.wall) {
            (true, _) => "a path exists".to_string(),
            (false, true) => "no path: a wall of patches stands across the area".to_string(),
            (false, false) => "no path".to_string(),
        };
        let _ = writeln!(
            t,
            "description = \"{} m to a goal past {} no-step patches; {ruling}.\"",
            s.length,
            self.patches.len()
        );
        let _ = writeln!(t, "\n[ground]\nfriction = 0.8\n\n[camera]\n");
        let _ = writeln!(t, "[robot]\nstart = [0.0, 0.0]\nyaw = 0.0\n");
        let [[x0, y0], [x1, y1]] = self.area;
        let _ = writeln!(
            t,
            "[goal]\nposition = [{}, {}]\ntolerance = 0.1\narea = [[{x0}, {y0}], [{x1}, {y1}]]\npath = {}",
            self.goal[0], self.goal[1], self.path
        );
        for p in &self.patches {
            let _ = writeln!(
                t,
                "\n[[patch]]\ncenter = [{:.4}, {:.4}]\nsize = [{:.4}, {:.4}]\nyaw = {:.4}\ncolor = [{}, {}, {}]",
                p.center[0],
                p.center[1],
                p.size[0],
                p.size[1],
                p.yaw,
                p.color[0],
                p.color[1],
                p.color[2]
            );
        }
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Scenario;

    /// Twenty courses: each a valid scenario with its goal, its patches clear of
    /// the start and goal, its ruling the disc's (a wall's, none), the same for
    /// the same seed; both rulings occur.
    #[test]
    fn courses_are_valid_scenarios_with_a_ruling_that_holds() {
        let (mut paths, mut walls) = (0, 0);
        for seed in 1..=20 {
            let course = generate(CourseSpec {
                seed,
                ..CourseSpec::default()
            })
            .unwrap();
            assert_eq!(
                course,
                generate(CourseSpec {
                    seed,
                    ..CourseSpec::default()
                })
                .unwrap()
            );
            let text = course.to_toml();
            let scenario = Scenario::parse(&text, "generated").unwrap();
            let goal = scenario.goal.as_ref().unwrap();
            assert_eq!(goal.path, course.path);
            assert_eq!(goal.position, [3.0, 0.0]);
            assert_eq!(scenario.patch.len(), 10);
            assert!(scenario.camera.is_some());
            for p in &scenario.patch {
                assert!(p.distance([0.0, 0.0]) >= KEEP_CLEAR - 1e-3, "{p:?}");
                assert!(p.distance(goal.position) >= KEEP_CLEAR - 1e-3, "{p:?}");
            }
            // Rounded to 0.1 mm in the file, the ruling stands.
            let passes = disc_passes(
                &scenario.patch,
                goal.area,
                [0.0, 0.0],
                goal.position,
                PASS_RADIUS,
            );
            assert_eq!(passes, course.path, "seed {seed}");
            assert_eq!(course.wall, !course.path, "seed {seed}: only a wall blocks");
            paths += usize::from(course.path);
            walls += usize::from(course.wall);
        }
        assert!(
            paths >= 10 && walls >= 1,
            "{paths} with a path, {walls} with a wall"
        );
    }

    /// A wall stops even a narrow disc, whatever else lies about.
    #[test]
    fn a_wall_lets_nothing_through() {
        let course = (1..200)
            .map(|seed| {
                generate(CourseSpec {
                    seed,
                    ..CourseSpec::default()
                })
                .unwrap()
            })
            .find(|c| c.wall)
            .unwrap();
        assert!(!course.path);
        assert!(!disc_passes(
            &course.patches,
            course.area,
            [0.0, 0.0],
            course.goal,
            0.01
        ));
    }

    #[test]
    fn bad_specs_are_named() {
        let e = generate(CourseSpec {
            length: 0.5,
            ..CourseSpec::default()
        })
        .unwrap_err();
        assert!(e.to_string().contains("--length"), "{e}");
        assert!(
            generate(CourseSpec {
                width: f64::NAN,
                ..CourseSpec::default()
            })
            .is_err()
        );
        assert!(
            generate(CourseSpec {
                patches: 201,
                ..CourseSpec::default()
            })
            .is_err()
        );
    }
}
