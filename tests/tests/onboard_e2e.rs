//! `untether-hil` and `untether` as real processes talking UDP on 127.0.0.1, judged by
//! the HIL's ground truth.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use untether_core::protocol::{
    Behaviour, BehaviourKind, BehaviourRequest, Exercise, Faults, Gait, Message, Outcome, Walk,
};
use untether_tests::{Process, TruthRow, heading_change, read_truth};

fn temp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("untether-e2e-{}-{name}", std::process::id()))
}

fn scenario(file: &str) -> String {
    format!("{}/../hil/scenarios/{file}", env!("CARGO_MANIFEST_DIR"))
}

struct Trial {
    hil: Process,
    truth: PathBuf,
}

fn start_hil(scenario_path: &str, name: &str, seconds: u32) -> Trial {
    let truth = temp(&format!("{name}.csv"));
    let hil = Process::start(
        "untether-hil",
        &[
            "--scenario",
            scenario_path,
            "--robot-port",
            "0",
            "--mocap-port",
            "0",
            "--duration",
            &seconds.to_string(),
            "--truth",
            truth.to_str().unwrap(),
        ],
    );
    Trial { hil, truth }
}

fn untether(trial: &Trial, args: &[&str]) -> Process {
    let robot = trial
        .hil
        .address_after("robot link listens on udp ")
        .to_string();
    let mut all = vec!["run", "--robot", &robot, "--operator-port", "0"];
    all.extend_from_slice(args);
    Process::start("untether", &all)
}

/// Runs a plan to its end and returns the truth rows from when it began walking
/// (after `settle` seconds of simulated time).
fn plan_run(
    scenario_path: &str,
    name: &str,
    plan: &[&str],
    seconds: u32,
    settle: f64,
) -> Vec<TruthRow> {
    let trial = start_hil(scenario_path, name, seconds);
    let mut args = Vec::new();
    for item in plan {
        args.extend_from_slice(&["--behaviour", item]);
    }
    let mut onboard = untether(&trial, &args);
    let status = onboard
        .wait_for_exit(Duration::from_secs(u64::from(seconds)))
        .expect("the plan ends");
    assert!(status.success());
    std::thread::sleep(Duration::from_millis(1200)); // the truth log flushes each second
    let rows = read_truth(&trial.truth);
    let _ = std::fs::remove_file(&trial.truth);
    // From the settled stand to when untether left: the HIL's watchdog then crouches
    // the robot for good (another test's business).
    let rows: Vec<TruthRow> = rows.into_iter().filter(|r| r.time >= settle).collect();
    let end = rows
        .iter()
        .rposition(|r| r.faults & Faults::WATCHDOG.0 == 0)
        .map_or(0, |i| i + 1);
    rows[..end].to_vec()
}

#[test]
fn forty_crawl_steps_of_8_cm_go_3_2_m_straight() {
    let rows = plan_run(
        &scenario("flat.toml"),
        "forty",
        &["stand,for=2", "walk,gait=crawl,steps=40", "stand,for=1"],
        140,
        2.0,
    );
    let (a, b) = (rows.first().unwrap(), rows.last().unwrap());
    let ahead = b.position[0] - a.position[0];
    let heading = heading_change(&rows);
    eprintln!(
        "40 crawl steps: {ahead:.3} m ahead, {:.3} m aside, heading {heading:.1}°",
        b.position[1] - a.position[1]
    );
    assert!(rows.iter().all(|r| r.tilt < 0.5), "fell");
    assert!((ahead - 3.2).abs() <= 0.32, "went {ahead:.3} m");
    assert!(heading.abs() < 10.0, "turned {heading:.1}°");
}

#[test]
fn the_forty_steps_pass_with_10_percent_loss_and_5_ms_jitter() {
    let faulty = temp("faulty.toml");
    let link = "loss = 0.1\njitter_ms = 5.0\n";
    std::fs::write(
        &faulty,
        format!("name = \"faulty\"\n[link.to_robot]\n{link}[link.from_robot]\n{link}"),
    )
    .unwrap();
    let rows = plan_run(
        faulty.to_str().unwrap(),
        "faulty",
        &["stand,for=2", "walk,gait=crawl,steps=40", "stand,for=1"],
        140,
        2.0,
    );
    let _ = std::fs::remove_file(&faulty);
    let (a, b) = (rows.first().unwrap(), rows.last().unwrap());
    let ahead = b.position[0] - a.position[0];
    let heading = heading_change(&rows);
    eprintln!("40 crawl steps through a lossy link: {ahead:.3} m ahead, heading {heading:.1}°");
    assert!(rows.iter().all(|r| r.tilt < 0.5), "fell");
    assert!((ahead - 3.2).abs() <= 0.32, "went {ahead:.3} m");
    assert!(heading.abs() < 10.0, "turned {heading:.1}°");
}

