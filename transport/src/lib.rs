//! pegsim-transport: the iceoryx2 wiring every pegsim process shares.
//!
//! - [`open_node`]: a node named for its run and role, after cleaning up what dead nodes of
//!   earlier (crashed) runs left behind;
//! - [`publisher`], [`subscriber`], [`notifier`], [`listener`]: every service of a run is opened
//!   through these with one set of settings, so that any process may create it and any other
//!   open it, in any order;
//! - [`Waiter`]: blocks on the process's one wake-up listener through a WaitSet, with a
//!   deadline, a wait strategy, and a check that the parent (the launcher) is still alive;
//!   SIGINT/SIGTERM end the wait.
//!
//! Data always travels in publish-subscribe samples; events only wake the reader, who then
//! looks at its subscribers. A lost or duplicate wake-up therefore never loses or repeats data.

#![warn(missing_docs)]

pub mod agent;
pub mod cli;
pub mod clock;
pub mod sensor;
pub mod uds;

use std::time::{Duration, Instant};

use iceoryx2::node::{NodeState, NodeView};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

/// The iceoryx2 service flavour of pegsim: inter-process.
pub type Svc = ipc::Service;

/// A node of pegsim's service flavour.
pub type IpcNode = Node<Svc>;

/// Event id: "there is new data for you".
pub const EVENT_DATA: EventId = EventId::new(1);
/// Event id: "the game is over" (to the coordinator, which reads no observations).
pub const EVENT_GAME_OVER: EventId = EventId::new(2);

/// How often a wait wakes up at the latest, to check its condition, the parent process and
/// signals. Short because of a known, not yet understood fault: in about one run in thirty
/// (debug build, loaded machine) some wake-up events of a run reach nobody, and the run then
/// advances on this poll alone; 2 ms keeps such a run within a few times its normal length.
pub const POLL: Duration = Duration::from_millis(2);

/// Why a transport operation failed; every variant names the service or node.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    /// A node could not be created.
    #[error("iceoryx2 node {name}: {reason}")]
    Node {
        /// Node name.
        name: String,
        /// Why.
        reason: String,
    },
    /// A service could not be created or opened (e.g. another payload type).
    #[error("iceoryx2 service {service}: {reason}")]
    Service {
        /// Service name.
        service: String,
        /// Why.
        reason: String,
    },
    /// Sending, receiving or waiting failed.
    #[error("iceoryx2 {what} on {service}: {reason}")]
    Io {
        /// What was attempted.
        what: &'static str,
        /// Service name.
        service: String,
        /// Why.
        reason: String,
    },
}

fn service_err(service: &str, e: impl std::fmt::Debug) -> TransportError {
    TransportError::Service {
        service: service.to_string(),
        reason: format!("{e:?}"),
    }
}

/// How the processes of a run talk to each other.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TransportKind {
    /// iceoryx2 shared memory, publish-subscribe plus events (the main transport).
    #[default]
    Iceoryx2,
    /// Unix domain stream sockets carrying the same messages ([`uds`]): the baseline of the
    /// game benchmark, without fault tolerance.
    Uds,
}

impl std::str::FromStr for TransportKind {
    type Err = String;
    fn from_str(s: &str) -> Result<TransportKind, String> {
        match s {
            "iceoryx2" => Ok(TransportKind::Iceoryx2),
            "uds" => Ok(TransportKind::Uds),
            other => Err(format!("transport must be iceoryx2 or uds, got {other:?}")),
        }
    }
}

impl std::fmt::Display for TransportKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            TransportKind::Iceoryx2 => "iceoryx2",
            TransportKind::Uds => "uds",
        })
    }
}

/// How a process waits for its wake-up.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WaitStrategy {
    /// Block in the OS until woken (or the deadline).
    #[default]
    Block,
    /// Poll for up to the given time, then block: lower latency, more CPU.
    SpinThenBlock(Duration),
}

impl std::str::FromStr for WaitStrategy {
    type Err = String;
    fn from_str(s: &str) -> Result<WaitStrategy, String> {
        match s {
            "block" => Ok(WaitStrategy::Block),
            "spin-then-block" => Ok(WaitStrategy::SpinThenBlock(Duration::from_micros(50))),
            other => match other.strip_prefix("spin-then-block:") {
                Some(us) => us
                    .parse::<u64>()
                    .map(|us| WaitStrategy::SpinThenBlock(Duration::from_micros(us)))
                    .map_err(|_| format!("spin time must be microseconds, got {us:?}")),
                None => Err(format!("wait strategy must be block, spin-then-block or spin-then-block:<µs>, got {other:?}")),
            },
        }
    }
}

