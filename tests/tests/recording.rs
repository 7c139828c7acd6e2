//! The recorded channels' schemas hold the messages written to them: the protocol's
//! golden examples through the core's views, checked by the same checker the
//! end-to-end tests apply to whole recordings.

use serde::Serialize;
use serde_json::Value;
use untether_core::protocol::{Message, golden};
use untether_recording::Channel;
use untether_recording::channels::{COMMAND, LOG, MOCAP, MOCAP_TRANSFORM, OPERATOR, STATE};
use untether_recording::foxglove::{FrameTransform, Log, Time};
use untether_recording::messages::OperatorExchange;
use untether_tests::recording::{Recording, check};

fn conforms<T: Serialize + schemars::JsonSchema>(channel: &Channel<T>, message: &T) {
    let schema = channel.schema();
    assert_eq!(schema["title"], channel.schema_name, "{}", channel.topic);
    let value = serde_json::to_value(message).unwrap();
    if let Err(why) = check(&schema, &value, channel.topic) {
        panic!("{why}");
    }
}

#[test]
fn protocol_messages_conform_to_their_channels_schemas() {
    for example in golden::EXAMPLES {
        match example.message {
            Message::State(mut s) => {
                conforms(&STATE, &s);
                s.ir_range = None;
                conforms(&STATE, &s);
            }
            Message::Command(c) => conforms(&COMMAND, &c),
            Message::Mocap(m) => {
                conforms(&MOCAP, &m);
                conforms(&MOCAP_TRANSFORM, &FrameTransform::from_mocap(&m));
            }
            Message::Status(reply) => {
                for behaviour in golden::EXAMPLES.iter().filter_map(|e| match e.message {
                    Message::Behaviour(b) => Some(b.behaviour),
                    _ => None,
                }) {
                    let exchange = OperatorExchange {
                        from: "127.0.0.1:9".into(),
                        request_id: 5,
                        behaviour: Some(behaviour),
                        refused: None,
                        reply,
                    };
                    conforms(&OPERATOR, &exchange);
                }
            }
            _ => {}
        }
    }
    let log = Log {
        timestamp: Time::from_micros(1),
        level: 2,
        message: "hello".into(),
        name: "untether".into(),
        file: "x.rs".into(),
        line: 3,
    };
    conforms(&LOG, &log);
}

/// What we write as `foxglove.*` also fits Foxglove's own published schema of that
/// name (`@foxglove/schemas`), so Foxglove's panels read it.
#[test]
fn foxglove_messages_fit_foxglove_s_own_schemas() {
    let official = untether_tests::recording::foxglove_schemas();
    let fits = |name: &str, value: Value| {
        let schema = official
            .get(name)
            .unwrap_or_else(|| panic!("Foxglove has no {name}"));
        if let Err(why) = check(schema, &value, name) {
            panic!("{why}");
        }
    };
    let Message::Mocap(frame) = golden::EXAMPLES[3].message else {
        unreachable!()
    };
    let transform = FrameTransform::from_mocap(&frame);
    fits(
        "foxglove.FrameTransform",
        serde_json::to_value(&transform).unwrap(),
    );
    let pose = untether_recording::foxglove::PoseInFrame::in_world(
        1_500_000,
        untether_recording::foxglove::Pose::from_wxyz([1.0, 2.0, 0.15], [1.0, 0.0, 0.0, 0.0]),
    );
    fits("foxglove.PoseInFrame", serde_json::to_value(&pose).unwrap());
    for level in 1..=5 {
        let log = Log {
            timestamp: Time::from_micros(1),
            level,
            message: "hello".into(),
            name: "untether".into(),
            file: "x.rs".into(),
            line: 3,
        };
        fits("foxglove.Log", serde_json::to_value(&log).unwrap());
    }
    // Every foxglove.* channel either program registers is one Foxglove defines.
    for channel in untether_recording::channels::ONBOARD
        .iter()
        .chain(&untether_recording::channels::HIL)
        .filter(|c| c.schema_name.starts_with("foxglove."))
    {
        assert!(
            official.contains_key(channel.schema_name),
            "{}",
            channel.topic
        );
    }
}

#[test]
fn the_schemas_refuse_what_their_types_do_not_allow() {
    let schema = STATE.schema();
    let Message::State(s) = golden::EXAMPLES[2].message else {
        unreachable!()
    };
    let good = serde_json::to_value(s).unwrap();
    assert!(check(&schema, &good, "s").is_ok());
    let mut short = good.clone();
    short["joint_angles"].as_array_mut().unwrap().pop();
    let mut extra = good.clone();
    extra["extra"] = Value::Bool(true);
    let mut missing = good.clone();
    missing.as_object_mut().unwrap().remove("faults");
    let mut wrong = good.clone();
    wrong["sequence"] = Value::from(1.5);
    let mut negative = good.clone();
    negative["robot_time"] = Value::from(-1);
    for bad in [short, extra, missing, wrong, negative] {
        assert!(check(&schema, &bad, "s").is_err(), "{bad}");
    }
}

/// Starts `untether-hil` on a shipped scenario on free ports, recording to `path`.
fn recording_hil(scenario: &str, path: &std::path::Path, more: &[&str]) -> untether_tests::Process {
    let scenario = untether_tests::trial::scenario(scenario);
    let mut args = vec!["--record", path.to_str().unwrap()];
    args.extend_from_slice(more);
    untether_tests::Process::hil(&scenario, &args)
}