#[test]
fn steering_turns_left_and_right_and_a_trot_stays_up() {
    for (steer, sign) in [("0.5", 1.0), ("-0.5", -1.0)] {
        let walk = format!("walk,gait=crawl,steps=20,steer={steer}");
        let rows = plan_run(
            &scenario("flat.toml"),
            &format!("steer{steer}"),
            &["stand,for=2", &walk, "stand,for=1"],
            80,
            2.0,
        );
        let turned = heading_change(&rows);
        eprintln!("steering {steer}: turned {turned:.1}° over 20 steps");
        assert!(rows.iter().all(|r| r.tilt < 0.5), "fell");
        assert!(sign * turned > 45.0, "steering {steer} turned {turned:.1}°");
    }
    let rows = plan_run(
        &scenario("flat.toml"),
        "trot",
        &[
            "stand,for=2",
            "walk,gait=trot,speed=0.1,for=20",
            "stand,for=1",
        ],
        40,
        2.0,
    );
    assert!(rows.last().unwrap().time > 22.0);
    assert!(
        rows.iter().all(|r| r.tilt < 0.5 && r.position[2] > 0.1),
        "the trot fell"
    );
}

fn ask(
    to: std::net::SocketAddr,
    behaviour: Behaviour,
    id: u32,
) -> (Outcome, BehaviourKind, Duration) {
    let started = Instant::now();
    let status = untether_shell::operator::request(
        to,
        &Message::Behaviour(BehaviourRequest {
            request_id: id,
            behaviour,
        }),
        Duration::from_secs(2),
    )
    .expect("the onboard computer answers");
    (status.outcome, status.behaviour, started.elapsed())
}

#[test]
fn operators_switch_behaviours_at_once_and_stop_crouches_from_every_one() {
    let trial = start_hil(&scenario("flat.toml"), "operator", 60);
    let onboard = untether(&trial, &[]);
    let to = onboard.address_after("operator listens on udp ");
    let walk = Behaviour::Walk(Walk {
        gait: Gait::Crawl,
        speed: 0.033,
        steering: 0.0,
    });
    let sway = Behaviour::Sway(Exercise {
        amplitude: 0.03,
        period: 2.0,
    });
    let wiggle = Behaviour::Wiggle(Exercise {
        amplitude: 1.0,
        period: 6.0,
    });
    let mut id = 0;
    for behaviour in [Behaviour::Stand, walk, sway, wiggle, Behaviour::Crouch] {
        id += 1;
        let (outcome, running, took) = ask(to, behaviour, id);
        // The reply leaves after the tick that switched: within two 10 ms ticks.
        assert_eq!((outcome, running), (Outcome::Accepted, behaviour.kind()));
        assert!(
            took < Duration::from_millis(20 + 30),
            "{behaviour:?} took {took:?}"
        );
        std::thread::sleep(Duration::from_secs(3));
        id += 1;
        let (outcome, running, _) = ask(to, Behaviour::Stop, id);
        assert_eq!((outcome, running), (Outcome::Accepted, BehaviourKind::Stop));
        std::thread::sleep(Duration::from_millis(3500));
        let last = *read_truth(&trial.truth).last().expect("truth rows");
        eprintln!(
            "stop after {behaviour:?}: body at {:.3} m, tilt {:.3}",
            last.position[2], last.tilt
        );
        assert!(
            last.position[2] > 0.07 && last.position[2] < 0.12 && last.tilt < 0.2,
            "{behaviour:?}: {last:?}"
        );
    }
    // A malformed operator datagram is refused with a reason.
    let socket = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    socket
        .set_read_timeout(Some(Duration::from_secs(1)))
        .unwrap();
    socket.send_to(b"walk please", to).unwrap();
    let mut reply = [0u8; 256];
    let (n, _) = socket.recv_from(&mut reply).expect("a refusal comes back");
    match untether_core::protocol::decode(&reply[..n]) {
        Ok(Message::Status(s)) => assert_eq!(
            s.outcome,
            Outcome::Refused(untether_core::protocol::Refusal::Malformed)
        ),
        other => panic!("{other:?}"),
    }
    drop(onboard);
    let _ = std::fs::remove_file(&trial.truth);
}

#[test]
fn killing_untether_makes_the_hils_watchdog_crouch_the_robot() {
    let trial = start_hil(&scenario("flat.toml"), "kill", 30);
    let mut onboard = untether(&trial, &["--behaviour", "stand"]);
    std::thread::sleep(Duration::from_secs(3));
    onboard.child.kill().unwrap();
    let killed_at = read_truth(&trial.truth).last().map_or(0.0, |r| r.time);
    std::thread::sleep(Duration::from_millis(3500));
    let rows = read_truth(&trial.truth);
    let after: Vec<&TruthRow> = rows.iter().filter(|r| r.time > killed_at).collect();
    let last = after.last().expect("rows after the kill");
    assert!(
        after.iter().any(|r| r.faults & Faults::WATCHDOG.0 != 0),
        "the watchdog never fired"
    );
    assert!(
        last.position[2] > 0.07 && last.position[2] < 0.12 && last.tilt < 0.2,
        "{last:?}"
    );
    let _ = std::fs::remove_file(&trial.truth);
}
