//! Messages from the world to an agent: its observation of tick k.
//!
//! An observation carries only what the agent's own sensors give (robots within D, range beams,
//! the part of the gate within D), its own pose and wheel speeds, the robot parameters it needs
//! to drive, and its memory block echoed from its previous command. Pursuers additionally get the
//! gate's position and edge directions, which the paper says they know a priori.
//!
//! Full information is granted only when the scenario's strategy says so (the world alone knows
//! the truth): omniscient pursuers get every robot whatever the range, and the room's polygon;
//! a gate-aware evader gets the gate knowledge pursuers have.

use iceoryx2::prelude::ZeroCopySend;

use crate::common::Pose;
use crate::{MEMORY_BYTES, N_BEAMS, N_ROBOTS};

/// Physical parameters every robot shares, and the control step.
#[repr(C)]
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Default,
    ZeroCopySend,
    serde::Serialize,
    serde::Deserialize,
    zerocopy::IntoBytes,
    zerocopy::FromBytes,
    zerocopy::Immutable,
    zerocopy::KnownLayout,
)]
#[type_name("pegsim::RobotParams")]
pub struct RobotParams {
    /// Body radius r in metres.
    pub radius: f64,
    /// Axle length L (distance between the wheels) in metres.
    pub axle: f64,
    /// Top rim speed of each wheel, Vmax, in m/s.
    pub max_speed: f64,
    /// Sensing range D in metres.
    pub sensing_range: f64,
    /// Control step in seconds.
    pub dt: f64,
    /// Capture tolerance ε of Eq. 1, in metres.
    pub capture_epsilon: f64,
}

/// Another robot inside the sensing range.
#[repr(C)]
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Default,
    ZeroCopySend,
    zerocopy::IntoBytes,
    zerocopy::FromBytes,
    zerocopy::Immutable,
    zerocopy::KnownLayout,
)]
#[type_name("pegsim::SeenRobot")]
pub struct SeenRobot {
    /// 1 when this slot holds a robot, 0 when it is empty.
    pub present: u8,
    /// Robot index of the seen robot (0 evader, 1..=3 pursuers).
    pub index: u8,
    /// Padding, always zero.
    pub reserved: [u8; 6],
    /// Its pose.
    pub pose: Pose,
}

/// What pursuers know of the gate a priori (paper Sec. 2).
#[repr(C)]
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Default,
    ZeroCopySend,
    zerocopy::IntoBytes,
    zerocopy::FromBytes,
    zerocopy::Immutable,
    zerocopy::KnownLayout,
)]
#[type_name("pegsim::GateKnowledge")]
pub struct GateKnowledge {
    /// 1 for pursuers; 0 for the evader, which does not know the gate.
    pub known: u8,
    /// Padding, always zero.
    pub reserved: [u8; 7],
    /// Gate end O1 (the boundary runs counter-clockwise from O1 to O2).
    pub o1: [f64; 2],
    /// Gate end O2.
    pub o2: [f64; 2],
    /// Direction in which the boundary leaves O1 away from the gate, from the axis O1→O2.
    pub theta1: f64,
    /// Direction in which the boundary leaves O2 away from the gate, from the axis O1→O2.
    pub theta2: f64,
}

/// Most room vertices an observation carries (the scenario refuses rooms with more).
pub const MAX_ROOM_VERTICES: usize = crate::truth::MAX_TRUTH_VERTICES;

/// The room, for strategies granted full information.
#[repr(C)]
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Default,
    ZeroCopySend,
    zerocopy::IntoBytes,
    zerocopy::FromBytes,
    zerocopy::Immutable,
    zerocopy::KnownLayout,
)]
#[type_name("pegsim::RoomKnowledge")]
pub struct RoomKnowledge {
    /// 1 when the room is given, 0 otherwise.
    pub known: u8,
    /// Number of vertices in `vertices` (the rest are zero).
    pub count: u8,
    /// Padding, always zero.
    pub reserved: [u8; 6],
    /// Vertices, counter-clockwise.
    pub vertices: [[f64; 2]; MAX_ROOM_VERTICES],
}

