"""pegsim_env: pegsim's pursuit-evasion game as a learning environment (README, "Learning").

    import pegsim_env
    env = pegsim_env.parallel_env(scenario="paper", seed=1, roles=["evader", "p2"])  # PettingZoo
    env = pegsim_env.single_agent(role="evader", seed=1)                              # Gymnasium
    games = pegsim_env.VectorGames(256, roles=["evader"], seed=1)                     # numpy, N games

The game is the Rust one (`pegsim_env._native`, built from python/pegsim-env by maturin); every
role not given to the learner is pegsim's own strategy, the coordinator included.
"""

from . import layout
from ._native import OUTCOMES, PROTOCOL_VERSION, REWARD_TERMS
from .env import DEFAULT_REWARDS, PegsimParallelEnv, PegsimSingleAgentEnv
from .vector import AGENTS, VectorGames


def parallel_env(scenario="paper", seed=0, roles=AGENTS, **kwargs):
    """PettingZoo `ParallelEnv`: the agents in `roles` (of evader, p1, p2, p3) learn; keyword
    arguments: rewards, observation ("flat"/"dict"), render_mode ("rgb_array"), record."""
    return PegsimParallelEnv(scenario=scenario, seed=seed, roles=roles, **kwargs)


def single_agent(role="evader", scenario="paper", seed=0, **kwargs):
    """Gymnasium `Env` for one role; pegsim plays the other three and the coordinator."""
    return PegsimSingleAgentEnv(role=role, scenario=scenario, seed=seed, **kwargs)


__all__ = [
    "AGENTS",
    "DEFAULT_REWARDS",
    "OUTCOMES",
    "PROTOCOL_VERSION",
    "REWARD_TERMS",
    "PegsimParallelEnv",
    "PegsimSingleAgentEnv",
    "VectorGames",
    "layout",
    "parallel_env",
    "single_agent",
]
