//! Scenario files refused by key, and the shipped ones and the documented defaults.

mod errors {
    use super::super::*;

    fn refused(text: &str) -> String {
        Scenario::parse(text, "test.toml").unwrap_err().to_string()
    }

    #[test]
    fn an_empty_scenario_is_the_default() {
        assert_eq!(Scenario::parse("", "empty").unwrap(), Scenario::default());
    }

    #[test]
    fn a_boards_motion_is_checked_key_by_key() {
        let board =
            "[chessboard]\ninner_corners = [9, 6]\nsquare = 0.025\nposition = [0.5, 0, 0.1]\n";
        let e = refused(&format!(
            "{board}[[chessboard.waypoint]]\nat_s = 2\nposition = [0, 0, 0]\n\
             [[chessboard.waypoint]]\nat_s = 1\nposition = [0, 0, 0]\n"
        ));
        assert!(
            e.contains("chessboard.waypoint[1].at_s") && e.contains("after 2 s"),
            "{e}"
        );
        let e = refused(&format!(
            "{board}[chessboard.wave]\nviews = 0\ntilt = 2\nspread = [0.1, -0.1, 0]\n"
        ));
        for key in [
            "chessboard.wave.views",
            "chessboard.wave.tilt",
            "chessboard.wave.spread[1]",
        ] {
            assert!(e.contains(key), "{key} in {e}");
        }
        let e = refused(&format!(
            "{board}[chessboard.wave]\n[[chessboard.waypoint]]\nat_s = 1\nposition = [0, 0, 0]\n"
        ));
        assert!(
            e.contains("waved or carried through waypoints, not both"),
            "{e}"
        );
    }

    #[test]
    fn unknown_keys_and_wrong_types_are_named() {
        let e = refused("[ground]\nfrction = 0.3\n");
        assert!(e.contains("frction"), "{e}");
        let e = refused("[sensors.gyro]\nnoise = \"loud\"\n");
        assert!(e.contains("noise") && e.contains("line 2"), "{e}");
        let e = refused("[[box]]\ncenter = [1.0, 0.0]\n");
        assert!(e.contains("size"), "{e}");
    }

    #[test]
    fn values_out_of_range_are_named_with_the_range() {
        let e = refused("[ground]\nfriction = -0.1\n");
        assert_eq!(
            e,
            "scenario test.toml: ground.friction: must be ≥ 0, got -0.1"
        );
        let e = refused("[link.from_robot]\nloss = 1.5\n");
        assert!(e.contains("link.from_robot.loss: must be in [0, 1]"), "{e}");
        let e = refused("[[box]]\ncenter = [1.0, 0.0]\nsize = [0.1, 0.0, 0.1]\n");
        assert!(e.contains("box[0].size"), "{e}");
        let e = refused(
            "[robot]\njoint_angles = [0, 0.6, -1.2, 0, 0.6, -1.2, 0, -0.6, 1.2, 0, -0.6, 9.0]\n",
        );
        assert!(
            e.contains("robot.joint_angles[11]: must be in [-1, 3.1] rad"),
            "{e}"
        );
        let e = refused("[sensors.encoder]\nbacklash_deg = [3.0, 1.0]\n");
        assert!(e.contains("sensors.encoder.backlash_deg"), "{e}");
    }

    #[test]
    fn a_camera_out_of_range_is_named_key_by_key() {
        let e = refused("[camera]\nwidth = 8\nfps = 0\ncx = 700\nstamp = \"exposure\"\n");
        assert!(e.contains("stamp") && e.contains("exposure"), "{e}");
        let e = refused("[camera]\nwidth = 8\nfps = 0\ncx = 700\nstale_probability = 2\n");
        for key in [
            "camera.width",
            "camera.fps",
            "camera.cx",
            "camera.stale_probability",
        ] {
            assert!(e.contains(key), "{key}: {e}");
        }
        // A distortion that folds the image over itself has no inverse.
        let e = refused("[camera]\ndistortion = [-1.5, 0.0, 0.0, 0.0, 0.0]\n");
        assert!(e.contains("camera.distortion: folds the image"), "{e}");
    }

