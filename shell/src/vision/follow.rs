//! Following a painted line (thesis 3.3, the Mobot race).
//!
//! The camera sees the line half a metre ahead of the body; steering by where it
//! crosses the image would turn the robot half a metre early at every bend. So the
//! line of each frame is cast onto the ground ([`on_ground`]: the camera's
//! calibration and the body's pose at the frame's exposure), kept as a path in the
//! world ([`LinePath`]), and the body steers along that path by pure pursuit
//! ([`Follower`]): toward the first point of it a look-ahead distance away, on the
//! arc that reaches it. A line out of sight is walked to its last point seen; then
//! the walk slows and turns toward the side the line went, searching, a quarter
//! turn at most; then it stops and says so.

use std::collections::VecDeque;
use std::ops::Range;

use nalgebra as na;
use untether_core::camera::Lens;
use untether_core::time::Instant;
use untether_core::{Isometry3, Real};

use super::line::Line;

/// A point on the ground, world x and y, m.
pub type Ground = na::Vector2<f64>;

/// Where the line crosses the band's top and bottom rows, cast through the camera
/// at `camera` (the optical frame in the world) onto the plane `z = ground_z`:
/// `[near, far]`, or `None` if either ray misses the ground (the camera looking up).
pub fn on_ground(
    line: &Line,
    band: Range<usize>,
    width: usize,
    lens: &Lens,
    camera: &Isometry3,
    ground_z: f64,
) -> Option<[Ground; 2]> {
    if band.is_empty() {
        return None;
    }
    let middle = band.start as f64 + (band.len() - 1) as f64 / 2.0;
    let centre = (width.max(1) - 1) as f64 / 2.0;
    let cast = |row: usize| {
        let u = centre + line.offset_px + line.slant * (row as f64 - middle);
        let ray = camera.rotation * lens.ray(u, row as Real);
        let origin = camera.translation.vector;
        if ray.z >= -1e-6 {
            return None;
        }
        let s = (ground_z - origin.z) / ray.z;
        Some(Ground::new(origin.x + s * ray.x, origin.y + s * ray.y))
    };
    Some([cast(band.end - 1)?, cast(band.start)?])
}

/// Points the path keeps: at the spacing below, 10 m of line.
const PATH_POINTS: usize = 1000;

/// The line seen so far, as points on the ground in the order the camera came to
/// them, and when it was last seen.
#[derive(Clone, Debug, Default)]
pub struct LinePath {
    points: VecDeque<Ground>,
    seen: Option<Instant>,
    /// The direction the newest sighting ran in (near to far, unit): where the line
    /// went as it left the view.
    heading: Option<Ground>,
    /// Sightings refused for landing far from the path's end (another line, a
    /// misreading) or on the line walked.
    refused: u64,
    /// The last points taken, passed or not: the bend the line was on.
    tail: VecDeque<Ground>,
    /// The points passed, the oldest forgotten after 10 m: the line walked.
    walked: VecDeque<Ground>,
}

/// Points the line's bend is measured over: its last 0.4 m.
const BEND_POINTS: usize = 41;

impl LinePath {
    /// The path points are kept apart by, m.
    pub const SPACING: f64 = 0.01;
    /// The furthest a sighting's near end may lie from the path's end, m: as far as
    /// the band reaches along the ground, and the line's own width.
    pub const JUMP: f64 = 0.3;
    /// How near both ends of a sighting lie to points passed for it to be the line
    /// already walked, m: the line's width and the casting's error.
    pub const WALKED: f64 = 0.08;

    /// A path with no point.
    pub fn new() -> Self {
        LinePath::default()
    }

    /// Forgets the line: the next sighting starts it again (a follow that begins).
    pub fn clear(&mut self) {
        *self = LinePath {
            refused: self.refused,
            ..LinePath::default()
        };
    }

