//! `untether-hil` and `untether` as real processes talking UDP on 127.0.0.1, judged by
//! the HIL's ground truth.

use std::time::{Duration, Instant};

use untether_core::protocol::{
    Behaviour, BehaviourKind, BehaviourRequest, Exercise, Faults, Gait, Message, Outcome, Walk,
};
use untether_tests::recording::Recording;
use untether_tests::trial::{
    FORTY_STEPS, Onboard, Trial, assert_forty_steps, plan_run, scenario, temp,
};
use untether_tests::{TruthRow, heading_change, read_truth};

#[test]
fn forty_crawl_steps_of_8_cm_go_3_2_m_straight() {
    // Every estimator recorded: the fused one live, the others off the loop.
    let config = temp("forty.toml");
    std::fs::write(
        &config,
        "[odometry]\nrecorded = [\"naive\", \"rolling\", \"kinodynamic\", \"kinodynamic_euler\"]\n",
    )
    .unwrap();
    let walked = plan_run(
        &Onboard::Host,
        &scenario("flat.toml"),
        "forty",
        &FORTY_STEPS,
        &["--config", config.to_str().unwrap()],
        140,
        2.0,
    );
    let _ = std::fs::remove_file(&config);
    let (ahead, aside, heading) = assert_forty_steps(&walked.rows);
    eprintln!("40 crawl steps: {ahead:.3} m ahead, {aside:.3} m aside, heading {heading:.1}°");
    check_recording(&walked.trial, 40);
    check_odometry_eval(&walked.trial);
}

/// `untether odometry eval --json` on the walk's recording: one JSON object with
/// every estimator, the thesis's ordering of naive and rolling.
fn check_odometry_eval(trial: &Trial) {
    let plot = trial.recording.with_extension("png");
    let v = untether_tests::odometry_eval(&[
        "--log".as_ref(),
        trial.recording.as_ref(),
        "--plot".as_ref(),
        plot.as_ref(),
    ]);
    eprintln!("odometry eval: {v}");
    assert_eq!(v["steps"], 40);
    let distance = v["distance_m"].as_f64().unwrap();
    assert!((distance - 3.2).abs() < 0.5, "{distance}");
    let naive = v["final_error_m"]["naive"].as_f64().unwrap();
    let rolling = v["final_error_m"]["rolling"].as_f64().unwrap();
    assert!(rolling < naive, "rolling {rolling}, naive {naive}");
    let drift = v["drift_percent"]["rolling"].as_f64().unwrap();
    assert!((drift - 100.0 * rolling / distance).abs() < 1e-9);
    // The figure: a PNG of a plausible size (curves and text drawn).
    let png = std::fs::read(&plot).expect("the plot was written");
    let _ = std::fs::remove_file(&plot);
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"), "not a PNG");
    assert!(png.len() > 20_000, "{} bytes", png.len());
}

