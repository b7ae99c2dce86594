//! pegsim-zenoh: the foundation of pegsim's Zenoh transport, for runs whose processes live on
//! several hosts (issue #11).
//!
//! - [`session`]: the `--zenoh-listen`, `--zenoh-connect` and `--zenoh-config` flags (a clap
//!   `Args` struct the process binaries flatten) and the session they open; multicast scouting
//!   is off unless a config file turns it on.
//! - [`keys`]: the key expressions of a run, the iceoryx2 service names of
//!   `pegsim_interfaces::names` (`pegsim/<run-id>/truth`, `…/obs/<agent>`, …), each bound to its
//!   message type.
//! - [`wire`]: the payload is the message's own bytes as docs/layouts.md tables them; a receiver
//!   refuses a payload of another size or protocol version with [`wire::RefusedMessage`].
//! - [`pubsub`]: typed publishers and subscribers with a blocking receive and a deadline.
//! - [`mailbox`]: one channel per process that its subscribers' callbacks feed, and the
//!   blocking wait with a deadline on it (the wait-up of the Zenoh ports);
//! - [`runtime`]: Zenoh's threads: its own layout (why not fewer: a lost host), and a bad
//!   `ZENOH_RUNTIME` refused with an error instead of Zenoh's panic.
//! - [`liveliness`]: one liveliness token per process (`pegsim/<run-id>/alive/<role>`) and a
//!   watcher that reports roles appearing and disappearing.
//!
//! Everything uses Zenoh's blocking API (`zenoh::Wait`): Zenoh runs its own runtime threads, and
//! pegsim's loops stay synchronous like the iceoryx2 and uds transports. docs/zenoh.md is the
//! page for users.

pub mod error;
pub mod keys;
pub mod liveliness;
pub mod mailbox;
pub mod pubsub;
pub mod runtime;
pub mod session;
pub mod wire;

pub use error::ZenohError;
pub use keys::Topic;
pub use liveliness::{AliveToken, AliveWatcher, Presence, PresenceChange};
pub use mailbox::{
    subscribe_attached, subscribe_into, subscribe_messages, subscribe_samples, watch_into,
    CallbackSubscriber, MailSender, MailStats, MailWait, Mailbox, Step, Wake, SIGNAL_CHECK,
};
pub use pubsub::{Publisher, Subscriber};
pub use session::ZenohArgs;
pub use wire::{decode_frame, Attachment, FrameOnWire, Message, Pair, RefusedMessage};
/// A received sample (its payload read later: a sensor frame).
pub use zenoh::sample::Sample;
/// The Zenoh session type, for the processes that hold one.
pub use zenoh::Session;
