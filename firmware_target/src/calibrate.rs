//! `untether calibrate`: the camera's calibrations (host builds, with OpenCV),
//! each argument mapped onto `untether_shell::calibrate`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Result, bail};
use clap::Subcommand;
use untether_shell::calibrate::capture::Target;

/// Carries out `untether calibrate ACTION`.
pub(crate) fn run(action: &CalibrateAction) -> Result<ExitCode> {
    match action {
        CalibrateAction::Intrinsics(args) => calibrate_intrinsics(args),
        CalibrateAction::Extrinsics(args) => calibrate_extrinsics(args),
        CalibrateAction::Latency(args) => calibrate_latency(args),
        CalibrateAction::Compensation(args) => compensation(args),
    }
}

#[derive(Subcommand)]
pub(crate) enum CalibrateAction {
    /// Intrinsics (pinhole and distortion) from chessboard views.
    Intrinsics(IntrinsicsArgs),
    /// The camera's place on the body, from frames of a motion-capture-tracked
    /// chessboard while the robot wiggles (RANSAC, and OpenCV's hand-eye).
    Extrinsics(ExtrinsicsArgs),
    /// How late the camera's frame stamps are, from the robot swaying in front of
    /// a still scene: the image's motion against the feet's.
    Latency(LatencyArgs),
    /// The three calibrations at work: how still a point on the floor stays when
    /// each frame is paired with its exposure's pose, against its arrival's.
    Compensation(CompensationArgs),
}

/// What `untether calibrate compensation` was asked.
#[derive(clap::Args)]
pub(crate) struct CompensationArgs {
    /// Start `untether-hil --lockstep` on this scenario (a `[camera]` and a
    /// `[chessboard]` lying on the floor ahead) and walk towards the board.
    #[arg(long, value_name = "FILE")]
    scenario: PathBuf,
    /// The HIL's seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The camera's intrinsic calibration (`untether calibrate intrinsics`).
    #[arg(long, value_name = "FILE")]
    intrinsics: PathBuf,
    /// Its extrinsic calibration (`untether calibrate extrinsics`).
    #[arg(long, value_name = "FILE")]
    extrinsics: PathBuf,
    /// Its latency calibration (`untether calibrate latency`).
    #[arg(long, value_name = "FILE")]
    latency: PathBuf,
    /// Inner corners of the board, WIDTHxHEIGHT.
    #[arg(long, default_value = "9x6")]
    board: String,
    /// A square's side, m.
    #[arg(long, default_value_t = 0.04)]
    square: f64,
    /// The floor's height in the world, m.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    ground_z: f64,
    /// Crawl steps towards the board.
    #[arg(long, default_value_t = 6)]
    steps: u32,
    /// Print exactly one JSON object.
    #[arg(long)]
    json: bool,
}

/// A capture on a robot: its link, its motion capture, its camera.
#[derive(clap::Args)]
pub(crate) struct Live {
    /// The robot link, HOST:PORT: capture on the robot instead of the HIL.
    #[arg(
        long,
        value_name = "HOST:PORT",
        requires = "camera",
        conflicts_with = "scenario"
    )]
    robot: Option<String>,
    /// With --robot: the motion capture, HOST:PORT.
    #[arg(long, value_name = "HOST:PORT", requires = "robot")]
    mocap: Option<String>,
    /// With --robot: the camera (tcp:HOST:PORT, v4l2:N, /dev/videoN, a video file).
    #[arg(long, value_name = "SOURCE", requires = "robot")]
    camera: Option<String>,
}

/// Where a capture runs: the HIL on `scenario`, or the robot `live` names.
fn target<'a>(
    hil: &'a Path,
    scenario: Option<&'a Path>,
    seed: u64,
    live: &'a Live,
    needs_mocap: bool,
) -> Result<Target<'a>> {
    if let Some(scenario) = scenario {
        return Ok(Target::Hil {
            hil,
            scenario,
            seed,
        });
    }
    let (Some(robot), Some(camera)) = (&live.robot, &live.camera) else {
        bail!("--scenario, or --robot with --camera: where to capture");
    };
    if needs_mocap && live.mocap.is_none() {
        bail!("--mocap: this calibration pairs the frames with the motion capture");
    }
    Ok(Target::Robot {
        robot: crate::resolve(robot, "--robot")?,
        mocap: live
            .mocap
            .as_deref()
            .map(|m| crate::resolve(m, "--mocap"))
            .transpose()?,
        camera,
    })
}

