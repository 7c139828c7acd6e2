//! The links' handshakes, counters and refusals, against sockets on loopback.

use super::*;
use untether_core::protocol::{Error, golden};

/// A robot on 127.0.0.1 that the test drives datagram by datagram.
struct FakeRobot {
    socket: UdpSocket,
    peer: Option<SocketAddr>,
}

impl FakeRobot {
    fn new() -> FakeRobot {
        let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
        socket
            .set_read_timeout(Some(Duration::from_secs(5)))
            .unwrap();
        FakeRobot { socket, peer: None }
    }

    /// Waits for a Hello and answers it with `session`.
    fn greet(&mut self, session: u32) {
        let mut buffer = [0u8; MAX_FRAME];
        loop {
            let (len, from) = self.socket.recv_from(&mut buffer).expect("a Hello");
            if let Ok(Message::Hello(_)) = protocol::decode(&buffer[..len]) {
                self.peer = Some(from);
                break;
            }
        }
        self.send(&Message::Hello(Hello {
            protocol_version: VERSION,
            peer: Peer::Robot,
            session,
        }));
    }

    fn send_raw(&self, bytes: &[u8]) {
        self.socket.send_to(bytes, self.peer.unwrap()).unwrap();
    }

    fn send(&self, message: &Message) {
        let mut buffer = [0u8; MAX_FRAME];
        self.send_raw(protocol::encode(message, &mut buffer).unwrap());
    }

    fn state(&self, sequence: u32) {
        self.send(&Message::State(state(sequence)));
    }
}

fn state(sequence: u32) -> State {
    let Message::State(mut s) = golden::EXAMPLES[2].message else {
        unreachable!()
    };
    s.sequence = sequence;
    s
}

/// A state frame with a zero orientation quaternion, written past the encoder.
fn zero_quaternion_frame(sequence: u32) -> Vec<u8> {
    let mut buffer = [0u8; MAX_FRAME];
    let mut frame = protocol::encode(&Message::State(state(sequence)), &mut buffer)
        .unwrap()
        .to_vec();
    let one = 1.0f32.to_le_bytes();
    // The orientation [1, 0, 0, 0] is the first 1.0 after the joint angles.
    let at = (6 + 30..frame.len())
        .find(|&i| frame[i..i + 4] == one)
        .unwrap();
    frame[at..at + 4].copy_from_slice(&0.0f32.to_le_bytes());
    let crc_at = frame.len() - 4;
    let crc = protocol::crc32(&frame[..crc_at]);
    frame[crc_at..].copy_from_slice(&crc.to_le_bytes());
    frame
}

/// Reads states until `count` have come (or 5 s pass).
fn read(link: &mut UdpRobotLink, count: usize) -> Vec<State> {
    read_for(link, count, Duration::from_secs(5))
}

/// Reads states until `count` have come or `wait` passes.
fn read_for(link: &mut UdpRobotLink, count: usize, wait: Duration) -> Vec<State> {
    let mut states = Vec::new();
    let until = Instant::now() + wait;
    while states.len() < count && Instant::now() < until {
        match link.try_receive().unwrap() {
            Some(s) => states.push(s),
            None => std::thread::sleep(Duration::from_millis(1)),
        }
    }
    states
}

fn connect(robot: &mut FakeRobot, session: u32) -> UdpRobotLink {
    let at = robot.socket.local_addr().unwrap();
    let handshake = std::thread::scope(|scope| {
        let link = scope.spawn(|| UdpRobotLink::connect(at, Duration::from_secs(5), 1));
        robot.greet(session);
        link.join().unwrap()
    });
    handshake.unwrap()
}

#[test]
fn every_refused_datagram_is_counted_by_its_reason() {
    let mut robot = FakeRobot::new();
    let mut link = connect(&mut robot, 7);
    robot.state(1);
    robot.send_raw(&zero_quaternion_frame(2));
    for _ in 0..10 {
        robot.send_raw(b"not a frame at all");
    }
    robot.send(&golden::EXAMPLES[1].message); // a command: not for us
    robot.state(3);
    let states = read(&mut link, 2);
    assert_eq!(
        states.iter().map(|s| s.sequence).collect::<Vec<_>>(),
        [1, 3]
    );
    let c = link.counters();
    assert_eq!(c.refused.get(Error::NonUnitOrientation), 1);
    assert_eq!(c.refused.get(Error::BadMagic), 10);
    assert_eq!(c.refused.total(), 11);
    assert_eq!(c.unexpected, 1);
    assert_eq!(c.missing, 1, "the refused state is a gap");
}

#[test]
fn a_robot_restart_is_noticed_and_its_states_count_afresh() {
    let mut robot = FakeRobot::new();
    let mut link = connect(&mut robot, 7);
    for k in 100..110 {
        robot.state(k);
    }
    assert_eq!(read(&mut link, 10).len(), 10);
    assert!(!link.take_restart());
    // The robot restarts and streams from 1 without being greeted: old numbers
    // in a row make the link say Hello, and the new session is a restart.
    for k in 1..=RESTART_STALE {
        robot.state(k);
    }
    let none = read_for(&mut link, 1, REHELLO + Duration::from_millis(50));
    assert!(none.is_empty(), "below the newest: stale");
    robot.greet(8);
    robot.state(RESTART_STALE + 1);
    let states = read(&mut link, 1);
    assert_eq!(states.len(), 1, "taken after the restart");
    assert!(link.take_restart());
    assert_eq!(link.counters().restarts, 1);
    // A robot gone quiet is greeted again, and the same session is no restart.
    std::thread::sleep(REHELLO + Duration::from_millis(20));
    assert!(read_for(&mut link, 1, Duration::from_millis(50)).is_empty());
    robot.greet(8);
    robot.state(RESTART_STALE + 2);
    assert_eq!(read(&mut link, 1).len(), 1);
    assert!(!link.take_restart());
}
