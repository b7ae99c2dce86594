//! Run the transport benchmark without the pegsim CLI (what `scripts/bench-transport.sh` uses
//! until `pegsim bench transport` exists): the same options as that subcommand.
//!
//! `cargo run --release -p pegsim-bench --example bench-transport -- --samples 2000`

use clap::Parser;

/// pegsim transport benchmark: iceoryx2 against Unix and TCP sockets.
#[derive(Parser)]
#[command(name = "bench-transport")]
struct Cli {
    #[command(flatten)]
    transport: pegsim_bench::cli::TransportArgs,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    match pegsim_bench::cli::run_transport(&cli.transport) {
        Ok(_) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("bench-transport: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
