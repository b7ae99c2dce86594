//! N games stepped by one call, over flat arrays: what the Python bindings hand numpy's
//! buffers to (one game for the PettingZoo env, many for the vectorised API), so the per-tick
//! work in Python is one call whatever N is.
//!
//! Arrays, for N games of 4 robots (robot index 0 evader, 1..3 pursuers), all row-major:
//! actions `[N][4][2]` (left, right; read for the caller's roles only), observations
//! `[N][4][layout::LEN]`, rewards `[N][4]`, terminated and truncated `[N]` (1 or 0), outcome
//! `[N]` (`Outcome::code` after the step).
//!
//! With `autoreset`, a game that ends is replaced at once by the next game of its slot (its
//! observations are the new game's first; its reward, flags and outcome are the ended game's):
//! slot i's e-th game has seed `seeds[i] + e·N` (wrapping), so with the usual first seeds
//! `seed + i` every slot plays games no other slot plays, and a run is repeatable. (Slots may
//! also start on equal seeds: a population of policies on the same games.)

use pegsim_interfaces::scenario::Scenario;
use pegsim_interfaces::{Outcome, N_ROBOTS};

use crate::game::{Controlled, Game, GameError};
use crate::layout;
use crate::reward::{self, Weights};

/// Values per robot in the actions array.
pub const ACTION_LEN: usize = 2;

/// One game and what its rewards need from the tick before.
#[derive(Debug, Clone)]
struct Slot {
    game: Game,
    nearest: f64,
    episode: u64,
}

/// N games of one scenario, the same roles played by the caller in each.
#[derive(Debug, Clone)]
pub struct Batch {
    scenario: Scenario,
    controlled: Controlled,
    weights: Weights,
    autoreset: bool,
    record: bool,
    seeds: Vec<u64>,
    slots: Vec<Slot>,
}

impl Batch {
    /// One game per seed in `seeds` (each slot's first game).
    pub fn new(
        scenario: Scenario,
        seeds: Vec<u64>,
        controlled: Controlled,
        weights: Weights,
        autoreset: bool,
        record: bool,
    ) -> Result<Batch, GameError> {
        let n = seeds.len();
        let mut batch = Batch {
            scenario,
            controlled,
            weights,
            autoreset,
            record,
            seeds,
            slots: Vec::with_capacity(n),
        };
        for i in 0..n {
            let game = batch.game(i, 0)?;
            batch.slots.push(Slot {
                nearest: reward::nearest_distance(game.world()),
                game,
                episode: 0,
            });
        }
        Ok(batch)
    }

    fn game(&self, slot: usize, episode: u64) -> Result<Game, GameError> {
        let seed = self.seeds[slot].wrapping_add(episode.wrapping_mul(self.seeds.len() as u64));
        Game::new(self.scenario.clone(), seed, self.controlled, self.record)
    }

    /// Number of games.
    pub fn len(&self) -> usize {
        self.slots.len()
    }

    /// Whether there are no games.
    pub fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }

    /// The game in slot `i`.
    pub fn game_at(&self, i: usize) -> &Game {
        &self.slots[i].game
    }

    /// Every game's current observations, `[N][4][layout::LEN]`.
    pub fn observe(&self, obs: &mut [f64]) {
        let per_game = N_ROBOTS * layout::LEN;
        assert_eq!(obs.len(), self.len() * per_game, "observations [N][4][LEN]");
        for (slot, out) in self.slots.iter().zip(obs.chunks_exact_mut(per_game)) {
            write_observations(&slot.game, out);
        }
    }

    /// Play one tick of every game (a game already over stays as it is, with reward 0 and its
    /// flags set again), writing the outputs described in the module doc.
    ///
    /// # Panics
    /// When an array's length is not the one of the module doc for this N.
    pub fn step(&mut self, actions: &[f64], out: Outputs<'_>) -> Result<(), GameError> {
        let n = self.len();
        let per_game = N_ROBOTS * layout::LEN;
        assert_eq!(
            actions.len(),
            n * N_ROBOTS * ACTION_LEN,
            "actions [N][4][2]"
        );
        assert_eq!(
            out.observations.len(),
            n * per_game,
            "observations [N][4][LEN]"
        );
        assert_eq!(out.rewards.len(), n * N_ROBOTS, "rewards [N][4]");
        for flags in [&out.terminated, &out.truncated, &out.outcome] {
            assert_eq!(flags.len(), n, "flags [N]");
        }
        for i in 0..n {
            let mut wheels = [[0.0; ACTION_LEN]; N_ROBOTS];
            for (r, w) in wheels.iter_mut().enumerate() {
                let at = (i * N_ROBOTS + r) * ACTION_LEN;
                w.copy_from_slice(&actions[at..at + ACTION_LEN]);
            }
            let slot = &mut self.slots[i];
            let played = slot.game.step(&wheels);
            let pursuers = if played {
                reward::pursuers_reward(&self.weights, slot.nearest, slot.game.world())
            } else {
                0.0
            };
            slot.nearest = reward::nearest_distance(slot.game.world());
            out.rewards[i * N_ROBOTS..][..N_ROBOTS].copy_from_slice(&reward::by_robot(pursuers));
            let outcome = slot.game.world().outcome();
            out.outcome[i] = outcome.code();
            out.terminated[i] = u8::from(matches!(outcome, Outcome::Captured | Outcome::Escaped));
            out.truncated[i] = u8::from(outcome == Outcome::Timeout);
            if self.autoreset && outcome != Outcome::Running {
                let episode = self.slots[i].episode + 1;
                let game = self.game(i, episode)?;
                self.slots[i] = Slot {
                    nearest: reward::nearest_distance(game.world()),
                    game,
                    episode,
                };
            }
            write_observations(
                &self.slots[i].game,
                &mut out.observations[i * per_game..][..per_game],
            );
        }
        Ok(())
    }
}

