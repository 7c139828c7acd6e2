//! `untether`: the onboard computer's program.
//!
//! Command line and composition only: the work is done in `untether-shell` and
//! `untether-core`.
#![forbid(unsafe_code)]

use std::io::Write;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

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
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Selftest => selftest(),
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
