//! What iceoryx2 knows of a run (nodes, services, payload types), and the test's own
//! observer nodes ([`TruthMonitor`], [`test_node`]).

use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::time::Duration;

use iceoryx2::node::{NodeState, NodeView};
use iceoryx2::prelude::*;
use iceoryx2::service::static_config::messaging_pattern::MessagingPattern as StaticPattern;
use pegsim_interfaces::{names, GroundTruth};
use pegsim_transport::IpcNode;

use crate::*;

/// A node iceoryx2 lists.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct NodeInfo {
    /// Its name (`pegsim-<run-id>-<role>` for pegsim's processes).
    pub name: String,
    /// The pid of the process that created it.
    pub pid: u32,
    /// Alive, or dead (its process died without removing it; its resources are stale).
    pub alive: bool,
}

fn node_info(state: &NodeState<ipc::Service>) -> Option<NodeInfo> {
    let (alive, details) = match state {
        NodeState::Alive(v) => (true, v.details()),
        NodeState::Dead(v) => (false, v.details()),
        // No details to attribute them by (another user's, or half created/removed).
        NodeState::Inaccessible(_) | NodeState::Undefined(_) => return None,
    };
    let d = details.as_ref()?;
    Some(NodeInfo {
        name: d.name().as_str().to_string(),
        pid: u32::try_from(d.process_id().value()).unwrap_or(0),
        alive,
    })
}

/// Retry an iceoryx2 listing a few times (it can fail while a service or node is being
/// created or removed next to it) and panic if it keeps failing.
fn retry<T, E: std::fmt::Debug>(what: &str, mut f: impl FnMut() -> Result<T, E>) -> T {
    let mut last = None;
    for _ in 0..5 {
        match f() {
            Ok(v) => return v,
            Err(e) => last = Some(e),
        }
    }
    panic!("iceoryx2: {what} failed: {last:?}")
}

/// The nodes attached to the service `service` of messaging pattern `pattern`, alive or dead;
/// `None` if there is no such service.
pub fn service_node_infos(service: &str, pattern: MessagingPattern) -> Option<Vec<NodeInfo>> {
    let name = ServiceName::new(service)
        .unwrap_or_else(|e| panic!("{service:?} is not a service name: {e:?}"));
    let details = retry(&format!("details of {service}"), || {
        ipc::Service::details(&name, domain().config(), pattern)
    })?;
    let mut nodes: Vec<NodeInfo> = details
        .dynamic_details
        .map(|d| d.nodes.iter().filter_map(node_info).collect())
        .unwrap_or_default();
    nodes.sort();
    Some(nodes)
}

/// The names of the nodes attached to the publish-subscribe service `service` (e.g.
/// `pegsim/<run-id>/obs/p1`), sorted; `None` if there is no such service.
pub fn service_nodes(service: &str) -> Option<Vec<String>> {
    service_node_infos(service, MessagingPattern::PublishSubscribe)
        .map(|v| v.into_iter().map(|n| n.name).collect())
}

/// Wait until every node of `want` is attached to the publish-subscribe service `service`
/// (a process opens its services one after another, after its node exists), for at most
/// `deadline`; returns the nodes then attached, which may be more than `want`.
#[track_caller]
pub fn wait_service_nodes(
    service: &str,
    want: &BTreeSet<String>,
    deadline: Duration,
) -> BTreeSet<String> {
    poll_until(deadline, &format!("{want:?} on {service}"), || {
        let got: BTreeSet<String> = service_nodes(service)
            .unwrap_or_default()
            .into_iter()
            .collect();
        if want.is_subset(&got) {
            Ok(got)
        } else {
            Err(format!("{got:?}"))
        }
    })
}

/// The names of the nodes attached to the event service `service` (e.g.
/// `pegsim/<run-id>/wake/world`), sorted; `None` if there is no such service.
pub fn event_service_nodes(service: &str) -> Option<Vec<String>> {
    service_node_infos(service, MessagingPattern::Event)
        .map(|v| v.into_iter().map(|n| n.name).collect())
}

/// The payload type name of the publish-subscribe service `service` (e.g.
/// `pegsim::Observation`); `None` if there is no such service.
pub fn service_payload_type(service: &str) -> Option<String> {
    let name = ServiceName::new(service)
        .unwrap_or_else(|e| panic!("{service:?} is not a service name: {e:?}"));
    let details = retry(&format!("details of {service}"), || {
        ipc::Service::details(&name, domain().config(), MessagingPattern::PublishSubscribe)
    })?;
    Some(
        details
            .static_details
            .publish_subscribe()
            .message_type_details()
            .payload
            .type_name()
            .to_string(),
    )
}

/// Every service of the domain whose name starts with `prefix`, as (name, pattern), sorted.
fn services_with_prefix(prefix: &str) -> Vec<(String, &'static str)> {
    let mut found = Vec::new();
    retry("listing services", || {
        found.clear();
        ipc::Service::list(domain().config(), |svc| {
            let name = svc.static_details.name().as_str();
            if name.starts_with(prefix) {
                let pattern = match svc.static_details.messaging_pattern() {
                    StaticPattern::PublishSubscribe(_) => "publish-subscribe",
                    StaticPattern::Event(_) => "event",
                    StaticPattern::RequestResponse(_) => "request-response",
                    _ => "other",
                };
                found.push((name.to_string(), pattern));
            }
            CallbackProgression::Continue
        })
    });
    found.sort();
    found
}

/// Every service (of any messaging pattern) of run `run_id`: the names starting with
/// `pegsim/<run-id>/`, sorted, each once.
pub fn run_services(run_id: &str) -> Vec<String> {
    let mut names: Vec<String> = services_with_prefix(&format!("{}/", names::run_prefix(run_id)))
        .into_iter()
        .map(|(n, _)| n)
        .collect();
    names.dedup();
    names
}

