//! The onboard computer's configuration: one TOML file, LittleDog defaults for every
//! key. docs/configuration.md lists the keys; a key this code does not know, or a
//! value outside its range, is an error that names the key and the range.

use std::path::Path;

use serde::Deserialize;
use untether_core::gait::{GaitField, GaitParams};
use untether_core::odometry::{ESTIMATORS, FusedParams};
use untether_core::protocol::PdGains;
use untether_core::safety::SafetyLimits;

/// Why a configuration was refused.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read configuration {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// Not valid TOML, an unknown key, or a wrong type (the message names the key).
    #[error("configuration {origin}: {message}")]
    Parse {
        /// The file, or "defaults".
        origin: String,
        /// toml's message.
        message: String,
    },
    /// A value outside its range.
    #[error("configuration {origin}: {key}: must be in [{low}, {high}], got {value}")]
    OutOfRange {
        /// The file.
        origin: String,
        /// The dotted key.
        key: String,
        /// Lowest allowed.
        low: f64,
        /// Highest allowed.
        high: f64,
        /// What was there.
        value: f64,
    },
    /// A name that is not one of the allowed ones.
    #[error("configuration {origin}: {key}: {value:?} is not one of {allowed}")]
    UnknownName {
        /// The file.
        origin: String,
        /// The dotted key.
        key: String,
        /// What was there.
        value: String,
        /// The names allowed, comma-separated.
        allowed: String,
    },
}

/// PD gains as the file spells them.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gains {
    /// N·m/rad.
    pub kp: f64,
    /// N·m·s/rad.
    pub kd: f64,
}

impl Gains {
    /// As the wire carries them.
    pub fn wire(&self) -> PdGains {
        PdGains {
            kp: self.kp as f32,
            kd: self.kd as f32,
        }
    }
}

/// `[gains]`
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GainSet {
    /// While standing, swaying, wiggling.
    pub stand: Gains,
    /// While walking.
    pub walk: Gains,
    /// While crouching or stopped.
    pub crouch: Gains,
}

impl Default for GainSet {
    fn default() -> Self {
        GainSet {
            stand: Gains { kp: 20.0, kd: 0.1 },
            walk: Gains { kp: 20.0, kd: 0.1 },
            crouch: Gains { kp: 15.0, kd: 0.1 },
        }
    }
}

/// `[crawl]`, `[trot]`: gait parameters (core `GaitParams`, steering excluded);
/// each key is optional and defaults to the core's parameters for that gait.
#[derive(Clone, Debug, PartialEq)]
pub struct Gait {
    /// m per cycle.
    pub step_length: f64,
    /// m.
    pub step_height: f64,
    /// s per cycle.
    pub period: f64,
    /// m.
    pub body_height: f64,
    /// rad per cycle at steering ±1.
    pub max_turn: f64,
    /// Fraction of its quarter (crawl) or half (trot) a foot is in the air.
    pub swing_fraction: f64,
    /// m.
    pub stance_half_width: f64,
}

/// A gait table as written: any subset of the keys.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct GaitSection {
    step_length: Option<f64>,
    step_height: Option<f64>,
    period: Option<f64>,
    body_height: Option<f64>,
    max_turn: Option<f64>,
    swing_fraction: Option<f64>,
    stance_half_width: Option<f64>,
}

impl GaitSection {
    fn over(&self, base: GaitParams) -> Gait {
        let d = Gait::from_params(base);
        Gait {
            step_length: self.step_length.unwrap_or(d.step_length),
            step_height: self.step_height.unwrap_or(d.step_height),
            period: self.period.unwrap_or(d.period),
            body_height: self.body_height.unwrap_or(d.body_height),
            max_turn: self.max_turn.unwrap_or(d.max_turn),
            swing_fraction: self.swing_fraction.unwrap_or(d.swing_fraction),
            stance_half_width: self.stance_half_width.unwrap_or(d.stance_half_width),
        }
    }
}

/// An exercise table as written.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct ExerciseSection {
    amplitude: Option<f64>,
    period: Option<f64>,
}

