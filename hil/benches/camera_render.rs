//! What the HIL's camera costs: 640 × 480 frames rendered from the body's true pose
//! while the robot sways, beside the 1 kHz physics.
//!
//! `cargo bench -p untether-hil --bench camera_render` simulates 20 s of each
//! shipped scenario with the default camera, rendering at 15 and then 30 frames a
//! second, and prints the milliseconds a frame takes (the machine's cores share the
//! rows) and simulated seconds per wall second with the camera on.

use std::time::{Duration, Instant};

use untether_core::protocol::{Command, Message, PdGains};
use untether_hil::camera::CameraModel;
use untether_hil::physics::STAND_ANGLES;
use untether_hil::render::{Renderer, Scene};
use untether_hil::scenario::{CameraSpec, Scenario};
use untether_hil::sim::Simulation;

const SECONDS: u64 = 20;

fn main() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let renderer = Renderer::new(CameraModel::new(&CameraSpec::default()));
    println!("HIL with its camera (640 × 480, the default mount), {SECONDS} s simulated per run");
    for name in ["flat", "patches", "boxes", "mobot"] {
        let scenario = Scenario::load(&dir.join(format!("{name}.toml"))).expect("shipped scenario");
        let scene = Scene::new(&scenario);
        let board = scenario.chessboard.as_ref().map(|c| {
            nalgebra::Isometry3::from_parts(
                nalgebra::Translation3::new(c.position[0], c.position[1], c.position[2]),
                nalgebra::UnitQuaternion::from_euler_angles(c.rpy[0], c.rpy[1], c.rpy[2]),
            )
        });
        for fps in [15u64, 30] {
            let mut sim = Simulation::new(&scenario, 1);
            let started = Instant::now();
            let (mut rendering, mut frames) = (Duration::ZERO, 0u32);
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
                let state = sim.tick();
                // A frame each 1/fps s of simulated time.
                if (tick * fps) % 100 < fps {
                    let at = Instant::now();
                    let image = renderer.render(&scene, &state.truth.body, board.as_ref());
                    rendering += at.elapsed();
                    frames += 1;
                    std::hint::black_box(image);
                }
            }
            let wall = started.elapsed().as_secs_f64();
            println!(
                "{name:<8} {fps} fps: {:>5.1} ms a frame, {:>5.1}× real time with the camera on",
                rendering.as_secs_f64() * 1e3 / f64::from(frames),
                SECONDS as f64 / wall
            );
        }
    }
}
