//! The README's headline figures, read back so that CI can hold the code to them:
//! a lock-step evaluation and a callgrind count repeat exactly, so a figure that
//! drifts from its row is a regression (or a README left behind).

use std::path::Path;

use anyhow::{Context, Result, ensure};

/// The numbers in the value cell (the second) of the README's figures row whose
/// first cell starts with `row`, in order. Digit groups split by a space are one
/// number ("95 662"); emphasis and units are skipped.
pub(crate) fn readme(root: &Path, row: &str) -> Result<Vec<f64>> {
    let text = std::fs::read_to_string(root.join("README.md")).context("reading README.md")?;
    let line = text
        .lines()
        .find(|l| {
            l.strip_prefix("| ")
                .is_some_and(|rest| rest.starts_with(row))
        })
        .with_context(|| format!("README.md has no figures row {row:?}"))?;
    let cell = line
        .split('|')
        .nth(2)
        .with_context(|| format!("README.md row {row:?} has no value cell"))?;
    let numbers = numbers(cell);
    ensure!(
        !numbers.is_empty(),
        "README.md row {row:?}: no number in {cell:?}"
    );
    Ok(numbers)
}

/// The numbers in `text` ("3.2 m / 1 234 µs" → 3.2, 1234).
fn numbers(text: &str) -> Vec<f64> {
    let chars: Vec<char> = text.chars().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < chars.len() {
        let starts = chars[i].is_ascii_digit()
            || (chars[i] == '−' || chars[i] == '-')
                && chars.get(i + 1).is_some_and(char::is_ascii_digit);
        if !starts || (i > 0 && chars[i - 1].is_ascii_alphanumeric()) {
            i += 1;
            continue;
        }
        let mut digits = String::new();
        if !chars[i].is_ascii_digit() {
            digits.push('-');
            i += 1;
        }
        loop {
            match chars.get(i) {
                Some(c) if c.is_ascii_digit() || *c == '.' => digits.push(*c),
                // A thousands group: a space, then exactly three digits.
                Some(' ')
                    if chars
                        .get(i + 1..i + 4)
                        .is_some_and(|g| g.iter().all(char::is_ascii_digit))
                        && !chars
                            .get(i + 4)
                            .is_some_and(|c| c.is_ascii_digit() || *c == '.') => {}
                _ => break,
            }
            i += 1;
        }
        if let Ok(v) = digits.trim_end_matches('.').parse() {
            out.push(v);
        }
    }
    out
}

/// Checks `measured` against the README's `figure` within `tolerance` (a fraction).
pub(crate) fn within(what: &str, measured: f64, figure: f64, tolerance: f64) -> Result<()> {
    let off = (measured - figure).abs() / figure.abs().max(f64::MIN_POSITIVE);
    ensure!(
        off <= tolerance,
        "{what}: measured {measured:.4}, the README says {figure} (off by {:.1} %, more than {:.0} %): a regression, or a README to update",
        100.0 * off,
        100.0 * tolerance
    );
    println!(
        "figures: {what}: {measured:.4} against the README's {figure} ({:+.2} %)",
        100.0 * (measured - figure) / figure
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_read_as_the_readme_writes_them() {
        assert_eq!(
            numbers("95 662 (319 µs at 300 MHz; budget 150 000)"),
            [95_662.0, 319.0, 300.0, 150_000.0]
        );
        assert_eq!(
            numbers("11 667 / 6 392 / 11 490 / 11 143"),
            [11_667.0, 6_392.0, 11_490.0, 11_143.0]
        );
        assert_eq!(
            numbers("98.3 / 13.2 / **1.41 cm**; worst 118.5 / 17.0 / **1.74 cm**"),
            [98.3, 13.2, 1.41, 118.5, 17.0, 1.74]
        );
        assert_eq!(numbers("3.224 m / −0.183 m / −1.4°"), [3.224, -0.183, -1.4]);
        assert_eq!(numbers("40 steps, M3 and x87"), [40.0]);
    }
}
