//! Nodes: the iceoryx2 domain a process works in and pegsim's configuration of it
//! ([`Domain`]), a node per run and role, and the removal of what dead nodes leave behind,
//! scoped so that no process ever cleans up a live run's dead process behind its supervisor's
//! back. Also the listings tests and `pegsim chaos` check for leftovers.

use std::time::Duration;

use iceoryx2::node::{NodeState, NodeView};
use iceoryx2::prelude::*;

use crate::{Svc, TransportError};

/// The environment variable naming the iceoryx2 domain (iceoryx2's `global.prefix`, the
/// prefix of every file and shared-memory object it makes) a pegsim process works in. Unset
/// or empty: iceoryx2's default domain (`iox2_`), the one the `iox2` tool inspects. `pegsim
/// run` passes it on to every process it starts (children inherit it), and so does `pegsim
/// chaos`; the tests give each test its own, so that no test ever sees another's nodes,
/// services or dead processes.
pub const DOMAIN_ENV: &str = "PEGSIM_IOX2_DOMAIN";

/// The longest domain name accepted (iceoryx2 allows 255 bytes for a whole file name).
pub const MAX_DOMAIN_LEN: usize = 64;

/// An iceoryx2 domain and pegsim's configuration of it: iceoryx2's defaults, built without
/// looking for config files, under the domain's prefix, except that iceoryx2's automatic
/// removal of *every* dead node of the domain (on node creation, node destruction and service
/// open) is off. Dead nodes are removed on purpose instead, and only where that is known to be
/// right: a process removes its own dead predecessor ([`Domain::open_node`]), a supervisor its
/// own run's ([`Domain::cleanup_run_dead_nodes`]), and anyone the nodes of runs that are wholly
/// dead ([`Domain::cleanup_abandoned_runs`]). Otherwise any process starting anywhere would
/// clean up a live run's dead process behind its back, before the run's own supervisor or
/// replacement process could notice it and report it.
///
/// A process's own domain is [`Domain::of_process`] (from [`DOMAIN_ENV`]); the free functions
/// of this module ([`open_node`], [`cleanup_run_dead_nodes`], …) work in it. Code that looks at
/// several domains from one process (the tests) holds a `Domain` and calls its methods.
#[derive(Debug, Clone)]
pub struct Domain {
    prefix: String,
    config: std::sync::Arc<Config>,
}

impl Domain {
    /// iceoryx2's default domain (`iox2_`).
    pub fn iceoryx2_default() -> Domain {
        Domain::with_prefix(None)
    }

    /// The domain `name` (1 to [`MAX_DOMAIN_LEN`] ASCII letters, digits, `_` or `-`), which is
    /// used as iceoryx2's prefix as it is.
    pub fn named(name: &str) -> Result<Domain, TransportError> {
        let refuse = |reason: String| TransportError::Domain {
            value: name.to_string(),
            reason,
        };
        if name.is_empty() || name.len() > MAX_DOMAIN_LEN {
            return Err(refuse(format!(
                "must be 1 to {MAX_DOMAIN_LEN} characters long"
            )));
        }
        if let Some(bad) = name
            .chars()
            .find(|c| !(c.is_ascii_alphanumeric() || *c == '_' || *c == '-'))
        {
            return Err(refuse(format!(
                "{bad:?} is not allowed (ASCII letters, digits, '_' and '-' only)"
            )));
        }
        Ok(Domain::with_prefix(Some(name)))
    }

    /// The domain [`DOMAIN_ENV`] names; unset or empty: iceoryx2's default.
    pub fn from_env() -> Result<Domain, TransportError> {
        match std::env::var(DOMAIN_ENV) {
            Ok(v) if !v.is_empty() => Domain::named(&v),
            Ok(_) | Err(std::env::VarError::NotPresent) => Ok(Domain::iceoryx2_default()),
            Err(std::env::VarError::NotUnicode(v)) => Err(TransportError::Domain {
                value: v.to_string_lossy().into_owned(),
                reason: "is not UTF-8".to_string(),
            }),
        }
    }

