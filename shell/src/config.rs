//! The onboard computer's configuration: one TOML file, LittleDog defaults for every
//! key. docs/configuration.md lists the keys; a key this code does not know, or a
//! value outside its range, is an error that names the key and the range.

use std::path::Path;

use serde::Deserialize;
use untether_core::Vector3;
use untether_core::gait::{Gait as UntetherGait, GaitField, GaitKind, GaitParams, exercise};
use untether_core::kinematics::{LITTLEDOG, Leg};
use untether_core::odometry::{ESTIMATORS, FusedParams};
use untether_core::protocol::PdGains;
use untether_core::safety::SafetyLimits;
use untether_core::time::Instant;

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
    camera: Camera,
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
    /// The address the operator port listens on: loopback (this computer only) by
    /// default; `0.0.0.0` or an interface's address for a console elsewhere. The
    /// operator link is not authenticated yet: anyone who reaches the port can
    /// command the robot.
    pub address: std::net::IpAddr,
}

impl Default for Operator {
    fn default() -> Self {
        Operator {
            port: 7800,
            address: std::net::IpAddr::from([127, 0, 0, 1]),
        }
    }
}

/// `[camera]`: the onboard camera (docs/calibration.md): where its frames come
/// from, its three calibrations' files, and how often a frame is recorded.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Camera {
    /// The frame source (`tcp:HOST:PORT`, `v4l2:N`, `/dev/videoN`, a folder, a
    /// video file; `--camera` overrides); none: no camera.
    pub source: Option<String>,
    /// The intrinsic calibration (`untether calibrate intrinsics`).
    pub intrinsics: Option<std::path::PathBuf>,
    /// The extrinsic calibration (`untether calibrate extrinsics`).
    pub extrinsics: Option<std::path::PathBuf>,
    /// The latency calibration (`untether calibrate latency`); without it frames
    /// are taken for exposed when they arrive.
    pub latency: Option<std::path::PathBuf>,
    /// Frames recorded a second (`/camera/image`); 0 records none (every frame's
    /// pairing is still recorded).
    pub record_hz: f64,
    /// The recorded images' JPEG quality, 1–100.
    pub jpeg_quality: f64,
}

