//! `untether-hil`: the emulator's command line.
#![forbid(unsafe_code)]

use std::fs::File;
use std::io::{self, BufWriter};
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use clap::Parser;
use untether_hil::record::{McapLog, Recorder};
use untether_hil::scenario::{Scenario, ScenarioError};
use untether_hil::server::{Pace, Server, ServerConfig};
use untether_hil::truth::TruthLog;

/// untether-hil: the robot's low-level computer, its body and the world, over UDP.
#[derive(Parser)]
#[command(name = "untether-hil", version, about, long_about = None)]
#[command(subcommand_negates_reqs = true, args_conflicts_with_subcommands = true)]
struct Cli {
    /// Something else than running a scenario.
    #[command(subcommand)]
    command: Option<Command>,
    /// The scenario file (TOML; docs/scenarios.md).
    #[arg(long, value_name = "FILE", required = true)]
    scenario: Option<PathBuf>,
    /// Simulated time waits for the onboard computer (repeatable runs).
    #[arg(long, conflicts_with = "realtime")]
    lockstep: bool,
    /// Simulated time follows the wall clock (the default).
    #[arg(long)]
    realtime: bool,
    /// Seed of every error model and link fault.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Address to listen on.
    #[arg(long, default_value_t = IpAddr::V4(Ipv4Addr::LOCALHOST))]
    bind: IpAddr,
    /// UDP port of the robot link (0: any free port).
    #[arg(long, default_value_t = 7700)]
    robot_port: u16,
    /// UDP port of the motion-capture stream (0: any free port).
    #[arg(long, default_value_t = 7701)]
    mocap_port: u16,
    /// TCP port of the camera's frames, for scenarios with a camera (0: any free
    /// port).
    #[arg(long, default_value_t = 7702)]
    camera_port: u16,
    /// Stop after this many seconds of simulated time.
    #[arg(long, value_name = "SECONDS")]
    duration: Option<f64>,
    /// Record the run, with its ground truth, to this MCAP file (default
    /// `runs/hil-<start time>.mcap`; docs/recording.md).
    #[arg(long, value_name = "PATH", conflicts_with = "no_record")]
    record: Option<PathBuf>,
    /// Do not record the run.
    #[arg(long)]
    no_record: bool,
    /// Also write the ground truth as CSV to this file (docs/truth-log.md).
    #[arg(long, value_name = "PATH")]
    truth: Option<PathBuf>,
    /// Write what the scenario's camera sees of the world, the robot as the
    /// scenario sets it down, to this PNG, and exit.
    #[arg(long, value_name = "PNG")]
    snapshot: Option<PathBuf>,
}

#[derive(clap::Subcommand)]
enum Command {
    /// Draws a navigation course at random: no-step patches between a start and
    /// a goal, as a scenario file, and says whether a path exists.
    GenCourse {
        /// The seed: the same seed, the same course.
        #[arg(long)]
        seed: u64,
        /// How many patches.
        #[arg(long, default_value_t = 10)]
        patches: usize,
        /// From the start to the goal, m.
        #[arg(long, default_value_t = 3.0)]
        length: f64,
        /// Across the area the robot may walk in, m.
        #[arg(long, default_value_t = 1.6)]
        width: f64,
        /// The scenario file to write.
        #[arg(short = 'o', long = "output", value_name = "FILE")]
        output: PathBuf,
    },
}

