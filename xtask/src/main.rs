//! untether's build glue: the multi-target matrix as one command.
//!
//! `cargo xtask ci` runs every check CI makes (format, lints, docs, tests on the
//! host, the board build with its instruction gate and emulated run, the Cortex-M
//! firmware under QEMU) and ends with one summary line. `cargo xtask demo` runs the
//! self-test on every target and prints a table. The machine's packages come from
//! `scripts/setup.sh` (the Makefile runs it first); this program only builds and runs.

mod gate;
mod report;

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, Stdio};
use std::time::Instant;

use anyhow::{Context, Result, bail, ensure};

/// The tolerance of the cross-target comparison (the foundation issue's 1e-5).
const RELATIVE_TOLERANCE: f64 = 1e-5;
const BOARD_TARGET: &str = "i586-unknown-linux-gnu";
use untether_tests::trial::QEMU_I386;

const USAGE: &str = "\
usage: cargo xtask <command>

  ci      every check CI makes: fmt, clippy, doc, tests, board, mcu
  demo    the thesis's trial (HIL + untether, 40 crawl steps), then the self-test on
          the host, the board (qemu-i386) and two Cortex-M (qemu-system-arm)
  trial   the thesis's trial alone
  board   build untether for the board, gate its instructions, run it under qemu-i386
  board-trial  the board's build walks the thesis's trial under qemu-i386 in real time
  mcu     build and run the Cortex-M self-test firmware under qemu-system-arm
  gate F  check binary F for instructions the board's CPU lacks
  bench-tick  instructions of one walking tick (estimate and control) of the board's build (callgrind)
  odometry  the odometry figures: 40 crawl steps on flat (seeds 1-5), low friction and 3° backlash";

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let ctx = Ctx::new();
    let result = match args.iter().map(String::as_str).collect::<Vec<_>>()[..] {
        ["ci"] => ci(&ctx),
        ["demo"] => demo(&ctx),
        ["trial"] => trial(&ctx).map(|line| println!("{line}")),
        ["bench-tick"] => bench_tick(&ctx).map(|line| println!("{line}")),
        ["odometry"] => odometry(&ctx).map(|table| println!("{table}")),
        ["board-trial"] => board_trial(&ctx),
        ["board"] => board(&ctx).map(|r| println!("{}", r.row())),
        ["mcu"] => mcu(&ctx).map(|rows| rows.iter().for_each(|r| println!("{}", r.row()))),
        ["gate", path] => gate_binary(Path::new(path)).map(|summary| println!("{summary}")),
        ["help"] | ["--help"] | ["-h"] => {
            println!("{USAGE}");
            Ok(())
        }
        _ => {
            eprintln!("{USAGE}");
            return ExitCode::from(2);
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("xtask: {e:#}");
            ExitCode::FAILURE
        }
    }
}

struct Ctx {
    root: PathBuf,
    target_dir: PathBuf,
    cargo: String,
}

impl Ctx {
    fn new() -> Ctx {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"))
            .parent()
            .expect("xtask sits in the workspace")
            .to_path_buf();
        let target_dir = std::env::var_os("CARGO_TARGET_DIR")
            .map(PathBuf::from)
            .map(|d| if d.is_absolute() { d } else { root.join(d) })
            .unwrap_or_else(|| root.join("target"));
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        Ctx {
            root,
            target_dir,
            cargo,
        }
    }

    fn cargo(&self, args: &[&str]) -> Command {
        let mut c = Command::new(&self.cargo);
        c.args(args).current_dir(&self.root);
        c
    }

    fn mcu_dir(&self) -> PathBuf {
        self.root.join("firmware_target/mcu")
    }
}

/// Runs a command with its output shown; fails if it fails.
fn run(mut command: Command) -> Result<()> {
    println!("+ {}", describe(&command));
    let status = command
        .status()
        .with_context(|| format!("cannot start {}", describe(&command)))?;
    ensure!(status.success(), "{} failed ({status})", describe(&command));
    Ok(())
}

