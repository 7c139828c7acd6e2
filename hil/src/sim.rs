//! One emulated robot in its world, advanced by a simulated clock.
//!
//! [`Simulation`] ties the physics, the low-level computer, the sensors and the
//! motion-capture system together. It knows nothing of sockets: the link layer (or a
//! test) hands it decoded messages with [`Simulation::receive`] and calls
//! [`Simulation::tick`] every 10 ms of simulated time, which runs ten 1 kHz PD and
//! physics steps and returns the state the robot sends, the motion-capture frames of
//! those 10 ms, and the ground truth. Everything random is drawn from streams of the
//! run's seed, so the same scenario, seed and messages at the same ticks give the
//! same states, bit for bit.

use nalgebra as na;
use untether_core::protocol::{Faults, Hello, Message, MocapFrame, Peer, State, VERSION};

use crate::board::BoardMotion;
use crate::camera::{CameraFeed, CameraModel, CameraTruth, Captured};
use crate::lowlevel::{Counters, LowLevel, Rejection};
use crate::mocap::MocapEmulator;
use crate::physics::{DT, FootTruth, GRAVITY, Physics, RobotModel, StartPose, Terrain, WorldBox};
use crate::rng::Rng;
use crate::scenario::Scenario;
use crate::sensors::SensorSuite;

/// Physics steps per robot state (1 kHz / 100 Hz).
pub const STEPS_PER_TICK: u64 = 10;
/// Simulated time per tick, µs.
pub const TICK_MICROS: u64 = 10_000;

/// The ground truth at the end of a tick: never sent on the robot link.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Truth {
    /// Simulated time, µs.
    pub time_us: u64,
    /// Body pose in the world.
    pub body: na::Isometry3<f64>,
    /// Body linear velocity, world frame, m/s.
    pub linear_velocity: na::Vector3<f64>,
    /// Body angular velocity, world frame, rad/s.
    pub angular_velocity: na::Vector3<f64>,
    /// True joint angles, rad.
    pub joint_angles: [f64; 12],
    /// The feet.
    pub feet: [FootTruth; 4],
}

impl Truth {
    /// True if the body is upright: its z axis within 45° of vertical.
    pub fn upright(&self) -> bool {
        (self.body.rotation * na::Vector3::z()).z > std::f64::consts::FRAC_1_SQRT_2
    }
}

/// What one tick produced.
#[derive(Clone, Debug, PartialEq)]
pub struct Tick {
    /// The state the robot sends at the end of the tick.
    pub state: State,
    /// Motion-capture frames captured during the tick.
    pub mocap: Vec<MocapFrame>,
    /// The ground truth at the end of the tick.
    pub truth: Truth,
    /// Camera frames handed to the onboard computer during the tick (and as far
    /// past it as [`Simulation::hand_frames_ahead`] asks), in order.
    pub frames: Vec<Captured>,
    /// The truth of every camera exposure during the tick.
    pub camera: Vec<CameraTruth>,
}

/// What the robot did with a message.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Reception {
    /// A Hello: the robot answers with its own.
    Answer(Hello),
    /// A command was accepted.
    Accepted,
    /// A command was rejected.
    Rejected(Rejection),
    /// An emergency stop was taken.
    Stopped,
    /// A latched emergency stop was released.
    Released,
    /// Not a message for the robot: ignored.
    Ignored,
}

/// A session number drawn at random at start (not from the seed: a restarted HIL
/// with the same seed is a new session, and its peer must see that).
fn random_session() -> u32 {
    use std::hash::{BuildHasher, RandomState};
    RandomState::new().hash_one(std::time::SystemTime::now()) as u32
}

/// The emulated robot and its world.
pub struct Simulation {
    scenario: Scenario,
    physics: Physics,
    lowlevel: LowLevel,
    sensors: SensorSuite,
    mocap: MocapEmulator,
    clock_offset_us: u64,
    session: u32,
    state_sequence: u32,
    motor_angles: [f64; 12],
    /// The calibration chessboard's motion-capture id and motion.
    board: Option<(u16, BoardMotion)>,
    camera: Option<CameraFeed>,
    /// How far past a tick's end the camera's frames are handed to the tick, µs.
    frames_ahead_us: u64,
}

impl Simulation {
    /// Builds the world of `scenario` with errors drawn from `seed`.
    pub fn new(scenario: &Scenario, seed: u64) -> Simulation {
        let model = RobotModel {
            armature: scenario.motors.armature,
            ..RobotModel::default()
        };
        let terrain = Terrain {
            friction: scenario.ground.friction,
            boxes: scenario
                .boxes
                .iter()
                .map(|b| WorldBox {
                    center: [b.center[0], b.center[1], b.size[2] / 2.0],
                    yaw: b.yaw,
                    size: b.size,
                })
                .collect(),
        };
        let start = StartPose {
            xy: scenario.robot.start,
            yaw: scenario.robot.yaw,
            joint_angles: scenario.robot.joint_angles,
        };
        let physics = Physics::new(&model, &terrain, &start);
        let lowlevel = LowLevel::new(
            model.geometry,
            scenario.motors.torque_limit,
            scenario.link.watchdog_ms / 1000.0,
            start.joint_angles,
        );
        let sensors = SensorSuite::new(&scenario.sensors, seed, model.total_mass() * GRAVITY);
        let mut clock = Rng::stream(seed, "robot.clock");
        let clock_offset_us = 1_000_000 + (clock.next_u64() % 1_000_000_000);
        let board = scenario
            .chessboard
            .as_ref()
            .map(|c| (c.body_id, BoardMotion::new(c, seed)));
        let camera = CameraFeed::new(scenario, seed, clock_offset_us);
        Simulation {
            camera,
            frames_ahead_us: 0,
            scenario: scenario.clone(),
            motor_angles: start.joint_angles,
            physics,
            lowlevel,
            sensors,
            mocap: MocapEmulator::new(&scenario.mocap, seed),
            clock_offset_us,
            session: random_session(),
            state_sequence: 0,
            board,
        }
    }