    /// The line a frame exposed at `at` showed, `[near, far]` on the ground: the
    /// part beyond the path's end extends it (the first sighting starts it);
    /// one whose ends both lie more than [`LinePath::JUMP`] from the end is
    /// refused (another line, a misreading); once every point is passed, any is
    /// taken (the line found again by a search) but the line already walked: one
    /// whose ends both lie within [`LinePath::WALKED`] of points passed. Whether it
    /// was taken.
    pub fn extend(&mut self, at: Instant, [near, far]: [Ground; 2]) -> bool {
        let walked = |p: Ground| self.walked.iter().any(|w| (w - p).norm() <= Self::WALKED);
        let far_from_end = self
            .points
            .back()
            .is_some_and(|end| (near - end).norm() > Self::JUMP && (far - end).norm() > Self::JUMP);
        if far_from_end || (walked(near) && walked(far)) {
            self.refused += 1;
            return false;
        }
        self.seen = Some(self.seen.map_or(at, |s| s.max(at)));
        let length = (far - near).norm();
        if length > 0.0 {
            self.heading = Some((far - near) / length);
        }
        let steps = (length / Self::SPACING).ceil().max(1.0) as usize;
        for k in 0..=steps {
            let p = near + (far - near) * (k as f64 / steps as f64);
            // Beyond the end: farther from it than the spacing, and ahead of it
            // along the sighting's direction.
            let beyond = self.points.back().is_none_or(|end| {
                (p - end).norm() >= Self::SPACING - 1e-9 && (p - end).dot(&(far - near)) > 0.0
            });
            if beyond {
                if self.points.len() == PATH_POINTS {
                    self.points.pop_front();
                }
                self.points.push_back(p);
                if self.tail.len() == BEND_POINTS {
                    self.tail.pop_front();
                }
                self.tail.push_back(p);
            }
        }
        true
    }

    /// The exposure of the newest sighting taken.
    pub fn seen(&self) -> Option<Instant> {
        self.seen
    }

    /// The direction the line ran in at its newest sighting (unit, on the ground).
    pub fn heading(&self) -> Option<Ground> {
        self.heading
    }

    /// The curvature the line was on where it was last seen, 1/m (positive to
    /// the left): a parabola fitted through its last 0.4 m taken (seen, passed or
    /// not); none before half of that is seen.
    pub fn bend(&self) -> Option<f64> {
        let (first, last) = (*self.tail.front()?, *self.tail.back()?);
        let chord = last - first;
        let length = chord.norm();
        if self.tail.len() < BEND_POINTS / 2 || length < 1e-9 {
            return None;
        }
        // y = a + b x + c x² along the chord (x ahead, y to its left).
        let (along, left) = (chord / length, Ground::new(-chord.y, chord.x) / length);
        let mut normal = na::Matrix3::<f64>::zeros();
        let mut moment = na::Vector3::<f64>::zeros();
        for p in &self.tail {
            let (x, y) = ((p - first).dot(&along), (p - first).dot(&left));
            let row = na::Vector3::new(1.0, x, x * x);
            normal += row * row.transpose();
            moment += row * y;
        }
        let [_, b, c] = normal.lu().solve(&moment)?.into();
        // Its curvature halfway along.
        let slope = b + c * length;
        Some(2.0 * c / (1.0 + slope * slope).powf(1.5))
    }

    /// Sightings refused.
    pub fn refused(&self) -> u64 {
        self.refused
    }

    /// The points not yet passed.
    pub fn points(&self) -> impl ExactSizeIterator<Item = &Ground> {
        self.points.iter()
    }

    /// Forgets the points the body at `body` has passed: those behind it or within
    /// `reach` of it, from the oldest on; the first left is the one to steer for.
    pub fn pass(&mut self, body: &Isometry3, reach: f64) -> Option<Ground> {
        while let Some(p) = self.points.front() {
            let local = in_body(body, p);
            if local.x > 0.0 && local.norm() >= reach {
                return Some(*p);
            }
            if self.walked.len() == PATH_POINTS {
                self.walked.pop_front();
            }
            self.walked.extend(self.points.pop_front());
        }
        None
    }
}

/// The body's place on the ground.
fn body_xy(body: &Isometry3) -> Ground {
    Ground::new(body.translation.x, body.translation.y)
}

/// A ground point in the body's horizontal frame (x ahead, y left), m.
fn in_body(body: &Isometry3, p: &Ground) -> Ground {
    let t = body.translation.vector;
    let yaw = untether_core::odometry::heading(&body.rotation);
    let d = Ground::new(p.x - t.x, p.y - t.y);
    let (s, c) = yaw.sin_cos();
    Ground::new(c * d.x + s * d.y, -s * d.x + c * d.y)
}

/// How the follower steers and when it gives up.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FollowParams {
    /// The pure pursuit's look-ahead, m.
    pub reach: f64,
    /// The walk's speed while it searches, a fraction of the asked one.
    pub search_speed: f64,
    /// How far the body turns searching once the path has run out, rad: as far
    /// whatever the gait's speed.
    pub search_turn: f64,
    /// The longest a search takes, s (a body that cannot turn gives up too).
    pub search_s: f64,
}

impl Default for FollowParams {
    fn default() -> Self {
        FollowParams {
            reach: 0.15,
            search_speed: 0.5,
            search_turn: 2.0 * std::f64::consts::FRAC_PI_3,
            search_s: 60.0,
        }
    }
}

