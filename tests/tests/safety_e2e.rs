//! What `untether run` does when things go wrong, with `untether-hil` in real time
//! over UDP on 127.0.0.1: an operator's emergency stop, a robot that restarts, input
//! that is out of bounds, and where its log goes.

use std::time::Duration;

use untether_core::protocol::{
    Behaviour, BehaviourKind, BehaviourRequest, Faults, Message, Outcome, StatusQuery, golden,
};
use untether_recording::{Recording, channels};
use untether_tests::trial::{Onboard, Trial, scenario, temp};
use untether_tests::{Process, binary, read_truth};

fn ask(to: std::net::SocketAddr, message: &Message) -> untether_core::protocol::Status {
    untether_shell::operator::request(to, message, Duration::from_secs(2))
        .expect("the onboard computer answers")
}

fn query(to: std::net::SocketAddr) -> untether_core::protocol::Status {
    ask(to, &Message::StatusQuery(StatusQuery { request_id: 5 }))
}

fn golden_message(name: &str) -> Message {
    golden::EXAMPLES
        .iter()
        .find(|e| e.name == name)
        .expect("a golden vector")
        .message
}

#[test]
fn an_operators_estop_reaches_the_robot_latches_and_ends_commanding_until_released() {
    let trial = Trial::start(&scenario("flat.toml"), "estop", 40);
    let mut onboard = trial.untether(
        &Onboard::Host,
        &["--behaviour", "walk,gait=crawl", "--duration", "9"],
    );
    let to = onboard.address_of(untether_core::banner::OPERATOR);
    std::thread::sleep(Duration::from_secs(3));
    // The document's own golden Estop, as an implementation written from it sends.
    let stopped_ns = untether_recording::now_ns();
    let status = ask(to, &golden_message("estop"));
    assert_eq!(status.outcome, Outcome::Accepted);
    std::thread::sleep(Duration::from_secs(2));
    let status = query(to);
    assert!(status.faults.contains(Faults::ESTOP), "{status:?}");
    assert_eq!(status.behaviour, BehaviourKind::Idle);
    let walk = Message::Behaviour(BehaviourRequest {
        request_id: 9,
        behaviour: Behaviour::Stand,
    });
    assert_eq!(
        ask(to, &walk).outcome,
        Outcome::Refused(untether_core::protocol::Refusal::NotNow),
        "nothing starts while the estop is latched"
    );
    let released_ns = untether_recording::now_ns();
    assert_eq!(
        ask(to, &golden_message("release")).outcome,
        Outcome::Accepted
    );
    std::thread::sleep(Duration::from_millis(500));
    assert!(!query(to).faults.contains(Faults::ESTOP), "released");
    assert_eq!(ask(to, &walk).outcome, Outcome::Accepted);
    let exit = onboard
        .wait_for_exit(Duration::from_secs(20))
        .expect("the run ends");
    assert!(exit.success());
    std::thread::sleep(Duration::from_millis(1200));
    // The robot latched the estop within a tick or two of the operator's datagram.
    let rows = read_truth(&trial.truth);
    let first = rows
        .iter()
        .find(|r| r.faults & Faults::ESTOP.0 != 0)
        .expect("the robot latched the estop");
    assert!(
        rows.iter()
            .any(|r| r.time > first.time + 1.0 && r.faults & Faults::ESTOP.0 == 0)
    );
    // No command left the onboard computer between the estop and the release.
    let recording = Recording::open(&trial.recording).unwrap();
    let commands: Vec<u64> = recording
        .messages()
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.topic() == channels::COMMAND.topic)
        .map(|m| m.log_time())
        .collect();
    let during = commands
        .iter()
        .filter(|&&t| t > stopped_ns + 20_000_000 && t < released_ns)
        .count();
    assert!(commands.len() > 200);
    assert_eq!(during, 0, "commands sent while the estop was latched");
}

