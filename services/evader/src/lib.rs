//! pegsim-evader: the evader's strategy (paper Sec. 3), as a pure function of its observation.
//!
//! The evader does not know where the gate is. Each control step it checks, in this order
//! (STRATEGY.md section 3):
//! 1. the gate within D: drive through it;
//! 2. pursuers within D: Algorithm 3.1 (one seen: take its heading; several: the bisector of
//!    the largest empty angular gap);
//! 3. the boundary ahead within D: circumnavigate the boundary at a standoff, on a side chosen
//!    once per game from its seed, until 1 or 2 applies;
//!
//! otherwise it keeps going straight at full speed. Its only state (the wall-following flag
//! and the side) lives in the memory block the world echoes, so a restarted evader carries on.
//!
//! The scenario may name a baseline evader instead (the observation's `strategy` code):
//! [`random_walk`] (a seeded random walk that ignores pursuers and gate) or [`gate_aware`]
//! (told by the world where the gate is, it heads for it while avoiding the pursuers it sees),
//! another reading of Section 3 ([`readings`]), or one of the [`adversary`] evaders found by
//! `pegsim study adversary` (gate-aware too, their parameters under `adversaries/`).

#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod adversary;
mod baselines;
pub mod readings;

pub(crate) use baselines::KnownGate;
pub use baselines::{gate_aware, random_walk, REPULSION, WALK_LEG_S};
pub use readings::Reading;

use pegsim_geometry::controller::wheel_speeds;
use pegsim_geometry::walls::{beam_hits, bound_velocity, lines_from_beams};
use pegsim_geometry::{angle_of, closest_on_segment, unit, v2, wrap_angle, Vec2};
use pegsim_interfaces::codec::{decode_block, encode_block};
use pegsim_interfaces::scenario::EvaderStrategy;
use pegsim_interfaces::{Observation, Phase, Role, WheelCommand, PROTOCOL_VERSION};
use serde::{Deserialize, Serialize};

/// Standoff kept from the wall while circumnavigating, as a fraction of D.
pub const STANDOFF: f64 = 0.5;

/// How far (m) the evader's centre may lie beside the passable part of the gate before it
/// slides along the gate line instead of heading out.
pub const GATE_SLIDE_TOLERANCE: f64 = 0.02;

/// The evader's memory, carried in its command's memory block.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EvaderMemory {
    /// +1: keep the wall on the left (clockwise round the room); −1: counter-clockwise.
    pub side: i8,
    /// Circumnavigating the boundary (case 1) until case 2 or 3 applies.
    pub following_wall: bool,
    /// Random walk: the heading of the current leg (rad).
    pub walk_heading: f64,
    /// Random walk: the tick at which the current leg ends (0: no leg yet).
    pub walk_until: u64,
}

/// Which of the paper's cases drove this step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Case {
    /// Heading for the gate (paper's Case 3).
    Gate,
    /// Avoiding pursuers (Case 2, Algorithm 3.1).
    Avoid,
    /// Circumnavigating the boundary (Case 1).
    Boundary,
    /// Straight ahead.
    Straight,
}

fn initial_memory(obs: &Observation) -> EvaderMemory {
    EvaderMemory {
        side: if obs.seed & 1 == 0 { 1 } else { -1 },
        following_wall: false,
        walk_heading: obs.pose.heading,
        walk_until: 0,
    }
}

/// Algorithm 3.1: the heading to take given the bearings of the seen pursuers.
///
/// One pursuer: its heading. Two or more: the bisector of the largest angular gap between
/// consecutive bearings around the evader (the last gap wraps around).
pub fn avoidance_heading(evader: Vec2, pursuers: &[(Vec2, f64)]) -> Option<f64> {
    match pursuers {
        [] => None,
        [(_, heading)] => Some(*heading),
        _ => {
            let mut bearings: Vec<f64> =
                pursuers.iter().map(|(p, _)| angle_of(p - evader)).collect();
            bearings.sort_by(f64::total_cmp);
            let n = bearings.len();
            let mut best = (f64::NEG_INFINITY, 0.0);
            for i in 0..n {
                let from = bearings[i];
                let to = if i + 1 < n {
                    bearings[i + 1]
                } else {
                    bearings[0] + std::f64::consts::TAU
                };
                let gap = to - from;
                if gap > best.0 {
                    best = (gap, from + gap / 2.0);
                }
            }
            Some(wrap_angle(best.1))
        }
    }
}

