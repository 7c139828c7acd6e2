//! End-to-end tests of untether live in `tests/`: they start the HIL and the onboard
//! stack and talk to them over real sockets, and hold the documentation in docs/ to
//! the code (the protocol's golden vectors).
//!
//! This library holds what those tests share: scripted joint trajectories (a stand,
//! a weight shift with a leg lift, an open-loop crawl) built on the core's inverse
//! kinematics, until the controller brings the real gaits, and a lock-step driver
//! that feeds them to the HIL in-process; process helpers; and [`recording`], which
//! reads MCAP recordings back and checks their messages against their schemas.
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod calibrations;
pub mod controlled;
pub mod recording;
pub mod trial;

use untether_core::kinematics::{LITTLEDOG, Leg};
use untether_core::protocol::{Command, Message, PdGains};
use untether_hil::physics::STAND_ANGLES;
use untether_hil::sim::{Simulation, Tick};

/// A scenario shipped in `hil/scenarios/`, by file name.
pub fn shipped_scenario(file: &str) -> untether_hil::scenario::Scenario {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../hil/scenarios")
        .join(file);
    untether_hil::scenario::Scenario::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

/// Runs `untether odometry eval --json` with `args` and returns its one JSON object
/// (checking that it succeeded and printed exactly one line).
pub fn odometry_eval(args: &[&std::ffi::OsStr]) -> serde_json::Value {
    let out = std::process::Command::new(binary("untether"))
        .args(["odometry", "eval", "--json"])
        .args(args)
        .output()
        .expect("untether runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).expect("UTF-8");
    assert_eq!(text.trim().lines().count(), 1, "exactly one line: {text}");
    serde_json::from_str(&text).expect("JSON")
}

/// PD gains the scripts command (the HIL physics notes' stable pair).
pub const GAINS: PdGains = PdGains { kp: 20.0, kd: 0.1 };

/// Feet positions (body frame) of the standing posture.
pub fn stand_feet() -> [[f64; 3]; 4] {
    Leg::ALL.map(|leg| {
        let i = leg.index() * 3;
        let p = LITTLEDOG.leg(leg).foot_position([
            STAND_ANGLES[i],
            STAND_ANGLES[i + 1],
            STAND_ANGLES[i + 2],
        ]);
        [p.x, p.y, p.z]
    })
}

/// Joint targets that put the feet at these body-frame positions.
///
/// Panics if a position is out of reach: a script that asks for one is a bug in
/// the test, not input.
pub fn joint_targets(feet: &[[f64; 3]; 4]) -> [f32; 12] {
    let mut targets = [0.0f32; 12];
    for leg in Leg::ALL {
        let [x, y, z] = feet[leg.index()];
        let q = LITTLEDOG
            .leg(leg)
            .inverse(nalgebra::Vector3::new(x, y, z))
            .unwrap_or_else(|e| panic!("script asks {leg:?} for {:?}: {e:?}", feet[leg.index()]));
        for (j, a) in q.iter().enumerate() {
            targets[leg.index() * 3 + j] = *a as f32;
        }
    }
    targets
}

/// A command with the scripts' gains.
pub fn command(sequence: u32, sent_at: u64, targets: [f32; 12]) -> Message {
    Message::Command(Command {
        sequence,
        sent_at,
        targets,
        gains: [GAINS; 12],
    })
}

/// A smooth step from 0 to 1 over s in [0, 1].
pub fn smooth(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    0.5 - 0.5 * (std::f64::consts::PI * s).cos()
}

/// Body-frame feet for a weight shift toward the three legs other than `lifted`,
/// then a lift of that foot by `height`, at time `t` (s) of a 4 s script:
/// shift 0–1 s, lift 1–1.5 s, hold to 2.5 s, lower to 3 s, shift back to 4 s.
pub fn shift_and_lift(t: f64, lifted: Leg, height: f64) -> [[f64; 3]; 4] {
    let mut feet = stand_feet();
    let others: Vec<usize> = (0..4).filter(|&i| i != lifted.index()).collect();
    // Move the body over the centroid of the support triangle, 80 % of the way.
    let centroid = others.iter().fold([0.0, 0.0], |c, &i| {
        [c[0] + feet[i][0] / 3.0, c[1] + feet[i][1] / 3.0]
    });
    let shift = 0.8 * (smooth(t) - smooth(t - 3.0));
    let lift = height * (smooth((t - 1.0) / 0.5) - smooth((t - 2.5) / 0.5));
    for (i, foot) in feet.iter_mut().enumerate() {
        foot[0] -= shift * centroid[0];
        foot[1] -= shift * centroid[1];
        if i == lifted.index() {
            foot[2] += lift;
        }
    }
    feet
}

/// A statically stable, quasi-static step sequence: the feet step forward one at a
/// time (HR, FR, HL, FL) by `step` m, `phase` s per foot. In each foot's phase the
/// body first moves 80 % of the way over the centroid of the other three feet, the
/// foot lifts by `height`, moves and lowers, and the body moves to the centre of the
/// four feet, so one round of four phases advances the body by `step`. Returns
/// body-frame feet at time `t` (s).
pub fn step_sequence(t: f64, step: f64, phase: f64, height: f64) -> [[f64; 3]; 4] {
    const ORDER: [Leg; 4] = [
        Leg::HindRight,
        Leg::FrontRight,
        Leg::HindLeft,
        Leg::FrontLeft,
    ];
    let home = stand_feet();
    let t = t.max(0.0);
    let n = (t / phase).floor() as usize;
    let s = (t - n as f64 * phase) / phase;
    let (round, current) = (n / 4, n % 4);
    // World x advance of each foot: whole steps so far, the current one in progress.
    let advance = |k: usize, progress: f64| {
        let before = round as f64 + if k < current { 1.0 } else { 0.0 };
        before + if k == current { progress } else { 0.0 }
    };
    let foot = |leg: Leg, progress: f64| {
        let k = ORDER.iter().position(|&l| l == leg).unwrap_or(0);
        let h = home[leg.index()];
        [h[0] + step * advance(k, progress), h[1], h[2]]
    };
    let centre = |progress: f64| {
        Leg::ALL.iter().fold([0.0, 0.0], |c, &l| {
            let f = foot(l, progress);
            [c[0] + f[0] / 4.0, c[1] + f[1] / 4.0]
        })
    };
    let swing = ORDER[current];
    let others = Leg::ALL
        .iter()
        .filter(|&&l| l != swing)
        .fold([0.0, 0.0], |c, &l| {
            let f = foot(l, 0.0);
            [c[0] + f[0] / 3.0, c[1] + f[1] / 3.0]
        });
    let (before, after) = (centre(0.0), centre(1.0));
    let over = [
        0.2 * before[0] + 0.8 * others[0],
        0.2 * before[1] + 0.8 * others[1],
    ];
    let (a, b) = (smooth(s / 0.3), smooth((s - 0.7) / 0.3));
    let body = [0, 1].map(|i| before[i] + (over[i] - before[i]) * a + (after[i] - over[i]) * b);
    let progress = smooth((s - 0.35) / 0.3);
    let lift = height * (smooth((s - 0.3) / 0.15) - smooth((s - 0.55) / 0.15));
    Leg::ALL.map(|leg| {
        let mut f = foot(leg, if leg == swing { progress } else { 0.0 });
        if leg == swing {
            f[2] += lift;
        }
        [f[0] - body[0], f[1] - body[1], f[2]]
    })
}

/// Runs the simulation for `ticks` 10 ms ticks, sending the command `script`
/// returns for each tick's start time (s), or none where it returns `None`.
pub fn run(
    sim: &mut Simulation,
    ticks: usize,
    mut script: impl FnMut(f64) -> Option<[f32; 12]>,
) -> Vec<Tick> {
    let mut out = Vec::with_capacity(ticks);
    let mut sequence = 0;
    for _ in 0..ticks {
        let t = sim.time_us() as f64 * 1e-6;
        if let Some(targets) = script(t) {
            sequence += 1;
            sim.receive(&command(sequence, sim.time_us(), targets));
        }
        out.push(sim.tick());
    }
    out
}

/// The onboard side of the robot link, for tests: a UDP socket on 127.0.0.1 that
/// speaks the core protocol to a HIL.
pub struct RobotLinkClient {
    socket: std::net::UdpSocket,
    hil: std::net::SocketAddr,
}

impl RobotLinkClient {
    /// A client of the HIL at `hil`.
    pub fn new(hil: std::net::SocketAddr) -> std::io::Result<Self> {
        let socket = std::net::UdpSocket::bind("127.0.0.1:0")?;
        Ok(RobotLinkClient { socket, hil })
    }

    /// The HIL's address.
    pub fn hil(&self) -> std::net::SocketAddr {
        self.hil
    }

    /// Sends raw bytes to the HIL.
    pub fn send_raw(&self, datagram: &[u8]) -> std::io::Result<()> {
        self.socket.send_to(datagram, self.hil).map(|_| ())
    }

    /// Sends a message to the HIL.
    pub fn send(&self, message: &Message) -> std::io::Result<()> {
        let mut buffer = [0u8; untether_core::protocol::MAX_FRAME];
        let frame = untether_core::protocol::encode(message, &mut buffer)
            .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidInput, e))?;
        self.send_raw(frame)
    }

    /// The next message from the HIL within `timeout`, if one decodes.
    pub fn receive(&self, timeout: std::time::Duration) -> Option<Message> {
        self.socket.set_read_timeout(Some(timeout)).ok()?;
        let mut buffer = [0u8; 1024];
        let (len, _) = self.socket.recv_from(&mut buffer).ok()?;
        untether_core::protocol::decode(&buffer[..len]).ok()
    }

    /// Sends a Hello and waits for the HIL's answer.
    pub fn handshake(&self) -> Option<untether_core::protocol::Hello> {
        let hello = Message::Hello(untether_core::protocol::Hello {
            protocol_version: untether_core::protocol::VERSION,
            peer: untether_core::protocol::Peer::Onboard,
            session: 1,
        });
        for _ in 0..20 {
            self.send(&hello).ok()?;
            let deadline = std::time::Instant::now() + std::time::Duration::from_millis(200);
            while std::time::Instant::now() < deadline {
                if let Some(Message::Hello(h)) = self.receive(std::time::Duration::from_millis(50))
                {
                    return Some(h);
                }
            }
        }
        None
    }
}

