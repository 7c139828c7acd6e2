//! The fused filter on constructed motions: biases, drifting sensors, unloaded and
//! creeping feet, backlash, shocks.

use super::*;
use crate::kinematics::LITTLEDOG;
use crate::kinematics::Leg;
use crate::odometry::testing::*;
use crate::odometry::{Odometry, rolling_constraint};
use crate::protocol::{Command, LEGS, State};
use crate::protocol::{JOINTS, PdGains};
use crate::time::Instant;
use crate::{Isometry3, Real, UnitQuaternion, Vector3};

/// A gear pressed one way and then unloaded (the motor at its target, inside
/// the band) stays on the side it was pressed to: the joint is read half a band
/// from the motor there, not at the band's middle; pressed the other way, it
/// changes sides.
#[test]
fn a_joint_inside_its_band_stays_on_the_side_it_was_loaded() {
    let (start, feet) = standing();
    let state = state_for(&start, &feet);
    let h = FusedParams::LITTLEDOG.backlash_half_band;
    let mut model = Fused::new(LITTLEDOG, start, FusedParams::LITTLEDOG);
    let knee = 2;
    let read = |model: &mut Fused, offset: f32, at: u64| {
        let mut targets = state.joint_angles;
        targets[knee] += offset;
        model.command(&Command {
            sequence: 0,
            sent_at: 0,
            targets,
            gains: [PdGains { kp: 20.0, kd: 0.1 }; JOINTS],
        });
        let joints = model.joint_angles(&state);
        model.update(&state, [true; 4], Instant::from_micros(10_000 * at));
        (
            joints.q[knee] - state.joint_angles[knee] as Real,
            joints.load[knee],
        )
    };
    let unloaded = 1e-5;
    // Single precision rounds the angles (an f32 build of the core).
    let close = |a: Real, b: Real| (a - b).abs() < 1e-6;
    assert_eq!(
        read(&mut model, 0.0, 0),
        (0.0, 0),
        "never loaded: at the motor"
    );
    let (q, load) = read(&mut model, 0.05, 1);
    assert!(close(q, -h) && load == 1, "{q} {load}");
    let (q, load) = read(&mut model, unloaded, 2);
    assert!(close(q, -h) && load == 0, "inside the band: {q} {load}");
    let (q, load) = read(&mut model, -0.05, 3);
    assert!(close(q, h) && load == -1, "the other side: {q} {load}");
    let (q, load) = read(&mut model, -unloaded, 4);
    assert!(close(q, h) && load == 0, "{q} {load}");
}