impl std::fmt::Display for WaitStrategy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            WaitStrategy::Block => write!(f, "block"),
            WaitStrategy::SpinThenBlock(d) => write!(f, "spin-then-block:{}", d.as_micros()),
        }
    }
}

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

/// A node for `role` in run `run_id` (named `pegsim-<run>-<role>`). A dead predecessor of
/// the same name (this role, killed) has its stale resources removed first; no other node is
/// touched, since the run's other processes may be starting at this very moment.
pub fn open_node(run_id: &str, role: &str) -> Result<Node<Svc>, TransportError> {
    let name = format!("pegsim-{run_id}-{role}");
    cleanup_dead_nodes_where(|dead| dead == name);
    let node_name = NodeName::new(&name).map_err(|e| TransportError::Node {
        name: name.clone(),
        reason: format!("{e:?}"),
    })?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .config(config())
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<Svc>()
        .map_err(|e| TransportError::Node {
            name,
            reason: format!("{e:?}"),
        })?;
    // iceoryx2 installs its SIGINT/SIGTERM handler on the first wait, not at creation; until
    // then a SIGTERM would kill the process without cleanup. Install it now.
    let _ = node.wait(Duration::ZERO);
    Ok(node)
}

fn service_name(name: &str) -> Result<ServiceName, TransportError> {
    ServiceName::new(name).map_err(|e| service_err(name, e))
}

fn pubsub<T: ZeroCopySend + std::fmt::Debug + 'static>(
    node: &Node<Svc>,
    name: &str,
) -> Result<
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, T, ()>,
    TransportError,
> {
    let service = service_name(name)?;
    let builder = || {
        node.service_builder(&service)
            .publish_subscribe::<T>()
            .max_publishers(4)
            .max_subscribers(8)
            .max_nodes(16)
            .history_size(0)
            .subscriber_max_buffer_size(8)
            .enable_safe_overflow(true)
    };
    with_retry(name, || builder().open_or_create())
}

fn event(
    node: &Node<Svc>,
    name: &str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<Svc>, TransportError> {
    let service = service_name(name)?;
    let builder = || {
        node.service_builder(&service)
            .event()
            .max_notifiers(8)
            .max_listeners(4)
            .max_nodes(16)
    };
    with_retry(name, || builder().open_or_create())
}

/// Open or create a service, retrying a few times when another process is creating it at the
/// same moment (seen under load: `HangsInCreation`); any other error is returned at once.
fn with_retry<T, E: std::fmt::Debug>(
    name: &str,
    mut attempt: impl FnMut() -> Result<T, E>,
) -> Result<T, TransportError> {
    let mut tries = 0;
    loop {
        match attempt() {
            Ok(v) => return Ok(v),
            Err(e) => {
                let text = format!("{e:?}");
                tries += 1;
                if tries >= 5
                    || !(text.contains("Hangs")
                        || text.contains("BeingCreated")
                        || text.contains("InCreation"))
                {
                    return Err(service_err(name, e));
                }
                tracing::debug!(service = name, error = %text, "service in creation elsewhere; retrying");
                std::thread::sleep(Duration::from_millis(20 * tries));
            }
        }
    }
}

/// A publisher of `T` on `name`.
pub fn publisher<T: ZeroCopySend + std::fmt::Debug + 'static>(
    node: &Node<Svc>,
    name: &str,
) -> Result<Sender<T>, TransportError> {
    let port = pubsub::<T>(node, name)?
        .publisher_builder()
        .create()
        .map_err(|e| service_err(name, e))?;
    Ok(Sender {
        port,
        service: name.to_string(),
    })
}

/// A subscriber of `T` on `name`.
pub fn subscriber<T: ZeroCopySend + std::fmt::Debug + 'static>(
    node: &Node<Svc>,
    name: &str,
) -> Result<Receiver<T>, TransportError> {
    let port = pubsub::<T>(node, name)?
        .subscriber_builder()
        .create()
        .map_err(|e| service_err(name, e))?;
    Ok(Receiver {
        port,
        service: name.to_string(),
    })
}

