//! `untether-hil`: the emulator's command line.
#![forbid(unsafe_code)]

use clap::Parser;

/// untether-hil: the robot's low-level computer, its body and the world, over UDP.
#[derive(Parser)]
#[command(name = "untether-hil", version, about, long_about = None, arg_required_else_help = true)]
struct Cli {}

fn main() {
    let _ = Cli::parse();
}
