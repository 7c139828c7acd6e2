//! The robot's low-level computer: what LittleDog's closed QNX board does with the
//! commands it receives.
//!
//! - A command is accepted only if every target lies within its joint's limits and
//!   every gain is finite and within [`MAX_KP`] / [`MAX_KD`]; otherwise it is
//!   rejected whole, counted, and reported in the state's fault bits. Nothing is
//!   clamped: the last accepted command stays in force.
//! - Each joint runs a PD loop at 1 kHz on its motor-side encoder. The gear has
//!   backlash: a massless motor turns freely within the dead band, so the joint
//!   feels torque only once the motor has taken the band up in the load's
//!   direction (see [`backlash_pd`]). Torque saturates at the motor's limit.
//! - A watchdog arms with the first accepted command. When no valid command arrives
//!   for the watchdog time, the robot holds its last posture no longer: it goes to
//!   the limp-safe crouch (targets blended from where the joints are to
//!   [`CROUCH_ANGLES`] over [`CROUCH_SECONDS`], then held with soft gains). A later
//!   valid command takes control again.
//! - An emergency stop crouches likewise and latches until a deliberate release
//!   (a `Release` from the peer that commands the robot): commands are taken but not
//!   obeyed meanwhile.

use untether_core::kinematics::RobotGeometry;
use untether_core::protocol::{Command, Faults, JOINTS};

/// Largest proportional gain accepted, N·m/rad.
pub const MAX_KP: f32 = 200.0;
/// Largest derivative gain accepted, N·m·s/rad.
pub const MAX_KD: f32 = 2.0;
/// The crouch the robot lowers itself into when the watchdog fires or on estop:
/// the same posture the onboard computer's stop goes to.
pub const CROUCH_ANGLES: [f64; 12] = untether_core::safety::CROUCH;
/// How long the robot takes to reach the crouch.
pub const CROUCH_SECONDS: f64 = 1.0;
/// Gains while crouching.
pub const CROUCH_GAINS: (f64, f64) = (15.0, 0.1);
/// Gains before the first command: the robot holds the posture it was set down in.
pub const HOLD_GAINS: (f64, f64) = (20.0, 0.1);

/// Why a command was rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Rejection {
    /// Target of this joint outside its limits.
    TargetOutsideLimits {
        /// Joint index, wire order.
        joint: usize,
    },
    /// A gain of this joint is negative, non-finite or too large.
    BadGain {
        /// Joint index, wire order.
        joint: usize,
    },
}

/// What the low-level computer is doing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Mode {
    /// No command yet: holding the start posture.
    Holding,
    /// Following commands.
    Commanded,
    /// Lowering itself into the crouch, from these angles, since this time (s).
    Crouching {
        /// Joint angles when the crouch began.
        from: [f64; 12],
        /// Time the crouch began, s.
        since: f64,
    },
}

/// Counters the HIL reports.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    /// Commands accepted.
    pub accepted: u64,
    /// Commands rejected (outside limits, bad gains).
    pub rejected: u64,
    /// Times the watchdog fired.
    pub watchdog_trips: u64,
}

/// The low-level computer's state.
#[derive(Clone, Debug)]
pub struct LowLevel {
    geometry: RobotGeometry,
    torque_limit: f64,
    watchdog: f64,
    targets: [f64; 12],
    gains: [(f64, f64); 12],
    mode: Mode,
    last_command_at: Option<f64>,
    last_sequence: u32,
    estop: bool,
    last_rejected: bool,
    saturated: bool,
    counters: Counters,
}

/// The torque a backlash-afflicted PD joint delivers.
///
/// With a massless motor the PD drives the motor-side angle `m` to the target
/// wherever the gear's dead band (`±half_band` around the joint angle `q`) allows:
/// `m = q + clamp(target − q, −half_band, half_band)`. Inside the band nothing is
/// transmitted; beyond it the motor presses on the gear with `kp·(target − m)`,
/// damped by the joint's motion. Returns (torque, motor-side angle).
pub fn backlash_pd(
    target: f64,
    q: f64,
    q_dot: f64,
    (kp, kd): (f64, f64),
    half_band: f64,
) -> (f64, f64) {
    let error = target - q;
    let motor = q + error.clamp(-half_band, half_band);
    if error.abs() <= half_band {
        (0.0, motor)
    } else {
        (kp * (target - motor) - kd * q_dot, motor)
    }
}

