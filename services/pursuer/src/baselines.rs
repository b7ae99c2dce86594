//! Baseline pursuer strategies, to place the paper's: each a wanted velocity from what the
//! pursuer knows. None of them uses the team's phases or roles.
//!
//! - [`voronoi_velocity`]: omniscient Voronoi pursuit (Zhou et al. 2016). The world grants this
//!   strategy full information (every robot's pose and the room's polygon); a pursuer whose
//!   Voronoi cell neighbours the evader's heads for the midpoint of the shared edge (clipped to
//!   the room), the others head for the evader.
//! - [`gate_guard_velocity`]: all three pursuers guard the gate. Each holds a station just
//!   inside the gate (where it starts: Eq. 2, at (2i−1)/6 of the gate); when the evader is
//!   known within [`GUARD_REACH`]·D of its station it drives at it, and returns when it is not.
//! - [`greedy_velocity`]: greedy pursuit with sensing limits: straight at the evader when it is
//!   in view (own or a teammate's sighting), else at where it was last seen; once there with
//!   the evader gone, back to the scenario's sweep.

use pegsim_geometry::{v2, Vec2};
use pegsim_interfaces::{Observation, N_PURSUERS};

use crate::estimate::EvaderEstimate;
use crate::frame::GateFrame;
use crate::pursuit::towards;
use crate::voronoi::voronoi_target;

/// A gate guard drives at an evader within this many D of its station.
pub const GUARD_REACH: f64 = 1.0;
/// A guard's station stands this far inside the gate line, beyond the body radius (m).
pub const STATION_INSET: f64 = 0.1;
/// An evader estimate older than this (ticks) no longer draws a gate guard out.
pub const GUARD_MAX_AGE: u64 = 20;
/// A greedy pursuer has reached the last-seen point within this fraction of D.
pub const REACHED: f64 = 0.1;

/// Every pursuer's position, by number (1..=3), from an omniscient observation (all robots
/// revealed) and the pursuer's own pose; and the evader's.
fn revealed(obs: &Observation) -> (Option<Vec2>, [Option<Vec2>; N_PURSUERS]) {
    let mut pursuers = [None; N_PURSUERS];
    let me = obs.agent as usize;
    if (1..=N_PURSUERS).contains(&me) {
        pursuers[me - 1] = Some(v2(obs.pose.position()));
    }
    let mut evader = None;
    for r in obs.seen() {
        match r.index as usize {
            0 => evader = Some(v2(r.pose.position())),
            i @ 1..=N_PURSUERS => pursuers[i - 1] = Some(v2(r.pose.position())),
            _ => {}
        }
    }
    (evader, pursuers)
}

/// Omniscient Voronoi pursuit (Zhou et al. 2016) for pursuer `obs.agent`.
pub fn voronoi_velocity(obs: &Observation) -> Vec2 {
    let here = v2(obs.pose.position());
    let speed = obs.params.max_speed;
    let (Some(evader), pursuers) = revealed(obs) else {
        return Vec2::zeros();
    };
    let room: Vec<Vec2> = obs.room.polygon().iter().map(|&p| v2(p)).collect();
    if room.len() < 3 {
        // Not granted the room (the world gives it with this strategy): chase.
        return towards(here, evader, speed);
    }
    let known: Vec<Vec2> = pursuers.iter().flatten().copied().collect();
    let mine = pursuers
        .iter()
        .take(obs.agent as usize)
        .filter(|p| p.is_some())
        .count()
        .saturating_sub(1);
    towards(here, voronoi_target(evader, &known, mine, &room), speed)
}

/// The station of gate guard `me` (1..=3): its start point (Eq. 2), [`STATION_INSET`] further in.
pub fn station(frame: &GateFrame, me: u8, radius: f64) -> Vec2 {
    let f = (2.0 * me as f64 - 1.0) / 6.0;
    frame.o1 + (frame.o2 - frame.o1) * f + frame.n * (radius + STATION_INSET)
}

/// All pursuers guard the gate: hold the station, drive at an evader that comes near it.
pub fn gate_guard_velocity(
    obs: &Observation,
    frame: &GateFrame,
    evader: Option<&EvaderEstimate>,
) -> Vec2 {
    let here = v2(obs.pose.position());
    let speed = obs.params.max_speed;
    let d = obs.params.sensing_range;
    let home = station(frame, obs.agent, obs.params.radius);
    if let Some(e) = evader {
        if e.age <= GUARD_MAX_AGE && (e.position - home).norm() <= GUARD_REACH * d {
            return towards(here, e.position, speed);
        }
    }
    // A proportional pull, so that a guard at its station stands still instead of dithering.
    crate::pursuit::limit((home - here) * crate::pursuit::TRACK_GAIN, speed)
}

