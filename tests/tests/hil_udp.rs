//! The HIL over real UDP sockets on 127.0.0.1, in-process (a thread runs the
//! server), driven by a scripted stand.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::thread;
use std::time::{Duration, Instant};

use untether_core::protocol::{self, Faults, Message, State};
use untether_hil::scenario::{LinkFaults, Scenario};
use untether_hil::server::{Pace, RunSummary, Server, ServerConfig};
use untether_hil::truth::TruthLog;
use untether_tests::{RobotLinkClient, command, joint_targets, shipped_scenario, stand_feet};

fn flat() -> Scenario {
    shipped_scenario("flat.toml")
}

struct Running {
    client: RobotLinkClient,
    handle: thread::JoinHandle<(RunSummary, Vec<u8>)>,
}

fn start(scenario: Scenario, seed: u64, pace: Pace, seconds: f64) -> Running {
    let config = ServerConfig {
        scenario,
        seed,
        pace,
        robot_addr: "127.0.0.1:0".parse().unwrap(),
        mocap_addr: "127.0.0.1:0".parse().unwrap(),
        camera_addr: "127.0.0.1:0".parse().unwrap(),
        duration: Some(seconds),
    };
    let mut server = Server::bind(&config).expect("binds on 127.0.0.1");
    let client = RobotLinkClient::new(server.robot_addr().unwrap()).unwrap();
    let handle = thread::spawn(move || {
        let mut truth = TruthLog::new(Vec::new()).unwrap();
        let summary = server
            .run(&Arc::new(AtomicBool::new(false)), &mut [&mut truth])
            .unwrap();
        (summary, truth.into_inner())
    });
    Running { client, handle }
}

/// Streams stand commands at 100 Hz for `seconds` (or until `stop_after`), and
/// collects the states that arrive with their arrival times.
fn stand_and_listen(client: &RobotLinkClient, seconds: f64, stop_after: f64) -> Vec<(f64, State)> {
    let targets = joint_targets(&stand_feet());
    let start = Instant::now();
    let mut states = Vec::new();
    let mut sequence = 0;
    let mut next_command = 0.0;
    while start.elapsed().as_secs_f64() < seconds {
        let t = start.elapsed().as_secs_f64();
        if t >= next_command && t < stop_after {
            sequence += 1;
            client
                .send(&command(sequence, (t * 1e6) as u64, targets))
                .unwrap();
            next_command += 0.01;
        }
        if let Some(Message::State(s)) = client.receive(Duration::from_millis(2)) {
            states.push((start.elapsed().as_secs_f64(), s));
        }
    }
    states
}

#[test]
fn handshake_then_states_at_100_hz_that_echo_the_commands() {
    let run = start(flat(), 1, Pace::Realtime, 3.0);
    let hello = run.client.handshake().expect("the HIL answers Hello");
    assert_eq!(hello.protocol_version, protocol::VERSION);
    assert_eq!(hello.peer, protocol::Peer::Robot);
    let states = stand_and_listen(&run.client, 2.0, 2.0);
    let (summary, _) = run.handle.join().unwrap();
    let span = states.last().unwrap().0 - states[0].0;
    let rate = (states.len() - 1) as f64 / span;
    assert!(rate > 90.0 && rate < 110.0, "{rate} Hz");
    assert!(
        states
            .windows(2)
            .all(|w| w[1].1.sequence == w[0].1.sequence + 1)
    );
    assert!(
        states
            .iter()
            .rev()
            .take(50)
            .all(|(_, s)| s.command_echo > 0 && s.faults == Faults::NONE)
    );
    assert!(summary.link.commands_accepted > 150, "{:?}", summary.link);
    assert_eq!(summary.link.stale_commands, 0);
}

#[test]
fn with_loss_and_jitter_states_still_arrive_at_75_hz_and_duplicates_and_reorders_are_recognised() {
    let mut scenario = flat();
    let faults = LinkFaults {
        loss: 0.2,
        jitter_ms: 5.0,
        duplicate: 0.05,
        reorder: 0.05,
        ..LinkFaults::default()
    };
    scenario.link.to_robot = faults.clone();
    scenario.link.from_robot = faults;
    let run = start(scenario, 2, Pace::Realtime, 6.0);
    assert!(
        run.client.handshake().is_some(),
        "handshake through a lossy link"
    );
    let states = stand_and_listen(&run.client, 5.0, 5.0);
    let (summary, _) = run.handle.join().unwrap();
    // Recognise by sequence number: a repeat is a duplicate, a drop below the
    // highest seen is a reorder; the rest are new states.
    let (mut newest, mut duplicates, mut reordered, mut unique) =
        (0u32, 0, 0, std::collections::BTreeSet::new());
    for (_, s) in &states {
        if !unique.insert(s.sequence) {
            duplicates += 1;
        } else if s.sequence < newest {
            reordered += 1;
        }
        newest = newest.max(s.sequence);
    }
    let span = states.last().unwrap().0 - states[0].0;
    let rate = unique.len() as f64 / span;
    eprintln!(
        "{rate:.1} Hz of new states, {duplicates} duplicates, {reordered} reordered; {:?}",
        summary.link
    );
    assert!(rate >= 75.0, "{rate} Hz");
    assert!(duplicates > 0 && reordered > 0);
    // The HIL recognised the command link's duplicates and reorders the same way.
    assert!(summary.link.stale_commands > 0);
    assert!(summary.to_robot.lost > 0 && summary.from_robot.lost > 0);
}