/// A body creeping forward over four planted feet, one hip pitch inside its band
/// (its encoder, at the target, stays where it was): that hip follows the leg's
/// closure, so its angle tracks the true one within the band, and then stays at
/// the band's edge.
#[test]
fn a_hip_inside_its_band_follows_the_leg_closure() {
    let (start, feet) = standing();
    let h = FusedParams::LITTLEDOG.backlash_half_band;
    // Point feet: the states below keep the feet's centres planted, as a foot
    // that does not roll.
    let geometry = RobotGeometry {
        foot_radius: 0.0,
        ..LITTLEDOG
    };
    let mut model = Fused::new(geometry, start, FusedParams::LITTLEDOG);
    let pitch = 1; // the front-left hip pitch
    // Pressed up to sample 100, inside the band after it; checked at 150.
    let (pressed, checked) = (100, 150);
    let mut frozen = 0.0;
    let mut entry = (0.0, 0.0);
    let mut gear = 0.0;
    for k in 0..500 {
        // Up to 4 mm/s from rest over 0.4 s (a cosine ramp), as the
        // accelerometer says: long enough pressed for the filter to have it.
        let (t, ramp, speed) = (0.01 * k as Real, 0.4, 0.004);
        let pi = core::f64::consts::PI as Real;
        let (x, a) = if t < ramp {
            let phase = pi * t / ramp;
            let x = 0.5 * speed * (t - ramp / pi * crate::math::sin(phase));
            (x, 0.5 * speed * pi / ramp * crate::math::sin(phase))
        } else {
            (speed * (t - 0.5 * ramp), 0.0)
        };
        let body = Isometry3::translation(x, 0.0, 0.15);
        let mut state = state_for(&body, &feet);
        state.linear_acceleration[0] = a as f32;
        state.robot_time = 10_000 * k as u64;
        let truth = state.joint_angles[pitch] as Real;
        let mut targets = state.joint_angles.map(|q| q + 0.05);
        if k == pressed {
            frozen = state.joint_angles[pitch];
        }
        if k > pressed {
            state.joint_angles[pitch] = frozen;
            targets[pitch] = frozen;
        }
        model.command(&Command {
            sequence: 0,
            sent_at: 0,
            targets,
            gains: [PdGains { kp: 20.0, kd: 0.1 }; JOINTS],
        });
        model.update(&state, [true; 4], Instant::from_micros(state.robot_time));
        gear = model.last.expect("updated").0.gear[pitch];
        if k == pressed {
            entry = (truth, gear);
            assert!(
                (gear + h).abs() < 1e-6,
                "pressed up, half a band below: {gear}"
            );
        }
        if k == checked {
            let (moved, followed) = (truth - entry.0, gear - entry.1);
            assert!(moved > 0.3 * h, "the hip turned {moved} rad");
            assert!(
                (followed - moved).abs() < 0.2 * moved,
                "followed {followed} rad of {moved}"
            );
        }
    }
    assert!((gear - h).abs() < 1e-6, "at the band's edge: {gear}");
}

/// Standing still with a biased gyro and accelerometer: the fused filter learns
/// the gyro bias from the legs and the attitude filter, and holds its pose.
#[test]
fn the_fused_filter_learns_a_gyro_bias_standing_still() {
    let (start, feet) = standing();
    let mut model = Fused::new(LITTLEDOG, start, FusedParams::LITTLEDOG);
    let bias = Vector3::new(0.008, -0.006, 0.004);
    let mut state = state_for(&start, &feet);
    state.angular_rate = [bias.x as f32, bias.y as f32, bias.z as f32];
    state.linear_acceleration = [0.02, -0.01, 9.81];
    for k in 0..3000 {
        model.update(&state, [true; 4], Instant::from_micros(10_000 * k));
    }
    let error = (model.pose().translation.vector - start.translation.vector).norm();
    let bias_error = (model.gyro_bias() - bias).norm();
    std::eprintln!("fused standing 30 s: {error:.2e} m off, gyro bias off by {bias_error:.2e}");
    assert!(error < 2e-3, "{error}");
    assert!(bias_error < 1e-3, "{:?}", model.gyro_bias());
    assert!(model.pose().rotation.angle_to(&start.rotation) < 2e-3);
    assert!(model.covariance().is_some());
}

/// A foot force sensor that has drifted by −10 N reads that in the air: after a
/// few swings the fused filter holds that offset (and takes it off the foot's
/// readings in stance), the sensors that did not drift stay at zero.
#[test]
fn the_fused_filter_zeroes_a_drifting_foot_force_sensor_in_swing() {
    let (start, feet) = standing();
    let mut model = Fused::new(LITTLEDOG, start, FusedParams::LITTLEDOG);
    let mut state = state_for(&start, &feet);
    for k in 0..400 {
        // FR swings for 0.4 s of every second, reading its −10 N offset.
        let swinging = k % 100 < 40;
        state.foot_forces = [7.0, if swinging { -10.0 } else { -3.0 }, 7.0, 7.0];
        model.update(
            &state,
            [true, !swinging, true, true],
            Instant::from_micros(10_000 * k),
        );
    }
    let offsets = model.force_offsets();
    assert!((offsets[1] + 10.0).abs() < 0.5, "{offsets:?}");
    assert_eq!([offsets[0], offsets[2], offsets[3]], [0.0; 3]);
}

