//! The leg model against itself and against hand-worked poses: FK, IK, Jacobians,
//! limits, contact points.

use super::*;

/// Round-trip tolerance: the 1e-9 m with f64; f32 carries ~7 digits.
#[cfg(not(feature = "f32"))]
const POSITION_TOLERANCE: Real = 1e-9;
#[cfg(feature = "f32")]
const POSITION_TOLERANCE: Real = 2e-5;

fn grid(l: &JointLimits, steps: usize) -> impl Iterator<Item = Real> + '_ {
    (0..=steps).map(move |i| l.lower + (l.upper - l.lower) * i as Real / steps as Real)
}

#[test]
fn fk_ik_fk_round_trip_over_the_joint_grid() {
    let mut checked = 0;
    for leg in Leg::ALL {
        let g = LITTLEDOG.leg(leg);
        for roll in grid(&g.limits[0], 8) {
            for pitch in grid(&g.limits[1], 24) {
                for knee in grid(&g.limits[2], 24) {
                    let target = g.foot_position([roll, pitch, knee]);
                    if cfg!(feature = "f32") && roll_conditioning(g, target) < 0.01 {
                        // Within a centimetre of the roll axis's singular circle,
                        // roll is ill-conditioned beyond f32's seven digits.
                        continue;
                    }
                    let q = g
                        .inverse(target)
                        .unwrap_or_else(|e| panic!("{leg:?} {:?}: {e:?}", [roll, pitch, knee]));
                    assert!(g.within_limits(q));
                    let error = (g.foot_position(q) - target).norm();
                    assert!(error <= POSITION_TOLERANCE, "{leg:?} {q:?}: {error}");
                    checked += 1;
                }
            }
        }
    }
    let skipped_at_most = if cfg!(feature = "f32") {
        4 * 9 * 25 * 25 / 10
    } else {
        0
    };
    assert!(checked >= 4 * 9 * 25 * 25 - skipped_at_most, "{checked}");
}

/// Distance of the foot from the circle where hip roll is singular.
fn roll_conditioning(g: &LegGeometry, target: Vector3) -> Real {
    let d = target - vec3(g.hip_roll_origin);
    let lateral = g.hip_pitch_offset_y + g.foot_center[1];
    sqrt((d.y * d.y + d.z * d.z - lateral * lateral).max(0.0))
}

#[test]
fn ik_returns_the_preferred_branch_for_a_standing_pose() {
    for leg in Leg::ALL {
        let g = LITTLEDOG.leg(leg);
        let q = if leg.is_front() {
            [0.1, 0.6, -1.2]
        } else {
            [-0.1, -0.6, 1.2]
        };
        let back = g.inverse(g.foot_position(q)).unwrap();
        for (a, b) in q.iter().zip(back) {
            assert!((a - b).abs() < 1e-4, "{leg:?}: {q:?} vs {back:?}");
        }
    }
}

#[test]
fn standing_feet_are_below_the_hips_and_mirror_left_right() {
    let fl = LITTLEDOG
        .leg(Leg::FrontLeft)
        .foot_position([0.0, 0.6, -1.2]);
    let fr = LITTLEDOG
        .leg(Leg::FrontRight)
        .foot_position([0.0, 0.6, -1.2]);
    assert!(fl.z < -0.14 && fl.z > -0.17, "{fl:?}");
    assert!((fl.x - fr.x).abs() < 1e-12 && (fl.y + fr.y).abs() < 1e-12);
}

#[test]
fn jacobian_matches_finite_differences() {
    let h: Real = if cfg!(feature = "f32") { 1e-3 } else { 1e-6 };
    let tol: Real = if cfg!(feature = "f32") { 2e-3 } else { 1e-8 };
    for leg in Leg::ALL {
        let g = LITTLEDOG.leg(leg);
        for q in [
            [0.0, 0.6, -1.2],
            [0.3, -0.5, 0.4],
            [-0.5, 1.9, -2.5],
            [0.2, 0.1, 0.9],
        ] {
            let numeric = g.numeric_jacobian(q, h);
            // An independent check of the finite differences: one column by hand.
            let mut plus = q;
            plus[2] += h;
            let by_hand = (g.foot_position(plus) - g.foot_position(q)) / h;
            assert!((by_hand - numeric.column(2)).norm() < 10.0 * tol.sqrt());
            for i in 0..3 {
                let error = (numeric.column(i) - g.jacobian(q).column(i)).norm();
                assert!(error < tol, "{leg:?} {q:?} joint {i}: {error}");
            }
        }
    }
}

#[test]
fn unreachable_and_out_of_limit_targets_are_errors() {
    let g = LITTLEDOG.leg(Leg::FrontLeft);
    let far = Vector3::new(0.101, 0.06, -0.5);
    assert_eq!(g.inverse(far), Err(IkError::OutOfReach));
    // On the roll axis, closer than the lateral offset: no solution at all.
    assert_eq!(
        g.inverse(Vector3::new(0.2, 0.03625, 0.0)),
        Err(IkError::OutOfReach)
    );
    assert_eq!(
        g.inverse(Vector3::new(Real::NAN, 0.0, 0.0)),
        Err(IkError::NonFinite)
    );
    // Reachable geometrically, but only with the hip rolled 1.2 rad outward.
    let rolled = LITTLEDOG
        .leg(Leg::FrontLeft)
        .foot_position([1.2, 0.6, -1.2]);
    assert_eq!(
        g.inverse(rolled),
        Err(IkError::OutsideLimits {
            joint: Joint::HipRoll
        })
    );
}

#[test]
fn contact_point_lies_one_radius_against_the_normal() {
    let c = Vector3::new(0.1, 0.05, -0.16);
    let p = LITTLEDOG
        .contact_point(c, Vector3::new(0.0, 0.0, 2.0))
        .unwrap();
    assert!((p - Vector3::new(0.1, 0.05, -0.17)).norm() < 1e-12);
    let tilted = Vector3::new(0.0, 1.0, 1.0);
    let p = LITTLEDOG.contact_point(c, tilted).unwrap();
    assert!(((c - p).norm() - 0.010).abs() < 1e-7);
    assert!((c - p).normalize().dot(&tilted.normalize()) > 1.0 - 1e-6);
    assert_eq!(
        LITTLEDOG.contact_point(c, Vector3::zeros()),
        Err(ContactError::BadNormal)
    );
}

#[test]
fn validation_names_what_is_wrong() {
    assert_eq!(LITTLEDOG.validate(), Ok(()));
    let mut g = LITTLEDOG;
    g.legs[2].limits[1] = JointLimits {
        lower: 1.0,
        upper: -1.0,
    };
    assert_eq!(
        g.validate(),
        Err(GeometryError::EmptyLimits {
            leg: Leg::HindLeft,
            joint: Joint::HipPitch
        })
    );
    let mut g = LITTLEDOG;
    g.legs[1].upper_leg_length = Real::NAN;
    assert_eq!(
        g.validate(),
        Err(GeometryError::NonFinite {
            leg: Some(Leg::FrontRight)
        })
    );
    let mut g = LITTLEDOG;
    g.foot_radius = -0.01;
    assert_eq!(g.validate(), Err(GeometryError::FootRadiusNegative));
}
