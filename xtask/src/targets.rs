//! The self-test on every target (the board under qemu-i386, two Cortex-M under
//! qemu-system-arm), each compared with the host build of its scalar.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail, ensure};

use crate::{Ctx, output, run};
use crate::{gate, report};

/// How the board's build runs here: a Pentium II (the closest qemu has to the GX1
/// that runs no i686-only instruction of ours: the gate checks), Debian's i386
/// cross libraries, and only those: the cross loader also searches `/lib32`, where
/// `libc6-i386` (pulled in by libclang) puts a libc of another build, and a loader
/// and libc of different builds hang in the first `pthread_create`.
pub(crate) const QEMU_I386: [&str; 7] = [
    "qemu-i386",
    "-cpu",
    "pentium2",
    "-L",
    "/usr/i686-linux-gnu",
    "-E",
    "LD_LIBRARY_PATH=/usr/i686-linux-gnu/lib",
];

/// The tolerance of the cross-target comparison (the foundation issue's 1e-5).
pub(crate) const RELATIVE_TOLERANCE: f64 = 1e-5;
pub(crate) const BOARD_TARGET: &str = "i586-unknown-linux-gnu";

/// One target's self-test, compared with the host build of its scalar.
pub(crate) struct TargetRun {
    name: &'static str,
    scalar: &'static str,
    comparison: report::Comparison,
    /// A single-precision target against the host's double precision: what f32
    /// rounding costs.
    precision: Option<report::Comparison>,
}

impl TargetRun {
    pub(crate) fn row(&self) -> String {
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
pub(crate) struct HostReports {
    /// `untether selftest` (f64).
    pub(crate) f64: Vec<report::CheckLine>,
    /// The core's self-test built with `--features f32`, where an f32 target is
    /// compared.
    pub(crate) f32: Option<Vec<report::CheckLine>>,
}

/// A host self-test's report, every check passed.
pub(crate) fn host_selftest(
    ctx: &Ctx,
    args: &[&str],
    scalar: &str,
) -> Result<Vec<report::CheckLine>> {
    let text = output(ctx.cargo(args))?;
    let lines = report::parse(&text).map_err(anyhow::Error::msg)?;
    ensure!(
        lines.iter().all(|l| l.passed),
        "the host's {scalar} self-test failed"
    );
    Ok(lines)
}

/// The host's f64 report and, `with_f32`, its f32 one.
pub(crate) fn host_reports(ctx: &Ctx, with_f32: bool) -> Result<HostReports> {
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

pub(crate) fn compared(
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

pub(crate) fn gate_binary(binary: &Path) -> Result<String> {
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
pub(crate) fn build_board(ctx: &Ctx) -> Result<PathBuf> {
    run(ctx.cargo(&[
        "build",
        "--release",
        "-p",
        "untether-firmware",
        // No plotting on the board (its font rasteriser's AVX2 paths fail the gate)
        // and no OpenCV; its V4L2 capture is its own.
        "--no-default-features",
        "--features",
        "v4l2",
        "--target",
        BOARD_TARGET,
    ]))?;
    Ok(ctx.target_dir.join(BOARD_TARGET).join("release/untether"))
}

pub(crate) fn board_with(ctx: &Ctx, hosts: &HostReports) -> Result<TargetRun> {
    let binary = build_board(ctx)?;
    println!("{}", gate_binary(&binary)?);
    let qemu = |arg: &str| {
        let mut c = Command::new("timeout");
        c.arg("300").args(QEMU_I386).arg(&binary).arg(arg);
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

pub(crate) fn board(ctx: &Ctx) -> Result<TargetRun> {
    let hosts = host_reports(ctx, false)?;
    board_with(ctx, &hosts)
}

/// The emulated microcontrollers: (target, features, scalar, name).
pub(crate) const MCUS: [(&str, &[&str], &str, &str); 2] = [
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

pub(crate) fn mcu_with(ctx: &Ctx, hosts: &HostReports) -> Result<Vec<TargetRun>> {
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

pub(crate) fn mcu(ctx: &Ctx) -> Result<Vec<TargetRun>> {
    let hosts = host_reports(ctx, true)?;
    mcu_with(ctx, &hosts)
}
