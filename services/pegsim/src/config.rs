//! `pegsim run`'s configuration, in two levels (as ripgrep does it): [`RunFlags`] is what clap
//! parsed, strings and numbers as typed; [`RunConfig`] is built from it once, every value
//! checked and typed, and is all the launcher reads. Children get their flags from the
//! `RunConfig` (see `launcher`), never from the user's text.

use std::path::PathBuf;
use std::time::Duration;

use pegsim_interfaces::names::ProcessRole;
use pegsim_interfaces::scenario::SweepKind;
use pegsim_transport::{LossPolicy, TransportKind, WaitStrategy, WakeKind};
use pegsim_world::limits;

/// Longest `--backoff-ms` (an hour).
pub const MAX_BACKOFF_MS: u64 = 3_600_000;

/// Most `--restart-limit`.
pub const MAX_RESTART_LIMIT: u32 = 10_000;

/// Input the user got wrong: exit code 2, before any process starts.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct UsageError(pub String);

/// Whether the supervisor restarts a process that dies.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum RestartArg {
    /// Restart it (at most `--restart-limit` times per process, after `--backoff-ms`).
    Always,
    /// A death ends the run.
    Never,
}

/// The sweep a run plays, overriding the scenario's.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum SweepArg {
    /// Lanes.
    Default,
    /// The paper's zig-zag.
    Paper,
}

impl From<SweepArg> for SweepKind {
    fn from(s: SweepArg) -> SweepKind {
        match s {
            SweepArg::Default => SweepKind::Default,
            SweepArg::Paper => SweepKind::Paper,
        }
    }
}

/// The flags of a game that `pegsim run` and `pegsim host` share: the scenario, the seed, the
/// deadline and loss policy, restarts, the recording.
#[derive(clap::Args, Debug, Clone)]
pub struct GameFlags {
    /// When a process misses its deadline: pause (hold the clock) or stall (run on).
    #[arg(long, default_value = "pause")]
    pub policy: LossPolicy,
    /// Restart processes that die: always or never.
    #[arg(long, value_enum, default_value = "never")]
    pub restart: RestartArg,
    /// Most restarts per process.
    #[arg(long, default_value_t = 5)]
    pub restart_limit: u32,
    /// Wait before restarting a process, ms (at most an hour).
    #[arg(long, default_value_t = 50)]
    pub backoff_ms: u64,
    /// `paper` (built in) or a scenario TOML file.
    #[arg(long, default_value = "paper")]
    pub scenario: String,
    /// Game seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Override the scenario's sweep.
    #[arg(long, value_enum)]
    pub sweep: Option<SweepArg>,
    /// How long the world waits for a tick's commands, ms (1 ms to an hour).
    #[arg(long, default_value_t = 5000)]
    pub deadline_ms: u64,
    /// Wait strategy of every process: block, spin-then-block, spin-then-block:<µs>.
    #[arg(long, default_value = "block")]
    pub wait: WaitStrategy,
    /// Write the recording to this file (refused if it exists); FILE.mcap writes MCAP for
    /// Foxglove instead of pegsim's own format.
    #[arg(long)]
    pub record: Option<PathBuf>,
}

/// `pegsim run` flags as parsed.
#[derive(clap::Args, Debug, Clone)]
pub struct RunFlags {
    /// The game's flags (shared with `pegsim host`).
    #[command(flatten)]
    pub game: GameFlags,
    /// Run id (service names start with pegsim/<run-id>/); default: a fresh one.
    #[arg(long)]
    pub run_id: Option<String>,
    /// How the processes talk: iceoryx2 (shared memory), uds (Unix domain sockets; no
    /// fault tolerance) or zenoh (TCP on loopback here; across hosts see `pegsim host`).
    #[arg(long, default_value = "iceoryx2")]
    pub transport: TransportKind,
    /// A synthetic sensor frame of this many bytes (a multiple of 8) from the world to
    /// every agent every tick, read whole by the agent.
    #[arg(long, default_value = "0", value_parser = pegsim_bench::cli::parse_size)]
    pub sensor_bytes: usize,
    /// Serve the game live to Foxglove/Lichtblick over the Foxglove WebSocket protocol on
    /// ADDR (default 127.0.0.1:8765); add --realtime to make it watchable.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
    pub foxglove: Option<std::net::SocketAddr>,
    /// Pace ticks to the wall clock (for `pegsim watch`).
    #[arg(long)]
    pub realtime: bool,
    /// With --realtime: game seconds per wall second (0.001 to 10000).
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Play a role with your own program instead of pegsim's: ROLE=COMMAND, e.g.
    /// `evader='python3 examples/python/evader.py'` (any role but the world; repeatable).
    /// The command runs under `sh -c` with the role's flags appended and PEGSIM_* variables
    /// in its environment (docs/protocol.md), supervised and restarted like pegsim's own.
    #[arg(long = "agent", value_name = "ROLE=COMMAND")]
    pub agents: Vec<String>,
    /// How the iceoryx2 processes wake each other: bell (pegsim's futex doorbell, the
    /// default) or event (iceoryx2's events; always with --agent, whose programs use them).
    #[arg(long)]
    pub wake: Option<WakeKind>,
}

