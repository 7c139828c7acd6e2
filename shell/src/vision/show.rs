//! The line detector on one picture, drawn (`untether line show`): what a frame's
//! band holds and the line the detector followed in it, for a person to check the
//! detector's reading of a view (a HIL snapshot, a camera's still).

use std::path::Path;

use super::Grey;
use super::line::{LineDetector, LineParams, Sighting};

/// Why a picture could not be shown.
#[derive(Debug, thiserror::Error)]
pub enum ShowError {
    /// The picture could not be read or decoded.
    #[error("{path}: {why}")]
    Read {
        /// The file.
        path: String,
        /// Why.
        why: String,
    },
    /// The band's middle row is not a fraction of the image's height it can sit at.
    #[error("band {0}: the band's middle row, a fraction of the height in [0.1, 0.9]")]
    Band(f64),
    /// The drawing could not be written.
    #[error("{path}: {why}")]
    Write {
        /// The file.
        path: String,
        /// Why.
        why: String,
    },
}

/// The band's edges, drawn across the image.
const BAND: [u8; 3] = [255, 210, 0];
/// The line followed, drawn over the band.
const LINE: [u8; 3] = [230, 20, 20];
/// The line's drawn width, pixels.
const LINE_PX: i64 = 5;

/// Reads the picture at `input` (PNG or JPEG), looks for the line in the band whose
/// middle row sits `band_centre` of its height from the top (as `camera.line_band`),
/// and writes it to `output` (PNG) with the band's edges in yellow and the line the
/// detector followed in red across the band. What the detector saw.
pub fn show(input: &Path, band_centre: f64, output: &Path) -> Result<Sighting, ShowError> {
    if !(0.1..=0.9).contains(&band_centre) {
        return Err(ShowError::Band(band_centre));
    }
    let read = |why: String| ShowError::Read {
        path: input.display().to_string(),
        why,
    };
    let mut rgb = image::open(input)
        .map_err(|e| read(e.to_string()))?
        .to_rgb8();
    let (width, height) = (rgb.width() as usize, rgb.height() as usize);
    let grey = Grey::from_rgb(width, height, rgb.as_raw()).map_err(|e| read(e.to_string()))?;
    let mut detector = LineDetector::new(LineParams {
        band_centre,
        ..LineParams::default()
    });
    let sighting = detector.detect(&grey);
    let band = detector.band(height);
    let mut paint = |x: i64, y: usize, colour: [u8; 3]| {
        if (0..width as i64).contains(&x) && y < height {
            rgb.put_pixel(x as u32, y as u32, image::Rgb(colour));
        }
    };
    for x in 0..width as i64 {
        // Dashed, so the ground shows between.
        if (x / 8) % 2 == 0 {
            paint(x, band.start, BAND);
            paint(x, band.end - 1, BAND);
        }
    }
    if let Some(line) = sighting.line {
        let middle = band.start as f64 + (band.len() - 1) as f64 / 2.0;
        let centre = (width - 1) as f64 / 2.0;
        for row in band.clone() {
            let x = (centre + line.offset_px + line.slant * (row as f64 - middle)).round() as i64;
            for dx in -LINE_PX / 2..=LINE_PX / 2 {
                paint(x + dx, row, LINE);
            }
        }
    }
    rgb.save_with_format(output, image::ImageFormat::Png)
        .map_err(|e| ShowError::Write {
            path: output.display().to_string(),
            why: e.to_string(),
        })?;
    Ok(sighting)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp(name: &str) -> std::path::PathBuf {
        std::env::temp_dir().join(format!("untether-show-{}-{name}", std::process::id()))
    }

    /// A picture of a bright stripe on grained grey: the stripe is found where it
    /// is, and drawn over in red across the band; the band's edges in yellow.
    #[test]
    fn a_line_in_a_picture_is_found_and_drawn_over() {
        let (w, h) = (320u32, 240u32);
        let picture = image::RgbImage::from_fn(w, h, |x, y| {
            // The stripe slants: 200 px at the top, 8 px left per 40 rows.
            let stripe = 200.0 - f64::from(y) * 0.2;
            let level = if (f64::from(x) - stripe).abs() <= 6.0 {
                220
            } else {
                110 + ((x * 7 + y * 13) % 11) as u8
            };
            image::Rgb([level, level, level])
        });
        let (input, output) = (temp("in.png"), temp("out.png"));
        picture.save(&input).unwrap();
        let sighting = show(&input, 0.5, &output).unwrap();
        let drawn = image::open(&output).unwrap().to_rgb8();
        for file in [&input, &output] {
            let _ = std::fs::remove_file(file);
        }
        let line = sighting.line.expect("the stripe is seen");
        // At the band's middle row (119.5) the stripe's centre is 176.1 px, the
        // image's centre 159.5.
        assert!((line.offset_px - 16.6).abs() < 1.0, "{line:?}");
        assert!((line.slant + 0.2).abs() < 0.05, "{line:?}");
        assert_eq!(drawn.get_pixel(176, 120).0, LINE);
        assert_eq!(drawn.get_pixel(0, 96).0, BAND);
        assert_ne!(drawn.get_pixel(176, 20).0, LINE, "only across the band");
    }

    /// A band out of range and a file that is no picture are refused, named.
    #[test]
    fn a_bad_band_or_picture_is_named() {
        let output = temp("none.png");
        let e = show(Path::new("Cargo.toml"), 0.95, &output).unwrap_err();
        assert!(e.to_string().contains("band 0.95"), "{e}");
        let e = show(Path::new("Cargo.toml"), 0.5, &output).unwrap_err();
        assert!(e.to_string().starts_with("Cargo.toml: "), "{e}");
        assert!(!output.exists());
    }
}
