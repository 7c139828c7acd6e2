//! The robot's sensors and their error models, as scenario `[sensors]` sets them.
//!
//! Every reading is made from the physics' truth and then corrupted the way the real
//! robot's sensors are: motor-side encoders (quantised, behind gear backlash, with
//! rare missed counts), a gyro (the body's mean rate over each sample period) with
//! noise, bias and bias random walk, an accelerometer with noise and bias, an
//! on-robot attitude filter whose yaw drifts, single-axis foot force sensors along
//! the lower legs that are noisy and drift, an IR range finder, and a battery that
//! runs down with use. Each model draws from its own seeded stream.

use nalgebra as na;

use crate::physics::{GRAVITY, Physics};
use crate::rng::Rng;
use crate::scenario::Sensors;

/// One 100 Hz set of readings, in the units of the wire's `State`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Readings {
    /// Motor-side encoder angles, rad.
    pub joint_angles: [f32; 12],
    /// Attitude filter orientation `[w, x, y, z]`.
    pub orientation: [f32; 4],
    /// Gyro, body frame, rad/s.
    pub angular_rate: [f32; 3],
    /// Accelerometer specific force, body frame, m/s².
    pub linear_acceleration: [f32; 3],
    /// Foot forces along the lower legs, N.
    pub foot_forces: [f32; 4],
    /// IR range, m.
    pub ir_range: Option<f32>,
    /// Battery voltage, V.
    pub battery_voltage: f32,
    /// Battery below 10 % of its range.
    pub low_battery: bool,
}

/// Copper losses of a joint motor per (N·m)², W.
const MOTOR_LOSS_W_PER_NM2: f64 = 2.0;
/// Where the IR sensor sits: the front of the body, body frame, m.
const IR_MOUNT: [f64; 3] = [0.13, 0.0, 0.0];

/// The sensor suite of one robot in one run.
#[derive(Clone, Debug)]
pub struct SensorSuite {
    config: Sensors,
    weight: f64,
    half_band: [f64; 12],
    encoder_offset: [f64; 12],
    gyro_bias: [f64; 3],
    accel_bias: [f64; 3],
    yaw_drift_rate: f64,
    force_drift_rate: [f64; 4],
    encoder_rng: Rng,
    gyro_rng: Rng,
    accel_rng: Rng,
    attitude_rng: Rng,
    force_rng: Rng,
    ir_rng: Rng,
    energy_used: f64,
    last_velocity: Option<(f64, na::Vector3<f64>)>,
    last_rotation: Option<(f64, na::UnitQuaternion<f64>)>,
}

/// The mean body-frame rate of a body turning from `before` to `after` (body →
/// world) in `dt` s, rad/s.
fn mean_rate(
    before: &na::UnitQuaternion<f64>,
    after: &na::UnitQuaternion<f64>,
    dt: f64,
) -> na::Vector3<f64> {
    (before.inverse() * after).scaled_axis() / dt
}

fn f32s<const N: usize>(v: [f64; N]) -> [f32; N] {
    v.map(|x| x as f32)
}

impl SensorSuite {
    /// The sensors of a robot weighing `weight` N, with errors drawn from `seed`.
    pub fn new(config: &Sensors, seed: u64, weight: f64) -> SensorSuite {
        let mut setup = Rng::stream(seed, "sensors.setup");
        let [lo, hi] = config.encoder.backlash_deg;
        let half_band = std::array::from_fn(|_| setup.uniform_in(lo, hi).to_radians() / 2.0);
        let gyro_bias = std::array::from_fn(|_| setup.uniform_in(-1.0, 1.0) * config.gyro.bias);
        let accel_bias =
            std::array::from_fn(|_| setup.uniform_in(-1.0, 1.0) * config.accelerometer.bias);
        let sign = |r: &mut Rng| if r.uniform() < 0.5 { -1.0 } else { 1.0 };
        let yaw_drift_rate =
            sign(&mut setup) * config.attitude.yaw_drift_deg_per_min.to_radians() / 60.0;
        let force_drift_rate = std::array::from_fn(|_| {
            sign(&mut setup) * setup.uniform_in(0.5, 1.5) * config.foot_force.drift_n_per_min / 60.0
        });
        SensorSuite {
            config: config.clone(),
            weight,
            half_band,
            encoder_offset: [0.0; 12],
            gyro_bias,
            accel_bias,
            yaw_drift_rate,
            force_drift_rate,
            encoder_rng: Rng::stream(seed, "sensors.encoder"),
            gyro_rng: Rng::stream(seed, "sensors.gyro"),
            accel_rng: Rng::stream(seed, "sensors.accelerometer"),
            attitude_rng: Rng::stream(seed, "sensors.attitude"),
            force_rng: Rng::stream(seed, "sensors.foot_force"),
            ir_rng: Rng::stream(seed, "sensors.ir"),
            energy_used: 0.0,
            last_velocity: None,
            last_rotation: None,
        }
    }

