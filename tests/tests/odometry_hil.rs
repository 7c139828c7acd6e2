//! The odometry models on the thesis's trial: the onboard controller walks 40 crawl
//! steps on the HIL in-process (lock-step, flat floor, default sensor errors, real
//! slip from the physics), and each model dead-reckons from the states and the
//! controller's stance sets, judged by the HIL's truth.

use untether_core::kinematics::LITTLEDOG;
use untether_core::odometry::{Fused, FusedParams, Kinodynamic, Naive, Odometry, Rolling, Scheme};
use untether_hil::sim::Simulation;
use untether_shell::config::Config;
use untether_tests::controlled::{Controlled, crawl};
use untether_tests::shipped_scenario;

/// The distance the body travelled: the truth's path through the body's position
/// at each gait cycle's start (the crawl sways the body over its support triangles
/// within a cycle; that is not distance covered).
fn distance(ticks: &[Controlled]) -> f64 {
    let mut at_cycle_start: Vec<_> = ticks
        .windows(2)
        .filter(|w| w[1].cycle != w[0].cycle)
        .map(|w| w[1].truth.body.translation.vector)
        .collect();
    at_cycle_start.insert(0, ticks[0].truth.body.translation.vector);
    at_cycle_start.push(ticks.last().unwrap().truth.body.translation.vector);
    at_cycle_start
        .windows(2)
        .map(|w| (w[1] - w[0]).norm())
        .sum()
}

/// Final position error, m.
fn replay(ticks: &[Controlled], model: &mut dyn Odometry) -> f64 {
    for t in ticks {
        if let Some(command) = &t.executing {
            model.command(command);
        }
        model.update(&t.state, t.stance, t.now);
    }
    let last = ticks.last().unwrap();
    (model.pose().translation.vector - last.truth.body.translation.vector).norm()
}

#[test]
fn rolling_contact_beats_the_naive_model_over_forty_crawl_steps() {
    let mut sim = Simulation::new(&shipped_scenario("flat.toml"), 1);
    let ticks = crawl(&mut sim, &Config::default(), 2.0, 40);
    assert!(ticks.iter().all(|t| t.truth.upright()), "fell");
    // From the first tick, at the truth, as `untether odometry eval` replays a run
    // (the stand before the walk is where the fused filter measures its attitude
    // filter's drift); the distance from the gait's start.
    let walk = ticks.iter().position(|t| t.cycle.is_some()).unwrap();
    let distance = distance(&ticks[walk..]);
    let start = ticks[0].truth.body;
    let naive = replay(&ticks, &mut Naive::new(LITTLEDOG, start));
    let rolling = replay(&ticks, &mut Rolling::new(LITTLEDOG, start));
    let kino = replay(
        &ticks,
        &mut Kinodynamic::new(LITTLEDOG, start, Scheme::Midpoint),
    );
    let euler = replay(
        &ticks,
        &mut Kinodynamic::new(LITTLEDOG, start, Scheme::Euler),
    );
    let fused = replay(
        &ticks,
        &mut Fused::new(LITTLEDOG, start, FusedParams::LITTLEDOG),
    );
    eprintln!(
        "fused: {:.1} cm ({:.2} %)",
        fused * 100.0,
        fused / distance * 100.0
    );
    eprintln!(
        "kinodynamic: midpoint {:.1} cm ({:.2} %), Euler {:.1} cm ({:.2} %)",
        kino * 100.0,
        kino / distance * 100.0,
        euler * 100.0,
        euler / distance * 100.0
    );
    eprintln!(
        "40 crawl steps, {distance:.3} m travelled: naive ends {:.1} cm off ({:.2} %), rolling {:.1} cm ({:.2} %)",
        naive * 100.0,
        naive / distance * 100.0,
        rolling * 100.0,
        rolling / distance * 100.0
    );
    assert!(distance > 3.0, "walked {distance:.3} m");
    assert!(
        rolling < naive,
        "rolling {rolling:.3} m, naive {naive:.3} m"
    );
}

/// `untether odometry eval --scenario` starts the HIL in lock-step, walks it with the
/// controller paced by the robot, records the walk and evaluates it.
#[test]
fn odometry_eval_walks_a_scenario_in_lock_step() {
    let record = std::env::temp_dir().join(format!("untether-eval-{}.mcap", std::process::id()));
    let scenario = untether_tests::trial::scenario("flat.toml");
    let v = untether_tests::odometry_eval(&[
        "--steps".as_ref(),
        "4".as_ref(),
        "--seed".as_ref(),
        "3".as_ref(),
        "--scenario".as_ref(),
        scenario.as_ref(),
        "--record".as_ref(),
        record.as_ref(),
    ]);
    assert_eq!(v["steps"], 4);
    let distance = v["distance_m"].as_f64().unwrap();
    assert!((distance - 0.32).abs() < 0.08, "{distance}");
    for key in untether_shell::odometry::ESTIMATORS {
        let e = v["final_error_m"][key].as_f64().unwrap();
        assert!(e.is_finite() && e < 0.2, "{key}: {e}");
    }
    // The walk was recorded as any run is, on every channel but the operator's.
    let recording = untether_tests::recording::Recording::read(&record);
    let counts = recording.counts();
    assert!(
        counts["/robot/state"] > 1000 && counts["/mocap"] > 1000,
        "{counts:?}"
    );
    let _ = std::fs::remove_file(record);
}