/// How far off a wall a velocity bounded by it points, as a fraction of its speed (≈ 6°).
pub const OFF_WALL: f64 = 0.1;

/// Rule 4 for the evader: the part of `wanted` into a wall within `margin` is dropped, and
/// what is left turned a little off the wall. The world stops a step that ends closer than r
/// to a wall (no sliding), and the wheel controller approaches a heading along the wall from
/// one side only: an evader aiming exactly along a wall it touches converges on that heading
/// from the wall's side and never moves again (the evader at 0.00 m/s of docs/results.md).
pub fn slide(
    wanted: Vec2,
    here: Vec2,
    walls: &[pegsim_geometry::walls::WallLine],
    margin: f64,
) -> Vec2 {
    let mut v = bound_velocity(wanted, here, walls, margin);
    let speed = v.norm();
    for wall in walls {
        if wall.distance(here) < margin {
            v += v2(wall.normal) * (OFF_WALL * speed);
        }
    }
    if v.norm() > 1e-12 {
        v * (speed / v.norm())
    } else {
        v
    }
}

/// Below this fraction of the wanted speed left by the walls, the evader counts as pinned.
pub const PINNED: f64 = 0.3;

/// Pinned at a wall: run along the nearest one, away from the nearest pursuer (rule 4);
/// `fallback` when no wall is known.
pub(crate) fn along_wall_away(
    here: Vec2,
    walls: &[pegsim_geometry::walls::WallLine],
    margin: f64,
    pursuers: &[(Vec2, f64)],
    speed: f64,
    fallback: Vec2,
) -> Vec2 {
    let Some(wall) = walls
        .iter()
        .min_by(|a, b| a.distance(here).total_cmp(&b.distance(here)))
    else {
        return fallback;
    };
    let n = v2(wall.normal);
    let tangent = Vec2::new(-n.y, n.x);
    let nearest = pursuers
        .iter()
        .min_by(|a, b| (a.0 - here).norm().total_cmp(&(b.0 - here).norm()))
        .map(|p| p.0)
        .unwrap_or(here);
    let t = if tangent.dot(&(here - nearest)) >= 0.0 {
        tangent
    } else {
        -tangent
    };
    // In a corner the tangent away from the pursuer runs into the other wall, and an evader
    // driving into a wall stands still until caught: then take the way the walls leave open.
    let away = slide(t * speed, here, walls, margin);
    if away.norm() >= PINNED * speed {
        return away.normalize() * speed;
    }
    let back = slide(-t * speed, here, walls, margin);
    if back.norm() > away.norm() {
        back.normalize() * speed
    } else {
        away
    }
}

/// The seen pursuers: position and heading.
pub(crate) fn seen_pursuers(obs: &Observation) -> Vec<(Vec2, f64)> {
    obs.seen()
        .filter(|r| r.index >= 1)
        .map(|r| (v2(r.pose.position()), r.pose.heading))
        .collect()
}

/// The wanted velocity and the case that chose it (the `paper` reading).
pub fn wanted_velocity(obs: &Observation, memory: &mut EvaderMemory) -> (Vec2, Case) {
    wanted_velocity_as(obs, memory, Reading::PAPER)
}

