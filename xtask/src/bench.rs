//! The tick's, the vision's and the footstep planner's instruction counts on the
//! board's build, by callgrind.

use std::path::Path;
use std::process::Command;

use anyhow::{Context, Result, ensure};

use crate::figures::{readme, within};
use crate::targets::build_board;
use crate::{Ctx, output, run};

/// The most instructions one tick may cost on the board: 0.5 ms of its 10 ms at
/// 300 MHz and one instruction a cycle.
pub(crate) const TICK_BUDGET: f64 = 150_000.0;

/// What `bench_tick` counted.
pub(crate) struct TickCost {
    /// Instructions of one walking tick.
    pub per_tick: f64,
    /// What each estimator (and "all") would add to it, in `ESTIMATORS` order.
    pub extra: Vec<(&'static str, f64)>,
    /// The report, a line each.
    pub report: String,
}

impl TickCost {
    /// Holds the counts to the README's rows, within 5 % (callgrind counts repeat
    /// exactly; the walk they are counted on is a recorded one, so a change in the
    /// filter's branches shows).
    pub(crate) fn check(&self, ctx: &Ctx) -> Result<()> {
        let tick = readme(&ctx.root, "instructions of one walking tick")?[0];
        within("instructions of a walking tick", self.per_tick, tick, 0.05)?;
        let others = readme(&ctx.root, "what each other estimator would add")?;
        for ((name, cost), figure) in self.extra.iter().zip(&others) {
            within(&format!("instructions {name} adds"), *cost, *figure, 0.05)?;
        }
        ensure!(
            others.len() >= 4,
            "README: four estimators' costs expected, got {others:?}"
        );
        Ok(())
    }
}

/// The instructions the board's `binary` runs with `args`, by callgrind.
fn callgrind(binary: &Path, args: &[&str]) -> Result<u64> {
    let out = std::env::temp_dir().join(format!(
        "untether-callgrind-{}-{}.out",
        std::process::id(),
        args.join("-")
    ));
    // The board's binary asks for /lib/ld-linux.so.2; Debian's cross loader stands in.
    let mut c = Command::new("valgrind");
    c.arg("--tool=callgrind")
        .arg(format!("--callgrind-out-file={}", out.display()))
        .arg("/usr/i686-linux-gnu/lib/ld-linux.so.2")
        .args(["--library-path", "/usr/i686-linux-gnu/lib"])
        .arg(binary)
        .args(args);
    output(c)?;
    let text = std::fs::read_to_string(&out).context("callgrind wrote no profile")?;
    let _ = std::fs::remove_file(&out);
    text.lines()
        .find_map(|l| l.strip_prefix("summary: "))
        .and_then(|v| v.trim().parse().ok())
        .context("no summary line in the callgrind profile")
}

/// Instructions of one tick of the board's `untether` (estimation and control), by
/// callgrind: the difference of 1000 walking ticks and none, both after the same
/// warm-up, / 1000; then what each odometry estimator would add to it.
pub(crate) fn bench_tick(ctx: &Ctx) -> Result<TickCost> {
    let binary = build_board(ctx)?;
    let count = |ticks: u64, odometry: &str| -> Result<u64> {
        let ticks = ticks.to_string();
        let mut args = vec!["bench-tick", "--ticks", &ticks];
        if !odometry.is_empty() {
            args.extend(["--odometry", odometry]);
        }
        callgrind(&binary, &args)
    };
    let (none, thousand) = (count(0, "")?, count(1000, "")?);
    ensure!(
        thousand > none,
        "1000 ticks cost no more than none ({none}, {thousand})"
    );
    let per_tick = (thousand - none) as f64 / 1000.0;
    let mut lines = vec![format!(
        "bench-tick: one walking tick of the i586 build (the live fused estimate, then the controller) costs {per_tick:.0} instructions (callgrind); at 300 MHz and one instruction per cycle that is {:.1} µs of the 10 ms period ({:.2} %)",
        per_tick / 300.0,
        per_tick / 3e6 * 100.0,
    )];
    ensure!(
        per_tick <= TICK_BUDGET,
        "a tick costs {per_tick:.0} instructions, over its budget of {TICK_BUDGET}"
    );
    let names = untether_core::odometry::ESTIMATORS;
    let mut extra = Vec::new();
    for name in names.iter().copied().chain(["all"]) {
        let with = count(1000, name)?;
        ensure!(
            with > thousand,
            "{name} costs nothing ({with} vs {thousand})"
        );
        let cost = (with - thousand) as f64 / 1000.0;
        extra.push((name, cost));
        let what = if name == "all" {
            format!("all {} estimators together", names.len())
        } else {
            name.to_string()
        };
        lines.push(format!(
            "bench-tick: odometry, {what} besides: {cost:.0} instructions a tick ({:.1} µs at 300 MHz)",
            cost / 300.0
        ));
    }
    Ok(TickCost {
        per_tick,
        extra,
        report: lines.join("\n"),
    })
}

/// The most instructions the line detector may cost a 640 × 480 frame: 30 frames a
/// second in under a third of a 300 MHz CPU.
pub(crate) const LINE_BUDGET: f64 = 3e6;
/// The most the tracker may cost a frame (its pyramid and ten points): 20 frames a
/// second in under two thirds of the CPU.
pub(crate) const TRACK_BUDGET: f64 = 10e6;

/// What `bench_vision` counted, instructions a 640 × 480 frame.
pub(crate) struct VisionCost {
    /// The line detector.
    pub line: f64,
    /// The tracker: pyramid and ten points.
    pub track: f64,
    /// An RGB frame's conversion to grey.
    pub grey: f64,
    /// A frame's ground rectified onto the map's grid.
    pub ground: f64,
    /// The report, a line each.
    pub report: String,
}

impl VisionCost {
    /// Holds the counts to the README's row, within 5 %.
    pub(crate) fn check(&self, ctx: &Ctx) -> Result<()> {
        let row = readme(
            &ctx.root,
            "instructions a 640 × 480 frame on the board's build",
        )?;
        ensure!(
            row.len() >= 4,
            "README: line, track, grey and ground counts expected, got {row:?}"
        );
        for ((what, count), figure) in [
            ("the line detector", self.line),
            ("the tracker", self.track),
            ("a frame to grey", self.grey),
            ("the ground's rectification", self.ground),
        ]
        .into_iter()
        .zip(row)
        {
            within(
                &format!("instructions of {what}"),
                count / 1e6,
                figure,
                0.05,
            )?;
        }
        Ok(())
    }
}

/// Instructions a frame of the board's vision (`untether bench-vision`), by
/// callgrind: the difference of 20 frames and none, / 20; then the time a frame
/// takes here, the host's build beside OpenCV doing the same work.
pub(crate) fn bench_vision(ctx: &Ctx) -> Result<VisionCost> {
    let binary = build_board(ctx)?;
    const FRAMES: u64 = 20;
    let per_frame = |work: &str| -> Result<f64> {
        let frames = FRAMES.to_string();
        let none = callgrind(&binary, &["bench-vision", "--work", work, "--frames", "0"])?;
        let some = callgrind(
            &binary,
            &["bench-vision", "--work", work, "--frames", &frames],
        )?;
        ensure!(
            some > none,
            "{work}: {FRAMES} frames cost no more than none"
        );
        Ok((some - none) as f64 / FRAMES as f64)
    };
    let (line, track, grey, ground) = (
        per_frame("line")?,
        per_frame("track")?,
        per_frame("grey")?,
        per_frame("ground")?,
    );
    run(ctx.cargo(&["build", "--release", "-p", "untether-firmware"]))?;
    let host = ctx.target_dir.join("release/untether");
    let time = |work: &str, opencv: bool| -> Result<f64> {
        let mut c = Command::new(&host);
        c.args(["bench-vision", "--work", work, "--frames", "300", "--time"]);
        if opencv {
            c.arg("--opencv");
        }
        let out = output(c)?;
        out.lines()
            .find_map(|l| l.strip_suffix(" ms a frame"))
            .and_then(|v| v.trim().parse().ok())
            .context("bench-vision printed no time")
    };
    let mut lines = Vec::new();
    for (work, what, count, budget) in [
        (
            "line",
            "the line detector (its band to grey, statistics, runs, lines)",
            line,
            Some(LINE_BUDGET),
        ),
        (
            "track",
            "the tracker (a grey frame's pyramid, 10 points from the frame before)",
            track,
            Some(TRACK_BUDGET),
        ),
        ("grey", "an RGB frame to grey", grey, None),
        (
            "ground",
            "the ground rectified onto the map's grid (2 cm cells, 3 m out)",
            ground,
            None,
        ),
    ] {
        let (ours, theirs) = (time(work, false)?, time(work, true)?);
        lines.push(format!(
            "bench-vision: {what}: {:.2} M instructions a 640 × 480 frame on the i586 build (callgrind; {:.1} ms at 300 MHz); here {ours:.3} ms a frame, OpenCV {theirs:.3} ms",
            count / 1e6,
            count / 300e3,
        ));
        if let Some(budget) = budget {
            ensure!(
                count <= budget,
                "{what} costs {count:.0} instructions a frame, over its budget of {budget}"
            );
        }
    }
    Ok(VisionCost {
        line,
        track,
        grey,
        ground,
        report: lines.join("\n"),
    })
}

/// What `bench_plan` counted: instructions of a footstep plan on the board's build.
pub(crate) struct PlanCost {
    /// A plan from the start.
    pub plan: f64,
    /// A replan a third of the way along.
    pub replan: f64,
    /// The report, a line.
    pub report: String,
}

impl PlanCost {
    /// Holds the counts to the README's row, within 5 %.
    pub(crate) fn check(&self, ctx: &Ctx) -> Result<()> {
        let row = readme(&ctx.root, "instructions a plan on the board's build")?;
        ensure!(
            row.len() >= 2,
            "README: plan and replan counts expected, got {row:?}"
        );
        within("instructions of a plan", self.plan / 1e6, row[0], 0.05)?;
        within("instructions of a replan", self.replan / 1e6, row[1], 0.05)
    }
}

/// Instructions a footstep plan costs on the board (`untether bench-plan`), by
/// callgrind: the difference of the workload's 20 courses and none, / 20 (the
/// planner and the maps are made either way), for plans from the start and for
/// replans.
pub(crate) fn bench_plan(ctx: &Ctx) -> Result<PlanCost> {
    let binary = build_board(ctx)?;
    const PLANS: u64 = 20;
    let per_plan = |work: &str| -> Result<f64> {
        let none = callgrind(&binary, &["bench-plan", "--work", work, "--plans", "0"])?;
        let some = callgrind(
            &binary,
            &["bench-plan", "--work", work, "--plans", &PLANS.to_string()],
        )?;
        ensure!(some > none, "{work}: {PLANS} plans cost no more than none");
        Ok((some - none) as f64 / PLANS as f64)
    };
    let (plan, replan) = (per_plan("plan")?, per_plan("replan")?);
    let report = format!(
        "bench-plan: {:.1} M instructions a plan from the start, {:.1} M a replan, on the i586 build (callgrind; {:.0} ms and {:.0} ms at 300 MHz)",
        plan / 1e6,
        replan / 1e6,
        plan / 300e3,
        replan / 300e3,
    );
    Ok(PlanCost {
        plan,
        replan,
        report,
    })
}
