//! A fixed, I/O-free workload of ticks, for counting the instructions one tick costs
//! on the board (`cargo xtask bench-tick` runs it under callgrind): the tick as the
//! loop runs it (the live fused estimate of the state, then the controller), with or
//! without more odometry estimators updated each tick. The states are a recorded
//! walk's ([`excerpt::WALK`]: two seconds of the crawl on the HIL, played forwards
//! then backwards, so it never jumps), because the filter's work depends on the
//! data: contacts that begin and end, slips, the IMU's noise.

pub mod planning;
pub mod vision;

use untether_core::Isometry3;
use untether_core::kinematics::LITTLEDOG;
use untether_core::odometry::excerpt::{self, Excerpt, Record};
use untether_core::odometry::{ESTIMATORS, FusedParams, Model, Odometry, feed};
use untether_core::protocol::{Behaviour, Gait, Walk};
use untether_core::time::Instant;

use crate::config::Config;
use crate::controller::Controller;
use crate::estimate::Estimation;
use crate::tick::{ReadState, Tick, TickRecord};

/// Why a workload was refused.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// An estimator name that is not one of [`ESTIMATORS`].
    #[error("no estimator {name:?}: one of {}", ESTIMATORS.join(", "))]
    UnknownEstimator {
        /// The name given.
        name: String,
    },
}

/// Runs `ticks` 10 ms ticks of the default crawl on the recorded walk's states (each
/// echoing the previous command), from a fresh controller; returns a checksum of the
/// commands and poses so that nothing is optimised away.
pub fn control_ticks(ticks: u64) -> f64 {
    walking_ticks(ticks, &mut [])
}

/// The same ticks, each also updating the estimators named (of [`ESTIMATORS`]) with
/// the state, its stance set and its command: the difference from
/// [`control_ticks`] is their cost.
pub fn odometry_ticks(ticks: u64, estimators: &[&str]) -> Result<f64, BenchError> {
    let start = Isometry3::translation(0.0, 0.0, 0.15);
    let mut models = estimators
        .iter()
        .map(|name| {
            Model::named(name, LITTLEDOG, start, FusedParams::LITTLEDOG).ok_or_else(|| {
                BenchError::UnknownEstimator {
                    name: name.to_string(),
                }
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(walking_ticks(ticks, &mut models))
}

fn walking_ticks(ticks: u64, models: &mut [Model]) -> f64 {
    let Ok(walk) = Excerpt::parse(excerpt::WALK) else {
        return f64::NAN;
    };
    let records: Vec<Record> = walk.records().collect();
    let Some(last) = records.len().checked_sub(1).filter(|&n| n > 0) else {
        return f64::NAN;
    };
    // Forwards, then backwards: 0, 1, …, n, n − 1, …, 1, 0, 1, …
    let recorded = |k: u64| {
        let i = (k % (2 * last as u64)) as usize;
        records[if i <= last { i } else { 2 * last - i }]
    };
    let mut command_echo = 0;
    let config = Config::default();
    let estimation = Estimation::new(LITTLEDOG, config.odometry.fused(), 1);
    let mut tick = Tick::new(Controller::new(config.clone()), estimation);
    let speed = (config.crawl.step_length / config.crawl.period) as f32;
    tick.controller().request(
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
        let played = recorded(k);
        let mut state = played.state;
        state.sequence = k as u32 + 1;
        state.robot_time = 10_000 * k;
        state.command_echo = command_echo;
        let mut record = TickRecord::new(Instant::from_millis(10 * k));
        let read = ReadState {
            state,
            read_at: Instant::from_micros(state.robot_time),
            log_ns: 0,
        };
        if let Some(control) = tick.run(&mut record, &[read])
            && let Some(command) = &control.report.command
        {
            command_echo = command.sequence;
            if k < warm_up {
                continue;
            }
            checksum += command.targets.iter().map(|&t| f64::from(t)).sum::<f64>();
            checksum += record
                .states
                .iter()
                .map(|s| s.message.pose.translation.vector.x)
                .sum::<f64>();
            // The other estimators take the walk as it was recorded.
            for m in models.iter_mut() {
                feed(m, &state, played.stance, played.command.as_ref());
                checksum += m.pose().translation.vector.x;
            }
        }
    }
    checksum
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_workload_walks_and_refuses_unknown_estimators() {
        let plain = control_ticks(50);
        assert!(plain.is_finite() && plain != 0.0);
        let with = odometry_ticks(50, &["rolling", "fused"]).unwrap();
        assert!(with.is_finite() && with != plain);
        let e = odometry_ticks(1, &["magic"]).unwrap_err().to_string();
        assert!(
            e.contains("\"magic\"") && e.contains("kinodynamic_euler"),
            "{e}"
        );
    }
}