/// [`wanted_velocity`] under one reading of Section 3 (docs/strategy-notes.md, "Ablation").
pub fn wanted_velocity_as(
    obs: &Observation,
    memory: &mut EvaderMemory,
    reading: Reading,
) -> (Vec2, Case) {
    let params = &obs.params;
    let speed = params.max_speed;
    let d = params.sensing_range;
    let here = v2(obs.pose.position());

    if obs.gate_visible == 1 {
        let a = v2(obs.gate_seen[0]);
        let b = v2(obs.gate_seen[1]);
        // Aim at the part of the gate the body fits through: a true end of the gate (nearer
        // than D) is moved r inwards; an end that is only the edge of the sensing disc (at
        // distance D) is not, since the gate goes on beyond it. When what is seen is too
        // short to pass, head along the gate past the disc's edge, where more of it lies.
        let along = b - a;
        let len = along.norm();
        let d_edge = params.sensing_range * (1.0 - 1e-9);
        let true_end = |p: Vec2| (p - here).norm() < d_edge;
        // The world lets the centre through at least r from both ends; aim a little further
        // in, so that the last step is not refused on the boundary.
        let inset = params.radius + GATE_SLIDE_TOLERANCE;
        let target = if len > 1e-12 {
            let u = along / len;
            let lo = if true_end(a) { inset } else { 0.0 };
            let hi = if true_end(b) { len - inset } else { len };
            if lo <= hi {
                closest_on_segment(here, a + u * lo, a + u * hi)
            } else if !true_end(a) {
                a
            } else {
                b
            }
        } else {
            a
        };
        let mut outward = Vec2::new(along.y, -along.x);
        if outward.norm() > 0.0 && outward.dot(&(target - here)) < 0.0 {
            outward = -outward;
        }
        let outward = if outward.norm() > 0.0 {
            outward.normalize()
        } else {
            Vec2::zeros()
        };
        // Beside the opening (its centre's projection outside the passable part), driving
        // straight at the aim point pushes the body into the wall next to the gate, where
        // the world stops it dead: the gate-end stall of docs/results.md (7 of 1000 games
        // stuck 36-40 s). Slide along the gate line to the opening first, then go out.
        let offset = here - target;
        let depth = -offset.dot(&outward);
        let beside = (offset + outward * depth).norm();
        // The slide aims a little inside r of the gate line: aimed exactly along the wall it
        // touches, the body converged on that heading from the wall's side and the world
        // stopped every step (default-sweep seed 18054407173042523178: 2.05 s at (1.82, 0.10)
        // until caught).
        let aim = if beside > GATE_SLIDE_TOLERANCE && depth < 2.0 * params.radius + 0.05 {
            target - outward * depth.max(params.radius + GATE_SLIDE_TOLERANCE)
        } else {
            target + outward * params.radius * 2.0
        };
        memory.following_wall = false;
        let to_aim = aim - here;
        if to_aim.norm() > 1e-9 {
            return (to_aim.normalize() * speed, Case::Gate);
        }
    }

    let walls = lines_from_beams(obs);
    let margin = params.radius + 0.05;
    let pursuers = seen_pursuers(obs);
    let heading = if reading.literal_turn {
        readings::literal_turn_heading(here, &pursuers)
    } else {
        avoidance_heading(here, &pursuers)
    };
    if let Some(heading) = heading {
        memory.following_wall = false;
        let wanted = unit(heading) * speed;
        if !reading.slide_at_walls {
            return (wanted, Case::Avoid);
        }
        let bounded = slide(wanted, here, &walls, margin);
        if bounded.norm() > PINNED * speed {
            return (bounded.normalize() * speed, Case::Avoid);
        }
        return (
            along_wall_away(here, &walls, margin, &pursuers, speed, wanted),
            Case::Avoid,
        );
    }

    let ahead = obs.beams[0];
    if ahead >= 0.0 && ahead <= d {
        memory.following_wall = true;
    }
    if memory.following_wall {
        if let Some((n, dist)) = nearest_wall(obs, here, &walls) {
            if dist > 1e-9 {
                // side +1: the wall on the left, i.e. clockwise round the room.
                let tangent = if memory.side >= 0 {
                    Vec2::new(-n.y, n.x)
                } else {
                    Vec2::new(n.y, -n.x)
                };
                let correction = ((STANDOFF * d - dist) * 2.0).clamp(-1.0, 1.0);
                let wanted = (tangent + n * correction).normalize() * speed;
                return (slide(wanted, here, &walls, margin), Case::Boundary);
            }
        }
    }
    // Straight on, but never into a wall it touches: heading along a wall at a grazing angle,
    // beam 0 meets it beyond D (so case 1 never starts) and the world stops the body at the
    // wall for good (paper-sweep seed 13384959542097133659: 117.8 s at (4.50, 5.40), timeout).
    (
        slide(unit(obs.pose.heading) * speed, here, &walls, margin),
        Case::Straight,
    )
}

