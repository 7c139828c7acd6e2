//! The controller on its own: behaviours, blends, safety checks, heading hold.

use super::*;
use crate::planning::Next;
use untether_core::protocol::{Goal, Message, golden};
use untether_core::safety::joint_distance;

/// The golden state: standing, upright, no faults.
fn state() -> State {
    match golden::EXAMPLES[2].message {
        Message::State(mut s) => {
            s.faults = Faults::NONE;
            s
        }
        _ => unreachable!(),
    }
}

fn at(ms: u64) -> Instant {
    Instant::from_millis(ms)
}

fn walk(steering: f32, speed: f32) -> Behaviour {
    Behaviour::Walk(Walk {
        gait: WireGait::Crawl,
        speed,
        steering,
    })
}

fn targets(report: &TickReport) -> [Real; 12] {
    report.command.expect("a command").targets.map(f64::from)
}

fn measured(s: &State) -> [Real; 12] {
    s.joint_angles.map(f64::from)
}

/// Ticks from `from` ms for `ms` ms, one fresh state each; the last report.
fn run(c: &mut Controller, s: &State, from: u64, ms: u64) -> TickReport {
    run_idle(c, s, from, ms).expect("a report")
}

/// As [`run`], for a controller that may have nothing to command.
fn run_idle(c: &mut Controller, s: &State, from: u64, ms: u64) -> Option<TickReport> {
    let mut last = None;
    for t in (from..from + ms).step_by(10) {
        last = c.tick(at(t), Some(s));
    }
    last
}

#[test]
fn a_walk_holds_the_heading_it_began_with_not_the_one_after_its_blend() {
    let mut c = Controller::new(Config::default());
    let mut s = state();
    c.tick(at(0), Some(&s));
    assert_eq!(c.request(&walk(0.0, 0.033), at(10)), Outcome::Accepted);
    // Turned 0.1 rad when the walk is asked; the blend unwinds it to 0.
    let (half_sin, half_cos) = (0.05f64.sin() as f32, 0.05f64.cos() as f32);
    s.orientation = [half_cos, 0.0, 0.0, half_sin];
    c.tick(at(10), Some(&s));
    s.orientation = [1.0, 0.0, 0.0, 0.0];
    run(&mut c, &s, 20, 4000);
    let Some(Active {
        running: Running::Walk { gait, heading, .. },
        ..
    }) = &c.active
    else {
        panic!("walking")
    };
    assert!((heading.unwrap() - 0.1).abs() < 1e-6, "{heading:?}");
    let steering = gait.next_params().steering;
    assert!(
        (steering - HEADING_GAIN * 0.1).abs() < 1e-3,
        "steers back to the heading it began with: {steering}"
    );
}

#[test]
fn idle_until_asked_then_each_behaviour_switches_at_once_and_stop_reaches_the_crouch() {
    let mut c = Controller::new(Config::default());
    let s = state();
    assert!(c.tick(at(0), Some(&s)).is_none());
    let behaviours = [
        Behaviour::Stand,
        walk(0.0, 0.033),
        Behaviour::Sway(Exercise {
            amplitude: 0.03,
            period: 2.0,
        }),
        Behaviour::Wiggle(Exercise {
            amplitude: 1.0,
            period: 6.0,
        }),
        Behaviour::Crouch,
    ];
    let mut t = 10;
    for b in behaviours {
        assert_eq!(c.request(&b, at(t)), Outcome::Accepted);
        let report = c.tick(at(t), Some(&s)).unwrap();
        assert_eq!(report.behaviour, b.kind(), "switched on the next tick");
        for _ in 0..300 {
            t += 10;
            let r = c.tick(at(t), Some(&s)).unwrap();
            assert_eq!(r.rejected, None, "{b:?}");
            assert_eq!(r.event, None, "{b:?}");
        }
        // And stop from there.
        assert_eq!(c.request(&Behaviour::Stop, at(t)), Outcome::Accepted);
        let mut last = [0.0; 12];
        for _ in 0..400 {
            t += 10;
            last = targets(&c.tick(at(t), Some(&s)).unwrap());
        }
        assert!(
            joint_distance(&last, &CROUCH) < 1e-5,
            "{b:?} did not end crouched"
        );
        t += 10;
    }
}

