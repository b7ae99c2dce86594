//! `pegsim-coordinator`: the pursuers' team channel as its own process.

use std::io::Write as _;
use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use pegsim_coordinator::CoordinatorReport;
use pegsim_process::{init_tracing, RunArgs};
use pegsim_transport::{TransportError, TransportKind};

#[derive(Parser, Debug)]
#[command(
    name = "pegsim-coordinator",
    version,
    about = "pegsim's team channel: relays pursuer messages with a one-tick delay"
)]
struct Args {
    #[command(flatten)]
    run: RunArgs,
    /// How long to wait for the rest of a tick's team messages, ms.
    #[arg(long, default_value_t = 5000)]
    deadline_ms: u64,
}

fn main() -> ExitCode {
    let args = Args::parse();
    init_tracing();
    if let Err(code) = args.run.check("pegsim-coordinator") {
        return code;
    }
    let deadline = Duration::from_millis(args.deadline_ms);
    let idle = Duration::from_millis(args.run.idle_ms);
    let run = &args.run;
    let mut foreign = 0;
    let played = match run.transport {
        TransportKind::Iceoryx2 => pegsim_coordinator::ipc::run(
            &run.run_id,
            run.wait,
            run.wake,
            run.policy,
            deadline,
            idle,
            &mut foreign,
        ),
        TransportKind::Uds => pegsim_coordinator::uds::run(&run.run_id, run.wait, deadline, idle),
        TransportKind::Zenoh => {
            pegsim_coordinator::zenoh::run(&run.run_id, &run.zenoh, run.policy, deadline, idle)
        }
    };
    if !matches!(played, Err(TransportError::Duplicate { .. })) {
        let report = CoordinatorReport {
            foreign_samples: [("team/up".to_string(), foreign)].into(),
            slow_notifies: pegsim_transport::slow_wakes(),
        };
        // Not println!: a closed stdout must not turn a clean end into a panic.
        if let Ok(line) = serde_json::to_string(&report) {
            let _ = writeln!(std::io::stdout().lock(), "{line}");
        }
    }
    match played {
        Ok(exit) => {
            tracing::info!(?exit, "coordinator done");
            // Like the agents: giving up for want of input is not a clean end.
            if exit == pegsim_coordinator::relay::CoordinatorExit::Idle {
                ExitCode::from(3)
            } else {
                ExitCode::SUCCESS
            }
        }
        Err(e) => pegsim_process::fail("pegsim-coordinator", &e),
    }
}
