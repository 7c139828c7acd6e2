//! A scenario's ranges: every value checked, every problem reported under its key.

use super::{Problem, Scenario};

/// Collects range problems, each under its dotted key.
struct Checker {
    problems: Vec<(String, String)>,
}

impl Checker {
    fn finite(&mut self, key: &str, values: &[f64]) -> bool {
        if values.iter().all(|v| v.is_finite()) {
            true
        } else {
            self.problems
                .push((key.into(), format!("must be finite, got {values:?}")));
            false
        }
    }

    fn at_least(&mut self, key: &str, value: f64, min: f64) {
        if self.finite(key, &[value]) && value < min {
            self.problems
                .push((key.into(), format!("must be ≥ {min}, got {value}")));
        }
    }

    fn above(&mut self, key: &str, value: f64, min: f64) {
        if self.finite(key, &[value]) && value <= min {
            self.problems
                .push((key.into(), format!("must be > {min}, got {value}")));
        }
    }

    fn probability(&mut self, key: &str, value: f64) {
        if self.finite(key, &[value]) && !(0.0..=1.0).contains(&value) {
            self.problems
                .push((key.into(), format!("must be in [0, 1], got {value}")));
        }
    }

    fn positive_all(&mut self, key: &str, values: &[f64]) {
        if self.finite(key, values) && values.iter().any(|v| *v <= 0.0) {
            self.problems.push((
                key.into(),
                format!("every entry must be > 0, got {values:?}"),
            ));
        }
    }
}

impl Checker {
    fn within(&mut self, key: &str, value: f64, low: f64, high: f64) {
        if self.finite(key, &[value]) && !(low..=high).contains(&value) {
            self.problems.push((
                key.into(),
                format!("must be in [{low}, {high}], got {value}"),
            ));
        }
    }

    fn camera(&mut self, cam: &super::CameraSpec) {
        for (key, v) in [("camera.width", cam.width), ("camera.height", cam.height)] {
            if !(16..=4096).contains(&v) {
                self.problems
                    .push((key.into(), format!("must be in [16, 4096] pixels, got {v}")));
            }
        }
        self.within("camera.fps", cam.fps, 0.1, 120.0);
        self.above("camera.fx", cam.fx, 0.0);
        self.above("camera.fy", cam.fy, 0.0);
        self.within("camera.cx", cam.cx, 0.0, f64::from(cam.width));
        self.within("camera.cy", cam.cy, 0.0, f64::from(cam.height));
        if self.finite("camera.distortion", &cam.distortion) && cam.fx > 0.0 && cam.fy > 0.0 {
            // The model must map the image one to one: the radial factor times r
            // increases out to the image's farthest corner.
            let corner_x = (f64::from(cam.width) - cam.cx).max(cam.cx) / cam.fx;
            let corner_y = (f64::from(cam.height) - cam.cy).max(cam.cy) / cam.fy;
            let reach = 1.5 * corner_x.hypot(corner_y);
            let [k1, k2, _, _, k3] = cam.distortion;
            let folds = (1..=200).any(|i| {
                let r = reach * f64::from(i) / 200.0;
                let r2 = r * r;
                // d/dr of r·(1 + k1 r² + k2 r⁴ + k3 r⁶)
                1.0 + 3.0 * k1 * r2 + 5.0 * k2 * r2 * r2 + 7.0 * k3 * r2 * r2 * r2 <= 0.0
            });
            if folds {
                self.problems.push((
                    "camera.distortion".into(),
                    format!(
                        "folds the image over itself within its field of view: {:?}",
                        cam.distortion
                    ),
                ));
            }
        }
        self.finite("camera.mount_xyz", &cam.mount_xyz);
        self.finite("camera.mount_rpy", &cam.mount_rpy);
        self.within("camera.latency_ms", cam.latency_ms, 0.0, 1000.0);
        self.within("camera.jitter_ms", cam.jitter_ms, 0.0, 100.0);
        self.within("camera.device_offset_ms", cam.device_offset_ms, -1e9, 1e9);
        self.probability("camera.stale_probability", cam.stale_probability);
        self.within("camera.stale_max_ms", cam.stale_max_ms, 0.0, 1000.0);
        self.probability("camera.drop_probability", cam.drop_probability);
        self.within("camera.noise_sigma", cam.noise_sigma, 0.0, 64.0);
        self.within(
            "camera.brightness_variation",
            cam.brightness_variation,
            0.0,
            0.9,
        );
        self.within(
            "camera.white_balance_variation",
            cam.white_balance_variation,
            0.0,
            0.5,
        );
    }
}

