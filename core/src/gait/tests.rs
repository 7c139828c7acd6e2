//! The gaits on their own: stability, reachability, rolling feet, steering,
//! parameter changes.
//!
//! One file over 600 lines: the gait's properties, each a test, read together.

use super::*;
use crate::kinematics::LITTLEDOG;

#[test]
fn exercises_keep_the_feet_reachable_and_start_from_the_stance() {
    let gait = Gait::new(GaitKind::Crawl, GaitParams::CRAWL, LITTLEDOG, Instant::ZERO).unwrap();
    let stand = Leg::ALL.map(|l| gait.home(l));
    assert_eq!(exercise::sway(&stand, 0.0, 0.03, 2.0), stand);
    for i in 0..800 {
        let t = i as Real * 0.01;
        for feet in [
            exercise::sway(&stand, t, 0.03, 2.0),
            exercise::wiggle(&stand, t, 1.0, 4.0),
        ] {
            for leg in Leg::ALL {
                assert!(
                    LITTLEDOG.leg(leg).inverse(feet[leg.index()]).is_ok(),
                    "{leg:?} at {t}"
                );
            }
        }
    }
    // The wiggle really tilts: some foot rises relative to the body by > 1 cm.
    let w = exercise::wiggle(&stand, 3.1, 1.0, 4.0);
    assert!(w.iter().zip(&stand).any(|(a, b)| (a.z - b.z).abs() > 0.01));
}

fn samples(kind: GaitKind, params: GaitParams) -> impl Iterator<Item = GaitSample> {
    let mut gait = Gait::new(kind, params, LITTLEDOG, Instant::ZERO).unwrap();
    let ticks = (params.period * 100.0 * 3.0) as u64;
    (0..ticks).map(move |i| gait.sample(Instant::from_millis(10 * i)))
}

#[test]
fn the_crawl_keeps_three_feet_down_and_the_body_over_them() {
    let mut worst: Real = 1.0;
    for steering in [0.0, 0.5, -1.0] {
        let params = GaitParams {
            steering,
            ..GaitParams::CRAWL
        };
        for s in samples(GaitKind::Crawl, params) {
            assert!(s.stance_count() >= 3, "{s:?}");
            worst = worst.min(support_margin(&s.feet, &s.stance));
        }
    }
    eprintln!("worst stability margin {worst:.4} m");
    assert!(worst > 0.01, "stability margin {worst} m");
}

/// The stance set asked for ahead of a sample is the one the sample reports,
/// across cycle boundaries, parameter changes and a slower period.
#[test]
fn the_stance_ahead_of_a_sample_is_the_samples() {
    for (kind, params) in [
        (GaitKind::Crawl, GaitParams::CRAWL),
        (GaitKind::Trot, GaitParams::TROT),
    ] {
        let mut gait = Gait::new(kind, params, LITTLEDOG, Instant::from_millis(500)).unwrap();
        for i in 0..(params.period * 400.0) as u64 {
            let now = Instant::from_millis(7 * i);
            if i % 97 == 0 {
                let changed = GaitParams {
                    steering: if i % 2 == 0 { 0.5 } else { -0.3 },
                    period: params.period * if i % 3 == 0 { 1.25 } else { 1.0 },
                    ..params
                };
                gait.set_params(changed).unwrap();
            }
            let ahead = gait.stance(now);
            assert_eq!(ahead, gait.sample(now).stance, "{kind:?} at {now:?}");
        }
    }
}

#[test]
fn the_trot_swings_diagonal_pairs() {
    for s in samples(GaitKind::Trot, GaitParams::TROT) {
        assert_eq!(s.stance[0], s.stance[3], "FL and HR together");
        assert_eq!(s.stance[1], s.stance[2], "FR and HL together");
        assert!(s.stance_count() >= 2);
    }
}

#[test]
fn every_target_of_both_gaits_is_reachable() {
    for (kind, params) in [
        (GaitKind::Crawl, GaitParams::CRAWL),
        (GaitKind::Trot, GaitParams::TROT),
    ] {
        for steering in [-1.0, 0.0, 1.0] {
            let params = GaitParams { steering, ..params };
            let mut gait = Gait::new(kind, params, LITTLEDOG, Instant::ZERO).unwrap();
            for i in 0..(params.period * 200.0) as u64 {
                gait.joint_targets(Instant::from_millis(10 * i)).unwrap();
            }
        }
    }
}

