//! The `untether` binary's command line, run as a process.

use std::process::Command;

fn untether(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_untether"))
        .args(args)
        .output()
        .expect("the untether binary runs")
}

#[test]
fn version_names_the_program_and_its_version() {
    let out = untether(&["--version"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        text.trim(),
        format!("untether {}", env!("CARGO_PKG_VERSION"))
    );
}

#[test]
fn selftest_passes_and_prints_every_check() {
    let out = untether(&["selftest"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let checks = text.lines().filter(|l| l.starts_with("check ")).count();
    assert_eq!(checks, untether_core::selftest::CHECKS.len());
    assert!(text.lines().all(|l| !l.contains("FAIL")), "{text}");
    let summary = format!(
        "selftest: {} passed, 0 failed\n",
        untether_core::selftest::CHECKS.len()
    );
    assert!(text.ends_with(&summary), "{text}");
}

#[test]
fn an_unknown_subcommand_is_refused_with_usage() {
    let out = untether(&["fly"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("unrecognized subcommand 'fly'"));
}

/// A bad excerpt request is refused naming what is wrong, before any file is read
/// or written.
#[test]
fn odometry_excerpt_refuses_a_negative_start_and_a_missing_log() {
    let out = untether(&[
        "odometry",
        "excerpt",
        "--log",
        "/nonexistent.mcap",
        "--from",
        "-1",
        "--out",
        "/tmp/x.uoe",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--from -1"));
    let out = untether(&[
        "odometry",
        "excerpt",
        "--log",
        "/nonexistent.mcap",
        "--out",
        "/tmp/x.uoe",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent.mcap"));
}

/// The filter's assumed backlash must be a dead band in degrees: refused, named,
/// before the recording is read.
#[test]
fn odometry_eval_refuses_an_impossible_backlash() {
    for bad in ["30", "-1", "NaN"] {
        let out = untether(&[
            "odometry",
            "eval",
            "--log",
            "/nonexistent.mcap",
            "--backlash-deg",
            bad,
        ]);
        assert_eq!(out.status.code(), Some(2), "{bad}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(&format!("--backlash-deg {bad}")), "{err}");
    }
}
