"""The vectorised API: N games stepped by one call, numpy arrays in and out, the GIL released
while the games play (so two threads, each with its own `VectorGames`, use two cores).

    games = VectorGames(256, roles=["evader"], seed=1)
    obs = games.reset()                      # float64 [N, 4, LEN]; row 0 evader, 1..3 p1..p3
    actions = np.zeros((256, 4, 2))          # [left, right] m/s; read for the learners' rows
    obs, rewards, terminated, truncated, outcome = games.step(actions)

Arrays are the batch's own buffers, overwritten by the next step (copy what you keep).
A game that ends is replaced at once by its slot's next game (slot i's e-th game has seed
`seeds[i] + e*N`, where `seeds` defaults to seed, seed+1, ...): the observations are the new
game's first, the reward, flags and outcome (0 running, 1 captured, 2 escaped, 3 timeout) the
ended game's. With `autoreset=False` a game that ends stays ended (reward 0, its flags again).
"""

import numpy as np

from . import _native
from .layout import LEN

#: Robot index of each agent.
AGENTS = ("evader", "p1", "p2", "p3")


def controlled_mask(roles):
    """The four booleans (by robot index) of the roles a caller plays (a list, or one name)."""
    roles = [roles] if isinstance(roles, str) else list(roles)
    unknown = [r for r in roles if r not in AGENTS]
    if unknown:
        raise ValueError(f"unknown roles {unknown}: the roles are {list(AGENTS)}")
    return [a in roles for a in AGENTS]


class VectorGames:
    """N games of one scenario; `roles` are played by the caller, the rest by pegsim."""

    def __init__(self, n, roles=("evader",), scenario="paper", seed=0, rewards=None, autoreset=True, seeds=None):
        self.n = int(n)
        self.roles = tuple(roles)
        seeds = [int(seed) + i for i in range(self.n)] if seeds is None else [int(s) for s in seeds]
        if len(seeds) != self.n:
            raise ValueError(f"{len(seeds)} seeds for {self.n} games")
        rewards = {"capture": 1.0, "escape": 1.0} if rewards is None else dict(rewards)
        self._batch = _native.Batch(scenario, seeds, controlled_mask(self.roles), rewards, autoreset)
        self.obs = np.zeros((self.n, 4, LEN), dtype=np.float64)
        self.rewards = np.zeros((self.n, 4), dtype=np.float64)
        self.terminated = np.zeros(self.n, dtype=np.uint8)
        self.truncated = np.zeros(self.n, dtype=np.uint8)
        self.outcome = np.zeros(self.n, dtype=np.uint8)
        info = self._batch.scenario_info()
        self.max_speed = info["max_speed"]
        self.dt = info["dt"]

    def reset(self):
        """The current observations of every game, [N, 4, LEN]."""
        self._batch.observe(self.obs)
        return self.obs

    def step(self, actions):
        """Play one tick of every game: `actions` float64 [N, 4, 2]."""
        actions = np.ascontiguousarray(actions, dtype=np.float64)
        self._batch.step(actions, self.obs, self.rewards, self.terminated, self.truncated, self.outcome)
        return self.obs, self.rewards, self.terminated, self.truncated, self.outcome

    def seed_of(self, i):
        """The seed of the game slot i plays now."""
        return self._batch.seed(i)

    def summary(self, i):
        """Slot i's current game summarised as `pegsim sim --json` does (a JSON string)."""
        return self._batch.summary(i)
