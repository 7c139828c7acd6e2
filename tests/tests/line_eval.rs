//! `untether line eval`: the Mobot race (`hil/scenarios/mobot.toml`) run lock-step on
//! the HIL through the camera as `untether calibrate` measured it, judged by the
//! HIL's truth (`untether_tests::trial::line_eval` checks its one JSON object and
//! that its exit status says whether every gate was passed without a fall).

use untether_tests::trial::{Onboard, line_eval};

/// The trot through the shadow, the light's changes and both right-angle turns:
/// the first three gates, on its feet. (The hairpin, tighter than the trot's band
/// keeps in view at its speed, is not yet trotted: `docs/vision.md`.)
#[test]
fn the_trot_follows_the_mobot_course_through_its_turns() {
    // The course to its last gate takes the trot about a minute.
    let (verdict, said) = line_eval(&Onboard::Host, 2, "trot", 100);
    eprintln!("trot, seed 2: {verdict}");
    assert_eq!(verdict["gates"], 5, "{said}");
    assert!(verdict["passed"].as_u64().unwrap() >= 3, "{said}");
    assert_eq!(verdict["fell"], false, "{said}");
}
