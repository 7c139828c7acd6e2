//! The fused filter's noise model: the sensors' figures, from which it derives its
//! covariances, and the few weights chosen on the HIL's flat seeds 6–12 (never on
//! the evaluation's seeds 1–5). docs/odometry.md, "The fused filter's parameters",
//! holds the sweeps each choice came from.

use crate::Real;

/// The noise model of [`super::Fused`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FusedParams {
    /// Gyro white noise per sample, rad/s.
    pub gyro_noise: Real,
    /// Gyro bias random walk, rad/s/√s.
    pub gyro_bias_walk: Real,
    /// Accelerometer white noise per sample, m/s².
    pub accel_noise: Real,
    /// Accelerometer bias random walk, m/s²/√s.
    pub accel_bias_walk: Real,
    /// Encoder noise of one joint angle, rad (quantisation and backlash play).
    pub encoder_noise: Real,
    /// Half the gear backlash of a joint, rad: a loaded joint sits that far from its
    /// motor-side encoder, on the side away from its PD target.
    pub backlash_half_band: Real,
    /// How far a joint's half band may differ from [`FusedParams::backlash_half_band`]
    /// (one standard deviation), rad.
    pub backlash_uncertainty: Real,
    /// How far a joint inside its band moves in a sample, unseen by its encoder, as
    /// a fraction of [`FusedParams::backlash_half_band`] (one standard deviation).
    pub band_motion: Real,
    /// A planted foot's own speed, m/s (rolling the model does not hold, settling,
    /// and what the gears' play leaves in the joint velocities).
    pub foot_speed_noise: Real,
    /// The load along the ground normal at which a planted foot counts half, N.
    pub load_half: Real,
    /// Foot force below which a planted foot may not be loaded, N (the foot force
    /// sensors' fallback, without the commands).
    pub contact_force: Real,
    /// The contact probability of a planted foot reading below that force.
    pub unloaded_probability: Real,
    /// The time constant over which a foot force sensor's offset is averaged from
    /// what it reads while its foot swings, s.
    pub force_zero_time: Real,
    /// Mahalanobis gate of a leg measurement (squared distance).
    pub gate: Real,
    /// The time over which a planted foot's innovations are averaged to find a
    /// creeping foot, s.
    pub creep_time: Real,
    /// The robust weighting's scale, m/s: a planted foot whose averaged innovation
    /// strays this far from the planted feet's mean counts half (a Cauchy weight,
    /// `1 / (1 + d²/c²)`).
    pub creep_speed: Real,
    /// Roll and pitch noise of the robot's attitude filter per sample, rad.
    pub attitude_tilt_noise: Real,
    /// Yaw noise of the robot's attitude filter per sample, rad: what is left of its
    /// slow drift once the drift rate measured standing still is taken out.
    pub attitude_yaw_noise: Real,
    /// The robot stands still while every joint stays this close to where it was
    /// when the four feet were planted, rad ([`super::YawDrift`]).
    pub still_tolerance: Real,
    /// A still spell measures the attitude filter's drift once it has lasted this
    /// long, s.
    pub still_time: Real,
}

/// π in the core's scalar.
const PI: Real = core::f64::consts::PI as Real;

impl FusedParams {
    /// LittleDog's sensors as the HIL models them (docs/scenarios.md defaults).
    pub const LITTLEDOG: FusedParams = FusedParams {
        gyro_noise: 0.005,              // rad/s; the HIL's default (docs/scenarios.md)
        gyro_bias_walk: 1e-4,           // rad/s/√s; the HIL's default
        accel_noise: 0.03,              // m/s²; the HIL's default
        accel_bias_walk: 1e-3,          // m/s²/√s; the HIL's default
        encoder_noise: 0.001,           // rad; 0.01° resolution, 0.05° play jitter when loaded
        backlash_half_band: PI / 180.0, // rad; LittleDog's 1–3° bands, the middle
        backlash_uncertainty: 0.2887 * PI / 180.0, // rad; σ of a uniform 1–3° band, 1°/√12
        band_motion: 0.3,               // of a half band; flat seeds 6–12 (docs/odometry.md)
        foot_speed_noise: 0.05,         // m/s; flat seeds 6–12, with load_half (docs/odometry.md)
        load_half: 1.0, // N; flat seeds 6–12, with foot_speed_noise (docs/odometry.md)
        contact_force: 1.0, // N; the sensors' noise, a foot carries 5–15 N
        unloaded_probability: 0.3, // a below-threshold reading is more likely off than not
        force_zero_time: 0.3, // s; a crawl's swing is 0.36 s, the sensors drift 7.5 N/min
        gate: 16.27,    // χ²(3) at 99.9 %
        creep_time: 0.12, // s; with creep_speed, flat seeds 6–12 (docs/odometry.md)
        creep_speed: 0.01, // m/s; with creep_time, flat seeds 6–12 (docs/odometry.md)
        attitude_tilt_noise: 0.1 * PI / 180.0, // rad; the HIL's attitude filter default
        attitude_yaw_noise: 0.005, // rad; what is left once the drift is taken out
        still_tolerance: 0.002, // rad; a standing robot's encoders stay within 1–2 counts
        still_time: 0.5, // s; the trial's stand gives a 1.2 s spell once settled
    };
}
