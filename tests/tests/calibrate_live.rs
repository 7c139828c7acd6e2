//! `untether calibrate` on a live robot, in real time: `untether-hil` in real time
//! stands in for the robot. A test binary of its own, so that no other test loads
//! the machine while it measures (test binaries run one after another).

use std::path::PathBuf;
use std::process::Command;

use untether_tests::binary;
use untether_tests::trial::{scenario, temp};

fn data() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/opencv-chessboard-left")
}

/// The latency captured live: `untether-hil` in real time stands in for a robot
/// (its link and its camera stream, addressed as a robot's would be), and the
/// capture stamps states and frames by the onboard clock as they arrive.
#[test]
fn the_latency_is_calibrated_on_a_live_robot() {
    let hil = untether_tests::Process::hil(&scenario("latency.toml"), &["--no-record"]);
    let robot = hil
        .address_of(untether_core::banner::ROBOT_LINK)
        .to_string();
    let camera = format!("tcp:{}", hil.address_of(untether_core::banner::CAMERA));
    let out = temp("live-latency.yml");
    let output = Command::new(binary("untether"))
        .args(["calibrate", "latency", "--json", "--robot", &robot])
        .args(["--camera", &camera, "--for", "12", "-o"])
        .arg(&out)
        .output()
        .unwrap();
    drop(hil);
    let _ = std::fs::remove_file(&out);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let found: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    let lag = found["stamp_lag_ms"].as_f64().unwrap();
    // The same capture lock-step, where every frame carries the robot clock of its
    // hand-over. Live, the real-time HIL sends each frame at its own time on the
    // states' timeline as the capture's clock map reads it (by the least-delayed
    // state), so a loaded machine delays a frame's read, not the timeline: runs of
    // the live capture came out 63.3–65.2 ms, 67.6–68.9 ms on a loaded machine,
    // against the lock-step 61.9 ms (the README's figures).
    let out = temp("lockstep-latency.yml");
    let output = Command::new(binary("untether"))
        .args(["calibrate", "latency", "--json", "--scenario"])
        .arg(scenario("latency.toml"))
        .args(["--seed", "1", "-o"])
        .arg(&out)
        .output()
        .unwrap();
    let _ = std::fs::remove_file(&out);
    assert!(output.status.success());
    let lockstep: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    let lockstep = lockstep["stamp_lag_ms"].as_f64().unwrap();
    assert!(
        (lag - lockstep).abs() <= 15.0,
        "live {lag} ms, lock-step {lockstep} ms: {found}"
    );
    assert!(found["confidence"].as_f64().unwrap() > 0.95, "{found}");
    assert!(found["frames"].as_u64().unwrap() > 100, "{found}");

    // The extrinsics pair frames with the motion capture: without it, refused.
    let output = Command::new(binary("untether"))
        .args([
            "calibrate",
            "extrinsics",
            "--robot",
            &robot,
            "--camera",
            &camera,
        ])
        .arg("--intrinsics")
        .arg(data().join("left_intrinsics.yml"))
        .output()
        .unwrap();
    assert!(!output.status.success());
    let e = String::from_utf8_lossy(&output.stderr);
    assert!(e.contains("--mocap"), "{e}");
}
