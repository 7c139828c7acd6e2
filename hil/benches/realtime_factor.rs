//! How much faster than real time the HIL simulates, with every sensor on.
//!
//! `cargo bench -p untether-hil --bench realtime_factor` simulates 60 s of LittleDog
//! on each shipped scenario, swaying its body with the feet planted (so contacts
//! load and unload), and prints simulated seconds per wall second on one core.
//! The camera is off (`camera_render` measures what it adds).

use std::time::Instant;

use untether_core::protocol::{Command, Message, PdGains};
use untether_hil::physics::STAND_ANGLES;
use untether_hil::scenario::Scenario;
use untether_hil::sim::Simulation;

const SECONDS: u64 = 60;

fn main() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    println!(
        "HIL real-time factor, {SECONDS} s simulated per scenario, 1 kHz physics, all sensors on but the camera"
    );
    for name in ["flat", "patches", "boxes", "low-friction"] {
        let mut scenario =
            Scenario::load(&dir.join(format!("{name}.toml"))).expect("shipped scenario");
        scenario.camera = None;
        let mut sim = Simulation::new(&scenario, 1);
        let started = Instant::now();
        let mut mocap = 0;
        for tick in 0..SECONDS * 100 {
            let t = tick as f64 * 0.01;
            let sway = 0.15 * (std::f64::consts::TAU * 0.5 * t).sin();
            let targets: [f32; 12] = std::array::from_fn(|i| {
                let extra = if i % 3 == 0 { sway } else { 0.0 };
                (STAND_ANGLES[i] + extra) as f32
            });
            sim.receive(&Message::Command(Command {
                sequence: tick as u32 + 1,
                sent_at: sim.time_us(),
                targets,
                gains: [PdGains { kp: 20.0, kd: 0.1 }; 12],
            }));
            mocap += sim.tick().mocap.len();
        }
        let wall = started.elapsed().as_secs_f64();
        println!(
            "{name:<13} {:>6.1}× real time ({:.1} µs per 1 ms step, {mocap} mocap frames)",
            SECONDS as f64 / wall,
            wall / (SECONDS * 1000) as f64 * 1e6
        );
    }
}