/// Runs a command and returns its standard output; its standard error is shown.
fn output(mut command: Command) -> Result<String> {
    println!("+ {}", describe(&command));
    let out = command
        .stderr(Stdio::inherit())
        .output()
        .with_context(|| format!("cannot start {}", describe(&command)))?;
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    print!("{stdout}");
    ensure!(
        out.status.success(),
        "{} failed ({})",
        describe(&command),
        out.status
    );
    Ok(stdout)
}

fn describe(command: &Command) -> String {
    let mut s = command.get_program().to_string_lossy().into_owned();
    for a in command.get_args() {
        s.push(' ');
        s.push_str(&a.to_string_lossy());
    }
    s
}

/// One target's self-test, compared with the host build of its scalar.
struct TargetRun {
    name: &'static str,
    scalar: &'static str,
    comparison: report::Comparison,
    /// A single-precision target against the host's double precision: what f32
    /// rounding costs.
    precision: Option<report::Comparison>,
}

impl TargetRun {
    fn row(&self) -> String {
        let c = &self.comparison;
        let mut row = format!(
            "{:<36} {:<6} {}/{} pass   max relative deviation from host {:.1e}, odometry positions within {:.1e} m",
            self.name, self.scalar, c.passed, c.total, c.worst_relative, c.worst_position_m
        );
        if let Some(p) = &self.precision {
            row += &format!(
                " (from the host's f64: {:.1e} relative, positions within {:.1e} m)",
                p.worst_relative, p.worst_position_m
            );
        }
        row
    }

    fn check(&self) -> Result<()> {
        let mut problems = self.comparison.problems.clone();
        if let Some(p) = &self.precision {
            problems.extend(p.problems.iter().map(|q| format!("{q} (f32 against f64)")));
        }
        if problems.is_empty() && self.comparison.passed == self.comparison.total {
            Ok(())
        } else {
            bail!("{}: {}", self.name, problems.join("; "))
        }
    }
}

/// The host's self-test reports, one per scalar: each target is compared number for
/// number with the host build of its own scalar.
struct HostReports {
    /// `untether selftest` (f64).
    f64: Vec<report::CheckLine>,
    /// The core's self-test built with `--features f32`, where an f32 target is
    /// compared.
    f32: Option<Vec<report::CheckLine>>,
}

/// A host self-test's report, every check passed.
fn host_selftest(ctx: &Ctx, args: &[&str], scalar: &str) -> Result<Vec<report::CheckLine>> {
    let text = output(ctx.cargo(args))?;
    let lines = report::parse(&text).map_err(anyhow::Error::msg)?;
    ensure!(
        lines.iter().all(|l| l.passed),
        "the host's {scalar} self-test failed"
    );
    Ok(lines)
}

/// The host's f64 report and, `with_f32`, its f32 one.
fn host_reports(ctx: &Ctx, with_f32: bool) -> Result<HostReports> {
    let f32 = with_f32.then(|| {
        host_selftest(
            ctx,
            &[
                "run",
                "--quiet",
                "-p",
                "untether-core",
                "--features",
                "f32",
                "--example",
                "selftest",
            ],
            "f32",
        )
    });
    Ok(HostReports {
        f64: host_selftest(
            ctx,
            &[
                "run",
                "--quiet",
                "-p",
                "untether-firmware",
                "--",
                "selftest",
            ],
            "f64",
        )?,
        f32: f32.transpose()?,
    })
}

fn compared(
    name: &'static str,
    scalar: &'static str,
    hosts: &HostReports,
    text: &str,
) -> Result<TargetRun> {
    let lines = report::parse(text).map_err(anyhow::Error::msg)?;
    let same = match (scalar, &hosts.f32) {
        ("f32", Some(f32)) => f32,
        ("f32", None) => bail!("{name}: no f32 host report to compare it with"),
        _ => &hosts.f64,
    };
    let run = TargetRun {
        name,
        scalar,
        comparison: report::compare(
            same,
            &lines,
            RELATIVE_TOLERANCE,
            report::POSITION_TOLERANCE_M,
        ),
        precision: (scalar == "f32").then(|| {
            report::compare(
                &hosts.f64,
                &lines,
                RELATIVE_TOLERANCE,
                report::F32_POSITION_TOLERANCE_M,
            )
        }),
    };
    run.check()?;
    Ok(run)
}

