//! Small types shared by several messages: poses, robot identities, phases, roles, outcomes.

use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// A robot's pose in the room frame: position in metres, heading in radians (counter-clockwise
/// from +x).
#[repr(C)]
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Default,
    ZeroCopySend,
    Serialize,
    Deserialize,
    zerocopy::IntoBytes,
    zerocopy::FromBytes,
    zerocopy::Immutable,
    zerocopy::KnownLayout,
)]
#[type_name("pegsim::Pose")]
pub struct Pose {
    /// x in metres.
    pub x: f64,
    /// y in metres.
    pub y: f64,
    /// Heading in radians, wrapped to (-π, π].
    pub heading: f64,
}

impl Pose {
    /// The position as a plain array.
    pub fn position(&self) -> [f64; 2] {
        [self.x, self.y]
    }
}

/// Which robot an agent drives. The numeric value is the robot index used everywhere.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum AgentId {
    /// The evader, robot index 0.
    Evader,
    /// Pursuer P1..P3 (the number is 1..=3), robot index 1..=3.
    Pursuer(u8),
}

impl AgentId {
    /// All four agents in robot-index order.
    pub const ALL: [AgentId; 4] = [
        AgentId::Evader,
        AgentId::Pursuer(1),
        AgentId::Pursuer(2),
        AgentId::Pursuer(3),
    ];

    /// Robot index: 0 for the evader, 1..=3 for the pursuers.
    pub fn index(self) -> usize {
        match self {
            AgentId::Evader => 0,
            AgentId::Pursuer(n) => n as usize,
        }
    }

    /// The agent with robot index `i`, if there is one.
    pub fn from_index(i: usize) -> Option<AgentId> {
        match i {
            0 => Some(AgentId::Evader),
            1..=3 => Some(AgentId::Pursuer(i as u8)),
            _ => None,
        }
    }

    /// Short name used in service names, CSV columns and logs: `evader`, `p1`, `p2`, `p3`.
    pub fn name(self) -> String {
        match self {
            AgentId::Evader => "evader".to_string(),
            AgentId::Pursuer(n) => format!("p{n}"),
        }
    }
}

/// Macro for the u8-coded enums that travel in messages.
macro_rules! wire_enum {
    ($(#[$meta:meta])* $name:ident { $($(#[$vmeta:meta])* $variant:ident = $value:expr => $text:expr),+ $(,)? }) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default, Serialize, Deserialize)]
        #[repr(u8)]
        pub enum $name {
            $($(#[$vmeta])* $variant = $value),+
        }

        impl $name {
            /// The wire code.
            pub fn code(self) -> u8 {
                self as u8
            }

            /// Decode a wire code; `None` for a code no variant has.
            pub fn from_code(code: u8) -> Option<Self> {
                match code {
                    $($value => Some($name::$variant),)+
                    _ => None,
                }
            }

            /// Lower-case name for reports.
            pub fn as_str(self) -> &'static str {
                match self {
                    $($name::$variant => $text),+
                }
            }
        }
    };
}

wire_enum! {
    /// Phase of the pursuers' strategy (paper Sec. 4).
    Phase {
        /// Looking for the evader (Algorithm 4.1).
        #[default]
        Sweep = 0 => "sweep",
        /// Evader detected: follower, guard, encloser (Algorithms 4.2, 4.3).
        Pursuit = 1 => "pursuit",
        /// Evader enclosed: closing in (Algorithm 4.4).
        Capture = 2 => "capture",
    }
}

wire_enum! {
    /// A pursuer's role in the pursuit and capture phases.
    Role {
        /// No role yet (sweep phase) or lost.
        #[default]
        None = 0 => "none",
        /// Moves parallel to the evader (Eq. 4).
        Follower = 1 => "follower",
        /// Keeps the gate out of the evader's reach.
        Guard = 2 => "guard",
        /// Heads the evader off and closes the triangle (Algorithm 4.3).
        Encloser = 3 => "encloser",
    }
}

wire_enum! {
    /// How a game ended, or that it has not.
    Outcome {
        /// Still playing.
        #[default]
        Running = 0 => "running",
        /// Some pursuer within 2r + ε of the evader (Eq. 1).
        Captured = 1 => "captured",
        /// The evader's centre crossed the gate outwards.
        Escaped = 2 => "escaped",
        /// Game time reached the scenario's timeout.
        Timeout = 3 => "timeout",
    }
}
