//! `untether calibrate intrinsics` as a process, on real chessboard views (OpenCV's
//! own left-camera samples, tests/data/opencv-chessboard-left, with OpenCV's
//! reference calibration of them), and on inputs it must refuse.

use std::path::{Path, PathBuf};
use std::process::Command;

use opencv::core::{FileStorage, FileStorage_Mode};
use opencv::prelude::*;
use untether_tests::binary;
use untether_tests::trial::{scenario, temp};

fn data() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data/opencv-chessboard-left")
}

/// Runs `untether calibrate intrinsics` with `args`; its JSON, or its error text.
fn calibrate(args: &[&str], out: &Path) -> Result<serde_json::Value, String> {
    let output = Command::new(binary("untether"))
        .args(["calibrate", "intrinsics", "--json", "-o"])
        .arg(out)
        .args(args)
        .output()
        .unwrap();
    if output.status.success() {
        Ok(serde_json::from_slice(&output.stdout).expect("one JSON object"))
    } else {
        Err(String::from_utf8_lossy(&output.stderr).into_owned())
    }
}

/// A camera_matrix entry of an OpenCV FileStorage file, read by OpenCV.
fn read_back(path: &Path) -> (Vec<f64>, Vec<f64>, i32) {
    let fs = FileStorage::new(path, FileStorage_Mode::READ as i32, "").unwrap();
    assert!(fs.is_opened().unwrap(), "OpenCV opens {}", path.display());
    let mat = |key: &str| {
        let m = fs.get(key).unwrap().mat().unwrap();
        m.data_typed::<f64>().unwrap().to_vec()
    };
    let width = fs.get("image_width").unwrap().to_i32().unwrap();
    (mat("camera_matrix"), mat("distortion_coefficients"), width)
}

#[test]
fn the_real_views_give_opencvs_reference_and_the_outlier_is_named() {
    let images = data();
    let reference = read_back(&images.join("left_intrinsics.yml"));
    let out = temp("left.yml");
    let all = calibrate(
        &[
            "--images",
            images.to_str().unwrap(),
            "--board",
            "9x6",
            "--square",
            "0.025",
            "--fix-aspect-ratio",
            "--k3",
            "--keep-all",
        ],
        &out,
    )
    .unwrap();
    eprintln!("all views: {all}");
    assert_eq!(all["used"], 13);
    let k = &reference.0;
    for (key, truth) in [("fx", k[0]), ("fy", k[4]), ("cx", k[2]), ("cy", k[5])] {
        let got = all[key].as_f64().unwrap();
        assert!(
            (got - truth).abs() / truth < 0.005,
            "{key}: {got} against OpenCV's {truth}"
        );
    }
    // OpenCV reads the file back, with the keys its sample writes.
    let (camera, distortion, width) = read_back(&out);
    assert_eq!(width, 640);
    assert!((camera[0] - all["fx"].as_f64().unwrap()).abs() < 1e-9);
    assert_eq!(distortion.len(), 5);
    let info = std::fs::read_to_string(out.with_extension("camera_info.yaml")).unwrap();
    assert!(info.contains("distortion_model: plumb_bob"), "{info}");

    let kept = calibrate(
        &[
            "--images",
            images.to_str().unwrap(),
            "--fix-aspect-ratio",
            "--k3",
        ],
        &out,
    )
    .unwrap();
    eprintln!("outliers rejected: {kept}");
    assert_eq!(kept["rejected"], serde_json::json!(["left02.jpg"]));
    let rms = kept["rms_px"].as_f64().unwrap();
    assert!(rms <= 0.3, "RMS {rms} px without the outlier");
    for path in [out.clone(), out.with_extension("camera_info.yaml")] {
        let _ = std::fs::remove_file(path);
    }
}

