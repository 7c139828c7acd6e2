//! The camera's calibration files read back in plain Rust: the OpenCV FileStorage
//! YAML that `untether calibrate` writes (with OpenCV, on the host), read here
//! without it, so that the board's build, which has no OpenCV, sees through a
//! calibrated camera too. Every fault is named with the file and the key.
//!
//! The reader takes the part of FileStorage's YAML a calibration uses: the
//! `%YAML:1.0` header, top-level `key: value` lines whose values are numbers,
//! text (plain or quoted) or `!!opencv-matrix` blocks (`rows`, `cols`, `dt`,
//! `data: [ … ]`, the list running over as many lines as it needs); other values
//! (lists, nested maps) are kept as text and refused only when asked for.

use std::path::{Path, PathBuf};

use super::{Lens, Mount, StampKind, StampLag};

/// A calibration file that cannot be used.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{what} {path}: {why}")]
pub struct BadCalibration {
    /// The calibration it holds: `"intrinsics"`, `"extrinsics"`, `"latency"`.
    pub what: &'static str,
    /// The file.
    pub path: PathBuf,
    /// What is wrong.
    pub why: String,
}

/// Reads a lens (`untether calibrate intrinsics -o`): `image_width`,
/// `image_height`, `camera_matrix` (3 × 3) and `distortion_coefficients` (5).
pub fn read_lens(path: &Path) -> Result<Lens, BadCalibration> {
    let file = Stored::open(path, "intrinsics")?;
    let k = file.numbers("camera_matrix", 9)?;
    let d = file.numbers("distortion_coefficients", 5)?;
    let lens = Lens {
        width: file.positive("image_width")?,
        height: file.positive("image_height")?,
        fx: k[0],
        fy: k[4],
        cx: k[2],
        cy: k[5],
        distortion: [d[0], d[1], d[2], d[3], d[4]],
    };
    if !(lens.fx > 0.0 && lens.fy > 0.0) {
        return Err(file.bad(format!("focal lengths {} and {}", lens.fx, lens.fy)));
    }
    Ok(lens)
}

/// Reads the camera's place on the body (`untether calibrate extrinsics -o`):
/// `camera_in_body_position_m` and `camera_in_body_rpy_rad` (3 each).
pub fn read_mount(path: &Path) -> Result<Mount, BadCalibration> {
    let file = Stored::open(path, "extrinsics")?;
    let p = file.numbers("camera_in_body_position_m", 3)?;
    let r = file.numbers("camera_in_body_rpy_rad", 3)?;
    Ok(Mount {
        position_m: [p[0], p[1], p[2]],
        rpy_rad: [r[0], r[1], r[2]],
    })
}

/// Reads how late the frames' stamps are (`untether calibrate latency -o`):
/// `stamp_lag_ms` (within a second) and `stamp` (`arrival` or `device`).
pub fn read_stamp_lag(path: &Path) -> Result<StampLag, BadCalibration> {
    let file = Stored::open(path, "latency")?;
    let lag_ms = file.number("stamp_lag_ms")?;
    if lag_ms.abs() > 1000.0 {
        return Err(file.bad(format!("stamp_lag_ms {lag_ms}: more than a second")));
    }
    let name = file.text("stamp")?;
    let stamp = StampKind::parse(&name)
        .ok_or_else(|| file.bad(format!("stamp {name:?}: \"arrival\" or \"device\"")))?;
    Ok(StampLag { lag_ms, stamp })
}

/// A read calibration file: its top-level entries, each value as its text (a
/// block's lines joined).
struct Stored {
    entries: Vec<(String, String)>,
    path: PathBuf,
    what: &'static str,
}

impl Stored {
    /// Reads `path`, a calibration of `what`.
    fn open(path: &Path, what: &'static str) -> Result<Stored, BadCalibration> {
        let bad = |why: String| BadCalibration {
            what,
            path: path.to_path_buf(),
            why,
        };
        let bytes = std::fs::read(path).map_err(|e| {
            bad(match e.kind() {
                std::io::ErrorKind::NotFound => "no such file".into(),
                _ => e.to_string(),
            })
        })?;
        let text = String::from_utf8(bytes).map_err(|_| bad("not OpenCV FileStorage".into()))?;
        let entries = parse(&text).map_err(bad)?;
        Ok(Stored {
            entries,
            path: path.to_path_buf(),
            what,
        })
    }

    /// The error that `why` is wrong with the file.
    fn bad(&self, why: String) -> BadCalibration {
        BadCalibration {
            what: self.what,
            path: self.path.clone(),
            why,
        }
    }

