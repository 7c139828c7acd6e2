//! Behaviour sequences from the command line: `untether run --behaviour stand,for=2
//! --behaviour walk,gait=crawl,steps=40 --behaviour stop`.
//!
//! Each item is a behaviour name, then `key=value` pairs: `for=SECONDS` or
//! `steps=N` (walk, line-follow: gait cycles) end it and start the next; an item without either
//! runs until an operator switches or the run ends. Parameters: walk `gait`
//! (crawl|trot), `speed` (m/s), `steer` ([-1, 1]); line-follow `gait`, `speed`
//! (its steering is the line's); navigate `x`, `y` (the goal, m, in the estimate's
//! world: the start at the origin facing +x) and `pose` (odometry, the default, or
//! mocap); sway and wiggle `amplitude`, `period`. Omitted parameters come from the
//! configuration.

use std::time::Duration;

use untether_core::protocol::{Behaviour, Exercise, Gait, Goal, PoseSource, Walk};
use untether_core::time::Instant;

use crate::config::Config;

/// The longest a plan item or a run may last, s (a year: any longer is a typo, and
/// times beyond it overflow the clocks' microsecond counts).
pub const MAX_SECONDS: f64 = 365.0 * 86_400.0;

/// When an item ends.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Until {
    /// Until something else switches.
    Switched,
    /// After this long.
    Elapsed(Duration),
    /// After this many gait cycles (walk only).
    Steps(u64),
}

/// One item of a plan.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanStep {
    /// The behaviour.
    pub behaviour: Behaviour,
    /// When it ends.
    pub until: Until,
}

/// What a plan asks for at a tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Next {
    /// Nothing new: the running item goes on.
    Hold,
    /// Start this behaviour (the first item, or the next once one ended).
    Start(Behaviour),
    /// The last item was timed and has ended: the run is over.
    Done,
}

/// A plan being run: which item runs, since when, and the gait cycles it completed.
#[derive(Clone, Debug)]
pub struct Sequence<'a> {
    steps: &'a [PlanStep],
    step: usize,
    started: Option<(Instant, u64)>,
}

impl<'a> Sequence<'a> {
    /// The plan `steps`, not started.
    pub fn new(steps: &'a [PlanStep]) -> Self {
        Sequence {
            steps,
            step: 0,
            started: None,
        }
    }

    /// What to do at `now` (the controller's clock).
    pub fn advance(&mut self, now: Instant) -> Next {
        let Some(current) = self.steps.get(self.step) else {
            return Next::Hold;
        };
        let ended = match (self.started, current.until) {
            (None, _) | (Some(_), Until::Switched) => false,
            (Some((at, _)), Until::Elapsed(d)) => (now - at).secs() >= d.as_secs_f64(),
            (Some((_, cycles)), Until::Steps(n)) => cycles >= n,
        };
        if self.started.is_some() && !ended {
            return Next::Hold;
        }
        if ended {
            self.step += 1;
        }
        match self.steps.get(self.step) {
            Some(item) => {
                self.started = Some((now, 0));
                Next::Start(item.behaviour)
            }
            None if current.until != Until::Switched => Next::Done,
            None => Next::Hold,
        }
    }

    /// An operator chose a behaviour: the plan ends, and the run goes on.
    pub fn abandon(&mut self) {
        self.step = self.steps.len();
    }

    /// The running item's gait has completed `cycles` cycles.
    pub fn walked(&mut self, cycles: u64) {
        if let Some((_, done)) = &mut self.started {
            *done = cycles;
        }
    }
}

/// What is wrong with a behaviour item; every message names the part at fault.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// A part after the name is not `key=value`.
    #[error("{item:?}: expected key=value, got {part:?}")]
    NotKeyValue {
        /// The whole item.
        item: String,
        /// The part.
        part: String,
    },
    /// A key the item's behaviour does not take.
    #[error("{item:?}: unknown key {key:?}")]
    UnknownKey {
        /// The whole item.
        item: String,
        /// The key.
        key: String,
    },
    /// A value that is not what its key takes.
    #[error("{item:?}: {key} must be {expected}, got {value:?}")]
    BadValue {
        /// The whole item.
        item: String,
        /// The key.
        key: &'static str,
        /// What it takes.
        expected: &'static str,
        /// What was there.
        value: String,
    },
    /// `steps=` on a behaviour that has no gait cycles.
    #[error("{item:?}: steps= is for walk and line-follow only")]
    StepsNotWalking {
        /// The whole item.
        item: String,
    },
    /// A behaviour name that is not one of them.
    #[error("{item:?}: unknown behaviour {name:?} (stand, walk, sway, wiggle, crouch, stop)")]
    UnknownBehaviour {
        /// The whole item, or the name alone.
        item: String,
        /// The name.
        name: String,
    },
}