/// Standing a minute while the robot's attitude filter turns away at 1°/min:
/// the fused filter measures that drift (the legs say the body is still) and
/// keeps the body's heading; a filter that never counts a still spell follows the
/// attitude filter away.
#[test]
fn the_fused_filter_takes_the_attitude_filters_yaw_drift_out() {
    let (start, feet) = standing();
    let rate = (1.0 as Real).to_radians() / 60.0;
    let heading_after_a_minute = |params: FusedParams| {
        let mut model = Fused::new(LITTLEDOG, start, params);
        let mut state = state_for(&start, &feet);
        for k in 0..6000 {
            let drift =
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rate * k as Real * 0.01);
            let q = (drift * start.rotation).quaternion().coords;
            state.orientation = [q.w as f32, q.x as f32, q.y as f32, q.z as f32];
            model.update(&state, [true; 4], Instant::from_micros(10_000 * k));
        }
        model.pose().rotation.angle_to(&start.rotation).to_degrees()
    };
    let measured = heading_after_a_minute(FusedParams::LITTLEDOG);
    let never_still = heading_after_a_minute(FusedParams {
        still_time: Real::INFINITY,
        ..FusedParams::LITTLEDOG
    });
    std::eprintln!("heading off after a minute: {measured:.3}° measured, {never_still:.3}° not");
    assert!(measured < 0.05, "{measured}");
    assert!(never_still > 0.7, "{never_still}");
}

/// A command whose PD targets make each leg's motors push its foot down on the
/// ground by `loads` (N, along the body's z) at the joint angles of `state`:
/// `τ = −Jcᵀ f`, held by targets `τ / kp` beyond the encoders.
fn holding(state: &State, loads: [Real; LEGS]) -> Command {
    let q = state.joint_angles.map(|a| a as Real);
    let mut targets = state.joint_angles;
    for leg in Leg::ALL {
        let i = leg.index();
        let c = rolling_constraint(&LITTLEDOG, leg, &q, &[0.0; 12], Vector3::z());
        let torque = -(c.contact_jacobian.transpose() * Vector3::new(0.0, 0.0, loads[i]));
        for k in 0..3 {
            targets[3 * i + k] += (torque[k] / 20.0) as f32;
        }
    }
    walking(targets)
}

/// A standing robot, four feet planted by the gait, whose front-right foot slides
/// 2 cm forward in a second: told by the joints' torques that the ground does not
/// push that foot, the fused filter does not believe it and stays put; told it
/// carries its share, the filter is dragged along.
#[test]
fn the_fused_filter_ignores_a_planted_foot_the_ground_does_not_push() {
    let (start, feet) = standing();
    let drift = |fr_load: Real| {
        let mut model = Fused::new(LITTLEDOG, start, FusedParams::LITTLEDOG);
        for k in 0..200u64 {
            let mut moved = feet;
            let s = (k as Real / 100.0 - 0.5).clamp(0.0, 1.0);
            moved[Leg::FrontRight.index()].x += 0.02 * s;
            let state = state_for(&start, &moved);
            model.command(&holding(&state, [7.0, fr_load, 7.0, 7.0]));
            model.update(&state, [true; 4], Instant::from_micros(10_000 * k));
        }
        (model.pose().translation.vector - start.translation.vector).norm()
    };
    let (unloaded, loaded) = (drift(0.0), drift(7.0));
    std::eprintln!("a sliding planted foot: {unloaded:.2e} m unloaded, {loaded:.2e} m loaded");
    assert!(unloaded < 2e-4, "{unloaded}");
    assert!(loaded > 10.0 * unloaded, "{loaded} vs {unloaded}");
}

