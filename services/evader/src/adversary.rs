//! Adversary evaders: a family of rule-abiding evader policies whose parameters
//! `pegsim study adversary` searches (CMA-ES) for the strongest evader against each pursuer
//! strategy.
//!
//! The rules are the paper evader's: the same top speed and sensing range, only its own
//! observation (range beams, robots within D) — plus the gate's position, which the world
//! grants it as it does the `gate-aware` baseline (so every adversary is gate-aware, and named
//! as such in the docs). The policy sums unit pulls and pushes, each weighted by a parameter:
//! - towards the part of the gate its body fits through (`gate_pull`);
//! - away from every pursuer it sees, `flee · (1 − d/D)^flee_power`;
//! - sideways round the nearest pursuer, towards the gate's side (`swirl`), which turns a
//!   straight flight into an arc that keeps the gate in play;
//! - away from walls nearer than `wall_range` (`wall_push`), so that it is pinned less often;
//! - a feint: the heading swings by `feint` rad with a period of `feint_period_s` while a
//!   pursuer is seen.
//!
//! Walls bound the result (rule 4) away from the gate; pinned at a wall it runs along it away
//! from the nearest pursuer, as the other evaders do. The found parameters of each named
//! adversary are TOML files under `services/evader/adversaries/`, compiled in, so that every
//! mode (in-process, one process per robot) plays the same policy.

use std::sync::OnceLock;

use pegsim_geometry::walls::lines_from_beams;
use pegsim_geometry::{closest_on_segment, v2, Vec2};
use pegsim_interfaces::scenario::EvaderStrategy;
use pegsim_interfaces::Observation;
use serde::{Deserialize, Serialize};

/// The parameters of one adversary (see the module docs for what each weighs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Params {
    /// Weight of the pull towards the gate.
    pub gate_pull: f64,
    /// Weight of the push away from each seen pursuer.
    pub flee: f64,
    /// Exponent of the push's fall-off with distance.
    pub flee_power: f64,
    /// Weight of the sideways pull round the nearest seen pursuer, towards the gate's side.
    pub swirl: f64,
    /// Weight of the push away from near walls.
    pub wall_push: f64,
    /// Walls nearer than this (m) push.
    pub wall_range: f64,
    /// Feint amplitude (rad).
    pub feint: f64,
    /// Feint period (s).
    pub feint_period_s: f64,
    /// How far in from each gate end it aims, in body radii (at least 1).
    pub gate_inset: f64,
}

/// Where each parameter may lie: the search maps its unbounded coordinates into these.
pub const BOUNDS: [(&str, f64, f64); 9] = [
    ("gate_pull", 0.0, 3.0),
    ("flee", 0.0, 6.0),
    ("flee_power", 0.25, 4.0),
    ("swirl", -3.0, 3.0),
    ("wall_push", 0.0, 3.0),
    ("wall_range", 0.0, 1.0),
    ("feint", 0.0, 1.5),
    ("feint_period_s", 0.5, 6.0),
    ("gate_inset", 1.0, 3.0),
];

impl Params {
    /// The gate-aware baseline's weights, the search's starting point.
    pub const START: Params = Params {
        gate_pull: 1.0,
        flee: crate::REPULSION,
        flee_power: 1.0,
        swirl: 0.0,
        wall_push: 0.0,
        wall_range: 0.3,
        feint: 0.0,
        feint_period_s: 2.0,
        gate_inset: 1.5,
    };

    /// As a vector in [`BOUNDS`] order.
    pub fn to_vec(&self) -> [f64; 9] {
        [
            self.gate_pull,
            self.flee,
            self.flee_power,
            self.swirl,
            self.wall_push,
            self.wall_range,
            self.feint,
            self.feint_period_s,
            self.gate_inset,
        ]
    }

    /// From a vector in [`BOUNDS`] order, each value clamped into its bounds.
    pub fn from_vec(v: &[f64; 9]) -> Params {
        let c = |i: usize| v[i].clamp(BOUNDS[i].1, BOUNDS[i].2);
        Params {
            gate_pull: c(0),
            flee: c(1),
            flee_power: c(2),
            swirl: c(3),
            wall_push: c(4),
            wall_range: c(5),
            feint: c(6),
            feint_period_s: c(7),
            gate_inset: c(8),
        }
    }

    /// The parameters of a named adversary, from its file under `adversaries/`; `None` for a
    /// strategy that is no adversary (or a file that does not parse, logged once).
    pub fn of(strategy: EvaderStrategy) -> Option<Params> {
        static FOUND: OnceLock<Vec<(EvaderStrategy, Option<Params>)>> = OnceLock::new();
        FOUND
            .get_or_init(|| {
                FILES
                    .iter()
                    .map(|(s, text)| {
                        let parsed = parse(text);
                        if let Err(e) = &parsed {
                            tracing::error!(strategy = %s, error = %e, "adversary file unreadable; playing the paper evader");
                        }
                        (*s, parsed.ok().map(|f| f.params))
                    })
                    .collect()
            })
            .iter()
            .find(|(s, _)| *s == strategy)
            .and_then(|(_, p)| *p)
    }
}

