//! The onboard controller (the shell's `Controller`, exactly as `untether run` drives
//! it) walking the HIL's simulation in-process and lock-step: repeatable runs for
//! evaluations that need the controller's own stance sets, as odometry does.

use untether_core::protocol::{Behaviour, Command, Message, State};
use untether_core::time::Instant;
use untether_hil::sim::{Simulation, Tick};
use untether_shell::config::Config;
use untether_shell::controller::Controller;

/// One tick: the state the controller answered, the feet it held planted then, and
/// what the HIL simulated after the command.
#[derive(Clone, Debug)]
pub struct Controlled {
    /// The state the controller answered.
    pub state: State,
    /// The truth at that state (the end of the tick that produced it).
    pub truth: untether_hil::sim::Truth,
    /// The command (targets and gains) the robot executed when it sampled the
    /// state (the previous tick's), none at the first.
    pub executing: Option<Command>,
    /// The stance set the controller's gait reported (all four unless walking).
    pub stance: [bool; 4],
    /// The controller's clock.
    pub now: Instant,
    /// Gait cycles completed, while the gait runs (past the blend into it).
    pub cycle: Option<u64>,
}

/// Stands `stand_s` seconds, walks `steps` crawl cycles straight ahead, stands 1 s;
/// returns every tick.
pub fn crawl(sim: &mut Simulation, config: &Config, stand_s: f64, steps: u64) -> Vec<Controlled> {
    let mut controller = Controller::new(config.clone());
    let mut out = Vec::new();
    let mut tick: Tick = sim.tick();
    let mut ticks: u64 = 0;
    // The walk exactly as `untether run --behaviour walk,gait=crawl` asks for it.
    let walk = untether_shell::plan::parse_step("walk,gait=crawl", config)
        .expect("a valid plan item")
        .behaviour;
    let mut phase = 0; // 0 standing, 1 walking, 2 standing after
    let mut phase_started = 0u64;
    let mut sequence = 0;
    let mut executing = None;
    loop {
        let now = Instant::from_micros(ticks * 10_000);
        let seconds = (ticks - phase_started) as f64 * 0.01;
        if ticks == 0 {
            controller.request(&Behaviour::Stand, now);
        }
        if phase == 0 && seconds >= stand_s {
            controller.request(&walk, now);
            (phase, phase_started) = (1, ticks);
        }
        let Some(report) = controller.tick(now, Some(&tick.state)) else {
            break;
        };
        let cycle = report.gait.map_or(0, |g| g.cycle);
        out.push(Controlled {
            state: tick.state,
            truth: tick.truth,
            executing,
            stance: report.gait.map_or([true; 4], |g| g.stance),
            now,
            cycle: report.gait.map(|g| g.cycle),
        });
        if phase == 1 && cycle >= steps {
            controller.request(&Behaviour::Stand, now);
            (phase, phase_started) = (2, ticks);
        }
        if phase == 2 && seconds >= 1.0 {
            break;
        }
        if let Some(mut command) = report.command {
            sequence += 1;
            command.sequence = sequence;
            executing = Some(command);
            sim.receive(&Message::Command(command));
        }
        tick = sim.tick();
        ticks += 1;
    }
    out
}
