//! The ground map on the HIL: `untether run` crawls straight across
//! patches.toml (lock-step) with its calibrated camera and a `[map]` area; the
//! map it records (`/map`, foxglove.Grid, which Foxglove's own schema takes)
//! tells the three red patches from the ground, its no-step layer within the
//! seen area covering the true patches with an intersection over union of at
//! least 0.9, from the fused odometry's poses alone (no motion capture).

use std::time::Duration;

use untether_recording::foxglove::Grid;
use untether_recording::messages::Course;
use untether_shell::mapping::score;
use untether_tests::Process;
use untether_tests::calibrations::default_camera;
use untether_tests::recording::{Recording, check_foxglove};
use untether_tests::trial::{scenario, temp};

#[test]
fn the_map_of_a_crawl_across_the_patches_covers_them() {
    let files = default_camera(
        "mapping",
        "record_hz = 0.0\n\n[map]\narea = [[-0.3, -0.8], [2.6, 0.8]]\nrecord_hz = 0.5\n",
    );
    let truth_file = temp("mapping-hil.mcap");
    let record = temp("mapping.mcap");
    let log = temp("mapping.log");
    let hil = Process::hil(
        &scenario("patches.toml"),
        &["--lockstep", "--record", truth_file.to_str().unwrap()],
    );
    let mut command = std::process::Command::new(untether_tests::binary("untether"));
    command.args(hil.run_against("robot")).args([
        "--config",
        files.config.to_str().unwrap(),
        "--record",
        record.to_str().unwrap(),
        "--duration",
        "64",
        "--behaviour",
        "stand,for=2",
        "--behaviour",
        "walk,gait=crawl,steps=25",
    ]);
    let mut run = Process::spawn_logging(command, std::fs::File::create(&log).unwrap());
    let status = run
        .wait_for_exit(Duration::from_secs(600))
        .expect("the run ends");
    let said = std::fs::read_to_string(&log).unwrap();
    assert!(status.success(), "{said}");
    hil.terminate();
    let truth = Recording::read(&truth_file);
    let recorded = Recording::read(&record);
    for file in [&truth_file, &record, &log] {
        let _ = std::fs::remove_file(file);
    }
    let course: Course =
        serde_json::from_value(truth.on("/truth/course").next().unwrap().clone()).unwrap();
    assert_eq!(course.patches.len(), 3);
    let maps: Vec<Grid> = recorded
        .on("/map")
        .map(|m| serde_json::from_value(m.clone()).unwrap())
        .collect();
    assert!(maps.len() >= 25, "{} maps recorded", maps.len());
    let last = maps.last().unwrap();
    let s = score(last, &course.patches).unwrap();
    let iou = s.iou().unwrap();
    eprintln!("the map at the end: {s:?}, IoU {iou:.3}");
    // The true patches have 185 cells' centres inside; all were seen.
    assert!(s.hits + s.misses >= 180, "{s:?}");
    assert!(iou >= 0.9, "IoU {iou:.3}: {s:?}");
    check_foxglove(&recorded).unwrap();
}
