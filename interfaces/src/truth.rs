//! Ground truth of tick k, published by the world for monitors (never read by agents).

use iceoryx2::prelude::ZeroCopySend;

use crate::common::Pose;
use crate::{N_PURSUERS, N_ROBOTS};

/// The world's state at tick k.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("pegsim::GroundTruth")]
pub struct GroundTruth {
    /// [`crate::PROTOCOL_VERSION`].
    pub version: u32,
    /// Team phase as bookkept by the world ([`crate::Phase::code`]).
    pub phase: u8,
    /// [`crate::Outcome::code`].
    pub outcome: u8,
    /// Each pursuer's reported role ([`crate::Role::code`]).
    pub roles: [u8; N_PURSUERS],
    /// Padding, always zero.
    pub reserved: u8,
    /// Tick number k.
    pub tick: u64,
    /// Game time in seconds.
    pub time: f64,
    /// Poses by robot index.
    pub poses: [Pose; N_ROBOTS],
    /// Wheel speeds [left, right] applied from this tick to the next, by robot index.
    pub wheels: [[f64; 2]; N_ROBOTS],
    /// Distance travelled by each robot since the first detection, in metres.
    pub distances: [f64; N_ROBOTS],
    /// Number of room vertices in `room` (monitors draw the room from it).
    pub room_vertices: u8,
    /// Padding, always zero.
    pub reserved2: [u8; 7],
    /// The room's vertices (the first `room_vertices`; a room with more is cut short).
    pub room: [[f64; 2]; MAX_TRUTH_VERTICES],
    /// The gate's ends.
    pub gate: [[f64; 2]; 2],
}

/// Most room vertices ground truth carries.
pub const MAX_TRUTH_VERTICES: usize = 32;
