//! `pegsim-evader`: the evader as its own process.

use std::process::ExitCode;

use clap::Parser;
use pegsim_interfaces::AgentId;
use pegsim_process::{agent_main, AgentArgs};

#[derive(Parser, Debug)]
#[command(
    name = "pegsim-evader",
    version,
    about = "The pegsim evader: looks for the gate, avoids pursuers"
)]
struct Args {
    #[command(flatten)]
    agent: AgentArgs,
}

fn main() -> ExitCode {
    let args = Args::parse();
    agent_main(
        "pegsim-evader",
        AgentId::Evader,
        &args.agent,
        Box::new(|obs, _team| (pegsim_evader::decide(obs), None)),
    )
}
