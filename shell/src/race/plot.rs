//! The course seen from above: its painted lines, its gates, and the body's true
//! track on it (the stand grey, the judged stretch blue), to scale.

use std::path::Path;

use plotters::prelude::*;

use super::Raced;

/// Draws `raced` to `path`, 1000 pixels wide, the height the course's shape asks.
pub(super) fn draw(raced: &Raced, path: &Path, title: &str) -> Result<(), String> {
    let fail = |e: &dyn std::fmt::Display| e.to_string();
    let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, crate::odometry::FONT);
    let points = raced
        .course
        .lines
        .iter()
        .flat_map(|l| l.points.iter().copied())
        .chain(raced.course.gates.iter().flat_map(|g| [g.a, g.b]))
        .chain(raced.track.iter().map(|p| p.xy));
    let (mut low, mut high) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in points {
        for k in 0..2 {
            low[k] = low[k].min(p[k]);
            high[k] = high[k].max(p[k]);
        }
    }
    let margin = 0.15;
    let (x, y) = (
        low[0] - margin..high[0] + margin,
        low[1] - margin..high[1] + margin,
    );
    // One scale on both axes: the plot's area is as wide as the course is long.
    let width = 1000u32;
    let (plot_w, plot_h) = (x.end - x.start, y.end - y.start);
    let height = ((f64::from(width - 80) * plot_h / plot_w) as u32 + 110).clamp(300, 1400);
    let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| fail(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(x, y)
        .map_err(|e| fail(&e))?;
    chart
        .configure_mesh()
        .x_desc("x, m")
        .y_desc("y, m")
        .label_style(("sans-serif", 14))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(|e| fail(&e))?;
    let paint = RGBColor(200, 170, 40);
    for (i, line) in raced.course.lines.iter().enumerate() {
        let series = chart
            .draw_series(LineSeries::new(
                line.points.iter().map(|p| (p[0], p[1])),
                paint.stroke_width(6),
            ))
            .map_err(|e| fail(&e))?;
        if i == 0 {
            series.label("the painted line").legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 24, y)], paint.stroke_width(6))
            });
        }
    }
    let gate = RGBColor(200, 40, 40);
    for (i, g) in raced.course.gates.iter().enumerate() {
        let series = chart
            .draw_series(LineSeries::new(
                [(g.a[0], g.a[1]), (g.b[0], g.b[1])],
                gate.stroke_width(2),
            ))
            .map_err(|e| fail(&e))?;
        if i == 0 {
            series.label("gates").legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 24, y)], gate.stroke_width(2))
            });
        }
    }
    let judged = BLUE.stroke_width(2);
    chart
        .draw_series(LineSeries::new(
            raced
                .track
                .iter()
                .filter(|p| p.time_s >= raced.follow_from_s)
                .map(|p| (p.xy[0], p.xy[1])),
            judged,
        ))
        .map_err(|e| fail(&e))?
        .label("the body's centre (truth)")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], judged));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .label_font(("sans-serif", 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|e| fail(&e))?;
    root.present().map_err(|e| fail(&e))
}