/// A role played by the user's own program (`--agent ROLE=COMMAND`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UserAgent {
    /// The role it plays (never the world).
    pub role: ProcessRole,
    /// The shell command, as the user wrote it.
    pub command: String,
}

impl std::str::FromStr for UserAgent {
    type Err = String;
    fn from_str(spec: &str) -> Result<UserAgent, String> {
        let (role, command) = spec
            .split_once('=')
            .ok_or_else(|| format!("--agent must be ROLE=COMMAND, got {spec:?}"))?;
        let role: ProcessRole = role.trim().parse()?;
        if role == ProcessRole::World {
            return Err(
                "--agent cannot replace the world: it owns ground truth and the \
                        referee; any other role can be yours"
                    .into(),
            );
        }
        let command = command.trim();
        if command.is_empty() {
            return Err(format!("--agent {role}=: the command is empty"));
        }
        Ok(UserAgent {
            role,
            command: command.to_string(),
        })
    }
}

impl UserAgent {
    /// Every `--agent ROLE=COMMAND` of a command line, each role at most once.
    pub fn parse_all(specs: &[String]) -> Result<Vec<UserAgent>, String> {
        let mut agents: Vec<UserAgent> = Vec::new();
        for spec in specs {
            let agent: UserAgent = spec.parse()?;
            if agents.iter().any(|a| a.role == agent.role) {
                return Err(format!("--agent {} given twice", agent.role));
            }
            agents.push(agent);
        }
        Ok(agents)
    }
}

/// A planned fault: SIGKILL the process of `role` once the game reaches `tick`.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Kill {
    /// The process.
    pub role: ProcessRole,
    /// The tick at (or just after) which to kill it.
    pub tick: u64,
}

/// How a supervised run treats a process that dies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Restart {
    /// The run fails.
    Never,
    /// Start a replacement after `backoff`, at most `limit` times per role.
    Always {
        /// Most restarts per role.
        limit: u32,
        /// Wait before each restart.
        backoff: Duration,
    },
}

/// Everything a supervised run needs, checked.
#[derive(Debug, Clone)]
pub struct RunConfig {
    /// Run id (valid in a service name).
    pub run_id: String,
    /// `paper` or a scenario file (it loads).
    pub scenario: String,
    /// Seed.
    pub seed: u64,
    /// Sweep override.
    pub sweep: Option<SweepKind>,
    /// Recording path (does not exist yet).
    pub record: Option<PathBuf>,
    /// Per-tick deadline.
    pub deadline: Duration,
    /// Wait strategy of every process.
    pub wait: WaitStrategy,
    /// With `Some(speed)`: pace to the wall clock at this speed-up.
    pub realtime: Option<f64>,
    /// Give up after this long.
    pub limit: Duration,
    /// Loss policy of every process.
    pub policy: LossPolicy,
    /// Restart processes that die.
    pub restart: Restart,
    /// Planned kills (fault injection).
    pub kills: Vec<Kill>,
    /// How the processes talk.
    pub transport: TransportKind,
    /// Synthetic sensor frame per agent per tick, bytes (a valid size).
    pub sensor_bytes: u64,
    /// Roles played by the user's own programs.
    pub user_agents: Vec<UserAgent>,
    /// (iceoryx2) How the processes wake each other; [`WakeKind::Event`] whenever a user's
    /// program plays a role.
    pub wake: WakeKind,
    /// (`--transport zenoh`) The loopback TCP port the world listens on and the others
    /// connect to; chosen free on first use, then the same for restarted processes.
    pub zenoh_port: std::sync::Arc<std::sync::OnceLock<u16>>,
    /// (`pegsim host`) The host's Zenoh endpoints, which replace the loopback port.
    pub zenoh_host: Option<HostEndpoints>,
}

