//! pegsim-interfaces: the one crate every pegsim process shares.
//!
//! It holds data only: the fixed-size message types of the lockstep tick (named by the direction
//! they travel), the service names, the scenario schema with its validation, and the one
//! `encode`/`decode` pair through which everything serialised passes. Geometry crosses the wire
//! as plain `[f64; 2]` arrays; each process turns them into nalgebra types at its edge.
//!
//! Robot indices are fixed across the whole project: index 0 is the evader, 1..=3 the pursuers
//! P1..P3 (see [`AgentId`]).

#![warn(missing_docs)]

pub mod agent_to_world;
pub mod codec;
pub mod common;
pub mod names;
pub mod scenario;
pub mod team;
pub mod truth;
pub mod world_to_agent;

pub use agent_to_world::WheelCommand;
pub use common::{AgentId, Outcome, Phase, Pose, Role};
pub use team::{TeamMessage, TeamState};
pub use truth::GroundTruth;
pub use world_to_agent::{GateKnowledge, Observation, RobotParams, RoomKnowledge, SeenRobot};

/// Version of the wire protocol; every message carries it and a receiver refuses a mismatch.
/// (2: benchmark stamps and the sensor frame size in the messages; 3: the strategy code and
/// the room's polygon for full-information strategies in the observation.)
pub const PROTOCOL_VERSION: u32 = 3;
/// Number of pursuers in the game (the paper's three).
pub const N_PURSUERS: usize = 3;
/// Number of robots: the evader and the pursuers.
pub const N_ROBOTS: usize = N_PURSUERS + 1;
/// Number of range beams in each robot's ring; beam 0 points along the heading.
pub const N_BEAMS: usize = 16;
/// Size of an agent's memory block, echoed by the world from command k into observation k+1.
pub const MEMORY_BYTES: usize = 1024;
/// Size of the opaque, pursuer-defined part of a team message.
pub const TEAM_PAYLOAD_BYTES: usize = 768;
/// The tick a process puts in the message it repeats at start-up to say "I am here" (an agent's
/// command, the coordinator's team state); the world starts tick 0 once everyone has said it.
pub const HELLO_TICK: u64 = u64::MAX;
/// A beam that hit nothing within the sensing range reports this value.
pub const NO_HIT: f64 = -1.0;
