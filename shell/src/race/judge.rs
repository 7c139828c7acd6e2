//! A run on a course judged by the HIL's truth: the gates its body crossed in
//! order, how far the body's centre strayed from the painted line, how long it
//! took and how far it went, and whether it fell.

use untether_recording::messages::{Course, Gate};

/// Where the body was at one tick, by the HIL's truth.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrackPoint {
    /// The robot's clock, s.
    pub time_s: f64,
    /// The body's centre on the ground (world x, y), m.
    pub xy: [f64; 2],
    /// How upright the body is: its z axis's world z component (1 level, 0 on its
    /// side).
    pub upright: f64,
}

/// A body tilted further than this from level has fallen: 60°.
pub const FALLEN_UPRIGHT: f64 = 0.5;

/// The verdict on a run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Judged {
    /// The course's gates.
    pub gates: usize,
    /// The gates crossed, in their order (a gate crossed before the one ahead of
    /// it does not count).
    pub passed: usize,
    /// The body centre's distance from the painted line's centre, RMS over the
    /// judged stretch, m.
    pub lateral_rms_m: f64,
    /// … and at most, m.
    pub lateral_max_m: f64,
    /// The judged stretch's time: from the follow's start to the last gate crossed
    /// when all are, else to the run's end, s.
    pub time_s: f64,
    /// How far along the painted line it went: from the point of the line nearest
    /// the body at the judged stretch's start to the one nearest at its end, m
    /// (the line's length between them, not the body's sway about it).
    pub distance_m: f64,
    /// Whether the body tilted past [`FALLEN_UPRIGHT`] at any time.
    pub fell: bool,
}

impl Judged {
    /// Whether every gate was crossed without a fall.
    pub fn finished(&self) -> bool {
        self.passed == self.gates && !self.fell
    }

    /// The verdict as the one JSON object `untether line eval --json` prints.
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "gates": self.gates,
            "passed": self.passed,
            "lateral_rms_m": self.lateral_rms_m,
            "lateral_max_m": self.lateral_max_m,
            "time_s": self.time_s,
            "distance_m": self.distance_m,
            "fell": self.fell,
        })
    }
}

/// Judges `track` (in time order) on `course`, from `from_s` (the follow's start)
/// on; `None` if no point of the track is that late.
pub fn judge(course: &Course, track: &[TrackPoint], from_s: f64) -> Option<Judged> {
    let start = track.iter().position(|p| p.time_s >= from_s)?;
    let run = &track[start..];
    // The gates, in order, and where the last was crossed.
    let mut passed = 0;
    let mut end = run.len() - 1;
    for (i, pair) in run.windows(2).enumerate() {
        let Some(gate) = course.gates.get(passed) else {
            break;
        };
        if crosses(gate, pair[0].xy, pair[1].xy) {
            passed += 1;
            if passed == course.gates.len() {
                end = i + 1;
            }
        }
    }
    let judged = &run[..=end];
    let lateral: Vec<f64> = judged
        .iter()
        .map(|p| distance_to_lines(course, p.xy))
        .collect();
    let n = lateral.len() as f64;
    let distance_m = along(course, judged[judged.len() - 1].xy) - along(course, judged[0].xy);
    Some(Judged {
        gates: course.gates.len(),
        passed,
        lateral_rms_m: (lateral.iter().map(|d| d * d).sum::<f64>() / n).sqrt(),
        lateral_max_m: lateral.iter().copied().fold(0.0, f64::max),
        time_s: judged[judged.len() - 1].time_s - judged[0].time_s,
        distance_m,
        fell: track.iter().any(|p| p.upright < FALLEN_UPRIGHT),
    })
}

/// Whether the step from `p` to `q` crosses `gate` (touching it counts once: the
/// step that reaches it, not the one that leaves).
pub fn crosses(gate: &Gate, p: [f64; 2], q: [f64; 2]) -> bool {
    let side = |a: [f64; 2], b: [f64; 2], c: [f64; 2]| {
        (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    };
    let (from, to) = (side(gate.a, gate.b, p), side(gate.a, gate.b, q));
    let (ends_a, ends_b) = (side(p, q, gate.a), side(p, q, gate.b));
    from != 0.0 && from * to <= 0.0 && ends_a * ends_b <= 0.0
}

/// The distance from `p` to the nearest painted line's centre, m (infinite on a
/// course without lines).
pub fn distance_to_lines(course: &Course, p: [f64; 2]) -> f64 {
    course
        .lines
        .iter()
        .flat_map(|line| line.points.windows(2))
        .map(|s| distance_to_segment(p, s[0], s[1]))
        .fold(f64::INFINITY, f64::min)
}

/// How far along the course's first line, from its start, the point of it
/// nearest `p` lies, m (0 on a course without lines).
pub fn along(course: &Course, p: [f64; 2]) -> f64 {
    let Some(line) = course.lines.first() else {
        return 0.0;
    };
    let (mut start, mut best) = (0.0, (f64::INFINITY, 0.0));
    for s in line.points.windows(2) {
        let (distance, t) = nearest_on_segment(p, s[0], s[1]);
        let length = (s[1][0] - s[0][0]).hypot(s[1][1] - s[0][1]);
        if distance < best.0 {
            best = (distance, start + t * length);
        }
        start += length;
    }
    best.1
}

/// The distance from `p` to the segment from `a` to `b`.
pub(crate) fn distance_to_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    nearest_on_segment(p, a, b).0
}

