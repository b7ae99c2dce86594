//! The gate frame: coordinates the pursuers share because they all know the gate a priori.
//!
//! Origin O1, `u` along the gate O1→O2, `n` the inward normal (the room lies to the left of
//! O1→O2, vertices being counter-clockwise).

use pegsim_geometry::{v2, Vec2};
use pegsim_interfaces::GateKnowledge;

/// The gate and its frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GateFrame {
    /// Gate end O1.
    pub o1: Vec2,
    /// Gate end O2.
    pub o2: Vec2,
    /// Unit vector O1 → O2.
    pub u: Vec2,
    /// Unit inward normal.
    pub n: Vec2,
    /// θ1: direction of the boundary leaving O1, from the u axis.
    pub theta1: f64,
    /// θ2: direction of the boundary leaving O2, from the u axis.
    pub theta2: f64,
    /// Angle of the u axis in the room frame.
    pub axis_angle: f64,
}

impl GateFrame {
    /// The frame of the gate a pursuer knows.
    pub fn new(gate: &GateKnowledge) -> GateFrame {
        let o1 = v2(gate.o1);
        let o2 = v2(gate.o2);
        let along = o2 - o1;
        let u = if along.norm() > 0.0 {
            along / along.norm()
        } else {
            Vec2::new(1.0, 0.0)
        };
        GateFrame {
            o1,
            o2,
            u,
            n: Vec2::new(-u.y, u.x),
            theta1: gate.theta1,
            theta2: gate.theta2,
            axis_angle: pegsim_math::atan2(u.y, u.x),
        }
    }

    /// Coordinates (along the gate, away from it) of a room point.
    pub fn coords(&self, p: Vec2) -> (f64, f64) {
        let d = p - self.o1;
        (d.dot(&self.u), d.dot(&self.n))
    }

    /// Gate ends moved `r` inwards along the gate: O' and O'' of the paper.
    pub fn inner_ends(&self, r: f64) -> (Vec2, Vec2) {
        (self.o1 + self.u * r, self.o2 - self.u * r)
    }
}