impl ExerciseSection {
    fn over(&self, base: Exercise) -> Exercise {
        Exercise {
            amplitude: self.amplitude.unwrap_or(base.amplitude),
            period: self.period.unwrap_or(base.period),
        }
    }
}

/// The file as written: every table optional.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct ConfigFile {
    gains: GainSet,
    crawl: GaitSection,
    trot: GaitSection,
    sway: ExerciseSection,
    wiggle: ExerciseSection,
    safety: Safety,
    link: Link,
    operator: Operator,
    odometry: Odometry,
}

impl Gait {
    fn from_params(p: GaitParams) -> Gait {
        Gait {
            step_length: p.step_length,
            step_height: p.step_height,
            period: p.period,
            body_height: p.body_height,
            max_turn: p.max_turn,
            swing_fraction: p.swing_fraction,
            stance_half_width: p.stance_half_width,
        }
    }

    /// The core's parameters with this steering.
    pub fn params(&self, steering: f64) -> GaitParams {
        GaitParams {
            step_length: self.step_length,
            step_height: self.step_height,
            period: self.period,
            body_height: self.body_height,
            steering,
            max_turn: self.max_turn,
            swing_fraction: self.swing_fraction,
            stance_half_width: self.stance_half_width,
        }
    }
}

/// `[sway]`, `[wiggle]`: the planted-feet exercises.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Exercise {
    /// Sway: metres of body travel; wiggle: a scale in (0, 1].
    pub amplitude: f64,
    /// s per cycle.
    pub period: f64,
}

/// `[safety]`
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Safety {
    /// Fastest a commanded joint target may move, rad/s.
    pub max_joint_velocity: f64,
    /// Body tilt beyond which the robot has fallen, rad.
    pub fall_tilt: f64,
    /// Joint speed on the way to the crouch, rad/s.
    pub stop_joint_velocity: f64,
}

impl Default for Safety {
    fn default() -> Self {
        let d = SafetyLimits::default();
        Safety {
            max_joint_velocity: d.max_joint_velocity,
            fall_tilt: d.fall_tilt,
            stop_joint_velocity: d.stop_joint_velocity,
        }
    }
}

/// `[link]`
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Link {
    /// How long the version handshake may take, s.
    pub handshake_timeout: f64,
}

impl Default for Link {
    fn default() -> Self {
        Link {
            handshake_timeout: 5.0,
        }
    }
}

/// `[operator]`
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Operator {
    /// UDP port operator messages arrive on (0: any free port).
    pub port: u16,
}

impl Default for Operator {
    fn default() -> Self {
        Operator { port: 7800 }
    }
}

/// `[odometry]`: the live estimator's figures for this robot, and the estimators
/// recorded beside it.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Odometry {
    /// The gears' backlash, the whole dead band, degrees (LittleDog's are 1–3°).
    pub backlash_deg: f64,
    /// The estimators run on the recorder's thread and recorded beside the live
    /// fused one (of `naive`, `rolling`, `kinodynamic`, `kinodynamic_euler`).
    pub recorded: Vec<String>,
}

impl Default for Odometry {
    fn default() -> Self {
        Odometry {
            backlash_deg: 2.0,
            recorded: Vec::new(),
        }
    }
}

impl Odometry {
    /// The range `backlash_deg` must lie in, degrees (the configuration's and
    /// `untether odometry eval --backlash-deg`'s).
    pub const BACKLASH_DEG: [f64; 2] = [0.0, 10.0];

    /// The estimators `recorded` may name: all but the live fused one.
    pub const RECORDABLE: [&'static str; 4] =
        [ESTIMATORS[0], ESTIMATORS[1], ESTIMATORS[2], ESTIMATORS[3]];

    /// The fused filter's noise model with this robot's backlash.
    pub fn fused(&self) -> FusedParams {
        fused_with_backlash(self.backlash_deg)
    }

    /// The estimators `recorded` names, in [`ESTIMATORS`] order.
    pub fn recorded_names(&self) -> Vec<&'static str> {
        ESTIMATORS
            .iter()
            .copied()
            .filter(|n| self.recorded.iter().any(|r| r == n))
            .collect()
    }
}