/// The direction away from the nearest wall (unit, into the room) and the distance to it.
///
/// A wall line fixed by three beams gives both exactly, whatever the heading; the nearest
/// single beam hit is used only where it is nearer than every such line. Taking the nearest
/// beam hit alone made the answer depend on where the beams point: near a corner, turning by
/// one tick's 0.05 rad moved the nearest hit from one wall to the other, the tangent to follow
/// flipped, and the evader rocked on the spot (paper-sweep seed 3080900335891161575: 17.2 s at
/// its start (0.32, 4.74); seed 3463290623159798050: 112.7 s at (6.03, 4.49), timeout).
fn nearest_wall(
    obs: &Observation,
    here: Vec2,
    walls: &[pegsim_geometry::walls::WallLine],
) -> Option<(Vec2, f64)> {
    let line = walls
        .iter()
        .map(|w| (v2(w.normal), w.distance(here)))
        .min_by(|a, b| a.1.total_cmp(&b.1));
    let hit = beam_hits(obs)
        .into_iter()
        .flatten()
        .map(|h| here - h)
        .filter(|away| away.norm() > 1e-9)
        .map(|away| (away.normalize(), away.norm()))
        .min_by(|a, b| a.1.total_cmp(&b.1));
    match (line, hit) {
        (Some(l), Some(h)) if h.1 < l.1 - 0.05 => Some(h),
        (Some(l), _) => Some(l),
        (None, h) => h,
    }
}

/// The memory the world echoed, or a fresh one.
fn read_memory(obs: &Observation) -> EvaderMemory {
    match decode_block::<EvaderMemory>(&obs.memory) {
        Ok(Some(m)) => m,
        Ok(None) => initial_memory(obs),
        Err(e) => {
            tracing::warn!(tick = obs.tick, error = %e, "evader memory unreadable; starting afresh");
            initial_memory(obs)
        }
    }
}

/// One step of an adversary evader with these parameters, whatever the observation's strategy
/// code says (the adversary search plays candidates that have no name yet).
pub fn decide_adversary_into(
    obs: &Observation,
    params: &adversary::Params,
    cmd: &mut WheelCommand,
) {
    let memory = read_memory(obs);
    let wanted = adversary::velocity(obs, params);
    write_command(obs, wanted, &memory, cmd);
}

/// One control step: observation in, wheel command (with the new memory) out.
pub fn decide(obs: &Observation) -> WheelCommand {
    let mut cmd = WheelCommand::default();
    decide_into(obs, &mut cmd);
    cmd
}

/// [`decide`] written over `cmd`, every field of it (the in-process mode keeps one command
/// per agent instead of moving a 1 kB struct each tick).
pub fn decide_into(obs: &Observation, cmd: &mut WheelCommand) {
    let mut memory = read_memory(obs);
    let wanted = match EvaderStrategy::from_code(obs.strategy) {
        EvaderStrategy::Paper => wanted_velocity(obs, &mut memory).0,
        EvaderStrategy::PaperLiteralTurn => {
            wanted_velocity_as(obs, &mut memory, Reading::LITERAL_TURN).0
        }
        EvaderStrategy::PaperNoSlide => wanted_velocity_as(obs, &mut memory, Reading::NO_SLIDE).0,
        EvaderStrategy::RandomWalk => random_walk(obs, &mut memory),
        EvaderStrategy::GateAware => gate_aware(obs),
        adversary => match adversary::Params::of(adversary) {
            Some(params) => adversary::velocity(obs, &params),
            None => wanted_velocity(obs, &mut memory).0,
        },
    };
    write_command(obs, wanted, &memory, cmd);
}

/// Within this angle (rad) of straight behind, the evader turns round counter-clockwise.
pub const TURN_ROUND: f64 = 0.35;