    #[test]
    fn every_problem_is_reported_at_once() {
        let e = refused(
            "[ground]\nfriction = -0.1\n[link.from_robot]\nloss = 1.5\n[mocap]\ndropout = 2.0\n",
        );
        assert!(
            e.starts_with(
                "scenario test.toml: 3 problems: ground.friction: must be ≥ 0, got -0.1; "
            ),
            "{e}"
        );
        assert!(e.contains("link.from_robot.loss: must be in [0, 1]"), "{e}");
        assert!(e.contains("mocap.dropout"), "{e}");
    }

    #[test]
    fn a_course_s_light_grain_and_gates_are_checked() {
        let e = refused(
            "[ground]\ntexture = 1.5\n[[lighting]]\ncenter = [1.0, 0.0]\nsize = [1.0, 0.5]\ngain = 0.0\n\
             [[gate]]\na = [1.0, 0.5]\nb = [1.0, 0.5]\n",
        );
        assert!(
            e.contains("ground.texture: must be in [0, 1], got 1.5"),
            "{e}"
        );
        assert!(e.contains("lighting[0].gain: must be > 0, got 0"), "{e}");
        assert!(
            e.contains("gate[0]: its two ends are the same point"),
            "{e}"
        );
        let ok = "[[lighting]]\ncenter = [1.0, 0.0]\nsize = [1.0, 0.5]\ngain = 0.6\nedge = 0.1\n\
                  [[gate]]\na = [1.0, -0.3]\nb = [1.0, 0.3]\n";
        let s = Scenario::parse(ok, "test.toml").unwrap();
        assert_eq!(
            (s.lighting.len(), s.gate.len(), s.lighting[0].edge),
            (1, 1, 0.1)
        );
    }
}

mod shipped {
    use super::super::*;

    #[test]
    fn the_documented_defaults_are_the_defaults() {
        let doc = include_str!("../../../docs/scenarios.md");
        let start = doc
            .find("<!-- scenario: defaults -->\n```toml\n")
            .expect("marker");
        let body = &doc[start..];
        let body = &body[body.find("```toml\n").unwrap_or(0) + 8..];
        let text = &body[..body.find("```").expect("closing fence")];
        assert_eq!(
            Scenario::parse(text, "docs/scenarios.md").unwrap(),
            Scenario::default()
        );
    }

    #[test]
    fn the_documented_camera_defaults_are_the_defaults() {
        let doc = include_str!("../../../docs/scenarios.md");
        let start = doc
            .find("<!-- scenario: camera defaults -->\n```toml\n")
            .expect("marker");
        let body = &doc[start..];
        let body = &body[body.find("```toml\n").unwrap_or(0) + 8..];
        let text = &body[..body.find("```").expect("closing fence")];
        let written = Scenario::parse(text, "docs/scenarios.md").unwrap();
        assert_eq!(written.camera, Some(CameraSpec::default()));
        let empty = Scenario::parse("[camera]\n", "t").unwrap();
        assert_eq!(empty.camera, Some(CameraSpec::default()));
        assert_eq!(
            Scenario::default().camera,
            None,
            "no camera without the section"
        );
    }

    #[test]
    fn the_documented_wave_is_the_default() {
        let doc = include_str!("../../../docs/scenarios.md");
        let start = doc
            .find("<!-- scenario: chessboard.wave defaults -->\n```toml\n")
            .expect("marker");
        let body = &doc[start..];
        let body = &body[body.find("```toml\n").unwrap_or(0) + 8..];
        let text = &body[..body.find("```").expect("closing fence")];
        let board =
            "[chessboard]\ninner_corners = [9, 6]\nsquare = 0.025\nposition = [0.5, 0, 0.1]\n";
        let written = Scenario::parse(&format!("{board}{text}"), "docs/scenarios.md").unwrap();
        let bare = Scenario::parse(&format!("{board}[chessboard.wave]\n"), "t").unwrap();
        let wave = |s: &Scenario| s.chessboard.as_ref().and_then(|c| c.wave.clone());
        assert_eq!(wave(&written), Some(BoardWave::default()));
        assert_eq!(wave(&bare), Some(BoardWave::default()));
    }

    #[test]
    fn every_shipped_scenario_loads() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
        let mut names = Vec::new();
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            let s = Scenario::load(&path).unwrap_or_else(|e| panic!("{e}"));
            names.push(s.name);
        }
        names.sort();
        assert_eq!(
            names,
            [
                "backlash-3deg",
                "boxes",
                "calibration",
                "camera",
                "compensation",
                "extrinsics",
                "flat",
                "latency",
                "low-friction",
                "mobot",
                "patches"
            ]
        );
    }
}
