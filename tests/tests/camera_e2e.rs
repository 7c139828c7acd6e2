//! The HIL's camera as the onboard computer meets it: `untether-hil --lockstep` on
//! the camera scenario, its frames read over TCP by the shell's stream source while
//! a scripted stand answers every state; judged by the HIL's recorded truth.

use std::collections::hash_map::DefaultHasher;
use std::hash::{Hash, Hasher};
use std::time::{Duration, Instant};

use untether_core::protocol::Message;
use untether_shell::camera::{CameraError, StreamCamera};
use untether_tests::calibrations::default_camera;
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
    let mut hil = Process::hil(
        file.to_str().unwrap(),
        &[
            "--lockstep",
            "--seed",
            &seed.to_string(),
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

/// A camera run's files: `untether run --camera` against the HIL on the
/// compensation scenario (one frame in ten stale), lock-step or in real time, with
/// the default camera's true calibrations; its recording, the HIL's, its summary.
struct CameraRun {
    recorded: Recording,
    truth: Recording,
    summary: String,
}

fn camera_run(lockstep: bool) -> CameraRun {
    // Each run its own files: the two tests run at once.
    let tag = if lockstep { "lockstep" } else { "realtime" };
    // The default camera's true calibrations, as the three `calibrate` commands
    // write them.
    let files = default_camera(&format!("run-{tag}"), "record_hz = 2.0\n");
    let truth_file = temp(&format!("run-{tag}-camera-hil.mcap"));
    let mut extra = vec!["--record", truth_file.to_str().unwrap()];
    if lockstep {
        extra.push("--lockstep");
    }
    let hil = Process::hil(&scenario("compensation.toml"), &extra);
    let camera = format!("tcp:{}", hil.address_of(untether_core::banner::CAMERA));
    let record = temp(&format!("run-{tag}-camera.mcap"));
    let mut args = hil.run_against(if lockstep { "robot" } else { "wall" });
    args.extend(
        [
            "--config",
            files.config.to_str().unwrap(),
            "--record",
            record.to_str().unwrap(),
            "--behaviour",
            "stand,for=4",
        ]
        .map(String::from),
    );
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let mut run = Process::start("untether", &args);
    assert!(
        run.first_line.contains(&format!("camera {camera},")),
        "{}",
        run.first_line
    );
    let status = run
        .wait_for_exit(Duration::from_secs(120))
        .expect("the run ends");
    assert!(status.success());
    let summary = run
        .line_starting("untether: camera: ")
        .expect("the camera's summary");
    // The HIL's recording closes when it is stopped as Ctrl-C would.
    hil.terminate();

    let run = CameraRun {
        recorded: Recording::read(&record),
        truth: Recording::read(&truth_file),
        summary,
    };
    for file in [truth_file, record] {
        let _ = std::fs::remove_file(file);
    }
    run
}

/// Each received frame beside the truth of the hand-over it was, in order, by the
/// counter each hand-over carried (a stale duplicate its old one).
fn against_truth(run: &CameraRun) -> Vec<(serde_json::Value, serde_json::Value)> {
    let mut delivered: Vec<&serde_json::Value> = run
        .truth
        .on("/truth/camera")
        .filter(|t| !t["delivered_us"].is_null())
        .collect();
    delivered.sort_by_key(|t| t["delivered_us"].as_u64());
    let carried = |t: &serde_json::Value| {
        t["replaced_by"]
            .as_u64()
            .unwrap_or_else(|| t["sequence"].as_u64().unwrap())
    };
    // Each received frame is the next hand-over that carried its counter: frames
    // the reader was not yet connected for, or dropped while busy, are passed over.
    let mut next = 0;
    let mut paired = Vec::new();
    for frame in run.recorded.on("/camera/frame") {
        let counter = frame["sequence"].as_u64().unwrap();
        let Some(k) = (next..delivered.len()).find(|&k| carried(delivered[k]) == counter) else {
            panic!("frame {counter} was never handed over: {frame}");
        };
        paired.push((frame.clone(), delivered[k].clone()));
        next = k + 1;
    }
    paired
}

/// `untether run --camera` against the lock-step HIL with the thesis's stale
/// frames: every frame is paired with the pose of its exposure (its arrival less
/// the 60 ms lag) or left out as stale, as the HIL's truth says it is; the frames,
/// the calibration and the camera's pose are recorded as Foxglove reads them.
#[test]
fn untether_run_pairs_and_records_the_camera() {
    let run = camera_run(true);
    let (recorded, summary) = (&run.recorded, &run.summary);
    let paired = against_truth(&run);
    let frames: Vec<&serde_json::Value> = paired.iter().map(|(f, _)| f).collect();
    assert!(frames.len() >= 55, "4 s at 15 fps: {} frames", frames.len());
    let (mut stale, mut posed) = (0, 0);
    for (frame, t) in &paired {
        let is_stale = !t["replaced_by"].is_null();
        assert_eq!(
            frame["outcome"] == "stale",
            is_stale,
            "{frame} against the truth {t}"
        );
        stale += usize::from(is_stale);
        if frame["outcome"] == "posed" {
            posed += 1;
            let error =
                frame["exposure_us"].as_i64().unwrap() - t["exposure_robot_time"].as_i64().unwrap();
            assert!(error.abs() <= 10_000, "exposure {error} µs off: {frame}");
            let z = frame["camera"]["position"]["z"].as_f64().unwrap();
            assert!(z > 0.25 && z < 0.35, "the camera on its boom: {frame}");
        }
    }
    assert!(stale > 0, "the scenario's stale frames came");
    assert!(
        posed + stale + 1 >= frames.len(),
        "only the first lacks a pose"
    );
    assert!(
        summary.contains(&format!("{} stale left out", stale)),
        "{summary}"
    );
    let counts = recorded.counts();
    assert_eq!(counts["/camera/tf"], posed);
    let images = counts["/camera/image"];
    assert!((7..=9).contains(&images), "2 a second for 4 s: {images}");
    assert_eq!(counts["/camera/calibration"], images);
    let calibration = recorded.on("/camera/calibration").next().unwrap();
    assert_eq!(calibration["K"][0], 550.0);
    assert_eq!(calibration["distortion_model"], "plumb_bob");
    let image = recorded.on("/camera/image").next().unwrap();
    assert_eq!(image["frame_id"], calibration["frame_id"]);
    use base64::Engine;
    let jpeg = base64::engine::general_purpose::STANDARD
        .decode(image["data"].as_str().unwrap())
        .unwrap();
    let sof = jpeg.windows(2).position(|w| w == [0xff, 0xc0]).unwrap();
    assert_eq!(&jpeg[sof + 5..sof + 9], &[1, 224, 2, 128], "480 × 640");
    untether_tests::recording::check_foxglove(recorded).unwrap_or_else(|why| panic!("{why}"));
}

/// The same in real time, paced by the wall clock: the frames come and are
/// stamped as they arrive, the stale ones are left out as the truth says, and the
/// exposures the pairing finds keep one offset from the truth's (the onboard clock
/// is not the robot's) but for the real-time HIL's timing and its lateness.
#[test]
fn untether_run_pairs_the_camera_in_real_time() {
    let run = camera_run(false);
    let paired = against_truth(&run);
    assert!(paired.len() >= 50, "{} frames", paired.len());
    let mut offsets = Vec::new();
    for (frame, t) in &paired {
        assert_eq!(
            frame["outcome"] == "stale",
            !t["replaced_by"].is_null(),
            "{frame} against the truth {t}"
        );
        if frame["outcome"] == "posed" {
            offsets.push(
                frame["exposure_us"].as_i64().unwrap() - t["exposure_robot_time"].as_i64().unwrap(),
            );
        }
    }
    // Within the real-time HIL's timing of its hand-overs (its ticks are simulated
    // in bursts), and however far its rendering falls behind real time on a loaded
    // machine (tens of ms); a wrong clock would be seconds off.
    let spread = offsets.iter().max().unwrap() - offsets.iter().min().unwrap();
    assert!(
        spread <= 150_000,
        "exposure offsets spread {spread} µs: {offsets:?}"
    );
    assert!(
        run.recorded.counts()["/camera/image"] >= 6,
        "{:?}",
        run.recorded.counts()
    );
}
