//! The run-wide choices every process is started with: which transport, how to wait, what to
//! do when a process misses its deadline. Each parses from and prints as its flag value.

use std::time::Duration;

/// How the processes of a run talk to each other.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TransportKind {
    /// iceoryx2 shared memory, publish-subscribe plus events (the main transport).
    #[default]
    Iceoryx2,
    /// Unix domain stream sockets carrying the same messages ([`crate::uds`]): the baseline of
    /// the game benchmark, without fault tolerance.
    Uds,
    /// Zenoh publishers and subscribers over TCP (`pegsim-zenoh`, docs/zenoh.md): the same
    /// messages and lockstep across hosts, fault tolerant like iceoryx2.
    Zenoh,
}

impl std::str::FromStr for TransportKind {
    type Err = String;
    fn from_str(s: &str) -> Result<TransportKind, String> {
        match s {
            "iceoryx2" => Ok(TransportKind::Iceoryx2),
            "uds" => Ok(TransportKind::Uds),
            "zenoh" => Ok(TransportKind::Zenoh),
            other => Err(format!(
                "transport must be iceoryx2, uds or zenoh, got {other:?}"
            )),
        }
    }
}

impl std::fmt::Display for TransportKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            TransportKind::Iceoryx2 => "iceoryx2",
            TransportKind::Uds => "uds",
            TransportKind::Zenoh => "zenoh",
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

/// How the processes of an iceoryx2 run wake each other (the data is in publish-subscribe
/// samples either way; a wake-up only says "look").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WakeKind {
    /// pegsim's doorbell: a futex on a word in shared memory per role ([`crate::doorbell`]).
    /// Rust processes only.
    #[default]
    Bell,
    /// iceoryx2's event services (`pegsim/<run>/wake/<role>`): what a client in another
    /// language (the Python `pegsim-agent`) uses; `pegsim run` chooses it for a run with a
    /// user's own `--agent`.
    Event,
}

impl std::str::FromStr for WakeKind {
    type Err = String;
    fn from_str(s: &str) -> Result<WakeKind, String> {
        match s {
            "bell" => Ok(WakeKind::Bell),
            "event" => Ok(WakeKind::Event),
            other => Err(format!("wake must be bell or event, got {other:?}")),
        }
    }
}

impl std::fmt::Display for WakeKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            WakeKind::Bell => "bell",
            WakeKind::Event => "event",
        })
    }
}

/// What a run does when a process misses its deadline: the protocol's.
pub use pegsim_protocol::LossPolicy;