/// One adversary's file: what it was found against, how, and its parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdversaryFile {
    /// The strategy name (`--evader NAME`).
    pub name: String,
    /// The pursuers it was optimised against (`--pursuers`, `--sweep`).
    pub against: String,
    /// How it was found (the command).
    pub found_by: String,
    /// Its training escape rate (the objective's main term), for the record.
    pub training_escape_rate: f64,
    /// The parameters.
    pub params: Params,
}

/// Parse an adversary file.
pub fn parse(text: &str) -> Result<AdversaryFile, toml::de::Error> {
    toml::from_str(text)
}

/// The named adversaries' files, compiled in.
pub const FILES: [(EvaderStrategy, &str); 4] = [
    (
        EvaderStrategy::AdversaryPaper,
        include_str!("../adversaries/adversary-paper.toml"),
    ),
    (
        EvaderStrategy::AdversaryDefault,
        include_str!("../adversaries/adversary-default.toml"),
    ),
    (
        EvaderStrategy::AdversaryImproved,
        include_str!("../adversaries/adversary-improved.toml"),
    ),
    (
        EvaderStrategy::AdversaryVoronoi,
        include_str!("../adversaries/adversary-voronoi.toml"),
    ),
];

/// The adversary's wanted velocity.
pub fn velocity(obs: &Observation, p: &Params) -> Vec2 {
    let params = &obs.params;
    let speed = params.max_speed;
    let d = params.sensing_range;
    let here = v2(obs.pose.position());
    if obs.gate.known != 1 {
        return pegsim_geometry::unit(obs.pose.heading) * speed;
    }
    let Some(gate) = crate::KnownGate::of(obs) else {
        return Vec2::zeros();
    };
    let (o1, o2, outward) = (gate.o1, gate.o2, gate.outward);
    let target =
        gate.opening(here, params.radius * p.gate_inset.max(1.0)) + outward * params.radius * 2.0;
    let pull = target - here;
    let to_gate = if pull.norm() > 1e-9 {
        pull.normalize()
    } else {
        outward
    };
    let mut wanted = to_gate * p.gate_pull;
    let pursuers: Vec<Vec2> = obs
        .seen()
        .filter(|r| r.index >= 1)
        .map(|r| v2(r.pose.position()))
        .collect();
    let mut nearest: Option<(Vec2, f64)> = None;
    for &q in &pursuers {
        let away = here - q;
        let dist = away.norm();
        if dist > 1e-9 && dist < d {
            let closeness = (1.0 - dist / d).max(0.0);
            wanted += away / dist * (p.flee * pegsim_math::pow(closeness, p.flee_power));
            if nearest.is_none_or(|(_, nd)| dist < nd) {
                nearest = Some((q, dist));
            }
        }
    }
    if let Some((q, dist)) = nearest {
        let away = (here - q) / dist;
        let mut side = Vec2::new(-away.y, away.x);
        if side.dot(&to_gate) < 0.0 {
            side = -side;
        }
        wanted += side * p.swirl;
    }
    let walls = lines_from_beams(obs);
    let near_gate = (closest_on_segment(here, o1, o2) - here).norm() < d;
    if !near_gate && p.wall_range > 0.0 {
        for w in &walls {
            let gap = w.distance(here) - params.radius;
            if gap < p.wall_range {
                wanted += v2(w.normal) * (p.wall_push * (1.0 - gap.max(0.0) / p.wall_range));
            }
        }
    }
    if wanted.norm() < 1e-9 {
        wanted = to_gate;
    }
    let mut heading = pegsim_geometry::angle_of(wanted);
    if nearest.is_some() && p.feint > 0.0 {
        let phase = std::f64::consts::TAU * obs.time / p.feint_period_s.max(0.1);
        heading += p.feint * pegsim_math::sin(phase);
    }
    let wanted = pegsim_geometry::unit(heading) * speed;
    if near_gate {
        return wanted;
    }
    let margin = params.radius + 0.05;
    let bounded = crate::slide(wanted, here, &walls, margin);
    if bounded.norm() > crate::PINNED * speed || pursuers.is_empty() {
        return bounded;
    }
    let seen: Vec<(Vec2, f64)> = pursuers.iter().map(|&q| (q, 0.0)).collect();
    crate::along_wall_away(here, &walls, margin, &seen, speed, bounded)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_named_adversary_file_parses_and_lies_in_bounds() {
        for (strategy, text) in FILES {
            let file = parse(text).unwrap_or_else(|e| panic!("{strategy}: {e}"));
            assert_eq!(file.name, strategy.as_str());
            let v = file.params.to_vec();
            assert_eq!(
                Params::from_vec(&v),
                file.params,
                "{strategy} out of bounds"
            );
            assert_eq!(Params::of(strategy), Some(file.params));
        }
        assert_eq!(Params::of(EvaderStrategy::Paper), None);
    }

    #[test]
    fn from_vec_clamps_into_bounds() {
        let p = Params::from_vec(&[-1.0, 100.0, 0.0, 9.0, -3.0, 5.0, 9.0, 0.0, 0.0]);
        let v = p.to_vec();
        for (i, (name, lo, hi)) in BOUNDS.iter().enumerate() {
            assert!(v[i] >= *lo && v[i] <= *hi, "{name} = {}", v[i]);
        }
        assert_eq!(Params::from_vec(&Params::START.to_vec()), Params::START);
    }
}
