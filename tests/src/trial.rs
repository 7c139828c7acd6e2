//! Trials: `untether-hil` and `untether` as processes over UDP on 127.0.0.1, the
//! onboard computer either the host build or the board's i586 build under
//! `qemu-i386`, judged by the HIL's ground truth.

use std::path::PathBuf;
use std::time::Duration;

use untether_core::protocol::{Faults, Message, Outcome, StatusQuery};

use crate::{Process, TruthRow, heading_change, read_truth};

/// Which build of `untether` runs.
#[derive(Clone, Debug)]
pub enum Onboard {
    /// The workspace's host build.
    Host,
    /// The board's i586 build at this path, under the emulator
    /// `UNTETHER_BOARD_RUNNER` names with its arguments (`cargo xtask board-trial`
    /// sets both: `qemu-i386 -cpu pentium2 -L /usr/i686-linux-gnu -E
    /// LD_LIBRARY_PATH=/usr/i686-linux-gnu/lib`).
    Board(PathBuf),
}

/// A file in the temporary folder, named for this test process.
pub fn temp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("untether-e2e-{}-{name}", std::process::id()))
}

/// The path of a shipped scenario file.
pub fn scenario(file: &str) -> String {
    format!("{}/../hil/scenarios/{file}", env!("CARGO_MANIFEST_DIR"))
}

/// Held by the real-time trial running in this test process: one runs at a time.
/// Real time is what these trials test, and two of them at once (a HIL and an
/// `untether` each) on CI's two cores would be measuring the contention instead.
static REAL_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// A HIL run and where it and the onboard computer record; the files go when it does.
pub struct Trial {
    /// The HIL.
    pub hil: Process,
    /// Its CSV truth log.
    pub truth: PathBuf,
    /// Its MCAP recording.
    pub hil_recording: PathBuf,
    /// The onboard computer's MCAP recording.
    pub recording: PathBuf,
    /// This process's real-time turn, held until the trial ends.
    _turn: std::sync::MutexGuard<'static, ()>,
}

impl Drop for Trial {
    fn drop(&mut self) {
        for file in [&self.truth, &self.hil_recording, &self.recording] {
            let _ = std::fs::remove_file(file);
        }
    }
}

impl Trial {
    /// Starts the HIL in real time on `scenario_path` for `seconds`, once no other
    /// trial of this test process runs.
    pub fn start(scenario_path: &str, name: &str, seconds: u32) -> Trial {
        // A trial that failed (and so poisoned the lock) has ended all the same.
        let turn = REAL_TIME
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        let truth = temp(&format!("{name}.csv"));
        let hil_recording = temp(&format!("{name}.hil.mcap"));
        let hil = Process::hil(
            scenario_path,
            &[
                "--duration",
                &seconds.to_string(),
                "--truth",
                truth.to_str().unwrap(),
                "--record",
                hil_recording.to_str().unwrap(),
            ],
        );
        Trial {
            hil,
            truth,
            hil_recording,
            recording: temp(&format!("{name}.mcap")),
            _turn: turn,
        }
    }

    /// Starts `untether run` against the HIL, subscribed to its motion capture and
    /// recording, with further `args`.
    pub fn untether(&self, onboard: &Onboard, args: &[&str]) -> Process {
        let robot = self
            .hil
            .address_of(untether_core::banner::ROBOT_LINK)
            .to_string();
        let mocap = self
            .hil
            .address_of(untether_core::banner::MOCAP)
            .to_string();
        let recording = self.recording.to_str().unwrap();
        let mut all = vec![
            "run",
            "--robot",
            &robot,
            "--operator-port",
            "0",
            "--mocap",
            &mocap,
            "--record",
            recording,
        ];
        all.extend_from_slice(args);
        match onboard {
            Onboard::Host => Process::start("untether", &all),
            Onboard::Board(binary) => {
                let runner = std::env::var("UNTETHER_BOARD_RUNNER")
                    .expect("UNTETHER_BOARD_RUNNER names the board's emulator and its arguments");
                let mut words = runner.split_whitespace();
                let mut command =
                    std::process::Command::new(words.next().expect("an emulator to run"));
                command.args(words).arg(binary).args(&all);
                Process::spawn(command)
            }
        }
    }
}

/// A finished plan run.
pub struct Walked {
    /// Truth rows from the settled stand until untether left.
    pub rows: Vec<TruthRow>,
    /// The trial, its recordings complete.
    pub trial: Trial,
    /// `untether`'s closing summary line.
    pub summary: String,
}

impl Walked {
    /// The overrun percentage `untether` reported.
    pub fn overrun_percent(&self) -> f64 {
        overrun_percent(&self.summary)
    }
}

/// The overrun percentage in what `untether` said (its closing summary line).
pub fn overrun_percent(said: &str) -> f64 {
    said.find(" overruns (")
        .and_then(|at| said[at + 11..].split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no overrun figure in {said:?}"))
}

/// What paces a race: the HIL in lock-step, or both programs on the wall clock.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Clock {
    /// `untether line eval` as it defaults: every run the same.
    Lockstep,
    /// `--realtime`: the frames come while the loop runs; one such trial at a time.
    Realtime,
}

