//! The core's gaits on the HIL, in-process and lock-step: the thesis's 40-step crawl,
//! steering both ways, and a trot.

use untether_core::gait::{GaitKind, GaitParams};
use untether_hil::sim::{Simulation, Tick};
use untether_tests::{shipped_scenario, walk};

fn yaw_change(ticks: &[Tick]) -> f64 {
    // Unwrapped: sum the per-tick changes.
    ticks
        .windows(2)
        .map(|w| {
            let d = w[1].truth.body.rotation.euler_angles().2
                - w[0].truth.body.rotation.euler_angles().2;
            (d + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
        })
        .sum::<f64>()
        .to_degrees()
}

#[test]
fn forty_crawl_steps_of_8_cm_go_3_2_m_straight() {
    let mut sim = Simulation::new(&shipped_scenario("flat.toml"), 1);
    let params = GaitParams::CRAWL;
    let ticks = walk(&mut sim, GaitKind::Crawl, params, 40.0 * params.period);
    let walked = &ticks[100..];
    let start = walked[0].truth.body.translation.vector;
    let end = walked.last().unwrap().truth.body.translation.vector;
    let heading = yaw_change(walked);
    eprintln!(
        "crawl: {:.3} m ahead, {:.3} m aside, heading {heading:.1}°",
        end.x - start.x,
        end.y - start.y
    );
    assert!(walked.iter().all(|t| t.truth.upright()), "fell");
    // The feet roll rather than being dragged, so the steps are the plan's: within
    // 3 % (planning the foot centres, the crawl went 3.43 m).
    assert!(
        (end.x - start.x - 3.2).abs() < 0.1,
        "went {:.3} m",
        end.x - start.x
    );
    assert!(heading.abs() < 10.0, "turned {heading:.1}°");
}

#[test]
fn steering_turns_left_and_right() {
    for (steering, sign) in [(0.5, 1.0), (-0.5, -1.0)] {
        let mut sim = Simulation::new(&shipped_scenario("flat.toml"), 2);
        let params = GaitParams {
            steering,
            ..GaitParams::CRAWL
        };
        let ticks = walk(&mut sim, GaitKind::Crawl, params, 20.0 * params.period);
        let turned = yaw_change(&ticks[100..]);
        eprintln!("steering {steering}: turned {turned:.1}°");
        assert!(ticks.iter().all(|t| t.truth.upright()));
        assert!(
            sign * turned > 45.0,
            "steering {steering} turned {turned:.1}°"
        );
    }
}

#[test]
fn a_trot_at_a_tenth_of_a_metre_per_second_stays_up_for_20_s() {
    let mut sim = Simulation::new(&shipped_scenario("flat.toml"), 3);
    let params = GaitParams::TROT;
    assert!((params.speed() - 0.1).abs() < 1e-9);
    let ticks = walk(&mut sim, GaitKind::Trot, params, 20.0);
    assert!(ticks.iter().all(|t| t.truth.upright()));
    // Ahead, not in place: 2 m asked for (a trot that marches on the spot stays up
    // too).
    let (first, last) = (&ticks[0].truth.body, &ticks[ticks.len() - 1].truth.body);
    let ahead = last.translation.x - first.translation.x;
    eprintln!("trot, 20 s at 0.1 m/s: {ahead:.3} m ahead");
    assert!(ahead > 1.7 && ahead < 2.2, "the trot went {ahead:.3} m");
    let lowest = ticks
        .iter()
        .map(|t| t.truth.body.translation.z)
        .fold(f64::MAX, f64::min);
    assert!(lowest > 0.1, "sank to {lowest} m");
}
