#!/usr/bin/env python3
"""A trained evader as a robot process: the policy file that examples/python/train_evader.py
saved, playing over iceoryx2 with pegsim_agent. It reads the observation the env gave it in
training (pegsim_env.layout.flatten of the protocol's Observation, decoded from shared memory),
so it plays the game it would play in the env on the same seed:

    target/release/pegsim run --agent evader='target/python-env/bin/python examples/python/policy_evader.py policy.npz'
"""

import sys

from pegsim_agent import run
from pegsim_env import layout, policy

# `pegsim run --agent` appends the role's flags (--run-id, ...) after the policy file.
mlp, theta = policy.load(sys.argv[1])


def decide(obs):
    return mlp.act(theta, layout.flatten(obs))


if __name__ == "__main__":
    run(decide)