/// A standing robot whose knees' PD targets sweep across the joints (the motors
/// cross their gears' dead bands while the joints stay put: the encoders move by
/// a whole band): told the targets, the fused filter takes the band out and
/// stays where it is; not told, it reads the sweep as motion.
#[test]
fn the_fused_filter_takes_a_gear_changing_sides_for_no_motion() {
    let (start, feet) = standing();
    let truth = state_for(&start, &feet);
    let h = FusedParams::LITTLEDOG.backlash_half_band as f32;
    let knees = [2, 5, 8, 11];
    let drift = |told: bool| {
        let mut model = Fused::new(LITTLEDOG, start, FusedParams::LITTLEDOG);
        for k in 0..400u64 {
            // The target from 3 half bands above the joint to 3 below, over
            // 0.6 s from 1 s on; the motor follows it within the band
            // (the HIL's backlash model).
            let s = ((k as f32 - 100.0) / 60.0).clamp(0.0, 1.0);
            let offset = 3.0 * h * (1.0 - 2.0 * s);
            let mut state = truth;
            let mut targets = truth.joint_angles;
            for &j in &knees {
                targets[j] += offset;
                state.joint_angles[j] += offset.clamp(-h, h);
            }
            if told {
                model.command(&walking(targets));
            }
            model.update(&state, [true; 4], Instant::from_micros(10_000 * k));
        }
        (model.pose().translation.vector - start.translation.vector).norm()
    };
    let (told, blind) = (drift(true), drift(false));
    std::eprintln!("gears change sides: {told:.2e} m told the targets, {blind:.2e} m not");
    assert!(told < 5e-4, "{told}");
    assert!(blind > 4.0 * told, "{blind} vs {told}");
}

/// A standing robot whose front-left foot creeps forward at 2 cm/s for 2 s (too
/// slowly for the χ² gate to see at any one sample): the filter's creep
/// weighting, which compares each foot's averaged innovation with the other
/// planted feet's, lets the body follow it less than half as far as without it.
#[test]
fn the_fused_filter_discounts_a_creeping_foot() {
    let (start, feet) = standing();
    let drift = |params: FusedParams| {
        let mut model = Fused::new(LITTLEDOG, start, params);
        for k in 0..200u64 {
            let mut moved = feet;
            moved[0].x += 0.02 * k as Real * 0.01;
            let state = state_for(&start, &moved);
            model.update(&state, [true; 4], Instant::from_micros(10_000 * k));
        }
        (model.pose().translation.vector - start.translation.vector).norm()
    };
    let weighted = drift(FusedParams::LITTLEDOG);
    let plain = drift(FusedParams {
        creep_speed: 1e3,
        ..FusedParams::LITTLEDOG
    });
    std::eprintln!(
        "a foot creeping 4 cm: body off by {weighted:.2e} m weighted, {plain:.2e} m not"
    );
    assert!(plain > 2e-3, "{plain}");
    assert!(weighted < plain / 2.0, "{weighted} vs {plain}");
}

/// One accelerometer sample of a 30 g shock throws the fused filter's velocity
/// 3 m/s off: every planted foot is then gated out, and after 10 ticks of that
/// the filter lets its velocity go and the legs take it back, instead of the
/// estimate running away for good.
#[test]
fn the_fused_filter_recovers_from_a_shock_that_gates_out_every_foot() {
    let (start, feet) = standing();
    let state = state_for(&start, &feet);
    let mut model = Fused::new(LITTLEDOG, start, FusedParams::LITTLEDOG);
    let mut at_half_second = None;
    for k in 0..400u64 {
        let mut s = state;
        if k == 100 {
            s.linear_acceleration[0] = 300.0;
        }
        model.update(&s, [true; 4], Instant::from_micros(10_000 * k));
        if k == 150 {
            at_half_second = Some(model.pose().translation.vector);
        }
    }
    let settled = at_half_second.unwrap();
    let end = model.pose().translation.vector;
    std::eprintln!(
        "shock: {} recoveries, velocity {:.2e} m/s after 3 s, moved {:.2e} m in the last 2.5 s",
        model.recoveries(),
        model.velocity().norm(),
        (end - settled).norm()
    );
    assert_eq!(model.recoveries(), 1);
    assert!(model.velocity().norm() < 0.01, "{:?}", model.velocity());
    assert!((end - settled).norm() < 0.01, "{settled:?} -> {end:?}");
}
