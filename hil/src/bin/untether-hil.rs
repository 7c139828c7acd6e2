//! `untether-hil`: the emulator's command line.
#![forbid(unsafe_code)]

use std::fs::File;
use std::io::BufWriter;
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{SystemTime, UNIX_EPOCH};

use clap::Parser;
use untether_core::recording;
use untether_hil::record::{McapLog, Recorder};
use untether_hil::scenario::Scenario;
use untether_hil::server::{Pace, Server, ServerConfig};
use untether_hil::truth::TruthLog;

/// untether-hil: the robot's low-level computer, its body and the world, over UDP.
#[derive(Parser)]
#[command(name = "untether-hil", version, about, long_about = None)]
struct Cli {
    /// The scenario file (TOML; docs/scenarios.md).
    #[arg(long, value_name = "FILE")]
    scenario: PathBuf,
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
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(&cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("untether-hil: {message}");
            ExitCode::from(2)
        }
    }
}

fn run(cli: &Cli) -> Result<(), String> {
    let scenario = Scenario::load(&cli.scenario).map_err(|e| e.to_string())?;
    if let Some(d) = cli.duration
        && !(d.is_finite() && d > 0.0)
    {
        return Err(format!(
            "--duration: must be a positive number of seconds, got {d}"
        ));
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
        duration: cli.duration,
    };
    let mut server =
        Server::bind(&config).map_err(|e| format!("cannot bind the HIL's sockets: {e}"))?;
    let record_path = (!cli.no_record).then(|| {
        cli.record.clone().unwrap_or_else(|| {
            let secs = SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map_or(0, |d| d.as_secs());
            PathBuf::from("runs").join(format!("hil-{}.mcap", recording::file_stamp(secs)))
        })
    });
    let mut mcap = record_path
        .as_deref()
        .map(|path| create(path).and_then(|f| McapLog::new(f).map_err(|e| e.to_string())))
        .transpose()?;
    let mut truth = cli
        .truth
        .as_deref()
        .map(|path| create(path).and_then(|f| TruthLog::new(f).map_err(|e| e.to_string())))
        .transpose()?;
    let robot = server.robot_addr().map_err(|e| e.to_string())?;
    let mocap = server.mocap_addr().map_err(|e| e.to_string())?;
    println!(
        "untether-hil {}: scenario {} seed {} {}: robot link listens on udp {robot} (states to the Hello's sender), mocap listens on udp {mocap} (frames to subscribers), recording {}{}",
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
    ctrlc::set_handler(move || on_signal.store(true, Ordering::Relaxed))
        .map_err(|e| format!("cannot install the Ctrl-C handler: {e}"))?;
    let mut recorders: Vec<&mut dyn Recorder> = Vec::new();
    if let Some(m) = mcap.as_mut() {
        recorders.push(m);
    }
    if let Some(t) = truth.as_mut() {
        recorders.push(t);
    }
    let summary = server
        .run(&stop, &mut recorders)
        .map_err(|e| format!("link failed: {e}"))?;
    let l = summary.link;
    eprintln!(
        "untether-hil: {:.2} s simulated in {:.2} s; states {}, commands {} accepted {} rejected {} stale; dropped {} bad frames, {} wrong version, {} unknown kind, {} bad payload, {} unexpected",
        summary.simulated,
        summary.wall,
        l.states_sent,
        l.commands_accepted,
        l.commands_rejected,
        l.stale_commands,
        l.bad_frames,
        l.wrong_version,
        l.unknown_kind,
        l.bad_payload,
        l.unexpected,
    );
    Ok(())
}

/// Creates `path` and its folder, for writing.
fn create(path: &Path) -> Result<BufWriter<File>, String> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    }
    let file = File::create(path).map_err(|e| format!("cannot create {}: {e}", path.display()))?;
    Ok(BufWriter::new(file))
}
