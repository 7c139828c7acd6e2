//! The pose estimate inside the tick: the fused odometry filter runs on every robot
//! state, before the controller, whether or not the run is recorded, and keeps a
//! history of the poses it gave, so that any thread (the camera's) can ask where the
//! body was at an onboard time.
//!
//! The onboard time of a state is the robot's clock mapped onto the onboard clock by
//! the least-delayed state seen ([`ClockMap`]): a frame stamped by the onboard clock
//! then pairs with the body pose at its own time, not at the time its state happened
//! to be read.
//!
//! Each state is estimated with the feet the behaviour holds planted when it is read
//! and the command it echoes (its PD targets and gains), as a replay of the recording
//! sees them (`untether odometry eval`). The filter starts at the first state: at the
//! robot's motion-capture pose if a frame has arrived by then, else level above the
//! world origin, heading along x, at the height the legs hold the body.

use std::sync::{Arc, Mutex, PoisonError};

use untether_core::history::{History, HistoryError};
use untether_core::kinematics::RobotGeometry;
use untether_core::odometry::{self, Fused, FusedParams, Odometry};
use untether_core::protocol::{BodyPose, Command, MocapFrame, State};
use untether_core::time::{ClockMap, Instant};
use untether_core::{Isometry3, Real, UnitQuaternion, Vector3};

/// Poses kept in the history: 5.12 s at 100 Hz, longer than any camera's latency
/// (the thesis's driver delivered frames up to a second old).
pub const POSE_HISTORY: usize = 512;

/// Commands remembered for the states that echo them (the robot answers within a
/// few ticks).
const COMMANDS: usize = 8;

/// One state, as the estimation stage took it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimated {
    /// The state.
    pub state: State,
    /// When it was read, on the onboard clock.
    pub read_at: Instant,
    /// Its robot time on the onboard clock: the time the pose holds for.
    pub time: Instant,
    /// The feet held planted when it was read.
    pub stance: [bool; 4],
    /// The command it echoes, if it was one of the last few sent.
    pub command: Option<Command>,
    /// The body pose after it, body → world.
    pub pose: Isometry3,
    /// One standard deviation of the position along world x, y and z, m.
    pub position_sigma: [Real; 3],
}

impl Estimated {
    /// The ground's height in the estimate's world: where the planted feet's
    /// soles are (their centres by forward kinematics from the pose, less the foot
    /// radius), averaged; `None` with no foot planted. What the camera casts the
    /// ground it sees onto: the estimate's own height drifts where the feet do
    /// not (a trot's, by centimetres).
    pub fn ground_z(&self, geometry: &RobotGeometry) -> Option<Real> {
        let feet = odometry::feet_in_body(geometry, &self.state);
        let planted: Vec<Real> = feet
            .iter()
            .zip(self.stance)
            .filter(|(_, planted)| *planted)
            .map(|(foot, _)| (self.pose.rotation * foot + self.pose.translation.vector).z)
            .collect();
        (!planted.is_empty())
            .then(|| planted.iter().sum::<Real>() / planted.len() as Real - geometry.foot_radius)
    }

    /// The estimate as the operator's status reply carries it.
    pub fn body_pose(&self) -> BodyPose {
        let p = self.pose.translation.vector;
        let q = self.pose.rotation.quaternion();
        BodyPose {
            time: self.time.micros(),
            position: [p.x, p.y, p.z].map(|v| v as f32),
            orientation: [q.w, q.i, q.j, q.k].map(|v| v as f32),
            position_sigma: self.position_sigma.map(|v| v as f32),
        }
    }
}

/// The history of estimated poses, shared: clone it to ask from another thread.
#[derive(Clone, Debug, Default)]
pub struct PoseHistory(Arc<Mutex<History<Isometry3, POSE_HISTORY>>>);

impl PoseHistory {
    /// The body pose at onboard time `time`, interpolated between the estimates
    /// around it (orientation by slerp), or why there is none.
    pub fn at(&self, time: Instant) -> Result<Isometry3, HistoryError> {
        self.0
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .at(time)
    }

    /// As [`PoseHistory::at`], waiting up to `wait` for the estimate to reach
    /// `time` (the control loop writes the history on another thread).
    pub fn wait_for(
        &self,
        time: Instant,
        wait: std::time::Duration,
    ) -> Result<Isometry3, HistoryError> {
        let until = std::time::Instant::now() + wait;
        loop {
            match self.at(time) {
                Err(HistoryError::AfterNewest { .. } | HistoryError::Empty)
                    if std::time::Instant::now() < until =>
                {
                    std::thread::sleep(std::time::Duration::from_millis(1));
                }
                other => return other,
            }
        }
    }