/// A notifier on the event service `name`.
pub fn notifier(node: &Node<Svc>, name: &str) -> Result<Waker, TransportError> {
    let factory = event(node, name)?;
    let port = factory
        .notifier_builder()
        .create()
        .map_err(|e| service_err(name, e))?;
    Ok(Waker {
        factory,
        port: std::cell::RefCell::new(port),
        service: name.to_string(),
    })
}

/// A listener on the event service `name`.
pub fn listener(node: &Node<Svc>, name: &str) -> Result<Listener<Svc>, TransportError> {
    event(node, name)?
        .listener_builder()
        .create()
        .map_err(|e| service_err(name, e))
}

/// The sensor-frame service `name`: a slice of bytes per sample with the tick in the user
/// header. Buffers are short (2): a frame is read the tick it is written, and each buffered
/// frame costs its size in shared memory.
fn frame_pubsub(
    node: &Node<Svc>,
    name: &str,
) -> Result<
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, [u8], u64>,
    TransportError,
> {
    let service = service_name(name)?;
    let builder = || {
        node.service_builder(&service)
            .publish_subscribe::<[u8]>()
            .user_header::<u64>()
            .max_publishers(2)
            .max_subscribers(2)
            .max_nodes(16)
            .history_size(0)
            .subscriber_max_buffer_size(2)
            .enable_safe_overflow(true)
    };
    with_retry(name, || builder().open_or_create())
}

/// A publisher of sensor frames of `bytes` bytes on `name`.
pub fn frame_publisher(
    node: &Node<Svc>,
    name: &str,
    bytes: usize,
) -> Result<FrameSender, TransportError> {
    let port = frame_pubsub(node, name)?
        .publisher_builder()
        .initial_max_slice_len(bytes.max(1))
        .create()
        .map_err(|e| service_err(name, e))?;
    Ok(FrameSender {
        port,
        bytes,
        service: name.to_string(),
    })
}

/// A subscriber of sensor frames on `name`.
pub fn frame_subscriber(node: &Node<Svc>, name: &str) -> Result<FrameReceiver, TransportError> {
    let port = frame_pubsub(node, name)?
        .subscriber_builder()
        .create()
        .map_err(|e| service_err(name, e))?;
    Ok(FrameReceiver {
        port,
        service: name.to_string(),
    })
}

/// Writes sensor frames in place in shared memory (zero-copy: the reader reads the very bytes
/// written here).
pub struct FrameSender {
    port: Publisher<Svc, [u8], u64>,
    bytes: usize,
    service: String,
}

impl FrameSender {
    /// Loan a frame, write the frame of [`sensor::fill`] from `base` into it in place, tag it
    /// with `tick` and send it.
    pub fn send(&self, tick: u64, base: u64) -> Result<(), TransportError> {
        let io = |what: &'static str, e: &dyn std::fmt::Debug| TransportError::Io {
            what,
            service: self.service.clone(),
            reason: format!("{e:?}"),
        };
        let mut sample = self
            .port
            .loan_slice_uninit(self.bytes)
            .map_err(|e| io("loan", &e))?;
        *sample.user_header_mut() = tick;
        let payload = sample.payload_mut();
        // SAFETY: `payload` is `self.bytes` bytes of the loaned sample; `MaybeUninit<u8>` has
        // the layout of `u8`, and `sensor::fill` writes every byte before anything reads one, so
        // the slice is initialised when `assume_init` runs.
        let sample = unsafe {
            let bytes =
                std::slice::from_raw_parts_mut(payload.as_mut_ptr().cast::<u8>(), payload.len());
            sensor::fill(bytes, base);
            sample.assume_init()
        };
        sample.send().map_err(|e| io("send", &e))?;
        Ok(())
    }
}

/// Reads sensor frames in place.
pub struct FrameReceiver {
    port: Subscriber<Svc, [u8], u64>,
    service: String,
}

