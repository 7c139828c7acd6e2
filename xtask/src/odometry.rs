//! The odometry figures: lock-step evaluations on the runs, as a table.

use std::process::Command;

use anyhow::{Context, Result, ensure};

use crate::figures::{readme, within};
use crate::trials::release_programs;
use crate::{Ctx, output};

/// An error in metres as the odometry table prints it: centimetres, to the tenth of
/// a millimetre below 10 cm (where the 2 cm line falls), else to the millimetre.
pub(crate) fn centimetres(metres: f64) -> String {
    let cm = 100.0 * metres;
    if cm.abs() < 10.0 {
        format!("{cm:.2} cm")
    } else {
        format!("{cm:.1} cm")
    }
}

/// What the odometry runs found.
pub(crate) struct Odometry {
    /// The Markdown table.
    pub table: String,
    /// Each flat seed's final error of each estimator (`ESTIMATORS` order), m.
    pub flat: Vec<Vec<f64>>,
}

impl Odometry {
    /// Holds the runs to the README: the fused filter's mean and worst over the flat
    /// seeds within 10 % of its figures (lock-step runs repeat exactly), and on every
    /// seed the rolling-contact model beats the naive one and the fused filter the
    /// best single model.
    pub(crate) fn check(&self, ctx: &Ctx) -> Result<()> {
        let names = untether_core::odometry::ESTIMATORS;
        let at = |name: &str| {
            names
                .iter()
                .position(|n| *n == name)
                .context("an estimator")
        };
        let (naive, rolling, fused) = (at("naive")?, at("rolling")?, at("fused")?);
        for (seed, e) in self.flat.iter().enumerate() {
            ensure!(
                e[rolling] < e[naive],
                "flat seed {}: rolling {:.4} m is not below naive {:.4} m",
                seed + 1,
                e[rolling],
                e[naive]
            );
            let best = (0..names.len())
                .filter(|&i| i != fused)
                .map(|i| e[i])
                .fold(f64::INFINITY, f64::min);
            ensure!(
                e[fused] < best,
                "flat seed {}: fused {:.4} m is not below the best single model's {best:.4} m",
                seed + 1,
                e[fused]
            );
        }
        // The row's numbers: the five means, then "worst" and the five worst, cm.
        let row = readme(&ctx.root, "odometry, 40 steps, flat seeds 1–5")?;
        ensure!(
            row.len() >= 10,
            "README odometry row: ten figures expected, got {row:?}"
        );
        let column = self.flat.iter().map(|e| e[fused]);
        let mean = column.clone().sum::<f64>() / self.flat.len() as f64;
        let worst = column.fold(0.0, f64::max);
        within(
            "fused error, flat mean (cm)",
            100.0 * mean,
            row[fused],
            0.10,
        )?;
        within(
            "fused error, flat worst (cm)",
            100.0 * worst,
            row[names.len() + fused],
            0.10,
        )
    }
}

/// The odometry issue's runs: `untether odometry eval --scenario` (lock-step) on
/// flat seeds 1–5, low friction and 3° backlash, 40 crawl steps each, all at once
/// (each is paced by its own robot); recordings and plots in `runs/`. Returns a
/// Markdown table of every estimator's final error and, over the flat seeds, the
/// mean and the worst.
pub(crate) fn odometry(ctx: &Ctx) -> Result<Odometry> {
    let (bin, runs) = release_programs(ctx)?;
    let untether = bin.join("untether");
    let mut cases: Vec<(&str, u64)> = (1..=5).map(|seed| ("flat", seed)).collect();
    cases.extend([("low-friction", 1), ("backlash-3deg", 1)]);
    let children = cases
        .iter()
        .map(|(scenario, seed)| {
            let record = runs.join(format!("odometry-{scenario}-seed{seed}.mcap"));
            let mut c = Command::new(&untether);
            c.args(["odometry", "eval", "--json", "--steps", "40"])
                .args(["--seed", &seed.to_string()])
                .arg("--scenario")
                .arg(ctx.root.join(format!("hil/scenarios/{scenario}.toml")))
                .arg("--record")
                .arg(&record)
                .stdout(std::process::Stdio::piped());
            c.spawn()
                .with_context(|| format!("cannot start {}", untether.display()))
        })
        .collect::<Result<Vec<_>>>()?;
    let names = untether_core::odometry::ESTIMATORS;
    let mut table = format!(
        "| run | steps | distance | {} |\n|---|---|---|{}\n",
        names.join(" | "),
        "---|".repeat(names.len())
    );
    let mut flat: Vec<Vec<f64>> = Vec::new();
    let mut outputs = Vec::new();
    for ((scenario, seed), child) in cases.iter().zip(children) {
        let out = child.wait_with_output()?;
        ensure!(
            out.status.success(),
            "{scenario} seed {seed}: untether odometry eval failed"
        );
        outputs.push((format!("{scenario}, seed {seed}"), *scenario, out.stdout));
    }
    // The backlash run again, the fused filter told the robot's backlash.
    let told = output({
        let mut c = Command::new(&untether);
        c.args(["odometry", "eval", "--json", "--backlash-deg", "3", "--log"])
            .arg(runs.join("odometry-backlash-3deg-seed1.mcap"));
        c
    })?;
    outputs.push((
        "backlash-3deg, seed 1, the filter told 3°".into(),
        "backlash-3deg",
        told.into_bytes(),
    ));
    for (label, scenario, stdout) in outputs {
        let v: serde_json::Value = serde_json::from_slice(&stdout)
            .with_context(|| format!("{label}: not one JSON object"))?;
        let errors: Vec<f64> = names
            .iter()
            .map(|n| v["final_error_m"][n].as_f64().unwrap_or(f64::NAN))
            .collect();
        let cells: Vec<String> = names
            .iter()
            .zip(&errors)
            .map(|(n, e)| {
                format!(
                    "{} ({:.2} %)",
                    centimetres(*e),
                    v["drift_percent"][n].as_f64().unwrap_or(f64::NAN)
                )
            })
            .collect();
        table += &format!(
            "| {label} | {} | {:.3} m | {} |\n",
            v["steps"],
            v["distance_m"].as_f64().unwrap_or(f64::NAN),
            cells.join(" | ")
        );
        if scenario == "flat" {
            flat.push(errors);
        }
    }
    let column = |i: usize| flat.iter().map(move |e| e[i]);
    let mean: Vec<String> = (0..names.len())
        .map(|i| centimetres(column(i).sum::<f64>() / flat.len() as f64))
        .collect();
    let worst: Vec<String> = (0..names.len())
        .map(|i| centimetres(column(i).fold(0.0, f64::max)))
        .collect();
    table += &format!(
        "| flat, mean of {} seeds | | | {} |\n",
        flat.len(),
        mean.join(" | ")
    );
    table += &format!("| flat, worst | | | {} |\n", worst.join(" | "));
    // Fused against the best single model, seed by seed.
    let fused = names
        .iter()
        .position(|n| *n == "fused")
        .context("no fused")?;
    let ratios: Vec<String> = flat
        .iter()
        .map(|e| {
            let best = (0..names.len())
                .filter(|&i| i != fused)
                .map(|i| e[i])
                .fold(f64::INFINITY, f64::min);
            format!("{:.2}", best / e[fused])
        })
        .collect();
    table += &format!(
        "\nbest single model's error / fused's, flat seeds 1–{}: {}\n",
        flat.len(),
        ratios.join(", ")
    );
    Ok(Odometry { table, flat })
}
