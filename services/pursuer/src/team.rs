//! The pursuers' shared view of the game, and how they agree on it through a channel with a
//! one-tick delay.
//!
//! Every team decision (phase, roles) is a [`TeamView`] stamped with an epoch and its proposer.
//! Each tick a pursuer adopts the best view it knows — its own or one in the team state — where
//! a higher epoch wins and, at equal epochs, the lower proposer. Decisions that every pursuer
//! takes at once (the capture phase, re-assignment after a loss) are computed from the team
//! state alone, which all of them read identically, so they agree without a round trip.

use pegsim_geometry::walls::{merge_line, WallLine};
use pegsim_geometry::{v2, Vec2};
use pegsim_interfaces::codec::decode_block;
use pegsim_interfaces::{Phase, Role, TeamState, N_PURSUERS};
use serde::{Deserialize, Serialize};

use crate::estimate::{Sighting, Track};
use crate::frame::GateFrame;
use crate::sweep::ZigZagShared;

/// Most wall lines a pursuer keeps and shares.
pub const MAX_WALLS: usize = 10;

/// Highest triangle vertex a pursuer can hold or head for (Algorithm 4.3 has two; 0 is none).
/// A decoded memory block or team payload naming a higher one is damaged and is refused, not
/// used as an index.
pub const MAX_VERTEX: u8 = 2;

/// Sub-stage of the encloser and the guard (Algorithm 4.3 and the guard's last vertex).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum Stage {
    /// Guard: hold the point S in front of the gate.
    #[default]
    Hold,
    /// Head for a point ahead of the evader that this pursuer reaches first.
    Intercept,
    /// Head for the triangle vertex.
    Vertex,
    /// At the vertex: move with the evader.
    Track,
}

/// The team's decision: phase and roles.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TeamView {
    /// Team phase.
    pub phase: Phase,
    /// roles[i] is pursuer i+1's role.
    pub roles: [Role; N_PURSUERS],
    /// Incremented by every new decision.
    pub epoch: u32,
    /// Pursuer (1..=3) that proposed this view; 0 for the initial one.
    pub proposer: u8,
    /// Tick of the first detection (valid once the phase is not Sweep).
    pub detection_tick: u64,
}

impl Default for TeamView {
    fn default() -> Self {
        TeamView {
            phase: Phase::Sweep,
            roles: [Role::None; N_PURSUERS],
            epoch: 0,
            proposer: 0,
            detection_tick: 0,
        }
    }
}

impl TeamView {
    /// Whether `self` should replace `other`.
    pub fn beats(&self, other: &TeamView) -> bool {
        self.epoch > other.epoch
            || (self.epoch == other.epoch && self.proposer != 0 && self.proposer < other.proposer)
    }

    /// The pursuer (1..=3) holding `role`.
    pub fn holder(&self, role: Role) -> Option<u8> {
        self.roles
            .iter()
            .position(|&r| r == role)
            .map(|i| i as u8 + 1)
    }
}

/// What a pursuer tells its teammates each tick (the team message's payload).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TeamPayload {
    /// The sender's current view.
    pub view: TeamView,
    /// The evader as the sender saw it this tick, if it did.
    pub sighting: Option<Sighting>,
    /// The sender's latest knowledge of the evader (possibly older).
    pub latest: Option<Sighting>,
    /// Wall lines the sender knows.
    pub walls: Vec<WallLine>,
    /// The sender's sub-stage.
    pub stage: Stage,
    /// The triangle vertex the sender holds or heads for (1 or 2; 0 none).
    pub vertex: u8,
    /// Zig-zag sweep state (paper sweep).
    pub zigzag: ZigZagShared,
}

/// A teammate as the team state of the previous tick shows it.
#[derive(Debug, Clone, PartialEq)]
pub struct Mate {
    /// Pursuer number 1..=3.
    pub id: u8,
    /// Its position at the previous tick.
    pub position: Vec2,
    /// Its heading.
    pub heading: f64,
    /// What it said.
    pub payload: TeamPayload,
}

/// The team state decoded: live teammates (and the sender itself, if present), who is alive.
#[derive(Debug, Clone, Default)]
pub struct Team {
    /// Pursuers whose message of the previous tick arrived, by number, in order.
    pub mates: Vec<Mate>,
    /// alive[i]: pursuer i+1 is live, as the coordinator says.
    pub alive: [bool; N_PURSUERS],
    /// Whether any team state has arrived yet.
    pub valid: bool,
}