    /// Each joint's backlash half band, rad.
    pub fn half_band(&self) -> &[f64; 12] {
        &self.half_band
    }

    /// Each encoder's accumulated missed-count offset, rad.
    pub fn encoder_offset(&self) -> &[f64; 12] {
        &self.encoder_offset
    }

    /// The 1 ms part: missed counts, gyro bias random walk, battery drain.
    pub fn tick(&mut self, dt: f64, torques: &[f64; 12], joint_velocities: &[f64; 12]) {
        let resolution = self.config.encoder.resolution_deg.to_radians();
        for offset in &mut self.encoder_offset {
            if self
                .encoder_rng
                .chance(self.config.encoder.missed_count_rate)
            {
                let direction = if self.encoder_rng.uniform() < 0.5 {
                    -1.0
                } else {
                    1.0
                };
                *offset += direction * resolution;
            }
        }
        let walk = self.config.gyro.random_walk * dt.sqrt();
        for b in &mut self.gyro_bias {
            *b += self.gyro_rng.gaussian(walk);
        }
        let motors: f64 = torques
            .iter()
            .zip(joint_velocities)
            .map(|(t, w)| (t * w).abs() + MOTOR_LOSS_W_PER_NM2 * t * t)
            .sum();
        self.energy_used += (self.config.battery.idle_power_w + motors) * dt;
    }

    /// The battery's voltage now, V, and whether it is low.
    pub fn battery(&self) -> (f64, bool) {
        let b = &self.config.battery;
        let charge = (1.0 - self.energy_used / (b.capacity_wh * 3600.0)).max(0.0);
        let voltage = b.empty_voltage + (b.full_voltage - b.empty_voltage) * charge;
        (voltage, charge < 0.1)
    }

