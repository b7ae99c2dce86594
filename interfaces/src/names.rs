//! iceoryx2 service names of a run. Every name starts with `pegsim/<run-id>/`, so that runs side
//! by side never meet.

use crate::common::AgentId;

/// Prefix of every service of the run `run_id`.
pub fn run_prefix(run_id: &str) -> String {
    format!("pegsim/{run_id}")
}

/// Ground truth, for monitors.
pub fn truth(run_id: &str) -> String {
    format!("{}/truth", run_prefix(run_id))
}

/// Observations for one agent.
pub fn observation(run_id: &str, agent: AgentId) -> String {
    format!("{}/obs/{}", run_prefix(run_id), agent.name())
}

/// Commands from one agent.
pub fn command(run_id: &str, agent: AgentId) -> String {
    format!("{}/cmd/{}", run_prefix(run_id), agent.name())
}

/// Synthetic sensor frames for one agent (`--sensor-bytes`).
pub fn sensor(run_id: &str, agent: AgentId) -> String {
    format!("{}/sensor/{}", run_prefix(run_id), agent.name())
}

/// Pursuers' team messages to the coordinator.
pub fn team_up(run_id: &str) -> String {
    format!("{}/team/up", run_prefix(run_id))
}

/// The coordinator's team state to the pursuers.
pub fn team_down(run_id: &str) -> String {
    format!("{}/team/down", run_prefix(run_id))
}

/// The event service that wakes one process: `wake/world`, `wake/coordinator`, `wake/<agent>`.
pub fn wake(run_id: &str, who: &str) -> String {
    format!("{}/wake/{who}", run_prefix(run_id))
}

/// A run id is safe in a service name: ASCII letters, digits, `-` and `_`, 1 to 64 characters.
pub fn valid_run_id(run_id: &str) -> bool {
    !run_id.is_empty()
        && run_id.len() <= 64
        && run_id
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
}
