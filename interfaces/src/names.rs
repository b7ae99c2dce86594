//! iceoryx2 service names of a run, and the roles of its processes. Every service name starts
//! with `pegsim/<run-id>/`, so that runs side by side never meet.

use crate::common::AgentId;

/// One of the six processes of a run. The launcher starts them in [`ProcessRole::ALL`]'s order
/// (the world first); reports, kill plans and logs name them by [`ProcessRole::as_str`]
/// (`world`, `coordinator`, `pursuer1`..`pursuer3`, `evader`), iceoryx2 nodes and wake-up
/// services by [`ProcessRole::node_role`] (`world`, `coordinator`, `p1`..`p3`, `evader`).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
#[serde(try_from = "String", into = "String")]
pub enum ProcessRole {
    /// Physics, sensing, referee, recording.
    World,
    /// Carries the pursuers' team messages.
    Coordinator,
    /// A pursuer or the evader.
    Agent(AgentId),
}

impl ProcessRole {
    /// Every role, in start order.
    pub const ALL: [ProcessRole; 6] = [
        ProcessRole::World,
        ProcessRole::Coordinator,
        ProcessRole::Agent(AgentId::Pursuer(1)),
        ProcessRole::Agent(AgentId::Pursuer(2)),
        ProcessRole::Agent(AgentId::Pursuer(3)),
        ProcessRole::Agent(AgentId::Evader),
    ];

    /// The name people and reports see.
    pub fn as_str(self) -> &'static str {
        match self {
            ProcessRole::World => "world",
            ProcessRole::Coordinator => "coordinator",
            ProcessRole::Agent(AgentId::Pursuer(1)) => "pursuer1",
            ProcessRole::Agent(AgentId::Pursuer(2)) => "pursuer2",
            ProcessRole::Agent(AgentId::Pursuer(3)) => "pursuer3",
            ProcessRole::Agent(AgentId::Pursuer(_)) => "pursuer?",
            ProcessRole::Agent(AgentId::Evader) => "evader",
        }
    }

    /// The role part of its iceoryx2 node name (`pegsim-<run>-<role>`) and wake-up service.
    pub fn node_role(self) -> String {
        match self {
            ProcessRole::World => "world".into(),
            ProcessRole::Coordinator => "coordinator".into(),
            ProcessRole::Agent(a) => a.name(),
        }
    }
}

impl std::fmt::Display for ProcessRole {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for ProcessRole {
    type Err = String;
    fn from_str(s: &str) -> Result<ProcessRole, String> {
        ProcessRole::ALL
            .into_iter()
            .find(|r| r.as_str() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = ProcessRole::ALL.iter().map(|r| r.as_str()).collect();
                format!("unknown process role {s:?}; roles are {}", names.join(", "))
            })
    }
}

impl TryFrom<String> for ProcessRole {
    type Error = String;
    fn try_from(s: String) -> Result<ProcessRole, String> {
        s.parse()
    }
}

impl From<ProcessRole> for String {
    fn from(r: ProcessRole) -> String {
        r.as_str().to_string()
    }
}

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

/// The pursuers' last team messages, handed by the world to a coordinator that says hello (a
/// restarted one: its predecessor may have taken the only other copy of a message with it).
pub fn team_resume(run_id: &str) -> String {
    format!("{}/team/resume", run_prefix(run_id))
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roles_read_back_from_their_names_and_unknown_names_are_refused() {
        for role in ProcessRole::ALL {
            assert_eq!(role.as_str().parse::<ProcessRole>(), Ok(role));
            let json = serde_json::to_string(&role).expect("serialise");
            assert_eq!(json, format!("\"{role}\""));
        }
        assert_eq!(
            ProcessRole::ALL[0],
            ProcessRole::World,
            "the world starts first"
        );
        assert_eq!(ProcessRole::ALL[2].node_role(), "p1");
        let e = "pursuer4"
            .parse::<ProcessRole>()
            .expect_err("no fourth pursuer");
        assert!(e.contains("pursuer3"), "{e}");
    }
}
