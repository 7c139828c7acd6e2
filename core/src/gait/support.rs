//! How far the body centre is inside the support polygon of the planted feet: the
//! crawl's static stability margin.

use crate::{Real, Vector3};

/// Distance of `point` inside the triangle `a, b, c` (negative outside), xy only.
fn triangle_margin(point: Vector3, a: Vector3, b: Vector3, c: Vector3) -> Real {
    let edge = |p: Vector3, q: Vector3, other: Vector3| {
        let (dx, dy) = (q.x - p.x, q.y - p.y);
        let length = crate::math::sqrt(dx * dx + dy * dy);
        if length == 0.0 {
            return Real::NEG_INFINITY;
        }
        let side = |r: Vector3| (dx * (r.y - p.y) - dy * (r.x - p.x)) / length;
        // Positive on the side of the third vertex.
        if side(other) >= 0.0 {
            side(point)
        } else {
            -side(point)
        }
    };
    edge(a, b, c).min(edge(b, c, a)).min(edge(c, a, b))
}

/// Distance of `point` inside the convex polygon `vertices` (in order, either
/// direction), negative outside, xy only.
fn polygon_margin(point: Vector3, vertices: &[Vector3]) -> Real {
    let n = vertices.len();
    let area: Real = (0..n)
        .map(|i| {
            let (p, q) = (vertices[i], vertices[(i + 1) % n]);
            p.x * q.y - q.x * p.y
        })
        .sum();
    let orientation = if area >= 0.0 { 1.0 } else { -1.0 };
    (0..n)
        .map(|i| {
            let (p, q) = (vertices[i], vertices[(i + 1) % n]);
            let (dx, dy) = (q.x - p.x, q.y - p.y);
            let length = crate::math::sqrt(dx * dx + dy * dy);
            if length == 0.0 {
                Real::NEG_INFINITY
            } else {
                orientation * (dx * (point.y - p.y) - dy * (point.x - p.x)) / length
            }
        })
        .fold(Real::INFINITY, Real::min)
}

/// The static stability margin of the body centre (the origin of the body frame):
/// its distance inside the support polygon of the feet in stance (their convex
/// hull, xy), negative outside; negative infinity with fewer than three feet.
pub fn support_margin(feet: &[Vector3; 4], stance: &[bool; 4]) -> Real {
    let origin = Vector3::zeros();
    let planted: heapless::Vec<Vector3, 4> = feet
        .iter()
        .zip(stance)
        .filter(|(_, s)| **s)
        .map(|(f, _)| *f)
        .collect();
    match planted.as_slice() {
        [a, b, c] => triangle_margin(origin, *a, *b, *c),
        [a, b, c, d] => {
            let all = [*a, *b, *c, *d];
            // A foot inside the triangle of the other three leaves that triangle as
            // the hull.
            for inner in 0..4 {
                let t: heapless::Vec<Vector3, 3> =
                    (0..4).filter(|&i| i != inner).map(|i| all[i]).collect();
                if triangle_margin(all[inner], t[0], t[1], t[2]) >= 0.0 {
                    return triangle_margin(origin, t[0], t[1], t[2]);
                }
            }
            // Otherwise the hull is the quadrilateral, its corners in angular order.
            let centre = (all[0] + all[1] + all[2] + all[3]) / 4.0;
            let mut ordered = all;
            ordered.sort_unstable_by(|p, q| {
                let angle = |v: &Vector3| crate::math::atan2(v.y - centre.y, v.x - centre.x);
                angle(p).total_cmp(&angle(q))
            });
            polygon_margin(origin, &ordered)
        }
        _ => Real::NEG_INFINITY,
    }
}