#[test]
fn out_of_range_requests_are_refused_and_nothing_changes() {
    let mut c = Controller::new(Config::default());
    assert_eq!(
        c.request(&walk(1.5, 0.03), at(0)),
        Outcome::Refused(Refusal::OutOfRange)
    );
    assert_eq!(
        c.request(&walk(0.0, 1.0), at(0)),
        Outcome::Refused(Refusal::OutOfRange)
    );
    assert_eq!(
        c.request(&walk(0.0, -0.01), at(0)),
        Outcome::Refused(Refusal::OutOfRange)
    );
    let sway = Behaviour::Sway(Exercise {
        amplitude: 0.2,
        period: 2.0,
    });
    assert_eq!(
        c.request(&sway, at(0)),
        Outcome::Refused(Refusal::OutOfRange)
    );
    assert_eq!(c.behaviour(), BehaviourKind::Idle);
}

#[test]
fn a_behaviour_asked_for_before_the_first_state_starts_from_the_measured_posture() {
    for b in [Behaviour::Stop, Behaviour::Crouch, Behaviour::Stand] {
        let mut c = Controller::new(Config::default());
        assert_eq!(c.request(&b, at(0)), Outcome::Accepted);
        assert!(c.tick(at(0), None).is_none(), "nothing before a state");
        let s = state();
        let first = c.tick(at(10), Some(&s)).unwrap();
        assert!(
            joint_distance(&targets(&first), &measured(&s)) < 1e-6,
            "{b:?}: the first command is the robot's own posture"
        );
        assert_eq!(first.rejected, None);
    }
}

#[test]
fn a_refused_command_never_leaves_even_when_none_was_sent_before() {
    let mut c = Controller::new(Config::default());
    let mut s = state();
    // An encoder reading past the knee's limit: the blend's first targets (the
    // measured posture) fail the check.
    s.joint_angles[2] = -3.5;
    c.request(&Behaviour::Stand, at(0));
    let report = c.tick(at(0), Some(&s)).unwrap();
    assert!(matches!(
        report.rejected,
        Some(Rejected::Safety(Violation::OutsideLimits { .. }))
    ));
    assert_eq!(report.command, None, "nothing checked, nothing sent");
    for t in 1..50 {
        let r = c.tick(at(10 * t), Some(&s)).unwrap();
        assert_eq!(r.command, None, "tick {t}");
    }
    // Once a good command went out, a refused tick holds it.
    let mut c = Controller::new(Config::default());
    let s = state();
    c.request(&Behaviour::Stand, at(0));
    let good = targets(&run(&mut c, &s, 0, 100));
    c.limits.max_joint_velocity = 1e-6;
    c.request(&Behaviour::Crouch, at(100));
    let r = run(&mut c, &s, 100, 20);
    assert!(r.rejected.is_some());
    assert!(joint_distance(&targets(&r), &good) < 0.1);
}

#[test]
fn a_fall_stops_the_robot_and_only_a_release_when_upright_clears_it() {
    let mut c = Controller::new(Config::default());
    let mut s = state();
    c.request(&walk(0.0, 0.033), at(0));
    c.tick(at(0), Some(&s)).unwrap();
    // On its side: 90° roll.
    let h = std::f32::consts::FRAC_PI_4;
    s.orientation = [h.cos(), h.sin(), 0.0, 0.0];
    let mut events = Vec::new();
    let mut fallen = false;
    for k in 1..=10 {
        let r = c.tick(at(10 * k), Some(&s)).unwrap();
        fallen = r.fallen;
        events.extend(r.event);
    }
    assert!(fallen);
    assert_eq!(events, [Event::Fell]);
    assert_eq!(c.behaviour(), BehaviourKind::Stop);
    assert_eq!(
        c.request(&Behaviour::Stand, at(200)),
        Outcome::Refused(Refusal::NotNow)
    );
    assert_eq!(c.request(&Behaviour::Crouch, at(200)), Outcome::Accepted);
    // Still on its side: the release is refused and the fall stays.
    assert_eq!(c.release(), Outcome::Refused(Refusal::NotNow));
    assert!(c.fallen());
    s.orientation = [1.0, 0.0, 0.0, 0.0];
    run(&mut c, &s, 210, 20);
    assert_eq!(c.release(), Outcome::Accepted);
    assert!(!c.fallen());
    assert_eq!(c.request(&Behaviour::Stand, at(230)), Outcome::Accepted);
}

