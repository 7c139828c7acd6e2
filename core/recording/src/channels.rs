//! Every recorded channel of both programs (docs/recording.md), and the list each
//! program registers in its file.

use untether_core::odometry::ESTIMATORS;
use untether_core::protocol::{Command, MocapFrame, State};

use crate::foxglove::{
    CameraCalibration, CompressedImage, FrameTransform, Grid, Log, PoseInFrame, PosesInFrame,
};
use crate::messages::{CameraFrame, CameraTruth, ControllerTick, Course, OperatorExchange, Truth};
use crate::{AnyChannel, Channel};

/// Robot states: as they arrived (`untether`), as the robot sent them (the HIL).
pub const STATE: Channel<State> = Channel::new("/robot/state", "untether.State");
/// Commands: as they were sent (`untether`), as the robot applied them (the HIL).
pub const COMMAND: Channel<Command> = Channel::new("/robot/command", "untether.Command");
/// Motion-capture frames.
pub const MOCAP: Channel<MocapFrame> = Channel::new("/mocap", "untether.MocapFrame");
/// Every tracked body's motion-capture pose as the transform from the world to
/// [`crate::foxglove::mocap_frame`], for Foxglove's 3-D panel.
pub const MOCAP_TRANSFORM: Channel<FrameTransform> =
    Channel::new("/mocap/tf", "foxglove.FrameTransform");
/// The controller's view of each tick it sent a command in.
pub const CONTROLLER: Channel<ControllerTick> =
    Channel::new("/controller", "untether.ControllerTick");
/// Operator messages and the replies they got.
pub const OPERATOR: Channel<OperatorExchange> =
    Channel::new("/operator", "untether.OperatorExchange");
/// The program's log (its tracing events).
pub const LOG: Channel<Log> = Channel::new("/log", "foxglove.Log");
/// Each odometry estimator's body pose in the world, in [`ESTIMATORS`] order.
pub const ODOMETRY: [Channel<PoseInFrame>; ESTIMATORS.len()] = {
    const fn pose(topic: &'static str) -> Channel<PoseInFrame> {
        Channel::new(topic, "foxglove.PoseInFrame")
    }
    [
        pose("/odometry/naive"),
        pose("/odometry/rolling"),
        pose("/odometry/kinodynamic"),
        pose("/odometry/kinodynamic_euler"),
        pose("/odometry/fused"),
    ]
};
/// The live fused estimate's channel (the last of [`ODOMETRY`]).
pub const FUSED_ODOMETRY: Channel<PoseInFrame> = ODOMETRY[ESTIMATORS.len() - 1];

/// Camera frames, compressed, at the rate the configuration sets
/// (`camera.record_hz`), stamped with their exposure.
pub const CAMERA_IMAGE: Channel<CompressedImage> =
    Channel::new("/camera/image", "foxglove.CompressedImage");
/// The camera's intrinsic calibration, beside each recorded image.
pub const CAMERA_CALIBRATION: Channel<CameraCalibration> =
    Channel::new("/camera/calibration", "foxglove.CameraCalibration");
/// Every frame: its stamps, and the pose of its exposure it was paired with.
pub const CAMERA_FRAME: Channel<CameraFrame> =
    Channel::new("/camera/frame", "untether.CameraFrame");
/// The camera's optical frame in the world at each paired exposure, for Foxglove's
/// 3-D panel.
pub const CAMERA_TRANSFORM: Channel<FrameTransform> =
    Channel::new("/camera/tf", "foxglove.FrameTransform");

/// The ground map the camera draws (`[map]`): per cell its colour, what it is
/// (unseen, ground, no-step) and how confident the map is, about once a second.
pub const MAP: Channel<Grid> = Channel::new("/map", "foxglove.Grid");

/// A navigation's footstep plan, each time it is made: every foothold still to
/// come, in order (cycle by cycle, the feet in leg order), as a pose on the
/// ground facing the way its cycle heads.
pub const PLAN: Channel<PosesInFrame> = Channel::new("/plan/footholds", "foxglove.PosesInFrame");

/// The HIL's true body pose, for Foxglove's 3-D panel.
pub const TRUTH_POSE: Channel<PoseInFrame> = Channel::new("/truth/pose", "foxglove.PoseInFrame");
/// The HIL's ground truth of each tick.
pub const TRUTH: Channel<Truth> = Channel::new("/truth", "untether_hil.Truth");
/// The HIL's truth of each camera exposure.
pub const TRUTH_CAMERA: Channel<CameraTruth> =
    Channel::new("/truth/camera", "untether_hil.CameraTruth");
/// The course painted on the HIL's ground, once at the start (a scenario with
/// lines or gates).
pub const TRUTH_COURSE: Channel<Course> = Channel::new("/truth/course", "untether_hil.Course");

/// Every channel `untether run` records, in the order they are registered.
pub const ONBOARD: [AnyChannel; 18] = [
    STATE.any(),
    COMMAND.any(),
    CONTROLLER.any(),
    MOCAP.any(),
    MOCAP_TRANSFORM.any(),
    OPERATOR.any(),
    LOG.any(),
    ODOMETRY[0].any(),
    ODOMETRY[1].any(),
    ODOMETRY[2].any(),
    ODOMETRY[3].any(),
    ODOMETRY[4].any(),
    CAMERA_IMAGE.any(),
    CAMERA_CALIBRATION.any(),
    CAMERA_FRAME.any(),
    CAMERA_TRANSFORM.any(),
    MAP.any(),
    PLAN.any(),
];

/// Every channel an `untether-hil` recording holds.
pub const HIL: [AnyChannel; 8] = [
    STATE.any(),
    COMMAND.any(),
    MOCAP.any(),
    MOCAP_TRANSFORM.any(),
    TRUTH_POSE.any(),
    TRUTH.any(),
    TRUTH_CAMERA.any(),
    TRUTH_COURSE.any(),
];

/// The odometry channel of the estimator called `name` ([`ESTIMATORS`]).
pub fn odometry(name: &str) -> Option<Channel<PoseInFrame>> {
    ESTIMATORS
        .iter()
        .position(|n| *n == name)
        .map(|i| ODOMETRY[i])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_estimator_has_its_odometry_channel() {
        for (name, channel) in ESTIMATORS.iter().zip(ODOMETRY) {
            assert_eq!(channel.topic, format!("/odometry/{name}"));
        }
        assert_eq!(odometry("fused").map(|c| c.topic), Some("/odometry/fused"));
        assert_eq!(FUSED_ODOMETRY.topic, "/odometry/fused");
        assert!(odometry("nonsense").is_none());
    }

    #[test]
    fn topics_are_unique_within_each_file() {
        for list in [&ONBOARD[..], &HIL[..]] {
            let mut topics: Vec<&str> = list.iter().map(|c| c.topic).collect();
            topics.sort_unstable();
            topics.dedup();
            assert_eq!(topics.len(), list.len());
        }
    }

    #[test]
    fn every_schema_is_titled_by_its_name() {
        for channel in ONBOARD.iter().chain(&HIL) {
            assert_eq!(channel.schema()["title"], channel.schema_name);
        }
    }
}
