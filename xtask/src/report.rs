//! Reading the self-test's report (`check NAME pass|FAIL value=V` lines and a
//! summary) and comparing the numbers of two targets.

/// One `check` line.
#[derive(Clone, Debug, PartialEq)]
pub struct CheckLine {
    /// The check's name.
    pub name: String,
    /// Whether it passed on that target.
    pub passed: bool,
    /// Its number.
    pub value: f64,
}

/// Every `check` line of a report, in order; other lines are ignored.
pub fn parse(report: &str) -> Result<Vec<CheckLine>, String> {
    report
        .lines()
        .filter(|l| l.starts_with("check "))
        .map(|line| {
            let fields: Vec<&str> = line.split_whitespace().collect();
            let [_, name, verdict, value] = fields[..] else {
                return Err(format!("malformed check line: {line:?}"));
            };
            let passed = match verdict {
                "pass" => true,
                "FAIL" => false,
                other => return Err(format!("unknown verdict {other:?} in {line:?}")),
            };
            let value = value
                .strip_prefix("value=")
                .and_then(|v| v.parse::<f64>().ok())
                .ok_or_else(|| format!("no value in {line:?}"))?;
            Ok(CheckLine {
                name: name.to_string(),
                passed,
                value,
            })
        })
        .collect()
}

/// How a target's report compares with the host's.
#[derive(Clone, Debug, PartialEq)]
pub struct Comparison {
    /// Checks the target passed.
    pub passed: usize,
    /// Checks in the host's report.
    pub total: usize,
    /// The largest relative difference of a value from the host's (the checks
    /// compared relatively).
    pub worst_relative: f64,
    /// The largest difference of an `odometry.*` position from the host's, m.
    pub worst_position_m: f64,
    /// What is wrong, one line each; empty if the target agrees.
    pub problems: Vec<String>,
}

/// How far an `odometry.*` check's position (m) may differ from the host build of
/// the same scalar: the odometry issue's "the same log gives the same numbers, within
/// 1e-6 m".
pub const POSITION_TOLERANCE_M: f64 = 1e-6;

/// How far a single-precision target's `odometry.*` positions may differ from the
/// host's double-precision ones, m: what f32 rounding leaves after the excerpt's two
/// seconds (1.3e-6 m for the fused filter), with room; a numerically ill filter
/// strays by far more.
pub const F32_POSITION_TOLERANCE_M: f64 = 1e-5;

/// Compares `target` with `host`: the same checks, all passed, each value within
/// `tolerance` relative of the host's; `odometry.*` positions within
/// `position_tolerance` (m).
pub fn compare(
    host: &[CheckLine],
    target: &[CheckLine],
    tolerance: f64,
    position_tolerance: f64,
) -> Comparison {
    let mut problems = Vec::new();
    let mut worst: f64 = 0.0;
    let mut worst_position: f64 = 0.0;
    for h in host {
        match target.iter().find(|t| t.name == h.name) {
            None => problems.push(format!("{}: missing", h.name)),
            Some(t) => {
                if !t.passed {
                    problems.push(format!("{}: FAIL", t.name));
                }
                if h.name.starts_with("odometry.") {
                    let off = (h.value - t.value).abs();
                    worst_position = worst_position.max(off);
                    if off > position_tolerance || off.is_nan() {
                        problems.push(format!(
                            "{}: {:e} m differs from the host's {:e} m by {off:.1e} m (> {position_tolerance:e})",
                            t.name, t.value, h.value
                        ));
                    }
                    continue;
                }
                let scale = h.value.abs().max(t.value.abs());
                let relative = if scale == 0.0 {
                    0.0
                } else {
                    (h.value - t.value).abs() / scale
                };
                worst = worst.max(relative);
                if relative > tolerance || relative.is_nan() {
                    problems.push(format!(
                        "{}: {:e} differs from the host's {:e} by {relative:.1e} relative (> {tolerance:e})",
                        t.name, t.value, h.value
                    ));
                }
            }
        }
    }
    for t in target {
        if !host.iter().any(|h| h.name == t.name) {
            problems.push(format!("{}: not a host check", t.name));
        }
    }
    Comparison {
        passed: target.iter().filter(|t| t.passed).count(),
        total: host.len(),
        worst_relative: worst,
        worst_position_m: worst_position,
        problems,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const HOST: &str = "check a pass value=1.000000000e0\ncheck b pass value=-2.5e-3\nselftest: 2 passed, 0 failed\n";

    #[test]
    fn parses_check_lines_and_skips_others() {
        let lines = parse(&format!("untether-mcu-selftest 0.1.0\n{HOST}")).unwrap();
        assert_eq!(lines.len(), 2);
        assert_eq!(
            lines[1],
            CheckLine {
                name: "b".into(),
                passed: true,
                value: -2.5e-3
            }
        );
        assert!(parse("check a maybe value=1").is_err());
        assert!(parse("check a pass 1").is_err());
    }

    #[test]
    fn agreement_within_tolerance_and_each_kind_of_disagreement() {
        let host = parse(HOST).unwrap();
        let close = parse("check a pass value=1.000001e0\ncheck b pass value=-2.5e-3\n").unwrap();
        let c = compare(&host, &close, 1e-5, POSITION_TOLERANCE_M);
        assert!(c.problems.is_empty(), "{:?}", c.problems);
        assert_eq!((c.passed, c.total), (2, 2));
        assert!((c.worst_relative - 1e-6).abs() < 1e-9);

        let far =
            parse("check a pass value=1.001e0\ncheck b FAIL value=-2.5e-3\ncheck z pass value=0\n")
                .unwrap();
        let c = compare(&host, &far, 1e-5, POSITION_TOLERANCE_M);
        assert_eq!(c.problems.len(), 3, "{:?}", c.problems);
        let missing = compare(&host, &host[..1], 1e-5, POSITION_TOLERANCE_M);
        assert_eq!(missing.problems, vec!["b: missing".to_string()]);
    }

    /// Positions are compared absolutely: 0.5 µm apart passes, 2 µm does not, even
    /// where that is far under 1e-5 relative.
    #[test]
    fn odometry_positions_agree_within_a_micrometre() {
        let host = parse(
            "check odometry.fused.x pass value=2.0e0
",
        )
        .unwrap();
        let near = parse(
            "check odometry.fused.x pass value=2.0000005e0
",
        )
        .unwrap();
        let c = compare(&host, &near, 1e-5, POSITION_TOLERANCE_M);
        assert!(c.problems.is_empty(), "{:?}", c.problems);
        assert!((c.worst_position_m - 5e-7).abs() < 1e-9);
        let far = parse(
            "check odometry.fused.x pass value=2.000002e0
",
        )
        .unwrap();
        assert_eq!(
            compare(&host, &far, 1e-5, POSITION_TOLERANCE_M)
                .problems
                .len(),
            1
        );
    }
}