/// What the follower asks of the walk.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Steer {
    /// Walk on with this curvature (1/m, positive to the left).
    Follow {
        /// Curvature, 1/m.
        curvature: f64,
    },
    /// The path has run out: walk slower, turning this way, looking for it.
    Search {
        /// Curvature, 1/m.
        curvature: f64,
        /// The speed, a fraction of the asked one.
        speed: f64,
    },
    /// Searched in vain: stop.
    Lost,
}

/// A line last seen running this far from the body's heading left the view turning
/// (rad, 15°): the search turns toward it.
const SEARCH_TURNED: f64 = 0.26;

/// A search goes on along the line's last bend if it was at least this fraction
/// of the tightest: a curve, not a straight line's wobble.
const SEARCH_ARC: f64 = 0.25;

/// Pure pursuit along a [`LinePath`], and the search when it runs out.
#[derive(Clone, Debug)]
pub struct Follower {
    params: FollowParams,
    /// When the path ran out, the body's heading then and the search's
    /// curvature, while it stays out.
    out_since: Option<(Instant, f64, f64)>,
}

impl Follower {
    /// A follower that has not steered yet.
    pub fn new(params: FollowParams) -> Self {
        Follower {
            params,
            out_since: None,
        }
    }

    /// Its settings.
    pub fn params(&self) -> &FollowParams {
        &self.params
    }

    /// The curvature a search starts on, the path having run out with the body
    /// at `body`: toward where the line went as it left the view, as tightly as
    /// the gait turns at the search's shorter step (a curve tighter than the
    /// view's reach, a corner); for a line that left it straight ahead, on along
    /// the bend it was on but no wider than the gait's tightest turn at full
    /// step, or as tightly as it can toward the side its end lies on (left if
    /// dead ahead).
    fn search_curvature(&self, body: &Isometry3, path: &LinePath, tightest: f64) -> f64 {
        // The gait turns as far per step at any step's length: a shorter one
        // turns tighter.
        let sharpest = tightest / self.params.search_speed;
        let went = path.heading().map(|d| {
            let ahead = in_body(body, &(body_xy(body) + d));
            ahead.y.atan2(ahead.x)
        });
        match went {
            Some(angle) if angle.abs() >= SEARCH_TURNED => sharpest.copysign(angle),
            _ => match path.bend() {
                // A curve that left the view is tighter than the view reaches:
                // at least as tight as the gait turns at full step.
                Some(bend) if bend.abs() >= SEARCH_ARC * tightest => {
                    bend.abs().clamp(tightest, sharpest).copysign(bend)
                }
                _ if path
                    .tail
                    .back()
                    .is_some_and(|end| in_body(body, end).y < 0.0) =>
                {
                    -sharpest
                }
                _ => sharpest,
            },
        }
    }

