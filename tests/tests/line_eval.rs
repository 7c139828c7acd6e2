//! `untether line eval`: the Mobot race (`hil/scenarios/mobot.toml`) run lock-step on
//! the HIL through the camera as `untether calibrate` measured it, judged by the
//! HIL's truth (`untether_tests::trial::line_eval` checks its one JSON object and
//! that its exit status says whether every gate was passed without a fall).

use untether_tests::trial::{Clock, Onboard, line_eval};

/// The trot through the shadow, the light's changes, both right-angle turns and the
/// hairpin: every gate, on its feet, within the 5 cm RMS of the line.
#[test]
fn the_trot_follows_the_mobot_course_through_every_gate() {
    // The course to its last gate takes the trot about a minute.
    let (verdict, said) = line_eval(&Onboard::Host, 2, "trot", 100, Clock::Lockstep);
    eprintln!("trot, seed 2: {verdict}");
    assert_eq!(verdict["gates"], 5, "{said}");
    assert_eq!(verdict["passed"], 5, "{said}");
    assert_eq!(verdict["fell"], false, "{said}");
    let rms = verdict["lateral_rms_m"].as_f64().unwrap();
    assert!(rms <= 0.05, "{rms} m RMS from the line: {said}");
}
