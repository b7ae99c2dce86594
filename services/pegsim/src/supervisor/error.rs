//! Why a supervised run failed ([`LaunchError`]), for every front end of the supervisor.

use std::time::Duration;

use pegsim_interfaces::names::ProcessRole;

/// Why a run failed.
#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    /// A binary was not found next to `pegsim`.
    #[error("cannot find {name} next to {dir} (build the workspace: cargo build --release)")]
    Missing {
        /// The binary.
        name: String,
        /// Where it was looked for.
        dir: String,
    },
    /// A child could not be started.
    #[error("cannot start {role}: {source}")]
    Spawn {
        /// Its role.
        role: ProcessRole,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The supervisor could not watch the run's ground truth.
    #[error("the supervisor cannot follow the run: {0}")]
    Monitor(#[source] pegsim_transport::TransportError),
    /// The supervisor could not open its Zenoh session or subscription (`pegsim host`).
    #[error("the supervisor cannot follow the run over Zenoh: {0}")]
    Network(#[source] pegsim_zenoh::ZenohError),
    /// (`pegsim host` without the world) The world's liveliness token disappeared and did
    /// not come back within a deadline, and the game had not ended.
    #[error("the world (on another host) is gone: its liveliness token disappeared and did not come back within the tick deadline, before the game ended; this host's processes were stopped")]
    WorldLost,
    /// (`pegsim host` without the world) The world's liveliness token was not seen within
    /// this long, so this host's processes were never started.
    #[error("no world of this run was seen on the Zenoh network within {0:?}, so this host's processes were not started: is the world's host up, and do --zenoh-connect / --zenoh-listen reach it?")]
    WorldNeverSeen(Duration),
    /// A child failed.
    #[error("{role} (pid {pid}) {status}; stderr above says why")]
    Child {
        /// Its role.
        role: ProcessRole,
        /// Its pid.
        pid: u32,
        /// How it ended.
        status: String,
    },
    /// A role played by the user's command (`--agent`) ended before the game did.
    #[error("{role}, played by your command `{command}` (pid {pid}), {status} before the game ended; its stderr above says why (docs/protocol.md says what an agent must do)")]
    UserAgent {
        /// Its role.
        role: ProcessRole,
        /// The user's command.
        command: String,
        /// Its pid.
        pid: u32,
        /// How it ended.
        status: String,
    },
    /// The world gave up before tick 0 in a run with user agents: one never said hello.
    #[error("world (pid {pid}) {status} before the game started: every process must say hello within the start-up time, and the world's message above names who did not; roles played by your commands: {user_roles} (docs/protocol.md, \"Hello\")")]
    WorldNeverStarted {
        /// The world's pid.
        pid: u32,
        /// How it ended.
        status: String,
        /// The user's roles and commands.
        user_roles: String,
    },
    /// The world refused a process at start-up (another protocol version, a hello for another
    /// role): the run ended at once instead of waiting out the start-up time.
    #[error("the world refused {role}{played_by} before the game started: {reason}")]
    Refused {
        /// The role refused.
        role: ProcessRole,
        /// ", played by your command `...`" when a user's command plays it, else empty.
        played_by: String,
        /// Why (for a version mismatch: both versions).
        reason: String,
    },
    /// The world printed no summary, or not one this build reads.
    #[error("the world's summary could not be read: {0}")]
    Summary(String),
    /// SIGINT or SIGTERM (the number) to the launcher.
    #[error("terminated by signal {0}; every process of the run was stopped")]
    Terminated(i32),
    /// The run took longer than its limit.
    #[error("the run did not finish within {0:?}")]
    Timeout(Duration),
}