    /// This process's domain: [`Domain::from_env`], read once. A bad value is an error for
    /// every call (pegsim's processes report it and exit 2).
    pub fn of_process() -> Result<&'static Domain, TransportError> {
        static PROCESS: std::sync::OnceLock<Result<Domain, TransportError>> =
            std::sync::OnceLock::new();
        match PROCESS.get_or_init(Domain::from_env) {
            Ok(d) => Ok(d),
            // Only `Domain` errors come from `from_env`; each call gets its own copy.
            Err(e) => Err(TransportError::Domain {
                value: match e {
                    TransportError::Domain { value, .. } => value.clone(),
                    _ => String::new(),
                },
                reason: match e {
                    TransportError::Domain { reason, .. } => reason.clone(),
                    other => other.to_string(),
                },
            }),
        }
    }

    /// A domain no other process uses: `<stem><pid>x<n>_` (`n` counts the calls in this
    /// process). For tests: each takes one, and gives it to the processes it starts through
    /// [`Domain::env`].
    pub fn unique(stem: &str) -> Domain {
        static SEQ: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
        let n = SEQ.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let stem: String = stem
            .chars()
            .filter(|c| c.is_ascii_alphanumeric() || *c == '_' || *c == '-')
            .take(MAX_DOMAIN_LEN - 24)
            .collect();
        let name = format!("{stem}{}x{n}_", std::process::id());
        Domain::with_prefix(Some(&name))
    }

    fn with_prefix(prefix: Option<&str>) -> Domain {
        let mut c = Config::default();
        if let Some(p) = prefix {
            match iceoryx2::prelude::FileName::new(p.as_bytes()) {
                Ok(name) => c.global.prefix = name,
                // Unreachable for the names `named` and `unique` let through.
                Err(e) => {
                    tracing::error!(prefix = p, error = ?e, "not a file name; default domain")
                }
            }
        }
        c.global.node.cleanup_dead_nodes_on_creation = false;
        c.global.node.cleanup_dead_nodes_on_destruction = false;
        c.global.service.cleanup_dead_nodes_on_open = false;
        Domain {
            prefix: c.global.prefix.to_string(),
            config: std::sync::Arc::new(c),
        }
    }

    /// iceoryx2's prefix of this domain (`iox2_` for the default).
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// The iceoryx2 configuration of this domain.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The environment a process needs to work in this domain: `(DOMAIN_ENV, prefix)`, e.g.
    /// for `Command::env`.
    pub fn env(&self) -> (&'static str, &str) {
        (DOMAIN_ENV, &self.prefix)
    }

    /// A domain of its own for a test ([`Domain::unique`]) that removes, when dropped, what
    /// iceoryx2 keeps of a domain after its last node: its global management segment.
    pub fn scratch(stem: &str) -> ScratchDomain {
        ScratchDomain(Domain::unique(stem))
    }

    /// Remove this domain's global management segment: a node counter in `/dev/shm` that
    /// iceoryx2 creates with the domain's first node, open to every user (iceoryx2 makes it
    /// so, for all users' nodes of the domain to count in it), and never removes. Only for a
    /// domain that no process uses any more (a test's, at its end), and never iceoryx2's
    /// default one. Returns how many files went.
    pub fn remove_global_segment(&self) -> usize {
        if self.prefix == Domain::iceoryx2_default().prefix {
            return 0;
        }
        let suffix = self.config.global.node.global_mgmt_suffix.to_string();
        let Ok(entries) = std::fs::read_dir("/dev/shm") else {
            return 0;
        };
        entries
            .flatten()
            .filter(|e| {
                let name = e.file_name();
                let name = name.to_string_lossy();
                name.starts_with(&self.prefix) && name.ends_with(&suffix)
            })
            .filter(|e| std::fs::remove_file(e.path()).is_ok())
            .count()
    }
}

/// A test's own domain ([`Domain::scratch`]); dropping it removes the domain's global
/// management segment ([`Domain::remove_global_segment`]), so that tests leave nothing in
/// `/dev/shm`. Drop it only once every process of the domain is gone.
#[derive(Debug)]
pub struct ScratchDomain(Domain);

impl std::ops::Deref for ScratchDomain {
    type Target = Domain;
    fn deref(&self) -> &Domain {
        &self.0
    }
}

impl Drop for ScratchDomain {
    fn drop(&mut self) {
        self.0.remove_global_segment();
    }
}

/// The iceoryx2 configuration of this process's domain ([`Domain::of_process`]).
///
/// # Panics
/// If [`DOMAIN_ENV`] holds a bad value: pegsim's processes check it first (their node, or the
/// launcher's flags), so that they report it and exit 2 instead.
pub fn config() -> &'static Config {
    match Domain::of_process() {
        Ok(d) => d.config(),
        Err(e) => panic!("{e}"),
    }
}

/// Run `f` in this process's domain; with a bad [`DOMAIN_ENV`] log it and return `fallback`
/// (the listings and cleanups below never fail: they report what they could not do).
fn in_process_domain<T>(fallback: T, f: impl FnOnce(&Domain) -> T) -> T {
    match Domain::of_process() {
        Ok(d) => f(d),
        Err(e) => {
            tracing::error!(error = %e, "no iceoryx2 domain to work in");
            fallback
        }
    }
}

