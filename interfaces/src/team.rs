//! The pursuers' team channel through the coordinator: up (pursuer → coordinator) and down
//! (coordinator → pursuers). A message sent at tick k is read at tick k+1.

use iceoryx2::prelude::ZeroCopySend;

use crate::common::Pose;
use crate::{N_PURSUERS, TEAM_PAYLOAD_BYTES};

/// One pursuer's team message of tick k.
#[repr(C)]
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    ZeroCopySend,
    zerocopy::IntoBytes,
    zerocopy::FromBytes,
    zerocopy::Immutable,
    zerocopy::KnownLayout,
)]
#[type_name("pegsim::TeamMessage")]
pub struct TeamMessage {
    /// [`crate::PROTOCOL_VERSION`].
    pub version: u32,
    /// Sender's pursuer number 1..=3; 0 marks an empty slot.
    pub from: u8,
    /// Padding, always zero.
    pub reserved: [u8; 3],
    /// The tick the message was written at.
    pub tick: u64,
    /// The sender's pose at that tick.
    pub pose: Pose,
    /// Strategy data of the pursuers' own (phase, roles, sightings, wall lines), encoded by the
    /// pursuer crate through [`crate::codec`], length-prefixed.
    pub payload: [u8; TEAM_PAYLOAD_BYTES],
    /// Benchmark stamp: the sender's `CLOCK_MONOTONIC` (ns) right before sending. Set by the
    /// transport, never read by the game.
    pub sent_ns: u64,
}

impl Default for TeamMessage {
    fn default() -> Self {
        TeamMessage {
            version: crate::PROTOCOL_VERSION,
            from: 0,
            reserved: [0; 3],
            tick: 0,
            pose: Pose::default(),
            payload: [0; TEAM_PAYLOAD_BYTES],
            sent_ns: 0,
        }
    }
}

/// Team state of tick k: every live pursuer's message of tick k, relayed to all.
#[repr(C)]
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    ZeroCopySend,
    zerocopy::IntoBytes,
    zerocopy::FromBytes,
    zerocopy::Immutable,
    zerocopy::KnownLayout,
)]
#[type_name("pegsim::TeamState")]
pub struct TeamState {
    /// [`crate::PROTOCOL_VERSION`].
    pub version: u32,
    /// alive[i] is 1 when pursuer i+1 is live.
    pub alive: [u8; N_PURSUERS],
    /// 1 when this state carries messages (0 before the first tick: nothing to relay yet).
    pub valid: u8,
    /// The tick whose messages this relays.
    pub tick: u64,
    /// messages[i] is pursuer i+1's message (`from == 0` when it sent none).
    pub messages: [TeamMessage; N_PURSUERS],
    /// Benchmark stamps, `CLOCK_MONOTONIC` ns, set by the coordinator's transport and never
    /// read by the game: when the coordinator had every message of the tick,
    pub gathered_ns: u64,
    /// and right before it sent this state.
    pub sent_ns: u64,
    /// The coordinator process's CPU time (ns) when it sent this.
    pub cpu_ns: u64,
}

impl Default for TeamState {
    fn default() -> Self {
        TeamState {
            version: crate::PROTOCOL_VERSION,
            alive: [1; N_PURSUERS],
            valid: 0,
            tick: 0,
            messages: [TeamMessage::default(); N_PURSUERS],
            gathered_ns: 0,
            sent_ns: 0,
            cpu_ns: 0,
        }
    }
}