/// The onboard computer's recording of a walk: every channel holds messages, each
/// message fits its schema, and the controller's channel shows the gait's stance
/// sets and all `steps` cycles.
fn check_recording(trial: &Trial, steps: u64) {
    let recording = Recording::read(&trial.recording);
    let counts = recording.counts();
    eprintln!("recording {}: {counts:?}", trial.recording.display());
    for channel in untether_recording::channels::ONBOARD {
        assert!(
            recording.schemas.contains_key(channel.topic),
            "{} not registered",
            channel.topic
        );
        // The trial has no camera (camera_e2e records one), so no map and no
        // navigation either (mapping_hil, navigate_eval).
        let camera_fed = ["/camera/", "/map", "/plan/"];
        assert!(
            camera_fed.iter().any(|p| channel.topic.starts_with(p))
                || counts.get(channel.topic).copied().unwrap_or(0) > 0,
            "nothing on {}",
            channel.topic
        );
    }
    if let Err(why) = recording.check_schemas() {
        panic!("{why}");
    }
    if let Err(why) = untether_tests::recording::check_foxglove(&recording) {
        panic!("{why}");
    }
    let (states, commands) = (counts["/robot/state"], counts["/robot/command"]);
    assert!(
        commands > 9000 && states + 100 > commands,
        "{states} states, {commands} commands"
    );
    // Motion capture runs at 120 Hz, the loop at 100 Hz.
    assert!(counts["/mocap"] > commands, "{counts:?}");
    let walking: Vec<&serde_json::Value> = recording
        .on("/controller")
        .filter(|c| c["behaviour"] == "Walk" && !c["phase"].is_null())
        .collect();
    let three_down = walking
        .iter()
        .filter(|c| {
            c["stance"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|s| **s == true)
                .count()
                == 3
        })
        .count();
    assert!(
        three_down > walking.len() / 4,
        "{three_down} of {} ticks with a foot in flight",
        walking.len()
    );
    let cycles = walking.iter().filter_map(|c| c["cycle"].as_u64()).max();
    assert_eq!(cycles, Some(steps), "cycles completed while walking");
    // Every state was estimated, live (fused) or off the loop (the others), started
    // at the motion capture's pose, and the fused one ends near the truth.
    for channel in untether_recording::channels::ODOMETRY {
        let n = counts[channel.topic];
        assert_eq!(n, states, "{n} on {} for {states} states", channel.topic);
    }
    let last_mocap = recording
        .on("/mocap")
        .filter(|f| f["body_id"] == 1)
        .last()
        .unwrap();
    let truth_end: [f64; 3] = std::array::from_fn(|i| last_mocap["position"][i].as_f64().unwrap());
    let fused = &recording.on("/odometry/fused").last().unwrap()["pose"]["position"];
    let fused_end = ["x", "y", "z"].map(|k| fused[k].as_f64().unwrap());
    let off = (0..3)
        .map(|i| (fused_end[i] - truth_end[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    eprintln!("recorded fused estimate ends {off:.3} m from the motion capture");
    assert!(
        off < 0.25,
        "fused estimate {fused_end:?}, truth {truth_end:?}"
    );
    let exchange = recording.on("/operator").next().unwrap();
    assert_eq!(exchange["request_id"], 77);
    assert_eq!(exchange["reply"]["outcome"], "Accepted");
    assert!(
        recording
            .on("/log")
            .any(|l| l["message"].as_str().unwrap().starts_with("status: loop")),
        "the status lines are in the log"
    );
}

#[test]
fn the_forty_steps_pass_with_10_percent_loss_and_5_ms_jitter() {
    let faulty = temp("faulty.toml");
    let link = "loss = 0.1\njitter_ms = 5.0\ncorrupt = 0.01\n";
    std::fs::write(
        &faulty,
        format!("name = \"faulty\"\n[link.to_robot]\n{link}[link.from_robot]\n{link}"),
    )
    .unwrap();
    let walked = plan_run(
        &Onboard::Host,
        faulty.to_str().unwrap(),
        "faulty",
        &FORTY_STEPS,
        &[],
        140,
        2.0,
    );
    let _ = std::fs::remove_file(&faulty);
    let (ahead, _, heading) = assert_forty_steps(&walked.rows);
    eprintln!("40 crawl steps through a lossy link: {ahead:.3} m ahead, heading {heading:.1}°");
    // The corrupted states were refused and counted by reason, not lost unseen.
    let summary = &walked.summary;
    let refused = summary
        .split("datagrams refused: ")
        .nth(1)
        .and_then(|rest| rest.split(", unexpected").next())
        .unwrap_or_else(|| panic!("no refusals in {summary:?}"));
    assert!(refused != "none", "{summary}");
}

#[test]
fn steering_turns_left_and_right_and_a_trot_stays_up() {
    for (steer, sign) in [("0.5", 1.0), ("-0.5", -1.0)] {
        let walk = format!("walk,gait=crawl,steps=20,steer={steer}");
        let rows = plan_run(
            &Onboard::Host,
            &scenario("flat.toml"),
            &format!("steer{steer}"),
            &["stand,for=2", &walk, "stand,for=1"],
            &[],
            80,
            2.0,
        )
        .rows;
        let turned = heading_change(&rows);
        eprintln!("steering {steer}: turned {turned:.1}° over 20 steps");
        assert!(rows.iter().all(|r| r.tilt < 0.5), "fell");
        assert!(sign * turned > 45.0, "steering {steer} turned {turned:.1}°");
    }
    let rows = plan_run(
        &Onboard::Host,
        &scenario("flat.toml"),
        "trot",
        &[
            "stand,for=2",
            "walk,gait=trot,speed=0.1,for=20",
            "stand,for=1",
        ],
        &[],
        40,
        2.0,
    )
    .rows;
    assert!(rows.last().unwrap().time > 22.0);
    assert!(
        rows.iter().all(|r| r.tilt < 0.5 && r.position[2] > 0.1),
        "the trot fell"
    );
    let ahead = rows.last().unwrap().position[0] - rows[0].position[0];
    eprintln!("trot, 20 s at 0.1 m/s as processes: {ahead:.3} m ahead");
    assert!(
        ahead > 1.5 && ahead < 2.4,
        "the trot went {ahead:.3} m, not 2 m"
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
    let trial = Trial::start(&scenario("flat.toml"), "operator", 60);
    let onboard = trial.untether(&Onboard::Host, &[]);
    let to = onboard.address_of(untether_core::banner::OPERATOR);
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
        // The reply leaves after the tick that switched (two 10 ms ticks at most):
        // at once, not at the end of a gait cycle or an exercise's period (seconds).
        // The bound is the behaviour's, with room for a loaded machine's scheduling.
        assert_eq!((outcome, running), (Outcome::Accepted, behaviour.kind()));
        assert!(
            took < Duration::from_millis(500),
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
}

#[test]
fn killing_untether_makes_the_hils_watchdog_crouch_the_robot() {
    let trial = Trial::start(&scenario("flat.toml"), "kill", 30);
    let mut onboard = trial.untether(&Onboard::Host, &["--behaviour", "stand"]);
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
}
