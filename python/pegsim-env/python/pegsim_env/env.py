"""PettingZoo's `ParallelEnv` on pegsim's in-process game, and a Gymnasium wrapper for one role.

The game is `pegsim sim`'s, stepped a tick (dt, 10 ms in the paper scenario) per `step`: the
agents the env was made with (`roles`) give wheel commands; every other role, the team's
coordinator included, is played by pegsim's own strategy. With every role left to pegsim the
episode is `pegsim sim --seed S`'s, to the trajectory hash (the suite checks it).

- observations: the agent's own `Observation` of the process protocol (in sensing range only,
  never ground truth), as a flat float64 vector (`observation="flat"`, the default) or a
  `gymnasium.spaces.Dict` of its fields (`observation="dict"`); layout.py gives both.
- actions: [left, right] rim speeds in m/s, a float64 Box within ±v_max.
- rewards: weights of the terms of python/pegsim-env/src/reward.rs (capture, escape, time,
  distance), e.g. `rewards={"capture": 1, "escape": 1, "distance": 0.1}`; pursuers share the
  team's reward, the evader gets its negative.
- terminations on capture or escape, truncation at the scenario's timeout.
- seeds: `seed` is the first episode's; `reset(seed=s)` plays seed s; a reset without a seed
  plays the next seed after the last one.
"""

import json

import gymnasium
import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from . import _native, layout
from .vector import AGENTS, controlled_mask

DEFAULT_REWARDS = {"capture": 1.0, "escape": 1.0}


class _OneGame:
    """One game over the native batch of one, with its arrays."""

    def __init__(self, scenario, seed, controlled, rewards, record):
        self.batch = _native.Batch(scenario, [int(seed)], controlled, dict(rewards), False, record)
        self.actions = np.zeros((1, 4, 2), dtype=np.float64)
        self.obs = np.zeros((1, 4, layout.LEN), dtype=np.float64)
        self.rewards = np.zeros((1, 4), dtype=np.float64)
        self.terminated = np.zeros(1, dtype=np.uint8)
        self.truncated = np.zeros(1, dtype=np.uint8)
        self.outcome = np.zeros(1, dtype=np.uint8)
        self.batch.observe(self.obs)

    def step(self):
        self.batch.step(self.actions, self.obs, self.rewards, self.terminated, self.truncated, self.outcome)