    /// The steering at `now` for the body at `body` (the estimate, in the world the
    /// path was cast in); `tightest` is the curvature the gait can turn at most.
    pub fn steer(
        &mut self,
        now: Instant,
        body: &Isometry3,
        path: &mut LinePath,
        tightest: f64,
    ) -> Steer {
        if let Some(target) = path.pass(body, self.params.reach) {
            self.out_since = None;
            let local = in_body(body, &target);
            // The arc through the body, tangent to its heading, that reaches the
            // target.
            let curvature = (2.0 * local.y / local.norm_squared()).clamp(-tightest, tightest);
            return Steer::Follow { curvature };
        }
        let heading = untether_core::odometry::heading(&body.rotation) as f64;
        let curvature = self.search_curvature(body, path, tightest);
        let (since, from, curvature) = *self.out_since.get_or_insert((now, heading, curvature));
        let turned = (heading - from).rem_euclid(std::f64::consts::TAU);
        let turned = turned.min(std::f64::consts::TAU - turned);
        if turned >= self.params.search_turn || (now - since).secs() >= self.params.search_s {
            return Steer::Lost;
        }
        Steer::Search {
            curvature,
            speed: self.params.search_speed,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use untether_core::camera::Mount;

    fn at(s: f64) -> Instant {
        Instant::from_micros((s * 1e6) as u64)
    }

    fn body(x: f64, y: f64, yaw: f64) -> Isometry3 {
        Isometry3::new(
            untether_core::Vector3::new(x as Real, y as Real, 0.2),
            untether_core::Vector3::new(0.0, 0.0, yaw as Real),
        )
    }

    fn lens() -> Lens {
        Lens {
            width: 640,
            height: 480,
            fx: 500.0,
            fy: 500.0,
            cx: 319.5,
            cy: 239.5,
            distortion: [0.0; 5],
        }
    }

    /// A camera 0.3 m up looking ahead and 30° down: a line down the image's
    /// centre lies on the ground straight ahead, and the band's bottom row is the
    /// nearer; a line right of the centre is right of the body.
    #[test]
    fn a_line_is_cast_onto_the_ground_ahead() {
        let mount = Mount {
            position_m: [0.0, 0.0, 0.1],
            rpy_rad: [0.0, 30f64.to_radians() as Real, 0.0],
        };
        let camera = body(0.0, 0.0, 0.0) * mount.optical_in_body();
        let straight = Line {
            offset_px: 0.0,
            slant: 0.0,
            rows: 96,
        };
        let [near, far] = on_ground(&straight, 192..288, 640, &lens(), &camera, 0.0).unwrap();
        assert!(near.x > 0.2 && far.x > near.x, "{near} {far}");
        assert!(near.y.abs() < 1e-9 && far.y.abs() < 1e-9);
        // The middle row's ray is the optical axis: 0.3 m up, 30° down.
        let expected = 0.3 / 30f64.to_radians().tan();
        assert!(near.x < expected && far.x > expected);
        let right = Line {
            offset_px: 80.0,
            ..straight
        };
        let [near, far] = on_ground(&right, 192..288, 640, &lens(), &camera, 0.0).unwrap();
        assert!(near.y < 0.0 && far.y < near.y, "{near} {far}");
        // Looking up, nothing lands.
        let up = Mount {
            rpy_rad: [0.0, -30f64.to_radians() as Real, 0.0],
            ..mount
        };
        let camera = body(0.0, 0.0, 0.0) * up.optical_in_body();
        assert_eq!(
            on_ground(&straight, 0..96, 640, &lens(), &camera, 0.0),
            None
        );
    }

    /// Overlapping sightings extend the path beyond its end only, evenly spaced;
    /// one far from the end is refused; passed points are forgotten.
    #[test]
    fn the_path_grows_at_its_end_and_is_passed() {
        let mut path = LinePath::new();
        let p = |x: f64, y: f64| Ground::new(x, y);
        path.extend(at(0.0), [p(0.4, 0.0), p(0.7, 0.0)]);
        assert_eq!(path.points().len(), 31);
        path.extend(at(0.1), [p(0.45, 0.001), p(0.75, 0.001)]);
        assert_eq!(path.points().len(), 36);
        let xs: Vec<f64> = path.points().map(|q| q.x).collect();
        assert!(xs.windows(2).all(|w| w[1] > w[0]), "{xs:?}");
        path.extend(at(0.2), [p(3.0, 2.0), p(3.3, 2.0)]);
        assert_eq!((path.points().len(), path.refused()), (36, 1));
        assert_eq!(path.seen(), Some(at(0.1)));
        let next = path.pass(&body(0.5, 0.0, 0.0), 0.15).unwrap();
        assert!((next.x - 0.65).abs() < 0.011, "{next}");
        assert!(path.points().all(|q| q.x >= 0.64));
        assert_eq!(path.pass(&body(1.0, 0.0, 0.0), 0.15), None);
        assert_eq!(path.points().len(), 0);
    }

    /// On a line to the left the follower turns left, on one straight ahead it
    /// goes straight; with the path run out it searches toward the line's last
    /// bend, then stops.
    #[test]
    fn the_follower_pursues_then_searches_then_gives_up() {
        let mut follower = Follower::new(FollowParams::default());
        let mut path = LinePath::new();
        let p = |x: f64, y: f64| Ground::new(x, y);
        path.extend(at(0.0), [p(0.1, 0.0), p(0.5, 0.0)]);
        match follower.steer(at(0.0), &body(0.0, 0.0, 0.0), &mut path, 3.0) {
            Steer::Follow { curvature } => assert!(curvature.abs() < 1e-9),
            other => panic!("{other:?}"),
        }
        // The body 5 cm right of the line: back toward it, to the left.
        match follower.steer(at(0.1), &body(0.0, -0.05, 0.0), &mut path, 3.0) {
            Steer::Follow { curvature } => assert!(curvature > 1.0, "{curvature}"),
            other => panic!("{other:?}"),
        }
        // Past the end: a search to the left, the way it last turned, at the
        // tightest curvature of its half-length step; once turned a third, lost.
        let beyond = body(0.6, 0.0, 0.0);
        let search = Steer::Search {
            curvature: 6.0,
            speed: 0.5,
        };
        assert_eq!(follower.steer(at(1.0), &beyond, &mut path, 3.0), search);
        let turning = body(0.7, 0.1, 2.05);
        assert_eq!(follower.steer(at(20.0), &turning, &mut path, 3.0), search);
        let turned = body(0.7, 0.15, 2.1);
        assert_eq!(
            follower.steer(at(21.0), &turned, &mut path, 3.0),
            Steer::Lost
        );
        // A body that does not turn gives up after the longest search.
        let mut stuck = Follower::new(FollowParams::default());
        let mut empty = LinePath::new();
        assert_eq!(stuck.steer(at(0.0), &beyond, &mut empty, 3.0), search);
        assert_eq!(stuck.steer(at(59.9), &beyond, &mut empty, 3.0), search);
        assert_eq!(stuck.steer(at(60.0), &beyond, &mut empty, 3.0), Steer::Lost);
        // Seen again, followed again.
        path.extend(at(21.1), [p(0.7, 0.0), p(1.0, 0.0)]);
        assert!(matches!(
            follower.steer(at(21.1), &beyond, &mut path, 3.0),
            Steer::Follow { .. }
        ));
    }

    /// A line last seen running off to one side (a hairpin out of the view): the
    /// search turns that way as tightly as it can, whatever the bend before.
    #[test]
    fn a_search_turns_toward_where_the_line_went() {
        for (side, expected) in [(1.0, 6.0), (-1.0, -6.0)] {
            let mut follower = Follower::new(FollowParams::default());
            let mut path = LinePath::new();
            let p = |x: f64, y: f64| Ground::new(x, y);
            path.extend(at(0.0), [p(0.2, 0.0), p(0.3, 0.3 * side)]);
            let past = body(0.5, 0.0, 0.0);
            assert_eq!(
                follower.steer(at(1.0), &past, &mut path, 3.0),
                Steer::Search {
                    curvature: expected,
                    speed: 0.5
                }
            );
        }
    }

    /// Once every point is passed, a sighting anywhere is taken (the line found
    /// again after a corner's search) but along the line walked.
    #[test]
    fn a_passed_path_takes_the_line_found_again() {
        let mut path = LinePath::new();
        let p = |x: f64, y: f64| Ground::new(x, y);
        path.extend(at(0.0), [p(0.1, 0.0), p(0.3, 0.0)]);
        assert!(!path.extend(at(0.1), [p(1.5, 0.4), p(1.7, 0.4)]));
        assert_eq!(path.refused(), 1);
        assert_eq!(path.pass(&body(0.5, 0.0, 0.0), 0.15), None);
        // The line walked, seen again turning back: refused.
        assert!(!path.extend(at(0.15), [p(0.28, 0.03), p(0.12, -0.02)]));
        assert_eq!(path.refused(), 2);
        assert!(path.extend(at(0.2), [p(0.6, 0.4), p(0.6, 0.6)]));
        assert_eq!(path.points().len(), 21);
        path.clear();
        assert_eq!(
            (path.points().len(), path.bend(), path.refused()),
            (0, None, 2)
        );
        assert!(path.extend(at(0.3), [p(0.28, 0.03), p(0.12, -0.02)]));
    }

    /// The bend is the curvature of the line's last 0.4 m, whichever way it runs:
    /// an arc's, to either side; a straight line's none (within a tenth or so).
    #[test]
    fn the_bend_is_the_curvature_of_the_lines_last_stretch() {
        for (radius, heading) in [
            (0.5, 0.0_f64),
            (-0.5, 2.0),
            (0.8, -1.0),
            (f64::INFINITY, 0.7),
        ] {
            let mut path = LinePath::new();
            assert_eq!(path.bend(), None);
            let at_s = |s: f64| {
                let (c, d) = heading.sin_cos();
                let (along, aside) = if radius.is_finite() {
                    (
                        radius * (s / radius).sin(),
                        radius * (1.0 - (s / radius).cos()),
                    )
                } else {
                    (s, 0.0)
                };
                Ground::new(1.0 + d * along - c * aside, 2.0 + c * along + d * aside)
            };
            // Sightings 0.2 m long, each 5 cm on from the last.
            for k in 0..20 {
                let s = 0.05 * k as f64;
                path.extend(at(0.1 * k as f64), [at_s(s), at_s(s + 0.2)]);
            }
            let bend = path.bend().expect("a bend");
            // A parabola through a fifth of a circle reads its curvature a tenth
            // high.
            let expected = 1.0 / radius;
            assert!(
                (bend - expected).abs() <= 0.15 * expected.abs() + 0.02,
                "radius {radius}: {bend}"
            );
        }
    }
}
