//! Key expressions of a run: the iceoryx2 service names of `pegsim_interfaces::names`, so that
//! one name means one channel on every transport, each bound to the message type it carries.

use std::marker::PhantomData;

use pegsim_interfaces::names::{self, ProcessRole};
use pegsim_interfaces::{AgentId, GroundTruth, Observation, TeamMessage, TeamState, WheelCommand};

use crate::error::ZenohError;

/// A key expression and the message type published on it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topic<T> {
    key: String,
    message: PhantomData<fn() -> T>,
}

impl<T> Topic<T> {
    fn new(key: String) -> Topic<T> {
        Topic {
            key,
            message: PhantomData,
        }
    }

    /// The key expression, e.g. `pegsim/run-1/cmd/p1`.
    pub fn key(&self) -> &str {
        &self.key
    }
}

fn checked(run_id: &str) -> Result<&str, ZenohError> {
    if names::valid_run_id(run_id) {
        Ok(run_id)
    } else {
        Err(ZenohError::RunId(run_id.to_string()))
    }
}

/// `pegsim/<run-id>/truth`: the world's ground truth, for monitors (never for agents).
pub fn truth(run_id: &str) -> Result<Topic<GroundTruth>, ZenohError> {
    Ok(Topic::new(names::truth(checked(run_id)?)))
}

/// `pegsim/<run-id>/obs/<agent>`: the world's observation for one agent.
pub fn observation(run_id: &str, agent: AgentId) -> Result<Topic<Observation>, ZenohError> {
    Ok(Topic::new(names::observation(checked(run_id)?, agent)))
}

/// `pegsim/<run-id>/cmd/<agent>`: one agent's wheel commands to the world.
pub fn command(run_id: &str, agent: AgentId) -> Result<Topic<WheelCommand>, ZenohError> {
    Ok(Topic::new(names::command(checked(run_id)?, agent)))
}

/// The payload type of a sensor-frame key: a header and the frame's words
/// ([`crate::wire::encode_frame`]), not a fixed-size [`crate::wire::Message`].
#[derive(Debug, Clone, Copy)]
pub struct SensorFrame;

/// `pegsim/<run-id>/sensor/<agent>`: the world's synthetic sensor frame for one agent
/// (`--sensor-bytes`), sent just before that agent's observation.
pub fn sensor(run_id: &str, agent: AgentId) -> Result<Topic<SensorFrame>, ZenohError> {
    Ok(Topic::new(names::sensor(checked(run_id)?, agent)))
}

/// `pegsim/<run-id>/team/up`: the pursuers' team messages to the coordinator.
pub fn team_up(run_id: &str) -> Result<Topic<TeamMessage>, ZenohError> {
    Ok(Topic::new(names::team_up(checked(run_id)?)))
}

/// `pegsim/<run-id>/team/down`: the coordinator's team state to the pursuers and the world.
pub fn team_down(run_id: &str) -> Result<Topic<TeamState>, ZenohError> {
    Ok(Topic::new(names::team_down(checked(run_id)?)))
}

/// `pegsim/<run-id>/over`: the world's last ground truth, once, when the game has ended (or
/// the world stopped): the coordinator, which reads no observations, ends on it.
pub fn game_over(run_id: &str) -> Result<Topic<GroundTruth>, ZenohError> {
    Ok(Topic::new(format!(
        "{}/over",
        names::run_prefix(checked(run_id)?)
    )))
}

/// `pegsim/<run-id>/alive/<role>`: the liveliness token of one process, by the role's report
/// name (`world`, `coordinator`, `pursuer1`..`pursuer3`, `evader`).
pub fn alive(run_id: &str, role: ProcessRole) -> Result<String, ZenohError> {
    Ok(format!(
        "{}/{}",
        alive_prefix(checked(run_id)?),
        role.as_str()
    ))
}

/// `pegsim/<run-id>/alive/*`: every liveliness token of a run.
pub fn alive_all(run_id: &str) -> Result<String, ZenohError> {
    Ok(format!("{}/*", alive_prefix(checked(run_id)?)))
}

/// The role a liveliness key of run `run_id` names, if it is one.
pub fn role_of_alive_key(run_id: &str, key: &str) -> Option<ProcessRole> {
    key.strip_prefix(&alive_prefix(run_id))?
        .strip_prefix('/')?
        .parse()
        .ok()
}

fn alive_prefix(run_id: &str) -> String {
    format!("{}/alive", names::run_prefix(run_id))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_the_iceoryx2_service_names_and_bad_run_ids_are_refused() {
        let run = "r-1_x";
        assert_eq!(truth(run).expect("truth").key(), "pegsim/r-1_x/truth");
        let p2 = AgentId::Pursuer(2);
        assert_eq!(
            observation(run, p2).expect("obs").key(),
            "pegsim/r-1_x/obs/p2"
        );
        let cmd = command(run, AgentId::Evader).expect("cmd");
        assert_eq!(cmd.key(), "pegsim/r-1_x/cmd/evader");
        assert_eq!(team_up(run).expect("up").key(), "pegsim/r-1_x/team/up");
        assert_eq!(
            sensor(run, p2).expect("sensor").key(),
            "pegsim/r-1_x/sensor/p2"
        );
        assert_eq!(
            team_down(run).expect("down").key(),
            "pegsim/r-1_x/team/down"
        );
        for role in ProcessRole::ALL {
            let key = alive(run, role).expect("alive");
            assert_eq!(role_of_alive_key(run, &key), Some(role), "{key}");
            // Every key is a valid Zenoh key expression.
            zenoh::key_expr::KeyExpr::new(key.clone()).expect("key expression");
        }
        assert_eq!(alive_all(run).expect("all"), "pegsim/r-1_x/alive/*");
        assert_eq!(role_of_alive_key(run, "pegsim/r-1_x/alive/robot9"), None);
        assert_eq!(role_of_alive_key("other", "pegsim/r-1_x/alive/world"), None);
        for bad in ["", "a/b", "a*", "x y", &"r".repeat(65)] {
            let e = truth(bad).expect_err("refused");
            assert!(matches!(e, ZenohError::RunId(_)), "{bad:?}: {e}");
        }
    }
}
