//! A navigation judged by the HIL's truth: did the body end at the goal, and did
//! any foot land in a patch?
//!
//! A footfall is a foot's contact, from the tick it touches the ground to the
//! tick it lifts. It is a violation if at any tick of it the foot's disc (its
//! centre's place on the ground, the foot's radius around it) overlaps a true
//! patch polygon: a foot that lands beside a patch and slides into it counts.

use untether_recording::messages::{Goal, NoStep};

/// One tick of the truth: the body's place and each foot's contact and centre.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TruthTick {
    /// Simulated time, s.
    pub time_s: f64,
    /// The body's centre on the ground, m.
    pub body: [f64; 2],
    /// Per foot: in contact, and its centre's place on the ground, m.
    pub feet: [(bool, [f64; 2]); 4],
}

/// The verdict.
#[derive(Clone, Debug, PartialEq)]
pub struct NavJudged {
    /// Whether the body ended within the goal's tolerance.
    pub reached: bool,
    /// Where it ended, m from the goal.
    pub distance_m: f64,
    /// Footfalls, all feet.
    pub footfalls: usize,
    /// Footfalls on a patch.
    pub violations: usize,
    /// Where each violating footfall first touched a patch: foot, time, place.
    pub on_patches: Vec<(usize, f64, [f64; 2])>,
}

/// How far `p` is from the convex polygon `corners` (0 inside).
pub fn distance_to(corners: &[[f64; 2]; 4], p: [f64; 2]) -> f64 {
    if crate::mapping::judge::inside(corners, p) {
        return 0.0;
    }
    (0..4)
        .map(|i| crate::race::judge::distance_to_segment(p, corners[i], corners[(i + 1) % 4]))
        .fold(f64::INFINITY, f64::min)
}

/// Judges `ticks` against the goal and the patches, feet of radius
/// `foot_radius`; `None` without ticks.
pub fn judge(
    goal: &Goal,
    patches: &[NoStep],
    ticks: &[TruthTick],
    foot_radius: f64,
) -> Option<NavJudged> {
    let last = ticks.last()?;
    let distance_m = (last.body[0] - goal.position[0]).hypot(last.body[1] - goal.position[1]);
    let (mut footfalls, mut on_patches) = (0, Vec::new());
    let mut down = [false; 4];
    let mut violated = [false; 4];
    for t in ticks {
        for (leg, (contact, centre)) in t.feet.iter().enumerate() {
            if *contact && !down[leg] {
                footfalls += 1;
                violated[leg] = false;
            }
            down[leg] = *contact;
            if *contact
                && !violated[leg]
                && patches
                    .iter()
                    .any(|p| distance_to(&p.corners, *centre) < foot_radius)
            {
                violated[leg] = true;
                on_patches.push((leg, t.time_s, *centre));
            }
        }
    }
    Some(NavJudged {
        reached: distance_m <= goal.tolerance,
        distance_m,
        footfalls,
        violations: on_patches.len(),
        on_patches,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn goal() -> Goal {
        Goal {
            position: [1.0, 0.0],
            tolerance: 0.1,
            area: [[-0.3, -0.5], [1.3, 0.5]],
            path: true,
        }
    }

    fn tick(time_s: f64, body: [f64; 2], contact: [bool; 4], at: [f64; 2]) -> TruthTick {
        TruthTick {
            time_s,
            body,
            feet: contact.map(|c| (c, at)),
        }
    }

    #[test]
    fn a_footfall_whose_disc_touches_a_patch_is_one_violation() {
        let patch = NoStep {
            corners: [[0.5, -0.1], [0.7, -0.1], [0.7, 0.1], [0.5, 0.1]],
        };
        let ticks = [
            tick(0.0, [0.0, 0.0], [true; 4], [0.3, 0.0]),
            // Every foot lifts, then lands 5 mm beside the patch: the disc of 1 cm
            // touches it.
            tick(0.1, [0.5, 0.0], [false; 4], [0.3, 0.0]),
            tick(0.2, [0.5, 0.0], [true; 4], [0.495, 0.0]),
            tick(0.3, [0.5, 0.0], [true; 4], [0.495, 0.0]),
            tick(0.4, [0.95, 0.02], [false; 4], [0.9, 0.0]),
            tick(0.5, [0.95, 0.02], [true; 4], [0.9, 0.0]),
        ];
        let j = judge(&goal(), &[patch], &ticks, 0.01).unwrap();
        assert_eq!(j.footfalls, 12);
        assert_eq!(j.violations, 4, "{j:?}");
        assert!(j.reached);
        assert!((j.distance_m - 0.05385).abs() < 1e-4);
        assert_eq!(distance_to(&patch.corners, [0.6, 0.0]), 0.0);
        assert!((distance_to(&patch.corners, [0.8, 0.2]) - 0.02f64.sqrt()).abs() < 1e-12);
        let far = judge(&goal(), &[patch], &ticks[..2], 0.01).unwrap();
        assert!(!far.reached);
        assert_eq!(far.violations, 0);
    }
}
