//! Reading back a calibration's OpenCV FileStorage file, each fault named with the
//! file and the key.

use std::path::{Path, PathBuf};

use opencv::core::{FileStorage, FileStorage_Mode};
use opencv::prelude::*;

use super::intrinsics::CalibrationError;

/// An open calibration file.
pub(crate) struct Stored {
    fs: FileStorage,
    path: PathBuf,
    what: &'static str,
}

impl Stored {
    /// Opens `path`, a calibration of `what` (`"intrinsics"`, say).
    pub(crate) fn open(path: &Path, what: &'static str) -> Result<Stored, CalibrationError> {
        let bad = |why: String| CalibrationError::BadFile {
            what,
            path: path.to_path_buf(),
            why,
        };
        if !path.is_file() {
            return Err(bad("no such file".into()));
        }
        let fs = FileStorage::new(path, FileStorage_Mode::READ as i32, "")
            .map_err(|e| bad(e.to_string()))?;
        if !fs.is_opened()? {
            return Err(bad("not OpenCV FileStorage".into()));
        }
        Ok(Stored {
            fs,
            path: path.to_path_buf(),
            what,
        })
    }

    /// The error that `why` is wrong with the file.
    pub(crate) fn bad(&self, why: String) -> CalibrationError {
        CalibrationError::BadFile {
            what: self.what,
            path: self.path.clone(),
            why,
        }
    }

    /// The matrix at `key`: exactly `n` finite numbers.
    pub(crate) fn numbers(&self, key: &str, n: usize) -> Result<Vec<f64>, CalibrationError> {
        let node = self.fs.get(key)?;
        if node.empty()? {
            return Err(self.bad(format!("no {key}")));
        }
        let values = node
            .mat()
            .ok()
            .and_then(|m| m.data_typed::<f64>().map(<[f64]>::to_vec).ok())
            .unwrap_or_default();
        if values.len() != n || values.iter().any(|v| !v.is_finite()) {
            return Err(self.bad(format!("{key} is not {n} finite numbers")));
        }
        Ok(values)
    }

    /// The finite number at `key`.
    pub(crate) fn number(&self, key: &str) -> Result<f64, CalibrationError> {
        let node = self.fs.get(key)?;
        if node.empty()? || !(node.is_real()? || node.is_int()?) {
            return Err(self.bad(format!("no number {key}")));
        }
        let v = node.to_f64()?;
        if !v.is_finite() {
            return Err(self.bad(format!("{key} is {v}")));
        }
        Ok(v)
    }

    /// The positive whole number at `key`.
    pub(crate) fn positive(&self, key: &str) -> Result<u32, CalibrationError> {
        let node = self.fs.get(key)?;
        if node.empty()? || !node.is_int()? {
            return Err(self.bad(format!("no whole number {key}")));
        }
        let v = node.to_i32()?;
        u32::try_from(v)
            .ok()
            .filter(|&v| v > 0)
            .ok_or_else(|| self.bad(format!("{key} {v}")))
    }

    /// The text at `key`.
    pub(crate) fn text(&self, key: &str) -> Result<String, CalibrationError> {
        let node = self.fs.get(key)?;
        if node.empty()? || !node.is_string()? {
            return Err(self.bad(format!("no text {key}")));
        }
        Ok(node.to_string()?)
    }
}