    /// The newest pose and its onboard time.
    pub fn newest(&self) -> Option<(Instant, Isometry3)> {
        self.0
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .newest()
    }

    pub(crate) fn push(&self, time: Instant, pose: Isometry3) -> Result<(), HistoryError> {
        self.0
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .push(time, pose)
    }
}

/// The live estimator of the body pose.
pub struct Estimation {
    geometry: RobotGeometry,
    params: FusedParams,
    body_id: u16,
    filter: Option<Fused>,
    start: Option<Isometry3>,
    mocap: Option<Isometry3>,
    commands: [Option<Command>; COMMANDS],
    clock: ClockMap,
    history: PoseHistory,
    newest: Option<Estimated>,
    out_of_order: u64,
}

impl Estimation {
    /// A fused filter for `geometry` with the noise model `params`, started at the
    /// motion-capture pose of body `body_id` if one arrives before the first state.
    pub fn new(geometry: RobotGeometry, params: FusedParams, body_id: u16) -> Self {
        Self::with_history(geometry, params, body_id, PoseHistory::default())
    }

    /// The same, its poses going to `history` (which other threads hold clones of).
    pub fn with_history(
        geometry: RobotGeometry,
        params: FusedParams,
        body_id: u16,
        history: PoseHistory,
    ) -> Self {
        Estimation {
            geometry,
            params,
            body_id,
            filter: None,
            start: None,
            mocap: None,
            commands: [None; COMMANDS],
            clock: ClockMap::new(),
            history,
            newest: None,
            out_of_order: 0,
        }
    }

    /// The history of its poses, for other threads.
    pub fn history(&self) -> PoseHistory {
        self.history.clone()
    }

    /// Where the filter started, once it has.
    pub fn start(&self) -> Option<Isometry3> {
        self.start
    }

    /// The newest estimate.
    pub fn newest(&self) -> Option<&Estimated> {
        self.newest.as_ref()
    }

    /// States whose onboard time did not follow the previous one's (kept out of the
    /// history; a robot whose clock jumped back).
    pub fn out_of_order(&self) -> u64 {
        self.out_of_order
    }

    /// A motion-capture frame arrived.
    pub fn mocap(&mut self, frame: &MocapFrame) {
        if frame.body_id == self.body_id {
            self.mocap = Some(mocap_pose(frame));
        }
    }

    /// A command was sent.
    pub fn command(&mut self, command: &Command) {
        self.commands[command.sequence as usize % COMMANDS] = Some(*command);
    }

    /// A state read at `read_at` (onboard clock) while the behaviour held `stance`
    /// planted: the filter takes it, and its pose joins the history.
    pub fn state(&mut self, state: &State, read_at: Instant, stance: [bool; 4]) -> Estimated {
        let robot_time = Instant::from_micros(state.robot_time);
        self.clock.observe(robot_time, read_at);
        let time = self.clock.to_local(robot_time).unwrap_or(read_at);
        let (geometry, params, mocap) = (self.geometry, self.params, self.mocap);
        let filter = self.filter.get_or_insert_with(|| {
            let start = mocap.unwrap_or_else(|| level_start(&geometry, state));
            Fused::new(geometry, start, params)
        });
        if self.start.is_none() {
            self.start = Some(filter.pose());
        }
        let command = self.commands[state.command_echo as usize % COMMANDS]
            .filter(|c| c.sequence == state.command_echo);
        odometry::feed(filter, state, stance, command.as_ref());
        let pose = filter.pose();
        let position_sigma = filter.covariance().map_or([0.0; 3], |c| {
            std::array::from_fn(|i| c[(3 + i, 3 + i)].max(0.0).sqrt())
        });
        if self.history.push(time, pose).is_err() {
            self.out_of_order += 1;
        }
        let estimated = Estimated {
            state: *state,
            read_at,
            time,
            stance,
            command,
            pose,
            position_sigma,
        };
        self.newest = Some(estimated);
        estimated
    }
}

/// A motion-capture frame's pose, body → world.
pub fn mocap_pose(frame: &MocapFrame) -> Isometry3 {
    let p = frame.position.map(Real::from);
    Isometry3::from_parts(
        Vector3::new(p[0], p[1], p[2]).into(),
        odometry::from_wxyz(frame.orientation),
    )
}