impl LowLevel {
    /// A low-level computer holding `start` (joint angles).
    pub fn new(
        geometry: RobotGeometry,
        torque_limit: f64,
        watchdog_seconds: f64,
        start: [f64; 12],
    ) -> Self {
        LowLevel {
            geometry,
            torque_limit,
            watchdog: watchdog_seconds,
            targets: start,
            gains: [HOLD_GAINS; 12],
            mode: Mode::Holding,
            last_command_at: None,
            last_sequence: 0,
            estop: false,
            last_rejected: false,
            saturated: false,
            counters: Counters::default(),
        }
    }

    fn check(&self, command: &Command) -> Result<(), Rejection> {
        for joint in 0..JOINTS {
            let limits = self.geometry.legs[joint / 3].limits[joint % 3];
            if !limits.contains(f64::from(command.targets[joint])) {
                return Err(Rejection::TargetOutsideLimits { joint });
            }
            let g = command.gains[joint];
            let ok = |v: f32, max: f32| v.is_finite() && (0.0..=max).contains(&v);
            if !ok(g.kp, MAX_KP) || !ok(g.kd, MAX_KD) {
                return Err(Rejection::BadGain { joint });
            }
        }
        Ok(())
    }

    /// Takes a command received at `now` (s).
    pub fn command(&mut self, command: &Command, now: f64) -> Result<(), Rejection> {
        if let Err(why) = self.check(command) {
            self.counters.rejected += 1;
            self.last_rejected = true;
            return Err(why);
        }
        self.counters.accepted += 1;
        self.last_rejected = false;
        self.last_command_at = Some(now);
        self.last_sequence = command.sequence;
        if !self.estop {
            self.targets = command.targets.map(f64::from);
            self.gains = command.gains.map(|g| (f64::from(g.kp), f64::from(g.kd)));
            self.mode = Mode::Commanded;
        }
        Ok(())
    }

    /// Emergency stop at `now`, from joint angles `q`: crouch and latch.
    pub fn estop(&mut self, now: f64, q: [f64; 12]) {
        self.estop = true;
        self.start_crouch(now, q);
    }

    /// A deliberate release: the latched estop ends; the crouch holds until the
    /// next valid command.
    pub fn release(&mut self) {
        self.estop = false;
    }

    /// Whether an estop is latched.
    pub fn estopped(&self) -> bool {
        self.estop
    }

    fn start_crouch(&mut self, now: f64, q: [f64; 12]) {
        if !matches!(self.mode, Mode::Crouching { .. }) {
            self.mode = Mode::Crouching {
                from: q,
                since: now,
            };
        }
    }

    /// The watchdog: call every 1 ms tick with the measured joint angles.
    pub fn supervise(&mut self, now: f64, q: [f64; 12]) {
        if let (Mode::Commanded, Some(at)) = (self.mode, self.last_command_at)
            && now - at > self.watchdog
        {
            self.counters.watchdog_trips += 1;
            self.start_crouch(now, q);
        }
    }

    /// Joint targets and gains in force at `now`.
    pub fn setpoint(&self, now: f64) -> ([f64; 12], [(f64, f64); 12]) {
        match self.mode {
            Mode::Holding | Mode::Commanded => (self.targets, self.gains),
            Mode::Crouching { from, since } => {
                let s = ((now - since) / CROUCH_SECONDS).clamp(0.0, 1.0);
                // Smooth start and end: no jerk into the crouch.
                let blend = 0.5 - 0.5 * (std::f64::consts::PI * s).cos();
                let targets =
                    std::array::from_fn(|i| from[i] + (CROUCH_ANGLES[i] - from[i]) * blend);
                (targets, [CROUCH_GAINS; 12])
            }
        }
    }

    /// Joint torques at `now` from the PD loops, given the true joint angles and
    /// velocities and each joint's backlash half band; also the motor-side angles
    /// the encoders see.
    pub fn torques(
        &mut self,
        now: f64,
        q: &[f64; 12],
        q_dot: &[f64; 12],
        half_band: &[f64; 12],
        encoder_offset: &[f64; 12],
    ) -> ([f64; 12], [f64; 12]) {
        let (targets, gains) = self.setpoint(now);
        let mut torques = [0.0; 12];
        let mut motor = [0.0; 12];
        self.saturated = false;
        for i in 0..12 {
            // A missed count shifts what the loop believes: it steers the measured
            // angle, not the true one, to the target.
            let (tau, m) = backlash_pd(
                targets[i] - encoder_offset[i],
                q[i],
                q_dot[i],
                gains[i],
                half_band[i],
            );
            if tau.abs() > self.torque_limit {
                self.saturated = true;
            }
            torques[i] = tau.clamp(-self.torque_limit, self.torque_limit);
            motor[i] = m + encoder_offset[i];
        }
        (torques, motor)
    }

