//! The configuration's loading and checks.

use untether_core::gait::GaitKind;
use untether_core::odometry::FusedParams;

use super::check::gait_peak_speed;
use super::*;

/// Why `text` is refused, as the error prints.
fn refusal(text: &str) -> String {
    Config::parse(text, "t.toml").unwrap_err().to_string()
}

#[test]
fn empty_is_default_and_bad_values_name_key_and_range() {
    assert_eq!(Config::parse("", "empty").unwrap(), Config::default());
    let trot = Config::parse("[trot]\nperiod = 0.6\n", "t.toml").unwrap();
    assert_eq!(trot.trot.step_length, GaitParams::TROT.step_length);
    assert_eq!(trot.trot.period, 0.6);
    let e = refusal("[crawl]\nstep_length = 0.2\n");
    assert_eq!(
        e,
        "configuration t.toml: crawl.step_length: must be in [0, 0.12], got 0.2"
    );
    let e = refusal("[gains.walk]\nkp = -1\nkd = 0.1\n");
    assert!(
        e.contains("gains.walk.kp: must be in [0, 200], got -1"),
        "{e}"
    );
    let e = refusal("[safety]\nfal_tilt = 1\n");
    assert!(e.contains("fal_tilt"), "{e}");
}

#[test]
fn values_that_contradict_each_other_are_refused_naming_both_keys() {
    let e = refusal("[safety]\nmax_joint_velocity = 0.1\nstop_joint_velocity = 10\n");
    assert!(
        e.starts_with("configuration t.toml: safety.stop_joint_velocity = 10 contradicts safety.max_joint_velocity = 0.1"),
        "{e}"
    );
    // A speed limit the configured walk cannot keep.
    let e = refusal("[safety]\nmax_joint_velocity = 1\nstop_joint_velocity = 1\n");
    assert!(
        e.contains("crawl.period = ") && e.contains("contradicts safety.max_joint_velocity = 1"),
        "{e}"
    );
    // The defaults hold together, with room.
    let c = Config::default();
    let crawl = gait_peak_speed(GaitKind::Crawl, c.crawl.params(0.0));
    let trot = gait_peak_speed(GaitKind::Trot, c.trot.params(0.0));
    assert!(
        crawl > 0.5 && crawl < c.safety.max_joint_velocity,
        "{crawl}"
    );
    assert!(trot > 0.5 && trot < c.safety.max_joint_velocity, "{trot}");
}

#[test]
fn the_operator_port_listens_on_loopback_unless_told_otherwise() {
    assert!(Config::default().operator.address.is_loopback());
    let c = Config::parse("[operator]\naddress = \"0.0.0.0\"\n", "t.toml").unwrap();
    assert_eq!(c.operator.address.to_string(), "0.0.0.0");
    let e = refusal("[operator]\naddress = \"robot.local\"\n");
    assert!(e.contains("address"), "{e}");
}

#[test]
fn the_robots_backlash_reaches_the_live_fused_filter() {
    let config = Config::parse("[odometry]\nbacklash_deg = 3\n", "t.toml").unwrap();
    let half_band = config.odometry.fused().backlash_half_band;
    assert!(
        (half_band - 1.5f64.to_radians()).abs() < 1e-12,
        "{half_band}"
    );
    assert_eq!(Config::default().odometry.fused(), FusedParams::LITTLEDOG);
    let e = refusal("[odometry]\nbacklash_deg = 12\n");
    assert!(
        e.contains("odometry.backlash_deg: must be in [0, 10], got 12"),
        "{e}"
    );
}

#[test]
fn the_recorded_estimators_are_named_and_checked() {
    let config = Config::parse(
        "[odometry]\nrecorded = [\"rolling\", \"naive\"]\n",
        "t.toml",
    )
    .unwrap();
    assert_eq!(config.odometry.recorded_names(), ["naive", "rolling"]);
    assert!(Config::default().odometry.recorded_names().is_empty());
    let e = refusal("[odometry]\nrecorded = [\"fused\"]\n");
    assert!(
        e.contains("odometry.recorded: \"fused\" is not one of naive, rolling, kinodynamic, kinodynamic_euler"),
        "{e}"
    );
}

#[test]
fn a_configurations_calibration_files_are_found_beside_it() {
    let folder = std::env::temp_dir().join(format!("untether-config-{}", std::process::id()));
    std::fs::create_dir_all(&folder).unwrap();
    let path = folder.join("robot.toml");
    std::fs::write(
        &path,
        "[camera]\nintrinsics = \"cal/camera.yml\"\nlatency = \"/etc/untether/latency.yml\"\n",
    )
    .unwrap();
    let config = Config::load(&path).unwrap();
    let _ = std::fs::remove_dir_all(&folder);
    assert_eq!(
        config.camera.intrinsics.as_deref(),
        Some(folder.join("cal/camera.yml").as_path())
    );
    assert_eq!(
        config.camera.latency.as_deref(),
        Some(std::path::Path::new("/etc/untether/latency.yml"))
    );
    assert_eq!(config.camera.extrinsics, None);
}