impl Scenario {
    /// Every value outside its range.
    pub fn validate(&self) -> Result<(), Vec<Problem>> {
        let mut c = Checker {
            problems: Vec::new(),
        };
        c.at_least("ground.friction", self.ground.friction, 0.0);
        if let Some(g) = &self.goal {
            let [[x0, y0], [x1, y1]] = g.area;
            if c.finite("goal.area", &[x0, y0, x1, y1]) && !(x0 < x1 && y0 < y1) {
                c.problems.push((
                    "goal.area".into(),
                    format!(
                        "must be [[x0, y0], [x1, y1]] with x0 < x1 and y0 < y1, got {:?}",
                        g.area
                    ),
                ));
            }
            c.above("goal.tolerance", g.tolerance, 0.0);
            let inside = |p: [f64; 2]| p[0] >= x0 && p[0] <= x1 && p[1] >= y0 && p[1] <= y1;
            if c.finite("goal.position", &g.position) && !inside(g.position) {
                c.problems.push((
                    "goal.position".into(),
                    format!("must lie in goal.area {:?}, got {:?}", g.area, g.position),
                ));
            }
            if !inside(self.robot.start) {
                c.problems.push((
                    "robot.start".into(),
                    format!(
                        "must lie in goal.area {:?}, got {:?}",
                        g.area, self.robot.start
                    ),
                ));
            }
        }
        for (i, p) in self.patch.iter().enumerate() {
            c.finite(&format!("patch[{i}].center"), &p.center);
            c.positive_all(&format!("patch[{i}].size"), &p.size);
            c.finite(&format!("patch[{i}].yaw"), &[p.yaw]);
        }
        for (i, l) in self.line.iter().enumerate() {
            if l.points.len() < 2 {
                c.problems.push((
                    format!("line[{i}].points"),
                    format!("needs at least 2 points, got {}", l.points.len()),
                ));
            }
            for p in &l.points {
                c.finite(&format!("line[{i}].points"), p);
            }
            c.above(&format!("line[{i}].width"), l.width, 0.0);
        }
        c.within("ground.texture", self.ground.texture, 0.0, 1.0);
        c.above("ground.texture_scale", self.ground.texture_scale, 0.0);
        for (i, l) in self.lighting.iter().enumerate() {
            c.finite(&format!("lighting[{i}].center"), &l.center);
            c.positive_all(&format!("lighting[{i}].size"), &l.size);
            c.finite(&format!("lighting[{i}].yaw"), &[l.yaw]);
            c.above(&format!("lighting[{i}].gain"), l.gain, 0.0);
            c.at_least(&format!("lighting[{i}].edge"), l.edge, 0.0);
        }
        for (i, g) in self.gate.iter().enumerate() {
            c.finite(&format!("gate[{i}].a"), &g.a);
            c.finite(&format!("gate[{i}].b"), &g.b);
            if g.a == g.b {
                c.problems.push((
                    format!("gate[{i}]"),
                    "its two ends are the same point".into(),
                ));
            }
        }
        for (i, b) in self.boxes.iter().enumerate() {
            c.finite(&format!("box[{i}].center"), &b.center);
            c.positive_all(&format!("box[{i}].size"), &b.size);
            c.finite(&format!("box[{i}].yaw"), &[b.yaw]);
        }
        if let Some(board) = &self.chessboard {
            if board.inner_corners.iter().any(|&n| n < 2) {
                c.problems.push((
                    "chessboard.inner_corners".into(),
                    format!("needs at least 2 × 2, got {:?}", board.inner_corners),
                ));
            }
            c.above("chessboard.square", board.square, 0.0);
            c.finite("chessboard.position", &board.position);
            c.finite("chessboard.rpy", &board.rpy);
            let mut last = 0.0;
            for (i, w) in board.waypoint.iter().enumerate() {
                let key = format!("chessboard.waypoint[{i}]");
                c.finite(&format!("{key}.position"), &w.position);
                c.finite(&format!("{key}.rpy"), &w.rpy);
                if !(w.at_s.is_finite() && w.at_s > last) {
                    c.problems.push((
                        format!("{key}.at_s"),
                        format!("must come after {last} s (the one before), got {}", w.at_s),
                    ));
                } else {
                    last = w.at_s;
                }
            }
            if let Some(wave) = &board.wave {
                if !board.waypoint.is_empty() {
                    c.problems.push((
                        "chessboard.wave".into(),
                        "a board is waved or carried through waypoints, not both".into(),
                    ));
                }
                c.at_least("chessboard.wave.start_s", wave.start_s, 0.0);
                if wave.views == 0 {
                    c.problems
                        .push(("chessboard.wave.views".into(), "must be at least 1".into()));
                }
                c.at_least("chessboard.wave.hold_s", wave.hold_s, 0.0);
                c.above("chessboard.wave.move_s", wave.move_s, 0.0);
                for (k, v) in wave.spread.iter().enumerate() {
                    c.at_least(&format!("chessboard.wave.spread[{k}]"), *v, 0.0);
                }
                c.within("chessboard.wave.tilt", wave.tilt, 0.0, 1.2);
            }
            if board.body_id == self.mocap.robot_body_id {
                c.problems.push((
                    "chessboard.body_id".into(),
                    format!("{} is the robot's mocap.robot_body_id", board.body_id),
                ));
            }
        }
        if let Some(cam) = &self.camera {
            c.camera(cam);
        }
        c.finite("robot.start", &self.robot.start);
        c.finite("robot.yaw", &[self.robot.yaw]);
        if c.finite("robot.joint_angles", &self.robot.joint_angles) {
            let g = untether_core::kinematics::LITTLEDOG;
            for (i, q) in self.robot.joint_angles.iter().enumerate() {
                let limits = g.legs[i / 3].limits[i % 3];
                if !limits.contains(*q) {
                    c.problems.push((
                        format!("robot.joint_angles[{i}]"),
                        format!(
                            "must be in [{}, {}] rad, got {q}",
                            limits.lower, limits.upper
                        ),
                    ));
                }
            }
        }
        c.above("motors.torque_limit", self.motors.torque_limit, 0.0);
        c.at_least("motors.armature", self.motors.armature, 0.0);
        let s = &self.sensors;
        c.above(
            "sensors.encoder.resolution_deg",
            s.encoder.resolution_deg,
            0.0,
        );
        let [lo, hi] = s.encoder.backlash_deg;
        if c.finite("sensors.encoder.backlash_deg", &[lo, hi]) && !(0.0 <= lo && lo <= hi) {
            c.problems.push((
                "sensors.encoder.backlash_deg".into(),
                format!("must be [low, high] with 0 ≤ low ≤ high, got [{lo}, {hi}]"),
            ));
        }
        c.probability(
            "sensors.encoder.missed_count_rate",
            s.encoder.missed_count_rate,
        );
        c.at_least("sensors.gyro.noise", s.gyro.noise, 0.0);
        c.at_least("sensors.gyro.bias", s.gyro.bias, 0.0);
        c.at_least("sensors.gyro.random_walk", s.gyro.random_walk, 0.0);
        c.at_least("sensors.accelerometer.noise", s.accelerometer.noise, 0.0);
        c.at_least("sensors.accelerometer.bias", s.accelerometer.bias, 0.0);
        c.at_least(
            "sensors.attitude.yaw_drift_deg_per_min",
            s.attitude.yaw_drift_deg_per_min,
            0.0,
        );
        c.at_least(
            "sensors.attitude.tilt_noise_deg",
            s.attitude.tilt_noise_deg,
            0.0,
        );
        c.at_least(
            "sensors.foot_force.noise_fraction_of_weight",
            s.foot_force.noise_fraction_of_weight,
            0.0,
        );
        c.at_least(
            "sensors.foot_force.drift_n_per_min",
            s.foot_force.drift_n_per_min,
            0.0,
        );
        c.above("sensors.ir.max_range", s.ir.max_range, 0.0);
        c.at_least("sensors.ir.noise", s.ir.noise, 0.0);
        let b = &s.battery;
        c.above("sensors.battery.empty_voltage", b.empty_voltage, 0.0);
        if c.finite("sensors.battery.full_voltage", &[b.full_voltage])
            && b.full_voltage <= b.empty_voltage
        {
            c.problems.push((
                "sensors.battery.full_voltage".into(),
                format!(
                    "must be > sensors.battery.empty_voltage ({}), got {}",
                    b.empty_voltage, b.full_voltage
                ),
            ));
        }
        c.above("sensors.battery.capacity_wh", b.capacity_wh, 0.0);
        c.at_least("sensors.battery.idle_power_w", b.idle_power_w, 0.0);
        c.above("link.watchdog_ms", self.link.watchdog_ms, 0.0);
        for (name, f) in [
            ("link.to_robot", &self.link.to_robot),
            ("link.from_robot", &self.link.from_robot),
        ] {
            c.probability(&format!("{name}.loss"), f.loss);
            c.at_least(&format!("{name}.delay_ms"), f.delay_ms, 0.0);
            c.at_least(&format!("{name}.jitter_ms"), f.jitter_ms, 0.0);
            c.probability(&format!("{name}.duplicate"), f.duplicate);
            c.probability(&format!("{name}.reorder"), f.reorder);
            c.probability(&format!("{name}.corrupt"), f.corrupt);
        }
        c.above("mocap.rate_hz", self.mocap.rate_hz, 0.0);
        if self.mocap.rate_hz.is_finite() && self.mocap.rate_hz > 1000.0 {
            c.problems.push((
                "mocap.rate_hz".into(),
                format!(
                    "must be ≤ 1000 (the physics rate), got {}",
                    self.mocap.rate_hz
                ),
            ));
        }
        c.at_least("mocap.position_noise", self.mocap.position_noise, 0.0);
        c.at_least("mocap.angle_noise_deg", self.mocap.angle_noise_deg, 0.0);
        c.probability("mocap.dropout", self.mocap.dropout);
        if c.problems.is_empty() {
            Ok(())
        } else {
            Err(c
                .problems
                .into_iter()
                .map(|(key, problem)| Problem { key, problem })
                .collect())
        }
    }
}