#[test]
fn planted_feet_move_back_one_step_per_cycle_and_targets_are_continuous() {
    let params = GaitParams::CRAWL;
    let mut gait = Gait::new(GaitKind::Crawl, params, LITTLEDOG, Instant::ZERO).unwrap();
    let mut last = gait.sample(Instant::ZERO);
    let mut largest_jump: Real = 0.0;
    for i in 1..(params.period * 1000.0) as u64 {
        let s = gait.sample(Instant::from_millis(i));
        for leg in 0..4 {
            largest_jump = largest_jump.max((s.feet[leg] - last.feet[leg]).norm());
        }
        last = s;
    }
    // A foot moves at most ~10 cm in a swing of 0.36 s: under 1 mm per ms.
    assert!(largest_jump < 1e-3, "{largest_jump}");
    assert_eq!(gait.sample(Instant::from_millis(2400)).cycle, 1);
}

#[test]
fn planted_feet_roll_so_their_contact_points_keep_their_distances() {
    // Each planted foot's point of contact is its centre less what the foot has
    // rolled from home (r times the shin's pitch forward, the hip's roll sideways).
    // Rigid ground under a rigid body: while two feet stay planted, their contact
    // points keep their distance, for either gait and any steering. The centres
    // do not: the shins turn at different rates.
    let r = LITTLEDOG.foot_radius;
    let home = |gait: &Gait, leg: Leg| LITTLEDOG.leg(leg).inverse(gait.home(leg)).unwrap();
    let contact = |leg: Leg, h: [Real; 3], centre: Vector3| {
        let q = LITTLEDOG.leg(leg).inverse(centre).unwrap();
        centre - Vector3::new(r * (q[1] + q[2] - h[1] - h[2]), -r * (q[0] - h[0]), 0.0)
    };
    let (mut contacts_moved, mut centres_moved): (Real, Real) = (0.0, 0.0);
    for (kind, params) in [
        (GaitKind::Crawl, GaitParams::CRAWL),
        (GaitKind::Trot, GaitParams::TROT),
    ] {
        for steering in [0.0, 0.7, -1.0] {
            let params = GaitParams { steering, ..params };
            let mut gait = Gait::new(kind, params, LITTLEDOG, Instant::ZERO).unwrap();
            let h = Leg::ALL.map(|leg| home(&gait, leg));
            // For each pair planted together: their distances when it began.
            let mut since: [[Option<(Real, Real)>; 4]; 4] = [[None; 4]; 4];
            for tick in 0..(params.period * 300.0) as u64 {
                let s = gait.sample(Instant::from_millis(10 * tick));
                for a in Leg::ALL {
                    for b in Leg::ALL {
                        let (i, j) = (a.index(), b.index());
                        if !(s.stance[i] && s.stance[j]) || i >= j {
                            since[i][j] = None;
                            continue;
                        }
                        let c = (contact(a, h[i], s.feet[i]) - contact(b, h[j], s.feet[j])).norm();
                        let f = (s.feet[i] - s.feet[j]).norm();
                        let (c0, f0) = *since[i][j].get_or_insert((c, f));
                        contacts_moved = contacts_moved.max((c - c0).abs());
                        centres_moved = centres_moved.max((f - f0).abs());
                    }
                }
            }
        }
    }
    eprintln!(
        "planted pairs: contact points {:.1} µm, centres {:.2} mm",
        contacts_moved * 1e6,
        centres_moved * 1e3
    );
    assert!(
        contacts_moved < 2e-5,
        "contact points moved {contacts_moved} m"
    );
    assert!(
        centres_moved > 1e-3,
        "the feet do not roll: {centres_moved} m"
    );
}

#[test]
fn steering_turns_the_stance_feet() {
    // A planted foot turns clockwise in the body frame when the body turns left.
    let fl = Leg::FrontLeft.index();
    let angle = |v: Vector3| crate::math::atan2(v.y, v.x);
    let turn = |steering| {
        let params = GaitParams {
            steering,
            ..GaitParams::CRAWL
        };
        let mut gait = Gait::new(GaitKind::Crawl, params, LITTLEDOG, Instant::ZERO).unwrap();
        let a = gait.sample(Instant::from_millis(1300));
        let b = gait.sample(Instant::from_millis(1500));
        assert!(a.stance[fl] && b.stance[fl]);
        angle(b.feet[fl]) - angle(a.feet[fl])
    };
    assert!(turn(1.0) < turn(0.0) && turn(0.0) < turn(-1.0));
}

