//! Map snapshots like the thesis's figure 5.7, drawn from a navigation's onboard
//! recording: the ground map from above (its no-step cells red, its ground in
//! the colour seen, dimmed, the unseen dark), the footholds still to come white,
//! the feet where the estimate has them blue, the body green. One every
//! `every_s` seconds of the run, and one after each plan the map made again (the
//! log says which: "the map changed under a footstep").

use std::path::{Path, PathBuf};

use untether_core::kinematics::{LITTLEDOG, Leg};
use untether_core::{Isometry3, UnitQuaternion, Vector3};
use untether_recording::Recording;
use untether_recording::channels::{FUSED_ODOMETRY, LOG, MAP, PLAN, STATE};
use untether_recording::foxglove::{Grid, Pose};

use crate::mapping::{NO_STEP, UNSEEN};

/// What one snapshot shows.
#[derive(Clone, Debug)]
pub struct Snapshot {
    /// When, the recording's clock, s.
    pub time_s: f64,
    /// Why: `every` or `replan`.
    pub why: &'static str,
    /// The map then.
    pub map: Grid,
    /// The footholds still to come.
    pub plan: Vec<[f64; 2]>,
    /// The body on the ground, m.
    pub body: [f64; 2],
    /// The feet on the ground, as the estimate has them, m.
    pub feet: [[f64; 2]; 4],
}

/// What a recording holds, in time order, that snapshots are made of.
#[derive(Default)]
struct Timeline {
    maps: Vec<(f64, Grid)>,
    plans: Vec<(f64, Vec<[f64; 2]>)>,
    bodies: Vec<(f64, Isometry3)>,
    joints: Vec<(f64, [f64; 12])>,
    replans: Vec<f64>,
}

fn seconds(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

fn isometry(p: &Pose) -> Isometry3 {
    let q = &p.orientation;
    Isometry3::from_parts(
        Vector3::new(p.position.x, p.position.y, p.position.z).into(),
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q.w, q.x, q.y, q.z)),
    )
}

/// The newest entry of `list` (in time order) at or before `t`.
fn at<T>(list: &[(f64, T)], t: f64) -> Option<&T> {
    let k = list.partition_point(|(s, _)| *s <= t);
    k.checked_sub(1).map(|i| &list[i].1)
}

fn read(path: &Path) -> Result<Timeline, String> {
    let recording = Recording::open(path).map_err(|e| e.to_string())?;
    let mut t = Timeline::default();
    for message in recording.messages().map_err(|e| e.to_string())? {
        let message = message.map_err(|e| e.to_string())?;
        let when = seconds(message.log_time());
        if let Some(m) = message.decode(&MAP) {
            t.maps.push((when, m.map_err(|e| e.to_string())?));
        } else if let Some(p) = message.decode(&PLAN) {
            let p = p.map_err(|e| e.to_string())?;
            t.plans.push((
                when,
                p.poses
                    .iter()
                    .map(|q| [q.position.x, q.position.y])
                    .collect(),
            ));
        } else if let Some(p) = message.decode(&FUSED_ODOMETRY) {
            t.bodies
                .push((when, isometry(&p.map_err(|e| e.to_string())?.pose)));
        } else if let Some(s) = message.decode(&STATE) {
            let s = s.map_err(|e| e.to_string())?;
            t.joints.push((when, s.joint_angles.map(f64::from)));
        } else if let Some(l) = message.decode(&LOG) {
            let l = l.map_err(|e| e.to_string())?;
            if l.message.contains("the map changed under a footstep") {
                t.replans.push(when);
            }
        }
    }
    Ok(t)
}