/// Runs a core gait on the simulation in-process for `seconds` after a 1 s blend
/// from the start posture into the gait's first posture; returns every tick.
pub fn walk(
    sim: &mut Simulation,
    kind: untether_core::gait::GaitKind,
    params: untether_core::gait::GaitParams,
    seconds: f64,
) -> Vec<Tick> {
    use untether_core::time::Instant;
    let mut gait = untether_core::gait::Gait::new(kind, params, LITTLEDOG, Instant::ZERO)
        .expect("valid gait parameters");
    let (first, _) = gait
        .joint_targets(Instant::ZERO)
        .expect("reachable first posture");
    let ticks = ((seconds + 1.0) * 100.0).round() as usize;
    run(sim, ticks, |t| {
        let q = if t < 1.0 {
            std::array::from_fn(|i| STAND_ANGLES[i] + (first[i] - STAND_ANGLES[i]) * smooth(t))
        } else {
            let at = Instant::from_micros(((t - 1.0) * 1e6).round() as u64);
            gait.joint_targets(at).expect("reachable gait posture").0
        };
        Some(q.map(|v| v as f32))
    })
}

/// How long a started program may take to print its start line (the board's build
/// under qemu included) before the test gives up on it.
pub const START_WAIT: std::time::Duration = std::time::Duration::from_secs(60);