impl RoomKnowledge {
    /// The room of `vertices` (at most [`MAX_ROOM_VERTICES`] are kept).
    pub fn of(vertices: &[[f64; 2]]) -> RoomKnowledge {
        let mut room = RoomKnowledge {
            known: 1,
            count: vertices.len().min(MAX_ROOM_VERTICES) as u8,
            ..RoomKnowledge::default()
        };
        for (slot, v) in room.vertices.iter_mut().zip(vertices) {
            *slot = *v;
        }
        room
    }

    /// The given vertices (empty when not known).
    pub fn polygon(&self) -> &[[f64; 2]] {
        if self.known == 1 {
            &self.vertices[..(self.count as usize).min(MAX_ROOM_VERTICES)]
        } else {
            &[]
        }
    }
}

/// Observation of tick k for one agent.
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
#[type_name("pegsim::Observation")]
pub struct Observation {
    /// [`crate::PROTOCOL_VERSION`].
    pub version: u32,
    /// Robot index of the agent this observation is for.
    pub agent: u8,
    /// 1 when the game is over (the agent may exit), 0 while it runs.
    pub game_over: u8,
    /// Sweep variant the pursuers play ([`crate::scenario::SweepKind::code`]; 0 for the evader).
    pub variant: u8,
    /// Strategy the agent plays: [`crate::scenario::PursuerStrategy::code`] for pursuers,
    /// [`crate::scenario::EvaderStrategy::code`] for the evader.
    pub strategy: u8,
    /// Tick number k.
    pub tick: u64,
    /// Game time of tick k in seconds.
    pub time: f64,
    /// Per-game seed for the agent's own random choices.
    pub seed: u64,
    /// The robots' physical parameters.
    pub params: RobotParams,
    /// The agent's own pose.
    pub pose: Pose,
    /// The agent's own wheel speeds [left, right] in m/s, as applied over the last step.
    pub wheels: [f64; 2],
    /// Other robots within D; empty slots have `present == 0`.
    pub robots: [SeenRobot; N_ROBOTS - 1],
    /// Range to the boundary along beam i (angle heading + 2πi/N_BEAMS), or [`crate::NO_HIT`].
    pub beams: [f64; N_BEAMS],
    /// 1 when some part of the gate lies within D.
    pub gate_visible: u8,
    /// Padding, always zero.
    pub reserved2: [u8; 7],
    /// The part of the gate segment within D (valid when `gate_visible == 1`).
    pub gate_seen: [[f64; 2]; 2],
    /// A priori knowledge of the gate (pursuers, and a gate-aware evader).
    pub gate: GateKnowledge,
    /// The room's polygon (omniscient pursuers only; `known == 0` otherwise).
    pub room: RoomKnowledge,
    /// Memory block the agent returned in its command of tick k−1 (all zero at tick 0).
    pub memory: [u8; MEMORY_BYTES],
    /// Size of the synthetic sensor frame that goes with this observation (0: none). The frame
    /// travels beside the observation (its own service, or after it on a socket).
    pub sensor_bytes: u64,
    /// Benchmark stamp: the world's `CLOCK_MONOTONIC` (ns) right before it sent this
    /// observation. Set by the transport, never read by the game.
    pub sent_ns: u64,
}

impl Default for Observation {
    fn default() -> Self {
        Observation {
            version: crate::PROTOCOL_VERSION,
            agent: 0,
            game_over: 0,
            variant: 0,
            strategy: 0,
            tick: 0,
            time: 0.0,
            seed: 0,
            params: RobotParams::default(),
            pose: Pose::default(),
            wheels: [0.0; 2],
            robots: [SeenRobot::default(); N_ROBOTS - 1],
            beams: [crate::NO_HIT; N_BEAMS],
            gate_visible: 0,
            reserved2: [0; 7],
            gate_seen: [[0.0; 2]; 2],
            gate: GateKnowledge::default(),
            room: RoomKnowledge::default(),
            memory: [0; MEMORY_BYTES],
            sensor_bytes: 0,
            sent_ns: 0,
        }
    }
}

impl Observation {
    /// The robots in view, skipping empty slots.
    pub fn seen(&self) -> impl Iterator<Item = &SeenRobot> {
        self.robots.iter().filter(|r| r.present == 1)
    }

    /// The beam angle (room frame) of beam `i`.
    pub fn beam_angle(&self, i: usize) -> f64 {
        self.pose.heading + std::f64::consts::TAU * i as f64 / N_BEAMS as f64
    }
}
