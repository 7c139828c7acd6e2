//! The HIL's default camera's true calibrations, written as the three `untether
//! calibrate` commands write them (OpenCV FileStorage YAML), and a configuration
//! whose `[camera]` names them: what a run that sees through the camera is given.

use std::path::PathBuf;

use crate::trial::temp;

/// The files, removed when dropped.
pub struct CameraFiles {
    /// The intrinsics.
    pub intrinsics: PathBuf,
    /// The extrinsics.
    pub extrinsics: PathBuf,
    /// The latency.
    pub latency: PathBuf,
    /// A configuration whose `[camera]` names the three, with `extra` lines after.
    pub config: PathBuf,
}

impl Drop for CameraFiles {
    fn drop(&mut self) {
        for file in [
            &self.intrinsics,
            &self.extrinsics,
            &self.latency,
            &self.config,
        ] {
            let _ = std::fs::remove_file(file);
        }
    }
}

/// An OpenCV FileStorage matrix of doubles, as `cv::FileStorage` writes one.
fn matrix(key: &str, rows: usize, cols: usize, data: &[f64]) -> String {
    let data: Vec<String> = data.iter().map(|v| format!("{v:e}")).collect();
    format!(
        "{key}: !!opencv-matrix\n   rows: {rows}\n   cols: {cols}\n   dt: d\n   data: [ {} ]\n",
        data.join(", ")
    )
}

/// The default camera's (hil/scenarios: 640 × 480, f 550 px, on its 14 cm boom
/// pitched 0.45 rad down, stamped on arrival 60 ms late) true calibrations, in
/// files named by `tag`; `camera` adds lines to the configuration's `[camera]`.
pub fn default_camera(tag: &str, camera: &str) -> CameraFiles {
    let files = CameraFiles {
        intrinsics: temp(&format!("{tag}-intrinsics.yml")),
        extrinsics: temp(&format!("{tag}-extrinsics.yml")),
        latency: temp(&format!("{tag}-latency.yml")),
        config: temp(&format!("{tag}-camera.toml")),
    };
    let write = |path: &PathBuf, text: String| std::fs::write(path, text).unwrap();
    write(
        &files.intrinsics,
        format!(
            "%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\n{}{}",
            matrix(
                "camera_matrix",
                3,
                3,
                &[550.0, 0.0, 319.5, 0.0, 550.0, 239.5, 0.0, 0.0, 1.0]
            ),
            matrix(
                "distortion_coefficients",
                5,
                1,
                &[-0.12, 0.03, 0.0, 0.0, 0.0]
            ),
        ),
    );
    write(
        &files.extrinsics,
        format!(
            "%YAML:1.0\n---\n{}{}",
            matrix("camera_in_body_position_m", 3, 1, &[0.0, 0.0, 0.14]),
            matrix("camera_in_body_rpy_rad", 3, 1, &[0.0, 0.45, 0.0]),
        ),
    );
    write(
        &files.latency,
        "%YAML:1.0\n---\nstamp_lag_ms: 60.\nstamp: arrival\n".into(),
    );
    write(
        &files.config,
        format!(
            "[camera]\nintrinsics = {:?}\nextrinsics = {:?}\nlatency = {:?}\n{camera}",
            files.intrinsics.display().to_string(),
            files.extrinsics.display().to_string(),
            files.latency.display().to_string()
        ),
    );
    files
}
