//! `untether navigate eval`: navigation courses on the HIL, judged by its truth
//! (untether_shell::navigation): generated courses by seed, or one course file.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use untether_shell::config::Config;
use untether_shell::mapping::MapScore;
use untether_shell::navigation::{self, Travelled, Trip};
use untether_shell::plan;
use untether_shell::record;
use untether_shell::runner::Pace;

/// What `untether navigate` does.
#[derive(clap::Subcommand)]
pub enum NavigateAction {
    /// Navigate courses on `untether-hil --lockstep`: each drawn by
    /// `untether-hil gen-course` (or one given), the robot stands 2 s, then
    /// navigates to the goal through its calibrated camera and fused odometry;
    /// judged by the truth: the goal within its tolerance, no foot in a patch,
    /// "no path" exactly where the course has none, the map against the patches.
    Eval(EvalArgs),
}

/// What `untether navigate eval` was asked.
#[derive(clap::Args)]
pub struct EvalArgs {
    /// Generated courses' seeds: `A-B` or `A,B,…`.
    #[arg(
        long,
        conflicts_with = "scenario",
        required_unless_present = "scenario"
    )]
    seeds: Option<String>,
    /// One course: a scenario with a `[camera]`, `[[patch]]`es and a `[goal]`.
    #[arg(long, value_name = "FILE")]
    scenario: Option<PathBuf>,
    /// The patches of each generated course.
    #[arg(long, default_value_t = 10)]
    patches: usize,
    /// The length of each generated course, m.
    #[arg(long, default_value_t = 3.0)]
    length: f64,
    /// The configuration (TOML): its `[camera]` names the calibrations to see
    /// through (hil/calibrations/default.toml: the HIL's default camera's).
    #[arg(long, value_name = "FILE")]
    config: PathBuf,
    /// The longest a navigation may take, s (simulated).
    #[arg(long, default_value_t = 600.0)]
    limit: f64,
    /// The folder the courses and recordings go to (default
    /// `runs/navigate-<start time>/`).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Draw the map as each run saw it every this many seconds, and after each
    /// plan the map made again, as PNGs beside the recordings (host builds);
    /// 0: none.
    #[arg(long, default_value_t = 15.0)]
    snapshots: f64,
    /// Print exactly one JSON object.
    #[arg(long)]
    json: bool,
    /// The HIL program (default: `untether-hil` beside this program, else on
    /// `PATH`).
    #[arg(long, value_name = "PATH")]
    hil: Option<PathBuf>,
}

/// The seeds `text` names: `A-B` or `A,B,…`.
fn seeds(text: &str) -> Result<Vec<u64>> {
    let number = |s: &str| {
        s.trim()
            .parse::<u64>()
            .with_context(|| format!("--seeds {text}: {s:?} is not a whole number"))
    };
    let list = match text.split_once('-') {
        Some((a, b)) => {
            let (a, b) = (number(a)?, number(b)?);
            if a > b || b - a >= 1000 {
                bail!("--seeds {text}: from a lower to a higher seed, at most 1000");
            }
            (a..=b).collect()
        }
        None => text.split(',').map(number).collect::<Result<Vec<_>>>()?,
    };
    Ok(list)
}