fn gate_binary(binary: &Path) -> Result<String> {
    let mut objdump = Command::new("objdump");
    objdump.args(["-d", "--no-show-raw-insn"]).arg(binary);
    let out = objdump
        .output()
        .context("cannot run objdump (binutils; scripts/setup.sh installs it)")?;
    ensure!(
        out.status.success(),
        "objdump failed on {}",
        binary.display()
    );
    let (instructions, findings) = gate::scan(&String::from_utf8_lossy(&out.stdout));
    ensure!(
        instructions > 1000,
        "objdump disassembled only {instructions} instructions"
    );
    if !findings.is_empty() {
        for f in findings.iter().take(20) {
            eprintln!("  {:?} in {}: {}", f.class, f.symbol, f.line);
        }
        bail!(
            "{}: {} instructions the board's CPU lacks (no CMOV/FCOMI/FCMOV, long NOP or SSE allowed)",
            binary.display(),
            findings.len()
        );
    }
    Ok(format!(
        "gate: {} instructions in {}, none that a Pentium-class CPU without CMOV and SSE lacks",
        instructions,
        binary.display()
    ))
}

/// Builds the board's `untether` (release, i586) and returns its path.
fn build_board(ctx: &Ctx) -> Result<PathBuf> {
    run(ctx.cargo(&[
        "build",
        "--release",
        "-p",
        "untether-firmware",
        // No plotting on the board (its font rasteriser's AVX2 paths fail the gate).
        "--no-default-features",
        "--target",
        BOARD_TARGET,
    ]))?;
    Ok(ctx.target_dir.join(BOARD_TARGET).join("release/untether"))
}

fn board_with(ctx: &Ctx, hosts: &HostReports) -> Result<TargetRun> {
    let binary = build_board(ctx)?;
    println!("{}", gate_binary(&binary)?);
    let qemu = |arg: &str| {
        let mut c = Command::new("timeout");
        c.arg("300")
            .arg("qemu-i386")
            .args(QEMU_I386)
            .arg(&binary)
            .arg(arg);
        c
    };
    let version = output(qemu("--version"))?;
    ensure!(
        version.trim() == format!("untether {}", env!("CARGO_PKG_VERSION")),
        "unexpected --version output on the board: {version:?}"
    );
    compared(
        "board i586 (qemu-i386 -cpu pentium2)",
        "f64",
        hosts,
        &output(qemu("selftest"))?,
    )
}

fn board(ctx: &Ctx) -> Result<TargetRun> {
    let hosts = host_reports(ctx, false)?;
    board_with(ctx, &hosts)
}

/// The emulated microcontrollers: (target, features, scalar, name).
const MCUS: [(&str, &[&str], &str, &str); 2] = [
    (
        "thumbv7m-none-eabi",
        &[],
        "f64",
        "Cortex-M3 (qemu lm3s6965evb)",
    ),
    (
        "thumbv7em-none-eabihf",
        &["--features", "f32"],
        "f32",
        "Cortex-M4F (qemu mps2-an386)",
    ),
];

fn mcu_with(ctx: &Ctx, hosts: &HostReports) -> Result<Vec<TargetRun>> {
    let mut runs = Vec::new();
    for (target, features, scalar, name) in MCUS {
        let mut c = Command::new(&ctx.cargo);
        c.args(["run", "--quiet", "--release", "--target", target])
            .args(features)
            .current_dir(ctx.mcu_dir());
        runs.push(compared(name, scalar, hosts, &output(c)?)?);
    }
    Ok(runs)
}

fn mcu(ctx: &Ctx) -> Result<Vec<TargetRun>> {
    let hosts = host_reports(ctx, true)?;
    mcu_with(ctx, &hosts)
}