/// The fused filter's noise model for gears of `backlash_deg` (the whole dead band).
pub fn fused_with_backlash(backlash_deg: f64) -> FusedParams {
    FusedParams {
        backlash_half_band: (backlash_deg / 2.0).to_radians(),
        ..FusedParams::LITTLEDOG
    }
}

/// The whole configuration.
#[derive(Clone, Debug, PartialEq)]
pub struct Config {
    /// PD gains per behaviour.
    pub gains: GainSet,
    /// The crawl.
    pub crawl: Gait,
    /// The trot.
    pub trot: Gait,
    /// Side-to-side sway.
    pub sway: Exercise,
    /// Body wiggle.
    pub wiggle: Exercise,
    /// Safety limits.
    pub safety: Safety,
    /// The robot link.
    pub link: Link,
    /// Operator messages.
    pub operator: Operator,
    /// The live odometry.
    pub odometry: Odometry,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            gains: GainSet::default(),
            crawl: Gait::from_params(GaitParams::CRAWL),
            trot: Gait::from_params(GaitParams::TROT),
            sway: Exercise {
                amplitude: 0.03,
                period: 2.0,
            },
            wiggle: Exercise {
                amplitude: 1.0,
                period: 6.0,
            },
            safety: Safety::default(),
            link: Link::default(),
            operator: Operator::default(),
            odometry: Odometry::default(),
        }
    }
}