    /// Fault bits for the next state.
    pub fn faults(&self) -> Faults {
        let mut f = Faults::NONE;
        if matches!(self.mode, Mode::Crouching { .. }) {
            f = f.union(Faults::LIMP);
            if !self.estop {
                f = f.union(Faults::WATCHDOG);
            }
        }
        if self.estop {
            f = f.union(Faults::ESTOP);
        }
        if self.last_rejected {
            f = f.union(Faults::COMMAND_REJECTED);
        }
        if self.saturated {
            f = f.union(Faults::MOTOR);
        }
        f
    }

    /// Sequence number of the last accepted command.
    pub fn command_echo(&self) -> u32 {
        self.last_sequence
    }

    /// What the computer is doing.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// Its counters.
    pub fn counters(&self) -> Counters {
        self.counters
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use untether_core::kinematics::LITTLEDOG;
    use untether_core::protocol::PdGains;

    fn command(targets: [f32; 12]) -> Command {
        Command {
            sequence: 1,
            sent_at: 0,
            targets,
            gains: [PdGains { kp: 20.0, kd: 0.1 }; 12],
        }
    }

    const STAND: [f32; 12] = [
        0.0, 0.665, -1.399, 0.0, 0.665, -1.399, 0.0, -0.665, 1.399, 0.0, -0.665, 1.399,
    ];

    #[test]
    fn backlash_transmits_nothing_inside_the_band() {
        assert_eq!(backlash_pd(0.01, 0.0, 1.0, (20.0, 0.1), 0.02), (0.0, 0.01));
        let (tau, motor) = backlash_pd(0.05, 0.0, 0.0, (20.0, 0.1), 0.02);
        assert!((tau - 20.0 * 0.03).abs() < 1e-12 && (motor - 0.02).abs() < 1e-12);
        let (tau, _) = backlash_pd(-0.05, 0.0, 0.0, (20.0, 0.1), 0.02);
        assert!(tau < 0.0);
    }

    #[test]
    fn commands_outside_limits_or_with_bad_gains_are_rejected_not_clamped() {
        let mut ll = LowLevel::new(LITTLEDOG, 1.5, 0.1, STAND.map(f64::from));
        let mut bad = STAND;
        bad[11] = 3.5; // hind knee upper limit is 3.1
        assert_eq!(
            ll.command(&command(bad), 0.0),
            Err(Rejection::TargetOutsideLimits { joint: 11 })
        );
        assert_eq!(ll.setpoint(0.0).0, STAND.map(f64::from));
        let mut c = command(STAND);
        c.gains[3].kd = -0.1;
        assert_eq!(ll.command(&c, 0.0), Err(Rejection::BadGain { joint: 3 }));
        assert!(ll.faults().contains(Faults::COMMAND_REJECTED));
        assert_eq!(ll.counters().rejected, 2);
        assert!(ll.command(&command(STAND), 0.0).is_ok());
        assert!(!ll.faults().contains(Faults::COMMAND_REJECTED));
    }

    #[test]
    fn the_watchdog_arms_with_the_first_command_and_crouches() {
        let start = STAND.map(f64::from);
        let mut ll = LowLevel::new(LITTLEDOG, 1.5, 0.1, start);
        ll.supervise(5.0, start);
        assert_eq!(ll.mode(), Mode::Holding);
        ll.command(&command(STAND), 5.0).unwrap();
        ll.supervise(5.1, start);
        assert_eq!(ll.mode(), Mode::Commanded);
        ll.supervise(5.1001, start);
        assert!(matches!(ll.mode(), Mode::Crouching { .. }));
        assert!(ll.faults().contains(Faults::WATCHDOG.union(Faults::LIMP)));
        assert_eq!(ll.setpoint(5.1001).0, start);
        assert_eq!(ll.setpoint(7.0).0, CROUCH_ANGLES);
        ll.command(&command(STAND), 7.0).unwrap();
        assert_eq!(ll.mode(), Mode::Commanded);
    }

    #[test]
    fn an_estop_latches_until_a_release() {
        let start = STAND.map(f64::from);
        let mut ll = LowLevel::new(LITTLEDOG, 1.5, 0.1, start);
        ll.estop(1.0, start);
        ll.command(&command(STAND), 1.5).unwrap();
        assert!(matches!(ll.mode(), Mode::Crouching { .. }));
        assert!(ll.faults().contains(Faults::ESTOP));
        ll.release();
        ll.command(&command(STAND), 2.0).unwrap();
        assert_eq!(ll.mode(), Mode::Commanded);
    }
}
