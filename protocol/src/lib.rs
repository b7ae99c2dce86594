//! pegsim-protocol: every rule of the lockstep, written once, without I/O.
//!
//! The world's lockstep ([`world::WorldMachine`]), the coordinator's relay
//! ([`relay::RelayMachine`]) and an agent's loop ([`agent::AgentMachine`]) are state machines.
//! Each is told what arrived (a message from a role, a peer that vanished) and asked what to do
//! next with the time as an argument ([`Nanos`]); it answers with an action: send this, wait
//! until then, the tick is whole, the run ends. Nothing here reads a clock, blocks, or touches
//! a transport, so the same code runs in a process over iceoryx2, Unix sockets or Zenoh, in one
//! process over memory (`pegsim sim`, batches) and under the deterministic simulator
//! (`pegsim dst`), which crashes every role between any two of its actions.
//!
//! docs/protocol.md states the rules in prose; each machine's module doc says which of them it
//! holds.

#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod agent;
pub mod relay;
pub mod world;

use pegsim_interfaces::AgentId;

/// A reading of a monotonic clock, in nanoseconds: `CLOCK_MONOTONIC` in a process, virtual
/// time in the simulator. The machines only compare and add them.
pub type Nanos = u64;

/// Nanoseconds in a millisecond.
pub const MS: Nanos = 1_000_000;

/// How often a process repeats its hello until it is answered (agents to the world, the
/// coordinator to the pursuers), and how long a relay waits without progress before saying
/// hello again.
pub const HELLO_EVERY: Nanos = 50 * MS;

/// What a run does when a process misses its deadline (docs/architecture.md, crash-only
/// agents).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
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

/// The slot of the coordinator among the world's peers: robots are slots 0..N_ROBOTS (their
/// index), the coordinator the one after.
pub const COORDINATOR_SLOT: usize = pegsim_interfaces::N_ROBOTS;

/// The name of slot `i`: a robot by index, else the coordinator.
pub fn who(i: usize) -> String {
    AgentId::from_index(i).map_or_else(|| "coordinator".to_string(), |a| a.name())
}
