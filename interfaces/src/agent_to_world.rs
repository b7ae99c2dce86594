//! Messages from an agent to the world: its wheel command of tick k.

use iceoryx2::prelude::ZeroCopySend;

use crate::common::{Phase, Role};
use crate::MEMORY_BYTES;

/// Wheel command of tick k, with the agent's memory block (crash-only agents: the world echoes
/// the block in the next observation and records it).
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
#[type_name("pegsim::WheelCommand")]
pub struct WheelCommand {
    /// [`crate::PROTOCOL_VERSION`].
    pub version: u32,
    /// Robot index of the sender.
    pub agent: u8,
    /// The phase the agent believes the team is in ([`Phase::code`]); the world's bookkeeping.
    pub phase: u8,
    /// The agent's role ([`Role::code`]).
    pub role: u8,
    /// The transport's accounting of the agent's wait for this tick, never read by the game
    /// (`pegsim_transport::agent`: bit 0 moved on by a poll, 1 a lost wake-up, 2 a slow
    /// notify, 3-5 wake-ups in vain); zero from an agent that keeps none.
    pub reserved: u8,
    /// The tick this command answers.
    pub tick: u64,
    /// Left wheel rim speed in m/s (the world clamps it to ±Vmax; NaN counts as 0).
    pub left: f64,
    /// Right wheel rim speed in m/s.
    pub right: f64,
    /// The agent's memory, echoed back in observation k+1.
    pub memory: [u8; MEMORY_BYTES],
    /// Checksum of the sensor frame of tick k as the agent read it (0 without a frame); the
    /// world checks it, which proves the frame was read whole.
    pub sensor_sum: u64,
    /// Benchmark stamps, `CLOCK_MONOTONIC` ns, set by the transport and never read by the game:
    /// when the agent took observation k in,
    pub obs_received_ns: u64,
    /// when it had read the sensor frame (= `obs_received_ns` without one),
    pub sensor_done_ns: u64,
    /// and right before it sent this command.
    pub sent_ns: u64,
    /// The agent process's CPU time (ns, `CLOCK_PROCESS_CPUTIME_ID`) when it sent this.
    pub cpu_ns: u64,
}

impl Default for WheelCommand {
    fn default() -> Self {
        WheelCommand {
            version: crate::PROTOCOL_VERSION,
            agent: 0,
            phase: Phase::Sweep.code(),
            role: Role::None.code(),
            reserved: 0,
            tick: 0,
            left: 0.0,
            right: 0.0,
            memory: [0; MEMORY_BYTES],
            sensor_sum: 0,
            obs_received_ns: 0,
            sensor_done_ns: 0,
            sent_ns: 0,
            cpu_ns: 0,
        }
    }
}