/// The most instructions one tick may cost on the board: 0.5 ms of its 10 ms at
/// 300 MHz and one instruction a cycle.
const TICK_BUDGET: f64 = 150_000.0;

/// Instructions of one tick of the board's `untether` (estimation and control), by
/// callgrind: the difference of 1000 walking ticks and none, both after the same
/// warm-up, / 1000; then what each odometry estimator would add to it.
fn bench_tick(ctx: &Ctx) -> Result<String> {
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
    for name in names.iter().copied().chain(["all"]) {
        let with = count(1000, name)?;
        ensure!(
            with > thousand,
            "{name} costs nothing ({with} vs {thousand})"
        );
        let cost = (with - thousand) as f64 / 1000.0;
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
    Ok(lines.join("\n"))
}

/// Builds the release `untether-hil` and `untether`; returns their folder and
/// `runs/` (made if need be), where the trials record.
fn release_programs(ctx: &Ctx) -> Result<(PathBuf, PathBuf)> {
    run(ctx.cargo(&[
        "build",
        "--release",
        "-p",
        "untether-hil",
        "-p",
        "untether-firmware",
    ]))?;
    let runs = ctx.root.join("runs");
    std::fs::create_dir_all(&runs)?;
    Ok((ctx.target_dir.join("release"), runs))
}

/// An error in metres as the odometry table prints it: centimetres, to the tenth of
/// a millimetre below 10 cm (where the 2 cm line falls), else to the millimetre.
fn centimetres(metres: f64) -> String {
    let cm = 100.0 * metres;
    if cm.abs() < 10.0 {
        format!("{cm:.2} cm")
    } else {
        format!("{cm:.1} cm")
    }
}

/// The odometry issue's runs: `untether odometry eval --scenario` (lock-step) on
/// flat seeds 1–5, low friction and 3° backlash, 40 crawl steps each, all at once
/// (each is paced by its own robot); recordings and plots in `runs/`. Returns a
/// Markdown table of every estimator's final error and, over the flat seeds, the
/// mean and the worst.
fn odometry(ctx: &Ctx) -> Result<String> {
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
    Ok(table)
}

/// The thesis's trial: `untether-hil` and `untether` as processes over UDP, 40 crawl
/// steps of 8 cm; returns where the robot ended by the HIL's truth.
fn trial(ctx: &Ctx) -> Result<String> {
    use std::io::{BufRead, BufReader};
    let (bin, runs) = release_programs(ctx)?;
    let stamp = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let stamp = untether_recording::file_stamp(stamp);
    let truth = runs.join(format!("trial-{stamp}.truth.csv"));
    let hil_recording = runs.join(format!("trial-{stamp}.hil.mcap"));
    let recording = runs.join(format!("trial-{stamp}.mcap"));
    let scenario = ctx.root.join("hil/scenarios/flat.toml");
    let mut hil = Command::new(bin.join("untether-hil"))
        .arg("--scenario")
        .arg(&scenario)
        .args([
            "--robot-port",
            "0",
            "--mocap-port",
            "0",
            "--duration",
            "140",
            "--truth",
        ])
        .arg(&truth)
        .arg("--record")
        .arg(&hil_recording)
        .stdout(Stdio::piped())
        .spawn()
        .context("cannot start untether-hil")?;
    let mut line = String::new();
    BufReader::new(hil.stdout.take().context("piped")?).read_line(&mut line)?;
    print!("{line}");
    let address = |what: &str| {
        untether_core::banner::listens_on(&line, what)
            .map(str::to_string)
            .with_context(|| format!("untether-hil did not say where its {what} listens"))
    };
    let robot = address(untether_core::banner::ROBOT_LINK)?;
    let mocap = address(untether_core::banner::MOCAP)?;
    let status = Command::new(bin.join("untether"))
        .args(["run", "--robot", &robot, "--operator-port", "0"])
        .args(["--mocap", &mocap])
        .arg("--record")
        .arg(&recording)
        .args([
            "--behaviour",
            "stand,for=2",
            "--behaviour",
            "walk,gait=crawl,steps=40",
        ])
        .args(["--behaviour", "stand,for=1"])
        .status()
        .context("cannot start untether")?;
    std::thread::sleep(std::time::Duration::from_millis(1200));
    // SIGINT: the HIL closes its recording and exits.
    let _ = Command::new("kill")
        .args(["-INT", &hil.id().to_string()])
        .status();
    let _ = hil.wait();
    ensure!(status.success(), "untether failed ({status})");
    // From the settled stand until untether left: then the HIL's watchdog crouches
    // the robot for good.
    const WATCHDOG: u32 = 1;
    let mut rows: Vec<_> = untether_recording::truth_log::read(&truth)
        .into_iter()
        .filter(|r| r.time >= 2.0)
        .collect();
    let end = rows
        .iter()
        .rposition(|r| r.faults & WATCHDOG == 0)
        .map_or(0, |i| i + 1);
    rows.truncate(end);
    let (first, last) = (
        rows.first().context("no truth")?,
        rows.last().context("no truth")?,
    );
    let heading = untether_recording::truth_log::heading_change(&rows);
    let upright = rows.iter().all(|r| r.tilt < 0.5);
    Ok(format!(
        "trial: 40 crawl steps of 8 cm (plan 3.2 m): by the HIL's truth the body went {:.3} m ahead and {:.3} m to the left, heading changed {heading:.1}°, {}\nrecordings: {} (untether), {} (HIL, with the truth; CSV {})",
        last.position[0] - first.position[0],
        last.position[1] - first.position[1],
        if upright { "never fell" } else { "FELL" },
        recording.display(),
        hil_recording.display(),
        truth.display()
    ))
}

/// The board's build walks the 40-step trial under qemu-i386 against the HIL in real
/// time: the ignored end-to-end test tests/tests/board_e2e.rs, given the build.
fn board_trial(ctx: &Ctx) -> Result<()> {
    let binary = build_board(ctx)?;
    // The HIL as it is meant to run: optimised (the test profile's build of its own
    // code takes enough of the 2 cores to add overruns to the emulated board).
    run(ctx.cargo(&["build", "--release", "-p", "untether-hil"]))?;
    let mut test = ctx.cargo(&[
        "test",
        "-p",
        "untether-tests",
        "--test",
        "board_e2e",
        "--",
        "--ignored",
        "--nocapture",
    ]);
    test.env("UNTETHER_BOARD_BIN", &binary)
        .env("UNTETHER_BIN_DIR", ctx.target_dir.join("release"));
    run(test)
}

fn demo(ctx: &Ctx) -> Result<()> {
    let trial = trial(ctx)?;
    let hosts = host_reports(ctx, true)?;
    let board = board_with(ctx, &hosts)?;
    let mcus = mcu_with(ctx, &hosts)?;
    println!();
    println!("{trial}");
    println!();
    println!("untether self-test on every target");
    let f32 = hosts.f32.as_ref().map(|h| ("f32", h));
    for (scalar, host) in std::iter::once(("f64", &hosts.f64)).chain(f32) {
        println!(
            "{:<36} {:<6} {}/{} pass",
            "host x86_64",
            scalar,
            host.iter().filter(|l| l.passed).count(),
            host.len()
        );
    }
    for r in std::iter::once(&board).chain(&mcus) {
        println!("{}", r.row());
    }
    Ok(())
}

/// One named step of the CI run.
type Step<'a> = Box<dyn Fn() -> Result<()> + 'a>;

fn ci(ctx: &Ctx) -> Result<()> {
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
            "test-f32",
            Box::new(|| run(ctx.cargo(&["test", "-p", "untether-core", "--features", "f32"]))),
        ),
        (
            "board",
            Box::new(|| board(ctx).map(|r| println!("{}", r.row()))),
        ),
        ("board-trial", Box::new(|| board_trial(ctx))),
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