/// Where [`Batch::step`] writes.
pub struct Outputs<'a> {
    /// `[N][4][layout::LEN]`.
    pub observations: &'a mut [f64],
    /// `[N][4]`.
    pub rewards: &'a mut [f64],
    /// `[N]`: captured or escaped.
    pub terminated: &'a mut [u8],
    /// `[N]`: the timeout.
    pub truncated: &'a mut [u8],
    /// `[N]`: [`Outcome::code`].
    pub outcome: &'a mut [u8],
}

fn write_observations(game: &Game, out: &mut [f64]) {
    for (r, row) in out.chunks_exact_mut(layout::LEN).enumerate() {
        layout::write(game.observation(r), row);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::game::load_scenario;

    type Arrays = (Vec<f64>, Vec<f64>, Vec<u8>, Vec<u8>, Vec<u8>);

    fn outputs(n: usize) -> Arrays {
        (
            vec![0.0; n * N_ROBOTS * layout::LEN],
            vec![0.0; n * N_ROBOTS],
            vec![0; n],
            vec![0; n],
            vec![0; n],
        )
    }

    /// A batch's slots play the games one game each would, and an autoreset slot's next game is
    /// the seed the module doc gives.
    #[test]
    fn a_batch_plays_each_slots_own_games_and_resets_to_the_documented_seeds() {
        let scenario = load_scenario("paper").expect("paper");
        let n = 3;
        let mut batch = Batch::new(
            scenario.clone(),
            (10..10 + n as u64).collect(),
            [false; N_ROBOTS],
            Weights::DEFAULT,
            true,
            false,
        )
        .expect("batch");
        let actions = vec![0.0; n * N_ROBOTS * ACTION_LEN];
        let (mut obs, mut rew, mut term, mut trunc, mut outcome) = outputs(n);
        let mut ended: Vec<Option<(u64, i32)>> = vec![None; n];
        let mut ticks = vec![0u64; n];
        while ended.iter().any(Option::is_none) {
            batch
                .step(
                    &actions,
                    Outputs {
                        observations: &mut obs,
                        rewards: &mut rew,
                        terminated: &mut term,
                        truncated: &mut trunc,
                        outcome: &mut outcome,
                    },
                )
                .expect("step");
            for i in 0..n {
                ticks[i] += 1;
                if ended[i].is_none() && outcome[i] != Outcome::Running.code() {
                    assert_eq!(term[i] + trunc[i], 1);
                    ended[i] = Some((ticks[i], rew[i * N_ROBOTS + 1] as i32));
                    // The slot's next game: seed 10 + i + 1·n, at its tick 0.
                    assert_eq!(batch.game_at(i).world().seed(), 10 + i as u64 + n as u64);
                    assert_eq!(batch.game_at(i).world().tick(), 0);
                    assert_eq!(
                        obs[(i * N_ROBOTS) * layout::LEN + 4],
                        0.0,
                        "tick 0 observed"
                    );
                }
            }
        }
        for (i, end) in ended.iter().enumerate() {
            let summary =
                pegsim_lab::simulate(scenario.clone(), 10 + i as u64, &mut ()).expect("sim");
            let (t, pursuers) = end.expect("ended");
            assert_eq!(t, summary.ticks, "slot {i}");
            let want = match summary.outcome.as_str() {
                "captured" => 1,
                "escaped" => -1,
                _ => 0,
            };
            assert_eq!(pursuers, want, "slot {i}: {}", summary.outcome);
        }
    }
}