    /// The value at `key`, which is there once.
    fn value(&self, key: &str, kind: &str) -> Result<&str, BadCalibration> {
        let mut found = self.entries.iter().filter(|(k, _)| k == key);
        match (found.next(), found.next()) {
            (Some((_, v)), None) => Ok(v),
            (Some(_), Some(_)) => Err(self.bad(format!("{key} is given twice"))),
            (None, _) => Err(self.bad(format!("no {kind}{key}"))),
        }
    }

    /// The matrix at `key`: exactly `n` finite numbers.
    fn numbers(&self, key: &str, n: usize) -> Result<Vec<f64>, BadCalibration> {
        let value = self.value(key, "")?;
        let values = matrix(value).filter(|v| v.len() == n && v.iter().all(|x| x.is_finite()));
        values.ok_or_else(|| self.bad(format!("{key} is not {n} finite numbers")))
    }

    /// The finite number at `key`.
    fn number(&self, key: &str) -> Result<f64, BadCalibration> {
        let value = self.value(key, "number ")?;
        let v = number(value).ok_or_else(|| self.bad(format!("no number {key}")))?;
        if !v.is_finite() {
            return Err(self.bad(format!("{key} is {v}")));
        }
        Ok(v)
    }

    /// The positive whole number at `key`.
    fn positive(&self, key: &str) -> Result<u32, BadCalibration> {
        let value = self.value(key, "whole number ")?;
        let v: i64 = value
            .parse()
            .map_err(|_| self.bad(format!("no whole number {key}")))?;
        u32::try_from(v)
            .ok()
            .filter(|&v| v > 0)
            .ok_or_else(|| self.bad(format!("{key} {v}")))
    }

    /// The text at `key`.
    fn text(&self, key: &str) -> Result<String, BadCalibration> {
        let value = self.value(key, "text ")?;
        let quoted = value
            .strip_prefix('"')
            .and_then(|v| v.strip_suffix('"'))
            .or_else(|| value.strip_prefix('\'').and_then(|v| v.strip_suffix('\'')));
        match quoted {
            Some(inner) => Ok(inner.to_string()),
            None if value.is_empty() || value.starts_with(['[', '{', '!', '-']) => {
                Err(self.bad(format!("no text {key}")))
            }
            None => Ok(value.to_string()),
        }
    }
}

/// The top-level entries of FileStorage YAML: a line at the left margin opens one
/// (`key: value`); indented lines after it continue its value.
fn parse(text: &str) -> Result<Vec<(String, String)>, String> {
    let mut lines = text.lines().map(str::trim_end);
    let header = lines.next().unwrap_or("");
    if !(header.starts_with("%YAML:1.") || header.starts_with("%YAML 1.")) {
        return Err("not OpenCV FileStorage (no %YAML:1.0 header)".into());
    }
    let mut entries: Vec<(String, String)> = Vec::new();
    for (n, line) in lines.enumerate() {
        let number = n + 2;
        let content = line.trim_start();
        if content.is_empty() || content.starts_with('#') || content == "---" {
            continue;
        }
        if content == "..." {
            break;
        }
        if line.starts_with(char::is_whitespace) {
            match entries.last_mut() {
                Some((_, value)) => {
                    value.push('\n');
                    value.push_str(content);
                }
                None => return Err(format!("line {number}: an indented line before any key")),
            }
            continue;
        }
        let Some((key, value)) = content.split_once(':') else {
            return Err(format!("line {number}: {content:?} is not `key: value`"));
        };
        let key = key.trim().trim_matches('"');
        if key.is_empty() {
            return Err(format!("line {number}: a value without a key"));
        }
        entries.push((key.to_string(), value.trim().to_string()));
    }
    Ok(entries)
}

/// A FileStorage number: YAML's or C's spelling (`1.`, `-2.5e-01`).
fn number(text: &str) -> Option<f64> {
    match text {
        ".Inf" | ".inf" => Some(f64::INFINITY),
        "-.Inf" | "-.inf" => Some(f64::NEG_INFINITY),
        ".NaN" | ".nan" => Some(f64::NAN),
        _ => text.parse().ok(),
    }
}