/// A child process that is killed when dropped, so a failing test leaves nothing
/// running.
pub struct Process {
    /// The child.
    pub child: std::process::Child,
    /// Its first line of standard output.
    pub first_line: String,
    /// The lines of standard output after the first, as they come.
    pub rest: std::sync::Arc<std::sync::Mutex<Vec<String>>>,
}

impl Drop for Process {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Process {
    /// Starts `untether-hil` on `scenario` on ports of the system's choosing (its
    /// robot link, motion capture and camera), with `extra` arguments after.
    pub fn hil(scenario: &str, extra: &[&str]) -> Process {
        let mut args = vec![
            "--scenario",
            scenario,
            "--robot-port",
            "0",
            "--mocap-port",
            "0",
            "--camera-port",
            "0",
        ];
        args.extend_from_slice(extra);
        Process::start("untether-hil", &args)
    }

    /// The arguments of `untether run` against this HIL: its robot link, motion
    /// capture and camera, paced by `pace` (`robot` or `wall`), the operator on a
    /// port of the system's choosing.
    pub fn run_against(&self, pace: &str) -> Vec<String> {
        let at = |what| self.address_of(what).to_string();
        [
            "run".to_string(),
            "--robot".into(),
            at(untether_core::banner::ROBOT_LINK),
            "--mocap".into(),
            at(untether_core::banner::MOCAP),
            "--pace".into(),
            pace.into(),
            "--operator-port".into(),
            "0".into(),
            "--camera".into(),
            format!("tcp:{}", at(untether_core::banner::CAMERA)),
        ]
        .into()
    }

