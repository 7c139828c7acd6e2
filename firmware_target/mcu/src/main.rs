//! The core's self-test as Cortex-M firmware.
//!
//! Prints one line per check over semihosting, in the same format as
//! `untether selftest` on the host (the CI compares the numbers), then exits QEMU
//! with status 0 if every check passed and 1 otherwise. There is no
//! `#[global_allocator]`: a core that reached for `alloc` would not link.
#![no_std]
#![no_main]

use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hprintln};
use untether_core::selftest;

#[entry]
fn main() -> ! {
    let scalar = if cfg!(feature = "f32") { "f32" } else { "f64" };
    hprintln!(
        "untether-mcu-selftest {} scalar={}",
        env!("CARGO_PKG_VERSION"),
        scalar
    );
    let summary = selftest::run(|check| hprintln!("{}", check));
    hprintln!("{}", summary);
    debug::exit(if summary.all_passed() {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    loop {
        cortex_m::asm::wfi();
    }
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    hprintln!("panic: {}", info);
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::wfi();
    }
}
