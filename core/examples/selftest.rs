//! The core's self-test on the host, in the format every target prints (`check NAME
//! pass|FAIL value=V`, then the summary). Built with `--features f32` it is the host's
//! single-precision reference: `cargo xtask mcu` compares the Cortex-M4F (f32) with
//! it number for number, as it compares the f64 targets with `untether selftest`.

use std::process::ExitCode;
use untether_core::selftest;

fn main() -> ExitCode {
    let summary = selftest::run(|check| println!("{check}"));
    println!("{summary}");
    if summary.all_passed() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}