/// The run id of a pegsim node name `pegsim-<run-id>-<role>` (roles hold no `-`).
pub fn run_of_node(name: &str) -> Option<&str> {
    let rest = name.strip_prefix("pegsim-")?;
    let (run, role) = rest.rsplit_once('-')?;
    (!run.is_empty() && !role.is_empty()).then_some(run)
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

/// Listings, cleanups and nodes of one domain.
impl Domain {
    /// Remove the stale resources of the dead nodes of run `run_id` (processes killed with
    /// SIGKILL leave their shared memory until someone does this). Returns how many were cleaned.
    pub fn cleanup_run_dead_nodes(&self, run_id: &str) -> usize {
        self.cleanup_dead_nodes_where(|name| run_of_node(name) == Some(run_id))
    }

    /// Remove the stale resources of every run of which no node is alive any more (a run that
    /// crashed as a whole, e.g. everything SIGKILLed). A run with a live node is left to its own
    /// processes. Returns how many dead nodes were cleaned.
    pub fn cleanup_abandoned_runs(&self) -> usize {
        // A doorbell file nobody holds is a dead run's, whatever its nodes say.
        for run in self.bell_runs() {
            self.remove_run_bells(&run);
        }
        let mut live_runs = std::collections::HashSet::new();
        let listed = Node::<Svc>::list(self.config(), |state| {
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
        self.cleanup_dead_nodes_where(|name| {
            run_of_node(name).is_some_and(|run| !live_runs.contains(run))
        })
    }

    /// The path of run `run_id`'s doorbell file in this domain ([`crate::doorbell`]).
    pub fn bells_path(&self, run_id: &str) -> std::path::PathBuf {
        crate::doorbell::path(&self.prefix, run_id)
    }

    /// Remove run `run_id`'s doorbell file if no process holds it (a run that is over, or
    /// whose processes all died; [`crate::doorbell`]). Returns whether it was removed.
    pub fn remove_run_bells(&self, run_id: &str) -> bool {
        let removed = crate::doorbell::remove_if_unheld(&self.bells_path(run_id));
        if removed {
            tracing::debug!(run = run_id, "removed the run's doorbell file");
        }
        removed
    }

    /// The runs that have a doorbell file in this domain.
    pub fn bell_runs(&self) -> Vec<String> {
        let Ok(entries) = std::fs::read_dir("/dev/shm") else {
            return Vec::new();
        };
        let mut runs: Vec<String> = entries
            .flatten()
            .filter_map(|e| {
                let name = e.file_name().to_string_lossy().into_owned();
                crate::doorbell::run_of_file(&self.prefix, &name).map(str::to_string)
            })
            .collect();
        runs.sort();
        runs
    }

    /// Remove the stale resources of the dead nodes whose name `keep` accepts.
    pub fn cleanup_dead_nodes_where(&self, keep: impl Fn(&str) -> bool) -> usize {
        let mut cleaned = 0;
        let result = Node::<Svc>::list(self.config(), |state| {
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
                    Err(e) => {
                        tracing::warn!(node = %name, error = ?e, "could not clean a dead node")
                    }
                }
            }
            CallbackProgression::Continue
        });
        if let Err(e) = result {
            tracing::warn!(error = ?e, "could not list nodes for dead-node cleanup");
        }
        cleaned
    }

    /// The names of every iceoryx2 service in this domain.
    pub fn service_names(&self) -> Vec<String> {
        use iceoryx2::service::Service as _;
        let mut names = Vec::new();
        let result = Svc::list(self.config(), |svc| {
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

    /// The names of every node (alive or dead) in this domain.
    pub fn node_names(&self) -> Vec<String> {
        let mut names = Vec::new();
        let result = Node::<Svc>::list(self.config(), |state| {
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

    /// The pids of the live nodes named `name` other than `own`.
    fn live_namesakes(
        &self,
        name: &str,
        own: Option<&iceoryx2::identifiers::UniqueNodeId>,
    ) -> Vec<u32> {
        let mut pids = Vec::new();
        let _ = Node::<Svc>::list(self.config(), |state| {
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
    pub fn open_node(&self, run_id: &str, role: &str) -> Result<Node<Svc>, TransportError> {
        let name = node_name(run_id, role);
        let duplicate = |pids: Vec<u32>| TransportError::Duplicate {
            role: role.to_string(),
            run_id: run_id.to_string(),
            pid: pids[0],
        };
        let once = played_once(role);
        if once {
            let live = self.live_namesakes(&name, None);
            if !live.is_empty() {
                return Err(duplicate(live));
            }
        }
        self.cleanup_dead_nodes_where(|dead| dead == name);
        let node_name = NodeName::new(&name).map_err(|e| TransportError::Node {
            name: name.clone(),
            source: e.into(),
        })?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(self.config())
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<Svc>()
            .map_err(|e| TransportError::Node {
                name: name.clone(),
                source: e.into(),
            })?;
        if once {
            let live = self.live_namesakes(&name, Some(node.id()));
            if !live.is_empty() {
                return Err(duplicate(live));
            }
        }
        // iceoryx2 installs its SIGINT/SIGTERM handler on the first wait, not at creation; until
        // then a SIGTERM would kill the process without cleanup. Install it now.
        let _ = node.wait(Duration::ZERO);
        Ok(node)
    }
}

/// A node for `role` in run `run_id` in this process's domain ([`Domain::open_node`]).
pub fn open_node(run_id: &str, role: &str) -> Result<Node<Svc>, TransportError> {
    Domain::of_process()?.open_node(run_id, role)
}

/// [`Domain::cleanup_run_dead_nodes`] in this process's domain.
pub fn cleanup_run_dead_nodes(run_id: &str) -> usize {
    in_process_domain(0, |d| d.cleanup_run_dead_nodes(run_id))
}

/// [`Domain::remove_run_bells`] in this process's domain.
pub fn remove_run_bells(run_id: &str) -> bool {
    in_process_domain(false, |d| d.remove_run_bells(run_id))
}

/// [`Domain::cleanup_abandoned_runs`] in this process's domain.
pub fn cleanup_abandoned_runs() -> usize {
    in_process_domain(0, Domain::cleanup_abandoned_runs)
}

/// [`Domain::cleanup_dead_nodes_where`] in this process's domain.
pub fn cleanup_dead_nodes_where(keep: impl Fn(&str) -> bool) -> usize {
    in_process_domain(0, |d| d.cleanup_dead_nodes_where(keep))
}

/// [`Domain::service_names`] in this process's domain.
pub fn service_names() -> Vec<String> {
    in_process_domain(Vec::new(), Domain::service_names)
}

/// [`Domain::node_names`] in this process's domain.
pub fn node_names() -> Vec<String> {
    in_process_domain(Vec::new(), Domain::node_names)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_domain_is_iceoryx2s_own_and_named_ones_are_checked() {
        assert_eq!(Domain::iceoryx2_default().prefix(), "iox2_");
        let d = Domain::named("lab-7_a").expect("a valid name");
        assert_eq!(d.prefix(), "lab-7_a");
        assert_eq!(d.config().global.prefix.to_string(), "lab-7_a");
        assert_eq!(d.env(), (DOMAIN_ENV, "lab-7_a"));
        // pegsim's own cleanup rules hold in every domain.
        assert!(!d.config().global.node.cleanup_dead_nodes_on_creation);
        assert!(!d.config().global.service.cleanup_dead_nodes_on_open);
        for (bad, why) in [
            ("", "1 to 64"),
            ("a/b", "'/'"),
            ("a b", "' '"),
            ("dom\u{e4}ne", "'\u{e4}'"),
            (&"x".repeat(MAX_DOMAIN_LEN + 1), "1 to 64"),
        ] {
            match Domain::named(bad) {
                Err(e @ TransportError::Domain { .. }) => {
                    let text = e.to_string();
                    assert!(
                        text.contains(DOMAIN_ENV) && text.contains(why),
                        "{bad:?}: {text}"
                    );
                }
                Err(e) => panic!("{bad:?}: another error: {e}"),
                Ok(d) => panic!("{bad:?} accepted as {}", d.prefix()),
            }
        }
    }

    #[test]
    fn a_scratch_domain_takes_iceoryx2s_global_segment_with_it() {
        let segments = |d: &Domain| {
            std::fs::read_dir("/dev/shm")
                .expect("/dev/shm")
                .flatten()
                .filter(|e| {
                    let name = e.file_name().to_string_lossy().into_owned();
                    name.starts_with(d.prefix()) && name.ends_with(".global_mgmt")
                })
                .count()
        };
        let scratch = Domain::scratch("nodes-test");
        let domain = Domain::clone(&scratch);
        drop(scratch.open_node("scratch", "test").expect("a node"));
        assert_eq!(segments(&domain), 1, "iceoryx2 made its segment");
        drop(scratch);
        assert_eq!(segments(&domain), 0, "and it went with the scratch domain");
    }

    #[test]
    fn unique_domains_differ_and_are_valid_names() {
        let a = Domain::unique("t-");
        let b = Domain::unique("t-");
        assert_ne!(a.prefix(), b.prefix());
        for d in [a, b, Domain::unique(&"long/stem!".repeat(20))] {
            assert!(Domain::named(d.prefix()).is_ok(), "{}", d.prefix());
        }
    }
}
