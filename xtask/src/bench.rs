//! The tick's instruction count on the board's build, by callgrind.

use std::process::Command;

use anyhow::{Context, Result, ensure};

use crate::figures::{readme, within};
use crate::targets::build_board;
use crate::{Ctx, output};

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

/// Instructions of one tick of the board's `untether` (estimation and control), by
/// callgrind: the difference of 1000 walking ticks and none, both after the same
/// warm-up, / 1000; then what each odometry estimator would add to it.
pub(crate) fn bench_tick(ctx: &Ctx) -> Result<TickCost> {
    let binary = build_board(ctx)?;
    let count = |ticks: u64, odometry: &str| -> Result<u64> {
        let out = std::env::temp_dir().join(format!(
            "untether-callgrind-{}-{ticks}-{odometry}.out",
            std::process::id()
        ));
        // The board's binary asks for /lib/ld-linux.so.2; Debian's cross loader stands in.
        let mut c = Command::new("valgrind");
        c.arg("--tool=callgrind")
            .arg(format!("--callgrind-out-file={}", out.display()))
            .arg("/usr/i686-linux-gnu/lib/ld-linux.so.2")
            .args(["--library-path", "/usr/i686-linux-gnu/lib"])
            .arg(&binary)
            .args(["bench-tick", "--ticks", &ticks.to_string()]);
        if !odometry.is_empty() {
            c.args(["--odometry", odometry]);
        }
        output(c)?;
        let text = std::fs::read_to_string(&out).context("callgrind wrote no profile")?;
        let _ = std::fs::remove_file(&out);
        text.lines()
            .find_map(|l| l.strip_prefix("summary: "))
            .and_then(|v| v.trim().parse().ok())
            .context("no summary line in the callgrind profile")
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
