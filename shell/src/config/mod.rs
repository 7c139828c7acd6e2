//! The onboard computer's configuration: one TOML file, LittleDog defaults for every
//! key. docs/configuration.md lists the keys; a key this code does not know, or a
//! value outside its range, is an error that names the key and the range.

mod check;
mod sections;
#[cfg(test)]
mod tests;

use std::path::Path;

use untether_core::gait::GaitParams;
use untether_core::safety::SafetyLimits;

use sections::ConfigFile;
pub use sections::{
    Camera, Exercise, GainSet, Gains, Gait, Link, Map, Odometry, Operator, Safety,
    fused_with_backlash,
};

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
    /// Two values that each lie in range but cannot hold together: the robot could
    /// not do what the configuration asks of it (a stop slower than the speed check
    /// allows, say).
    #[error("configuration {origin}: {key} = {value} contradicts {other} = {other_value}: {why}")]
    Contradiction {
        /// The file.
        origin: String,
        /// The dotted key.
        key: String,
        /// Its value.
        value: f64,
        /// The key it contradicts.
        other: String,
        /// That key's value.
        other_value: f64,
        /// What would go wrong.
        why: String,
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
    /// The onboard camera.
    pub camera: Camera,
    /// The ground map.
    pub map: Map,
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
            camera: Camera::default(),
            map: Map::default(),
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
        let mut config = Config::parse(&text, &path.display().to_string())?;
        // The calibration files a configuration names are found beside it.
        let folder = path.parent().unwrap_or(Path::new(""));
        let camera = &mut config.camera;
        for file in [
            &mut camera.intrinsics,
            &mut camera.extrinsics,
            &mut camera.latency,
        ]
        .into_iter()
        .flatten()
        {
            if file.is_relative() {
                *file = folder.join(&*file);
            }
        }
        Ok(config)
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
            camera: file.camera,
            map: file.map,
        };
        config.validate(origin)?;
        Ok(config)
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
