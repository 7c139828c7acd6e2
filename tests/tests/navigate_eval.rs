//! `untether navigate eval` on the HIL, lock-step: on patches.toml the robot
//! crawls to the goal 2.3 m ahead around the three patches, from its fused
//! odometry and camera alone, with no foot in a patch, and says it arrived; on a
//! generated course with a wall across it, it says there is no path. Judged by
//! the HIL's truth.

use untether_tests::trial::temp;

/// Runs the eval with `course` (`--scenario FILE` or `--seeds S`); its JSON and
/// what it said of each course.
fn eval(course: &[&str], tag: &str) -> (serde_json::Value, String) {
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
    let verdicts: Vec<&str> = said.lines().filter(|l| l.contains(".toml: ")).collect();
    for line in said.lines().filter(|l| l.contains("navigate")) {
        eprintln!("{line}");
    }
    let _ = std::fs::remove_dir_all(&out);
    let json = serde_json::from_str(printed.trim()).unwrap_or_else(|e| panic!("{e}: {printed}"));
    (json, verdicts.join("\n"))
}

#[test]
fn the_robot_crawls_around_the_patches_to_the_goal() {
    let repo = format!(
        "{}/../hil/scenarios/patches.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    let (j, said) = eval(&["--scenario", &repo], "patches");
    assert_eq!(j["courses"], 1, "{j}");
    assert_eq!(j["violations"], 0, "{j}");
    // Three small patches make 190 cells, a few at their edges move the IoU
    // (0.87 here); the generated courses' 0.93-0.97 are the eval's (README).
    assert!(j["map_iou"].as_f64().unwrap() >= 0.85, "{j}");
    assert_eq!(j["reached"], 1, "{j}");
    assert!(said.contains("said it arrived"), "{said}");
}

#[test]
fn a_wall_across_the_course_is_no_path() {
    // Seed 3's course has a wall (`untether-hil gen-course --seed 3`).
    let (j, said) = eval(&["--seeds", "3"], "wall");
    assert!(said.contains("has no path; said no path"), "{said}");
    assert_eq!(j["courses"], 1, "{j}");
    assert_eq!(j["no_path_correct"], 1, "{j}");
    assert_eq!(j["violations"], 0, "{j}");
}
