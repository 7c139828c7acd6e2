//! The calibration chessboard's motion: at rest, carried through the scenario's
//! waypoints, or waved in front of the camera at seeded poses. Its pose at every
//! physics step is what the camera renders and what the motion capture tracks.

use nalgebra as na;

use crate::rng::Rng;
use crate::scenario::{BoardWave, Chessboard};

/// A pose the board is at, at a time.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Key {
    at_s: f64,
    pose: na::Isometry3<f64>,
}

/// Where the board is over time.
#[derive(Clone, Debug, PartialEq)]
pub struct BoardMotion {
    rest: na::Isometry3<f64>,
    keys: Vec<Key>,
}

fn pose(position: [f64; 3], rpy: [f64; 3]) -> na::Isometry3<f64> {
    na::Isometry3::from_parts(
        na::Translation3::new(position[0], position[1], position[2]),
        na::UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

/// Smooth from 0 to 1 with zero speed at both ends (a hand starting and stopping).
fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

impl BoardMotion {
    /// The motion of `board` in the run seeded with `seed`.
    pub fn new(board: &Chessboard, seed: u64) -> BoardMotion {
        let rest = pose(board.position, board.rpy);
        let keys = match &board.wave {
            Some(wave) => waved(board, wave, &rest, seed),
            None => board
                .waypoint
                .iter()
                .map(|w| Key {
                    at_s: w.at_s,
                    pose: pose(w.position, w.rpy),
                })
                .collect(),
        };
        BoardMotion { rest, keys }
    }

    /// Its pose (its origin, the first inner corner, in the world) at `t_s`.
    pub fn pose_at(&self, t_s: f64) -> na::Isometry3<f64> {
        let mut from = Key {
            at_s: 0.0,
            pose: self.rest,
        };
        for key in &self.keys {
            if t_s < key.at_s {
                if from.pose == key.pose || t_s <= from.at_s {
                    return from.pose;
                }
                let f = smoothstep((t_s - from.at_s) / (key.at_s - from.at_s));
                let translation = from
                    .pose
                    .translation
                    .vector
                    .lerp(&key.pose.translation.vector, f);
                let rotation = from.pose.rotation.slerp(&key.pose.rotation, f);
                return na::Isometry3::from_parts(translation.into(), rotation);
            }
            from = *key;
        }
        from.pose
    }

    /// When it stops moving for good, s.
    pub fn settled_s(&self) -> f64 {
        self.keys.last().map_or(0.0, |k| k.at_s)
    }
}

/// The keys of a wave: for each view, arrive and hold; then back to rest. Each of
/// the five ranges (x, y, z, tilt about x, tilt about y) is cut into `views` equal
/// strata and each view takes one stratum of each, in seeded orders.
fn waved(board: &Chessboard, wave: &BoardWave, rest: &na::Isometry3<f64>, seed: u64) -> Vec<Key> {
    let mut rng = Rng::stream(seed, "chessboard.wave");
    let n = wave.views as usize;
    let mut strata = || {
        let mut order: Vec<usize> = (0..n).collect();
        for i in (1..n).rev() {
            let j = (rng.uniform() * (i + 1) as f64) as usize;
            order.swap(i, j.min(i));
        }
        order
            .into_iter()
            .map(|s| 2.0 * (s as f64 + rng.uniform()) / n as f64 - 1.0)
            .collect::<Vec<f64>>()
    };
    let [x, y, z, about_x, about_y]: [Vec<f64>; 5] = std::array::from_fn(|_| strata());
    let square = board.square;
    let centre = na::Translation3::new(
        0.5 * f64::from(board.inner_corners[0] - 1) * square,
        0.5 * f64::from(board.inner_corners[1] - 1) * square,
        0.0,
    );
    let mut keys = Vec::with_capacity(2 * n + 1);
    let mut t = wave.start_s;
    for i in 0..n {
        let shift = na::Translation3::new(
            x[i] * wave.spread[0],
            y[i] * wave.spread[1],
            z[i] * wave.spread[2],
        );
        let tilt = na::UnitQuaternion::from_euler_angles(
            about_x[i] * wave.tilt,
            about_y[i] * wave.tilt,
            0.0,
        );
        let held = shift * rest * centre * tilt * centre.inverse();
        t += wave.move_s;
        keys.push(Key {
            at_s: t,
            pose: held,
        });
        t += wave.hold_s;
        keys.push(Key {
            at_s: t,
            pose: held,
        });
    }
    keys.push(Key {
        at_s: t + wave.move_s,
        pose: *rest,
    });
    keys
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::BoardWaypoint;

    fn board() -> Chessboard {
        Chessboard {
            inner_corners: [9, 6],
            square: 0.025,
            position: [0.5, 0.0, 0.1],
            rpy: [1.0, 0.0, -1.5],
            body_id: 2,
            waypoint: Vec::new(),
            wave: None,
        }
    }

    #[test]
    fn a_board_without_motion_rests() {
        let m = BoardMotion::new(&board(), 1);
        assert_eq!(m.pose_at(0.0), m.pose_at(100.0));
        assert_eq!(m.settled_s(), 0.0);
    }

    #[test]
    fn waypoints_are_reached_on_time_and_the_last_is_held() {
        let mut b = board();
        b.waypoint = vec![
            BoardWaypoint {
                at_s: 1.0,
                position: [0.6, 0.1, 0.2],
                rpy: [0.0, 0.0, 0.0],
            },
            BoardWaypoint {
                at_s: 3.0,
                position: [0.4, -0.1, 0.2],
                rpy: [0.5, 0.0, 0.0],
            },
        ];
        let m = BoardMotion::new(&b, 1);
        let at = |t| m.pose_at(t).translation.vector;
        assert!((at(1.0) - na::Vector3::new(0.6, 0.1, 0.2)).norm() < 1e-12);
        assert!((at(2.0) - na::Vector3::new(0.5, 0.0, 0.2)).norm() < 1e-12);
        assert!((at(9.0) - na::Vector3::new(0.4, -0.1, 0.2)).norm() < 1e-12);
        assert!((m.pose_at(9.0).rotation.euler_angles().0 - 0.5).abs() < 1e-12);
        // Smooth: it starts from rest without a jump.
        assert!((at(1e-3) - na::Vector3::new(0.5, 0.0, 0.1)).norm() < 1e-5);
    }

    #[test]
    fn a_wave_holds_each_view_and_covers_its_ranges() {
        let mut b = board();
        let wave = BoardWave::default();
        b.wave = Some(wave.clone());
        let m = BoardMotion::new(&b, 7);
        let period = wave.hold_s + wave.move_s;
        let mut ys = Vec::new();
        for i in 0..wave.views {
            let arrive = wave.start_s + f64::from(i) * period + wave.move_s;
            let held = m.pose_at(arrive + 0.01);
            assert_eq!(held, m.pose_at(arrive + wave.hold_s - 0.01));
            // Its centre stays within the spread of the rest pose's centre.
            let c = na::Point3::new(0.1, 0.0625, 0.0);
            let d = held * c - BoardMotion::new(&board(), 7).pose_at(0.0) * c;
            for k in 0..3 {
                assert!(d[k].abs() <= wave.spread[k] + 1e-12, "{d}");
            }
            ys.push(d[1]);
        }
        // The strata cover the range: both ends are visited.
        let (lo, hi) = ys
            .iter()
            .fold((0.0f64, 0.0f64), |(l, h), y| (l.min(*y), h.max(*y)));
        assert!(
            lo < -0.8 * wave.spread[1] && hi > 0.8 * wave.spread[1],
            "{lo} {hi}"
        );
        assert_eq!(m.pose_at(m.settled_s() + 1.0), m.pose_at(0.0));
        assert_ne!(BoardMotion::new(&b, 8), m, "the seed moves it elsewhere");
    }
}