/// (`pegsim host`) Where the processes of one host meet the run's others over Zenoh: one of
/// them (the `listener`) listens on the host's `--zenoh-listen` endpoints, every other one
/// connects to it there, and all connect to the host's `--zenoh-connect` endpoints and read its
/// `--zenoh-config` file.
#[derive(Debug, Clone)]
pub struct HostEndpoints {
    /// The host's `--zenoh-*` flags.
    pub args: pegsim_zenoh::ZenohArgs,
    /// The role that listens (the world when it is on this host, else the host's first role).
    pub listener: ProcessRole,
}

impl HostEndpoints {
    /// The `--zenoh-*` flags of the process of `role` on this host.
    pub fn child_args(&self, role: ProcessRole) -> Vec<String> {
        if role == self.listener {
            self.args.to_args()
        } else {
            self.follower().to_args()
        }
    }

    /// The flags of a session on this host that is not the listener (the host's other
    /// processes, its supervisor): the listener's endpoints become ones to connect to.
    pub fn follower(&self) -> pegsim_zenoh::ZenohArgs {
        let mut args = pegsim_zenoh::ZenohArgs {
            listen: Vec::new(),
            ..self.args.clone()
        };
        for listen in &self.args.listen {
            // A wildcard listen address is reached on this host's loopback.
            let local = ["tcp/0.0.0.0:", "tcp/[::]:"]
                .iter()
                .find_map(|w| listen.as_str().strip_prefix(w))
                .and_then(|port| format!("tcp/127.0.0.1:{port}").parse().ok());
            args.connect.push(local.unwrap_or_else(|| listen.clone()));
        }
        args
    }
}

/// A TCP port on loopback that is free now (the system's choice for port 0).
fn free_loopback_port() -> u16 {
    std::net::TcpListener::bind(("127.0.0.1", 0))
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        // No port to be had: the world's listen fails on 7447 and says why.
        .unwrap_or(7447)
}

impl RunConfig {
    /// A run of `scenario` with `seed` and every other setting at its default (deadline 5 s,
    /// block, pause, no restarts, iceoryx2, no frames, an hour's limit).
    pub fn new(run_id: String, scenario: &str, seed: u64) -> RunConfig {
        RunConfig {
            run_id,
            scenario: scenario.to_string(),
            seed,
            sweep: None,
            record: None,
            deadline: Duration::from_secs(5),
            wait: WaitStrategy::default(),
            realtime: None,
            limit: Duration::from_secs(3600),
            policy: LossPolicy::Pause,
            restart: Restart::Never,
            kills: Vec::new(),
            transport: TransportKind::Iceoryx2,
            sensor_bytes: 0,
            user_agents: Vec::new(),
            wake: WakeKind::default(),
            zenoh_port: Default::default(),
            zenoh_host: None,
        }
    }

