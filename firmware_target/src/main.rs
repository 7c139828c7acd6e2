//! `untether`: the onboard computer's program.
//! (Past 600 lines: the argument mapping of every subcommand; the navigation's
//! and the calibration's stand apart.)
//!
//! The command line only: each subcommand maps its arguments onto `untether-shell`
//! (a run is `untether_shell::session`), which does the work with `untether-core`.
//! One file past 600 lines: it is the clap definitions of every subcommand and their
//! thin mapping, kept together so the command line reads as one.
#![forbid(unsafe_code)]

#[cfg(feature = "opencv")]
mod calibrate;
mod navigate;

use std::io::Write;
use std::net::{SocketAddr, ToSocketAddrs};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand, ValueEnum};
use untether_core::kinematics::LITTLEDOG;
use untether_core::odometry::FusedParams;
use untether_core::protocol::{
    BehaviourRequest, Estop, Gait, Message, Outcome, Peer, Release, StatusQuery,
};
use untether_shell::config::{self, Config};
use untether_shell::odometry;
use untether_shell::operator::{self};
use untether_shell::plan::{self, Parameters, parse_step};
use untether_shell::record::{self};
use untether_shell::runner::Pace;
use untether_shell::session::{self, RunOptions};

/// untether: onboard software for a LittleDog-class quadruped.
#[derive(Parser)]
#[command(name = "untether", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the core's self-test: one line per check, then a summary; exit 1 on failure.
    Selftest,
    /// Run N walking ticks (the live estimate, then the controller) on a fixed
    /// state, no I/O, and print a checksum (the workload `cargo xtask bench-tick`
    /// counts instructions of).
    BenchTick {
        /// Ticks to run after the warm-up.
        #[arg(long, default_value_t = 1000)]
        ticks: u64,
        /// Also update these odometry estimators each tick (comma-separated, or
        /// `all`).
        #[arg(long, value_delimiter = ',')]
        odometry: Vec<String>,
    },
    /// Run the board's vision on N frames of a fixed 640 × 480 stream and print a
    /// checksum (the workload `cargo xtask bench-vision` counts instructions of).
    BenchVision {
        /// `line` (the line detector), `track` (pyramid and ten points), `grey`
        /// (a frame's conversion) or `ground` (a frame rectified onto the map's
        /// grid).
        #[arg(long)]
        work: String,
        /// Frames to run.
        #[arg(long, default_value_t = 100)]
        frames: u64,
        /// Also print the wall time a frame took.
        #[arg(long)]
        time: bool,
        /// Do the same work with OpenCV instead (host builds).
        #[cfg(feature = "opencv")]
        #[arg(long)]
        opencv: bool,
    },
    /// Plan N footstep plans of a fixed workload (3 m courses with ten
    /// patches) and print a checksum (the workload `cargo xtask bench-plan`
    /// counts instructions of).
    BenchPlan {
        /// `plan` (from the start) or `replan` (a third of the way along, a new
        /// patch under a footstep ahead).
        #[arg(long)]
        work: String,
        /// Plans to make, course after course.
        #[arg(long, default_value_t = 20)]
        plans: u64,
    },
    /// Run the 100 Hz controller against a robot (or the HIL).
    Run(RunArgs),
    /// Odometry: replay a recorded run through the estimators.
    Odometry {
        #[command(subcommand)]
        action: OdometryAction,
    },
    /// The line: the Mobot race on the HIL, judged by its truth.
    Line {
        #[command(subcommand)]
        action: LineAction,
    },
    /// Navigation to a goal across no-step patches on the HIL, judged by its truth.
    Navigate {
        #[command(subcommand)]
        action: navigate::NavigateAction,
    },
    /// Calibrate the camera (host builds, with OpenCV).
    #[cfg(feature = "opencv")]
    Calibrate {
        #[command(subcommand)]
        action: calibrate::CalibrateAction,
    },
    /// Send an operator message to a running `untether run`.
    Ctl(CtlArgs),
}

