//! The board's build of `untether` (i586, under `qemu-i386 -cpu pentium2`) walks the
//! thesis's trial against the HIL in real time, and runs the Mobot race lock-step,
//! seeing the line with its own vision.
//!
//! It needs that build, which `cargo test` does not make: `cargo xtask board-trial`
//! (a step of `cargo xtask ci`) builds it and the release HIL, and runs this test
//! with `UNTETHER_BOARD_BIN` naming the one and `UNTETHER_BIN_DIR` the other's folder.

use untether_tests::trial::{
    FORTY_STEPS, Onboard, assert_forty_steps, line_eval, plan_run, scenario,
};

#[test]
#[ignore = "needs the board build: cargo xtask board-trial runs it"]
fn the_board_build_walks_forty_steps_in_real_time_under_qemu() {
    let binary = std::env::var_os("UNTETHER_BOARD_BIN")
        .expect("UNTETHER_BOARD_BIN names the board's untether (cargo xtask board-trial sets it)");
    let walked = plan_run(
        &Onboard::Board(binary.into()),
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

#[test]
#[ignore = "needs the board build: cargo xtask board-trial runs it"]
fn the_board_build_trots_the_mobot_course_under_qemu() {
    let binary = std::env::var_os("UNTETHER_BOARD_BIN")
        .expect("UNTETHER_BOARD_BIN names the board's untether (cargo xtask board-trial sets it)");
    let (verdict, said) = line_eval(&Onboard::Board(binary.into()), 2, "trot", 100);
    eprintln!("board under qemu: the Mobot race, trot, seed 2: {verdict}");
    assert_eq!(verdict["passed"], 5, "{said}");
    assert_eq!(verdict["fell"], false, "{said}");
    let rms = verdict["lateral_rms_m"].as_f64().unwrap();
    assert!(rms <= 0.05, "{rms} m RMS from the line: {said}");
}