impl FrameReceiver {
    /// Hand every frame waiting, oldest first, to `f` with its tick; returns how many.
    pub fn drain(&self, mut f: impl FnMut(u64, &[u8])) -> Result<usize, TransportError> {
        let mut n = 0;
        loop {
            match self.port.receive() {
                Ok(Some(sample)) => {
                    f(*sample.user_header(), sample.payload());
                    n += 1;
                }
                Ok(None) => return Ok(n),
                Err(e) => {
                    return Err(TransportError::Io {
                        what: "receive",
                        service: self.service.clone(),
                        reason: format!("{e:?}"),
                    })
                }
            }
        }
    }
}

/// A publisher that knows its service's name, for errors.
pub struct Sender<T: ZeroCopySend + std::fmt::Debug + 'static> {
    port: Publisher<Svc, T, ()>,
    service: String,
}

impl<T: ZeroCopySend + std::fmt::Debug + Copy + 'static> Sender<T> {
    /// Publish a copy of `value`.
    pub fn send(&self, value: T) -> Result<(), TransportError> {
        self.port
            .send_copy(value)
            .map(|delivered| tracing::trace!(service = %self.service, delivered, "sent"))
            .map_err(|e| TransportError::Io {
                what: "send",
                service: self.service.clone(),
                reason: format!("{e:?}"),
            })
    }
}

/// A subscriber that knows its service's name, for errors.
pub struct Receiver<T: ZeroCopySend + std::fmt::Debug + 'static> {
    port: Subscriber<Svc, T, ()>,
    service: String,
}

impl<T: ZeroCopySend + std::fmt::Debug + Copy + 'static> Receiver<T> {
    /// Take every sample waiting, oldest first, handing a copy of each to `f`.
    pub fn drain(&self, mut f: impl FnMut(T)) -> Result<usize, TransportError> {
        let mut n = 0;
        loop {
            match self.port.receive() {
                Ok(Some(sample)) => {
                    f(*sample.payload());
                    n += 1;
                }
                Ok(None) => return Ok(n),
                Err(e) => {
                    return Err(TransportError::Io {
                        what: "receive",
                        service: self.service.clone(),
                        reason: format!("{e:?}"),
                    })
                }
            }
        }
    }
}

/// A notifier that knows its service's name, for errors.
pub struct Waker {
    factory: iceoryx2::service::port_factory::event::PortFactory<Svc>,
    port: std::cell::RefCell<Notifier<Svc>>,
    service: String,
}

impl Waker {
    /// Wake the listeners with `id`.
    ///
    /// A notifier created before its listener existed sometimes never connects to it (seen
    /// under load: the world woken only by its poll, ten ticks a second). When a notification
    /// reaches nobody while the service has a listener, the notifier is made anew and the
    /// notification sent again.
    pub fn wake(&self, id: EventId) -> Result<(), TransportError> {
        let io = |e: &dyn std::fmt::Debug| TransportError::Io {
            what: "notify",
            service: self.service.clone(),
            reason: format!("{e:?}"),
        };
        let reached = self
            .port
            .borrow()
            .notify_with_custom_event_id(id)
            .map_err(|e| io(&e))?;
        if reached == 0 && self.factory.dynamic_config().number_of_listeners() > 0 {
            let fresh = self
                .factory
                .notifier_builder()
                .create()
                .map_err(|e| io(&e))?;
            fresh.notify_with_custom_event_id(id).map_err(|e| io(&e))?;
            *self.port.borrow_mut() = fresh;
        }
        Ok(())
    }
}

/// The parent process as it was when this process started (recorded by
/// [`cli::init_tracing`], the first call of every binary's `main`): a launcher that dies during
/// our start-up is noticed too.
pub fn launcher_pid() -> u32 {
    *START_PARENT.get_or_init(std::os::unix::process::parent_id)
}

static START_PARENT: std::sync::OnceLock<u32> = std::sync::OnceLock::new();

/// How a wait ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitOutcome {
    /// The condition holds.
    Ready,
    /// The deadline passed first.
    TimedOut,
    /// SIGINT or SIGTERM: the process should end.
    Terminated,
    /// The parent process (the launcher) died: the process should end.
    Orphaned,
}

/// Waits on one listener through a WaitSet; see [`with_waiter`].
pub struct Waiter<'a> {
    waitset: &'a WaitSet<Svc>,
    guard: WaitSetGuard<'a, 'a, Svc>,
    listener: &'a Listener<Svc>,
    strategy: WaitStrategy,
    parent: u32,
    game_over: bool,
}

