//! The behaviours and the decision of what to command each tick.
//!
//! [`Controller`] is the onboard computer's logic without its sockets or clock: the
//! 100 Hz loop hands it each tick's time and the newest robot state, and operator
//! requests as they come; it answers with the command to send. Every behaviour
//! starts by blending from the joint targets in force (or the measured joints) to its
//! first posture no faster than the stop velocity, so a switch never jerks the legs.
//! Every outgoing command passes the core's safety check; a command that fails is not
//! sent, is reported, and the robot stops. A detected fall stops the robot too, and
//! only `stop` or `crouch` is accepted until the fall is cleared.

use untether_core::gait::{Gait, GaitKind, GaitSample, exercise};
use untether_core::kinematics::{LITTLEDOG, Leg, RobotGeometry};
use untether_core::protocol::{
    Behaviour, BehaviourKind, Command, Exercise, Gait as WireGait, Outcome, PdGains, Refusal,
    State, Walk,
};
use untether_core::safety::{CROUCH, FallDetector, SafetyLimits, Violation, check_targets};
use untether_core::time::Instant;
use untether_core::{Real, Vector3};

use crate::config::Config;

/// Samples a tilt must persist for before a fall is declared (50 ms).
const FALL_CONFIRM_TICKS: u32 = 5;

#[derive(Clone, Debug)]
enum Running {
    Stand,
    Walk {
        gait: Box<Gait>,
        request: Walk,
        /// The heading the walk holds (rad), from the robot's yaw when it began.
        heading: Option<f64>,
    },
    Sway(Exercise),
    Wiggle(Exercise),
    Crouch,
    Stop,
}

#[derive(Clone, Debug)]
struct Active {
    running: Running,
    kind: BehaviourKind,
    since: Instant,
    from: [Real; 12],
    blend: Real,
}

/// Why a tick's command was not the behaviour's own.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Rejected {
    /// The safety check refused the targets.
    Safety(Violation),
    /// The behaviour's posture has no inverse-kinematics solution.
    NoPosture,
}

/// What one tick decided.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TickReport {
    /// The command to send.
    pub command: Command,
    /// The behaviour running.
    pub behaviour: BehaviourKind,
    /// The gait's sample, while walking (past the blend).
    pub gait: Option<GaitSample>,
    /// Why this tick's own targets were refused (the command sent holds the last
    /// good ones, and the robot stops).
    pub rejected: Option<Rejected>,
    /// Whether a fall is latched.
    pub fallen: bool,
}

/// The onboard computer's behaviours.
pub struct Controller {
    config: Config,
    geometry: RobotGeometry,
    limits: SafetyLimits,
    active: Option<Active>,
    targets: Option<[Real; 12]>,
    last_tick: Option<Instant>,
    fall: FallDetector,
    sequence: u32,
    violations: u64,
    measured: Option<[Real; 12]>,
    /// Body-frame feet of the standing posture (the crawl's home stance).
    stand: [Vector3; 4],
}

fn smooth(s: Real) -> Real {
    let s = s.clamp(0.0, 1.0);
    0.5 - 0.5 * (core::f64::consts::PI * s).cos()
}

/// Steering per radian of heading error. The correction acts a cycle after it is
/// measured (new steering waits for the cycle boundary); at the default turn rate
/// this gain makes that loop critically damped (a quarter of the error per cycle).
const HEADING_GAIN: f64 = 1.0;