#[test]
fn bad_parameters_are_named_and_new_ones_wait_for_the_cycle() {
    let bad = GaitParams {
        steering: 1.5,
        ..GaitParams::CRAWL
    };
    assert_eq!(
        Gait::new(GaitKind::Crawl, bad, LITTLEDOG, Instant::ZERO).unwrap_err(),
        GaitError::OutOfRange {
            field: GaitField::Steering
        }
    );
    let nan = GaitParams {
        period: Real::NAN,
        ..GaitParams::CRAWL
    };
    assert!(nan.validate().is_err());
    let mut gait = Gait::new(GaitKind::Crawl, GaitParams::CRAWL, LITTLEDOG, Instant::ZERO).unwrap();
    let faster = GaitParams {
        period: 1.2,
        ..GaitParams::CRAWL
    };
    gait.set_params(faster).unwrap();
    gait.sample(Instant::from_millis(1000));
    assert_eq!(gait.params().period, 2.4);
    gait.sample(Instant::from_millis(2500));
    assert_eq!(gait.params().period, 1.2);
}

/// The largest a planted foot and the body shift move in 1 ms over four cycles of
/// `kind`, its parameters changed to `changed` (if given) after half a cycle.
fn largest_motion(kind: GaitKind, base: GaitParams, changed: Option<GaitParams>) -> (Real, Real) {
    let mut gait = Gait::new(kind, base, LITTLEDOG, Instant::ZERO).unwrap();
    let mut last = gait.sample(Instant::ZERO);
    let mut last_shift = gait.body_shift(0.0);
    let (mut foot, mut body): (Real, Real) = (0.0, 0.0);
    for ms in 1..(base.period * 4000.0) as u64 {
        if let Some(changed) = changed
            && ms == (base.period * 500.0) as u64
        {
            gait.set_params(changed).unwrap();
        }
        let s = gait.sample(Instant::from_millis(ms));
        let shift = gait.body_shift(s.phase);
        for leg in 0..4 {
            if s.stance[leg] && last.stance[leg] {
                foot = foot.max((s.feet[leg] - last.feet[leg]).norm());
            }
        }
        body = body.max((shift - last_shift).norm());
        last = s;
        last_shift = shift;
    }
    if let Some(changed) = changed {
        assert_eq!(gait.params(), changed);
    }
    (foot, body)
}

/// A change of step length, steering or period at a cycle boundary, in either
/// gait: the feet planted then stay where they are and move on, and so does the
/// body, no faster than an unchanged walk of either parameters moves them.
#[test]
fn a_change_of_parameters_moves_no_planted_foot_and_no_body_at_once() {
    for (kind, base) in [
        (GaitKind::Crawl, GaitParams::CRAWL),
        (GaitKind::Trot, GaitParams::TROT),
    ] {
        let changes = [
            GaitParams {
                step_length: base.step_length / 2.0,
                ..base
            },
            GaitParams {
                step_length: 0.0,
                steering: 1.0,
                ..base
            },
            GaitParams {
                steering: -1.0,
                period: base.period * 0.75,
                ..base
            },
        ];
        for changed in changes {
            let (foot, body) = largest_motion(kind, base, Some(changed));
            let (a, b) = largest_motion(kind, base, None);
            let (c, d) = largest_motion(kind, changed, None);
            // A planted foot moves 0.03–0.2 mm a millisecond walking; a jump at the
            // change would be millimetres.
            assert!(
                foot <= 1.5 * a.max(c) + 1e-6,
                "{kind:?} {changed:?}: a planted foot moved {foot} m in 1 ms, unchanged {a} / {c}"
            );
            assert!(
                body <= 1.5 * b.max(d) + 1e-6,
                "{kind:?} {changed:?}: the body moved {body} m in 1 ms, unchanged {b} / {d}"
            );
        }
    }
}

