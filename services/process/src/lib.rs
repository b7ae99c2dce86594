//! What every pegsim process binary shares: tracing set-up, the common flags, the agent main.

use std::process::ExitCode;
use std::time::Duration;

use pegsim_interfaces::AgentId;

use pegsim_interfaces::{Observation, TeamState};
use pegsim_transport::agent::{AgentExit, Decide, Patience};

pub mod zenoh_agent;
use pegsim_transport::WaitStrategy;

/// Log to stderr, filtered by `RUST_LOG` (default: warnings); iceoryx2 logs through `tracing`
/// too, at the level `IOX2_LOG_LEVEL` names (default: warnings).
pub fn init_tracing() {
    let _ = pegsim_transport::launcher_pid();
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
    /// How iceoryx2 processes wake each other: bell (pegsim's futex doorbell, Rust processes
    /// only) or event (iceoryx2's events, what clients in other languages use). One kind per
    /// run.
    #[arg(long, default_value = "bell")]
    pub wake: pegsim_transport::WakeKind,
    /// Exit when nothing comes for this long, ms.
    #[arg(long, default_value_t = 60_000)]
    pub idle_ms: u64,
    /// When a process misses its deadline: pause (hold the clock) or stall (run on).
    #[arg(long, default_value = "pause")]
    pub policy: pegsim_transport::LossPolicy,
    /// How the processes talk: iceoryx2 (shared memory), uds (Unix domain sockets) or zenoh.
    #[arg(long, default_value = "iceoryx2")]
    pub transport: pegsim_transport::TransportKind,
    /// Synthetic sensor frame the world sends each agent every tick, bytes (a multiple of 8;
    /// 0: none).
    #[arg(long, default_value_t = 0)]
    pub sensor_bytes: u64,
    /// The Zenoh session (`--transport zenoh`): endpoints to listen on and connect to, or
    /// Zenoh's own config file.
    #[command(flatten)]
    pub zenoh: pegsim_zenoh::ZenohArgs,
}

impl RunArgs {
    /// Refuse a run id that cannot be part of a service name.
    /// Also refuse a sensor frame size that is not a multiple of 8 or too large.
    pub fn check(&self, program: &str) -> Result<(), ExitCode> {
        if !pegsim_interfaces::names::valid_run_id(&self.run_id) {
            eprintln!(
                "{program}: run id {:?} must be 1-64 letters, digits, '-' or '_'",
                self.run_id
            );
            return Err(ExitCode::from(2));
        }
        if let Err(e) = pegsim_transport::sensor::check_size(self.sensor_bytes) {
            eprintln!("{program}: {e}");
            return Err(ExitCode::from(2));
        }
        Ok(())
    }
}

/// A fault an agent can be told to inject into every command it sends (fault drills and the
/// tests of the world's input checks).
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Corruption {
    /// NaN wheel speeds.
    Nan,
    /// Infinite wheel speeds.
    Inf,
    /// Wheel speeds ten times the limit.
    Overspeed,
}

impl Corruption {
    /// Apply to a command.
    pub fn apply(self, cmd: &mut pegsim_interfaces::WheelCommand) {
        let (left, right) = match self {
            Corruption::Nan => (f64::NAN, f64::NAN),
            Corruption::Inf => (f64::INFINITY, f64::NEG_INFINITY),
            Corruption::Overspeed => (10.0 * cmd.left, 10.0 * cmd.right + 5.0),
        };
        cmd.left = left;
        cmd.right = right;
    }
}

/// Flags of the agent processes.
#[derive(clap::Args, Debug, Clone)]
pub struct AgentArgs {
    /// The run.
    #[command(flatten)]
    pub run: RunArgs,
    /// The world's per-tick deadline, ms. Under `stall` a pursuer waits at most half of it
    /// for the team state of the previous tick, then acts on its own observations (the
    /// coordinator is dead or late), so that its command still comes in time.
    #[arg(long, default_value_t = 5000)]
    pub deadline_ms: u64,
    /// Fault drill: corrupt every command sent.
    #[arg(long, value_enum, hide = true)]
    pub corrupt: Option<Corruption>,
}

/// The whole `main` of an agent process.
pub fn agent_main(
    program: &str,
    agent: AgentId,
    args: &AgentArgs,
    mut decide: Box<Decide<'static>>,
) -> ExitCode {
    init_tracing();
    if let Err(code) = args.run.check(program) {
        return code;
    }
    let corrupt = args.corrupt;
    let mut decide_and_corrupt = move |obs: &Observation, team: &TeamState| {
        let (mut cmd, msg) = decide(obs, team);
        if let Some(c) = corrupt {
            c.apply(&mut cmd);
        }
        (cmd, msg)
    };
    let run = &args.run;
    let idle = Duration::from_millis(run.idle_ms);
    let patience = Patience {
        idle,
        team: (run.policy == pegsim_transport::LossPolicy::Stall)
            .then(|| Duration::from_millis(args.deadline_ms) / 2),
    };
    let played = match run.transport {
        pegsim_transport::TransportKind::Iceoryx2 => pegsim_transport::ipc_agent::run(
            &run.run_id,
            agent,
            run.wait,
            run.wake,
            patience,
            run.sensor_bytes,
            &mut decide_and_corrupt,
        ),
        pegsim_transport::TransportKind::Uds => pegsim_transport::uds::run_agent(
            &run.run_id,
            agent,
            run.wait,
            idle,
            &mut decide_and_corrupt,
        ),
        pegsim_transport::TransportKind::Zenoh => zenoh_agent::run(
            &run.run_id,
            agent,
            &run.zenoh,
            patience,
            run.sensor_bytes,
            Box::new(decide_and_corrupt),
        ),
    };
    match played {
        Ok(exit) => {
            tracing::info!(?exit, "{program} done");
            match exit {
                AgentExit::Idle => ExitCode::from(3),
                _ => ExitCode::SUCCESS,
            }
        }
        Err(e) => fail(program, &e),
    }
}

/// Print why `program` failed and choose its exit code: 2 for a role another live process
/// already plays or a bad `PEGSIM_IOX2_DOMAIN` (usage errors: nothing was done), 1 for
/// anything else.
pub fn fail(program: &str, e: &pegsim_transport::TransportError) -> ExitCode {
    eprintln!("{program}: {e}");
    match e {
        pegsim_transport::TransportError::Duplicate { .. }
        | pegsim_transport::TransportError::Domain { .. } => ExitCode::from(2),
        _ => ExitCode::FAILURE,
    }
}
