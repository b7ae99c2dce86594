//! Who wrote a sample: a reader takes a sample only from a writer of the service's role, told
//! by the sample's publisher id (in its iceoryx2 header) against the publishers of the role's
//! node (the service's dynamic configuration names each publisher's node). Anything else is
//! ignored, counted, and logged once per foreign writer with its node and pid.
//!
//! A role's node is the node named `pegsim-<run>-<role>` ([`crate::open_node`]): pegsim's own
//! processes and `pegsim_agent` name theirs so and refuse to start while a live node has that
//! name ([`crate::TransportError::Duplicate`]), and each service admits only as many writers as
//! its role has ([`crate::services::Limits`]). A publisher is judged once, when its first
//! sample comes; later samples cost one lookup.

use iceoryx2::node::{NodeState, NodeView};
use iceoryx2::prelude::*;
use iceoryx2::service::dynamic_config::publish_subscribe::PublisherDetails;

use crate::Svc;

/// What a reader knows about one publisher of its service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Verdict {
    /// A node of the role wrote it: take its samples.
    Own,
    /// Another node: ignore its samples.
    Foreign,
}

/// The writers a reader accepts on one service, and the samples it ignored.
#[derive(Debug)]
pub struct Writers {
    service: String,
    /// The node names of the role (`pegsim-<run>-evader`, or the three pursuers').
    nodes: Vec<String>,
    /// Publishers judged so far, by publisher id.
    judged: Vec<(u128, Verdict)>,
    foreign: u64,
    /// Where the writers' nodes are looked up: the process's domain unless told otherwise.
    domain: Option<crate::Domain>,
}

impl Writers {
    /// Accept on `service` only samples published by nodes named `nodes`.
    pub fn new(service: &str, nodes: Vec<String>) -> Writers {
        Writers {
            service: service.to_string(),
            nodes,
            judged: Vec::new(),
            foreign: 0,
            domain: None,
        }
    }

    /// Look the writers' nodes up in `domain` instead of the process's own (a test that
    /// works in a domain of its own).
    pub fn in_domain(mut self, domain: &crate::Domain) -> Writers {
        self.domain = Some(domain.clone());
        self
    }

    /// Accept only the node of `node_role` in run `run_id` (`pegsim-<run>-<node_role>`).
    pub fn role(service: &str, run_id: &str, node_role: &str) -> Writers {
        Writers::new(service, vec![crate::nodes::node_name(run_id, node_role)])
    }

    /// Samples ignored because a foreign writer sent them.
    pub fn foreign(&self) -> u64 {
        self.foreign
    }

    /// Whether the sample of publisher `publisher` is to be taken; counts it if not. `ports`
    /// lists the service's publishers (its dynamic configuration), called only for a
    /// publisher not judged before.
    pub(crate) fn accepts(&mut self, publisher: u128, ports: impl FnOnce(&mut Visit)) -> bool {
        let verdict = match self.judged.iter().find(|(id, _)| *id == publisher) {
            Some(&(_, v)) => Some(v),
            None => self.judge(publisher, ports),
        };
        match verdict {
            Some(Verdict::Own) => true,
            Some(Verdict::Foreign) => {
                self.foreign += 1;
                false
            }
            // Its port is gone already (its process died and was cleaned up): a late sample of
            // a process that is no more. Dropped, not counted: whoever replaces it answers.
            None => false,
        }
    }

    fn judge(&mut self, publisher: u128, ports: impl FnOnce(&mut Visit)) -> Option<Verdict> {
        let mut node = None;
        ports(&mut |p: &PublisherDetails| {
            if p.publisher_id.value() == publisher {
                node = Some(p.node_id);
                return CallbackProgression::Stop;
            }
            CallbackProgression::Continue
        });
        let node = node?;
        let name = match &self.domain {
            Some(d) => node_name_of(d, &node),
            None => crate::Domain::of_process()
                .ok()
                .and_then(|d| node_name_of(d, &node)),
        };
        let verdict = match &name {
            Some(n) if self.nodes.iter().any(|own| own == n) => Verdict::Own,
            _ => Verdict::Foreign,
        };
        if verdict == Verdict::Foreign {
            let pid = node.pid::<Svc>().map(|p| p.value() as i64).unwrap_or(-1);
            tracing::warn!(
                service = %self.service,
                node = name.as_deref().unwrap_or("(unnamed)"),
                pid,
                "a foreign writer: its samples are ignored and counted (foreign_samples)"
            );
        }
        self.judged.push((publisher, verdict));
        Some(verdict)
    }
}

/// A visitor of a service's publishers.
pub(crate) type Visit<'a> = dyn FnMut(&PublisherDetails) -> CallbackProgression + 'a;

/// The name of the node `id` (alive or dead), if it has one.
fn node_name_of(
    domain: &crate::Domain,
    id: &iceoryx2::identifiers::UniqueNodeId,
) -> Option<String> {
    let mut name = None;
    let _ = Node::<Svc>::list(domain.config(), |state| {
        let (node_id, details) = match &state {
            NodeState::Alive(v) => (*v.id(), v.details().clone()),
            NodeState::Dead(v) => (*v.id(), v.details().clone()),
            _ => return CallbackProgression::Continue,
        };
        if node_id == *id {
            name = details.map(|d| d.name().to_string());
            return CallbackProgression::Stop;
        }
        CallbackProgression::Continue
    });
    name
}
