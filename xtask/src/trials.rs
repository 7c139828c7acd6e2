//! The thesis's trial as processes (host and board builds) and the demo.

use std::path::PathBuf;
use std::process::{Command, Stdio};

use anyhow::{Context, Result, ensure};

use crate::targets::{QEMU_I386, board_with, build_board, host_reports, mcu_with};
use crate::{Ctx, run};

/// Builds the release `untether-hil` and `untether`; returns their folder and
/// `runs/` (made if need be), where the trials record.
pub(crate) fn release_programs(ctx: &Ctx) -> Result<(PathBuf, PathBuf)> {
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

/// Now as the recordings' file names write it.
fn stamp() -> String {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    untether_recording::file_stamp(now)
}

/// The thesis's trial: `untether-hil` and `untether` as processes over UDP, 40 crawl
/// steps of 8 cm; returns where the robot ended by the HIL's truth.
pub(crate) fn trial(ctx: &Ctx) -> Result<String> {
    use std::io::{BufRead, BufReader};
    let (bin, runs) = release_programs(ctx)?;
    let stamp = stamp();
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
            "--camera-port",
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
/// time, and races the Mobot course lock-step and in real time (its vision beside
/// the loop): the ignored end-to-end tests tests/tests/board_e2e.rs, given the
/// build, one at a time (a race beside a real-time trial would take the cores its
/// real time needs).
pub(crate) fn board_trial(ctx: &Ctx) -> Result<()> {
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
        "--test-threads",
        "1",
    ]);
    test.env("UNTETHER_BOARD_BIN", &binary)
        .env("UNTETHER_BOARD_RUNNER", QEMU_I386.join(" "))
        .env("UNTETHER_BIN_DIR", ctx.target_dir.join("release"));
    run(test)
}

/// A navigation course on the HIL, lock-step (`untether navigate eval --scenario
/// hil/scenarios/patches.toml`): the robot maps the patches through its camera and
/// crawls to the goal around them; returns the verdict, with where the recordings
/// and the map snapshots (a PNG every 15 s and after each plan made again) went.
pub(crate) fn navigate(ctx: &Ctx) -> Result<String> {
    let (bin, runs) = release_programs(ctx)?;
    let folder = runs.join(format!("navigate-{}", stamp()));
    let mut eval = Command::new(bin.join("untether"));
    eval.args(["navigate", "eval", "--scenario"])
        .arg(ctx.root.join("hil/scenarios/patches.toml"))
        .arg("--config")
        .arg(ctx.root.join("hil/calibrations/default.toml"))
        .arg("--out")
        .arg(&folder)
        .args(["--snapshots", "15"]);
    let out = eval
        .output()
        .context("cannot start untether navigate eval")?;
    let said = |bytes: &[u8]| String::from_utf8_lossy(bytes).trim().to_string();
    ensure!(
        out.status.success(),
        "{} failed ({}): {}",
        crate::describe(&eval),
        out.status,
        said(&out.stderr)
    );
    // The verdict and where the snapshots went, not the run's log.
    let stderr = String::from_utf8_lossy(&out.stderr);
    let verdict: Vec<&str> = stderr
        .lines()
        .filter(|l| l.contains(".toml: ") || l.contains("map snapshots in"))
        .collect();
    Ok(format!("{}\n{}", verdict.join("\n"), said(&out.stdout)))
}

pub(crate) fn demo(ctx: &Ctx) -> Result<()> {
    let trial = trial(ctx)?;
    let navigation = navigate(ctx)?;
    let hosts = host_reports(ctx, true)?;
    let board = board_with(ctx, &hosts)?;
    let mcus = mcu_with(ctx, &hosts)?;
    println!();
    println!("{trial}");
    println!();
    println!("{navigation}");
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