/// Parses one `--behaviour` argument; the error names the bad part.
pub fn parse_step(text: &str, config: &Config) -> Result<PlanStep, PlanError> {
    let mut parts = text.split(',');
    let name = parts.next().unwrap_or_default().trim();
    let mut until = Until::Switched;
    let mut gait = Gait::Crawl;
    let (mut speed, mut steer, mut amplitude, mut period) = (None, 0.0f32, None, None);
    let (mut x, mut y, mut pose) = (None, None, PoseSource::Odometry);
    let bad = |key: &'static str, expected: &'static str, value: &str| PlanError::BadValue {
        item: text.into(),
        key,
        expected,
        value: value.into(),
    };
    for part in parts {
        let (key, value) = part.split_once('=').ok_or_else(|| PlanError::NotKeyValue {
            item: text.into(),
            part: part.into(),
        })?;
        let number = |key: &'static str| {
            value
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| bad(key, "a number", value))
        };
        match key {
            "for" => {
                let s = number("for")?;
                let elapsed = Duration::try_from_secs_f64(s)
                    .ok()
                    .filter(|_| s > 0.0 && s <= MAX_SECONDS)
                    .ok_or_else(|| bad("for", "more than 0 s and at most a year", value))?;
                until = Until::Elapsed(elapsed);
            }
            "steps" => {
                let n = value
                    .parse::<u64>()
                    .map_err(|_| bad("steps", "a whole number", value))?;
                until = Until::Steps(n);
            }
            "gait" => {
                gait = match value {
                    "crawl" => Gait::Crawl,
                    "trot" => Gait::Trot,
                    _ => return Err(bad("gait", "crawl or trot", value)),
                }
            }
            "speed" => speed = Some(number("speed")? as f32),
            "steer" => steer = number("steer")? as f32,
            "amplitude" => amplitude = Some(number("amplitude")? as f32),
            "period" => period = Some(number("period")? as f32),
            "x" => x = Some(number("x")? as f32),
            "y" => y = Some(number("y")? as f32),
            "pose" => {
                pose = match value {
                    "odometry" => PoseSource::Odometry,
                    "mocap" => PoseSource::Mocap,
                    _ => return Err(bad("pose", "odometry or mocap", value)),
                }
            }
            _ => {
                return Err(PlanError::UnknownKey {
                    item: text.into(),
                    key: key.into(),
                });
            }
        }
    }
    let parameters = Parameters {
        gait,
        speed,
        steering: steer,
        amplitude,
        period,
        goal: x.zip(y).map(|(x, y)| Goal { x, y, pose }),
    };
    if name == "navigate" && parameters.goal.is_none() {
        return Err(PlanError::BadValue {
            item: text.into(),
            key: "x, y",
            expected: "both given: the goal, m",
            value: String::new(),
        });
    }
    let behaviour = behaviour(name, &parameters, config).map_err(|e| match e {
        PlanError::UnknownBehaviour { name, .. } => PlanError::UnknownBehaviour {
            item: text.into(),
            name,
        },
        other => other,
    })?;
    if matches!(until, Until::Steps(_))
        && !matches!(behaviour, Behaviour::Walk(_) | Behaviour::LineFollow(_))
    {
        return Err(PlanError::StepsNotWalking { item: text.into() });
    }
    Ok(PlanStep { behaviour, until })
}

/// A behaviour's parameters as a person gives them: any may be left out.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Parameters {
    /// Walk: the gait.
    pub gait: Gait,
    /// Walk: forward speed, m/s (default: the gait's configured step length / period).
    pub speed: Option<f32>,
    /// Walk: steering in [-1, 1].
    pub steering: f32,
    /// Sway (m) or wiggle (scale) amplitude (default: the configuration's).
    pub amplitude: Option<f32>,
    /// Sway or wiggle period, s (default: the configuration's).
    pub period: Option<f32>,
    /// Navigate: the goal, and the pose the camera's frames are placed with.
    pub goal: Option<Goal>,
}

