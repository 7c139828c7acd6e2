//! The HIL run in-process, lock-step, driven by scripted joint trajectories.

use untether_core::kinematics::Leg;
use untether_core::protocol::Faults;
use untether_hil::scenario::Scenario;
use untether_hil::sim::Simulation;
use untether_tests::{joint_targets, run, shift_and_lift, stand_feet, step_sequence};

fn flat() -> Scenario {
    Scenario::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../hil/scenarios/flat.toml"
    )))
    .expect("flat.toml is a valid scenario")
}

#[test]
fn stands_for_ten_seconds_steady() {
    let mut sim = Simulation::new(&flat(), 1);
    let stand = joint_targets(&stand_feet());
    let ticks = run(&mut sim, 1100, |_| Some(stand));
    // Settle for the first second, then watch ten.
    let watched = &ticks[100..];
    let heights: Vec<f64> = watched.iter().map(|t| t.truth.body.translation.z).collect();
    let (low, high) = heights
        .iter()
        .fold((f64::MAX, f64::MIN), |(l, h), &z| (l.min(z), h.max(z)));
    let start = watched[0].truth.body.translation.vector;
    let drift = watched
        .iter()
        .map(|t| (t.truth.body.translation.vector - start).xy().norm())
        .fold(0.0, f64::max);
    eprintln!("height {low:.5}..{high:.5}, drift {drift:.6}");
    assert!(high - low < 0.005, "height varies {:.4} m", high - low);
    assert!(drift < 0.002, "drifts {drift:.4} m");
    assert!(
        watched
            .iter()
            .all(|t| t.truth.upright() && t.state.faults == Faults::NONE)
    );
}

#[test]
fn shifts_its_weight_and_lifts_each_leg_upright() {
    for leg in Leg::ALL {
        let mut sim = Simulation::new(&flat(), 2);
        let ticks = run(&mut sim, 450, |t| {
            Some(joint_targets(&shift_and_lift(t - 0.3, leg, 0.03)))
        });
        assert!(ticks.iter().all(|t| t.truth.upright()), "{leg:?} tipped");
        // Mid-hold the lifted foot is in the air and the other three bear the robot.
        let mid = &ticks[230].truth;
        let lifted = &mid.feet[leg.index()];
        eprintln!("{leg:?}: lifted foot z {:.4}", lifted.center.z);
        assert!(
            !lifted.in_contact && lifted.center.z > 0.02,
            "{leg:?}: {lifted:?}"
        );
        assert!(
            mid.feet
                .iter()
                .enumerate()
                .all(|(i, f)| i == leg.index() || f.in_contact)
        );
        let tilt = (mid.body.rotation * nalgebra::Vector3::z()).z.acos();
        assert!(tilt < 0.1, "{leg:?} tilts {tilt} rad");
    }
}

#[test]
fn a_step_sequence_moves_it_forward() {
    let mut sim = Simulation::new(&flat(), 3);
    let (step, phase, rounds) = (0.05, 1.5, 3.0);
    let duration = rounds * 4.0 * phase;
    let ticks = run(&mut sim, (duration * 100.0) as usize + 50, |t| {
        Some(joint_targets(&step_sequence(
            t.min(duration),
            step,
            phase,
            0.03,
        )))
    });
    let start = ticks[0].truth.body.translation.vector;
    let end = ticks.last().unwrap().truth.body.translation.vector;
    eprintln!("moved {:?}", end - start);
    assert!(ticks.iter().all(|t| t.truth.upright()));
    assert!(
        end.x - start.x > 0.8 * rounds * step,
        "moved only {:.3} m",
        end.x - start.x
    );
    assert!((end.y - start.y).abs() < 0.05);
}

#[test]
fn the_watchdog_crouches_the_robot_when_commands_stop() {
    let mut sim = Simulation::new(&flat(), 4);
    let stand = joint_targets(&stand_feet());
    let ticks = run(&mut sim, 400, |t| (t < 1.0).then_some(stand));
    // The last command went out at t = 0.99 s; the watchdog (100 ms) fires by 1.10 s.
    let tripped = ticks
        .iter()
        .position(|t| t.state.faults.contains(Faults::WATCHDOG))
        .expect("watchdog fired");
    let tripped_at = ticks[tripped].truth.time_us;
    assert!(
        tripped_at > 1_090_000 && tripped_at <= 1_110_000,
        "tripped at {tripped_at} µs"
    );
    assert_eq!(sim.counters().watchdog_trips, 1);
    let end = &ticks.last().unwrap().truth;
    eprintln!("crouched at {:.4} m", end.body.translation.z);
    assert!(end.upright());
    assert!(
        end.body.translation.z < 0.12 && end.body.translation.z > 0.07,
        "{}",
        end.body.translation.z
    );
    assert!(end.feet.iter().all(|f| f.in_contact));
}

#[test]
fn lockstep_runs_are_bit_identical_for_a_seed_and_differ_for_another() {
    let script = |t: f64| Some(joint_targets(&step_sequence(t, 0.05, 1.0, 0.03)));
    let states = |seed| {
        let mut sim = Simulation::new(&flat(), seed);
        run(&mut sim, 300, script)
            .into_iter()
            .map(|t| (t.state, t.mocap))
            .collect::<Vec<_>>()
    };
    let (a, b, c) = (states(11), states(11), states(12));
    assert!(a == b, "same seed, different states");
    assert!(a != c, "another seed, same states");
}