#[test]
fn bad_inputs_are_named() {
    let out = temp("bad.yml");
    let dir = temp("calib-bad");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let e = calibrate(&["--images", dir.to_str().unwrap()], &out).unwrap_err();
    assert!(e.contains("no images"), "{e}");
    std::fs::write(dir.join("a.jpg"), b"not a jpeg").unwrap();
    let e = calibrate(&["--images", dir.to_str().unwrap()], &out).unwrap_err();
    assert!(e.contains("a.jpg: not an image OpenCV can read"), "{e}");
    // Views of another board: found in none.
    std::fs::remove_file(dir.join("a.jpg")).unwrap();
    for name in ["left01.jpg", "left03.jpg"] {
        std::fs::copy(data().join(name), dir.join(name)).unwrap();
    }
    let e = calibrate(&["--images", dir.to_str().unwrap(), "--board", "7x5"], &out).unwrap_err();
    assert!(
        e.contains("found in 0 of 2 views") && e.contains("no board in left01.jpg, left03.jpg"),
        "{e}"
    );
    let e = calibrate(&["--images", dir.to_str().unwrap()], &out).unwrap_err();
    assert!(
        e.contains("found in 2 of 2 views; at least 5 are needed"),
        "{e}"
    );
    let e = calibrate(
        &["--images", dir.to_str().unwrap(), "--board", "9by6"],
        &out,
    )
    .unwrap_err();
    assert!(e.contains("expected WxH inner corners"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The HIL's calibration scenarios, one calibration feeding the next: the robot
/// stands while the chessboard is waved in front of its default camera (fx = fy =
/// 550, cx 319.5, cy 239.5, k1 −0.12); then it wiggles in front of the board; then
/// it sways (the latency); then, with all three, it walks to a board on the floor.
#[test]
fn the_hils_camera_is_calibrated_to_its_scenarios_optics_and_mount() {
    let out = temp("hil-intrinsics.yml");
    let found = calibrate(
        &[
            "--scenario",
            &scenario("calibration.toml"),
            "--seed",
            "3",
            "--views",
            "30",
            "--for",
            "40",
        ],
        &out,
    )
    .unwrap();
    let near = |key: &str, truth: f64, tolerance: f64| {
        let got = found[key].as_f64().unwrap();
        assert!(
            ((got - truth) / truth).abs() <= tolerance,
            "{key} {got}, the scenario's {truth}: {found}"
        );
    };
    near("fx", 550.0, 0.003);
    near("fy", 550.0, 0.003);
    near("cx", 319.5, 0.003);
    near("cy", 239.5, 0.003);
    let k1 = found["distortion"][0].as_f64().unwrap();
    assert!(
        ((k1 + 0.12) / 0.12).abs() <= 0.03,
        "k1 {k1}, the scenario's -0.12"
    );
    assert!(found["used"].as_u64().unwrap() >= 12, "{found}");
    let (camera, _, width) = read_back(&out);
    assert_eq!(width, 640);
    assert!((camera[0] - found["fx"].as_f64().unwrap()).abs() < 1e-9);

    // The extrinsics with that calibration: the robot wiggles in front of the
    // tracked board while a fifth of the frames are stale duplicates; the mount is
    // the default's, 14 cm up the boom and 0.45 rad down.
    let placed = temp("hil-extrinsics.yml");
    let output = Command::new(binary("untether"))
        .args(["calibrate", "extrinsics", "--json", "--scenario"])
        .arg(scenario("extrinsics.toml"))
        .arg("--intrinsics")
        .arg(&out)
        .args(["--lag-ms", "60", "--seed", "2", "--for", "30", "-o"])
        .arg(&placed)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let found: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    let truth = ([0.0, 0.0, 0.14], [0.0, 0.45, 0.0]);
    let mount = &found["camera_in_body"];
    for k in 0..3 {
        let p = mount["position_m"][k].as_f64().unwrap();
        let a = mount["rpy_rad"][k].as_f64().unwrap();
        assert!((p - truth.0[k]).abs() <= 0.002, "position {k}: {found}");
        assert!(
            (a - truth.1[k]).abs() <= 0.2f64.to_radians(),
            "angle {k}: {found}"
        );
    }
    let (frames, inliers) = (
        found["frames"].as_u64().unwrap(),
        found["inliers"].as_u64().unwrap(),
    );
    assert!(
        inliers < frames && inliers as f64 >= 0.6 * frames as f64,
        "the stale frames are left out: {found}"
    );
    assert!(found["hand_eye"]["position_m"][2].as_f64().is_some());
    let fs = FileStorage::new(&placed, FileStorage_Mode::READ as i32, "").unwrap();
    let z = fs.get("camera_in_body_position_m").unwrap().mat().unwrap();
    assert!(
        (z.data_typed::<f64>().unwrap()[2] - mount["position_m"][2].as_f64().unwrap()).abs() < 1e-9
    );

    // The latency of the same camera (the USB camera: 15 fps, stamped on arrival
    // 60 ms after the exposure), then the three at work while the robot walks to a
    // board on the floor with one frame in ten a stale duplicate.
    let (usb, lag) = latency("", 1);
    let stamp_lag = usb["stamp_lag_ms"].as_f64().unwrap();
    assert!((stamp_lag - 60.0).abs() <= 3.0, "{usb}");
    assert_eq!(usb["stamp"], "arrival");
    assert!(usb["confidence"].as_f64().unwrap() > 0.99, "{usb}");
    let output = Command::new(binary("untether"))
        .args(["calibrate", "compensation", "--json", "--scenario"])
        .arg(scenario("compensation.toml"))
        .arg("--intrinsics")
        .arg(&out)
        .arg("--extrinsics")
        .arg(&placed)
        .arg("--latency")
        .arg(&lag)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let found: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    let count = |key: &str| found[key].as_u64().unwrap();
    assert!(count("stale_true") > 0, "{found}");
    assert_eq!(count("stale_caught"), count("stale_true"), "{found}");
    assert_eq!(count("fresh_dropped"), 0, "{found}");
    let spread = |which: &str| {
        let s = &found[which];
        (s["frames"].as_u64().unwrap(), s["rms_m"].as_f64().unwrap())
    };
    let (with, without) = (spread("compensated"), spread("uncompensated"));
    assert!(with.0 >= 30, "the board is seen while walking: {found}");
    assert!(
        with.1 <= 0.01 && with.1 * 2.0 < without.1,
        "a point on the floor holds still with compensation, not without: {found}"
    );
    // The pairing's exposure times are as good as the lag it was given.
    let mean_error = found["exposure_error_ms"]["mean"].as_f64().unwrap();
    assert!(
        mean_error <= (stamp_lag - 60.0).abs() + 2.0,
        "{mean_error} ms with a lag {stamp_lag} ms: {found}"
    );
    for path in [out, placed, lag] {
        let _ = std::fs::remove_file(path);
    }
}

#[test]
fn extrinsics_refuse_what_they_cannot_use() {
    let run = |args: &[&str]| {
        let output = Command::new(binary("untether"))
            .args(["calibrate", "extrinsics", "--scenario"])
            .arg(scenario("extrinsics.toml"))
            .args(args)
            .output()
            .unwrap();
        assert!(!output.status.success());
        String::from_utf8_lossy(&output.stderr).into_owned()
    };
    let e = run(&["--intrinsics", "/no/camera.yml"]);
    assert!(e.contains("intrinsics /no/camera.yml: no such file"), "{e}");
    let intrinsics = data().join("left_intrinsics.yml");
    let intrinsics = intrinsics.to_str().unwrap();
    let e = run(&["--intrinsics", intrinsics, "--lag-ms", "5000"]);
    assert!(e.contains("--lag-ms 5000"), "{e}");
    let e = run(&["--intrinsics", intrinsics, "--bodies", "2", "2"]);
    assert!(e.contains("two bodies"), "{e}");

    // The compensation's three files: each one read, and named when it is not one.
    let compensate = |extrinsics: &str, latency: &str| {
        let output = Command::new(binary("untether"))
            .args(["calibrate", "compensation", "--scenario"])
            .arg(scenario("compensation.toml"))
            .args(["--intrinsics", intrinsics, "--extrinsics", extrinsics])
            .args(["--latency", latency])
            .output()
            .unwrap();
        assert!(!output.status.success());
        String::from_utf8_lossy(&output.stderr).into_owned()
    };
    let e = compensate(intrinsics, "/no/lag.yml");
    assert!(
        e.contains("no camera_in_body_position_m"),
        "intrinsics are no mount: {e}"
    );
    let mount = temp("mount.yml");
    std::fs::write(
        &mount,
        "%YAML:1.0\n---\ncamera_in_body_position_m: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ 0., 0., 0.14 ]\ncamera_in_body_rpy_rad: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ 0., 0.45, 0. ]\n",
    )
    .unwrap();
    let mount_path = mount.to_str().unwrap();
    let e = compensate(mount_path, "/no/lag.yml");
    assert!(e.contains("latency /no/lag.yml: no such file"), "{e}");
    let lag = temp("lag.yml");
    std::fs::write(&lag, "%YAML:1.0\n---\nstamp_lag_ms: 60.\nstamp: sideways\n").unwrap();
    let e = compensate(mount_path, lag.to_str().unwrap());
    assert!(e.contains("stamp \"sideways\""), "{e}");
    for file in [mount, lag] {
        let _ = std::fs::remove_file(file);
    }
}

#[test]
fn a_missing_or_silent_camera_and_a_scenario_without_one_are_named() {
    let out = temp("silent.yml");
    let e = calibrate(&["--scenario", &scenario("flat.toml")], &out).unwrap_err();
    assert!(e.contains("flat.toml: the scenario has no [camera]"), "{e}");
    // A still board: one pose, one view.
    let e = calibrate(
        &["--scenario", &scenario("camera.toml"), "--for", "2"],
        &out,
    )
    .unwrap_err();
    assert!(
        e.contains("found in 1 of 1 views; at least 5 are needed"),
        "{e}"
    );
    // Nothing listens there.
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let at = listener.local_addr().unwrap();
    drop(listener);
    let e = calibrate(&["--camera", &format!("tcp:{at}")], &out).unwrap_err();
    assert!(e.contains(&format!("camera tcp:{at}")), "{e}");
    // A camera that connects and sends nothing.
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let at = listener.local_addr().unwrap();
    let held = std::thread::spawn(move || listener.accept().map(|(s, _)| s));
    let e = calibrate(&["--camera", &format!("tcp:{at}")], &out).unwrap_err();
    assert!(e.contains("no frame for a long time"), "{e}");
    drop(held.join());
    // A camera that sends one frame over and over.
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let at = listener.local_addr().unwrap();
    let sender = std::thread::spawn(move || {
        use std::io::Write;
        use untether_core::camera::{FrameHeader, PixelFormat};
        let (mut socket, _) = listener.accept().unwrap();
        let header = FrameHeader {
            format: PixelFormat::Grey8,
            width: 64,
            height: 48,
            sequence: 7,
            device_stamp_us: None,
        };
        for _ in 0..100 {
            let sent = socket
                .write_all(&header.encode())
                .and_then(|()| socket.write_all(&[128u8; 64 * 48]));
            if sent.is_err() {
                break;
            }
        }
    });
    let e = calibrate(&["--camera", &format!("tcp:{at}")], &out).unwrap_err();
    assert!(e.contains("frozen: frame 7 came 45 times in a row"), "{e}");
    drop(sender.join());
    let e = calibrate(&["--camera", "/no/such/camera"], &out).unwrap_err();
    assert!(e.contains("no such folder or file"), "{e}");
}

/// Runs `untether calibrate latency` on the latency scenario with `camera` keys
/// added to its `[camera]`; its JSON and the file it wrote.
fn latency(camera: &str, seed: u64) -> (serde_json::Value, PathBuf) {
    let text = std::fs::read_to_string(scenario("latency.toml")).unwrap();
    let file = temp(&format!("latency-{seed}.toml"));
    std::fs::write(
        &file,
        text.replace("[camera]\n", &format!("[camera]\n{camera}")),
    )
    .unwrap();
    let out = temp(&format!("latency-{seed}.yml"));
    let output = Command::new(binary("untether"))
        .args(["calibrate", "latency", "--json", "--scenario"])
        .arg(&file)
        .args(["--seed", &seed.to_string(), "-o"])
        .arg(&out)
        .output()
        .unwrap();
    let _ = std::fs::remove_file(&file);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let fs = FileStorage::new(&out, FileStorage_Mode::READ as i32, "").unwrap();
    let written = fs.get("stamp_lag_ms").unwrap().real().unwrap();
    let found: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    assert!((written - found["stamp_lag_ms"].as_f64().unwrap()).abs() < 1e-9);
    (found, out)
}

/// The thesis's Firewire camera: 30 fps, its own stamps leading the robot's clock
/// by 30 ms (the USB camera's lag, stamped on arrival, is found in the chain
/// above). The lag is found between frames, with its sign and its kind of stamp,
/// within 3 ms.
#[test]
fn the_stamps_lag_is_found_for_a_device_stamped_camera() {
    let (found, file) = latency(
        "fps = 30.0\nstamp = \"device\"\ndevice_offset_ms = -30.0\nlatency_ms = 40.0\n",
        1,
    );
    let _ = std::fs::remove_file(file);
    let lag = found["stamp_lag_ms"].as_f64().unwrap();
    assert!((lag + 30.0).abs() <= 3.0, "{lag} ms against -30: {found}");
    assert_eq!(found["stamp"], "device");
    assert!(found["confidence"].as_f64().unwrap() > 0.99, "{found}");
    // 12 s at 30 fps, less the settling.
    assert!(found["frames"].as_u64().unwrap() > 200, "{found}");
}