/// Every walk a line-follow asks for (any steering, a full or a half step, its
/// search) followed by any other: each foot stays in reach and no joint target
/// moves faster than the safety check allows, tick by tick; the steering asked is
/// reached.
#[test]
fn any_change_of_steered_walk_stays_in_reach_and_within_the_safety_speed() {
    let limit = crate::safety::SafetyLimits::default().max_joint_velocity;
    for (kind, base) in [
        (GaitKind::Crawl, GaitParams::CRAWL),
        (GaitKind::Trot, GaitParams::TROT),
    ] {
        let walks: Vec<GaitParams> = [1.0, 0.5]
            .into_iter()
            .flat_map(|scale| {
                [-1.0, -0.5, 0.0, 0.5, 1.0].map(|steering| GaitParams {
                    step_length: base.step_length * scale,
                    steering,
                    ..base
                })
            })
            .collect();
        let ticks = (base.period * 100.0).round() as u64;
        for a in &walks {
            for b in &walks {
                let mut gait = Gait::new(kind, *a, LITTLEDOG, Instant::ZERO).unwrap();
                let (mut last, mut t, mut fastest) = (None::<[Real; 12]>, 0, 0.0 as Real);
                for cycle in 0..7 {
                    if cycle == 2 {
                        gait.set_params(*b).unwrap();
                    }
                    for _ in 0..ticks {
                        t += 1;
                        let (q, _) = gait
                            .joint_targets(Instant::from_millis(10 * t))
                            .unwrap_or_else(|e| panic!("{kind:?} {a:?} then {b:?}: {e:?}"));
                        if let Some(before) = last {
                            for (now, was) in q.iter().zip(&before) {
                                fastest = fastest.max((now - was).abs() / 0.01);
                            }
                        }
                        last = Some(q);
                    }
                }
                assert!(
                    fastest <= limit,
                    "{kind:?} {a:?} then {b:?}: a joint at {fastest} rad/s"
                );
                assert_eq!(gait.params(), *b, "{kind:?}: reached");
            }
        }
    }
}

/// `[x, y]` of `p` moved by the planar pose `[x, y, yaw]`.
fn moved(pose: [Real; 3], p: [Real; 2]) -> [Real; 2] {
    let (s, c) = (sin(pose[2]), cos(pose[2]));
    [pose[0] + c * p[0] - s * p[1], pose[1] + s * p[0] + c * p[1]]
}

/// Where the foot of `leg` lands in the cycle under way, in the frame that cycle
/// began in.
fn landed(gait: &Gait, leg: Leg) -> [Real; 2] {
    let (land, _) = gait.landing_phase(leg);
    let at = carried(&gait.params, gait.nominal(leg, land).0, -land);
    [at.x, at.y]
}

/// A cycle's motion carries the ground with it: a foot planted through a
/// boundary stands, seen from the world, where it landed, whatever the steering.
#[test]
fn a_cycles_motion_is_the_grounds_and_the_landings_are_where_the_gait_lands() {
    for kind in [GaitKind::Crawl, GaitKind::Trot] {
        for steering in [0.0, 0.7, -1.0] {
            let params = GaitParams {
                steering,
                ..GaitParams::default_for(kind)
            };
            let mut gait = Gait::new(kind, params, LITTLEDOG, Instant::ZERO).unwrap();
            let landings = gait.landings();
            gait.sample(Instant::ZERO);
            let motion = cycle_motion(&params);
            for leg in Leg::ALL {
                let l = landed(&gait, leg);
                let want = landings[leg.index()];
                assert!((l[0] - want[0]).abs() < 1e-6 && (l[1] - want[1]).abs() < 1e-6);
            }
            let end = gait.feet;
            gait.sample(Instant::from_micros((params.period * 1e6) as u64 + 1));
            for leg in Leg::ALL {
                let start = gait.feet.start[leg.index()];
                let seen = moved(motion, [start.x, start.y]);
                let was = landings[leg.index()];
                assert!(
                    (seen[0] - was[0]).abs() < 1e-6 && (seen[1] - was[1]).abs() < 1e-6,
                    "{kind:?} {steering} {leg:?}: {seen:?} against {was:?}"
                );
            }
            assert_eq!(gait.prior, Some((params, end)));
        }
    }
}

