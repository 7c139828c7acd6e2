//! The odometry models on the thesis's trial: the onboard controller walks 40 crawl
//! steps on the HIL in-process (lock-step, flat floor, default sensor errors, real
//! slip from the physics), and each model dead-reckons from the states and the
//! controller's stance sets, judged by the HIL's truth.

use untether_core::kinematics::LITTLEDOG;
use untether_core::odometry::{Naive, Odometry, Rolling};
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
    // From the gait's start (the stand before it settles the feet), at the truth.
    let walk = ticks.iter().position(|t| t.cycle.is_some()).unwrap();
    let ticks = &ticks[walk..];
    let start = ticks[0].truth.body;
    let distance = distance(ticks);
    let naive = replay(ticks, &mut Naive::new(LITTLEDOG, start));
    let rolling = replay(ticks, &mut Rolling::new(LITTLEDOG, start));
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