/// Greedy pursuit: `Some(velocity)` while there is an evader to chase (in view, or its last
/// sighting not yet reached), `None` when the caller should sweep. `reached` is the tick of
/// the last sighting whose point this pursuer has already reached (kept in its memory).
pub fn greedy_velocity(
    obs: &Observation,
    last_seen: Option<(Vec2, u64)>,
    reached: &mut Option<u64>,
) -> Option<Vec2> {
    let here = v2(obs.pose.position());
    let (point, tick) = last_seen?;
    if *reached == Some(tick) {
        return None;
    }
    if tick < obs.tick && (point - here).norm() <= REACHED * obs.params.sensing_range {
        // At the last-seen point and the evader is not in view: lost it.
        *reached = Some(tick);
        return None;
    }
    Some(towards(here, point, obs.params.max_speed))
}

#[cfg(test)]
mod tests {
    use super::*;
    use pegsim_interfaces::{GateKnowledge, Pose, RoomKnowledge, SeenRobot};

    fn seen(index: u8, x: f64, y: f64) -> SeenRobot {
        SeenRobot {
            present: 1,
            index,
            reserved: [0; 6],
            pose: Pose { x, y, heading: 0.0 },
        }
    }

    fn params(obs: &mut Observation) {
        obs.params.max_speed = 0.5;
        obs.params.sensing_range = 1.0;
        obs.params.radius = 0.1;
    }

    #[test]
    fn voronoi_pursuer_heads_for_the_shared_edge_midpoint() {
        // Room 4 × 4; evader (1, 2); P1 (3, 2) — the edge on x = 2 is cut below by P2's
        // bisector y = 1.2 (P2 at (1, 0.4)) and runs to the wall y = 4: midpoint (2, 2.6).
        // P3 at (3.9, 0.1): its bisector 2.9x − 1.9y = 5.11 passes below that edge.
        let mut obs = Observation {
            agent: 1,
            pose: Pose {
                x: 3.0,
                y: 2.0,
                heading: 0.0,
            },
            room: RoomKnowledge::of(&[[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]]),
            ..Observation::default()
        };
        params(&mut obs);
        obs.robots = [seen(0, 1.0, 2.0), seen(2, 1.0, 0.4), seen(3, 3.9, 0.1)];
        let v = voronoi_velocity(&obs);
        let want = (Vec2::new(2.0, 2.6) - Vec2::new(3.0, 2.0)).normalize() * 0.5;
        assert!((v - want).norm() < 1e-12, "{v} vs {want}");
    }

    #[test]
    fn gate_guards_hold_their_stations_until_the_evader_comes_near() {
        let gate = GateKnowledge {
            known: 1,
            o1: [0.0, 0.0],
            o2: [1.0, 0.0],
            theta1: std::f64::consts::FRAC_PI_2,
            theta2: 0.0,
            ..GateKnowledge::default()
        };
        let frame = GateFrame::new(&gate);
        let mut obs = Observation {
            agent: 2,
            pose: Pose {
                x: 2.0,
                y: 2.0,
                heading: 0.0,
            },
            gate,
            ..Observation::default()
        };
        params(&mut obs);
        let home = station(&frame, 2, 0.1);
        assert!((home - Vec2::new(0.5, 0.2)).norm() < 1e-12);
        let far = EvaderEstimate {
            position: Vec2::new(4.0, 4.0),
            heading: 0.0,
            velocity: Vec2::zeros(),
            age: 0,
        };
        let back = gate_guard_velocity(&obs, &frame, Some(&far));
        assert!(back.dot(&(home - Vec2::new(2.0, 2.0))) > 0.0, "{back}");
        let near = EvaderEstimate {
            position: Vec2::new(1.0, 0.8),
            ..far
        };
        let at = gate_guard_velocity(&obs, &frame, Some(&near));
        let want = (Vec2::new(1.0, 0.8) - Vec2::new(2.0, 2.0)).normalize() * 0.5;
        assert!((at - want).norm() < 1e-12);
    }

    #[test]
    fn greedy_chases_the_last_sighting_then_gives_up_there() {
        let mut obs = Observation {
            agent: 1,
            tick: 50,
            ..Observation::default()
        };
        params(&mut obs);
        let mut reached = None;
        let v =
            greedy_velocity(&obs, Some((Vec2::new(3.0, 0.0), 40)), &mut reached).expect("chasing");
        assert!((v - Vec2::new(0.5, 0.0)).norm() < 1e-12);
        obs.pose.x = 2.95;
        assert!(greedy_velocity(&obs, Some((Vec2::new(3.0, 0.0), 40)), &mut reached).is_none());
        assert_eq!(reached, Some(40));
        // A newer sighting starts a new chase.
        assert!(greedy_velocity(&obs, Some((Vec2::new(1.0, 0.0), 50)), &mut reached).is_some());
    }
}