/// What `untether ctl` was asked.
#[derive(clap::Args)]
struct CtlArgs {
    /// The onboard computer's operator port, HOST:PORT.
    #[arg(long)]
    to: String,
    /// What to ask.
    action: Action,
    /// Walk: the gait.
    #[arg(long, value_enum, default_value_t = GaitArg::Crawl)]
    gait: GaitArg,
    /// Walk: forward speed, m/s (default: the gait's configured speed).
    #[arg(long)]
    speed: Option<f32>,
    /// Walk: steering in [-1, 1], positive turns left.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    steer: f32,
    /// Sway (m) or wiggle (scale) amplitude.
    #[arg(long)]
    amplitude: Option<f32>,
    /// Sway or wiggle period, s.
    #[arg(long)]
    period: Option<f32>,
    /// Navigate: the goal's x in the estimate's world (the run's start at
    /// the origin, facing +x), m.
    #[arg(long, allow_negative_numbers = true)]
    x: Option<f32>,
    /// Navigate: the goal's y, m.
    #[arg(long, allow_negative_numbers = true)]
    y: Option<f32>,
}

#[derive(Subcommand)]
enum OdometryAction {
    /// Replay a run through every estimator from its first state, judged by its
    /// motion capture, and print each one's error: a recording of `untether run`
    /// (with --mocap), or a fresh lock-step run on the HIL.
    Eval(EvalArgs),
    /// Cut a short excerpt of a recording, in the binary layout every target's
    /// self-test replays (the core's embedded walk was made this way).
    Excerpt(ExcerptArgs),
}

/// What `untether odometry excerpt` was asked.
#[derive(clap::Args)]
struct ExcerptArgs {
    /// The recording (MCAP, of `untether run` with --mocap).
    #[arg(long, value_name = "RUN.mcap")]
    log: PathBuf,
    /// Where the excerpt starts, seconds after the gait started.
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
    from: f64,
    /// States in it.
    #[arg(long, default_value_t = 200)]
    ticks: usize,
    /// The motion-capture body of the robot.
    #[arg(long, default_value_t = 1)]
    mocap_body: u16,
    /// The file to write.
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
}

/// What `untether odometry eval` was asked.
#[derive(clap::Args)]
#[command(group(clap::ArgGroup::new("source").required(true).args(["log", "scenario"])))]
struct EvalArgs {
    /// The recording (MCAP; docs/recording.md).
    #[arg(long, value_name = "RUN.mcap")]
    log: Option<PathBuf>,
    /// Instead: start `untether-hil --lockstep` on this scenario and walk it first.
    #[arg(long, value_name = "FILE")]
    scenario: Option<PathBuf>,
    /// With --scenario: crawl steps (gait cycles) to walk.
    #[arg(long, default_value_t = 40, requires = "scenario")]
    steps: u64,
    /// With --scenario: the HIL's seed.
    #[arg(long, default_value_t = 1, requires = "scenario")]
    seed: u64,
    /// With --scenario: where to record the walk (default
    /// `runs/odometry-<start time>.mcap`).
    #[arg(long, value_name = "PATH", requires = "scenario")]
    record: Option<PathBuf>,
    /// Print exactly one JSON object.
    #[arg(long)]
    json: bool,
    /// Draw each estimator's error against time to this PNG (default: the
    /// recording's path with `.png`).
    #[arg(long, value_name = "PATH")]
    plot: Option<PathBuf>,
    /// The robot's motion-capture body id.
    #[arg(long, default_value_t = 1)]
    mocap_body: u16,
    /// The gears' backlash the fused filter assumes, degrees (the whole dead band;
    /// default LittleDog's 2°, the middle of its 1–3°).
    #[arg(long, value_name = "DEGREES", allow_negative_numbers = true)]
    backlash_deg: Option<f64>,
}