    /// Check every flag and build the configuration; the first problem is the error.
    pub fn from_flags(flags: RunFlags) -> Result<RunConfig, UsageError> {
        let usage = UsageError;
        <pegsim_interfaces::scenario::Scenario as pegsim_geometry::LoadScenario>::resolve(
            &flags.game.scenario,
        )
        .map_err(|e| usage(e.to_string()))?;
        let deadline = limits::check_deadline_ms(flags.game.deadline_ms).map_err(usage)?;
        let backoff = limits::check_ms("--backoff-ms", flags.game.backoff_ms, 0, MAX_BACKOFF_MS)
            .map_err(usage)?;
        if flags.game.restart_limit > MAX_RESTART_LIMIT {
            return Err(usage(format!(
                "--restart-limit must be at most {MAX_RESTART_LIMIT}, got {}",
                flags.game.restart_limit
            )));
        }
        let sensor_bytes = flags.sensor_bytes as u64;
        pegsim_transport::sensor::check_size(sensor_bytes).map_err(usage)?;
        // Checked with or without --realtime: a bad value is a mistake either way.
        let speed = limits::check_speed(flags.speed).map_err(usage)?;
        let restart = match flags.game.restart {
            RestartArg::Never => Restart::Never,
            RestartArg::Always if flags.transport == TransportKind::Uds => {
                return Err(usage(
                    "--restart always needs --transport iceoryx2: the uds transport has no \
                     fault tolerance (a process that dies ends the run)"
                        .into(),
                ))
            }
            RestartArg::Always => Restart::Always {
                limit: flags.game.restart_limit,
                backoff,
            },
        };
        if let Some(path) = &flags.game.record {
            if path.exists() {
                return Err(usage(format!(
                    "{} exists; the recording is never overwritten",
                    path.display()
                )));
            }
        }
        let user_agents = UserAgent::parse_all(&flags.agents).map_err(usage)?;
        if !user_agents.is_empty() && flags.transport != TransportKind::Iceoryx2 {
            return Err(usage(format!(
                "--agent needs --transport iceoryx2 (the protocol of docs/protocol.md), got {}",
                flags.transport
            )));
        }
        // A user's program wakes and is woken through iceoryx2's events (docs/protocol.md).
        let wake = match (flags.wake, user_agents.is_empty()) {
            (Some(WakeKind::Bell), false) => {
                return Err(usage(
                    "--wake bell cannot be used with --agent: your program wakes and is woken \
                     through iceoryx2's events (docs/protocol.md); leave --wake out"
                        .into(),
                ))
            }
            (_, false) => WakeKind::Event,
            (chosen, true) => chosen.unwrap_or_default(),
        };
        // The iceoryx2 domain the run's processes inherit (PEGSIM_IOX2_DOMAIN).
        pegsim_transport::Domain::of_process().map_err(|e| usage(e.to_string()))?;
        let run_id = flags.run_id.unwrap_or_else(crate::launcher::fresh_run_id);
        if !pegsim_interfaces::names::valid_run_id(&run_id) {
            return Err(usage(format!(
                "run id {run_id:?} must be 1-64 letters, digits, '-' or '_'"
            )));
        }
        Ok(RunConfig {
            sweep: flags.game.sweep.map(SweepKind::from),
            record: flags.game.record,
            deadline,
            wait: flags.game.wait,
            realtime: flags.realtime.then_some(speed),
            policy: flags.game.policy,
            restart,
            transport: flags.transport,
            sensor_bytes,
            user_agents,
            wake,
            ..RunConfig::new(run_id, &flags.game.scenario, flags.game.seed)
        })
    }

    /// The flags of the process of `role`, from this configuration; `record` is where the
    /// world records (the run's own file, or a temporary one when it may restart).
    pub fn child_args(&self, role: ProcessRole, record: Option<&std::path::Path>) -> Vec<String> {
        let mut args: Vec<String> = vec![
            "--run-id".into(),
            self.run_id.clone(),
            "--wait".into(),
            self.wait.to_string(),
            "--policy".into(),
            self.policy.to_string(),
            "--transport".into(),
            self.transport.to_string(),
            "--sensor-bytes".into(),
            self.sensor_bytes.to_string(),
            "--deadline-ms".into(),
            self.deadline.as_millis().to_string(),
        ];
        if self.transport == TransportKind::Iceoryx2 {
            args.extend(["--wake".into(), self.wake.to_string()]);
        }
        if let (TransportKind::Zenoh, Some(host)) = (self.transport, &self.zenoh_host) {
            args.extend(host.child_args(role));
        } else if self.transport == TransportKind::Zenoh {
            // One game on this host: the world listens on loopback, the others connect to it
            // (and, through Zenoh's gossip, to each other).
            let port = *self.zenoh_port.get_or_init(free_loopback_port);
            let flag = match role {
                ProcessRole::World => "--zenoh-listen",
                _ => "--zenoh-connect",
            };
            args.extend([flag.into(), format!("tcp/127.0.0.1:{port}")]);
        }
        match role {
            ProcessRole::World => {
                args.extend([
                    "--scenario".into(),
                    self.scenario.clone(),
                    "--seed".into(),
                    self.seed.to_string(),
                ]);
                if let Some(s) = self.sweep {
                    args.extend(["--sweep".into(), s.as_str().into()]);
                }
                if let Some(r) = record {
                    args.extend(["--record".into(), r.display().to_string()]);
                }
                if let Some(speed) = self.realtime {
                    args.extend(["--realtime".into(), "--speed".into(), speed.to_string()]);
                }
            }
            ProcessRole::Coordinator | ProcessRole::Agent(pegsim_interfaces::AgentId::Evader) => {}
            ProcessRole::Agent(pegsim_interfaces::AgentId::Pursuer(n)) => {
                args.extend(["--id".into(), n.to_string()]);
            }
        }
        args
    }
}