/// The footholds the test below asks for in `cycle`: each foot's landing moved to
/// a corner of [`FOOTHOLD_SHIFT`]'s box, a different one each cycle and leg, for
/// six cycles; then none.
fn corner_footholds(gait: &Gait, cycle: u64) -> [Option<[Real; 2]>; 4] {
    let [dx, dy] = FOOTHOLD_SHIFT;
    let corners = [
        [dx, dy],
        [-dx, -dy],
        [-dx, dy],
        [dx, -dy],
        [dx, 0.0],
        [-dx, 0.0],
    ];
    let base = gait.landings();
    core::array::from_fn(|i| {
        let o = corners[(i + cycle as usize) % corners.len()];
        (cycle < 6).then(|| [base[i][0] + o[0], base[i][1] + o[1]])
    })
}

/// Crawl footholds asked for the next cycle, anywhere in [`FOOTHOLD_SHIFT`] of
/// the gait's own landings, are where the feet land; the body stays more than
/// 7 mm inside the other three feet (half the steady crawl's margin), every target is reachable and no joint
/// moves faster than the safety check allows.
#[test]
fn feet_land_on_the_footholds_asked_and_the_crawl_stays_stable() {
    let limit = crate::safety::SafetyLimits::default().max_joint_velocity;
    for steering in [0.0, -0.5, 1.0] {
        let params = GaitParams {
            steering,
            ..GaitParams::CRAWL
        };
        let mut gait = Gait::new(GaitKind::Crawl, params, LITTLEDOG, Instant::ZERO).unwrap();
        let period_ms = (params.period * 1000.0) as u64;
        let (mut worst, mut fastest, mut last) = (1.0 as Real, 0.0 as Real, None::<[Real; 12]>);
        for cycle in 0..8u64 {
            let ask = corner_footholds(&gait, cycle);
            for leg in Leg::ALL {
                if let Some(f) = ask[leg.index()] {
                    gait.foothold_reachable(leg, f).unwrap();
                }
            }
            gait.set_footholds(ask);
            let begun = cycle * period_ms;
            for ms in (begun + 10..=begun + period_ms).step_by(10) {
                let (q, s) = gait.joint_targets(Instant::from_millis(ms)).unwrap();
                worst = worst.min(support_margin(&s.feet, &s.stance));
                if let Some(before) = last {
                    for (now, was) in q.iter().zip(&before) {
                        fastest = fastest.max((now - was).abs() / 0.01);
                    }
                }
                last = Some(q);
                if ms == begun + period_ms - 10 && cycle >= 1 {
                    // The cycle under way lands where it was asked a cycle ago.
                    let asked = corner_footholds(&gait, cycle - 1);
                    let base = gait.landings();
                    for leg in Leg::ALL {
                        let l = landed(&gait, leg);
                        let want = asked[leg.index()].unwrap_or(base[leg.index()]);
                        assert!(
                            (l[0] - want[0]).abs() < 1e-6 && (l[1] - want[1]).abs() < 1e-6,
                            "{steering}: cycle {cycle} {leg:?} landed {l:?}, asked {want:?}"
                        );
                    }
                }
            }
        }
        eprintln!("steering {steering}: margin {worst:.4} m, fastest joint {fastest:.2} rad/s");
        assert!(worst > 0.007, "{steering}: stability margin {worst} m");
        assert!(fastest <= limit, "{steering}: a joint at {fastest} rad/s");
    }
}

/// A foothold beyond a leg's reach is told before it is asked for.
#[test]
fn a_foothold_out_of_reach_is_told() {
    let gait = Gait::new(GaitKind::Crawl, GaitParams::CRAWL, LITTLEDOG, Instant::ZERO).unwrap();
    let [x, y] = gait.landings()[0];
    assert!(gait.foothold_reachable(Leg::FrontLeft, [x, y]).is_ok());
    assert!(matches!(
        gait.foothold_reachable(Leg::FrontLeft, [x + 0.3, y]),
        Err(GaitError::Unreachable {
            leg: Leg::FrontLeft,
            ..
        })
    ));
}

/// The next cycle's frame, seen from the body late in a cycle, is where a foot
/// planted through the boundary stands: the same ground point both ways.
#[test]
fn the_next_frame_is_where_the_planted_feet_say() {
    for steering in [0.0, 0.6, -1.0] {
        let params = GaitParams {
            steering,
            ..GaitParams::CRAWL
        };
        let mut gait = Gait::new(GaitKind::Crawl, params, LITTLEDOG, Instant::ZERO).unwrap();
        let late = Instant::from_millis((params.period * 800.0) as u64);
        let s = gait.sample(late);
        let frame = gait.next_frame(late);
        let leg = Leg::HindRight;
        assert!(s.stance[leg.index()]);
        let now = gait.nominal(leg, s.phase).0 - gait.body_shift(s.phase);
        gait.sample(Instant::from_millis((params.period * 1000.0) as u64 + 1));
        let start = gait.feet.start[leg.index()];
        let seen = moved(frame, [start.x, start.y]);
        assert!(
            (seen[0] - now.x).abs() < 1e-5 && (seen[1] - now.y).abs() < 1e-5,
            "{steering}: {seen:?} against {now:?}"
        );
    }
}

