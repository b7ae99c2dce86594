//! Nodes: pegsim's iceoryx2 configuration, a node per run and role, and the removal of what
//! dead nodes leave behind, scoped so that no process ever cleans up a live run's dead process
//! behind its supervisor's back. Also the listings tests and `pegsim chaos` check for leftovers.

use std::time::Duration;

use iceoryx2::node::{NodeState, NodeView};
use iceoryx2::prelude::*;

use crate::{Svc, TransportError};

/// The iceoryx2 configuration every pegsim process uses: iceoryx2's defaults (the domain the
/// `iox2` command-line tool inspects), built once without looking for config files, except
/// that iceoryx2's automatic removal of *every* dead node of the domain (on node creation,
/// node destruction and service open) is off. Dead nodes are removed on purpose instead, and
/// only where that is known to be right: a process removes its own dead predecessor
/// ([`open_node`]), a supervisor its own run's ([`cleanup_run_dead_nodes`]), and anyone the
/// nodes of runs that are wholly dead ([`cleanup_abandoned_runs`]). Otherwise any process
/// starting anywhere would clean up a live run's dead process behind its back, before the
/// run's own supervisor or replacement process could notice it and report it.
pub fn config() -> &'static Config {
    static CONFIG: std::sync::OnceLock<Config> = std::sync::OnceLock::new();
    CONFIG.get_or_init(|| {
        let mut c = Config::default();
        c.global.node.cleanup_dead_nodes_on_creation = false;
        c.global.node.cleanup_dead_nodes_on_destruction = false;
        c.global.service.cleanup_dead_nodes_on_open = false;
        c
    })
}

/// The run id of a pegsim node name `pegsim-<run-id>-<role>` (roles hold no `-`).
pub fn run_of_node(name: &str) -> Option<&str> {
    let rest = name.strip_prefix("pegsim-")?;
    let (run, role) = rest.rsplit_once('-')?;
    (!run.is_empty() && !role.is_empty()).then_some(run)
}

/// Remove the stale resources of the dead nodes of run `run_id` (processes killed with
/// SIGKILL leave their shared memory until someone does this). Returns how many were cleaned.
pub fn cleanup_run_dead_nodes(run_id: &str) -> usize {
    cleanup_dead_nodes_where(|name| run_of_node(name) == Some(run_id))
}

/// Remove the stale resources of every run of which no node is alive any more (a run that
/// crashed as a whole, e.g. everything SIGKILLed). A run with a live node is left to its own
/// processes. Returns how many dead nodes were cleaned.
pub fn cleanup_abandoned_runs() -> usize {
    let mut live_runs = std::collections::HashSet::new();
    let listed = Node::<Svc>::list(config(), |state| {
        if let NodeState::Alive(alive) = state {
            if let Some(run) = alive
                .details()
                .as_ref()
                .and_then(|d| run_of_node(d.name().as_str()).map(str::to_string))
            {
                live_runs.insert(run);
            }
        }
        CallbackProgression::Continue
    });
    if let Err(e) = listed {
        tracing::warn!(error = ?e, "could not list nodes; no abandoned run cleaned");
        return 0;
    }
    cleanup_dead_nodes_where(|name| run_of_node(name).is_some_and(|run| !live_runs.contains(run)))
}

/// Remove the stale resources of the dead nodes whose name `keep` accepts.
pub fn cleanup_dead_nodes_where(keep: impl Fn(&str) -> bool) -> usize {
    let mut cleaned = 0;
    let result = Node::<Svc>::list(config(), |state| {
        if let NodeState::Dead(dead) = state {
            let name = dead
                .details()
                .as_ref()
                .map(|d| d.name().to_string())
                .unwrap_or_default();
            if !keep(&name) {
                return CallbackProgression::Continue;
            }
            match dead.try_remove_stale_resources() {
                Ok(()) => {
                    cleaned += 1;
                    tracing::info!(node = %name, "removed the stale resources of a dead node");
                }
                // Processes of one run start together and race to clean the same dead node.
                Err(iceoryx2::node::NodeCleanupFailure::AnotherInstanceIsCleaningUpTheNode) => {
                    tracing::debug!(node = %name, "another process is cleaning this dead node")
                }
                Err(e) => tracing::warn!(node = %name, error = ?e, "could not clean a dead node"),
            }
        }
        CallbackProgression::Continue
    });
    if let Err(e) = result {
        tracing::warn!(error = ?e, "could not list nodes for dead-node cleanup");
    }
    cleaned
}