/// A HIL run's recording: every channel holds messages that fit its schema, one
/// truth message per 10 ms tick, and the commands the robot accepted.
#[test]
fn a_hil_run_records_every_channel_with_its_ground_truth() {
    use std::time::{Duration, Instant};
    use untether_tests::{RobotLinkClient, command, joint_targets, stand_feet};

    let path = std::env::temp_dir().join(format!("untether-hil-rec-{}.mcap", std::process::id()));
    let mut hil = recording_hil("camera.toml", &path, &["--duration", "2"]);
    assert!(
        hil.first_line
            .contains(&format!("recording {}", path.display())),
        "{}",
        hil.first_line
    );
    let client = RobotLinkClient::new(hil.address_of(untether_core::banner::ROBOT_LINK)).unwrap();
    client.handshake().expect("the HIL answers");
    let targets = joint_targets(&stand_feet());
    let started = Instant::now();
    let mut sent = 0u32;
    while started.elapsed() < Duration::from_millis(1500) {
        sent += 1;
        client
            .send(&command(sent, u64::from(sent) * 10_000, targets))
            .unwrap();
        std::thread::sleep(Duration::from_millis(10));
    }
    let status = hil
        .wait_for_exit(Duration::from_secs(10))
        .expect("the HIL ends");
    assert!(status.success());

    let recording = Recording::read(&path);
    let counts = recording.counts();
    for channel in untether_recording::channels::HIL {
        assert!(
            counts.get(channel.topic).copied().unwrap_or(0) > 0,
            "nothing on {}: {counts:?}",
            channel.topic
        );
    }
    if let Err(why) = recording.check_schemas() {
        panic!("{why}");
    }
    let foxglove =
        untether_tests::recording::check_foxglove(&recording).unwrap_or_else(|why| panic!("{why}"));
    assert!(foxglove >= 400, "{foxglove} foxglove messages");
    assert_eq!(counts["/truth"], 200, "one truth per tick of 2 s");
    assert_eq!(counts["/truth/pose"], 200);
    assert_eq!(counts["/robot/state"], 200);
    let commands = counts["/robot/command"] as u32;
    assert!(
        commands > 100 && commands <= sent,
        "{commands} of {sent} commands"
    );
    // The robot (1) and the scenario's chessboard (2) are both tracked.
    let frames: std::collections::BTreeSet<&str> = recording
        .on("/mocap/tf")
        .map(|t| t["child_frame_id"].as_str().unwrap())
        .collect();
    assert_eq!(
        frames.into_iter().collect::<Vec<_>>(),
        ["mocap_body_1", "mocap_body_2"]
    );
    // The truth starts where the scenario puts the robot, standing.
    let first = recording.on("/truth").next().unwrap();
    assert!(first["position"][2].as_f64().unwrap() > 0.1, "{first}");
    // Every exposure of the camera, 15 a second, on the boom above the body.
    let exposures = counts["/truth/camera"];
    assert!(
        (29..=31).contains(&exposures),
        "{exposures} exposures in 2 s"
    );
    let exposure = recording.on("/truth/camera").next().unwrap();
    let height = exposure["position"][2].as_f64().unwrap();
    assert!(
        height > 0.25 && height < 0.35,
        "the camera at {height} m: {exposure}"
    );
    let _ = std::fs::remove_file(path);
}

/// The evaluation refuses what it cannot use, naming the file and what is missing.
#[test]
fn odometry_eval_names_what_is_wrong_with_a_recording() {
    let not_mcap = std::env::temp_dir().join(format!("untether-not-{}.mcap", std::process::id()));
    std::fs::write(&not_mcap, b"hello").unwrap();
    let hil_only = std::env::temp_dir().join(format!("untether-empty-{}.mcap", std::process::id()));
    {
        let file = std::io::BufWriter::new(std::fs::File::create(&hil_only).unwrap());
        let mut log = untether_hil::record::McapLog::new(file).unwrap();
        untether_hil::record::Recorder::finish(&mut log).unwrap();
    }
    for (path, says) in [
        (&not_mcap, "not a readable MCAP recording"),
        (&hil_only, "no robot states"),
    ] {
        let out = std::process::Command::new(untether_tests::binary("untether"))
            .args(["odometry", "eval", "--log"])
            .arg(path)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(
            err.contains(path.to_str().unwrap()) && err.contains(says),
            "{err}"
        );
    }
    let _ = std::fs::remove_file(not_mcap);
    let _ = std::fs::remove_file(hil_only);
}

/// Ctrl-C (SIGINT) ends `untether-hil` cleanly, its recording complete.
#[test]
fn an_interrupted_hil_closes_its_recording() {
    use std::time::Duration;
    use untether_tests::RobotLinkClient;
    let path = std::env::temp_dir().join(format!("untether-hil-int-{}.mcap", std::process::id()));
    let mut hil = recording_hil("flat.toml", &path, &[]);
    let client = RobotLinkClient::new(hil.address_of(untether_core::banner::ROBOT_LINK)).unwrap();
    client.handshake().expect("the HIL answers");
    std::thread::sleep(Duration::from_millis(500));
    let killed = std::process::Command::new("kill")
        .args(["-INT", &hil.child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let status = hil
        .wait_for_exit(Duration::from_secs(10))
        .expect("the HIL stops");
    assert!(status.success(), "{status}");
    // Read asserts a complete file: summary, schemas, every message readable.
    let recording = Recording::read(&path);
    assert!(recording.counts()["/truth"] > 10);
    let _ = std::fs::remove_file(path);
}
