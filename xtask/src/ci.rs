//! Every check CI makes, in order, with one summary line.

use std::process::Command;
use std::time::Instant;

use anyhow::{Result, ensure};

use crate::bench::{bench_plan, bench_tick, bench_vision};
use crate::odometry::odometry;
use crate::targets::{MCUS, board, mcu};
use crate::trials::board_trial;
use crate::{Ctx, run};

/// One named step of the CI run.
pub(crate) type Step<'a> = Box<dyn Fn() -> Result<()> + 'a>;

/// The README's headline figures, measured again and held to it: the tick's, the
/// estimators', the vision's and the footstep planner's instruction counts
/// (callgrind, within 5 %) and the odometry runs (lock-step, within 10 %, and
/// their orderings).
pub(crate) fn figures(ctx: &Ctx) -> Result<()> {
    let cost = bench_tick(ctx)?;
    println!("{}", cost.report);
    cost.check(ctx)?;
    let vision = bench_vision(ctx)?;
    println!("{}", vision.report);
    vision.check(ctx)?;
    let plan = bench_plan(ctx)?;
    println!("{}", plan.report);
    plan.check(ctx)?;
    let odometry = odometry(ctx)?;
    println!("{}", odometry.table);
    odometry.check(ctx)
}

pub(crate) fn ci(ctx: &Ctx) -> Result<()> {
    let mcu_dir = ctx.mcu_dir();
    let mcu_cargo = |args: &[&str]| {
        let mut c = Command::new(&ctx.cargo);
        c.args(args).current_dir(&mcu_dir);
        c
    };
    let steps: Vec<(&str, Step<'_>)> = vec![
        (
            "fmt",
            Box::new(|| {
                run(ctx.cargo(&["fmt", "--all", "--", "--check"]))?;
                run(mcu_cargo(&["fmt", "--", "--check"]))
            }),
        ),
        (
            "clippy",
            Box::new(|| {
                run(ctx.cargo(&[
                    "clippy",
                    "--workspace",
                    "--all-targets",
                    "--",
                    "-D",
                    "warnings",
                ]))?;
                run(ctx.cargo(&[
                    "clippy",
                    "-p",
                    "untether-core",
                    "--features",
                    "f32",
                    "--all-targets",
                    "--",
                    "-D",
                    "warnings",
                ]))?;
                // The board's V4L2 capture, which no workspace build has (it cannot
                // share one with OpenCV).
                run(ctx.cargo(&[
                    "clippy",
                    "-p",
                    "untether-shell",
                    "--no-default-features",
                    "--features",
                    "v4l2",
                    "--all-targets",
                    "--",
                    "-D",
                    "warnings",
                ]))?;
                for (target, features, _, _) in MCUS {
                    let mut args = vec!["clippy", "--release", "--target", target];
                    args.extend_from_slice(features);
                    args.extend_from_slice(&["--", "-D", "warnings"]);
                    run(mcu_cargo(&args))?;
                }
                Ok(())
            }),
        ),
        (
            "no_std",
            Box::new(|| {
                // On the host, std leaks into the core's method resolution through
                // dependencies' features; a bare-metal target has none to leak.
                run(ctx.cargo(&[
                    "check",
                    "-p",
                    "untether-core",
                    "--target",
                    "thumbv7m-none-eabi",
                ]))?;
                run(ctx.cargo(&[
                    "check",
                    "-p",
                    "untether-core",
                    "--features",
                    "f32",
                    "--target",
                    "thumbv7em-none-eabihf",
                ]))
            }),
        ),
        (
            "doc",
            Box::new(|| {
                let mut doc = ctx.cargo(&["doc", "--workspace", "--no-deps"]);
                doc.env("RUSTDOCFLAGS", "-D warnings");
                run(doc)
            }),
        ),
        (
            "test",
            Box::new(|| {
                // The end-to-end tests start the workspace's binaries as processes.
                run(ctx.cargo(&["build", "--workspace", "--bins"]))?;
                run(ctx.cargo(&["test", "--workspace"]))
            }),
        ),
        (
            "test-features",
            Box::new(|| {
                run(ctx.cargo(&["test", "-p", "untether-core", "--features", "f32"]))?;
                // The board's V4L2 capture (see clippy).
                run(ctx.cargo(&[
                    "test",
                    "-p",
                    "untether-shell",
                    "--no-default-features",
                    "--features",
                    "v4l2",
                    "--lib",
                    "camera::v4l2",
                ]))
            }),
        ),
        (
            "board",
            Box::new(|| board(ctx).map(|r| println!("{}", r.row()))),
        ),
        ("board-trial", Box::new(|| board_trial(ctx))),
        ("figures", Box::new(|| figures(ctx))),
        (
            "mcu",
            Box::new(|| mcu(ctx).map(|rows| rows.iter().for_each(|r| println!("{}", r.row())))),
        ),
    ];
    let mut results = Vec::new();
    for (name, step) in &steps {
        println!("\n==> {name}");
        let started = Instant::now();
        let outcome = step();
        if let Err(e) = &outcome {
            eprintln!("==> {name} FAILED: {e:#}");
        }
        results.push((*name, outcome.is_ok(), started.elapsed()));
    }
    println!("\n==> summary");
    for (name, ok, took) in &results {
        println!(
            "{:<10} {:<4} {:>6.1} s",
            name,
            if *ok { "ok" } else { "FAIL" },
            took.as_secs_f64()
        );
    }
    let failed = results.iter().filter(|r| !r.1).count();
    println!("ci: {} passed, {} failed", results.len() - failed, failed);
    ensure!(failed == 0, "{failed} CI step(s) failed");
    Ok(())
}
