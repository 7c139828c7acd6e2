//! The planted-feet exercises: the body moves, the feet stay where they stand.
//!
//! Both return body-frame foot targets for feet standing at `stand` (body frame,
//! body at rest) at time `t` (s) into the exercise. They start and stay continuous
//! from the standing posture at `t = 0`.

use super::{PI, Real, Vector3, cos, sin};

/// Side-to-side sway by at most `amplitude` m, one slowest cycle per `period` s
/// (latency calibration, thesis 5.2.3: the camera sees the world move while the
/// legs say how). The sway is three sines, at the period and its second and third
/// harmonics, so no other shift of it looks like it: a single sine is matched by a
/// blend of itself and a copy a quarter period later, which the body's rocking on
/// its legs gives.
pub fn sway(stand: &[Vector3; 4], t: Real, amplitude: Real, period: Real) -> [Vector3; 4] {
    // Ramp the amplitude in over the first period so the start is smooth.
    let ramp = (t / period).clamp(0.0, 1.0);
    let w = 2.0 * PI * t / period;
    let shape = 0.6 * sin(w) + 0.25 * sin(2.0 * w + 1.0) + 0.15 * sin(3.0 * w + 2.0);
    let y = amplitude * ramp * shape;
    stand.map(|f| Vector3::new(f.x, f.y - y, f.z))
}

/// Roll, pitch, yaw and height varied together at unrelated rates, scaled by
/// `amplitude` in (0, 1] (at 1: ±0.12 rad roll, ±0.1 pitch, ±0.12 yaw, ±10 mm
/// height), one slowest cycle per `period` s (extrinsic calibration, thesis
/// 5.2.2: the board is seen from many body poses).
pub fn wiggle(stand: &[Vector3; 4], t: Real, amplitude: Real, period: Real) -> [Vector3; 4] {
    let ramp = (t / period).clamp(0.0, 1.0);
    let a = amplitude * ramp;
    let w = 2.0 * PI * t / period;
    let (roll, pitch, yaw) = (
        0.12 * a * sin(w * 1.7),
        0.1 * a * sin(w * 1.3),
        0.12 * a * sin(w),
    );
    let lift = 0.01 * a * sin(w * 2.3);
    // Body rotation R = Rz(yaw)·Ry(pitch)·Rx(roll); feet in the body frame are
    // Rᵀ·(p − lift ẑ).
    let (sr, cr) = (sin(roll), cos(roll));
    let (sp, cp) = (sin(pitch), cos(pitch));
    let (sy, cy) = (sin(yaw), cos(yaw));
    let r = crate::Matrix3::new(
        cy * cp,
        cy * sp * sr - sy * cr,
        cy * sp * cr + sy * sr,
        sy * cp,
        sy * sp * sr + cy * cr,
        sy * sp * cr - cy * sr,
        -sp,
        cp * sr,
        cp * cr,
    );
    stand.map(|f| r.transpose() * (f - Vector3::new(0.0, 0.0, lift)))
}
