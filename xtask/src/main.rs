//! untether's build glue: the multi-target matrix as one command.
//!
//! `cargo xtask ci` runs every check CI makes (format, lints, docs, tests on the
//! host, the board build with its instruction gate and emulated run, the Cortex-M
//! firmware under QEMU) and ends with one summary line. `cargo xtask demo` walks the
//! thesis's trial and a navigation course on the HIL, then runs the self-test on
//! every target and prints a table. The machine's packages come from
//! `scripts/setup.sh` (the Makefile runs it first); this program only builds and runs.

mod bench;
mod ci;
mod figures;
mod gate;
mod odometry;
mod report;
mod targets;
mod trials;

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, Stdio};

use anyhow::{Context, Result, ensure};

const USAGE: &str = "\
usage: cargo xtask <command>

  ci      every check CI makes: fmt, clippy, doc, tests, board, mcu
  demo    the thesis's trial (HIL + untether, 40 crawl steps), a navigation course
          (patches.toml, with map snapshots), then the self-test on the host, the
          board (qemu-i386) and two Cortex-M (qemu-system-arm)
  trial   the thesis's trial alone
  navigate  the navigation course alone
  board   build untether for the board, gate its instructions, run it under qemu-i386
  board-trial  the board's build walks the thesis's trial under qemu-i386 in real time,
               and trots the Mobot race lock-step and in real time (its vision on)
  mcu     build and run the Cortex-M self-test firmware under qemu-system-arm
  gate F  check binary F for instructions the board's CPU lacks
  bench-tick  instructions of one walking tick (estimate and control) of the board's build (callgrind)
  bench-vision  instructions a frame of the board's vision (line detector, tracker), and times beside OpenCV
  bench-plan  instructions a footstep plan and replan of the board's build (callgrind)
  odometry  the odometry figures: 40 crawl steps on flat (seeds 1-5), low friction and 3° backlash
  figures   bench-tick, bench-vision, bench-plan and odometry, each held to the README's figures (in ci)";

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let ctx = Ctx::new();
    let result = match args.iter().map(String::as_str).collect::<Vec<_>>()[..] {
        ["ci"] => ci::ci(&ctx),
        ["demo"] => trials::demo(&ctx),
        ["trial"] => trials::trial(&ctx).map(|line| println!("{line}")),
        ["navigate"] => trials::navigate(&ctx).map(|lines| println!("{lines}")),
        ["bench-tick"] => bench::bench_tick(&ctx).map(|cost| println!("{}", cost.report)),
        ["bench-vision"] => bench::bench_vision(&ctx).map(|cost| println!("{}", cost.report)),
        ["bench-plan"] => bench::bench_plan(&ctx).map(|cost| println!("{}", cost.report)),
        ["odometry"] => odometry::odometry(&ctx).map(|o| println!("{}", o.table)),
        ["figures"] => ci::figures(&ctx),
        ["board-trial"] => trials::board_trial(&ctx),
        ["board"] => targets::board(&ctx).map(|r| println!("{}", r.row())),
        ["mcu"] => targets::mcu(&ctx).map(|rows| rows.iter().for_each(|r| println!("{}", r.row()))),
        ["gate", path] => {
            targets::gate_binary(Path::new(path)).map(|summary| println!("{summary}"))
        }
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

pub(crate) struct Ctx {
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
pub(crate) fn run(mut command: Command) -> Result<()> {
    println!("+ {}", describe(&command));
    let status = command
        .status()
        .with_context(|| format!("cannot start {}", describe(&command)))?;
    ensure!(status.success(), "{} failed ({status})", describe(&command));
    Ok(())
}

/// Runs a command and returns its standard output; its standard error is shown.
pub(crate) fn output(mut command: Command) -> Result<String> {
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

pub(crate) fn describe(command: &Command) -> String {
    let mut s = command.get_program().to_string_lossy().into_owned();
    for a in command.get_args() {
        s.push(' ');
        s.push_str(&a.to_string_lossy());
    }
    s
}
