//! `untether navigate eval` on the HIL, lock-step: on patches.toml the robot
//! crawls to within 10 cm of the goal 2.3 m ahead, around the three patches with
//! no foot in one, from its fused odometry and camera alone; on a generated
//! course with a wall across it, it says there is no path. Judged by the HIL's
//! truth.

use untether_tests::trial::temp;

/// Runs the eval with `course` (`--scenario FILE` or `--seeds S`); its JSON.
fn eval(course: &[&str], tag: &str) -> serde_json::Value {
    let repo = |path: &str| format!("{}/../{path}", env!("CARGO_MANIFEST_DIR"));
    let out = temp(&format!("navigate-{tag}"));
    let hil = untether_tests::binary("untether-hil");
    let run = std::process::Command::new(untether_tests::binary("untether"))
        .args(["navigate", "eval", "--json", "--limit", "400"])
        .args(course)
        .args(["--config", &repo("hil/calibrations/default.toml")])
        .args([
            "--out",
            out.to_str().unwrap(),
            "--hil",
            hil.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{said}");
    let printed = String::from_utf8(run.stdout).unwrap();
    eprintln!(
        "{}",
        said.lines()
            .filter(|l| l.contains("course") || l.contains("navigate"))
            .collect::<Vec<_>>()
            .join("\n")
    );
    let _ = std::fs::remove_dir_all(&out);
    serde_json::from_str(printed.trim()).unwrap_or_else(|e| panic!("{e}: {printed}"))
}

#[test]
fn the_robot_crawls_around_the_patches_to_the_goal() {
    let repo = format!(
        "{}/../hil/scenarios/patches.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    let j = eval(&["--scenario", &repo], "patches");
    assert_eq!(j["courses"], 1, "{j}");
    assert_eq!(j["reached"], 1, "{j}");
    assert_eq!(j["violations"], 0, "{j}");
    // The map is drawn in the estimate's world, which drifts from the truth's
    // by a few centimetres over the walk (docs/vision.md).
    assert!(j["map_iou"].as_f64().unwrap() >= 0.5, "{j}");
}

#[test]
fn a_wall_across_the_course_is_no_path() {
    // Seed 3's course has a wall (`untether-hil gen-course --seed 3`).
    let j = eval(&["--seeds", "3"], "wall");
    assert_eq!(j["courses"], 1, "{j}");
    assert_eq!(j["no_path_correct"], 1, "{j}");
    assert_eq!(j["violations"], 0, "{j}");
}
