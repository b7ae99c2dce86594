//! The baseline evaders a scenario may name instead of the paper's: [`random_walk`] (seeded,
//! ignores pursuers and gate) and [`gate_aware`] (told where the gate is, it heads for it while
//! avoiding the pursuers it sees), and the gate as the world grants it ([`KnownGate`], shared
//! with the adversaries).

use pegsim_geometry::walls::{bound_velocity, lines_from_beams};
use pegsim_geometry::{angle_of, closest_on_segment, unit, v2, Vec2};
use pegsim_interfaces::Observation;

use crate::{along_wall_away, seen_pursuers, slide, EvaderMemory, PINNED};

/// splitmix64: the random walk's draws, a pure function of the seed and the tick.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A uniform draw in [0, 1) from the seed, the tick and a stream number.
fn uniform(seed: u64, tick: u64, stream: u64) -> f64 {
    (mix(seed ^ mix(tick.wrapping_mul(4).wrapping_add(stream))) >> 11) as f64 / (1u64 << 53) as f64
}

/// Shortest and longest leg of the random walk, seconds.
pub const WALK_LEG_S: (f64, f64) = (1.0, 4.0);

/// Baseline evader: a random walk. Legs of a random heading and a random length (1–4 s) at full
/// speed; where a wall stops it, a new leg starts, heading away from that wall. The draws are
/// a pure function of the game's evader seed and the tick: the same seed walks the same walk.
pub fn random_walk(obs: &Observation, memory: &mut EvaderMemory) -> Vec2 {
    let params = &obs.params;
    let speed = params.max_speed;
    let here = v2(obs.pose.position());
    let walls = lines_from_beams(obs);
    let margin = params.radius + 0.05;
    let mut wanted = unit(memory.walk_heading) * speed;
    let pinned = bound_velocity(wanted, here, &walls, margin).norm() < PINNED * speed;
    if obs.tick >= memory.walk_until || pinned {
        let turn = uniform(obs.seed, obs.tick, 0);
        memory.walk_heading = match walls
            .iter()
            .filter(|w| w.distance(here) < margin + 0.05)
            .min_by(|a, b| a.distance(here).total_cmp(&b.distance(here)))
        {
            // Away from the wall: within ±80° of its inward normal.
            Some(w) if pinned => angle_of(v2(w.normal)) + (turn - 0.5) * 0.9 * std::f64::consts::PI,
            _ => turn * std::f64::consts::TAU,
        };
        let (lo, hi) = WALK_LEG_S;
        let leg = lo + (hi - lo) * uniform(obs.seed, obs.tick, 1);
        memory.walk_until = obs.tick + (leg / params.dt).round().max(1.0) as u64;
        wanted = unit(memory.walk_heading) * speed;
    }
    slide(wanted, here, &walls, margin)
}

/// The gate as the world grants it to a gate-aware evader: its ends, its direction O1→O2, and
/// the outward normal (the room lies to the left of O1→O2).
#[derive(Debug, Clone, Copy)]
pub(crate) struct KnownGate {
    pub o1: Vec2,
    pub o2: Vec2,
    pub u: Vec2,
    pub len: f64,
    pub outward: Vec2,
}

impl KnownGate {
    /// `None` for a degenerate gate (the caller stops).
    pub fn of(obs: &Observation) -> Option<KnownGate> {
        let (o1, o2) = (v2(obs.gate.o1), v2(obs.gate.o2));
        let along = o2 - o1;
        let len = along.norm();
        (len >= 1e-12).then(|| {
            let u = along / len;
            KnownGate {
                o1,
                o2,
                u,
                len,
                outward: Vec2::new(u.y, -u.x),
            }
        })
    }

    /// The point of the opening nearest `here`, the ends moved `inset` inwards.
    pub fn opening(&self, here: Vec2, inset: f64) -> Vec2 {
        let fit = inset.min(self.len / 2.0);
        closest_on_segment(here, self.o1 + self.u * fit, self.o2 - self.u * fit)
    }
}

/// How strongly a seen pursuer pushes the gate-aware evader away, against the gate's pull of 1.
pub const REPULSION: f64 = 2.0;

/// Baseline evader that knows the gate (the world grants it): head for the part of the gate its
/// body fits through, pushed away from every pursuer it sees (harder the nearer), sliding
/// along walls; pinned at a wall, run along it away from the nearest pursuer.
pub fn gate_aware(obs: &Observation) -> Vec2 {
    let params = &obs.params;
    let speed = params.max_speed;
    let d = params.sensing_range;
    let here = v2(obs.pose.position());
    if obs.gate.known != 1 {
        return unit(obs.pose.heading) * speed;
    }
    let Some(gate) = KnownGate::of(obs) else {
        return Vec2::zeros();
    };
    let (o1, o2, outward) = (gate.o1, gate.o2, gate.outward);
    let target = gate.opening(here, params.radius * 1.5) + outward * params.radius * 2.0;
    let pull = target - here;
    let mut wanted = if pull.norm() > 1e-9 {
        pull.normalize()
    } else {
        outward
    };
    let pursuers = seen_pursuers(obs);
    for (p, _) in &pursuers {
        let away = here - p;
        let dist = away.norm();
        if dist > 1e-9 && dist < d {
            wanted += away / dist * (REPULSION * (1.0 - dist / d));
        }
    }
    if wanted.norm() < 1e-9 {
        wanted = pull;
    }
    let wanted = wanted.normalize() * speed;
    let walls = lines_from_beams(obs);
    let margin = params.radius + 0.05;
    // The gate line is a wall line for the beams too; near the gate it must not hold the evader
    // back, so walls are only applied away from the gate's opening.
    let near_gate = (closest_on_segment(here, o1, o2) - here).norm() < d;
    if near_gate {
        return wanted;
    }
    let bounded = slide(wanted, here, &walls, margin);
    if bounded.norm() > PINNED * speed || pursuers.is_empty() {
        return bounded;
    }
    along_wall_away(here, &walls, margin, &pursuers, speed, bounded)
}
