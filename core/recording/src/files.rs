//! How a run's recording is named.

use std::path::PathBuf;
use std::time::{SystemTime, UNIX_EPOCH};

/// Where a run is recorded by default: `runs/<prefix><start time>.mcap`, the start
/// time as [`file_stamp`] writes it.
pub fn default_path(prefix: &str) -> PathBuf {
    let secs = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    PathBuf::from("runs").join(format!("{prefix}{}.mcap", file_stamp(secs)))
}

/// The start time of a recording as it names the file: `YYYYMMDDTHHMMSSZ`, UTC, from
/// seconds since the Unix epoch (sorts by time; no character a file system dislikes).
pub fn file_stamp(unix_secs: u64) -> String {
    let days = (unix_secs / 86_400) as i64;
    let rem = unix_secs % 86_400;
    // The civil date of a day count since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    // Years past 9999 (more than 8e12 s from now) would not fit: clamp the name.
    let year = (yoe + era * 400 + i64::from(month <= 2)).min(9999);
    format!(
        "{year:04}{month:02}{day:02}T{:02}{:02}{:02}Z",
        rem / 3600,
        rem / 60 % 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_stamps_are_utc_calendar_times() {
        assert_eq!(file_stamp(0), "19700101T000000Z");
        assert_eq!(file_stamp(951_782_400), "20000229T000000Z");
        assert_eq!(file_stamp(1_796_995_815), "20261211T133015Z");
        assert_eq!(file_stamp(u64::MAX).len(), 16);
    }
}