/// A gait just made lands its first cycle's feet where asked.
#[test]
fn the_first_cycle_lands_where_asked() {
    let mut gait = Gait::new(GaitKind::Crawl, GaitParams::CRAWL, LITTLEDOG, Instant::ZERO).unwrap();
    let ask = corner_footholds(&gait, 0);
    gait.set_first_footholds(ask);
    gait.sample(Instant::ZERO);
    for leg in Leg::ALL {
        let l = landed(&gait, leg);
        let want = ask[leg.index()].unwrap();
        assert!((l[0] - want[0]).abs() < 1e-6 && (l[1] - want[1]).abs() < 1e-6);
    }
}

/// Any sequence of the crawl cycles a footstep planner may ask (a full, half or
/// no step, or half a step back, any steering within the rate limit, each foothold anywhere in
/// [`FOOTHOLD_SHIFT`] of its landing that [`Gait::foothold_reachable`] accepts,
/// each cycle one whose stance the feet planted before it can walk,
/// [`Gait::planted_reachable`]) keeps every foot in reach, tick by tick; and the
/// check refuses some (a lengthened step while turning carries a foot landed
/// under the shorter one out of reach).
#[test]
fn any_planned_sequence_of_crawl_cycles_stays_in_reach() {
    let base = GaitParams::CRAWL;
    let mut state: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut random = move |n: usize| {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        ((state >> 33) as usize) % n
    };
    let [dx, dy] = FOOTHOLD_SHIFT;
    let mut gait = Gait::new(GaitKind::Crawl, base, LITTLEDOG, Instant::ZERO).unwrap();
    let period_ms = (base.period * 1000.0) as u64;
    let (mut params, mut refused) = (base, 0);
    for cycle in 0..1000u64 {
        // The next cycle, as a planner would ask it late in this one.
        let (next, fresh) = loop {
            let share = [1.0, 0.5, 0.0, -0.5][random(4)];
            let steering = [-1.0, -0.5, 0.0, 0.5, 1.0][random(5)];
            let longer = (share * base.step_length).abs() > params.step_length.abs();
            let change = (steering - params.steering).abs();
            if (share == 0.0 && steering == 0.0)
                || change > MAX_STEERING_CHANGE[usize::from(longer)] + 1e-9
            {
                continue;
            }
            let next = GaitParams {
                step_length: base.step_length * share,
                steering,
                ..base
            };
            let fresh = Gait::new(GaitKind::Crawl, next, LITTLEDOG, Instant::ZERO).unwrap();
            let planted = gait.planted_feet();
            if Leg::ALL
                .iter()
                .all(|l| fresh.planted_reachable(*l, planted[l.index()]).is_ok())
            {
                break (next, fresh);
            }
            refused += 1;
        };
        let landings = fresh.landings();
        let footholds = Leg::ALL.map(|leg| {
            let at = landings[leg.index()];
            let options: Vec<[Real; 2]> = [-1.0, -0.5, 0.0, 0.5, 1.0]
                .into_iter()
                .flat_map(|a| [-1.0, 0.0, 1.0].map(|b| [at[0] + a * dx, at[1] + b * dy]))
                .filter(|f| fresh.foothold_reachable(leg, *f).is_ok())
                .collect();
            Some(options[random(options.len())])
        });
        let begun = cycle * period_ms;
        for ms in (begun + 10..=begun + period_ms).step_by(10) {
            if ms == begun + period_ms * 8 / 10 {
                gait.set_params(next).unwrap();
                gait.set_footholds(footholds);
            }
            gait.joint_targets(Instant::from_millis(ms))
                .unwrap_or_else(|e| panic!("cycle {cycle}, {params:?} then {next:?}: {e:?}"));
        }
        params = gait.next_params();
    }
    assert!(refused > 0, "some cycles cannot follow some others");
}
