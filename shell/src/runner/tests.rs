//! The loop against a robot that answers every command, without sockets.

use super::*;
use std::sync::Mutex;
use untether_core::protocol::{
    Behaviour, BehaviourRequest, Command, Faults, Message, State, golden,
};

use crate::link::LinkCounters;

/// A robot that streams the same state, one for each read of the link (the loop
/// reads it until it is empty), and keeps the commands.
struct MockLink {
    state: State,
    fresh: bool,
    commands: Arc<Mutex<Vec<Command>>>,
}

impl RobotLink for MockLink {
    fn send(&mut self, message: &Message) -> std::io::Result<()> {
        if let Message::Command(command) = message {
            self.commands.lock().unwrap().push(*command);
        }
        Ok(())
    }
    fn counters(&self) -> LinkCounters {
        LinkCounters::default()
    }
}

impl Source<State> for MockLink {
    fn try_receive(&mut self) -> std::io::Result<Option<State>> {
        self.fresh = !self.fresh;
        if self.fresh {
            self.state.sequence += 1;
            self.state.robot_time += 10_000;
            return Ok(Some(self.state));
        }
        Ok(None)
    }
}

/// A standing robot's link, and the commands it will have been sent.
fn standing_robot() -> (MockLink, Arc<Mutex<Vec<Command>>>) {
    let commands = Arc::new(Mutex::new(Vec::new()));
    let link = MockLink {
        state: standing_state(),
        fresh: false,
        commands: commands.clone(),
    };
    (link, commands)
}

fn standing_state() -> State {
    let Message::State(mut state) = golden::EXAMPLES[2].message else {
        unreachable!()
    };
    state.sequence = 0;
    state.faults = Faults::NONE;
    state
}

/// Without a recorder, every state is estimated before the controller runs: the
/// pose history fills at the states' robot times (a stepped run's onboard clock),
/// and the run ends with a pose.
#[test]
fn a_run_without_a_recorder_estimates_every_state() {
    let (mut link, commands) = standing_robot();
    let poses = PoseHistory::default();
    let io = Io {
        pace: Pace::Stepped,
        poses: poses.clone(),
        ..Io::robot(&mut link)
    };
    let plan = [crate::plan::parse_step("stand", &Config::default()).unwrap()];
    let stop = Arc::new(AtomicBool::new(false));
    let summary = run(
        &Config::default(),
        io,
        &plan,
        Some(Duration::from_secs(1)),
        &stop,
    )
    .unwrap();
    assert_eq!(summary.ticks, 100);
    let (newest, pose) = poses.newest().expect("poses");
    let first = standing_state().robot_time;
    assert_eq!(newest, Instant::from_micros(first + 100 * 10_000));
    assert!(poses.at(Instant::from_micros(first + 505_000)).is_ok());
    let reported = summary.pose.expect("the summary's pose");
    assert_eq!(reported.time, newest.micros());
    assert!((f64::from(reported.position[2]) - pose.translation.vector.z).abs() < 1e-6);
    assert_eq!(commands.lock().unwrap().len(), 100);
}

#[test]
fn an_operator_request_takes_effect_within_two_ticks() {
    let (mut link, commands) = standing_robot();
    let mut server = OperatorServer::bind("127.0.0.1:0".parse().unwrap()).unwrap();
    let to = server.local_addr().unwrap();
    let plan = [crate::plan::parse_step("stand", &Config::default()).unwrap()];
    let sent_after = Arc::new(Mutex::new(None));
    let (watch, mark) = (commands.clone(), sent_after.clone());
    let operator = std::thread::spawn(move || {
        while watch.lock().unwrap().len() < 50 {
            std::thread::sleep(Duration::from_millis(1));
        }
        // Record how many commands had gone out, then ask, all under the lock so
        // no tick slips between the two.
        let guard = watch.lock().unwrap();
        *mark.lock().unwrap() = Some(guard.len());
        let request = Message::Behaviour(BehaviourRequest {
            request_id: 5,
            behaviour: Behaviour::Crouch,
        });
        let mut buffer = [0u8; untether_core::protocol::MAX_FRAME];
        let frame = untether_core::protocol::encode(&request, &mut buffer).unwrap();
        let socket = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        socket.send_to(frame, to).unwrap();
        drop(guard);
    });
    let stop = Arc::new(AtomicBool::new(false));
    let io = Io {
        operator: Some(&mut server),
        ..Io::robot(&mut link)
    };
    run(
        &Config::default(),
        io,
        &plan,
        Some(Duration::from_secs(2)),
        &stop,
    )
    .unwrap();
    operator.join().unwrap();
    let before = sent_after.lock().unwrap().expect("the request was sent");
    let commands = commands.lock().unwrap();
    let crouch_kp = Config::default().gains.crouch.kp as f32;
    let switched = commands
        .iter()
        .position(|c| c.gains[0].kp == crouch_kp)
        .expect("switched to crouch");
    // The command at index `before` is the first tick after the request left.
    assert!(
        switched <= before + 1,
        "switched {} ticks after the request",
        switched + 1 - before
    );
}