/// The behaviour `name` (stand, walk, line-follow, navigate, sway, wiggle, crouch, stop) with these
/// parameters, defaults from `config`.
pub fn behaviour(name: &str, p: &Parameters, config: &Config) -> Result<Behaviour, PlanError> {
    Ok(match name {
        "stand" => Behaviour::Stand,
        "navigate" => match p.goal {
            Some(goal) => Behaviour::Navigate(goal),
            None => {
                return Err(PlanError::BadValue {
                    item: name.into(),
                    key: "x, y",
                    expected: "both given: the goal, m",
                    value: String::new(),
                });
            }
        },
        "crouch" => Behaviour::Crouch,
        "stop" => Behaviour::Stop,
        "walk" | "line-follow" => {
            let section = match p.gait {
                Gait::Crawl => &config.crawl,
                Gait::Trot => &config.trot,
            };
            let default_speed = (section.step_length / section.period) as f32;
            let walk = Walk {
                gait: p.gait,
                speed: p.speed.unwrap_or(default_speed),
                steering: p.steering,
            };
            if name == "walk" {
                Behaviour::Walk(walk)
            } else {
                Behaviour::LineFollow(walk)
            }
        }
        "sway" | "wiggle" => {
            let base = if name == "sway" {
                config.sway
            } else {
                config.wiggle
            };
            let e = Exercise {
                amplitude: p.amplitude.unwrap_or(base.amplitude as f32),
                period: p.period.unwrap_or(base.period as f32),
            };
            if name == "sway" {
                Behaviour::Sway(e)
            } else {
                Behaviour::Wiggle(e)
            }
        }
        other => {
            return Err(PlanError::UnknownBehaviour {
                item: other.into(),
                name: other.into(),
            });
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Items start in order as they end (by time, by gait cycles); a timed last
    /// item ends the run, an untimed one holds; an operator's choice ends the plan.
    #[test]
    fn a_sequence_starts_each_item_as_the_one_before_ends() {
        let c = Config::default();
        let steps = [
            parse_step("stand,for=1", &c).unwrap(),
            parse_step("walk,steps=2", &c).unwrap(),
            parse_step("stand,for=0.5", &c).unwrap(),
        ];
        let at = Instant::from_millis;
        let mut plan = Sequence::new(&steps);
        assert_eq!(plan.advance(at(0)), Next::Start(Behaviour::Stand));
        assert_eq!(plan.advance(at(990)), Next::Hold);
        assert!(matches!(
            plan.advance(at(1000)),
            Next::Start(Behaviour::Walk(_))
        ));
        plan.walked(1);
        assert_eq!(plan.advance(at(9000)), Next::Hold);
        plan.walked(2);
        assert_eq!(plan.advance(at(9010)), Next::Start(Behaviour::Stand));
        assert_eq!(plan.advance(at(9500)), Next::Hold);
        assert_eq!(plan.advance(at(9510)), Next::Done);

        let open = [parse_step("stand", &c).unwrap()];
        let mut plan = Sequence::new(&open);
        assert_eq!(plan.advance(at(0)), Next::Start(Behaviour::Stand));
        assert_eq!(plan.advance(at(99_000)), Next::Hold);

        let mut plan = Sequence::new(&steps);
        plan.advance(at(0));
        plan.abandon();
        assert_eq!(plan.advance(at(5000)), Next::Hold);
    }

    #[test]
    fn items_parse_with_defaults_and_errors_name_the_part() {
        let c = Config::default();
        let walk = parse_step("walk,gait=crawl,steps=40,steer=0.3", &c).unwrap();
        assert_eq!(walk.until, Until::Steps(40));
        let Behaviour::Walk(w) = walk.behaviour else {
            panic!()
        };
        assert_eq!((w.gait, w.steering), (Gait::Crawl, 0.3));
        assert!((f64::from(w.speed) - 0.08 / 2.4).abs() < 1e-6);
        assert_eq!(
            parse_step("stand,for=2", &c).unwrap().until,
            Until::Elapsed(Duration::from_secs(2))
        );
        let refusal = |item: &str| parse_step(item, &c).unwrap_err().to_string();
        assert!(refusal("fly").contains("unknown behaviour \"fly\""));
        assert!(refusal("walk,gait=gallop").contains("gait must be crawl or trot"));
        assert!(refusal("stand,steps=3").contains("walk and line-follow only"));
        let follow = parse_step("line-follow,gait=trot,steps=20", &c).unwrap();
        assert_eq!(follow.until, Until::Steps(20));
        let Behaviour::LineFollow(w) = follow.behaviour else {
            panic!("{follow:?}")
        };
        assert_eq!(w.gait, Gait::Trot);
        assert!(refusal("walk,speed=fast").contains("speed must be a number"));
        assert!(refusal("stand,for=-1").contains("for must be more than 0 s"));
        assert!(
            refusal("stand,for=1e20").contains("at most a year"),
            "no panic"
        );
        assert!(refusal("stand,for").contains("expected key=value, got \"for\""));
        assert!(refusal("walk,colour=red").contains("unknown key \"colour\""));
        let go = parse_step("navigate,x=3,y=-0.5", &c).unwrap();
        assert_eq!(
            go.behaviour,
            Behaviour::Navigate(Goal {
                x: 3.0,
                y: -0.5,
                pose: PoseSource::Odometry
            })
        );
        assert!(refusal("navigate,x=3").contains("x, y"));
        assert!(refusal("navigate,x=3,y=0,pose=gps").contains("pose must be odometry or mocap"));
    }
}
