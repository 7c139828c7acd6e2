//! The HIL's camera as the onboard computer meets it: `untether-hil --lockstep` on
//! the camera scenario, its frames read over TCP by the shell's stream source while
//! a scripted stand answers every state; judged by the HIL's recorded truth.

use std::collections::hash_map::DefaultHasher;
use std::hash::{Hash, Hasher};
use std::time::{Duration, Instant};

use untether_core::protocol::Message;
use untether_shell::camera::{CameraError, StreamCamera};
use untether_tests::recording::Recording;
use untether_tests::trial::{scenario, temp};
use untether_tests::{Process, RobotLinkClient, command, joint_targets, stand_feet};

/// A frame as compared: its counter, size and a hash of its pixels.
type Seen = (u32, u32, u32, u64);

/// Runs the camera scenario lock-step for `seconds` with `seed` and `camera` keys
/// added; every frame read, their arrival stamps, and the HIL's recording.
fn lockstep(
    seed: u64,
    seconds: u32,
    camera: &str,
    name: &str,
) -> (Vec<Seen>, Vec<u64>, std::path::PathBuf) {
    let file = temp(&format!("{name}.toml"));
    let text = std::fs::read_to_string(scenario("camera.toml")).unwrap();
    std::fs::write(&file, format!("{text}{camera}")).unwrap();
    let recording = temp(&format!("{name}.mcap"));
    let mut hil = Process::start(
        "untether-hil",
        &[
            "--scenario",
            file.to_str().unwrap(),
            "--lockstep",
            "--seed",
            &seed.to_string(),
            "--robot-port",
            "0",
            "--mocap-port",
            "0",
            "--camera-port",
            "0",
            "--duration",
            &seconds.to_string(),
            "--record",
            recording.to_str().unwrap(),
        ],
    );
    let _ = std::fs::remove_file(&file);
    let at = hil.address_of(untether_core::banner::CAMERA);
    let mut camera = StreamCamera::connect(at, Duration::from_secs(5)).expect("the camera stream");
    let client = RobotLinkClient::new(hil.address_of(untether_core::banner::ROBOT_LINK)).unwrap();
    client.handshake().expect("the HIL answers");
    let targets = joint_targets(&stand_feet());
    let mut frames = Vec::new();
    let mut arrivals = Vec::new();
    let mut sequence = 0;
    let deadline = Instant::now() + Duration::from_secs(120);
    while Instant::now() < deadline {
        match client.receive(Duration::from_millis(500)) {
            Some(Message::State(s)) => {
                // The tick's frames are written before its state; the stream ends
                // with the run.
                loop {
                    match camera.try_frame(0) {
                        Ok(Some(f)) => {
                            let mut h = DefaultHasher::new();
                            f.pixels.hash(&mut h);
                            frames.push((f.sequence, f.width, f.height, h.finish()));
                            arrivals.push(f.arrival_us);
                        }
                        Ok(None) | Err(CameraError::Ended { .. }) => break,
                        Err(e) => panic!("well-formed frames: {e}"),
                    }
                }
                sequence += 1;
                client
                    .send(&command(sequence, s.robot_time, targets))
                    .unwrap();
            }
            Some(_) => {}
            None => {
                if hil.child.try_wait().unwrap().is_some() {
                    break;
                }
            }
        }
    }
    let status = hil
        .wait_for_exit(Duration::from_secs(10))
        .expect("the HIL ends");
    assert!(status.success());
    (frames, arrivals, recording)
}

#[test]
fn lockstep_frames_repeat_bit_for_bit_and_come_as_the_truth_says() {
    let faults = "stale_probability = 0.1\ndrop_probability = 0.1\nfps = 30\n";
    let (a, arrived, recording) = lockstep(5, 3, faults, "camera-a");
    let (b, _, again) = lockstep(5, 3, faults, "camera-b");
    let (c, _, other) = lockstep(6, 3, faults, "camera-c");
    assert!(
        a.len() > 60,
        "{} frames in 3 s at 30 fps less drops",
        a.len()
    );
    assert_eq!(a, b, "the same seed, the same frames");
    assert_ne!(a, c, "another seed, other noise and faults");
    assert!(a.iter().all(|f| (f.1, f.2) == (640, 480)));
    // Each frame read is one the truth says went out, in its order: a fresh one, or
    // the older frame that replaced it.
    let recorded = Recording::read(&recording);
    let truth: Vec<serde_json::Value> = recorded.on("/truth/camera").cloned().collect();
    assert!(
        (89..=91).contains(&truth.len()),
        "{} exposures",
        truth.len()
    );
    let sent: Vec<u32> = truth
        .iter()
        .filter(|t| !t["delivered_us"].is_null())
        .map(|t| {
            t["replaced_by"]
                .as_u64()
                .unwrap_or_else(|| t["sequence"].as_u64().unwrap()) as u32
        })
        .collect();
    let read: Vec<u32> = a.iter().map(|f| f.0).collect();
    assert_eq!(read, sent[..read.len()], "frames as the truth sent them");
    // Each is stamped with the (robot) clock of its hand-over, to the µs: the
    // clock's offset from simulated time is the same for every frame.
    let delivered: Vec<u64> = truth
        .iter()
        .filter_map(|t| t["delivered_us"].as_u64())
        .collect();
    let offsets: Vec<i64> = arrived
        .iter()
        .zip(&delivered)
        .map(|(a, d)| *a as i64 - *d as i64)
        .collect();
    assert!(
        offsets.windows(2).all(|w| w[0] == w[1]) && offsets[0] > 0,
        "arrival stamps follow the hand-overs: {offsets:?}"
    );
    let dropped = truth.iter().filter(|t| t["delivered_us"].is_null()).count();
    let stale = truth.iter().filter(|t| !t["replaced_by"].is_null()).count();
    assert!(dropped > 0 && stale > 0, "{dropped} dropped, {stale} stale");
    for path in [recording, again, other] {
        let _ = std::fs::remove_file(path);
    }
}
