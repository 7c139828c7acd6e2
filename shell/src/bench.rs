//! A fixed, I/O-free workload of control ticks, for counting the instructions one
//! tick costs on the board (`cargo xtask bench-tick` runs it under callgrind).

use untether_core::protocol::{Behaviour, Gait, Message, State, Walk, golden};
use untether_core::time::Instant;

use crate::config::Config;
use crate::controller::Controller;

/// Runs `ticks` 10 ms controller ticks of the default crawl on a fixed robot state
/// (the golden `State`), from a fresh controller; returns a checksum of the commands
/// so that nothing is optimised away.
pub fn control_ticks(ticks: u64) -> f64 {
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
    let mut checksum = 0.0;
    // Past the blend into the gait: the steady walking tick is what is measured.
    let warm_up = 100;
    for k in 0..warm_up + ticks {
        state.sequence = state.sequence.wrapping_add(1);
        if let Some(report) = controller.tick(Instant::from_millis(10 * k), &state as &State)
            && k >= warm_up
        {
            checksum += report
                .command
                .targets
                .iter()
                .map(|&t| f64::from(t))
                .sum::<f64>();
        }
    }
    checksum
}