#[test]
fn a_stale_state_holds_then_stops_and_fresh_states_resume_with_a_blend() {
    let mut c = Controller::new(Config::default());
    let s = state();
    c.request(&walk(0.0, 0.033), at(0));
    run(&mut c, &s, 0, 2000);
    // No state from 2000 ms on.
    let mut held = None;
    let mut before = [0.0; 12];
    for t in (2000..2040).step_by(10) {
        let r = c.tick(at(t), None).unwrap();
        assert_eq!(r.event, None, "a short gap goes on: {t}");
        before = targets(&r);
    }
    for t in (2040..2240).step_by(10) {
        let r = c.tick(at(t), None).unwrap();
        if t == 2040 {
            assert_eq!(r.event, Some(Event::StateStale));
        }
        let q = targets(&r);
        held.get_or_insert(q);
        assert_eq!(held, Some(q), "held at {t}");
    }
    assert_eq!(held, Some(before));
    assert_eq!(
        c.request(&Behaviour::Stand, at(2100)),
        Outcome::Refused(Refusal::NotNow),
        "nothing starts on a stale state"
    );
    let r = c.tick(at(2240), None).unwrap();
    assert_eq!(r.event, Some(Event::StateLost));
    assert_eq!(r.behaviour, BehaviourKind::Stop);
    // A short gap in another walk resumes it.
    let mut c = Controller::new(Config::default());
    c.request(&walk(0.0, 0.033), at(0));
    let cycle = run(&mut c, &s, 0, 5000).gait.unwrap().cycle;
    assert!(cycle > 0);
    for t in (5000..5100).step_by(10) {
        c.tick(at(t), None);
    }
    let r = c.tick(at(5100), Some(&s)).unwrap();
    assert_eq!(r.event, Some(Event::StateResumed));
    assert_eq!(r.behaviour, BehaviourKind::Walk);
    let after = run(&mut c, &s, 5110, 3000);
    assert_eq!(after.rejected, None);
    assert!(
        after.gait.unwrap().cycle > cycle,
        "the cycles walked count on across the resume"
    );
}

#[test]
fn the_robots_faults_are_obeyed() {
    // Estop: commanding ends, nothing starts, until the robot's bit clears.
    let mut c = Controller::new(Config::default());
    let mut s = state();
    c.request(&Behaviour::Stand, at(0));
    run(&mut c, &s, 0, 100);
    s.faults = Faults::ESTOP.union(Faults::LIMP);
    let r = c.tick(at(100), Some(&s)).unwrap();
    assert_eq!((r.event, r.command), (Some(Event::RobotEstop), None));
    assert_eq!(
        c.request(&Behaviour::Stop, at(110)),
        Outcome::Refused(Refusal::NotNow)
    );
    assert_eq!(run_idle(&mut c, &s, 110, 100), None);
    s.faults = Faults::NONE;
    run_idle(&mut c, &s, 210, 20);
    assert_eq!(c.request(&Behaviour::Stand, at(230)), Outcome::Accepted);
    let r = c.tick(at(230), Some(&s)).unwrap();
    assert!(joint_distance(&targets(&r), &measured(&s)) < 1e-6);

    // A command the robot rejected: stop.
    let mut c = Controller::new(Config::default());
    let mut s = state();
    c.request(&Behaviour::Stand, at(0));
    run(&mut c, &s, 0, 100);
    s.faults = Faults::COMMAND_REJECTED;
    let r = c.tick(at(100), Some(&s)).unwrap();
    assert_eq!(
        (r.event, r.behaviour),
        (Some(Event::RobotRejected), BehaviourKind::Stop)
    );

    // The robot's own crouch: stop from where its joints are.
    let mut c = Controller::new(Config::default());
    let mut s = state();
    c.request(&walk(0.0, 0.033), at(0));
    run(&mut c, &s, 0, 2000);
    s.faults = Faults::LIMP.union(Faults::WATCHDOG);
    s.joint_angles = CROUCH.map(|v| v as f32);
    let r = c.tick(at(2000), Some(&s)).unwrap();
    assert_eq!(r.event, Some(Event::RobotCrouched));
    assert!(joint_distance(&targets(&r), &CROUCH) < 1e-5);

    // Low battery: the walk finishes its cycle, then crouches; walks are refused.
    let mut c = Controller::new(Config::default());
    let mut s = state();
    c.request(&walk(0.0, 0.033), at(0));
    let cycle = run(&mut c, &s, 0, 3000).gait.unwrap().cycle;
    s.faults = Faults::LOW_BATTERY;
    let r = c.tick(at(3000), Some(&s)).unwrap();
    assert_eq!(
        (r.event, r.behaviour),
        (Some(Event::LowBattery), BehaviourKind::Walk)
    );
    let mut t = 3010;
    let crouched_at = loop {
        let r = c.tick(at(t), Some(&s)).unwrap();
        if r.behaviour == BehaviourKind::Crouch {
            assert_eq!(r.event, Some(Event::LowBattery));
            break t;
        }
        assert_eq!(r.gait.unwrap().cycle, cycle, "within the cycle");
        t += 10;
    };
    assert!(crouched_at > 3010);
    assert_eq!(
        c.request(&walk(0.0, 0.033), at(t)),
        Outcome::Refused(Refusal::NotNow)
    );
    assert_eq!(c.request(&Behaviour::Stand, at(t)), Outcome::Accepted);
}

