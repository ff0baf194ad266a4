//! sim-feeder: the simulator daemon and scenario runner of the Potential Gap stack.
//!
//! The simulation itself is the `sim_feeder` library; this binary only wires it to the topics
//! through `interfaces::ipc` and, for `run`, starts the other daemons. See `sim-feeder --help`.

use std::process::ExitCode;

use clap::Parser;
use interfaces::rt::RtAllocator;

mod cli;

// The same counting allocator as the other daemons, so allocation reports stay comparable.
#[global_allocator]
static ALLOC: RtAllocator = RtAllocator;

fn main() -> ExitCode {
    interfaces::exit::require_cpu("sim-feeder");
    interfaces::logging::init();
    let args = cli::Cli::parse();
    match cli::main(args) {
        Ok(code) => ExitCode::from(code),
        Err(e) => interfaces::exit::report("sim-feeder", &e),
    }
}