/// Why the HIL could not run.
#[derive(Debug, thiserror::Error)]
enum HilError {
    /// The scenario file was refused.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// `--duration` is not a positive number of seconds.
    #[error("--duration: must be a positive number of seconds, got {0}")]
    Duration(f64),
    /// A socket could not be bound or read.
    #[error("cannot bind the HIL's sockets: {0}")]
    Bind(io::Error),
    /// A recording or truth log could not be created.
    #[error("{path}: {source}")]
    Output {
        /// The file.
        path: PathBuf,
        /// Why.
        source: io::Error,
    },
    /// The signal handler could not be installed.
    #[error("cannot install the Ctrl-C handler: {0}")]
    Signal(#[from] ctrlc::Error),
    /// The robot link failed while running.
    #[error("link failed: {0}")]
    Link(io::Error),
    /// Neither a scenario nor a command.
    #[error("--scenario FILE is required (or a command: gen-course)")]
    NoScenario,
    /// A course could not be drawn.
    #[error("gen-course: {0}")]
    Course(#[from] untether_hil::course::CourseError),
    /// A snapshot was asked of a scenario without a camera.
    #[error("--snapshot: scenario {0} has no [camera]")]
    NoCamera(String),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(&cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("untether-hil: {e}");
            ExitCode::from(2)
        }
    }
}

/// Draws a course and writes it.
fn gen_course(spec: untether_hil::course::CourseSpec, output: &Path) -> Result<(), HilError> {
    let course = untether_hil::course::generate(spec)?;
    std::fs::write(output, course.to_toml()).map_err(|source| HilError::Output {
        path: output.to_path_buf(),
        source,
    })?;
    let ruling = if course.path {
        "a path exists".to_string()
    } else if course.wall {
        "no path (a wall of patches across the area)".to_string()
    } else {
        "no path".to_string()
    };
    println!(
        "untether-hil: course {} ({} patches, {} m) written to {}: {ruling}",
        spec.seed,
        course.patches.len(),
        spec.length,
        output.display()
    );
    Ok(())
}

fn run(cli: &Cli) -> Result<(), HilError> {
    if let Some(Command::GenCourse {
        seed,
        patches,
        length,
        width,
        output,
    }) = &cli.command
    {
        let spec = untether_hil::course::CourseSpec {
            seed: *seed,
            patches: *patches,
            length: *length,
            width: *width,
        };
        return gen_course(spec, output);
    }
    let path = cli.scenario.as_deref().ok_or(HilError::NoScenario)?;
    let scenario = Scenario::load(path)?;
    if let Some(path) = &cli.snapshot {
        let image = untether_hil::render::snapshot(&scenario, cli.seed)
            .ok_or_else(|| HilError::NoCamera(path.display().to_string()))?;
        image.write_png(path).map_err(|source| HilError::Output {
            path: path.clone(),
            source,
        })?;
        println!(
            "untether-hil: the camera's view ({}×{}) written to {}",
            image.width,
            image.height,
            path.display()
        );
        return Ok(());
    }
    if let Some(d) = cli.duration
        && !(d.is_finite() && d > 0.0)
    {
        return Err(HilError::Duration(d));
    }
    let pace = if cli.lockstep {
        Pace::Lockstep
    } else {
        Pace::Realtime
    };
    let config = ServerConfig {
        scenario: scenario.clone(),
        seed: cli.seed,
        pace,
        robot_addr: SocketAddr::new(cli.bind, cli.robot_port),
        mocap_addr: SocketAddr::new(cli.bind, cli.mocap_port),
        camera_addr: SocketAddr::new(cli.bind, cli.camera_port),
        duration: cli.duration,
    };
    let mut server = Server::bind(&config).map_err(HilError::Bind)?;
    let record_path = (!cli.no_record).then(|| {
        cli.record
            .clone()
            .unwrap_or_else(|| untether_recording::default_path("hil-"))
    });
    let mut mcap = record_path
        .as_deref()
        .map(|path| {
            create(path, |file| {
                let log = McapLog::new(file)?;
                let mut log = if cli.lockstep {
                    log.on_robot_clock()
                } else {
                    log
                };
                if let Some(course) = scenario.course() {
                    log.course(&course)?;
                }
                Ok(log)
            })
        })
        .transpose()?;
    let mut truth = cli
        .truth
        .as_deref()
        .map(|path| create(path, TruthLog::new))
        .transpose()?;
    let robot = server.robot_addr().map_err(HilError::Bind)?;
    let mocap = server.mocap_addr().map_err(HilError::Bind)?;
    let camera = match server.camera_addr().map_err(HilError::Bind)? {
        Some(at) => format!(", camera listens on tcp {at} (frames to one client)"),
        None => String::new(),
    };
    println!(
        "untether-hil {}: scenario {} seed {} {}: robot link listens on udp {robot} (states to the Hello's sender), mocap listens on udp {mocap} (frames to subscribers){camera}, recording {}{}",
        env!("CARGO_PKG_VERSION"),
        scenario.name,
        cli.seed,
        if cli.lockstep { "lockstep" } else { "realtime" },
        record_path
            .as_ref()
            .map_or("off".to_string(), |p| p.display().to_string()),
        cli.truth
            .as_ref()
            .map_or(String::new(), |p| format!(", truth log {}", p.display())),
    );
    // Ctrl-C or a SIGTERM ends the run cleanly: the recording is closed.
    let stop = Arc::new(AtomicBool::new(false));
    let on_signal = stop.clone();
    ctrlc::set_handler(move || on_signal.store(true, Ordering::Relaxed))?;
    let mut recorders: Vec<&mut dyn Recorder> = Vec::new();
    if let Some(m) = mcap.as_mut() {
        recorders.push(m);
    }
    if let Some(t) = truth.as_mut() {
        recorders.push(t);
    }
    let summary = server.run(&stop, &mut recorders).map_err(HilError::Link)?;
    if let Some(c) = server.camera_counters() {
        eprintln!(
            "untether-hil: camera frames {} sent, {} with no client, {} clients refused, {} dropped",
            c.sent, c.unseen, c.refused, c.dropped
        );
    }
    let l = summary.link;
    eprintln!(
        "untether-hil: {:.2} s simulated in {:.2} s; states {}, commands {} accepted {} rejected {} stale; estops {}, releases {}; refused: {}; unexpected {}, hellos refused {}, subscribers refused {}",
        summary.simulated,
        summary.wall,
        l.states_sent,
        l.commands_accepted,
        l.commands_rejected,
        l.stale_commands,
        l.estops,
        l.releases,
        l.refused,
        l.unexpected,
        l.hellos_refused,
        l.subscribers_refused,
    );
    Ok(())
}

/// Creates `path` and its folder, and starts `log` on it.
fn create<L>(
    path: &Path,
    log: impl FnOnce(BufWriter<File>) -> io::Result<L>,
) -> Result<L, HilError> {
    let fail = |source| HilError::Output {
        path: path.to_path_buf(),
        source,
    };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(fail)?;
    }
    let file = File::create(path).map_err(fail)?;
    log(BufWriter::new(file)).map_err(fail)
}
