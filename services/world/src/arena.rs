//! The room as the world knows it: the polygon, the gate, and which positions a robot may
//! occupy (its body at least r inside every wall, except that the evader may pass the gate).

use pegsim_geometry::{v2, Polygon, Vec2};
use pegsim_interfaces::scenario::Scenario;

/// Slack on the wall clearance, so that a robot placed exactly r from a wall is not refused by
/// rounding.
const CLEARANCE_SLACK: f64 = 1e-9;

/// The room and its gate.
#[derive(Debug, Clone)]
pub struct Arena {
    /// The room.
    pub room: Polygon,
    /// Gate end O1.
    pub o1: Vec2,
    /// Gate end O2.
    pub o2: Vec2,
    /// Index of the edge holding the gate.
    pub gate_edge: usize,
    /// Body radius r.
    pub radius: f64,
}

impl Arena {
    /// The arena of a validated scenario.
    pub fn new(scenario: &Scenario) -> Arena {
        Arena {
            room: Polygon::new(&scenario.vertices),
            o1: v2(scenario.gate[0]),
            o2: v2(scenario.gate[1]),
            gate_edge: scenario.gate_edge,
            radius: scenario.params.radius,
        }
    }

    /// Unit vector O1 → O2.
    pub fn gate_axis(&self) -> Vec2 {
        (self.o2 - self.o1).normalize()
    }

    /// Where along the gate (metres from O1) `p` projects.
    fn gate_coordinate(&self, p: Vec2) -> f64 {
        (p - self.o1).dot(&self.gate_axis())
    }

    /// Whether `p` lies in the gate's corridor: it projects onto the gate at least r from both
    /// ends, so a robot body of radius r fits through the opening there.
    pub fn in_gate_corridor(&self, p: Vec2) -> bool {
        let t = self.gate_coordinate(p);
        let len = (self.o2 - self.o1).norm();
        t >= self.radius && t <= len - self.radius
    }

    /// Whether a robot (the evader when `is_evader`) may stand at `p`.
    pub fn allowed(&self, p: Vec2, is_evader: bool) -> bool {
        (0..self.room.len()).all(|i| {
            self.room.edge_distance(i, p) >= self.radius - CLEARANCE_SLACK
                || (is_evader && i == self.gate_edge && self.in_gate_corridor(p))
        })
    }

    /// Whether `p` has left the room through the gate: beyond the gate's line, within its span.
    pub fn escaped(&self, p: Vec2) -> bool {
        let t = self.gate_coordinate(p);
        self.room.edge_distance(self.gate_edge, p) < 0.0
            && t >= 0.0
            && t <= (self.o2 - self.o1).norm()
    }

    /// The gate ends moved r inwards along the gate: O' and O'' of the sufficient condition.
    pub fn inner_gate_ends(&self) -> (Vec2, Vec2) {
        let axis = self.gate_axis();
        (self.o1 + axis * self.radius, self.o2 - axis * self.radius)
    }
}