impl Config {
    /// Reads and checks a configuration file.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.display().to_string(),
            source,
        })?;
        Config::parse(&text, &path.display().to_string())
    }

    /// Parses and checks configuration text.
    pub fn parse(text: &str, origin: &str) -> Result<Config, ConfigError> {
        let file: ConfigFile = toml::from_str(text).map_err(|e| ConfigError::Parse {
            origin: origin.into(),
            message: e.to_string().trim_end().into(),
        })?;
        let d = Config::default();
        let config = Config {
            gains: file.gains,
            crawl: file.crawl.over(GaitParams::CRAWL),
            trot: file.trot.over(GaitParams::TROT),
            sway: file.sway.over(d.sway),
            wiggle: file.wiggle.over(d.wiggle),
            safety: file.safety,
            link: file.link,
            operator: file.operator,
            odometry: file.odometry,
        };
        config.validate(origin)?;
        Ok(config)
    }

    fn validate(&self, origin: &str) -> Result<(), ConfigError> {
        let range = |key: &str, value: f64, low: f64, high: f64| {
            if value.is_finite() && value >= low && value <= high {
                Ok(())
            } else {
                Err(ConfigError::OutOfRange {
                    origin: origin.into(),
                    key: key.into(),
                    low,
                    high,
                    value,
                })
            }
        };
        for (name, g) in [
            ("stand", &self.gains.stand),
            ("walk", &self.gains.walk),
            ("crouch", &self.gains.crouch),
        ] {
            range(&format!("gains.{name}.kp"), g.kp, 0.0, 200.0)?;
            range(&format!("gains.{name}.kd"), g.kd, 0.0, 2.0)?;
        }
        for (name, gait) in [("crawl", &self.crawl), ("trot", &self.trot)] {
            if let Err(untether_core::gait::GaitError::OutOfRange { field }) =
                gait.params(0.0).validate()
            {
                let (key, low, high) = field.describe();
                let value = match field {
                    GaitField::StepLength => gait.step_length,
                    GaitField::StepHeight => gait.step_height,
                    GaitField::Period => gait.period,
                    GaitField::BodyHeight => gait.body_height,
                    GaitField::Steering => 0.0,
                    GaitField::MaxTurn => gait.max_turn,
                    GaitField::SwingFraction => gait.swing_fraction,
                    GaitField::StanceHalfWidth => gait.stance_half_width,
                };
                range(&format!("{name}.{key}"), value, low, high)?;
            }
        }
        range("sway.amplitude", self.sway.amplitude, 0.0, 0.04)?;
        range("sway.period", self.sway.period, 0.5, 20.0)?;
        range("wiggle.amplitude", self.wiggle.amplitude, 0.0, 1.0)?;
        range("wiggle.period", self.wiggle.period, 1.0, 60.0)?;
        range(
            "safety.max_joint_velocity",
            self.safety.max_joint_velocity,
            0.1,
            50.0,
        )?;
        range("safety.fall_tilt", self.safety.fall_tilt, 0.1, 1.5)?;
        range(
            "safety.stop_joint_velocity",
            self.safety.stop_joint_velocity,
            0.1,
            10.0,
        )?;
        range(
            "link.handshake_timeout",
            self.link.handshake_timeout,
            0.1,
            600.0,
        )?;
        let [low, high] = Odometry::BACKLASH_DEG;
        range(
            "odometry.backlash_deg",
            self.odometry.backlash_deg,
            low,
            high,
        )?;
        let recordable = Odometry::RECORDABLE;
        if let Some(name) = self
            .odometry
            .recorded
            .iter()
            .find(|n| !recordable.contains(&n.as_str()))
        {
            return Err(ConfigError::UnknownName {
                origin: origin.into(),
                key: "odometry.recorded".into(),
                value: name.clone(),
                allowed: recordable.join(", "),
            });
        }
        Ok(())
    }

    /// The safety limits as the core takes them.
    pub fn safety_limits(&self) -> SafetyLimits {
        SafetyLimits {
            max_joint_velocity: self.safety.max_joint_velocity,
            fall_tilt: self.safety.fall_tilt,
            stop_joint_velocity: self.safety.stop_joint_velocity,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Why `text` is refused, as the error prints.
    fn refusal(text: &str) -> String {
        Config::parse(text, "t.toml").unwrap_err().to_string()
    }

    #[test]
    fn empty_is_default_and_bad_values_name_key_and_range() {
        assert_eq!(Config::parse("", "empty").unwrap(), Config::default());
        let trot = Config::parse("[trot]\nperiod = 0.6\n", "t.toml").unwrap();
        assert_eq!(trot.trot.step_length, GaitParams::TROT.step_length);
        assert_eq!(trot.trot.period, 0.6);
        let e = refusal("[crawl]\nstep_length = 0.2\n");
        assert_eq!(
            e,
            "configuration t.toml: crawl.step_length: must be in [0, 0.12], got 0.2"
        );
        let e = refusal("[gains.walk]\nkp = -1\nkd = 0.1\n");
        assert!(
            e.contains("gains.walk.kp: must be in [0, 200], got -1"),
            "{e}"
        );
        let e = refusal("[safety]\nfal_tilt = 1\n");
        assert!(e.contains("fal_tilt"), "{e}");
    }

    #[test]
    fn the_robots_backlash_reaches_the_live_fused_filter() {
        let config = Config::parse("[odometry]\nbacklash_deg = 3\n", "t.toml").unwrap();
        let half_band = config.odometry.fused().backlash_half_band;
        assert!(
            (half_band - 1.5f64.to_radians()).abs() < 1e-12,
            "{half_band}"
        );
        assert_eq!(Config::default().odometry.fused(), FusedParams::LITTLEDOG);
        let e = refusal("[odometry]\nbacklash_deg = 12\n");
        assert!(
            e.contains("odometry.backlash_deg: must be in [0, 10], got 12"),
            "{e}"
        );
    }

    #[test]
    fn the_recorded_estimators_are_named_and_checked() {
        let config = Config::parse(
            "[odometry]\nrecorded = [\"rolling\", \"naive\"]\n",
            "t.toml",
        )
        .unwrap();
        assert_eq!(config.odometry.recorded_names(), ["naive", "rolling"]);
        assert!(Config::default().odometry.recorded_names().is_empty());
        let e = refusal("[odometry]\nrecorded = [\"fused\"]\n");
        assert!(
            e.contains("odometry.recorded: \"fused\" is not one of naive, rolling, kinodynamic, kinodynamic_euler"),
            "{e}"
        );
    }
}