/// Draws course `seed` into `folder` with the HIL program.
fn draw(hil: &Path, seed: u64, args: &EvalArgs, folder: &Path) -> Result<PathBuf> {
    let path = folder.join(format!("course-{seed}.toml"));
    let out = std::process::Command::new(hil)
        .args(["gen-course", "--seed", &seed.to_string()])
        .args(["--patches", &args.patches.to_string()])
        .args(["--length", &args.length.to_string(), "-o"])
        .arg(&path)
        .output()
        .with_context(|| format!("cannot run {}", hil.display()))?;
    if !out.status.success() {
        bail!(
            "{} gen-course --seed {seed}: {}",
            hil.display(),
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok(path)
}

/// Runs `untether navigate eval`.
pub fn eval(args: &EvalArgs) -> Result<ExitCode> {
    let config = Config::load(&args.config)?;
    if !(args.snapshots.is_finite() && args.snapshots >= 0.0) {
        bail!("--snapshots {}: seconds, 0 (none) or more", args.snapshots);
    }
    let limit = match args.limit {
        s if s.is_finite() && s > 0.0 && s <= plan::MAX_SECONDS => Duration::from_secs_f64(s),
        s => bail!(
            "--limit {s}: seconds, more than 0 and at most {}",
            plan::MAX_SECONDS
        ),
    };
    let hil = args
        .hil
        .clone()
        .unwrap_or_else(untether_shell::lockstep::hil_beside_this_program);
    let folder = args
        .out
        .clone()
        .unwrap_or_else(|| record::default_path("navigate-").with_extension(""));
    std::fs::create_dir_all(&folder)
        .with_context(|| format!("cannot make {}", folder.display()))?;
    let courses: Vec<(u64, PathBuf)> = match (&args.seeds, &args.scenario) {
        (Some(text), _) => seeds(text)?
            .into_iter()
            .map(|s| Ok((s, draw(&hil, s, args, &folder)?)))
            .collect::<Result<_>>()?,
        (None, Some(path)) => vec![(1, path.clone())],
        (None, None) => bail!("--seeds or --scenario: which courses"),
    };
    let (mut reached, mut violations, mut no_path_correct) = (0, 0, 0);
    let mut map = MapScore::default();
    for (seed, course) in &courses {
        let stem = course.file_stem().unwrap_or_default().to_string_lossy();
        let record = folder.join(format!("{stem}.mcap"));
        let truth = folder.join(format!("{stem}-hil.mcap"));
        let trip = navigation::run(&Trip {
            hil: &hil,
            scenario: course,
            seed: *seed,
            config: &config,
            record: &record,
            truth: &truth,
            limit,
            pace: Pace::Robot,
        })?;
        let path = trip.course.goal.is_some_and(|g| g.path);
        reached += usize::from(path && trip.judged.reached && !trip.said_no_path);
        violations += trip.judged.violations;
        no_path_correct += usize::from(!path && trip.said_no_path);
        if let Some(m) = &trip.map {
            map.add(m);
        }
        eprintln!("{}", line(course, &trip));
        snapshots(&record, args.snapshots, &folder)?;
    }
    let iou = map.iou().unwrap_or(0.0);
    if args.json {
        println!(
            "{{\"courses\": {}, \"reached\": {reached}, \"violations\": {violations}, \"no_path_correct\": {no_path_correct}, \"map_iou\": {iou}}}",
            courses.len()
        );
    } else {
        println!(
            "navigate eval: {} courses; reached {reached}, footfalls on a patch {violations}, \"no path\" said rightly {no_path_correct}; map IoU {iou:.3} over the ground seen; recordings in {}",
            courses.len(),
            folder.display()
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// The map snapshots of the recording `record`, every `every_s` seconds (0: none).
#[cfg(feature = "plot")]
fn snapshots(record: &Path, every_s: f64, folder: &Path) -> Result<()> {
    if every_s == 0.0 {
        return Ok(());
    }
    let written = untether_shell::navigation::snapshot::draw_all(record, every_s, folder)
        .map_err(|e| anyhow::anyhow!("snapshots of {}: {e}", record.display()))?;
    eprintln!("{} map snapshots in {}", written.len(), folder.display());
    Ok(())
}

/// Without plotting there is nothing to draw with.
#[cfg(not(feature = "plot"))]
fn snapshots(_: &Path, every_s: f64, _: &Path) -> Result<()> {
    if every_s != 0.0 {
        eprintln!("this untether was built without plotting: no map snapshots");
    }
    Ok(())
}

/// One course's verdict, for standard error.
fn line(course: &Path, t: &Travelled) -> String {
    let path = t.course.goal.is_some_and(|g| g.path);
    format!(
        "{}: {}; {}; ended {:.3} m from the goal; {} footfalls, {} on a patch; map IoU {}; {}",
        course.display(),
        if path { "has a path" } else { "has no path" },
        match (t.said_arrived, t.said_no_path) {
            (true, _) => "said it arrived",
            (_, true) => "said no path",
            _ => "said neither (time limit)",
        },
        t.judged.distance_m,
        t.judged.footfalls,
        t.judged.violations,
        t.map
            .and_then(|m| m.iou())
            .map_or("-".to_string(), |x| format!("{x:.3}")),
        if t.correct() { "right" } else { "WRONG" }
    )
}