/// What `untether calibrate latency` was asked.
#[derive(clap::Args)]
#[command(group(clap::ArgGroup::new("where").required(true).args(["scenario", "robot"])))]
pub(crate) struct LatencyArgs {
    /// Start `untether-hil --lockstep` on this scenario (a `[camera]` facing
    /// something with corners to track) and capture there, the robot swaying.
    #[arg(long, value_name = "FILE")]
    scenario: Option<PathBuf>,
    /// Or capture on a robot, the robot swaying.
    #[command(flatten)]
    live: Live,
    /// The HIL's seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// How long the capture runs, s.
    #[arg(long = "for", value_name = "SECONDS", default_value_t = 12.0)]
    limit: f64,
    /// Draw the two signals and the correlation against the lag as a PNG.
    #[arg(long, value_name = "PNG")]
    plot: Option<PathBuf>,
    /// Where to write the result (OpenCV FileStorage YAML).
    #[arg(short = 'o', long, value_name = "FILE", default_value = "latency.yml")]
    out: PathBuf,
    /// Print exactly one JSON object.
    #[arg(long)]
    json: bool,
}

/// What `untether calibrate extrinsics` was asked.
#[derive(clap::Args)]
#[command(group(clap::ArgGroup::new("where").required(true).args(["scenario", "robot"])))]
pub(crate) struct ExtrinsicsArgs {
    /// Start `untether-hil --lockstep` on this scenario (a `[camera]` and a
    /// tracked `[chessboard]` in view) and capture there, the robot wiggling.
    #[arg(long, value_name = "FILE")]
    scenario: Option<PathBuf>,
    /// Or capture on a robot, the robot wiggling in front of the tracked board.
    #[command(flatten)]
    live: Live,
    /// The HIL's seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The camera's intrinsic calibration (`untether calibrate intrinsics`).
    #[arg(long, value_name = "FILE")]
    intrinsics: PathBuf,
    /// How far a frame's stamp follows its exposure, ms (`untether calibrate
    /// latency`).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    lag_ms: f64,
    /// Inner corners of the board, WIDTHxHEIGHT.
    #[arg(long, default_value = "9x6")]
    board: String,
    /// A square's side, m.
    #[arg(long, default_value_t = 0.025)]
    square: f64,
    /// The robot's and the board's motion-capture body ids.
    #[arg(long, num_args = 2, value_names = ["ROBOT", "BOARD"], default_values_t = [1, 2])]
    bodies: Vec<u16>,
    /// Frames with the board to capture.
    #[arg(long, default_value_t = 150)]
    frames: usize,
    /// The longest the capture runs, s.
    #[arg(long = "for", value_name = "SECONDS", default_value_t = 60.0)]
    limit: f64,
    /// Where to write the calibration (OpenCV FileStorage YAML).
    #[arg(
        short = 'o',
        long,
        value_name = "FILE",
        default_value = "extrinsics.yml"
    )]
    out: PathBuf,
    /// Print exactly one JSON object.
    #[arg(long)]
    json: bool,
}

/// What `untether calibrate intrinsics` was asked.
#[derive(clap::Args)]
#[command(group(clap::ArgGroup::new("input").required(true).args(["images", "camera", "scenario"])))]
pub(crate) struct IntrinsicsArgs {
    /// A folder of chessboard views (images, sorted by name): every one with the
    /// board is a view.
    #[arg(long, value_name = "DIR")]
    images: Option<PathBuf>,
    /// A camera (tcp:HOST:PORT, v4l2:N, /dev/videoN, a video file) in front of
    /// which the board is waved: a view is a frame with the board held still,
    /// unlike every view before it.
    #[arg(long, value_name = "SOURCE")]
    camera: Option<String>,
    /// Instead: start `untether-hil --lockstep` on this scenario (with a `[camera]`
    /// and a waved `[chessboard]`) and capture there, the robot standing.
    #[arg(long, value_name = "FILE")]
    scenario: Option<PathBuf>,
    /// With --scenario: the HIL's seed.
    #[arg(long, default_value_t = 1, requires = "scenario")]
    seed: u64,
    /// With --camera or --scenario: views to capture.
    #[arg(long, default_value_t = 20)]
    views: usize,
    /// With --scenario: the longest the capture runs, s.
    #[arg(long = "for", value_name = "SECONDS", default_value_t = 60.0)]
    limit: f64,
    /// Inner corners of the board, WIDTHxHEIGHT.
    #[arg(long, default_value = "9x6")]
    board: String,
    /// A square's side, m.
    #[arg(long, default_value_t = 0.025)]
    square: f64,
    /// Hold fx / fy at 1 (square pixels).
    #[arg(long)]
    fix_aspect_ratio: bool,
    /// Fit the third radial coefficient k3 too.
    #[arg(long)]
    k3: bool,
    /// Keep every view with a board, however badly it fits.
    #[arg(long)]
    keep_all: bool,
    /// Where to write the calibration (OpenCV FileStorage YAML); the ROS
    /// camera_info goes beside it (`<name>.camera_info.yaml`).
    #[arg(short = 'o', long, value_name = "FILE", default_value = "camera.yml")]
    out: PathBuf,
    /// Print exactly one JSON object.
    #[arg(long)]
    json: bool,
}