#[test]
fn an_operator_estop_ends_commanding_until_a_release() {
    let mut c = Controller::new(Config::default());
    let s = state();
    c.request(&walk(0.0, 0.033), at(0));
    run(&mut c, &s, 0, 1000);
    c.estop();
    assert!(c.estopped());
    assert_eq!(run_idle(&mut c, &s, 1000, 500), None);
    assert_eq!(
        c.request(&Behaviour::Stand, at(1500)),
        Outcome::Refused(Refusal::NotNow)
    );
    assert_eq!(c.release(), Outcome::Accepted);
    assert_eq!(run_idle(&mut c, &s, 1500, 100), None, "nothing new starts");
    assert_eq!(c.request(&Behaviour::Stand, at(1600)), Outcome::Accepted);
    let r = c.tick(at(1600), Some(&s)).unwrap();
    assert!(joint_distance(&targets(&r), &measured(&s)) < 1e-6);
}

fn line_follow(speed: f32) -> Behaviour {
    Behaviour::LineFollow(Walk {
        gait: WireGait::Crawl,
        speed,
        steering: 0.0,
    })
}

/// A line-follow needs a camera that casts the line on the ground; with one, the
/// line's curvature becomes the walk's steering, a search slows the walk, and a
/// lost line stops the robot and says so.
#[test]
fn a_line_follow_steers_by_the_line_slows_to_search_and_stops_when_lost() {
    let mut c = Controller::new(Config::default());
    let s = state();
    c.tick(at(0), Some(&s));
    assert_eq!(
        c.request(&line_follow(0.033), at(10)),
        Outcome::Refused(Refusal::NotNow)
    );
    c.set_guided(true);
    assert_eq!(c.request(&line_follow(0.033), at(10)), Outcome::Accepted);
    assert_eq!(c.behaviour(), BehaviourKind::LineFollow);
    let tightest = c.following().expect("following");
    // LittleDog's crawl turns 0.25 rad a cycle of 8 cm steps at most.
    assert!((tightest - 0.25 / (0.033 * 2.4)).abs() < 1e-3, "{tightest}");
    run(&mut c, &s, 20, 2000);
    let walking = |c: &Controller| match &c.active {
        Some(Active {
            running: Running::Walk { gait, request, .. },
            ..
        }) => (gait.next_params(), *request),
        _ => panic!("walking"),
    };
    c.steer(at(2020), Steer::Follow { curvature: 1.0 });
    let (params, request) = walking(&c);
    let expected = 1.0 * 0.033 * 2.4 / 0.25;
    assert!(
        (f64::from(request.steering) - expected).abs() < 1e-3,
        "{request:?}"
    );
    assert!((params.step_length - 0.033 * 2.4).abs() < 1e-6);
    c.steer(
        at(2030),
        Steer::Search {
            curvature: tightest,
            speed: 0.5,
        },
    );
    let (params, request) = walking(&c);
    assert!(
        (params.step_length - 0.5 * 0.033 * 2.4).abs() < 1e-6,
        "{params:?}"
    );
    assert!(f64::from(request.steering) > 0.49, "{request:?}");
    c.steer(at(2040), Steer::Lost);
    let report = c.tick(at(2040), Some(&s)).expect("a report");
    assert_eq!(report.event, Some(Event::LineLost));
    assert!(report.event.unwrap().stops());
    assert_eq!(c.behaviour(), BehaviourKind::Stop);
    assert_eq!(c.following(), None);
}

/// A follow resumed after a gap in the robot's states goes on (its path and the
/// line it walked with it); one asked for again begins anew.
#[test]
fn a_line_follow_resumed_after_a_hold_is_the_same_follow() {
    let mut c = Controller::new(Config::default());
    c.set_guided(true);
    let s = state();
    c.tick(at(0), Some(&s));
    assert_eq!(c.follows(), 0);
    assert_eq!(c.request(&line_follow(0.033), at(10)), Outcome::Accepted);
    run(&mut c, &s, 20, 1000);
    assert_eq!(c.follows(), 1);
    // 100 ms without a state: held, no steering; then states again.
    for t in (1020..1120).step_by(10) {
        c.tick(at(t), None);
    }
    assert_eq!(c.following(), None, "held");
    let report = run(&mut c, &s, 1120, 100);
    assert_eq!(c.behaviour(), BehaviourKind::LineFollow);
    assert!(c.following().is_some(), "{report:?}");
    assert_eq!(c.follows(), 1, "resumed, not begun");
    // A new speed for the follow is the same follow; a walk that follows again
    // begins another.
    assert_eq!(c.request(&line_follow(0.02), at(1230)), Outcome::Accepted);
    assert_eq!(c.follows(), 1);
    assert_eq!(c.request(&walk(0.0, 0.033), at(1240)), Outcome::Accepted);
    assert_eq!(c.following(), None);
    assert_eq!(c.request(&line_follow(0.033), at(1250)), Outcome::Accepted);
    assert_eq!(c.follows(), 2);
}