/// The services of run `run_id` of one messaging pattern (`"publish-subscribe"`, `"event"`
/// or `"request-response"`), sorted.
pub fn run_services_with_pattern(run_id: &str, pattern: &str) -> Vec<String> {
    services_with_prefix(&format!("{}/", names::run_prefix(run_id)))
        .into_iter()
        .filter(|(_, p)| *p == pattern)
        .map(|(n, _)| n)
        .collect()
}

/// Like [`run_services`], with each service's messaging pattern: `"<name> (<pattern>)"`.
pub fn run_services_detailed(run_id: &str) -> Vec<String> {
    services_with_prefix(&format!("{}/", names::run_prefix(run_id)))
        .into_iter()
        .map(|(n, p)| format!("{n} ({p})"))
        .collect()
}

/// Every node, alive or dead, of run `run_id`: named `pegsim-<run-id>-<role>` where the role
/// holds no `-` (so run `a` does not claim the nodes of run `a-b`), sorted.
pub fn run_nodes(run_id: &str) -> Vec<NodeInfo> {
    let prefix = format!("pegsim-{run_id}-");
    let mut found = Vec::new();
    retry("listing nodes", || {
        found.clear();
        Node::<ipc::Service>::list(domain().config(), |state| {
            if let Some(info) = node_info(&state) {
                if info
                    .name
                    .strip_prefix(&prefix)
                    .is_some_and(|role| !role.is_empty() && !role.contains('-'))
                {
                    found.push(info);
                }
            }
            CallbackProgression::Continue
        })
    });
    found.sort();
    found
}

/// A short description of what is left of run `run_id` (for failure messages).
pub fn run_leftovers(run_id: &str) -> String {
    let mut s = String::new();
    let _ = write!(
        s,
        "nodes {:?}; services {:?}; doorbell file left: {}",
        run_nodes(run_id),
        run_services_detailed(run_id),
        bells_left(run_id)
    );
    s
}

/// Whether run `run_id`'s doorbell file is still in `/dev/shm`.
pub fn bells_left(run_id: &str) -> bool {
    domain().bells_path(run_id).exists()
}

/// Panic unless nothing of run `run_id` is left: no node (alive or dead), no service, no
/// doorbell file.
#[track_caller]
pub fn assert_run_gone(run_id: &str, when: &str) {
    let nodes = run_nodes(run_id);
    let services = run_services_detailed(run_id);
    let bells = bells_left(run_id);
    assert!(
        nodes.is_empty() && services.is_empty() && !bells,
        "{when}: run {run_id} left nodes {nodes:?}, services {services:?}, doorbell file: {bells}"
    );
}

/// The config of the test process's own nodes: pegsim's configuration of the test's domain
/// ([`domain`]), which has iceoryx2's automatic dead-node cleanup (on node creation, node
/// destruction and service open) turned off, so that the tests observe what pegsim's
/// processes clean up, rather than clean up for them.
pub fn observer_config() -> iceoryx2::config::Config {
    let c = domain().config().clone();
    debug_assert!(!c.global.node.cleanup_dead_nodes_on_creation);
    c
}

/// An iceoryx2 node of the test process itself, in the test's domain, named `name` (choose a
/// name that is not `pegsim-<run-id>-…`, so that it is not counted as one of a run's nodes).
/// It installs no signal handler and never cleans up dead nodes ([`observer_config`]).
pub fn test_node(name: &str) -> IpcNode {
    let node_name =
        NodeName::new(name).unwrap_or_else(|e| panic!("{name:?} is not a node name: {e:?}"));
    NodeBuilder::new()
        .name(&node_name)
        .config(&observer_config())
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .unwrap_or_else(|e| panic!("cannot create the test node {name}: {e:?}"))
}

/// A subscriber of a run's ground truth in the test process, to see how far the game is. Its
/// node (`e2e-monitor-<run-id>`) is attached to the `truth` service while it lives: drop it
/// before checking that the run left nothing behind.
pub struct TruthMonitor {
    // Declared before the node: ports go first.
    rx: pegsim_transport::Receiver<GroundTruth>,
    _node: IpcNode,
    service: String,
    latest: Option<u64>,
}

impl TruthMonitor {
    /// Subscribe to run `run_id`'s ground truth, once its world has opened it (waits up to
    /// [`STARTUP`] for that: the monitor never creates a run's service itself).
    pub fn open(run_id: &str) -> TruthMonitor {
        let service = names::truth(run_id);
        let world: BTreeSet<String> = [node_name(run_id, "world")].into();
        wait_service_nodes(&service, &world, STARTUP);
        let node = test_node(&format!("e2e-monitor-{run_id}"));
        let rx = pegsim_transport::subscriber::<GroundTruth>(&node, &service)
            .unwrap_or_else(|e| panic!("cannot subscribe to {service}: {e}"));
        TruthMonitor {
            rx,
            _node: node,
            service,
            latest: None,
        }
    }

    /// The highest tick seen so far.
    pub fn latest_tick(&mut self) -> Option<u64> {
        let mut latest = self.latest;
        if let Err(e) = self.rx.drain(|t| latest = latest.max(Some(t.tick))) {
            panic!("receiving from {}: {e}", self.service);
        }
        self.latest = latest;
        latest
    }

    /// Wait until the world has published tick `tick` or later, for at most `deadline`.
    #[track_caller]
    pub fn wait_tick(&mut self, tick: u64, deadline: Duration) -> u64 {
        let service = self.service.clone();
        poll_until(
            deadline,
            &format!("tick {tick} on {service}"),
            || match self.latest_tick() {
                Some(t) if t >= tick => Ok(t),
                other => Err(format!("latest tick {other:?}")),
            },
        )
    }
}
