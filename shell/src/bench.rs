//! A fixed, I/O-free workload of control ticks, for counting the instructions one
//! tick costs on the board (`cargo xtask bench-tick` runs it under callgrind), with
//! or without every odometry estimator updated each tick.

use untether_core::Isometry3;
use untether_core::kinematics::LITTLEDOG;
use untether_core::odometry::{ESTIMATORS, Estimators, FusedParams, feed};
use untether_core::protocol::{Behaviour, Gait, Message, State, Walk, golden};
use untether_core::time::Instant;

use crate::config::Config;
use crate::controller::Controller;

/// Runs `ticks` 10 ms controller ticks of the default crawl on a fixed robot state
/// (the golden `State`), from a fresh controller; returns a checksum of the commands
/// so that nothing is optimised away.
pub fn control_ticks(ticks: u64) -> f64 {
    walking_ticks(ticks, &[])
}

/// The same ticks, each also updating the estimators named (of
/// [`ESTIMATORS`]; unknown names are refused) with the state and the
/// gait's stance set: the difference from [`control_ticks`] is their cost.
pub fn odometry_ticks(ticks: u64, estimators: &[&str]) -> Result<f64, String> {
    if let Some(unknown) = estimators.iter().find(|e| !ESTIMATORS.contains(e)) {
        return Err(format!(
            "no estimator {unknown:?}: one of {}",
            ESTIMATORS.join(", ")
        ));
    }
    Ok(walking_ticks(ticks, estimators))
}

fn walking_ticks(ticks: u64, estimators: &[&str]) -> f64 {
    let Message::State(mut state) = golden::EXAMPLES[2].message else {
        return f64::NAN;
    };
    let mut controller = Controller::new(Config::default());
    let config = Config::default();
    let speed = (config.crawl.step_length / config.crawl.period) as f32;
    controller.request(
        &Behaviour::Walk(Walk {
            gait: Gait::Crawl,
            speed,
            steering: 0.0,
        }),
        Instant::ZERO,
    );
    let start = Isometry3::translation(0.0, 0.0, 0.15);
    let mut models = Estimators::new(LITTLEDOG, start, FusedParams::LITTLEDOG);
    let mut checksum = 0.0;
    // Past the blend into the gait: the steady walking tick is what is measured.
    let warm_up = 100;
    for k in 0..warm_up + ticks {
        state.sequence = state.sequence.wrapping_add(1);
        state.robot_time = 10_000 * k;
        let now = Instant::from_millis(10 * k);
        if let Some(report) = controller.tick(now, &state as &State)
            && k >= warm_up
        {
            checksum += report
                .command
                .targets
                .iter()
                .map(|&t| f64::from(t))
                .sum::<f64>();
            let stance = report.gait.map_or([true; 4], |g| g.stance);
            for (m, name) in models.each().into_iter().zip(ESTIMATORS) {
                if estimators.contains(&name) {
                    feed(m, &state, stance, Some(&report.command));
                    checksum += m.pose().translation.vector.x;
                }
            }
        }
    }
    checksum
}