/// The distance from `p` to the segment from `a` to `b`, and where along it (0 to
/// 1) the nearest point lies.
fn nearest_on_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> (f64, f64) {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let length2 = dx * dx + dy * dy;
    let t = if length2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / length2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    ((p[0] - a[0] - t * dx).hypot(p[1] - a[1] - t * dy), t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use untether_recording::messages::PaintedLine;

    /// An L: 2 m along x, then 1 m along y; gates across each leg.
    fn course() -> Course {
        Course {
            lines: vec![PaintedLine {
                points: vec![[0.0, 0.0], [2.0, 0.0], [2.0, 1.0]],
                width: 0.05,
            }],
            gates: vec![
                Gate {
                    a: [1.0, -0.3],
                    b: [1.0, 0.3],
                },
                Gate {
                    a: [1.7, 0.5],
                    b: [2.3, 0.5],
                },
            ],
            patches: Vec::new(),
            goal: None,
        }
    }

    fn point(time_s: f64, x: f64, y: f64) -> TrackPoint {
        TrackPoint {
            time_s,
            xy: [x, y],
            upright: 1.0,
        }
    }

    /// Along the L 2 cm to the left of it, 10 cm a second: both gates, 2 cm off,
    /// timed from the follow's start to the second gate.
    #[test]
    fn a_run_along_the_line_passes_its_gates_at_its_offset() {
        let mut track = vec![point(0.0, -0.1, 0.02), point(1.0, 0.0, 0.02)];
        for k in 1..=19 {
            track.push(point(1.0 + k as f64, 0.1 * k as f64, 0.02));
        }
        track.push(point(21.0, 1.98, 0.02));
        for k in 1..=10 {
            track.push(point(21.0 + k as f64, 1.98, 0.02 + 0.1 * k as f64));
        }
        let judged = judge(&course(), &track, 1.0).unwrap();
        assert_eq!((judged.gates, judged.passed), (2, 2));
        assert!(judged.finished());
        assert!((judged.lateral_rms_m - 0.02).abs() < 1e-9, "{judged:?}");
        assert!((judged.lateral_max_m - 0.02).abs() < 1e-9);
        // The second gate (y = 0.5) is crossed on the step that reaches y 0.52.
        assert!((judged.time_s - 25.0).abs() < 1e-9, "{judged:?}");
        // Along the line from x 0 to 0.52 m up its second leg.
        assert!((judged.distance_m - 2.52).abs() < 1e-9, "{judged:?}");
        let json = judged.to_json();
        let keys: Vec<&str> = json
            .as_object()
            .unwrap()
            .keys()
            .map(|k| k.as_str())
            .collect();
        assert_eq!(keys.len(), 7, "{keys:?}");
    }

    /// Gates are taken in order; a fall anywhere is a fall; a run that strays is
    /// timed to its end.
    #[test]
    fn gates_count_in_order_and_a_fall_counts() {
        // Straight up the second leg's gate first, then back along x through the
        // first gate: only the first counts, the second was before it.
        let track = [
            point(0.0, 2.0, 0.0),
            point(1.0, 2.0, 0.8),
            point(2.0, 0.5, 0.8),
            point(3.0, 0.5, -0.2),
        ];
        let judged = judge(&course(), &track, 0.0).unwrap();
        assert_eq!(judged.passed, 0, "{judged:?}");
        let track = [
            point(0.0, 0.5, 0.0),
            point(1.0, 1.5, 0.0),
            point(2.0, 1.5, 0.4),
            TrackPoint {
                upright: 0.3,
                ..point(3.0, 1.5, 0.4)
            },
        ];
        let judged = judge(&course(), &track, 0.0).unwrap();
        assert_eq!(judged.passed, 1);
        assert!(judged.fell && !judged.finished());
        assert_eq!(judged.time_s, 3.0);
        assert!((judged.lateral_max_m - 0.4).abs() < 1e-9, "{judged:?}");
        assert_eq!(judge(&course(), &track, 4.0), None);
    }

    #[test]
    fn a_step_that_touches_a_gate_crosses_it_once() {
        let gate = course().gates[0];
        assert!(crosses(&gate, [0.9, 0.0], [1.0, 0.0]));
        assert!(!crosses(&gate, [1.0, 0.0], [1.1, 0.0]));
        assert!(crosses(&gate, [1.1, 0.1], [0.9, 0.1]));
        assert!(!crosses(&gate, [0.9, 0.4], [1.1, 0.4]));
    }
}