/// Run `f` with a [`Waiter`] on `listener`. The WaitSet lives for the whole call, so a
/// process's main loop runs inside it.
pub fn with_waiter<R>(
    listener: &Listener<Svc>,
    strategy: WaitStrategy,
    f: impl FnOnce(&mut Waiter<'_>) -> R,
) -> Result<R, TransportError> {
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<Svc>()
        .map_err(|e| service_err("waitset", e))?;
    let guard = waitset
        .attach_notification(listener)
        .map_err(|e| service_err("waitset", e))?;
    let mut waiter = Waiter {
        waitset: &waitset,
        guard,
        listener,
        strategy,
        parent: launcher_pid(),
        game_over: false,
    };
    Ok(f(&mut waiter))
}

impl Waiter<'_> {
    /// Whether a game-over event has arrived.
    pub fn game_over(&self) -> bool {
        self.game_over
    }

    fn drain_events(&mut self) {
        let mut over = false;
        let _ = self.listener.try_wait(|e| {
            if e.id == EVENT_GAME_OVER {
                over = true;
            }
        });
        self.game_over |= over;
    }

    /// Wait until `ready()` returns true, the deadline passes, a signal arrives or the parent
    /// dies. `ready` is called first, then after every wake-up; it should drain the process's
    /// subscribers and say whether what it waits for has come.
    pub fn wait_until(
        &mut self,
        deadline: Instant,
        ready: &mut dyn FnMut() -> Result<bool, TransportError>,
    ) -> Result<WaitOutcome, TransportError> {
        loop {
            if ready()? {
                return Ok(WaitOutcome::Ready);
            }
            if std::os::unix::process::parent_id() != self.parent {
                return Ok(WaitOutcome::Orphaned);
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(WaitOutcome::TimedOut);
            }
            if let WaitStrategy::SpinThenBlock(spin) = self.strategy {
                let until = (now + spin).min(deadline);
                let mut hit = false;
                while Instant::now() < until {
                    if ready()? {
                        hit = true;
                        break;
                    }
                    std::hint::spin_loop();
                }
                if hit {
                    self.drain_events();
                    return Ok(WaitOutcome::Ready);
                }
            }
            let timeout = (deadline - Instant::now().min(deadline)).min(POLL);
            let listener = self.listener;
            let guard = &self.guard;
            let mut over = false;
            let result = self.waitset.wait_and_process_once_with_timeout(
                |id| {
                    if id.has_event_from(guard) {
                        // Drain, or the WaitSet wakes again at once for the same events.
                        let _ = listener.try_wait(|e| {
                            if e.id == EVENT_GAME_OVER {
                                over = true;
                            }
                        });
                    }
                    CallbackProgression::Continue
                },
                timeout,
            );
            self.game_over |= over;
            match result {
                // An interrupted wait (EINTR: a debugger attaching, any signal) is not an end by
                // itself; SIGINT/SIGTERM are reported as a termination request on the next wait.
                Ok(iceoryx2::waitset::WaitSetRunResult::Interrupt) => {}
                Ok(iceoryx2::waitset::WaitSetRunResult::TerminationRequest) => {
                    return Ok(WaitOutcome::Terminated)
                }
                Ok(_) => {}
                Err(e) => {
                    return Err(TransportError::Io {
                        what: "wait",
                        service: "waitset".into(),
                        reason: format!("{e:?}"),
                    })
                }
            }
        }
    }
}

/// What a run does when a process misses its deadline (ARCHITECTURE.md, crash-only agents).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LossPolicy {
    /// Hold the clock until the missing process is back: the game is the fault-free one.
    #[default]
    Pause,
    /// Let the clock run on: a missing agent's robot stops, the team is told.
    Stall,
}

impl std::str::FromStr for LossPolicy {
    type Err = String;
    fn from_str(s: &str) -> Result<LossPolicy, String> {
        match s {
            "pause" => Ok(LossPolicy::Pause),
            "stall" => Ok(LossPolicy::Stall),
            other => Err(format!("loss policy must be pause or stall, got {other:?}")),
        }
    }
}

impl std::fmt::Display for LossPolicy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            LossPolicy::Pause => "pause",
            LossPolicy::Stall => "stall",
        })
    }
}
