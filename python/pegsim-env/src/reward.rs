//! The rewards a learner can be given: a small documented set of terms, each with a weight
//! chosen by the caller (README, "Learning").
//!
//! The game is zero-sum, so every term is the pursuers' team reward (each pursuer gets all of
//! it) and the evader's is its negative:
//!
//! - `capture`: +w on the tick the pursuers capture the evader;
//! - `escape`: −w on the tick the evader leaves through the gate;
//! - `time`: −w·dt on every tick played (time costs the pursuers, earns the evader);
//! - `distance`: −w·(d(k+1) − d(k)), d the nearest pursuer's distance to the evader in metres
//!   from ground truth (potential-based shaping: a whole game sums to w·(d(0) − d(end)), so it
//!   cannot be farmed).
//!
//! A timeout adds nothing of its own. Rewards read ground truth; observations never do.

use pegsim_interfaces::{Outcome, N_ROBOTS};
use pegsim_world::World;

/// The weight of each term.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Weights {
    /// Capture.
    pub capture: f64,
    /// Escape.
    pub escape: f64,
    /// Time.
    pub time: f64,
    /// Distance shaping.
    pub distance: f64,
}

impl Weights {
    /// The terms by name, for the bindings' error messages and docs.
    pub const NAMES: [&'static str; 4] = ["capture", "escape", "time", "distance"];

    /// Sparse and zero-sum: +1 to the side that wins, −1 to the other, 0 on a timeout.
    pub const DEFAULT: Weights = Weights {
        capture: 1.0,
        escape: 1.0,
        time: 0.0,
        distance: 0.0,
    };

    /// Set the term `name`; `false` for a name that is none of [`Weights::NAMES`].
    pub fn set(&mut self, name: &str, weight: f64) -> bool {
        let slot = match name {
            "capture" => &mut self.capture,
            "escape" => &mut self.escape,
            "time" => &mut self.time,
            "distance" => &mut self.distance,
            _ => return false,
        };
        *slot = weight;
        true
    }
}

/// The nearest pursuer's distance to the evader (m), centre to centre.
pub fn nearest_distance(world: &World) -> f64 {
    let poses = world.poses();
    let e = poses[0];
    (1..N_ROBOTS)
        .map(|i| pegsim_math::hypot(poses[i].x - e.x, poses[i].y - e.y))
        .fold(f64::INFINITY, f64::min)
}

/// The pursuers' reward for the tick just played: `before` is [`nearest_distance`] before it,
/// `world` the world after it.
pub fn pursuers_reward(weights: &Weights, before: f64, world: &World) -> f64 {
    let dt = world.scenario().params.dt;
    let after = nearest_distance(world);
    let outcome = match world.outcome() {
        Outcome::Captured => weights.capture,
        Outcome::Escaped => -weights.escape,
        Outcome::Running | Outcome::Timeout => 0.0,
    };
    outcome - weights.time * dt - weights.distance * (after - before)
}

/// Each robot's reward (by robot index) from the pursuers' reward.
pub fn by_robot(pursuers: f64) -> [f64; N_ROBOTS] {
    [-pursuers, pursuers, pursuers, pursuers]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::game::{load_scenario, Game};

    /// Over a whole game the distance term sums to its potential's difference, the time term to
    /// the game's length, and the sparse terms to the outcome; the evader's is the negative.
    #[test]
    fn a_games_rewards_sum_to_what_the_terms_say() {
        for seed in 1..=4 {
            let mut game = Game::new(
                load_scenario("paper").expect("paper"),
                seed,
                [false; 4],
                false,
            )
            .expect("game");
            let start = nearest_distance(game.world());
            let only = |name: &str| {
                let mut w = Weights {
                    capture: 0.0,
                    escape: 0.0,
                    ..Weights::default()
                };
                assert!(w.set(name, 2.0));
                w
            };
            let terms = Weights::NAMES.map(only);
            let mut sums = [0.0; 4];
            loop {
                let before = nearest_distance(game.world());
                if !game.step(&[[0.0; 2]; N_ROBOTS]) {
                    break;
                }
                for (sum, w) in sums.iter_mut().zip(&terms) {
                    *sum += pursuers_reward(w, before, game.world());
                }
            }
            let world = game.world();
            let ticks = world.tick() as f64;
            let dt = world.scenario().params.dt;
            let won = match world.outcome() {
                Outcome::Captured => [2.0, 0.0],
                Outcome::Escaped => [0.0, -2.0],
                _ => [0.0, 0.0],
            };
            assert_eq!(sums[0], won[0], "seed {seed}");
            assert_eq!(sums[1], won[1], "seed {seed}");
            assert!((sums[2] + 2.0 * dt * ticks).abs() < 1e-9, "seed {seed}");
            let end = nearest_distance(world);
            assert!((sums[3] - 2.0 * (start - end)).abs() < 1e-9, "seed {seed}");
        }
        assert_eq!(by_robot(0.5), [-0.5, 0.5, 0.5, 0.5]);
        assert!(!Weights::default().set("speed", 1.0));
    }
}