/// An `!!opencv-matrix` block's numbers, if its rows × cols are its data's.
fn matrix(value: &str) -> Option<Vec<f64>> {
    let body = value.strip_prefix("!!opencv-matrix")?;
    let (mut rows, mut cols, mut data) = (None, None, None);
    let mut rest = body.trim_start();
    while !rest.is_empty() {
        let (key, after) = rest.split_once(':')?;
        let after = after.trim_start();
        match key.trim() {
            "data" => {
                let list = after.strip_prefix('[')?;
                let (inside, tail) = list.split_once(']')?;
                let values = inside
                    .split(',')
                    .map(str::trim)
                    .filter(|v| !v.is_empty())
                    .map(number)
                    .collect::<Option<Vec<f64>>>()?;
                data = Some(values);
                rest = tail.trim_start();
            }
            key => {
                let (value, tail) = after.split_once('\n').unwrap_or((after, ""));
                let value = value.trim();
                match key {
                    "rows" => rows = Some(value.parse::<usize>().ok()?),
                    "cols" => cols = Some(value.parse::<usize>().ok()?),
                    "dt" if ["d", "f", "i", "s", "u", "w", "c"].contains(&value) => {}
                    _ => return None,
                }
                rest = tail.trim_start();
            }
        }
    }
    let data = data?;
    (rows? * cols? == data.len()).then_some(data)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(name: &str, text: &str) -> PathBuf {
        let path =
            std::env::temp_dir().join(format!("untether-stored-{}-{name}.yml", std::process::id()));
        std::fs::write(&path, text).unwrap();
        path
    }

    #[test]
    fn opencvs_own_calibration_file_reads_back() {
        // Written by OpenCV's calibration sample: matrices over several lines, a
        // matrix of floats, more entries than a lens needs.
        let data = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/data");
        let lens =
            read_lens(&Path::new(data).join("opencv-chessboard-left/left_intrinsics.yml")).unwrap();
        assert_eq!((lens.width, lens.height), (640, 480));
        assert_eq!(lens.fx, "5.3591573396163199e+02".parse::<f64>().unwrap());
        assert_eq!(lens.cy, "2.3557082909788173e+02".parse::<f64>().unwrap());
        assert_eq!(
            lens.distortion[4],
            "2.3839153080878486e-01".parse::<f64>().unwrap()
        );
    }

    #[test]
    fn each_calibration_reads_as_written() {
        let mount = file(
            "mount",
            "%YAML:1.0\n---\ncamera_in_body_position_m: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ 1.2e-02, 0.,\n       1.4e-01 ]\ncamera_in_body_rpy_rad: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ 0., 4.5e-01, -1. ]\ninliers:\n   - \"a\"\n   - \"b\"\n",
        );
        let lag = file(
            "lag",
            "%YAML:1.0\n---\nstamp_lag_ms: 6.0250000000000000e+01\nconfidence: 9.\nframes: 120\nstamp: \"device\"\n",
        );
        let read = read_mount(&mount).unwrap();
        assert_eq!(read.position_m, [0.012, 0.0, 0.14]);
        assert_eq!(read.rpy_rad, [0.0, 0.45, -1.0]);
        let read = read_stamp_lag(&lag).unwrap();
        assert_eq!((read.lag_ms, read.stamp), (60.25, StampKind::Device));
        for path in [mount, lag] {
            let _ = std::fs::remove_file(path);
        }
    }

    #[test]
    fn a_faulty_file_is_named_with_what_is_wrong() {
        let cases = [
            ("not-yaml", "[camera]\nfx = 1\n", "no %YAML:1.0 header"),
            (
                "short",
                "%YAML:1.0\n---\nstamp_lag_ms: 60.\n",
                "no text stamp",
            ),
            (
                "nan",
                "%YAML:1.0\n---\nstamp_lag_ms: .NaN\nstamp: arrival\n",
                "stamp_lag_ms is NaN",
            ),
            (
                "slow",
                "%YAML:1.0\n---\nstamp_lag_ms: 1500\nstamp: arrival\n",
                "more than a second",
            ),
            (
                "twice",
                "%YAML:1.0\n---\nstamp_lag_ms: 5\nstamp_lag_ms: 6\nstamp: arrival\n",
                "stamp_lag_ms is given twice",
            ),
            (
                "kind",
                "%YAML:1.0\n---\nstamp_lag_ms: 5\nstamp: sometime\n",
                "\"arrival\" or \"device\"",
            ),
        ];
        for (name, text, says) in cases {
            let path = file(name, text);
            let e = read_stamp_lag(&path).unwrap_err().to_string();
            assert!(
                e.starts_with(&format!("latency {}: ", path.display())) && e.contains(says),
                "{name}: {e}"
            );
            let _ = std::fs::remove_file(path);
        }
        let short = file(
            "matrix",
            "%YAML:1.0\n---\ncamera_in_body_position_m: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ 1., 2. ]\ncamera_in_body_rpy_rad: [ 0, 0, 0 ]\n",
        );
        let e = read_mount(&short).unwrap_err().to_string();
        assert!(
            e.contains("camera_in_body_position_m is not 3 finite numbers"),
            "{e}"
        );
        let _ = std::fs::remove_file(short);
        let e = read_lens(Path::new("/nonexistent/lens.yml")).unwrap_err();
        assert_eq!(e.why, "no such file");
    }
}
