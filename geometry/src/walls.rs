//! Wall lines an agent infers from its own range beams.
//!
//! The room is convex, so every beam hit lies on a wall line. Three consecutive beams whose hits
//! are collinear pin one wall line down; a line through hits on two different walls would cut
//! the room, so a pair alone is never trusted. Agents keep the lines they have seen in their
//! memory block and share them through the coordinator; with them they tell whether a point lies
//! outside the room, and drop the part of a wanted velocity that points into a near wall
//! (STRATEGY.md section 4.4, rules 2–4).

use pegsim_interfaces::{Observation, NO_HIT, N_BEAMS};
use serde::{Deserialize, Serialize};

use crate::{v2, Vec2};

/// A wall line: the room lies where `normal · p >= offset` (normal is unit, pointing inward).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WallLine {
    /// Unit normal pointing into the room.
    pub normal: [f64; 2],
    /// Offset: `normal · p` on the line.
    pub offset: f64,
}

impl WallLine {
    /// Signed distance of `p` from the line (positive on the room's side).
    pub fn distance(&self, p: Vec2) -> f64 {
        v2(self.normal).dot(&p) - self.offset
    }

    /// The line through `a` and `b`, with the normal on `inside`'s side.
    pub fn through(a: Vec2, b: Vec2, inside: Vec2) -> Option<WallLine> {
        let e = b - a;
        let length = e.norm();
        if length < 1e-9 {
            return None;
        }
        let mut n = Vec2::new(-e.y, e.x) / length;
        if n.dot(&(inside - a)) < 0.0 {
            n = -n;
        }
        Some(WallLine {
            normal: [n.x, n.y],
            offset: n.dot(&a),
        })
    }

    fn same_as(&self, other: &WallLine) -> bool {
        // Cheap tests first (every tick compares every shared line with every known one): the
        // computed norm of a difference is never below its largest component, so a component
        // of at least 1e-3 already decides `norm < 1e-3` the way the norm itself would.
        let d = v2(self.normal) - v2(other.normal);
        (self.offset - other.offset).abs() < 1e-3
            && d.x.abs() < 1e-3
            && d.y.abs() < 1e-3
            && d.norm() < 1e-3
    }
}

/// The hit points of the beams that hit something, by beam index.
pub fn beam_hits(obs: &Observation) -> [Option<Vec2>; N_BEAMS] {
    let origin = v2(obs.pose.position());
    let dirs = crate::beam_directions(obs.pose.heading);
    let mut hits = [None; N_BEAMS];
    for (i, &range) in obs.beams.iter().enumerate() {
        if range != NO_HIT && range.is_finite() && range >= 0.0 {
            hits[i] = Some(origin + dirs[i] * range);
        }
    }
    hits
}

/// Wall lines pinned down by three consecutive collinear hits in this observation.
pub fn lines_from_beams(obs: &Observation) -> Vec<WallLine> {
    let hits = beam_hits(obs);
    let origin = v2(obs.pose.position());
    let mut lines: Vec<WallLine> = Vec::new();
    for i in 0..N_BEAMS {
        let (Some(a), Some(m), Some(b)) =
            (hits[i], hits[(i + 1) % N_BEAMS], hits[(i + 2) % N_BEAMS])
        else {
            continue;
        };
        let Some(line) = WallLine::through(a, b, origin) else {
            continue;
        };
        if line.distance(m).abs() < 1e-6 * (1.0 + obs.params.sensing_range) {
            merge_line(&mut lines, line, usize::MAX);
        }
    }
    lines
}

/// Add `line` to `known` unless it is already there; keep at most `max` lines (oldest dropped).
pub fn merge_line(known: &mut Vec<WallLine>, line: WallLine, max: usize) {
    if known.iter().any(|k| k.same_as(&line)) {
        return;
    }
    if known.len() >= max {
        known.remove(0);
    }
    known.push(line);
}

/// Whether `p` lies outside the room by more than `margin`, as far as `known` tells.
pub fn outside(known: &[WallLine], p: Vec2, margin: f64) -> bool {
    known.iter().any(|l| l.distance(p) < -margin)
}

/// Smallest distance of `p` to any known line (infinity when none is known).
pub fn clearance(known: &[WallLine], p: Vec2) -> f64 {
    known
        .iter()
        .map(|l| l.distance(p))
        .fold(f64::INFINITY, f64::min)
}

/// Drop the part of `wanted` that points into a wall nearer than `margin` (rule 4).
pub fn bound_velocity(wanted: Vec2, position: Vec2, walls: &[WallLine], margin: f64) -> Vec2 {
    let mut v = wanted;
    for _ in 0..2 {
        for wall in walls {
            if wall.distance(position) < margin {
                let n = v2(wall.normal);
                let into = v.dot(&n);
                if into < 0.0 {
                    v -= n * into;
                }
            }
        }
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use pegsim_interfaces::Pose;

    fn obs_at(x: f64, y: f64, heading: f64, beams: [f64; N_BEAMS]) -> Observation {
        let mut obs = Observation {
            beams,
            ..Observation::default()
        };
        obs.pose = Pose { x, y, heading };
        obs.params.sensing_range = 1.0;
        obs
    }

    #[test]
    fn a_wall_below_is_found_from_three_beams() {
        // Robot at (1, 0.5) facing +x; the wall y = 0 is hit by the beams pointing down.
        let mut beams = [NO_HIT; N_BEAMS];
        for (i, b) in beams.iter_mut().enumerate() {
            let a = std::f64::consts::TAU * i as f64 / N_BEAMS as f64;
            if pegsim_math::sin(a) < -0.5 {
                *b = 0.5 / -pegsim_math::sin(a);
            }
        }
        let lines = lines_from_beams(&obs_at(1.0, 0.5, 0.0, beams));
        assert_eq!(lines.len(), 1);
        let l = lines[0];
        assert!((l.normal[1] - 1.0).abs() < 1e-9 && l.offset.abs() < 1e-9);
        assert!(outside(&lines, Vec2::new(3.0, -0.2), 0.1));
        assert!(!outside(&lines, Vec2::new(3.0, 0.2), 0.1));
    }

    #[test]
    fn velocity_into_a_near_wall_is_dropped() {
        let wall = WallLine {
            normal: [0.0, 1.0],
            offset: 0.0,
        };
        let v = bound_velocity(Vec2::new(1.0, -1.0), Vec2::new(0.0, 0.1), &[wall], 0.2);
        assert!((v - Vec2::new(1.0, 0.0)).norm() < 1e-12);
        let far = bound_velocity(Vec2::new(1.0, -1.0), Vec2::new(0.0, 0.5), &[wall], 0.2);
        assert_eq!(far, Vec2::new(1.0, -1.0));
    }
}