/// A wanted direction nearly straight behind turns the evader counter-clockwise, whatever side
/// of "behind" it lies. The wheel controller turns towards the nearer side; when the wanted
/// direction depends on the heading (the beams turn with it) and sits at ±π, the side flips
/// every tick and the evader rocks on the spot: game 232 of the ablation stood 17.6 s at its
/// start (0.29, 4.73), wheels alternating (−0.5, 0.5) and (0.5, −0.5), then escaped.
pub fn turn_round(wanted: Vec2, heading: f64) -> Vec2 {
    let error = wrap_angle(angle_of(wanted) - heading);
    if error.abs() > std::f64::consts::PI - TURN_ROUND {
        unit(heading + std::f64::consts::PI - TURN_ROUND) * wanted.norm()
    } else {
        wanted
    }
}

/// The command for a wanted velocity, every field of `cmd` written.
fn write_command(obs: &Observation, wanted: Vec2, memory: &EvaderMemory, cmd: &mut WheelCommand) {
    let wanted = turn_round(wanted, obs.pose.heading);
    let [left, right] = wheel_speeds(wanted, obs.pose.heading, &obs.params);
    cmd.version = PROTOCOL_VERSION;
    cmd.agent = 0;
    cmd.phase = Phase::Sweep.code();
    cmd.role = Role::None.code();
    cmd.reserved = 0;
    cmd.tick = obs.tick;
    cmd.left = left;
    cmd.right = right;
    if let Err(e) = encode_block(memory, &mut cmd.memory) {
        tracing::error!(error = %e, "evader memory does not fit its block");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sliding_along_a_wall_points_a_little_off_it() {
        // Floor wall y = 0, the evader touching it (centre at r = 0.1), asked to go down-right.
        let wall = pegsim_geometry::walls::WallLine {
            normal: [0.0, 1.0],
            offset: 0.0,
        };
        let v = slide(Vec2::new(0.3, -0.4), Vec2::new(2.0, 0.1), &[wall], 0.15);
        assert!(v.y > 0.0, "off the wall, not along it: {v:?}");
        assert!(v.x > 0.0 && (v.norm() - 0.3).abs() < 1e-12, "{v:?}");
        // Away from every wall nothing changes.
        let free = slide(Vec2::new(0.3, -0.4), Vec2::new(2.0, 1.0), &[wall], 0.15);
        assert_eq!(free, Vec2::new(0.3, -0.4));
    }

    #[test]
    fn wanted_straight_behind_always_turns_counter_clockwise() {
        for behind in [std::f64::consts::PI - 0.1, -std::f64::consts::PI + 0.1] {
            let v = turn_round(unit(0.3 + behind) * 0.5, 0.3);
            let e = wrap_angle(angle_of(v) - 0.3);
            assert!(
                (e - (std::f64::consts::PI - TURN_ROUND)).abs() < 1e-12,
                "{behind}: {e}"
            );
            assert!((v.norm() - 0.5).abs() < 1e-12);
        }
        let ahead = unit(1.0) * 0.5;
        assert_eq!(turn_round(ahead, 0.3), ahead);
    }

    #[test]
    fn one_pursuer_seen_takes_its_heading() {
        let h = avoidance_heading(Vec2::zeros(), &[(Vec2::new(1.0, 0.0), 2.0)]);
        assert_eq!(h, Some(2.0));
    }

    #[test]
    fn two_pursuers_flee_along_the_largest_gap_bisector() {
        // Pursuers east and north: the largest gap runs from north round to east (270°), its
        // bisector points south-west.
        let h = avoidance_heading(
            Vec2::zeros(),
            &[(Vec2::new(1.0, 0.0), 0.0), (Vec2::new(0.0, 1.0), 0.0)],
        )
        .expect("a heading");
        assert!(
            (wrap_angle(h - (-3.0 * std::f64::consts::FRAC_PI_4))).abs() < 1e-12,
            "got {h}"
        );
    }

    #[test]
    fn three_pursuers_surrounding_leave_through_the_widest_opening() {
        let ps = [(unit(0.0), 0.0), (unit(1.0), 0.0), (unit(2.0), 0.0)];
        let h = avoidance_heading(Vec2::zeros(), &ps).expect("a heading");
        // Gaps: 1, 1, 2π−2; widest from 2 round to 2π, bisector 2 + (2π−2)/2 = π + 1.
        assert!((wrap_angle(h - (std::f64::consts::PI + 1.0))).abs() < 1e-12);
    }
}
