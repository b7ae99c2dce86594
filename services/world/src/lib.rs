//! pegsim-world: the world's pure core — physics, sensing, the referee, the recording.
//!
//! The world owns ground truth. Agents see it only through [`World::observe`]; the world moves
//! the robots from their wheel commands with exact differential-drive kinematics
//! ([`kinematics`]), stops them at walls, referees capture / escape / timeout, keeps the phase
//! and distance bookkeeping, and hands out one [`Frame`] per tick for the [`recording`].

#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod arena;
pub mod hash;
pub mod ipc;
pub mod kinematics;
pub mod latency;
pub mod limits;
pub mod lockstep;
pub mod recording;
pub mod sensing;
pub mod service;
pub mod summary;
pub mod uds;
pub mod world;
pub mod zenoh;

pub use summary::GameSummary;
pub use world::{agent_seed, pursuer_starts, Bookkeeping, Frame, ResumeError, World, WorldError};