#[test]
fn garbage_truncated_and_wrong_version_datagrams_are_counted_and_dropped() {
    let run = start(flat(), 3, Pace::Realtime, 1.5);
    assert!(run.client.handshake().is_some());
    let mut frame = [0u8; protocol::MAX_FRAME];
    let good = protocol::encode(&command(1, 0, joint_targets(&stand_feet())), &mut frame)
        .unwrap()
        .to_vec();
    run.client.send_raw(b"definitely not a frame").unwrap();
    run.client.send_raw(&good[..good.len() - 3]).unwrap();
    run.client.send_raw(&[]).unwrap();
    let mut wrong_version = good.clone();
    wrong_version[2] = 9;
    let crc_at = wrong_version.len() - 4;
    let crc = protocol::crc32(&wrong_version[..crc_at]);
    wrong_version[crc_at..].copy_from_slice(&crc.to_le_bytes());
    run.client.send_raw(&wrong_version).unwrap();
    let mut unknown = wrong_version.clone();
    unknown[2] = protocol::VERSION;
    unknown[3] = 0x6f;
    let crc = protocol::crc32(&unknown[..crc_at]);
    unknown[crc_at..].copy_from_slice(&crc.to_le_bytes());
    run.client.send_raw(&unknown).unwrap();
    // The robot still takes a good command after all that.
    run.client.send_raw(&good).unwrap();
    let (summary, _) = run.handle.join().unwrap();
    let l = summary.link;
    // Each under the name docs/protocol.md gives it.
    assert_eq!(
        l.refused.to_string(),
        "truncated 2, bad magic 1, unknown kind 1, unsupported version 1",
        "{l:?}"
    );
    assert_eq!(l.commands_accepted, 1, "{l:?}");
}

#[test]
fn the_watchdog_crouches_the_robot_when_commands_stop_over_udp() {
    let run = start(flat(), 4, Pace::Realtime, 3.5);
    assert!(run.client.handshake().is_some());
    let states = stand_and_listen(&run.client, 3.3, 1.0);
    let (summary, truth) = run.handle.join().unwrap();
    assert!(summary.link.commands_accepted >= 90, "{:?}", summary.link);
    let last_echo_change = states
        .windows(2)
        .filter(|w| w[1].1.command_echo != w[0].1.command_echo)
        .map(|w| w[1].1.robot_time)
        .max()
        .expect("commands were echoed");
    // The first trip after the last command (a stalled client may have tripped
    // it earlier too, which a later command cleared).
    let tripped = states
        .iter()
        .find(|(_, s)| s.robot_time > last_echo_change && s.faults.contains(Faults::WATCHDOG))
        .map(|(_, s)| s.robot_time)
        .expect("the watchdog fired");
    let delay_ms = (tripped - last_echo_change) as f64 / 1000.0;
    assert!(
        delay_ms > 90.0 && delay_ms <= 120.0,
        "tripped {delay_ms} ms after the last command"
    );
    // Crouched, not fallen: by the truth log's last row.
    let text = String::from_utf8(truth).unwrap();
    let last: Vec<f64> = text
        .lines()
        .last()
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    let (z, qw, qx, qy) = (last[5], last[6], last[7], last[8]);
    let tilt = 2.0 * (qx * qx + qy * qy).sqrt().atan2(qw);
    assert!(z > 0.07 && z < 0.12, "body at {z} m");
    assert!(tilt < 0.2, "tilted {tilt} rad");
}

#[test]
fn lockstep_over_udp_is_bit_identical_for_a_seed_and_differs_for_another() {
    let run_once = |seed| {
        let run = start(flat(), seed, Pace::Lockstep, 2.0);
        assert!(run.client.handshake().is_some());
        let targets = joint_targets(&stand_feet());
        let mut states = Vec::new();
        let mut sequence = 0;
        let deadline = Instant::now() + Duration::from_secs(60);
        while states.len() < 200 && Instant::now() < deadline {
            if let Some(Message::State(s)) = run.client.receive(Duration::from_millis(500)) {
                states.push(s);
                sequence += 1;
                run.client
                    .send(&command(sequence, s.robot_time, targets))
                    .unwrap();
            }
        }
        let (summary, truth) = run.handle.join().unwrap();
        (states, truth, summary)
    };
    let (a, truth_a, summary) = run_once(21);
    let (b, truth_b, _) = run_once(21);
    let (c, _, _) = run_once(22);
    assert_eq!(a.len(), 200, "{:?}", summary.link);
    assert!(a == b && truth_a == truth_b, "same seed, different runs");
    assert!(a != c, "another seed, same states");
}

