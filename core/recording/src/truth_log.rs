//! The HIL's ground-truth log: one CSV row per 10 ms tick (docs/truth-log.md). The
//! HIL writes it (`untether-hil --truth PATH`); this reads it back.

/// The header row.
pub const HEADER: &str = "time_us,robot_time_us,state_sequence,x,y,z,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz,\
contact_fl,contact_fr,contact_hl,contact_hr,\
foot_fl_x,foot_fl_y,foot_fl_z,foot_fr_x,foot_fr_y,foot_fr_z,\
foot_hl_x,foot_hl_y,foot_hl_z,foot_hr_x,foot_hr_y,foot_hr_z,\
slip_fl,slip_fr,slip_hl,slip_hr,faults";

/// One row of a truth log, as read back.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TruthRow {
    /// Simulated time, s.
    pub time: f64,
    /// The robot clock of the tick's state, µs.
    pub robot_time_us: u64,
    /// Body position, m.
    pub position: [f64; 3],
    /// Body orientation, quaternion `[w, x, y, z]`, body → world.
    pub orientation: [f64; 4],
    /// Body yaw, rad.
    pub yaw: f64,
    /// Body tilt from vertical, rad.
    pub tilt: f64,
    /// The state's fault bits.
    pub faults: u32,
}

/// Reads a truth log (complete rows only: the HIL may be writing it still; a file
/// that cannot be read has none).
pub fn read(path: &std::path::Path) -> Vec<TruthRow> {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let columns = HEADER.split(',').count();
    text.lines()
        .skip(1)
        .filter_map(|line| {
            let v: Vec<&str> = line.split(',').collect();
            if v.len() != columns {
                return None;
            }
            let f = |i: usize| v[i].parse::<f64>().ok();
            let q = [f(6)?, f(7)?, f(8)?, f(9)?];
            let n = q.iter().map(|c| c * c).sum::<f64>().sqrt();
            let [w, x, y, z] = q.map(|c| c / n);
            Some(TruthRow {
                time: f(0)? * 1e-6,
                robot_time_us: v[1].parse().ok()?,
                position: [f(3)?, f(4)?, f(5)?],
                orientation: [w, x, y, z],
                yaw: (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z)),
                // The body's z axis in the world is (.., .., 1 - 2(x² + y²)).
                tilt: (1.0 - 2.0 * (x * x + y * y)).clamp(-1.0, 1.0).acos(),
                faults: v[columns - 1].parse().ok()?,
            })
        })
        .collect()
}

/// Heading change along rows, unwrapped, degrees.
pub fn heading_change(rows: &[TruthRow]) -> f64 {
    rows.windows(2)
        .map(|w| {
            let d = w[1].yaw - w[0].yaw + std::f64::consts::PI;
            d.rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
        })
        .sum::<f64>()
        .to_degrees()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_read_back_with_yaw_and_tilt_and_partial_rows_are_skipped() {
        let path = std::env::temp_dir().join(format!("untether-truth-{}.csv", std::process::id()));
        // Yaw 90° about z; then a 90° roll about x.
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let rest = ",0,0,0,0,0,0,1,1,1,1,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0";
        let text = format!(
            "{HEADER}\n10000,10000,1,1,2,3,{h},0,0,{h}{rest}\n20000,20000,2,1,2,3,{h},{h},0,0{rest}\n30000,30"
        );
        std::fs::write(&path, text).unwrap();
        let rows = read(&path);
        assert_eq!(rows.len(), 2, "the partial row is skipped");
        assert!((rows[0].yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
        assert!(rows[0].tilt.abs() < 1e-6);
        assert!((rows[1].tilt - std::f64::consts::FRAC_PI_2).abs() < 1e-6);
        assert_eq!(rows[1].robot_time_us, 20_000);
        assert!((heading_change(&rows[..1])).abs() < 1e-12);
        let _ = std::fs::remove_file(path);
    }
}
