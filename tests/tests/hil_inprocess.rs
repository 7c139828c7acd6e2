//! The HIL run in-process, lock-step, driven by scripted joint trajectories.

use untether_core::kinematics::Leg;
use untether_core::protocol::Faults;
use untether_hil::scenario::Scenario;
use untether_hil::sim::Simulation;
use untether_tests::{
    joint_targets, run, shift_and_lift, shipped_scenario, stand_feet, step_sequence,
};

fn flat() -> Scenario {
    shipped_scenario("flat.toml")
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

#[test]
fn sensors_read_the_world_with_their_errors() {
    let mut sim = Simulation::new(&flat(), 6);
    let stand = joint_targets(&stand_feet());
    let ticks = run(&mut sim, 6000, |_| Some(stand));
    let settled = &ticks[100..];
    let n = settled.len() as f64;
    // Accelerometer: +g up at rest, within its bias.
    let az = settled
        .iter()
        .map(|t| f64::from(t.state.linear_acceleration[2]))
        .sum::<f64>()
        / n;
    assert!((az - 9.81).abs() < 0.1, "accelerometer z {az}");
    // Gyro: the mean is the bias (±0.01 rad/s and its walk), the spread the noise.
    let gz: Vec<f64> = settled
        .iter()
        .map(|t| f64::from(t.state.angular_rate[2]))
        .collect();
    let mean = gz.iter().sum::<f64>() / n;
    let sd = (gz.iter().map(|g| (g - mean).powi(2)).sum::<f64>() / n).sqrt();
    assert!(
        mean.abs() < 0.02 && (sd - 0.005).abs() < 0.001,
        "gyro z mean {mean} sd {sd}"
    );
    // Attitude: yaw drifts about 1°/min while the body does not turn.
    let yaw = |q: [f32; 4]| 2.0 * f64::from(q[3]).atan2(f64::from(q[0]));
    let drift = (yaw(ticks.last().unwrap().state.orientation) - yaw(ticks[0].state.orientation))
        .to_degrees();
    let true_turn = ticks
        .last()
        .unwrap()
        .truth
        .body
        .rotation
        .euler_angles()
        .2
        .to_degrees();
    assert!(
        (drift.abs() - 1.0).abs() < 0.3 && true_turn.abs() < 0.1,
        "yaw drift {drift}°, true {true_turn}°"
    );
    // Encoders: motor-side, within backlash of the truth, quantised to 0.01°.
    for t in settled.iter().step_by(500) {
        for (reading, truth) in t.state.joint_angles.iter().zip(t.truth.joint_angles) {
            assert!((f64::from(*reading) - truth).abs() < 1.6f64.to_radians());
            let counts = f64::from(*reading) / 0.01f64.to_radians();
            assert!((counts - counts.round()).abs() < 0.02);
        }
    }
    // Foot force: along the shin, the weight shared by four feet on average.
    let mean_force: f64 = settled
        .iter()
        .map(|t| {
            t.state
                .foot_forces
                .iter()
                .map(|f| f64::from(*f))
                .sum::<f64>()
        })
        .sum::<f64>()
        / n;
    assert!((mean_force - 26.9).abs() < 5.0, "feet carry {mean_force} N");
    // Nothing within the IR's 0.5 m on open ground; the battery runs down.
    assert!(settled.iter().all(|t| t.state.ir_range.is_none()));
    assert!(ticks.last().unwrap().state.battery_voltage < ticks[0].state.battery_voltage);
}

#[test]
fn the_ir_sensor_sees_a_box_ahead() {
    let scenario = Scenario::parse(
        "[[box]]\ncenter = [0.5, 0.0]\nsize = [0.1, 0.4, 0.3]\n",
        "box ahead",
    )
    .unwrap();
    let mut sim = Simulation::new(&scenario, 7);
    let stand = joint_targets(&stand_feet());
    let ticks = run(&mut sim, 100, |_| Some(stand));
    // The box's near face is at x = 0.45; the sensor sits at the body's front, x = 0.13.
    let range = ticks
        .last()
        .unwrap()
        .state
        .ir_range
        .expect("the box is in range");
    assert!((f64::from(range) - 0.32).abs() < 0.02, "{range}");
}

#[test]
fn a_naive_force_threshold_is_an_unreliable_contact_detector() {
    let mut sim = Simulation::new(&flat(), 8);
    let ticks = run(&mut sim, 3000, |t| {
        Some(joint_targets(&step_sequence(t, 0.05, 1.5, 0.03)))
    });
    // Threshold half a foot's standing load: the obvious detector.
    let threshold = 26.9 / 8.0;
    let (mut wrong, mut total) = (0, 0);
    for t in &ticks {
        for (force, foot) in t.state.foot_forces.iter().zip(&t.truth.feet) {
            total += 1;
            if (f64::from(*force) > threshold) != foot.in_contact {
                wrong += 1;
            }
        }
    }
    let rate = wrong as f64 / total as f64;
    eprintln!("naive threshold wrong {:.1} % of the time", 100.0 * rate);
    assert!(rate > 0.03, "a threshold works too well: {rate}");
}

#[test]
fn a_restarted_robot_is_a_new_session_whatever_its_seed() {
    use untether_core::protocol::{Hello, Message, Peer, VERSION};
    use untether_hil::sim::Reception;
    let session = || {
        let mut sim = Simulation::new(&shipped_scenario("flat.toml"), 1);
        let hello = Message::Hello(Hello {
            protocol_version: VERSION,
            peer: Peer::Onboard,
            session: 1,
        });
        match sim.receive(&hello) {
            Reception::Answer(h) => h.session,
            other => panic!("{other:?}"),
        }
    };
    assert_ne!(session(), session(), "drawn at random, not from the seed");
}