class PegsimParallelEnv(ParallelEnv):
    """See the module doc. Made by `pegsim_env.parallel_env(...)`."""

    metadata = {"render_modes": ["rgb_array"], "name": "pegsim_v0", "is_parallelizable": True}

    def __init__(
        self,
        scenario="paper",
        seed=0,
        roles=AGENTS,
        rewards=None,
        observation="flat",
        render_mode=None,
        record=False,
        render_size=(480, 400),
    ):
        if observation not in ("flat", "dict"):
            raise ValueError("observation is 'flat' or 'dict'")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode {render_mode!r}: only 'rgb_array'")
        self.scenario = scenario
        self._controlled = controlled_mask(roles)
        self.roles = tuple(a for a, mine in zip(AGENTS, self._controlled) if mine)
        self._rewards = dict(DEFAULT_REWARDS if rewards is None else rewards)
        self._flat = observation == "flat"
        self.render_mode = render_mode
        self._record = record
        self._render_size = render_size
        self._next_seed = int(seed)
        self.seed_played = self._next_seed
        self.possible_agents = list(self.roles)
        self.agents = []
        self._index = {a: AGENTS.index(a) for a in self.possible_agents}
        self._game = self._new_game(self._next_seed)
        info = self._game.batch.scenario_info()
        v = info["max_speed"]
        self.max_ticks = int(info["max_ticks"])
        obs_space = layout.flat_space() if self._flat else layout.dict_space()
        self.observation_spaces = {a: obs_space for a in self.possible_agents}
        self.action_spaces = {
            a: spaces.Box(low=-v, high=v, shape=(2,), dtype=np.float64) for a in self.possible_agents
        }

    def _new_game(self, seed):
        return _OneGame(self.scenario, seed, self._controlled, self._rewards, self._record)

    def observation_space(self, agent):
        return self.observation_spaces[agent]

    def action_space(self, agent):
        return self.action_spaces[agent]

    def _observe(self, agent):
        row = self._game.obs[0, self._index[agent]]
        return row.copy() if self._flat else layout.to_dict(row)

    def reset(self, seed=None, options=None):
        if seed is not None:
            self._next_seed = int(seed)
        self._game = self._new_game(self._next_seed)
        self.seed_played = self._next_seed
        self._next_seed += 1
        self.agents = list(self.possible_agents)
        return {a: self._observe(a) for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions):
        game = self._game
        for agent, action in actions.items():
            game.actions[0, self._index[agent]] = action
        game.step()
        done = game.outcome[0] != 0
        terminated = bool(game.terminated[0])
        truncated = bool(game.truncated[0])
        agents = self.agents
        observations = {a: self._observe(a) for a in agents}
        rewards = {a: float(game.rewards[0, self._index[a]]) for a in agents}
        terminations = {a: terminated for a in agents}
        truncations = {a: truncated for a in agents}
        if done:
            outcome = self.outcome
            infos = {a: {"outcome": outcome} for a in agents}
            self.agents = []
        else:
            infos = {a: {} for a in agents}
        return observations, rewards, terminations, truncations, infos

    @property
    def outcome(self):
        """'running', 'captured', 'escaped' or 'timeout'."""
        return _native.OUTCOMES[self._game.outcome[0]]

    @property
    def tick(self):
        """The game's current tick."""
        return self._game.batch.tick(0)

    def summary(self):
        """The game so far, summarised as `pegsim sim --json` does (a dict: outcome, ticks,
        trajectory_hash, ...)."""
        return json.loads(self._game.batch.summary(0))

    def observation_bytes(self, agent):
        """The agent's observation as the protocol's `Observation` bytes (docs/layouts.md)."""
        return self._game.batch.observation_bytes(0, AGENTS.index(agent))

    def render(self):
        """The room, the gate, the robots and their sensing circles: uint8 [height, width, 3]."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() without render_mode='rgb_array' draws nothing")
            return None
        width, height = self._render_size
        image = np.zeros((height, width, 3), dtype=np.uint8)
        self._game.batch.render(0, width, height, image)
        return image

    def write_mcap(self, path):
        """The episode so far as an MCAP file (Foxglove, Lichtblick), through `pegsim export
        --format mcap`'s exporter; needs `record=True`."""
        self._game.batch.write_mcap(0, str(path))

    def close(self):
        pass


class PegsimSingleAgentEnv(gymnasium.Env):
    """One role learns (Gymnasium's API), pegsim plays the others. Made by
    `pegsim_env.single_agent(role=..., ...)`; the arguments are parallel_env's."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}

    def __init__(self, role="evader", seed=0, render_mode=None, **kwargs):
        if role not in AGENTS:
            raise ValueError(f"role {role!r}: one of {list(AGENTS)}")
        self.role = role
        self._env = PegsimParallelEnv(roles=(role,), seed=seed, render_mode=render_mode, **kwargs)
        self.render_mode = render_mode
        self.observation_space = self._env.observation_space(role)
        self.action_space = self._env.action_space(role)

    @property
    def parallel(self):
        """The PettingZoo env underneath (summary, write_mcap, observation_bytes)."""
        return self._env

    def reset(self, seed=None, options=None):
        # Seeds `np_random` as Gymnasium expects; the game's seed follows the ParallelEnv's rule
        # (the seed given, else the one after the last game's), so episodes are repeatable.
        super().reset(seed=seed)
        obs, infos = self._env.reset(seed=seed)
        return obs[self.role], infos[self.role]

    def step(self, action):
        obs, rewards, terms, truncs, infos = self._env.step({self.role: action})
        r = self.role
        return obs[r], rewards[r], terms[r], truncs[r], infos[r]

    def render(self):
        return self._env.render()

    def close(self):
        self._env.close()
