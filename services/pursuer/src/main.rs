//! `pegsim-pursuer --id N`: one pursuer as its own process.

use std::process::ExitCode;

use clap::Parser;
use pegsim_interfaces::AgentId;
use pegsim_process::{agent_main, AgentArgs};

#[derive(Parser, Debug)]
#[command(
    name = "pegsim-pursuer",
    version,
    about = "One pegsim pursuer: sweep, pursue, capture"
)]
struct Args {
    /// Which pursuer, 1..=3.
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=3))]
    id: u8,
    #[command(flatten)]
    agent: AgentArgs,
}

fn main() -> ExitCode {
    let args = Args::parse();
    agent_main(
        "pegsim-pursuer",
        AgentId::Pursuer(args.id),
        &args.agent,
        Box::new(|obs, team| {
            let (cmd, msg) = pegsim_pursuer::decide(obs, team);
            (cmd, Some(msg))
        }),
    )
}