fn hello(version: u8, session: u32) -> Message {
    Message::Hello(protocol::Hello {
        protocol_version: version,
        peer: protocol::Peer::Onboard,
        session,
    })
}

/// The Hellos `client` gets within `wait`, and whether any state came.
fn listen(client: &RobotLinkClient, wait: Duration) -> (Vec<protocol::Hello>, bool) {
    let (mut hellos, mut states) = (Vec::new(), false);
    let until = Instant::now() + wait;
    while Instant::now() < until {
        match client.receive(Duration::from_millis(10)) {
            Some(Message::Hello(h)) => hellos.push(h),
            Some(Message::State(_)) => states = true,
            _ => {}
        }
    }
    (hellos, states)
}

#[test]
fn a_hello_of_another_version_is_answered_and_nothing_more() {
    let run = start(flat(), 5, Pace::Realtime, 1.0);
    run.client.send(&hello(protocol::VERSION + 1, 7)).unwrap();
    let (hellos, states) = listen(&run.client, Duration::from_millis(400));
    assert_eq!(hellos.len(), 1, "answered, so both versions can be named");
    assert_eq!(hellos[0].protocol_version, protocol::VERSION);
    assert!(!states, "no states for a peer of another version");
    run.client
        .send(&command(1, 0, joint_targets(&stand_feet())))
        .unwrap();
    let (summary, _) = run.handle.join().unwrap();
    assert_eq!(summary.link.commands_accepted, 0, "{:?}", summary.link);
    assert_eq!(summary.link.hellos_refused, 1);
}

#[test]
fn one_peer_commands_the_robot_and_only_it_releases_an_estop() {
    let run = start(flat(), 6, Pace::Realtime, 2.0);
    assert!(run.client.handshake().is_some());
    let targets = joint_targets(&stand_feet());
    run.client.send(&command(1, 0, targets)).unwrap();
    // A second computer says Hello while the first is heard from: refused.
    let intruder = RobotLinkClient::new(run.client.hil()).unwrap();
    intruder.send(&hello(protocol::VERSION, 9)).unwrap();
    let (hellos, states) = listen(&intruder, Duration::from_millis(200));
    assert!(hellos.is_empty() && !states, "a second peer is refused");
    intruder.send(&command(50, 0, targets)).unwrap();
    // Anyone may stop the robot.
    let estop = Message::Estop(protocol::Estop {
        sent_at: 0,
        source: protocol::Peer::Operator,
    });
    intruder.send(&estop).unwrap();
    let latched = |client: &RobotLinkClient| loop {
        if let Some(Message::State(s)) = client.receive(Duration::from_millis(500)) {
            break s.faults.contains(Faults::ESTOP);
        }
    };
    thread::sleep(Duration::from_millis(50));
    while run.client.receive(Duration::from_millis(1)).is_some() {}
    assert!(latched(&run.client), "the estop latched");
    // Neither a new Hello nor the intruder's release ends it; the peer's does.
    let release = Message::Release(protocol::Release {
        sent_at: 0,
        source: protocol::Peer::Onboard,
    });
    run.client.send(&hello(protocol::VERSION, 2)).unwrap();
    intruder.send(&release).unwrap();
    thread::sleep(Duration::from_millis(50));
    while run.client.receive(Duration::from_millis(1)).is_some() {}
    assert!(latched(&run.client), "still latched");
    run.client.send(&release).unwrap();
    thread::sleep(Duration::from_millis(50));
    while run.client.receive(Duration::from_millis(1)).is_some() {}
    assert!(!latched(&run.client), "released by its peer");
    let (summary, _) = run.handle.join().unwrap();
    let l = summary.link;
    assert_eq!((l.hellos_refused, l.estops, l.releases), (1, 1, 1), "{l:?}");
    assert_eq!(
        l.commands_accepted, 1,
        "the intruder's command was not taken"
    );
}

#[test]
fn the_motion_capture_subscriber_list_is_bounded() {
    let config = ServerConfig {
        scenario: flat(),
        seed: 7,
        pace: Pace::Realtime,
        robot_addr: "127.0.0.1:0".parse().unwrap(),
        mocap_addr: "127.0.0.1:0".parse().unwrap(),
        camera_addr: "127.0.0.1:0".parse().unwrap(),
        duration: Some(0.5),
    };
    let mut server = Server::bind(&config).unwrap();
    let mocap = server.mocap_addr().unwrap();
    let sockets: Vec<_> = (0..12)
        .map(|_| std::net::UdpSocket::bind("127.0.0.1:0").unwrap())
        .collect();
    for s in &sockets {
        s.send_to(b"subscribe", mocap).unwrap();
    }
    let summary = server
        .run(&Arc::new(AtomicBool::new(false)), &mut [])
        .unwrap();
    assert_eq!(
        summary.link.subscribers_refused,
        12 - untether_hil::server::MAX_SUBSCRIBERS as u64
    );
}
