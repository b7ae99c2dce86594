//! What each robot senses: other robots within D, a ring of range beams to the boundary, the
//! part of the gate within D; pursuers also get their a-priori knowledge of the gate. Nothing
//! beyond D is ever reported.

use pegsim_geometry::{arr, beam_directions, clip_segment_to_disc, v2, Vec2};
use pegsim_interfaces::{GateKnowledge, Observation, Pose, SeenRobot, NO_HIT, N_ROBOTS};

use crate::arena::Arena;

/// Fill the sensor part of `obs` for robot `me` given every robot's pose.
pub fn sense(
    arena: &Arena,
    poses: &[Pose; N_ROBOTS],
    me: usize,
    range: f64,
    obs: &mut Observation,
) {
    let pose = poses[me];
    let here = v2(pose.position());
    obs.pose = pose;

    let mut slot = 0;
    for (index, other) in poses.iter().enumerate() {
        if index == me {
            continue;
        }
        let distance = (v2(other.position()) - here).norm();
        obs.robots[slot] = if distance <= range {
            SeenRobot {
                present: 1,
                index: index as u8,
                reserved: [0; 6],
                pose: *other,
            }
        } else {
            SeenRobot::default()
        };
        slot += 1;
    }

    let hits = arena
        .room
        .ray_casts_within(here, &beam_directions(pose.heading), range);
    for (beam, hit) in obs.beams.iter_mut().zip(hits) {
        *beam = hit.unwrap_or(NO_HIT);
    }

    match clip_segment_to_disc(arena.o1, arena.o2, here, range) {
        Some((a, b)) => {
            obs.gate_visible = 1;
            obs.gate_seen = [arr(a), arr(b)];
        }
        None => {
            obs.gate_visible = 0;
            obs.gate_seen = [[0.0; 2]; 2];
        }
    }
}

/// Full information (omniscient strategies): every other robot, whatever its distance, in the
/// same slot order as [`sense`] uses.
pub fn reveal_robots(poses: &[Pose; N_ROBOTS], me: usize, obs: &mut Observation) {
    let others = (0..N_ROBOTS).filter(|&i| i != me);
    for (slot, index) in obs.robots.iter_mut().zip(others) {
        *slot = SeenRobot {
            present: 1,
            index: index as u8,
            reserved: [0; 6],
            pose: poses[index],
        };
    }
}

/// The pursuers' a-priori gate knowledge.
pub fn gate_knowledge(arena: &Arena, theta1: f64, theta2: f64) -> GateKnowledge {
    GateKnowledge {
        known: 1,
        reserved: [0; 7],
        o1: arr(arena.o1),
        o2: arr(arena.o2),
        theta1,
        theta2,
    }
}

/// Distance between two poses' positions.
pub fn distance(a: &Pose, b: &Pose) -> f64 {
    (v2(a.position()) - v2(b.position())).norm()
}

/// Position of a pose as a vector.
pub fn position(p: &Pose) -> Vec2 {
    v2(p.position())
}