#[test]
fn a_robot_that_goes_quiet_and_restarts_is_held_stopped_and_greeted_again() {
    let mut first = Trial::start(&scenario("flat.toml"), "restart-a", 60);
    let robot = first.hil.address_of(untether_core::banner::ROBOT_LINK);
    let mut onboard = first.untether(&Onboard::Host, &["--behaviour", "stand", "--duration", "8"]);
    let to = onboard.address_of(untether_core::banner::OPERATOR);
    std::thread::sleep(Duration::from_secs(2));
    assert_eq!(query(to).behaviour, BehaviourKind::Stand);
    first.hil.child.kill().unwrap();
    let _ = first.hil.child.wait();
    std::thread::sleep(Duration::from_millis(1500));
    let quiet = query(to);
    assert!(
        quiet.link_loss > 0.9,
        "link loss {} with no state",
        quiet.link_loss
    );
    assert_eq!(
        quiet.behaviour,
        BehaviourKind::Stop,
        "stopped on a stale state"
    );
    // The robot comes back on the same port: a new session.
    let again = Process::start(
        "untether-hil",
        &[
            "--scenario",
            &scenario("flat.toml"),
            "--robot-port",
            &robot.port().to_string(),
            "--mocap-port",
            "0",
            "--camera-port",
            "0",
            "--duration",
            "30",
        ],
    );
    std::thread::sleep(Duration::from_secs(2));
    let back = query(to);
    assert_eq!(
        back.behaviour,
        BehaviourKind::Idle,
        "nothing commanded after a restart"
    );
    assert!(
        back.link_loss < 0.1,
        "states flow again: {}",
        back.link_loss
    );
    let stand = Message::Behaviour(BehaviourRequest {
        request_id: 3,
        behaviour: Behaviour::Stand,
    });
    assert_eq!(ask(to, &stand).outcome, Outcome::Accepted);
    let exit = onboard
        .wait_for_exit(Duration::from_secs(20))
        .expect("the run ends");
    assert!(exit.success());
    let summary = onboard.line_starting("untether: ").expect("a summary");
    assert!(summary.contains("robot restarts 1"), "{summary}");
    drop(again);
}

#[test]
fn durations_beyond_a_year_are_refused_with_a_reason() {
    for args in [
        ["--duration", "1e20", "--behaviour", "stand"],
        ["--duration", "5", "--behaviour", "stand,for=1e20"],
    ] {
        let output = std::process::Command::new(binary("untether"))
            .args(["run", "--robot", "127.0.0.1:9"])
            .args(args)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains("at most a year"), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{stderr}");
    }
}

#[test]
fn the_log_in_a_file_carries_no_colour_codes() {
    let trial = Trial::start(&scenario("flat.toml"), "colour", 20);
    let log = temp("colour.log");
    let robot = trial.hil.address_of(untether_core::banner::ROBOT_LINK);
    let mut command = std::process::Command::new(binary("untether"));
    command.args([
        "run",
        "--robot",
        &robot.to_string(),
        "--operator-port",
        "0",
        "--behaviour",
        "stand,for=2.5",
    ]);
    let mut onboard = Process::spawn_logging(command, std::fs::File::create(&log).unwrap());
    assert!(onboard.wait_for_exit(Duration::from_secs(20)).is_some());
    let text = std::fs::read_to_string(&log).unwrap();
    let _ = std::fs::remove_file(&log);
    assert!(text.contains("status: loop"), "{text}");
    assert!(!text.contains('\u{1b}'), "colour codes in a file: {text:?}");
}

#[test]
fn a_low_battery_ends_the_walk_at_its_cycle_and_crouches_and_refuses_walks() {
    // A battery that runs low a few seconds into the walk.
    let scenario = temp("low-battery.toml");
    std::fs::write(
        &scenario,
        "name = \"low battery\"\n[sensors.battery]\ncapacity_wh = 0.03\n",
    )
    .unwrap();
    let trial = Trial::start(scenario.to_str().unwrap(), "low-battery", 40);
    let onboard = trial.untether(&Onboard::Host, &["--behaviour", "walk,gait=crawl"]);
    let to = onboard.address_of(untether_core::banner::OPERATOR);
    let until = std::time::Instant::now() + Duration::from_secs(30);
    let mut walked = false;
    let status = loop {
        let status = query(to);
        walked |= status.behaviour == BehaviourKind::Walk;
        if status.faults.contains(Faults::LOW_BATTERY) && status.behaviour == BehaviourKind::Crouch
        {
            break status;
        }
        assert!(
            std::time::Instant::now() < until,
            "never crouched: {status:?}"
        );
        std::thread::sleep(Duration::from_millis(200));
    };
    let _ = std::fs::remove_file(&scenario);
    assert!(walked, "the walk ran before the battery went low");
    assert!(status.battery_voltage > 0.0);
    let walk = Message::Behaviour(BehaviourRequest {
        request_id: 4,
        behaviour: Behaviour::Walk(untether_core::protocol::Walk {
            gait: untether_core::protocol::Gait::Crawl,
            speed: 0.03,
            steering: 0.0,
        }),
    });
    assert_eq!(
        ask(to, &walk).outcome,
        Outcome::Refused(untether_core::protocol::Refusal::NotNow)
    );
    let stand = Message::Behaviour(BehaviourRequest {
        request_id: 5,
        behaviour: Behaviour::Stand,
    });
    assert_eq!(ask(to, &stand).outcome, Outcome::Accepted);
}