    /// A 100 Hz sample at time `now` (s) from the physics, given the motor-side
    /// angles the low-level loops see.
    pub fn sample(&mut self, now: f64, physics: &Physics, motor_angles: &[f64; 12]) -> Readings {
        let resolution = self.config.encoder.resolution_deg.to_radians();
        let joint_angles = motor_angles.map(|m| ((m / resolution).round() * resolution) as f32);

        let pose = physics.body_pose();
        let rotation = pose.rotation;
        let (linear, angular) = physics.body_velocity();

        // Gyro: the body's mean rate over the last sample period, body frame (the
        // rotation since the last sample over its time, as the accelerometer's
        // specific force below is a mean), with bias and noise. A real IMU band-limits
        // its rates before it samples them; the body's instantaneous rate carries the
        // legs' 1 kHz PD chatter, which a 100 Hz sample of it would alias.
        let rate = match self.last_rotation {
            Some((t, before)) if now > t => mean_rate(&before, &rotation, now - t),
            _ => rotation.inverse() * angular,
        };
        self.last_rotation = Some((now, rotation));
        let noise = self.config.gyro.noise;
        let angular_rate: [f64; 3] =
            std::array::from_fn(|i| rate[i] + self.gyro_bias[i] + self.gyro_rng.gaussian(noise));

        // Accelerometer: specific force over the last sample period, body frame.
        let acceleration = match self.last_velocity {
            Some((t, v)) if now > t => (linear - v) / (now - t),
            _ => na::Vector3::zeros(),
        };
        self.last_velocity = Some((now, linear));
        let specific = rotation.inverse() * (acceleration + na::Vector3::new(0.0, 0.0, GRAVITY));
        let noise = self.config.accelerometer.noise;
        let linear_acceleration: [f64; 3] = std::array::from_fn(|i| {
            specific[i] + self.accel_bias[i] + self.accel_rng.gaussian(noise)
        });

        // Attitude filter: drifting yaw, noisy tilt.
        let tilt = self.config.attitude.tilt_noise_deg.to_radians();
        let wobble = na::UnitQuaternion::from_euler_angles(
            self.attitude_rng.gaussian(tilt),
            self.attitude_rng.gaussian(tilt),
            0.0,
        );
        let drift = na::UnitQuaternion::from_euler_angles(0.0, 0.0, self.yaw_drift_rate * now);
        let reported = drift * rotation * wobble;
        let q = reported.quaternion();
        let orientation = [q.w, q.i, q.j, q.k];

        // Foot force: the contact force along the shin, noisy and drifting.
        let noise = self.config.foot_force.noise_fraction_of_weight * self.weight;
        let feet = physics.feet();
        let foot_forces: [f64; 4] = std::array::from_fn(|i| {
            let along = feet[i].force.dot(&feet[i].shin_axis);
            along + self.force_drift_rate[i] * now + self.force_rng.gaussian(noise)
        });

        // IR: the nearest thing straight ahead of the body.
        let origin = pose * na::Point3::new(IR_MOUNT[0], IR_MOUNT[1], IR_MOUNT[2]);
        let ahead = rotation * na::Vector3::x();
        let max = self.config.ir.max_range;
        let ir_range = physics
            .ray_distance(origin.coords, ahead, max)
            .and_then(|d| {
                let reading = d + self.ir_rng.gaussian(self.config.ir.noise);
                (reading < max).then_some(reading.max(0.0) as f32)
            });

        let (voltage, low) = self.battery();
        Readings {
            joint_angles,
            orientation: f32s(orientation),
            angular_rate: f32s(angular_rate),
            linear_acceleration: f32s(linear_acceleration),
            foot_forces: f32s(foot_forces),
            ir_range,
            battery_voltage: voltage as f32,
            low_battery: low,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backlash_is_drawn_within_the_range_and_differs_by_seed() {
        let config = Sensors::default();
        let a = SensorSuite::new(&config, 1, 27.0);
        let b = SensorSuite::new(&config, 2, 27.0);
        for h in a.half_band() {
            assert!((0.5f64.to_radians()..=1.5f64.to_radians()).contains(h));
        }
        assert_ne!(a.half_band(), b.half_band());
        assert_eq!(
            a.half_band(),
            SensorSuite::new(&config, 1, 27.0).half_band()
        );
    }

    #[test]
    fn the_gyro_reads_the_mean_rate_and_does_not_alias_chatter() {
        // A steady turn about a tilted axis, from a tilted start: its body rate.
        let start = na::UnitQuaternion::from_euler_angles(0.1, -0.2, 0.7);
        let rate = na::Vector3::new(0.3, -0.1, 0.5);
        let after = start * na::UnitQuaternion::from_scaled_axis(rate * 0.01);
        assert!((mean_rate(&start, &after, 0.01) - rate).norm() < 1e-12);
        // Chatter at 1 kHz, in step with the 100 Hz samples: at each sample the
        // body is back where it was, at its fastest. The mean rate sees none of it.
        let chatter = |t: f64| {
            let angle = 1e-4 * (2.0 * std::f64::consts::PI * 1000.0 * t).sin();
            start * na::UnitQuaternion::from_scaled_axis(na::Vector3::x() * angle)
        };
        let fastest = 1e-4 * 2.0 * std::f64::consts::PI * 1000.0;
        let mean = mean_rate(&chatter(0.01), &chatter(0.02), 0.01);
        assert!(mean.norm() < 1e-9 * fastest, "{mean}");
    }

    #[test]
    fn the_battery_runs_down_with_use() {
        let mut s = SensorSuite::new(&Sensors::default(), 1, 27.0);
        let (full, _) = s.battery();
        for _ in 0..60_000 {
            s.tick(0.001, &[0.5; 12], &[1.0; 12]);
        }
        let (after_a_minute, low) = s.battery();
        assert!((full - 8.4).abs() < 1e-9);
        assert!(after_a_minute < full - 0.01 && !low, "{after_a_minute}");
    }
}
