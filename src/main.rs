//! `pwf`: the command line of the sensing fabric.
//!
//! The command line is [`pwf::cli`]: every subcommand is a thin layer over
//! the library (`src/lib.rs`) and the crates below it. `pwf agent …` runs
//! one agent process, `pwf record`/`play`/`info`/`recover` work with MCAP
//! files, `pwf ls`/`tap`/`clock` look at a live rig, and `pwf rig up`
//! starts a whole rig, runs the protocol and writes the recording.

use clap::Parser;

/// mimalloc instead of the system allocator. A trunk's forward pass
/// allocates activations of megabytes layer after layer; glibc hands such
/// blocks back to the kernel and faults them in again for every image,
/// mimalloc keeps them. That alone cuts per-image inference at 224 px by
/// about a quarter on this CPU.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[tokio::main]
async fn main() {
    pwf::cli::init_logging();
    let cli = pwf::cli::Cli::parse();
    if let Err(e) = pwf::cli::dispatch(cli).await {
        eprintln!("pwf: {e:#}");
        std::process::exit(pwf::cli::exit_code(&e));
    }
}