/// Runs a plan to its end (`untether run` with the `--behaviour` items `plan` and
/// the arguments `more`), asking for the status once on the way, and returns the
/// truth rows from when it began walking (after `settle` seconds of simulated time).
pub fn plan_run(
    onboard: &Onboard,
    scenario_path: &str,
    name: &str,
    plan: &[&str],
    more: &[&str],
    seconds: u32,
    settle: f64,
) -> Walked {
    let trial = Trial::start(scenario_path, name, seconds);
    let mut args = more.to_vec();
    for item in plan {
        args.extend_from_slice(&["--behaviour", item]);
    }
    let mut process = trial.untether(onboard, &args);
    let to = process.address_of(untether_core::banner::OPERATOR);
    let status = untether_shell::operator::request(
        to,
        &Message::StatusQuery(StatusQuery { request_id: 77 }),
        Duration::from_secs(2),
    )
    .expect("the onboard computer answers a status query");
    assert_eq!(status.outcome, Outcome::Accepted);
    let status = process
        .wait_for_exit(Duration::from_secs(u64::from(seconds)))
        .expect("the plan ends");
    assert!(status.success());
    std::thread::sleep(Duration::from_millis(1200)); // the truth log flushes each second
    let summary = process
        .line_starting("untether: ")
        .expect("untether printed its summary");
    let rows = read_truth(&trial.truth);
    // From the settled stand to when untether left: the HIL's watchdog then crouches
    // the robot for good (another test's business).
    let rows: Vec<TruthRow> = rows.into_iter().filter(|r| r.time >= settle).collect();
    let end = rows
        .iter()
        .rposition(|r| r.faults & Faults::WATCHDOG.0 == 0)
        .map_or(0, |i| i + 1);
    Walked {
        rows: rows[..end].to_vec(),
        trial,
        summary,
    }
}

/// The thesis's trial: stand 2 s, 40 crawl steps, stand 1 s.
pub const FORTY_STEPS: [&str; 3] = ["stand,for=2", "walk,gait=crawl,steps=40", "stand,for=1"];

/// Checks a 40-step trial by the truth: 3.2 m ± 10 % ahead, heading change under
/// 10°, never fallen. Returns (ahead, aside, heading change in degrees).
pub fn assert_forty_steps(rows: &[TruthRow]) -> (f64, f64, f64) {
    let (a, b) = (rows.first().unwrap(), rows.last().unwrap());
    let ahead = b.position[0] - a.position[0];
    let aside = b.position[1] - a.position[1];
    let heading = heading_change(rows);
    assert!(rows.iter().all(|r| r.tilt < 0.5), "fell");
    assert!((ahead - 3.2).abs() <= 0.32, "went {ahead:.3} m");
    assert!(heading.abs() < 10.0, "turned {heading:.1}°");
    (ahead, aside, heading)
}

/// `untether line eval --json` by `onboard` on the Mobot course
/// (`hil/scenarios/mobot.toml`), seeing through the HIL's default camera as
/// `untether calibrate` measured it (`hil/calibrations/default.toml`), paced by
/// `clock`, the follow limited to `limit_s`: the one JSON object it printed
/// (checked to be the only one, with exactly the verdict's seven keys), and what
/// it logged (its closing summary among it).
pub fn line_eval(
    onboard: &Onboard,
    seed: u64,
    gait: &str,
    limit_s: u32,
    clock: Clock,
) -> (serde_json::Value, String) {
    // A real-time race takes its turn with the other real-time trials.
    let _turn = (clock == Clock::Realtime).then(|| {
        REAL_TIME
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    });
    let repo = |path: &str| format!("{}/../{path}", env!("CARGO_MANIFEST_DIR"));
    let record = temp(&format!("line-eval-{seed}-{gait}-{clock:?}.mcap"));
    let hil = crate::binary("untether-hil");
    let (seed, limit) = (seed.to_string(), limit_s.to_string());
    let args = [
        "line",
        "eval",
        "--scenario",
        &repo("hil/scenarios/mobot.toml"),
        "--config",
        &repo("hil/calibrations/default.toml"),
        "--seed",
        &seed,
        "--gait",
        gait,
        "--json",
        "--limit",
        &limit,
        "--record",
        record.to_str().unwrap(),
        "--hil",
        hil.to_str().unwrap(),
    ];
    let mut command = match onboard {
        Onboard::Host => std::process::Command::new(crate::binary("untether")),
        Onboard::Board(binary) => {
            let runner = std::env::var("UNTETHER_BOARD_RUNNER")
                .expect("UNTETHER_BOARD_RUNNER names the board's emulator and its arguments");
            let mut words = runner.split_whitespace();
            let mut command = std::process::Command::new(words.next().expect("an emulator"));
            command.args(words).arg(binary);
            command
        }
    };
    command.args(args);
    if clock == Clock::Realtime {
        command.arg("--realtime");
    }
    let output = command.output().expect("untether line eval runs");
    let truth = record.with_file_name(format!(
        "{}-hil.mcap",
        record.file_stem().unwrap().to_string_lossy()
    ));
    for file in [&record, &truth, &record.with_extension("png")] {
        let _ = std::fs::remove_file(file);
    }
    let said = format!(
        "{}{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    let objects: Vec<&str> = std::str::from_utf8(&output.stdout)
        .expect("UTF-8")
        .lines()
        .collect();
    assert_eq!(
        objects.len(),
        1,
        "exactly one line, the JSON object: {said}"
    );
    let verdict: serde_json::Value =
        serde_json::from_str(objects[0]).unwrap_or_else(|e| panic!("{e}: {said}"));
    let mut keys: Vec<&str> = verdict
        .as_object()
        .expect("an object")
        .keys()
        .map(String::as_str)
        .collect();
    keys.sort_unstable();
    assert_eq!(
        keys,
        [
            "distance_m",
            "fell",
            "gates",
            "lateral_max_m",
            "lateral_rms_m",
            "passed",
            "time_s"
        ],
        "{said}"
    );
    assert_eq!(
        output.status.success(),
        verdict["passed"] == verdict["gates"] && verdict["fell"] == false,
        "exit status 0 exactly for every gate and no fall: {said}"
    );
    (verdict, said)
}