impl Team {
    /// Decode a team state; undecodable payloads are skipped (and logged).
    pub fn decode(state: &TeamState) -> Team {
        let mut team = Team {
            mates: Vec::new(),
            alive: state.alive.map(|a| a == 1),
            valid: state.valid == 1,
        };
        if !team.valid {
            team.alive = [true; N_PURSUERS];
            return team;
        }
        for msg in &state.messages {
            if msg.from == 0 || msg.from as usize > N_PURSUERS {
                continue;
            }
            match decode_block::<TeamPayload>(&msg.payload) {
                Ok(Some(payload)) if payload.vertex > MAX_VERTEX => tracing::warn!(
                    from = msg.from,
                    vertex = payload.vertex,
                    "team payload names a triangle vertex that does not exist; skipped"
                ),
                Ok(Some(payload)) => team.mates.push(Mate {
                    id: msg.from,
                    position: v2(msg.pose.position()),
                    heading: msg.pose.heading,
                    payload,
                }),
                Ok(None) => {}
                Err(e) => {
                    tracing::warn!(from = msg.from, error = %e, "undecodable team payload skipped")
                }
            }
        }
        team
    }

    /// Teammate `id`, if its message arrived.
    pub fn mate(&self, id: u8) -> Option<&Mate> {
        self.mates.iter().find(|m| m.id == id)
    }

    /// Live pursuer numbers, ascending.
    pub fn live(&self) -> Vec<u8> {
        (1..=N_PURSUERS as u8)
            .filter(|&i| self.alive[i as usize - 1])
            .collect()
    }

    /// The best view in the team state.
    pub fn best_view(&self) -> Option<TeamView> {
        let mut best: Option<TeamView> = None;
        for m in &self.mates {
            if best.is_none_or(|b| m.payload.view.beats(&b)) {
                best = Some(m.payload.view);
            }
        }
        best
    }

    /// Wall lines every teammate reported, merged in sender order: the same set for everyone
    /// who reads this team state.
    pub fn shared_walls(&self) -> Vec<WallLine> {
        let mut walls = Vec::new();
        for m in &self.mates {
            for w in &m.payload.walls {
                merge_line(&mut walls, *w, usize::MAX);
            }
        }
        walls
    }

    /// A track of the evader built from the team state alone.
    pub fn shared_track(&self) -> Track {
        let mut track = Track::default();
        let mut sightings: Vec<Sighting> = self
            .mates
            .iter()
            .flat_map(|m| [m.payload.latest, m.payload.sighting])
            .flatten()
            .collect();
        sightings.sort_by_key(|s| s.tick);
        for s in sightings {
            track.add(s);
        }
        track
    }
}

/// Roles at detection by `detector`: it follows; of the others, the one nearer both inner gate
/// ends (smaller `max(d(O',Pj), d(O'',Pj))`) guards; the last encloses (paper Sec. 4.2).
/// `positions[i]` is pursuer i+1's position, `None` if unknown or lost.
pub fn detection_roles(
    detector: u8,
    positions: &[Option<Vec2>; N_PURSUERS],
    gate: &GateFrame,
    radius: f64,
) -> [Role; N_PURSUERS] {
    let (a, b) = gate.inner_ends(radius);
    let mut roles = [Role::None; N_PURSUERS];
    roles[detector as usize - 1] = Role::Follower;
    let mut others: Vec<(f64, u8)> = (1..=N_PURSUERS as u8)
        .filter(|&j| j != detector)
        .filter_map(|j| positions[j as usize - 1].map(|p| ((a - p).norm().max((b - p).norm()), j)))
        .collect();
    others.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
    if let Some(&(_, guard)) = others.first() {
        roles[guard as usize - 1] = Role::Guard;
    }
    if let Some(&(_, encloser)) = others.get(1) {
        roles[encloser as usize - 1] = Role::Encloser;
    }
    roles
}

/// Roles among the live pursuers after a loss (STRATEGY.md section 6): with two, the follower
/// (or, if it was lost, the one nearer the evader) follows and the other guards; with one, it
/// guards.
pub fn degraded_roles(
    previous: &[Role; N_PURSUERS],
    live: &[u8],
    positions: &[Option<Vec2>; N_PURSUERS],
    evader: Option<Vec2>,
) -> [Role; N_PURSUERS] {
    let mut roles = [Role::None; N_PURSUERS];
    match live {
        [only] => roles[*only as usize - 1] = Role::Guard,
        [a, b] => {
            let follower = if previous[*a as usize - 1] == Role::Follower {
                *a
            } else if previous[*b as usize - 1] == Role::Follower {
                *b
            } else {
                let d = |id: u8| match (positions[id as usize - 1], evader) {
                    (Some(p), Some(e)) => (p - e).norm(),
                    _ => f64::INFINITY,
                };
                if d(*b) < d(*a) {
                    *b
                } else {
                    *a
                }
            };
            for &id in live {
                roles[id as usize - 1] = if id == follower {
                    Role::Follower
                } else {
                    Role::Guard
                };
            }
        }
        _ => return *previous,
    }
    roles
}

/// Merge wall lines into a bounded list.
pub fn merge_walls(into: &mut Vec<WallLine>, new: &[WallLine]) {
    for w in new {
        merge_line(into, *w, MAX_WALLS);
    }
}
