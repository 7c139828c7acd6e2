//! `untether-hil` as a process: its start line, its robot link and mocap stream over
//! UDP on 127.0.0.1, and its refusal of a bad scenario.

use std::io::{BufRead, BufReader};
use std::net::{SocketAddr, UdpSocket};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use untether_core::protocol::{self, Hello, Message, Peer};

fn scenario(name: &str) -> String {
    format!("{}/scenarios/{name}", env!("CARGO_MANIFEST_DIR"))
}

fn address_after(line: &str, key: &str) -> SocketAddr {
    let at = line
        .find(key)
        .unwrap_or_else(|| panic!("no {key:?} in {line:?}"))
        + key.len();
    line[at..]
        .split_whitespace()
        .next()
        .unwrap()
        .parse()
        .unwrap()
}

#[test]
fn serves_the_robot_link_and_the_mocap_stream_at_the_addresses_it_prints() {
    let truth = std::env::temp_dir().join(format!("untether-hil-cli-{}.csv", std::process::id()));
    let mut child = Command::new(env!("CARGO_BIN_EXE_untether-hil"))
        .args([
            "--scenario",
            &scenario("boxes.toml"),
            "--robot-port",
            "0",
            "--mocap-port",
            "0",
            "--camera-port",
            "0",
        ])
        .args(["--duration", "4", "--seed", "5", "--no-record", "--truth"])
        .arg(&truth)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("untether-hil starts");
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    assert!(
        line.starts_with("untether-hil ") && line.contains("scenario boxes seed 5 realtime"),
        "{line}"
    );
    let robot = address_after(&line, "robot link listens on udp ");
    let mocap = address_after(&line, "mocap listens on udp ");

    let onboard = UdpSocket::bind("127.0.0.1:0").unwrap();
    onboard
        .set_read_timeout(Some(Duration::from_millis(100)))
        .unwrap();
    let viewer = UdpSocket::bind("127.0.0.1:0").unwrap();
    viewer
        .set_read_timeout(Some(Duration::from_millis(100)))
        .unwrap();
    let mut buffer = [0u8; protocol::MAX_FRAME];
    let hello = Message::Hello(Hello {
        protocol_version: protocol::VERSION,
        peer: Peer::Onboard,
        session: 9,
    });
    let hello = protocol::encode(&hello, &mut buffer).unwrap().to_vec();
    let (mut answered, mut states, mut frames) = (false, 0, std::collections::BTreeSet::new());
    // Listen for as long as the HIL runs: its simulated seconds take longer on the
    // wall when the machine is loaded (a fixed two-second window once caught only 5
    // states), and it streams to us only from when our Hello is through, which a
    // loaded machine can delay by a second or more (a 2 s run once sent 48 states).
    // The generous deadline only bounds a HIL that hangs.
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut recv = [0u8; 1024];
    let mut exited = false;
    while !exited && Instant::now() < deadline {
        onboard.send_to(&hello, robot).unwrap();
        viewer.send_to(&hello, mocap).unwrap();
        while let Ok((n, _)) = onboard.recv_from(&mut recv) {
            match protocol::decode(&recv[..n]) {
                Ok(Message::Hello(h)) => answered |= h.peer == Peer::Robot,
                Ok(Message::State(_)) => states += 1,
                other => panic!("unexpected {other:?}"),
            }
        }
        while let Ok((n, _)) = viewer.recv_from(&mut recv) {
            if let Ok(Message::Mocap(f)) = protocol::decode(&recv[..n]) {
                frames.insert(f.body_id);
            }
        }
        exited = child.try_wait().unwrap().is_some();
    }
    if !exited {
        let _ = child.kill();
    }
    let status = child.wait().unwrap();
    assert!(exited, "untether-hil --duration 4 still running after 60 s");
    assert!(status.success());
    assert!(
        // A stream, not one datagram: a fifth of the run at least.
        answered && states > 80,
        "answered {answered}, {states} states"
    );
    // The robot and the scenario's chessboard are both tracked.
    assert_eq!(frames.into_iter().collect::<Vec<_>>(), vec![1, 2]);
    let rows = std::fs::read_to_string(&truth).unwrap().lines().count();
    assert_eq!(rows, 401, "header and one row per 10 ms tick");
    let _ = std::fs::remove_file(truth);
}

#[test]
fn a_bad_scenario_is_refused_naming_the_key() {
    let path = std::env::temp_dir().join(format!("untether-hil-bad-{}.toml", std::process::id()));
    std::fs::write(&path, "[sensors.gyro]\nnoise = -1.0\n").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_untether-hil"))
        .arg("--scenario")
        .arg(&path)
        .output()
        .unwrap();
    let _ = std::fs::remove_file(&path);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("sensors.gyro.noise: must be ≥ 0, got -1"),
        "{err}"
    );
}

#[test]
fn a_snapshot_writes_what_the_camera_sees_or_says_there_is_no_camera() {
    let path = std::env::temp_dir().join(format!("untether-hil-view-{}.png", std::process::id()));
    let out = Command::new(env!("CARGO_BIN_EXE_untether-hil"))
        .args(["--scenario", &scenario("camera.toml"), "--snapshot"])
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let png = std::fs::read(&path).unwrap();
    let _ = std::fs::remove_file(&path);
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    // IHDR: width and height, big-endian, after the signature and chunk header.
    assert_eq!(&png[16..24], &[0, 0, 2, 128, 0, 0, 1, 224], "640 × 480");
    let out = Command::new(env!("CARGO_BIN_EXE_untether-hil"))
        .args(["--scenario", &scenario("flat.toml"), "--snapshot"])
        .arg(&path)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("has no [camera]"));
}