#[derive(Subcommand)]
enum LineAction {
    /// Start `untether-hil --lockstep` on a course, stand 2 s, follow the line
    /// through the calibrated camera until it ends (or the limit), and judge the
    /// body's true track: gates passed, distance from the line, time, falls.
    Eval(LineEvalArgs),
    /// Look for the line in one picture (PNG or JPEG: a HIL snapshot, a camera's
    /// still) and draw what was found: the band's edges in yellow, the line
    /// followed in red (host builds).
    #[cfg(feature = "plot")]
    Show {
        /// The picture.
        #[arg(long, value_name = "FILE")]
        image: PathBuf,
        /// The band's middle row, a fraction of the image's height from the top
        /// (`camera.line_band`).
        #[arg(long, default_value_t = untether_shell::config::Camera::default().line_band)]
        band: f64,
        /// The drawing (PNG).
        #[arg(short, long, value_name = "PNG")]
        output: PathBuf,
    },
}

/// What `untether line eval` was asked.
#[derive(clap::Args)]
struct LineEvalArgs {
    /// The course: a scenario with a `[camera]`, `[[line]]`s and `[[gate]]`s.
    #[arg(long, value_name = "FILE")]
    scenario: PathBuf,
    /// The HIL's seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The gait.
    #[arg(long, value_enum, default_value_t = GaitArg::Crawl)]
    gait: GaitArg,
    /// The forward speed, m/s (default: the gait's).
    #[arg(long)]
    speed: Option<f64>,
    /// The configuration (TOML): its `[camera]` names the calibrations to see
    /// through (hil/calibrations/default.toml: the HIL's default camera's).
    #[arg(long, value_name = "FILE")]
    config: PathBuf,
    /// The longest the follow may take, s.
    #[arg(long, default_value_t = 400.0)]
    limit: f64,
    /// Race in real time: the HIL on the wall clock and the loop paced by it, the
    /// camera's frames coming while the loop runs (dropped when vision is busy), as
    /// on the robot; the loop's overruns are reported. Default: lock-step.
    #[arg(long)]
    realtime: bool,
    /// The onboard recording (default `runs/line-<start time>.mcap`); the HIL's,
    /// with its truth, beside it as `…-hil.mcap`.
    #[arg(long, value_name = "PATH")]
    record: Option<PathBuf>,
    /// Draw the course and the body's track on it to this PNG (default: the
    /// recording's path with `.png`).
    #[arg(long, value_name = "PATH")]
    plot: Option<PathBuf>,
    /// Print exactly one JSON object.
    #[arg(long)]
    json: bool,
    /// The HIL program (default: `untether-hil` beside this program, else on
    /// `PATH`).
    #[arg(long, value_name = "PATH")]
    hil: Option<PathBuf>,
}

#[derive(Clone, Copy, ValueEnum)]
enum Action {
    Stand,
    Walk,
    /// Walk along the line the camera sees.
    LineFollow,
    /// Crawl to the goal `--x`, `--y` on footholds planned around the no-step
    /// patches the camera maps.
    Navigate,
    Sway,
    Wiggle,
    Crouch,
    Stop,
    Status,
    /// Emergency stop: the robot crouches limp-safe and latches until `release`.
    Estop,
    /// Ends a latched emergency stop (and a fall, once the robot is upright).
    Release,
}