/// The names of every iceoryx2 service in pegsim's domain.
pub fn service_names() -> Vec<String> {
    use iceoryx2::service::Service as _;
    let mut names = Vec::new();
    let result = Svc::list(config(), |svc| {
        names.push(svc.static_details.name().as_str().to_string());
        CallbackProgression::Continue
    });
    if let Err(e) = result {
        tracing::warn!(error = ?e, "could not list services");
    }
    names.sort();
    names.dedup();
    names
}

/// The names of every node (alive or dead) in pegsim's domain.
pub fn node_names() -> Vec<String> {
    let mut names = Vec::new();
    let result = Node::<Svc>::list(config(), |state| {
        let details = match &state {
            NodeState::Alive(v) => v.details().clone(),
            NodeState::Dead(v) => v.details().clone(),
            _ => None,
        };
        if let Some(d) = details {
            names.push(d.name().to_string());
        }
        CallbackProgression::Continue
    });
    if let Err(e) = result {
        tracing::warn!(error = ?e, "could not list nodes");
    }
    names
}

/// The node name of `role` in run `run_id`: `pegsim-<run>-<role>`.
pub fn node_name(run_id: &str, role: &str) -> String {
    format!("pegsim-{run_id}-{role}")
}

/// The roles of a run that one process at a time plays (node roles: `world`, `coordinator`,
/// `evader`, `p1`..`p3`); other nodes of a run (the supervisor, monitors) may be many.
fn played_once(role: &str) -> bool {
    pegsim_interfaces::names::ProcessRole::ALL
        .iter()
        .any(|r| r.node_role() == role)
}

/// The pids of the live nodes named `name` other than `own`.
fn live_namesakes(name: &str, own: Option<&iceoryx2::identifiers::UniqueNodeId>) -> Vec<u32> {
    let mut pids = Vec::new();
    let _ = Node::<Svc>::list(config(), |state| {
        if let NodeState::Alive(alive) = &state {
            let named = alive
                .details()
                .as_ref()
                .is_some_and(|d| d.name().as_str() == name);
            if named && Some(alive.id()) != own {
                pids.push(alive.id().pid::<Svc>().map_or(0, |p| p.value() as u32));
            }
        }
        CallbackProgression::Continue
    });
    pids
}

/// A node for `role` in run `run_id` (named `pegsim-<run>-<role>`). A dead predecessor of
/// the same name (this role, killed) has its stale resources removed first; no other node is
/// touched, since the run's other processes may be starting at this very moment.
///
/// A role of the run's six is played by one process at a time: while a live node has the
/// name, this one is refused ([`TransportError::Duplicate`], naming the live process's pid).
/// The check runs again once this node exists, so that of two started at the same moment
/// neither goes on unnoticed (both may then refuse). A supervisor's replacement of a dead
/// process finds only the dead node, and takes its place.
pub fn open_node(run_id: &str, role: &str) -> Result<Node<Svc>, TransportError> {
    let name = node_name(run_id, role);
    let duplicate = |pids: Vec<u32>| TransportError::Duplicate {
        role: role.to_string(),
        run_id: run_id.to_string(),
        pid: pids[0],
    };
    let once = played_once(role);
    if once {
        let live = live_namesakes(&name, None);
        if !live.is_empty() {
            return Err(duplicate(live));
        }
    }
    cleanup_dead_nodes_where(|dead| dead == name);
    let node_name = NodeName::new(&name).map_err(|e| TransportError::Node {
        name: name.clone(),
        source: e.into(),
    })?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .config(config())
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<Svc>()
        .map_err(|e| TransportError::Node {
            name: name.clone(),
            source: e.into(),
        })?;
    if once {
        let live = live_namesakes(&name, Some(node.id()));
        if !live.is_empty() {
            return Err(duplicate(live));
        }
    }
    // iceoryx2 installs its SIGINT/SIGTERM handler on the first wait, not at creation; until
    // then a SIGTERM would kill the process without cleanup. Install it now.
    let _ = node.wait(Duration::ZERO);
    Ok(node)
}