fn calibrate_intrinsics(args: &IntrinsicsArgs) -> Result<ExitCode> {
    use untether_shell::calibrate::capture::Capture;
    use untether_shell::calibrate::intrinsics::{self, Board, Options, Selection, Views};
    use untether_shell::camera::{ImageFolder, SourceSpec};
    let board = Board::parse(&args.board, args.square)?;
    let options = Options {
        fix_aspect_ratio: args.fix_aspect_ratio,
        k3: args.k3,
        keep_all: args.keep_all,
    };
    if args.views < intrinsics::MIN_VIEWS {
        bail!(
            "--views {}: a calibration takes at least {}",
            args.views,
            intrinsics::MIN_VIEWS
        );
    }
    use untether_shell::plan::MAX_SECONDS;
    if !(args.limit.is_finite() && args.limit > 0.0 && args.limit <= MAX_SECONDS) {
        bail!(
            "--for {}: seconds, more than 0 and at most {MAX_SECONDS}",
            args.limit
        );
    }
    let still = Selection::Still { wanted: args.views };
    let found = if let Some(dir) = &args.images {
        let mut views = Views::new(board, Selection::Every);
        intrinsics::collect(&mut ImageFolder::open(dir)?, &mut views)?;
        views.calibrate(options)?
    } else if let Some(camera) = &args.camera {
        let mut source = SourceSpec::parse(camera)
            .map_err(anyhow::Error::msg)?
            .open()?;
        let mut views = Views::new(board, still);
        intrinsics::collect(source.as_mut(), &mut views)?;
        views.calibrate(options)?
    } else {
        let scenario = args.scenario.as_deref().unwrap_or(Path::new(""));
        let mut views = Views::new(board, still);
        let hil = untether_shell::lockstep::hil_beside_this_program();
        let plan = ["stand".to_string()];
        let capture = Capture::on_hil(&hil, scenario, args.seed, &plan, args.limit);
        intrinsics::collect_captured(&capture, &mut views)?;
        views.calibrate(options)?
    };
    found.write_yaml(&args.out)?;
    let info = args.out.with_extension("camera_info.yaml");
    found.write_camera_info(&info, "camera")?;
    if args.json {
        println!("{}", found.json());
    } else {
        print!("{}", found.report());
        println!(
            "written: {} (OpenCV FileStorage), {} (ROS camera_info)",
            args.out.display(),
            info.display()
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn calibrate_extrinsics(args: &ExtrinsicsArgs) -> Result<ExitCode> {
    use untether_shell::calibrate::capture::Capture;
    use untether_shell::calibrate::extrinsics::{self, Collector, MIN_FRAMES};
    use untether_shell::calibrate::intrinsics::Board;
    use untether_shell::camera::read_lens;
    use untether_shell::plan::MAX_SECONDS;
    let board = Board::parse(&args.board, args.square)?;
    let lens = read_lens(&args.intrinsics)?;
    if !(args.lag_ms.is_finite() && args.lag_ms.abs() <= 1000.0) {
        bail!("--lag-ms {}: milliseconds, within ±1000", args.lag_ms);
    }
    if args.frames < MIN_FRAMES {
        bail!(
            "--frames {}: a calibration takes at least {MIN_FRAMES}",
            args.frames
        );
    }
    if !(args.limit.is_finite() && args.limit > 0.0 && args.limit <= MAX_SECONDS) {
        bail!(
            "--for {}: seconds, more than 0 and at most {MAX_SECONDS}",
            args.limit
        );
    }
    let bodies = (args.bodies[0], args.bodies[1]);
    if bodies.0 == bodies.1 {
        bail!(
            "--bodies {} {}: the robot and the board are two bodies",
            bodies.0,
            bodies.1
        );
    }
    let mut collector = Collector::new(board, lens, args.lag_ms, bodies, args.frames);
    let hil = untether_shell::lockstep::hil_beside_this_program();
    let plan = ["stand,for=1".to_string(), "wiggle".to_string()];
    let capture = Capture::new(
        target(&hil, args.scenario.as_deref(), args.seed, &args.live, true)?,
        &plan,
        args.limit,
    );
    extrinsics::collect_captured(&capture, &mut collector)?;
    let found = extrinsics::calibrate(&collector.samples())?;
    found.write_yaml(&args.out)?;
    if args.json {
        println!("{}", found.json());
    } else {
        print!("{}", found.report());
        println!("written: {} (OpenCV FileStorage)", args.out.display());
    }
    Ok(ExitCode::SUCCESS)
}

fn calibrate_latency(args: &LatencyArgs) -> Result<ExitCode> {
    use untether_shell::calibrate::capture::Capture;
    use untether_shell::calibrate::latency::{self, Collector};
    use untether_shell::plan::MAX_SECONDS;
    if !(args.limit.is_finite() && args.limit >= 3.0 && args.limit <= MAX_SECONDS) {
        bail!(
            "--for {}: seconds, at least 3 and at most {MAX_SECONDS}",
            args.limit
        );
    }
    if args.plot.is_some() && !untether_shell::odometry::PLOTTING {
        bail!("--plot: this build draws no plots (the `plot` feature)");
    }
    let mut collector = Collector::new();
    let hil = untether_shell::lockstep::hil_beside_this_program();
    let plan = ["stand,for=1".to_string(), "sway".to_string()];
    let capture = Capture::new(
        target(&hil, args.scenario.as_deref(), args.seed, &args.live, false)?,
        &plan,
        args.limit,
    );
    latency::collect_captured(&capture, &mut collector)?;
    let fit = latency::fit_lag(&collector.frames, &collector.states)?;
    latency::write_yaml(&args.out, &fit, collector.frames.len(), collector.stamp())?;
    #[cfg(feature = "plot")]
    if let Some(plot) = &args.plot {
        latency::plot(plot, &collector, &fit)?;
    }
    if args.json {
        println!("{}", latency::json(&fit, &collector));
    } else {
        println!(
            "stamp lag {:.2} ms ({} stamps; correlation {:.4}) from {} frames ({} duplicates skipped)\nwritten: {}",
            fit.stamp_lag_ms,
            collector.stamp().name(),
            fit.confidence,
            collector.frames.len(),
            collector.duplicates(),
            args.out.display()
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn compensation(args: &CompensationArgs) -> Result<ExitCode> {
    use untether_shell::calibrate::compensation::{self, Setup};
    use untether_shell::calibrate::intrinsics::Board;
    use untether_shell::camera::read_lens;
    use untether_shell::camera::{read_mount, read_stamp_lag};
    let board = Board::parse(&args.board, args.square)?;
    if !(1..=100).contains(&args.steps) {
        bail!("--steps {}: 1 to 100 crawl steps", args.steps);
    }
    if !(args.ground_z.is_finite() && args.ground_z.abs() <= 10.0) {
        bail!("--ground-z {}: metres, within ±10", args.ground_z);
    }
    let plan = [
        "stand,for=2".to_string(),
        format!("walk,gait=crawl,steps={}", args.steps),
        "stand,for=1".to_string(),
    ];
    let hil = untether_shell::lockstep::hil_beside_this_program();
    let found = compensation::measure(&Setup {
        hil: &hil,
        scenario: &args.scenario,
        seed: args.seed,
        plan: &plan,
        // The crawl's step takes under 2.5 s; the stands 3 s.
        limit_s: 3.0 + 2.5 * f64::from(args.steps) + 2.0,
        lens: read_lens(&args.intrinsics)?,
        mount: read_mount(&args.extrinsics)?,
        lag: read_stamp_lag(&args.latency)?,
        board,
        ground_z: args.ground_z,
    })?;
    if args.json {
        println!("{}", found.json());
    } else {
        print!("{}", found.report());
    }
    Ok(ExitCode::SUCCESS)
}
