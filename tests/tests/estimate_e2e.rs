//! The pose estimate inside the onboard program: `untether run --no-record`, paced by
//! `untether-hil --lockstep`, walks the thesis's 40 crawl steps, and the pose its
//! status reply carries is judged by the HIL's ground truth at the same robot time.

use std::time::{Duration, Instant};

use untether_core::protocol::{BehaviourKind, Message, Status, StatusQuery};
use untether_tests::trial::{scenario, temp};
use untether_tests::{Process, read_truth};

fn status(to: std::net::SocketAddr, id: u32) -> Status {
    untether_shell::operator::request(
        to,
        &Message::StatusQuery(StatusQuery { request_id: id }),
        Duration::from_secs(2),
    )
    .expect("the onboard computer answers")
}

#[test]
fn forty_steps_unrecorded_end_with_a_status_pose_on_the_truth() {
    let truth = temp("estimate.csv");
    let scenario = scenario("flat.toml");
    let mut hil = Process::hil(
        &scenario,
        &[
            "--lockstep",
            "--seed",
            "2",
            "--no-record",
            "--truth",
            truth.to_str().unwrap(),
        ],
    );
    let robot = hil
        .address_of(untether_core::banner::ROBOT_LINK)
        .to_string();
    let mocap = hil.address_of(untether_core::banner::MOCAP).to_string();
    let mut onboard = Process::start(
        "untether",
        &[
            "run",
            "--robot",
            &robot,
            "--mocap",
            &mocap,
            "--pace",
            "robot",
            "--operator-port",
            "0",
            "--no-record",
            "--behaviour",
            "stand,for=2",
            "--behaviour",
            "walk,gait=crawl,steps=40",
            "--behaviour",
            "stand",
        ],
    );
    assert!(
        onboard.first_line.contains("recording off"),
        "{}",
        onboard.first_line
    );
    let to = onboard.address_of(untether_core::banner::OPERATOR);

    // Until the walk is over: the plan's last stand runs.
    let started = Instant::now();
    let mut walked = false;
    let mut id = 0;
    loop {
        id += 1;
        let s = status(to, id);
        walked |= s.behaviour == BehaviourKind::Walk;
        if walked && s.behaviour == BehaviourKind::Stand {
            break;
        }
        assert!(
            started.elapsed() < Duration::from_secs(300),
            "the walk did not end: {s:?}"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    let pose = status(to, id + 1).pose.expect("a pose in the status");

    // The console prints it.
    let ctl = std::process::Command::new(untether_tests::binary("untether"))
        .args(["ctl", "--to", &to.to_string(), "status"])
        .output()
        .unwrap();
    let printed = String::from_utf8_lossy(&ctl.stdout);
    assert!(
        ctl.status.success() && printed.contains("pose x "),
        "{printed}"
    );

    // Stop both (the HIL closes its truth log) and find the truth at the pose's
    // time: paced by the robot, the onboard clock is the robot's.
    for p in [&mut onboard, &mut hil] {
        let _ = std::process::Command::new("kill")
            .args(["-INT", &p.child.id().to_string()])
            .status();
        p.wait_for_exit(Duration::from_secs(10)).expect("it stops");
    }
    let rows = read_truth(&truth);
    let _ = std::fs::remove_file(&truth);
    let row = rows
        .iter()
        .find(|r| r.robot_time_us == pose.time)
        .unwrap_or_else(|| panic!("no truth row at {} µs", pose.time));
    let start = rows.first().expect("truth rows").position;
    let travelled = (row.position[0] - start[0]).hypot(row.position[1] - start[1]);
    let error: f64 = (0..3)
        .map(|i| (f64::from(pose.position[i]) - row.position[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    let [w, x, y, z] = pose.orientation.map(f64::from);
    let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
    let heading = (yaw - row.yaw + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
        - std::f64::consts::PI;
    eprintln!(
        "status pose after {travelled:.3} m: {:.1} cm from the truth ({:.2} %), heading {:+.2}°, σ {:?} m",
        100.0 * error,
        100.0 * error / travelled,
        heading.to_degrees(),
        pose.position_sigma
    );
    assert!(travelled > 3.0, "walked {travelled:.3} m");
    // The fused filter ends the evaluation's flat runs within 2 cm, its track turned
    // to the stand's mean heading; live, it starts at one motion-capture frame,
    // whose heading is good to about 0.4° (2 cm sideways at 3.2 m).
    assert!(error < 0.04, "{:.1} cm off", 100.0 * error);
    assert!(heading.abs().to_degrees() < 1.0, "heading {heading}");
}