/// The body's yaw from an orientation quaternion `[w, x, y, z]`, rad.
fn yaw_of(q: [f32; 4]) -> f64 {
    let [w, x, y, z] = q.map(f64::from);
    (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
}

/// Walks hold their heading with the robot's attitude: the requested steering sets
/// a turn rate, the heading to hold integrates it, and the gait's steering is the
/// request plus a correction toward that heading (in force from the next cycle).
/// Without it, slip and backlash turn an open-loop crawl by degrees per metre.
fn hold_heading(
    gait: &mut Gait,
    request: &Walk,
    heading: &mut Option<f64>,
    state: &State,
    dt: f64,
) {
    let yaw = yaw_of(state.orientation);
    let params = gait.next_params();
    let requested = f64::from(request.steering);
    let target = heading.get_or_insert(yaw);
    *target += requested * params.max_turn / params.period * dt;
    let error = (*target - yaw + core::f64::consts::PI).rem_euclid(core::f64::consts::TAU)
        - core::f64::consts::PI;
    let steering = (requested + HEADING_GAIN * error).clamp(-1.0, 1.0);
    if (steering - params.steering).abs() > 0.01 {
        // Within range by the clamp; a refusal would leave the last steering.
        let _ = gait.set_params(untether_core::gait::GaitParams { steering, ..params });
    }
}

impl Controller {
    /// A controller with `config`, for LittleDog.
    pub fn new(config: Config) -> Controller {
        let limits = config.safety_limits();
        let geometry = LITTLEDOG;
        let stand = match Gait::new(
            GaitKind::Crawl,
            config.crawl.params(0.0),
            geometry,
            Instant::ZERO,
        ) {
            Ok(g) => Leg::ALL.map(|l| g.home(l)),
            // A loaded configuration is validated; one built in code may not be, and
            // then the core's defaults stand in.
            Err(_) => Leg::ALL.map(|l| {
                let o = geometry.leg(l).hip_roll_origin;
                Vector3::new(o[0], o[1].signum() * 0.075, -0.15)
            }),
        };
        Controller {
            stand,
            fall: FallDetector::new(limits.fall_tilt, FALL_CONFIRM_TICKS),
            config,
            geometry,
            limits,
            active: None,
            targets: None,
            last_tick: None,
            sequence: 0,
            violations: 0,
            measured: None,
        }
    }

    /// The behaviour running.
    pub fn behaviour(&self) -> BehaviourKind {
        self.active.as_ref().map_or(BehaviourKind::Idle, |a| a.kind)
    }

    /// Commands refused by the safety check so far.
    pub fn violations(&self) -> u64 {
        self.violations
    }

    /// Whether a fall is latched.
    pub fn fallen(&self) -> bool {
        self.fall.fallen()
    }

    /// The feet the behaviour holds planted at `now`, as the tick at `now` will
    /// report them: the gait's stance set once a walk is past its blend, all four
    /// otherwise (standing, the planted-feet exercises, the crouch, a blend).
    pub fn planned_stance(&self, now: Instant) -> [bool; 4] {
        match &self.active {
            Some(Active {
                running: Running::Walk { gait, .. },
                since,
                blend,
                ..
            }) if (now - *since).secs() >= *blend => gait.stance(now),
            _ => [true; 4],
        }
    }

    fn ik(&self, feet: &[Vector3; 4]) -> Option<[Real; 12]> {
        let mut q = [0.0; 12];
        for leg in Leg::ALL {
            let a = self.geometry.leg(leg).inverse(feet[leg.index()]).ok()?;
            q[leg.index() * 3..leg.index() * 3 + 3].copy_from_slice(&a);
        }
        Some(q)
    }

    /// Checks and starts a behaviour at `now`.
    pub fn request(&mut self, behaviour: &Behaviour, now: Instant) -> Outcome {
        let stopping = matches!(behaviour, Behaviour::Stop | Behaviour::Crouch);
        if self.fall.fallen() && !stopping {
            return Outcome::Refused(Refusal::NotNow);
        }
        let running = match *behaviour {
            Behaviour::Stand => Running::Stand,
            Behaviour::Crouch => Running::Crouch,
            Behaviour::Stop => Running::Stop,
            Behaviour::Sway(e) => {
                if !(e.amplitude > 0.0 && e.amplitude <= 0.04 && (0.5..=20.0).contains(&e.period)) {
                    return Outcome::Refused(Refusal::OutOfRange);
                }
                Running::Sway(e)
            }
            Behaviour::Wiggle(e) => {
                if !(e.amplitude > 0.0 && e.amplitude <= 1.0 && (1.0..=60.0).contains(&e.period)) {
                    return Outcome::Refused(Refusal::OutOfRange);
                }
                Running::Wiggle(e)
            }
            Behaviour::Walk(w) => {
                let (kind, section) = match w.gait {
                    WireGait::Crawl => (GaitKind::Crawl, &self.config.crawl),
                    WireGait::Trot => (GaitKind::Trot, &self.config.trot),
                };
                let mut params = section.params(f64::from(w.steering));
                params.step_length = f64::from(w.speed) * params.period;
                if params.validate().is_err() || w.speed < 0.0 {
                    return Outcome::Refused(Refusal::OutOfRange);
                }
                // Already walking this gait: new speed and steering from the next cycle.
                if let Some(Active {
                    running: Running::Walk { gait, request, .. },
                    ..
                }) = &mut self.active
                    && gait.kind() == kind
                {
                    return match gait.set_params(params) {
                        Ok(()) => {
                            *request = w;
                            Outcome::Accepted
                        }
                        Err(_) => Outcome::Refused(Refusal::OutOfRange),
                    };
                }
                match Gait::new(kind, params, self.geometry, now) {
                    Ok(gait) => Running::Walk {
                        gait: Box::new(gait),
                        request: w,
                        heading: None,
                    },
                    Err(_) => return Outcome::Refused(Refusal::OutOfRange),
                }
            }
        };
        let from = self.targets.or(self.measured).unwrap_or(CROUCH);
        let mut active = Active {
            running,
            kind: behaviour.kind(),
            since: now,
            from,
            blend: 0.0,
        };
        let Some((first, _)) = self.posture(&mut active, now, true) else {
            return Outcome::Refused(Refusal::OutOfRange);
        };
        let largest = from
            .iter()
            .zip(&first)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, Real::max);
        active.blend =
            (core::f64::consts::FRAC_PI_2 * largest / self.limits.stop_joint_velocity).max(0.5);
        active.since = now;
        // The gait starts when the blend ends.
        if let Running::Walk { gait, .. } = &mut active.running
            && let Some(start) = now.checked_add(untether_core::time::Duration::from_micros(
                (active.blend * 1e6) as i64,
            ))
            && let Ok(g) = Gait::new(gait.kind(), gait.params(), self.geometry, start)
        {
            **gait = g;
        }
        self.active = Some(active);
        Outcome::Accepted
    }

    /// The behaviour's posture at `now` (past the blend), or its first posture; a
    /// walk's with the gait's sample it comes from.
    fn posture(
        &self,
        active: &mut Active,
        now: Instant,
        first: bool,
    ) -> Option<([Real; 12], Option<GaitSample>)> {
        let t = if first {
            0.0
        } else {
            ((now - active.since).secs() - active.blend).max(0.0)
        };
        let stand = self.stand;
        let q = match &mut active.running {
            Running::Stand => self.ik(&stand),
            Running::Crouch | Running::Stop => Some(CROUCH),
            Running::Sway(e) => self.ik(&exercise::sway(
                &stand,
                t,
                f64::from(e.amplitude),
                f64::from(e.period),
            )),
            Running::Wiggle(e) => self.ik(&exercise::wiggle(
                &stand,
                t,
                f64::from(e.amplitude),
                f64::from(e.period),
            )),
            Running::Walk { gait, .. } => {
                let at = if first { gait.start() } else { now };
                return gait.joint_targets(at).ok().map(|(q, s)| (q, Some(s)));
            }
        };
        q.map(|q| (q, None))
    }

    fn gains(&self, kind: BehaviourKind) -> PdGains {
        let g = &self.config.gains;
        match kind {
            BehaviourKind::Walk => g.walk.wire(),
            BehaviourKind::Crouch | BehaviourKind::Stop => g.crouch.wire(),
            _ => g.stand.wire(),
        }
    }

    /// Decides the tick at `now` given the newest robot state. `None` until a
    /// behaviour has been requested: the robot then holds its own posture.
    pub fn tick(&mut self, now: Instant, state: &State) -> Option<TickReport> {
        self.measured = Some(state.joint_angles.map(f64::from));
        let fell_now = !self.fall.fallen() && self.fall.update(state.orientation);
        if fell_now
            && !matches!(
                self.behaviour(),
                BehaviourKind::Stop | BehaviourKind::Crouch
            )
        {
            self.request(&Behaviour::Stop, now);
        }
        let mut active = self.active.take()?;
        let elapsed = (now - active.since).secs();
        let dt = self.last_tick.map(|t| (now - t).secs());
        self.last_tick = Some(now);
        let mut sample = None;
        let targets = if elapsed < active.blend {
            let first = self.posture(&mut active, now, true);
            first.map(|(to, _)| {
                let s = smooth(elapsed / active.blend);
                std::array::from_fn(|i| active.from[i] + (to[i] - active.from[i]) * s)
            })
        } else {
            if let Running::Walk {
                gait,
                request,
                heading,
            } = &mut active.running
            {
                hold_heading(gait, request, heading, state, dt.unwrap_or(0.0));
            }
            let posture = self.posture(&mut active, now, false);
            sample = match (&posture, &mut active.running) {
                (Some((_, walked)), _) => *walked,
                // No joint targets: the stance set is still the gait's.
                (None, Running::Walk { gait, .. }) => Some(gait.sample(now)),
                (None, _) => None,
            };
            posture.map(|(q, _)| q)
        };
        let kind = active.kind;
        self.active = Some(active);
        let mut violation = None;
        let chosen = match targets {
            Some(q) => {
                let previous = self.targets.as_ref().zip(dt);
                match check_targets(&self.geometry, &self.limits, &q, previous) {
                    Ok(()) => q,
                    Err(v) => {
                        violation = Some(Rejected::Safety(v));
                        self.targets.unwrap_or(q)
                    }
                }
            }
            None => {
                violation = Some(Rejected::NoPosture);
                self.targets.or(self.measured).unwrap_or(CROUCH)
            }
        };
        if violation.is_some() {
            self.violations += 1;
            if !matches!(kind, BehaviourKind::Stop) {
                self.targets = Some(chosen);
                self.request(&Behaviour::Stop, now);
            }
        }
        self.targets = Some(chosen);
        self.sequence = self.sequence.wrapping_add(1);
        let behaviour = self.behaviour();
        Some(TickReport {
            command: Command {
                sequence: self.sequence,
                sent_at: now.micros(),
                targets: chosen.map(|v| v as f32),
                gains: [self.gains(behaviour); 12],
            },
            behaviour,
            gait: sample,
            rejected: violation,
            fallen: self.fall.fallen(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use untether_core::protocol::{Faults, golden};
    use untether_core::safety::joint_distance;

    fn state() -> State {
        match golden::EXAMPLES[2].message {
            Message::State(mut s) => {
                s.faults = Faults::NONE;
                s
            }
            _ => unreachable!(),
        }
    }
    use untether_core::protocol::Message;

    fn at(ms: u64) -> Instant {
        Instant::from_millis(ms)
    }

    fn walk(steering: f32, speed: f32) -> Behaviour {
        Behaviour::Walk(Walk {
            gait: WireGait::Crawl,
            speed,
            steering,
        })
    }

    #[test]
    fn idle_until_asked_then_each_behaviour_switches_at_once_and_stop_reaches_the_crouch() {
        let mut c = Controller::new(Config::default());
        let s = state();
        assert!(c.tick(at(0), &s).is_none());
        let behaviours = [
            Behaviour::Stand,
            walk(0.0, 0.033),
            Behaviour::Sway(Exercise {
                amplitude: 0.03,
                period: 2.0,
            }),
            Behaviour::Wiggle(Exercise {
                amplitude: 1.0,
                period: 6.0,
            }),
            Behaviour::Crouch,
        ];
        let mut t = 10;
        for b in behaviours {
            assert_eq!(c.request(&b, at(t)), Outcome::Accepted);
            let report = c.tick(at(t), &s).unwrap();
            assert_eq!(report.behaviour, b.kind(), "switched on the next tick");
            for _ in 0..300 {
                t += 10;
                let r = c.tick(at(t), &s).unwrap();
                assert_eq!(r.rejected, None, "{b:?}");
            }
            // And stop from there.
            assert_eq!(c.request(&Behaviour::Stop, at(t)), Outcome::Accepted);
            let mut last = [0.0; 12];
            for _ in 0..400 {
                t += 10;
                last = c.tick(at(t), &s).unwrap().command.targets.map(f64::from);
            }
            assert!(
                joint_distance(&last, &CROUCH) < 1e-5,
                "{b:?} did not end crouched"
            );
            t += 10;
        }
    }

    #[test]
    fn out_of_range_requests_are_refused_and_nothing_changes() {
        let mut c = Controller::new(Config::default());
        assert_eq!(
            c.request(&walk(1.5, 0.03), at(0)),
            Outcome::Refused(Refusal::OutOfRange)
        );
        assert_eq!(
            c.request(&walk(0.0, 1.0), at(0)),
            Outcome::Refused(Refusal::OutOfRange)
        );
        assert_eq!(
            c.request(&walk(0.0, -0.01), at(0)),
            Outcome::Refused(Refusal::OutOfRange)
        );
        let sway = Behaviour::Sway(Exercise {
            amplitude: 0.2,
            period: 2.0,
        });
        assert_eq!(
            c.request(&sway, at(0)),
            Outcome::Refused(Refusal::OutOfRange)
        );
        assert_eq!(c.behaviour(), BehaviourKind::Idle);
    }

    #[test]
    fn a_fall_stops_the_robot_and_only_stop_or_crouch_is_taken() {
        let mut c = Controller::new(Config::default());
        let mut s = state();
        c.request(&walk(0.0, 0.033), at(0));
        c.tick(at(0), &s).unwrap();
        // On its side: 90° roll.
        let h = std::f32::consts::FRAC_PI_4;
        s.orientation = [h.cos(), h.sin(), 0.0, 0.0];
        let mut fallen = false;
        for k in 1..=10 {
            fallen = c.tick(at(10 * k), &s).unwrap().fallen;
        }
        assert!(fallen);
        assert_eq!(c.behaviour(), BehaviourKind::Stop);
        assert_eq!(
            c.request(&Behaviour::Stand, at(200)),
            Outcome::Refused(Refusal::NotNow)
        );
        assert_eq!(c.request(&Behaviour::Crouch, at(200)), Outcome::Accepted);
    }
}
