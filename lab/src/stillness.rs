//! Where the evader stands still: a frame sink that finds the longest stretch of a game in
//! which the evader's centre stays within [`STILL_RADIUS`] of where the stretch began, and says
//! where it was (beside the gate, in a corner, at a wall, in the open) and in which phase.
//!
//! The issue behind it (#13): evaders that stopped dead after detection, and evaders stuck at
//! the gate's end for 36–40 s. The ablation study counts every game in which the evader stands
//! still for more than [`STILL_S`] before the end, and names each.

use pegsim_geometry::{closest_on_segment, v2, Vec2};
use pegsim_interfaces::scenario::Scenario;
use pegsim_interfaces::Phase;
use pegsim_world::recording::RecordingError;
use pegsim_world::service::FrameSink;
use pegsim_world::Frame;
use serde::Serialize;

/// A stretch counts as standing still while the evader stays within this distance (m) of
/// where the stretch began.
pub const STILL_RADIUS: f64 = 0.01;

/// Stretches longer than this (s) are reported.
pub const STILL_S: f64 = 2.0;

/// Where a still stretch happened.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Place {
    /// Against the gate's edge but beside the opening (the gate-end stall).
    BesideGate,
    /// Within reach of two walls.
    Corner,
    /// Against one wall.
    Wall,
    /// Away from every wall.
    Open,
}

impl Place {
    /// Name in tables.
    pub fn as_str(self) -> &'static str {
        match self {
            Place::BesideGate => "beside the gate",
            Place::Corner => "corner",
            Place::Wall => "wall",
            Place::Open => "open",
        }
    }
}

/// The longest still stretch of one game.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Still {
    /// Its length (s).
    pub seconds: f64,
    /// Game time at its start (s).
    pub from_s: f64,
    /// The evader's position.
    pub at: [f64; 2],
    /// Where that is.
    pub place: Place,
    /// The team's phase at its start ("sweep", "pursuit", "capture").
    pub phase: &'static str,
}

/// The frame sink (wants every frame).
#[derive(Debug, Clone)]
pub struct StillnessSink {
    vertices: Vec<Vec2>,
    gate: [Vec2; 2],
    reach: f64,
    anchor: Option<(Vec2, f64, u8)>,
    last_time: f64,
    best: Option<(f64, f64, Vec2, u8)>,
}

impl StillnessSink {
    /// A sink for a game of `scenario`.
    pub fn new(scenario: &Scenario) -> StillnessSink {
        StillnessSink {
            vertices: scenario.vertices.iter().map(|&p| v2(p)).collect(),
            gate: [v2(scenario.gate[0]), v2(scenario.gate[1])],
            // A body against a wall has its centre r from it; allow the wall margin besides.
            reach: scenario.params.radius + 0.06,
            anchor: None,
            last_time: 0.0,
            best: None,
        }
    }

    fn close(&mut self) {
        if let Some((at, from, phase)) = self.anchor {
            let seconds = self.last_time - from;
            if self.best.is_none_or(|b| seconds > b.0) {
                self.best = Some((seconds, from, at, phase));
            }
        }
    }

    /// The longest still stretch, if any lasted longer than [`STILL_S`].
    pub fn result(mut self) -> Option<Still> {
        self.close();
        let (seconds, from_s, at, phase) = self.best?;
        (seconds > STILL_S).then(|| Still {
            seconds,
            from_s,
            at: [at.x, at.y],
            place: self.place(at),
            phase: Phase::from_code(phase).map_or("?", |p| p.as_str()),
        })
    }

    fn place(&self, p: Vec2) -> Place {
        let n = self.vertices.len();
        let near = (0..n)
            .filter(|&i| {
                let (a, b) = (self.vertices[i], self.vertices[(i + 1) % n]);
                (closest_on_segment(p, a, b) - p).norm() < self.reach
            })
            .count();
        let [o1, o2] = self.gate;
        let to_gate = (closest_on_segment(p, o1, o2) - p).norm();
        if to_gate < 2.0 * self.reach {
            Place::BesideGate
        } else if near >= 2 {
            Place::Corner
        } else if near == 1 {
            Place::Wall
        } else {
            Place::Open
        }
    }
}

impl FrameSink for StillnessSink {
    fn frame(&mut self, frame: &Frame) -> Result<(), RecordingError> {
        let [x, y, _] = frame.poses[0];
        let here = Vec2::new(x, y);
        match self.anchor {
            Some((at, _, _)) if (here - at).norm() <= STILL_RADIUS => {}
            _ => {
                self.close();
                self.anchor = Some((here, frame.time, frame.phase));
            }
        }
        self.last_time = frame.time;
        Ok(())
    }
}