/// The snapshots of the onboard recording `path`: one every `every_s` seconds
/// from its first map, and one after each plan the map made again.
pub fn snapshots(path: &Path, every_s: f64) -> Result<Vec<Snapshot>, String> {
    if !(every_s.is_finite() && every_s > 0.0) {
        return Err(format!("a snapshot every {every_s} s: seconds above 0"));
    }
    let t = read(path)?;
    let (Some(first), Some(last)) = (t.maps.first(), t.maps.last()) else {
        return Err(format!("{}: no map (/map) in it", path.display()));
    };
    let mut times: Vec<(f64, &'static str)> = Vec::new();
    let mut s = first.0;
    while s <= last.0 {
        times.push((s, "every"));
        s += every_s;
    }
    times.extend(t.replans.iter().map(|r| (*r, "replan")));
    times.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(times
        .into_iter()
        .filter_map(|(time_s, why)| {
            let map = at(&t.maps, time_s)?.clone();
            let plan = at(&t.plans, time_s).cloned().unwrap_or_default();
            let body = at(&t.bodies, time_s)?;
            let q = at(&t.joints, time_s)?;
            let feet = Leg::ALL.map(|leg| {
                let i = leg.index() * 3;
                let p = body
                    * nalgebra::Point3::from(LITTLEDOG.leg(leg).foot_position([
                        q[i],
                        q[i + 1],
                        q[i + 2],
                    ]));
                [p.x, p.y]
            });
            let b = body.translation.vector;
            Some(Snapshot {
                time_s,
                why,
                map,
                plan,
                body: [b.x, b.y],
                feet,
            })
        })
        .collect())
}

/// Pixels a map cell is drawn with.
const CELL_PX: u32 = 4;

/// Draws `snapshot` to `path` as PNG, a map cell four pixels square, x to the
/// right and y up.
pub fn draw(snapshot: &Snapshot, path: &Path) -> Result<(), String> {
    let g = &snapshot.map;
    let stride = g.cell_stride as usize;
    let columns = g.column_count as usize;
    let class = g
        .fields
        .iter()
        .find(|f| f.name == "class")
        .map(|f| f.offset as usize)
        .ok_or("the map has no class field")?;
    if g.row_stride == 0 || stride <= class {
        return Err("the map's layout is not the one untether records".into());
    }
    let rows = g.data.len() / g.row_stride as usize;
    let (w, h) = (columns as u32 * CELL_PX, rows as u32 * CELL_PX);
    let mut image = image::RgbImage::from_pixel(w, h, image::Rgb([30, 30, 30]));
    for row in 0..rows {
        for column in 0..columns {
            let at = row * g.row_stride as usize + column * stride;
            let c = g.data[at + class];
            let colour = match c {
                UNSEEN => continue,
                NO_STEP => [210, 40, 40],
                _ => [0, 1, 2].map(|k| (u16::from(g.data[at + k]) * 3 / 5) as u8),
            };
            for dy in 0..CELL_PX {
                for dx in 0..CELL_PX {
                    let x = column as u32 * CELL_PX + dx;
                    let y = h - 1 - (row as u32 * CELL_PX + dy);
                    image.put_pixel(x, y, image::Rgb(colour));
                }
            }
        }
    }
    let (x0, y0) = (g.pose.position.x, g.pose.position.y);
    let scale = f64::from(CELL_PX) / g.cell_size.x;
    let mut dot = |p: [f64; 2], radius: i64, colour: [u8; 3]| {
        let cx = ((p[0] - x0) * scale) as i64;
        let cy = i64::from(h) - 1 - ((p[1] - y0) * scale) as i64;
        for dy in -radius..=radius {
            for dx in -radius..=radius {
                let (x, y) = (cx + dx, cy + dy);
                if dx * dx + dy * dy <= radius * radius
                    && x >= 0
                    && y >= 0
                    && x < i64::from(w)
                    && y < i64::from(h)
                {
                    image.put_pixel(x as u32, y as u32, image::Rgb(colour));
                }
            }
        }
    };
    for f in &snapshot.plan {
        dot(*f, 2, [255, 255, 255]);
    }
    for f in &snapshot.feet {
        dot(*f, 3, [60, 110, 255]);
    }
    dot(snapshot.body, 5, [40, 220, 60]);
    image
        .save_with_format(path, image::ImageFormat::Png)
        .map_err(|e| format!("{}: {e}", path.display()))
}

/// Draws every snapshot of the recording `path` into `folder` as
/// `<stem>-<seconds>-<why>.png`; the files written.
pub fn draw_all(path: &Path, every_s: f64, folder: &Path) -> Result<Vec<PathBuf>, String> {
    let stem = path.file_stem().unwrap_or_default().to_string_lossy();
    let mut written = Vec::new();
    for s in snapshots(path, every_s)? {
        let file = folder.join(format!("{stem}-{:06.1}-{}.png", s.time_s, s.why));
        draw(&s, &file)?;
        written.push(file);
    }
    Ok(written)
}
