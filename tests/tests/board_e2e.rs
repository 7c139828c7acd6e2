//! The board's build of `untether` (i586, under `qemu-i386 -cpu pentium2`) walks the
//! thesis's trial against the HIL in real time, and runs the Mobot race seeing the
//! line with its own vision: lock-step, and in real time with its vision on its own
//! thread beside the 100 Hz loop.
//!
//! It needs that build, which `cargo test` does not make: `cargo xtask board-trial`
//! (a step of `cargo xtask ci`) builds it and the release HIL, and runs this test
//! with `UNTETHER_BOARD_BIN` naming the one and `UNTETHER_BIN_DIR` the other's folder.

use untether_tests::trial::{
    Clock, FORTY_STEPS, Onboard, assert_forty_steps, line_eval, overrun_percent, plan_run, scenario,
};

#[test]
#[ignore = "needs the board build: cargo xtask board-trial runs it"]
fn the_board_build_walks_forty_steps_in_real_time_under_qemu() {
    let walked = plan_run(
        &board(),
        &scenario("flat.toml"),
        "board",
        &FORTY_STEPS,
        &[],
        150,
        2.0,
    );
    let (ahead, aside, heading) = assert_forty_steps(&walked.rows);
    let overruns = walked.overrun_percent();
    eprintln!(
        "board under qemu: 40 crawl steps {ahead:.3} m ahead, {aside:.3} m aside, heading {heading:.1}°; {}",
        walked.summary
    );
    assert!(
        overruns <= 1.0,
        "{overruns} % of ticks overran: {}",
        walked.summary
    );
}

/// The board's build of `untether`, as `cargo xtask board-trial` names it.
fn board() -> Onboard {
    let binary = std::env::var_os("UNTETHER_BOARD_BIN")
        .expect("UNTETHER_BOARD_BIN names the board's untether (cargo xtask board-trial sets it)");
    Onboard::Board(binary.into())
}

/// The board trots the race, seed 2, paced by `clock`: every gate, on its feet,
/// within 5 cm RMS of the line. The verdict and what it said.
fn board_trots_the_race(clock: Clock) -> (serde_json::Value, String) {
    let (verdict, said) = line_eval(&board(), 2, "trot", 100, clock);
    assert_eq!(verdict["passed"], 5, "{said}");
    assert_eq!(verdict["fell"], false, "{said}");
    let rms = verdict["lateral_rms_m"].as_f64().unwrap();
    assert!(rms <= 0.05, "{rms} m RMS from the line: {said}");
    (verdict, said)
}

#[test]
#[ignore = "needs the board build: cargo xtask board-trial runs it"]
fn the_board_build_trots_the_mobot_course_under_qemu() {
    let (verdict, _) = board_trots_the_race(Clock::Lockstep);
    eprintln!("board under qemu: the Mobot race, trot, seed 2: {verdict}");
}

/// The race in real time: the HIL's camera streams 15 frames a second while the
/// board's loop runs, and the board's vision (reading, pairing, the line detector,
/// casting, recording) runs on its camera thread, keeping up with the frames: the
/// loop's overruns stay within the trial's 1 %, and the course is run as lock-step.
#[test]
#[ignore = "needs the board build: cargo xtask board-trial runs it"]
fn the_board_build_trots_the_mobot_course_in_real_time_seeing_beside_its_loop() {
    let (verdict, said) = board_trots_the_race(Clock::Realtime);
    let summary = said
        .lines()
        .find(|l| l.contains(" overruns ("))
        .unwrap_or_else(|| panic!("no loop summary: {said}"));
    let camera = said
        .lines()
        .find(|l| l.starts_with("untether: camera: "))
        .unwrap_or_else(|| panic!("no camera summary: {said}"));
    eprintln!(
        "board under qemu, real time: the Mobot race, trot, seed 2: {verdict}\n{summary}\n{camera}"
    );
    // Vision kept up: the frames it dropped, busy with earlier ones, are few.
    let count = |after: &str| -> f64 {
        camera
            .split(after)
            .nth(1)
            .and_then(|rest| rest.split_whitespace().next())
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("no {after:?} in {camera:?}"))
    };
    let (frames, busy) = (count("camera: "), count("frames ("));
    assert!(
        frames > 500.0 && busy <= 0.05 * (frames + busy),
        "vision fell behind: {camera}"
    );
    let overruns = overrun_percent(summary);
    assert!(overruns <= 1.0, "{overruns} % of ticks overran: {summary}");
}