/// Level above the world origin, heading along x, the attitude filter's tilt, at the
/// height the feet hold the body (the mean over the four, on flat ground).
fn level_start(geometry: &RobotGeometry, state: &State) -> Isometry3 {
    let attitude = odometry::imu_orientation(state);
    let heading = odometry::attitude_alignment(&UnitQuaternion::identity(), &attitude);
    let rotation = heading * attitude;
    let feet = odometry::feet_in_body(geometry, state);
    let height = feet
        .iter()
        .map(|f| geometry.foot_radius - (rotation * f).z)
        .sum::<Real>()
        / feet.len() as Real;
    Isometry3::from_parts(Vector3::new(0.0, 0.0, height).into(), rotation)
}

#[cfg(test)]
mod tests {
    use super::*;
    use untether_core::kinematics::LITTLEDOG;
    use untether_core::protocol::{Message, golden};

    fn state_at(robot_time: u64) -> State {
        let Message::State(mut s) = golden::EXAMPLES[2].message else {
            unreachable!()
        };
        s.robot_time = robot_time;
        s
    }

    fn frame(x: f32) -> MocapFrame {
        MocapFrame {
            timestamp: 0,
            frame_number: 0,
            body_id: 1,
            position: [x, 0.0, 0.15],
            orientation: [1.0, 0.0, 0.0, 0.0],
        }
    }

    /// The filter starts at the robot's motion-capture pose; each state's pose is in
    /// the history at the state's robot time mapped onto the onboard clock (here the
    /// robot's clock is 3 s behind and the first state the least delayed), and a
    /// time outside the history says which side it fell on.
    #[test]
    fn poses_join_the_history_at_their_states_onboard_time() {
        let mut estimation = Estimation::new(LITTLEDOG, FusedParams::LITTLEDOG, 1);
        estimation.mocap(&frame(2.0));
        estimation.mocap(&MocapFrame {
            body_id: 2,
            ..frame(9.0)
        });
        let history = estimation.history();
        for (k, delay) in [(0u64, 200u64), (1, 5_000), (2, 900)] {
            let robot = 10_000 * (k + 1);
            let read = Instant::from_micros(3_000_000 + robot + delay);
            let e = estimation.state(&state_at(robot), read, [true; 4]);
            // The least delay, aged by the clocks' drift allowance (1 µs a tick).
            let off = e.time.micros() as i64 - (3_000_200 + robot) as i64;
            assert!((0..=2).contains(&off), "{k}: {off} µs");
        }
        assert!((estimation.start().unwrap().translation.vector.x - 2.0).abs() < 1e-6);
        let (newest, pose) = history.newest().unwrap();
        assert!(
            (3_030_200..=3_030_202).contains(&newest.micros()),
            "{newest:?}"
        );
        assert!((pose.translation.vector.x - 2.0).abs() < 0.01, "{pose:?}");
        assert!(history.at(Instant::from_micros(3_015_200)).is_ok());
        assert!(matches!(
            history.at(Instant::from_micros(3_000_000)),
            Err(HistoryError::BeforeOldest { .. })
        ));
        assert!(matches!(
            history.at(Instant::from_micros(4_000_000)),
            Err(HistoryError::AfterNewest { .. })
        ));
        let reported = estimation.newest().unwrap().body_pose();
        assert_eq!(reported.time, newest.micros());
        assert!(
            reported
                .position_sigma
                .iter()
                .all(|s| *s > 0.0 && *s < 0.01)
        );
    }

    /// A state is estimated with the command it echoes, if it was sent recently.
    #[test]
    fn a_state_takes_the_command_it_echoes() {
        let Message::Command(command) = golden::EXAMPLES[1].message else {
            unreachable!()
        };
        let mut estimation = Estimation::new(LITTLEDOG, FusedParams::LITTLEDOG, 1);
        estimation.command(&command);
        let mut state = state_at(10_000);
        state.command_echo = command.sequence;
        let e = estimation.state(&state, Instant::from_micros(10_000), [true; 4]);
        assert_eq!(e.command, Some(command));
        state.robot_time = 20_000;
        state.command_echo = command.sequence + 1;
        let e = estimation.state(&state, Instant::from_micros(20_000), [true; 4]);
        assert_eq!(e.command, None);
    }

    /// Without motion capture the filter starts level above the origin, at the
    /// height the legs hold the body.
    #[test]
    fn without_motion_capture_the_start_is_level_at_the_legs_height() {
        let mut estimation = Estimation::new(LITTLEDOG, FusedParams::LITTLEDOG, 1);
        estimation.state(&state_at(10_000), Instant::from_micros(10_000), [true; 4]);
        let start = estimation.start().unwrap();
        let p = start.translation.vector;
        assert!(p.x.abs() < 1e-9 && p.y.abs() < 1e-9, "{p:?}");
        assert!((0.05..0.25).contains(&p.z), "{p:?}");
    }
}