    /// Hands each tick the camera's frames due up to `us` past its end as well
    /// (0 by default), for a server that sends each at its own time rather than
    /// all at the tick's end.
    pub fn hand_frames_ahead(&mut self, us: u64) {
        self.frames_ahead_us = us;
    }

    /// The robot's clock at simulated time `sim_us`, µs.
    pub fn robot_clock_us(&self, sim_us: u64) -> u64 {
        self.clock_offset_us + sim_us
    }

    /// Simulated time since the start, µs.
    pub fn time_us(&self) -> u64 {
        self.physics.steps() * 1000
    }

    fn now(&self) -> f64 {
        self.physics.time()
    }

    /// Hands the robot a message from the onboard computer or an operator.
    pub fn receive(&mut self, message: &Message) -> Reception {
        let now = self.now();
        match message {
            Message::Hello(_) => Reception::Answer(Hello {
                protocol_version: VERSION,
                peer: Peer::Robot,
                session: self.session,
            }),
            Message::Command(command) => match self.lowlevel.command(command, now) {
                Ok(()) => Reception::Accepted,
                Err(why) => Reception::Rejected(why),
            },
            Message::Estop(_) => {
                self.lowlevel.estop(now, self.physics.joint_angles());
                Reception::Stopped
            }
            Message::Release(_) => {
                self.lowlevel.release();
                Reception::Released
            }
            _ => Reception::Ignored,
        }
    }

    /// Advances 10 ms: ten PD and physics steps, then a sensor sample.
    pub fn tick(&mut self) -> Tick {
        let mut mocap = Vec::new();
        for _ in 0..STEPS_PER_TICK {
            let now = self.now();
            let q = self.physics.joint_angles();
            let q_dot = self.physics.joint_velocities();
            self.lowlevel.supervise(now, q);
            let (torques, motor) = self.lowlevel.torques(
                now,
                &q,
                &q_dot,
                self.sensors.half_band(),
                self.sensors.encoder_offset(),
            );
            self.motor_angles = motor;
            self.sensors.tick(DT, &torques, &q_dot);
            self.physics.step(&torques);
            let body = self.physics.body_pose();
            let step_us = self.time_us();
            let board = self
                .board
                .as_ref()
                .map(|(id, motion)| (*id, motion.pose_at(self.now())));
            let mut bodies = vec![(self.scenario.mocap.robot_body_id, body)];
            bodies.extend(board);
            mocap.extend(self.mocap.poll(step_us, &bodies));
            if let Some(camera) = &mut self.camera {
                let board = board.map(|(_, pose)| pose);
                camera.step(step_us, &body, board.as_ref());
            }
        }
        let now_us = self.time_us();
        let (frames, camera) = match &mut self.camera {
            Some(c) => (c.due(now_us + self.frames_ahead_us), c.take_truth()),
            None => (Vec::new(), Vec::new()),
        };
        let readings = self
            .sensors
            .sample(self.now(), &self.physics, &self.motor_angles);
        self.state_sequence = self.state_sequence.wrapping_add(1);
        let mut faults = self.lowlevel.faults();
        if readings.low_battery {
            faults = faults.union(Faults::LOW_BATTERY);
        }
        let state = State {
            robot_time: self.clock_offset_us + self.time_us(),
            sequence: self.state_sequence,
            command_echo: self.lowlevel.command_echo(),
            joint_angles: readings.joint_angles,
            orientation: readings.orientation,
            angular_rate: readings.angular_rate,
            linear_acceleration: readings.linear_acceleration,
            foot_forces: readings.foot_forces,
            ir_range: readings.ir_range,
            battery_voltage: readings.battery_voltage,
            faults,
        };
        Tick {
            state,
            mocap,
            truth: self.truth(),
            frames,
            camera,
        }
    }

    /// The ground truth now.
    pub fn truth(&self) -> Truth {
        let (linear_velocity, angular_velocity) = self.physics.body_velocity();
        Truth {
            time_us: self.time_us(),
            body: self.physics.body_pose(),
            linear_velocity,
            angular_velocity,
            joint_angles: self.physics.joint_angles(),
            feet: self.physics.feet(),
        }
    }

    /// The low-level computer's counters.
    pub fn counters(&self) -> Counters {
        self.lowlevel.counters()
    }

    /// The robot's camera, if the scenario gives it one.
    pub fn camera(&self) -> Option<&CameraModel> {
        self.camera.as_ref().map(CameraFeed::model)
    }

    /// The scenario this world was built from.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }
}
