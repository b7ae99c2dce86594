//! What every pegsim process binary shares: tracing set-up, the common flags, the agent main.

use std::process::ExitCode;
use std::time::Duration;

use pegsim_interfaces::AgentId;

use crate::agent::{self, AgentExit, Decide};
use crate::WaitStrategy;

/// Log to stderr, filtered by `RUST_LOG` (default: warnings); iceoryx2 logs through `tracing`
/// too, at the level `IOX2_LOG_LEVEL` names (default: warnings).
pub fn init_tracing() {
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Warn);
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

/// Flags every process of a run takes.
#[derive(clap::Args, Debug, Clone)]
pub struct RunArgs {
    /// Run id: every service name starts with pegsim/<run-id>/.
    #[arg(long)]
    pub run_id: String,
    /// Wait strategy: block, spin-then-block or spin-then-block:<µs>.
    #[arg(long, default_value = "block")]
    pub wait: WaitStrategy,
    /// Exit when nothing comes for this long, ms.
    #[arg(long, default_value_t = 60_000)]
    pub idle_ms: u64,
}

impl RunArgs {
    /// Refuse a run id that cannot be part of a service name.
    pub fn check(&self, program: &str) -> Result<(), ExitCode> {
        if pegsim_interfaces::names::valid_run_id(&self.run_id) {
            Ok(())
        } else {
            eprintln!(
                "{program}: run id {:?} must be 1-64 letters, digits, '-' or '_'",
                self.run_id
            );
            Err(ExitCode::from(2))
        }
    }
}

/// The whole `main` of an agent process.
pub fn agent_main(program: &str, agent: AgentId, args: &RunArgs, decide: &mut Decide) -> ExitCode {
    init_tracing();
    if let Err(code) = args.check(program) {
        return code;
    }
    match agent::run(
        &args.run_id,
        agent,
        args.wait,
        Duration::from_millis(args.idle_ms),
        decide,
    ) {
        Ok(exit) => {
            tracing::info!(?exit, "{program} done");
            match exit {
                AgentExit::Idle => ExitCode::from(3),
                _ => ExitCode::SUCCESS,
            }
        }
        Err(e) => {
            eprintln!("{program}: {e}");
            ExitCode::FAILURE
        }
    }
}