fn navigate(x: f32, y: f32) -> Behaviour {
    Behaviour::Navigate(Goal {
        x,
        y,
        pose: PoseSource::Odometry,
    })
}

/// A navigation needs the camera's ground map; it stands until its first step
/// comes, crawls on the steps handed to it (asking each next one late in the
/// cycle before, after anchoring the plan), and stands when told it arrived.
#[test]
fn a_navigation_stands_for_its_first_step_crawls_the_steps_and_stands_at_the_goal() {
    let mut c = Controller::new(Config::default());
    let s = state();
    c.tick(at(0), Some(&s));
    assert_eq!(
        c.request(&navigate(1.0, 0.0), at(10)),
        Outcome::Refused(Refusal::NotNow)
    );
    c.set_navigable(true);
    let mocap = Behaviour::Navigate(Goal {
        x: 1.0,
        y: 0.0,
        pose: PoseSource::Mocap,
    });
    assert_eq!(c.request(&mocap, at(10)), Outcome::Refused(Refusal::NotNow));
    assert_eq!(c.request(&navigate(1.0, 0.0), at(10)), Outcome::Accepted);
    assert_eq!(c.behaviour(), BehaviourKind::Navigate);
    assert_eq!(c.navigations(), 1);
    assert_eq!(c.navigation_goal().map(|g| g.x), Some(1.0));
    // Standing (blended, then settled) before it asks.
    assert_eq!(c.navigation_need(at(20)), None);
    run(&mut c, &s, 20, 1500);
    let first = c
        .navigation_need(at(1520))
        .expect("the first step asked for");
    assert_eq!(
        (first.ahead, first.cycle, first.frame),
        (false, 0, [0.0; 3])
    );
    c.navigation_step(at(1520), &first, Next::Wait);
    assert!(
        matches!(&c.active, Some(Active { running: Running::Navigate(n), .. }) if n.gait.is_none())
    );
    let gait = Gait::new(
        GaitKind::Crawl,
        untether_core::gait::GaitParams::CRAWL,
        LITTLEDOG,
        Instant::ZERO,
    )
    .unwrap();
    let step = Next::Walk {
        step_length: 0.08,
        steering: 0.0,
        footholds: gait.landings(),
    };
    c.navigation_step(at(1530), &first, step);
    // The crawl blends in, then walks: the plan is anchored at 0.65 of the
    // cycle, the next step asked at 0.8.
    let started = match &c.active {
        Some(Active {
            running: Running::Navigate(n),
            ..
        }) => n.gait.as_ref().expect("crawling").start(),
        _ => panic!("navigating"),
    };
    let t0 = started.micros() / 1000;
    run(&mut c, &s, 1540, t0 - 1540 + 1500);
    // The estimator is told which feet swing.
    assert!(
        (t0..t0 + 2400)
            .step_by(10)
            .any(|t| c.planned_stance(at(t)).contains(&false))
    );
    let anchor = c.navigation_need(at(t0 + 1570)).expect("anchored");
    assert!(anchor.ahead && anchor.cycle == 1, "{anchor:?}");
    assert_eq!(c.navigation_need(at(t0 + 1580)), None, "anchored once");
    run(&mut c, &s, t0 + 1580, 400);
    let next = c.navigation_need(at(t0 + 1980)).expect("the next step");
    assert!(!next.ahead && next.cycle == 1, "{next:?}");
    // Told it arrived, the crawl ends its cycle and stands, saying so.
    c.navigation_step(at(t0 + 1980), &next, Next::Arrived);
    assert_eq!(
        c.behaviour(),
        BehaviourKind::Navigate,
        "until the cycle ends"
    );
    let mut said = None;
    for t in (t0 + 1990..t0 + 2600).step_by(10) {
        said = said.or(c.tick(at(t), Some(&s)).and_then(|r| r.event));
    }
    assert_eq!(said, Some(Event::Arrived));
    assert_eq!(c.behaviour(), BehaviourKind::Stand);
}
