//! `untether run --behaviour line-follow` against `untether-hil --lockstep`: the
//! robot walks along a painted line it sees through its calibrated camera; where
//! the line ends it searches, then stops and says so. Judged by the HIL's truth.

use std::time::Duration;

use untether_tests::Process;
use untether_tests::calibrations::default_camera;
use untether_tests::recording::Recording;
use untether_tests::trial::temp;

/// A straight line 5 cm wide, 6 cm left of the robot, that ends 0.9 m ahead of it,
/// on grained grey pavement, seen by the default camera.
const SHORT_LINE: &str = r#"
name = "short-line"
description = "A straight white line 6 cm to the left that ends 0.9 m ahead."

[ground]
friction = 0.8
color = [120, 120, 116]
texture = 0.25
texture_scale = 0.04

[[line]]
points = [[-0.3, 0.06], [0.9, 0.06]]
width = 0.05
color = [228, 228, 222]

[camera]
"#;

#[test]
fn a_line_follow_walks_the_line_to_its_end_then_stops_and_says_so() {
    let scenario = temp("short-line.toml");
    std::fs::write(&scenario, SHORT_LINE).unwrap();
    let files = default_camera("line-follow", "record_hz = 0.0\n");
    let truth_file = temp("line-follow-hil.mcap");
    let record = temp("line-follow.mcap");
    let log = temp("line-follow.log");
    let hil = Process::hil(
        scenario.to_str().unwrap(),
        &["--lockstep", "--record", truth_file.to_str().unwrap()],
    );
    let mut command = std::process::Command::new(untether_tests::binary("untether"));
    command.args(hil.run_against("robot")).args([
        "--config",
        files.config.to_str().unwrap(),
        "--record",
        record.to_str().unwrap(),
        "--duration",
        "100",
        "--behaviour",
        "stand,for=2",
        "--behaviour",
        "line-follow,gait=crawl",
    ]);
    let mut run = Process::spawn_logging(command, std::fs::File::create(&log).unwrap());
    let status = run
        .wait_for_exit(Duration::from_secs(400))
        .expect("the run ends");
    let said = std::fs::read_to_string(&log).unwrap();
    assert!(status.success(), "{said}");
    // The HIL's recording closes when it is stopped as Ctrl-C would.
    hil.terminate();
    let truth = Recording::read(&truth_file);
    let recorded = Recording::read(&record);
    for file in [&scenario, &truth_file, &record, &log] {
        let _ = std::fs::remove_file(file);
    }

    // It says so, and the recording's controller names the event.
    assert!(
        said.contains("the line is lost and the search did not find it: stopping"),
        "{said}"
    );
    let events: Vec<&str> = recorded
        .on("/controller")
        .filter_map(|c| c["event"].as_str())
        .collect();
    assert!(events.contains(&"LineLost"), "{events:?}");

    // By the truth: onto the line and along it to near its end, then the search's
    // arc, no wider than the crawl's tightest turn (0.32 m). A walk that did not
    // steer by the line would stay 6 cm to its right; the crawl sways the body
    // 2.5 cm to either side of its way.
    let track: Vec<(f64, f64)> = truth
        .on("/truth")
        .map(|t| {
            let p = &t["position"];
            (p[0].as_f64().unwrap(), p[1].as_f64().unwrap())
        })
        .collect();
    let furthest = track.iter().map(|p| p.0).fold(f64::MIN, f64::max);
    assert!(
        (0.55..1.25).contains(&furthest),
        "walked to {furthest:.3} m of a line ending at 0.9 m"
    );
    let aside: Vec<f64> = track
        .iter()
        .filter(|p| (0.45..0.7).contains(&p.0))
        .map(|p| p.1 - 0.06)
        .collect();
    let mean = aside.iter().sum::<f64>() / aside.len() as f64;
    let worst = aside.iter().map(|d| d.abs()).fold(0.0, f64::max);
    assert!(
        mean.abs() <= 0.015 && worst <= 0.04,
        "from 0.45 to 0.7 m: {mean:+.3} m from the line on average, {worst:.3} m at most"
    );
}
