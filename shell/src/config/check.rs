//! The configuration's checks: each value in its range, and values that hold
//! together (the robot can do what the configuration asks of it).

use untether_core::Vector3;
use untether_core::gait::{Gait as UntetherGait, GaitField, GaitKind, GaitParams, exercise};
use untether_core::kinematics::{LITTLEDOG, Leg};
use untether_core::time::Instant;

use super::{Config, ConfigError, Odometry};

impl Config {
    /// Every value in its range, then [`Config::consistent`].
    pub(super) fn validate(&self, origin: &str) -> Result<(), ConfigError> {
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
            // A configured walk goes forward (only a navigation steps back).
            range(&format!("{name}.step_length"), gait.step_length, 0.0, 0.12)?;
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
        range("camera.line_band", self.camera.line_band, 0.1, 0.9)?;
        range("map.cell", self.map.cell, 0.005, 0.1)?;
        range("map.range", self.map.range, 0.3, 5.0)?;
        range("map.fade_s", self.map.fade_s, 1.0, 3600.0)?;
        range("map.chroma", self.map.chroma, 0.01, 0.5)?;
        range("map.record_hz", self.map.record_hz, 0.0, 10.0)?;
        if let Some([[x0, y0], [x1, y1]]) = self.map.area {
            for (key, v) in [
                ("map.area x0", x0),
                ("map.area y0", y0),
                ("map.area x1", x1),
                ("map.area y1", y1),
            ] {
                range(key, v, -1000.0, 1000.0)?;
            }
            range(
                "map.area x1 - x0",
                x1 - x0,
                self.map.cell,
                4096.0 * self.map.cell,
            )?;
            range(
                "map.area y1 - y0",
                y1 - y0,
                self.map.cell,
                4096.0 * self.map.cell,
            )?;
            range("map.area: the start's x inside", 0.0, x0, x1)?;
            range("map.area: the start's y inside", 0.0, y0, y1)?;
        }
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
pub(super) fn gait_peak_speed(kind: GaitKind, params: GaitParams) -> f64 {
    let Ok(mut gait) = UntetherGait::new(kind, params, LITTLEDOG, Instant::ZERO) else {
        return 0.0;
    };
    peak_speed(params.period, |t| {
        let at = Instant::from_micros(((params.period + t) * 1e6) as i64 as u64);
        gait.joint_targets(at).ok().map(|(q, _)| q)
    })
}