    /// Stops the program as Ctrl-C would (SIGTERM), so that it closes its
    /// recording, and waits for it to exit.
    pub fn terminate(mut self) {
        let signalled = std::process::Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status()
            .expect("kill runs");
        assert!(signalled.success(), "kill -TERM: {signalled}");
        self.wait_for_exit(std::time::Duration::from_secs(20))
            .expect("the program stops when asked");
    }

    /// Starts the workspace binary `name` with `args` and reads its first line.
    pub fn start(name: &str, args: &[&str]) -> Process {
        let mut command = std::process::Command::new(binary(name));
        command.args(args);
        Process::spawn(command)
    }

    /// Starts `command` and reads its first line of standard output.
    pub fn spawn(command: std::process::Command) -> Process {
        Process::spawn_logging(command, std::process::Stdio::inherit())
    }

    /// As [`Process::spawn`], with standard error going to `stderr` (a file, to
    /// read what the program logs as it would land in one).
    pub fn spawn_logging(
        mut command: std::process::Command,
        stderr: impl Into<std::process::Stdio>,
    ) -> Process {
        use std::io::BufRead;
        let mut child = command
            .stdout(std::process::Stdio::piped())
            .stderr(stderr)
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {command:?}: {e}"));
        let stdout = child.stdout.take().expect("piped");
        let mut reader = std::io::BufReader::new(stdout);
        let rest = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let lines = rest.clone();
        let (first, started) = std::sync::mpsc::channel();
        // Keep reading after the start line so the child never blocks on a full pipe.
        std::thread::spawn(move || {
            let mut first_line = String::new();
            let read = reader.read_line(&mut first_line).map(|_| first_line);
            if first.send(read).is_err() {
                return;
            }
            for line in reader.lines().map_while(Result::ok) {
                lines.lock().expect("not poisoned").push(line);
            }
        });
        let first_line = match started.recv_timeout(START_WAIT) {
            Ok(read) => read.expect("reads the start line"),
            Err(_) => {
                let _ = child.kill();
                let _ = child.wait();
                panic!("{command:?} printed no start line within {START_WAIT:?}");
            }
        };
        Process {
            child,
            first_line,
            rest,
        }
    }

    /// The first line after the start line that begins with `prefix`, if one came.
    pub fn line_starting(&self, prefix: &str) -> Option<String> {
        let lines = self.rest.lock().expect("not poisoned");
        lines.iter().find(|l| l.starts_with(prefix)).cloned()
    }

    /// The address the start line says `what` listens on
    /// (`untether_core::banner`: `ROBOT_LINK`, `MOCAP`, `OPERATOR`).
    pub fn address_of(&self, what: &str) -> std::net::SocketAddr {
        let line = &self.first_line;
        untether_core::banner::listens_on(line, what)
            .unwrap_or_else(|| panic!("no {what:?} address in {line:?}"))
            .parse()
            .unwrap_or_else(|e| panic!("{what:?} in {line:?}: {e}"))
    }

    /// Waits up to `timeout` for the child to exit.
    pub fn wait_for_exit(
        &mut self,
        timeout: std::time::Duration,
    ) -> Option<std::process::ExitStatus> {
        let until = std::time::Instant::now() + timeout;
        while std::time::Instant::now() < until {
            if let Ok(Some(status)) = self.child.try_wait() {
                return Some(status);
            }
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
        None
    }
}

/// The path of the workspace binary `name`: in the folder `UNTETHER_BIN_DIR` names
/// if it is set (`cargo xtask board-trial` points it at the release builds), else
/// built beside the running test.
///
/// `cargo test --workspace` builds `untether` and `untether-hil` before any test runs
/// (their own packages' tests need them).
pub fn binary(name: &str) -> std::path::PathBuf {
    let dir = match std::env::var_os("UNTETHER_BIN_DIR") {
        Some(dir) => std::path::PathBuf::from(dir),
        None => {
            let exe = std::env::current_exe().expect("the test knows where it is");
            // target/<profile>/deps/<test> → target/<profile>/<name>
            exe.parent()
                .and_then(|d| d.parent())
                .expect("target/<profile>/deps")
                .to_path_buf()
        }
    };
    let path = dir.join(name);
    assert!(
        path.exists(),
        "{} is not built: run `cargo build --workspace --bins` (cargo xtask ci does)",
        path.display()
    );
    path
}

pub use untether_recording::truth_log::{TruthRow, heading_change, read as read_truth};