#[derive(Clone, Copy, ValueEnum)]
enum GaitArg {
    Crawl,
    Trot,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Selftest => return selftest(),
        Command::BenchTick { ticks, odometry } => {
            let names: Vec<&str> = if odometry.iter().any(|n| n == "all") {
                odometry::ESTIMATORS.to_vec()
            } else {
                odometry.iter().map(String::as_str).collect()
            };
            return match untether_shell::bench::odometry_ticks(ticks, &names) {
                Ok(checksum) => {
                    println!("checksum {checksum}");
                    ExitCode::SUCCESS
                }
                Err(why) => {
                    eprintln!("untether bench-tick: {why}");
                    ExitCode::from(2)
                }
            };
        }
        Command::BenchVision {
            work,
            frames,
            time,
            #[cfg(feature = "opencv")]
            opencv,
        } => {
            #[cfg(not(feature = "opencv"))]
            let opencv = false;
            use untether_shell::bench::vision::{VisionBenchError, run as run_vision};
            let ran = match run_vision(&work, frames, opencv) {
                Ok(ran) => ran,
                Err(e) => {
                    eprintln!("untether bench-vision: {e}");
                    let usage = matches!(e, VisionBenchError::UnknownWork { .. });
                    return if usage {
                        ExitCode::from(2)
                    } else {
                        ExitCode::FAILURE
                    };
                }
            };
            println!("checksum {}", ran.checksum);
            if time && frames > 0 {
                println!("{:.3} ms a frame", ran.per_frame_s * 1e3);
            }
            return ExitCode::SUCCESS;
        }
        Command::BenchPlan { work, plans } => {
            use untether_shell::bench::planning::{Work, run as run_plans};
            return match work.parse::<Work>() {
                Ok(work) => {
                    println!("checksum {}", run_plans(work, plans));
                    ExitCode::SUCCESS
                }
                Err(why) => {
                    eprintln!("untether bench-plan: {why}");
                    ExitCode::from(2)
                }
            };
        }
        Command::Run(args) => run(&args),
        Command::Odometry {
            action: OdometryAction::Eval(args),
        } => odometry_eval(&args),
        Command::Odometry {
            action: OdometryAction::Excerpt(args),
        } => odometry_excerpt(&args),
        Command::Line {
            action: LineAction::Eval(args),
        } => line_eval(&args),
        Command::Navigate {
            action: navigate::NavigateAction::Eval(args),
        } => navigate::eval(&args),
        #[cfg(feature = "plot")]
        Command::Line {
            action:
                LineAction::Show {
                    image,
                    band,
                    output,
                },
        } => line_show(&image, band, &output),
        #[cfg(feature = "opencv")]
        Command::Calibrate { action } => calibrate::run(&action),
        Command::Ctl(args) => ctl(&args),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("untether: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn selftest() -> ExitCode {
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    match untether_shell::write_selftest(&mut out).and_then(|s| out.flush().map(|()| s)) {
        Ok(summary) if summary.all_passed() => ExitCode::SUCCESS,
        Ok(_) => ExitCode::FAILURE,
        Err(e) => {
            eprintln!("untether selftest: cannot write the report: {e}");
            ExitCode::FAILURE
        }
    }
}

pub(crate) fn resolve(address: &str, what: &str) -> Result<SocketAddr> {
    address
        .to_socket_addrs()
        .with_context(|| format!("{what} {address:?}: not HOST:PORT"))?
        .next()
        .with_context(|| format!("{what} {address:?}: no such host"))
}

/// What `untether run` was asked.
#[derive(clap::Args)]
struct RunArgs {
    /// The robot link, HOST:PORT.
    #[arg(long)]
    robot: String,
    /// Configuration file (TOML; docs/configuration.md).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Behaviours to run in order: NAME[,key=value...], e.g. stand,for=2 or
    /// walk,gait=crawl,steps=40,steer=0.3.
    #[arg(long = "behaviour", value_name = "ITEM")]
    behaviours: Vec<String>,
    /// UDP port for operator messages (default from the configuration).
    #[arg(long)]
    operator_port: Option<u16>,
    /// Stop after this many seconds.
    #[arg(long, value_name = "SECONDS")]
    duration: Option<f64>,
    /// Subscribe to a motion-capture stream, HOST:PORT, and record it.
    #[arg(long, value_name = "HOST:PORT")]
    mocap: Option<String>,
    /// The robot's motion-capture body: the recorded odometry starts at its pose.
    #[arg(long, default_value_t = 1)]
    mocap_body: u16,
    /// Record the run to this MCAP file (default `runs/<start time>.mcap`;
    /// docs/recording.md).
    #[arg(long, value_name = "PATH", conflicts_with = "no_record")]
    record: Option<PathBuf>,
    /// Do not record the run.
    #[arg(long)]
    no_record: bool,
    /// What clocks the loop: the wall clock (a tick every 10 ms), or the robot (a
    /// tick for each state, as fast as they come: `untether-hil --lockstep`).
    #[arg(long, value_enum, default_value_t = PaceArg::Wall)]
    pace: PaceArg,
    /// The onboard camera (tcp:HOST:PORT, v4l2:N, /dev/videoN, a folder, a video
    /// file), if not the configuration's `camera.source`: each frame is paired
    /// with its exposure's pose and recorded (docs/recording.md).
    #[arg(long, value_name = "SOURCE")]
    camera: Option<String>,
}

#[derive(Clone, Copy, ValueEnum)]
enum PaceArg {
    Wall,
    Robot,
}

fn run(args: &RunArgs) -> Result<ExitCode> {
    let config = match &args.config {
        Some(path) => Config::load(path)?,
        None => Config::default(),
    };
    let plan = args
        .behaviours
        .iter()
        .map(|b| parse_step(b, &config))
        .collect::<Result<Vec<_>, _>>()
        .context("--behaviour")?;
    let duration = match args.duration {
        Some(d) if d > 0.0 && d <= untether_shell::plan::MAX_SECONDS => {
            Some(Duration::from_secs_f64(d))
        }
        Some(d) => bail!(
            "--duration: must be more than 0 s and at most a year ({} s), got {d}",
            untether_shell::plan::MAX_SECONDS
        ),
        None => None,
    };
    let finished = session::run(RunOptions {
        robot: resolve(&args.robot, "--robot")?,
        config,
        plan,
        operator_port: args.operator_port,
        duration,
        mocap: args
            .mocap
            .as_deref()
            .map(|m| resolve(m, "--mocap"))
            .transpose()?,
        mocap_body: args.mocap_body,
        record: (!args.no_record).then(|| {
            args.record
                .clone()
                .unwrap_or_else(|| record::default_path(""))
        }),
        pace: match args.pace {
            PaceArg::Wall => Pace::Wall,
            PaceArg::Robot => Pace::Robot,
        },
        library: concat!("untether ", env!("CARGO_PKG_VERSION")),
        camera: args.camera.clone(),
    })?;
    println!("{}", finished.summary_line());
    if let Some(camera) = &finished.summary.camera {
        println!("untether: {}", camera.line());
    }
    if let Some(line) = finished.recording_line() {
        println!("{line}");
    }
    Ok(ExitCode::SUCCESS)
}

fn odometry_eval(args: &EvalArgs) -> Result<ExitCode> {
    let [low, high] = config::Odometry::BACKLASH_DEG;
    let fused = match args.backlash_deg {
        Some(deg) if !(deg.is_finite() && (low..=high).contains(&deg)) => {
            bail!("--backlash-deg {deg}: the gears' dead band in degrees, {low} to {high}")
        }
        Some(deg) => config::fused_with_backlash(deg),
        None => FusedParams::LITTLEDOG,
    };
    let log = match (&args.log, &args.scenario) {
        (Some(log), _) => log.clone(),
        (None, Some(scenario)) => walk_on_the_hil(scenario, args)?,
        (None, None) => bail!("--log or --scenario: which run to evaluate"),
    };
    let replay = odometry::Replay::read(&log, args.mocap_body)?;
    let evaluation = odometry::evaluate(&replay, LITTLEDOG, fused, &log)?;
    // A build without plotting (the board's) draws only when asked, and says why not.
    let plot = match &args.plot {
        Some(path) => Some(path.clone()),
        None => odometry::PLOTTING.then(|| log.with_extension("png")),
    };
    if let Some(plot) = &plot {
        odometry::plot(&evaluation, plot, &evaluation.plot_title(&log))?;
    }
    if args.json {
        println!("{}", evaluation.to_json());
    } else {
        print!("{}", evaluation.report(&log, plot.as_deref()));
    }
    Ok(ExitCode::SUCCESS)
}

/// `untether line show`: the detector's reading of one picture, said and drawn.
#[cfg(feature = "plot")]
fn line_show(image: &Path, band: f64, output: &Path) -> Result<ExitCode> {
    let seen = untether_shell::vision::show::show(image, band, output)?;
    match seen.line {
        Some(line) => println!(
            "a line {:+.1} px from the centre at the band's middle row, slant {:+.3} px a row, across {} rows; {} in the band",
            line.offset_px, line.slant, line.rows, seen.lines
        ),
        None => println!("no line seen ({} in the band)", seen.lines),
    }
    println!("drawn to {}", output.display());
    Ok(ExitCode::SUCCESS)
}

fn line_eval(args: &LineEvalArgs) -> Result<ExitCode> {
    use untether_shell::race;
    let config = Config::load(&args.config)?;
    let limit = match args.limit {
        s if s.is_finite() && s > 0.0 && s <= plan::MAX_SECONDS => Duration::from_secs_f64(s),
        s => bail!(
            "--limit {s}: seconds, more than 0 and at most {}",
            plan::MAX_SECONDS
        ),
    };
    let gait = match args.gait {
        GaitArg::Crawl => "crawl",
        GaitArg::Trot => "trot",
    };
    let follow = match args.speed {
        Some(speed) => format!("line-follow,gait={gait},speed={speed}"),
        None => format!("line-follow,gait={gait}"),
    };
    let record = args
        .record
        .clone()
        .unwrap_or_else(|| record::default_path("line-"));
    let truth = record.with_file_name(format!(
        "{}-hil.mcap",
        record.file_stem().unwrap_or_default().to_string_lossy()
    ));
    let hil = args
        .hil
        .clone()
        .unwrap_or_else(untether_shell::lockstep::hil_beside_this_program);
    let raced = race::run(&race::Race {
        hil: &hil,
        scenario: &args.scenario,
        seed: args.seed,
        config: &config,
        follow: &follow,
        record: &record,
        truth: &truth,
        limit,
        pace: if args.realtime {
            untether_shell::runner::Pace::Wall
        } else {
            untether_shell::runner::Pace::Robot
        },
    })?;
    // The loop's own figures (its overruns: vision kept off its thread?), beside
    // the verdict: on standard error, so that `--json` prints just the object.
    eprintln!(
        "{}",
        untether_shell::session::summary_line(&raced.summary, &raced.link)
    );
    if let Some(camera) = &raced.summary.camera {
        eprintln!("untether: {}", camera.line());
    }
    let plot = match &args.plot {
        Some(path) => Some(path.clone()),
        None => race::PLOTTING.then(|| record.with_extension("png")),
    };
    let j = &raced.judged;
    if let Some(plot) = &plot {
        let title = format!(
            "{}, seed {}, {gait}: {} of {} gates, lateral RMS {:.1} cm",
            args.scenario
                .file_stem()
                .unwrap_or_default()
                .to_string_lossy(),
            args.seed,
            j.passed,
            j.gates,
            100.0 * j.lateral_rms_m
        );
        race::plot(&raced, plot, &title)?;
    }
    if args.json {
        println!("{}", j.to_json());
    } else {
        println!(
            "line eval {} (seed {}, {follow}): {} of {} gates{}; from the line {:.1} cm RMS, {:.1} cm at most; {:.1} s, {:.2} m",
            args.scenario.display(),
            args.seed,
            j.passed,
            j.gates,
            if j.fell { ", fell" } else { "" },
            100.0 * j.lateral_rms_m,
            100.0 * j.lateral_max_m,
            j.time_s,
            j.distance_m,
        );
        println!(
            "recorded: {} (onboard), {} (the HIL's truth){}",
            record.display(),
            truth.display(),
            plot.map_or(String::new(), |p| format!(
                "; track drawn to {}",
                p.display()
            ))
        );
    }
    Ok(if j.finished() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

fn odometry_excerpt(args: &ExcerptArgs) -> Result<ExitCode> {
    if !(args.from.is_finite() && args.from >= 0.0) {
        bail!(
            "--from {}: seconds after the gait started, 0 or more",
            args.from
        );
    }
    let replay = odometry::Replay::read(&args.log, args.mocap_body)?;
    let bytes = odometry::excerpt(&replay, args.from, args.ticks, &args.log)?;
    std::fs::write(&args.out, &bytes)
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    println!(
        "odometry excerpt {}: {} states from {} s after the gait started, {} bytes",
        args.out.display(),
        args.ticks,
        args.from,
        bytes.len()
    );
    Ok(ExitCode::SUCCESS)
}

/// Walks the controller over `scenario` on `untether-hil --lockstep` and records
/// it (`untether_shell::lockstep`); returns the recording.
fn walk_on_the_hil(scenario: &Path, args: &EvalArgs) -> Result<PathBuf> {
    let path = args
        .record
        .clone()
        .unwrap_or_else(|| record::default_path("odometry-"));
    untether_shell::lockstep::walk(&untether_shell::lockstep::Walk {
        hil: &untether_shell::lockstep::hil_beside_this_program(),
        scenario,
        steps: args.steps,
        seed: args.seed,
        record: &path,
    })?;
    Ok(path)
}

fn ctl(args: &CtlArgs) -> Result<ExitCode> {
    let CtlArgs {
        ref to,
        action,
        gait,
        speed,
        steer,
        amplitude,
        period,
        x,
        y,
    } = *args;
    let goal = [x, y];
    let to = resolve(to, "--to")?;
    let request_id = std::process::id();
    let name = match action {
        Action::Status | Action::Estop | Action::Release => None,
        Action::Stand => Some("stand"),
        Action::Walk => Some("walk"),
        Action::LineFollow => Some("line-follow"),
        Action::Navigate => Some("navigate"),
        Action::Sway => Some("sway"),
        Action::Wiggle => Some("wiggle"),
        Action::Crouch => Some("crouch"),
        Action::Stop => Some("stop"),
    };
    let parameters = Parameters {
        gait: match gait {
            GaitArg::Crawl => Gait::Crawl,
            GaitArg::Trot => Gait::Trot,
        },
        speed,
        steering: steer,
        amplitude,
        period,
        goal: match goal {
            [Some(x), Some(y)] => Some(untether_core::protocol::Goal {
                x,
                y,
                pose: untether_core::protocol::PoseSource::Odometry,
            }),
            _ => None,
        },
    };
    // The console does not read the robot's configuration: defaults are LittleDog's.
    let behaviour = name
        .map(|n| plan::behaviour(n, &parameters, &Config::default()))
        .transpose()?;
    let sent_at = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64);
    let message = match (action, behaviour) {
        (Action::Estop, _) => Message::Estop(Estop {
            sent_at,
            source: Peer::Operator,
        }),
        (Action::Release, _) => Message::Release(Release {
            sent_at,
            source: Peer::Operator,
        }),
        (_, Some(behaviour)) => Message::Behaviour(BehaviourRequest {
            request_id,
            behaviour,
        }),
        (_, None) => Message::StatusQuery(StatusQuery { request_id }),
    };
    let status = operator::request(to, &message, Duration::from_secs(2))?;
    println!("{}", operator::describe_status(&status));
    Ok(if status.outcome == Outcome::Accepted {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}