impl Default for Camera {
    fn default() -> Self {
        Camera {
            source: None,
            intrinsics: None,
            extrinsics: None,
            latency: None,
            record_hz: 1.0,
            jpeg_quality: 80.0,
        }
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
    /// The onboard camera.
    pub camera: Camera,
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
            camera: file.camera,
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
        range("camera.record_hz", self.camera.record_hz, 0.0, 60.0)?;
        range("camera.jpeg_quality", self.camera.jpeg_quality, 1.0, 100.0)?;
        if self.camera.jpeg_quality.fract() != 0.0 {
            return Err(ConfigError::OutOfRange {
                origin: origin.into(),
                key: "camera.jpeg_quality (a whole number)".into(),
                low: 1.0,
                high: 100.0,
                value: self.camera.jpeg_quality,
            });
        }
        self.consistent(origin)?;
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

    /// Values that lie in range but contradict each other: the stop must pass the
    /// speed check it is held to, and so must every behaviour at its configured
    /// parameters (a configuration under which the robot cannot walk or stop is
    /// refused at load, not discovered on the robot).
    fn consistent(&self, origin: &str) -> Result<(), ConfigError> {
        let max = self.safety.max_joint_velocity;
        let contradiction = |key: &str, value: f64, why: String| ConfigError::Contradiction {
            origin: origin.into(),
            key: key.into(),
            value,
            other: "safety.max_joint_velocity".into(),
            other_value: max,
            why,
        };
        if self.safety.stop_joint_velocity > max {
            return Err(contradiction(
                "safety.stop_joint_velocity",
                self.safety.stop_joint_velocity,
                "a stop moves joints at stop_joint_velocity, which the speed check would refuse every tick".into(),
            ));
        }
        for (name, gait, kind) in [
            ("crawl", &self.crawl, GaitKind::Crawl),
            ("trot", &self.trot, GaitKind::Trot),
        ] {
            let peak = gait_peak_speed(kind, gait.params(0.0));
            if peak > max {
                return Err(contradiction(
                    &format!("{name}.period"),
                    gait.period,
                    format!("the {name} at its configured step moves a joint at {peak:.2} rad/s"),
                ));
            }
        }
        let stand = Leg::ALL.map(|l| {
            UntetherGait::new(
                GaitKind::Crawl,
                self.crawl.params(0.0),
                LITTLEDOG,
                Instant::ZERO,
            )
            .map_or(Vector3::zeros(), |g| g.home(l))
        });
        for (name, e, feet) in [
            ("sway", &self.sway, exercise::sway as Exercising),
            ("wiggle", &self.wiggle, exercise::wiggle as Exercising),
        ] {
            let peak = peak_speed(e.period, |t| {
                let feet = feet(&stand, t, e.amplitude, e.period);
                joints(&feet)
            });
            if peak > max {
                return Err(contradiction(
                    &format!("{name}.period"),
                    e.period,
                    format!(
                        "the {name} at its configured amplitude moves a joint at {peak:.2} rad/s"
                    ),
                ));
            }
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

/// An exercise's feet at `t`: [`exercise::sway`], [`exercise::wiggle`].
type Exercising = fn(&[Vector3; 4], f64, f64, f64) -> [Vector3; 4];

/// LittleDog's joint angles for body-frame feet, if every foot is reachable.
fn joints(feet: &[Vector3; 4]) -> Option<[f64; 12]> {
    let mut q = [0.0; 12];
    for leg in Leg::ALL {
        let a = LITTLEDOG.leg(leg).inverse(feet[leg.index()]).ok()?;
        q[leg.index() * 3..leg.index() * 3 + 3].copy_from_slice(&a);
    }
    Some(q)
}

/// The fastest any joint moves over one `period` of `posture`, sampled at the
/// control rate (as the speed check sees it), rad/s; an unreachable posture counts
/// as no motion (the behaviour's own check refuses it).
fn peak_speed(period: f64, mut posture: impl FnMut(f64) -> Option<[f64; 12]>) -> f64 {
    const DT: f64 = 0.01;
    let mut peak: f64 = 0.0;
    let mut previous = posture(0.0);
    for k in 1..=(period / DT).ceil() as usize {
        let now = posture(k as f64 * DT);
        if let (Some(a), Some(b)) = (previous, now) {
            for (x, y) in a.iter().zip(&b) {
                peak = peak.max((y - x).abs() / DT);
            }
        }
        previous = now;
    }
    peak
}

/// The fastest a joint moves over a gait's second cycle (past its start).
fn gait_peak_speed(kind: GaitKind, params: GaitParams) -> f64 {
    let Ok(mut gait) = UntetherGait::new(kind, params, LITTLEDOG, Instant::ZERO) else {
        return 0.0;
    };
    peak_speed(params.period, |t| {
        let at = Instant::from_micros(((params.period + t) * 1e6) as i64 as u64);
        gait.joint_targets(at).ok().map(|(q, _)| q)
    })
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
    fn values_that_contradict_each_other_are_refused_naming_both_keys() {
        let e = refusal("[safety]\nmax_joint_velocity = 0.1\nstop_joint_velocity = 10\n");
        assert!(
            e.starts_with("configuration t.toml: safety.stop_joint_velocity = 10 contradicts safety.max_joint_velocity = 0.1"),
            "{e}"
        );
        // A speed limit the configured walk cannot keep.
        let e = refusal("[safety]\nmax_joint_velocity = 1\nstop_joint_velocity = 1\n");
        assert!(
            e.contains("crawl.period = ")
                && e.contains("contradicts safety.max_joint_velocity = 1"),
            "{e}"
        );
        // The defaults hold together, with room.
        let c = Config::default();
        let crawl = gait_peak_speed(GaitKind::Crawl, c.crawl.params(0.0));
        let trot = gait_peak_speed(GaitKind::Trot, c.trot.params(0.0));
        assert!(
            crawl > 0.5 && crawl < c.safety.max_joint_velocity,
            "{crawl}"
        );
        assert!(trot > 0.5 && trot < c.safety.max_joint_velocity, "{trot}");
    }

    #[test]
    fn the_operator_port_listens_on_loopback_unless_told_otherwise() {
        assert!(Config::default().operator.address.is_loopback());
        let c = Config::parse("[operator]\naddress = \"0.0.0.0\"\n", "t.toml").unwrap();
        assert_eq!(c.operator.address.to_string(), "0.0.0.0");
        let e = refusal("[operator]\naddress = \"robot.local\"\n");
        assert!(e.contains("address"), "{e}");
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
