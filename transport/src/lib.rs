//! pegsim-transport: the iceoryx2 wiring every pegsim process shares.
//!
//! - [`nodes`]: pegsim's iceoryx2 configuration of a [`Domain`] (the process's own from
//!   [`DOMAIN_ENV`], or one given), a node per run and role ([`open_node`]), and the scoped
//!   cleanup of what dead nodes leave behind;
//! - `services` and [`ports`]: every service of a run is opened with one set of settings
//!   (retrying a creation race), so that any process may create it and any other open it, in
//!   any order; [`publisher`], [`subscriber`], [`notifier`], [`listener`] and the sensor-frame
//!   ports on top;
//! - [`writers`]: a reader takes samples only from its service's own writers ([`Writers`]);
//! - [`wait`]: [`Waiter`] blocks on the process's one wake-up — its iceoryx2 listener through a
//!   WaitSet, or its [`doorbell`] (a futex in shared memory, the default: [`WakeKind`]) — with
//!   a deadline, a wait strategy and a parent watch; SIGINT/SIGTERM end the wait;
//! - [`policy`]: the run-wide choices (transport, wait strategy, loss policy);
//! - [`agent`] (the agents' side of the tick, written once over a transport's ports),
//!   [`ipc_agent`] (its iceoryx2 ports), [`uds`] (the same tick over Unix sockets),
//!   [`sensor`], [`clock`]; the process binaries' flags and main live in `pegsim-process`.
//!
//! Data always travels in publish-subscribe samples; events and doorbells only wake the
//! reader, who then looks at its subscribers. A lost or duplicate wake-up therefore never
//! loses or repeats data.

#![warn(missing_docs)]

pub mod agent;
pub mod clock;
pub mod doorbell;
mod error;
pub mod ipc_agent;
pub mod nodes;
pub mod policy;
pub mod ports;
pub mod sensor;
pub mod services;
pub mod uds;
pub mod wait;
pub mod writers;

use iceoryx2::prelude::*;

pub use error::{Cause, TransportError};
pub use nodes::{
    cleanup_abandoned_runs, cleanup_dead_nodes_where, cleanup_run_dead_nodes, config, node_name,
    node_names, open_node, remove_run_bells, run_of_node, service_names, Domain, ScratchDomain,
    DOMAIN_ENV,
};
pub use policy::{LossPolicy, TransportKind, WaitStrategy, WakeKind};
pub use ports::{
    ear, frame_publisher, frame_subscriber, listener, notifier, publisher, slow_wakes, subscriber,
    waker, EventWaker, FrameReceiver, FrameSender, Receiver, Sender, Waker,
};
pub use services::Limits;
pub use wait::{
    launcher_pid, with_bell_waiter, with_ear, with_waiter, Ear, WaitOutcome, WaitStats, Waiter,
    POLL, RESCUE,
};
pub use writers::Writers;

/// The iceoryx2 service flavour of pegsim: inter-process.
pub type Svc = ipc::Service;

/// A node of pegsim's service flavour.
pub type IpcNode = Node<Svc>;

/// Event id: "there is new data for you".
pub const EVENT_DATA: EventId = EventId::new(1);
/// Event id: "the game is over" (to the coordinator, which reads no observations).
pub const EVENT_GAME_OVER: EventId = EventId::new(2);
