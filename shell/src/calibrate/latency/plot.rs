//! The latency calibration's figure (the thesis's 5.5), drawn with plotters.

use std::path::Path;

use super::{Collector, Explained, LagFit, SEARCH_MS, SWAY_PARTS, Signal, Sway, explain};
use crate::calibrate::intrinsics::CalibrationError;

impl Explained {
    /// The image's signal the sway `x` predicts.
    fn predict(&self, x: Sway) -> f64 {
        self.offset + (0..SWAY_PARTS).map(|k| self.weights[k] * x[k]).sum::<f64>()
    }
}

/// Draws the thesis's figure 5.5: both signals, normalised, against time, the
/// frames' shifted back by the lag; and the correlation against the lag.
pub fn plot(path: &Path, collector: &Collector, fit: &LagFit) -> Result<(), CalibrationError> {
    use plotters::prelude::*;
    let fail = |why: String| CalibrationError::Write {
        path: path.to_path_buf(),
        why,
    };
    let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, crate::odometry::FONT);
    let normalised = |s: &[(f64, f64)]| -> Vec<(f64, f64)> {
        let n = s.len().max(1) as f64;
        let mean = s.iter().map(|p| p.1).sum::<f64>() / n;
        let sd = (s.iter().map(|p| (p.1 - mean).powi(2)).sum::<f64>() / n)
            .sqrt()
            .max(1e-12);
        s.iter().map(|(t, v)| (*t, (v - mean) / sd)).collect()
    };
    let t0 = collector.states.first().map_or(0.0, |s| s.0);
    let lag = fit.stamp_lag_ms * 1e-3;
    // The image's motion the states predict at the lag: the feet's centroid, the
    // roll and the yaw, weighted as the fit found them.
    let explained = explain(&collector.frames, &collector.states, lag)
        .ok_or_else(|| fail("too few frames to draw".into()))?;
    let predicted: Signal = collector
        .states
        .iter()
        .map(|(t, x)| (*t, explained.predict(*x)))
        .collect();
    let feet = normalised(&predicted);
    let image = normalised(&collector.frames);
    let t_end = feet.last().map_or(1.0, |s| s.0 - t0).max(1e-3);
    let root = BitMapBackend::new(path, (1000, 700)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| fail(e.to_string()))?;
    let (top, bottom) = root.split_vertically(450);
    let mut chart = ChartBuilder::on(&top)
        .caption(
            format!(
                "stamp lag {:.1} ms (correlation {:.3}): the sway from the states and the image's motion",
                fit.stamp_lag_ms, fit.confidence
            ),
            ("sans-serif", 20),
        )
        .margin(14)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..t_end, -3.0..3.0)
        .map_err(|e| fail(e.to_string()))?;
    chart
        .configure_mesh()
        .x_desc("onboard time, s")
        .y_desc("normalised")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| fail(e.to_string()))?;
    let series: [(&str, Signal, RGBColor); 3] = [
        (
            "the states' sway: the feet's centroid across the body, roll, yaw",
            feet.iter().map(|(t, v)| (t - t0, *v)).collect(),
            BLUE,
        ),
        (
            "image motion at the frames' stamps",
            image.iter().map(|(t, v)| (t - t0, *v)).collect(),
            RED,
        ),
        (
            "image motion, stamps less the lag",
            image.iter().map(|(t, v)| (t - t0 - lag, *v)).collect(),
            GREEN,
        ),
    ];
    for (label, points, colour) in series {
        chart
            .draw_series(LineSeries::new(points, colour.stroke_width(2)))
            .map_err(|e| fail(e.to_string()))?
            .label(label)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 24, y)], colour.stroke_width(2))
            });
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font(("sans-serif", 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|e| fail(e.to_string()))?;
    let mut lower = ChartBuilder::on(&bottom)
        .margin(14)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(-SEARCH_MS..SEARCH_MS, 0.0..1.0)
        .map_err(|e| fail(e.to_string()))?;
    lower
        .configure_mesh()
        .x_desc("lag, ms")
        .y_desc("|correlation|")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| fail(e.to_string()))?;
    lower
        .draw_series(LineSeries::new(
            fit.curve.iter().copied(),
            BLACK.stroke_width(2),
        ))
        .map_err(|e| fail(e.to_string()))?;
    root.present().map_err(|e| fail(e.to_string()))
}
