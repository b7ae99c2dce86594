#!/usr/bin/env python3
"""A pegsim evader in Python: flee from the pursuers it sees (nearer ones count more), otherwise
cruise on, and keep off the walls its own range beams see. Deterministic (no randomness), so
the same seed plays the same game. Run it in a game:

    pegsim run --agent evader='target/python-env/bin/python examples/python/evader.py'

Short on purpose: it shows the protocol (pegsim_agent), not a strong strategy.
"""

import math

from pegsim_agent import run
from pegsim_agent.steer import wall_push, wheels_towards


def decide(obs):
    me = obs.pose
    want_x = want_y = 0.0
    for index, p in obs.seen():
        if index == 0:
            continue
        dx, dy = me.x - p.x, me.y - p.y
        d2 = max(dx * dx + dy * dy, 1e-6)
        want_x += dx / d2
        want_y += dy / d2
    if want_x == 0.0 and want_y == 0.0:
        want_x, want_y = math.cos(me.heading), math.sin(me.heading)
    push_x, push_y = wall_push(obs)
    angle = math.atan2(want_y + push_y, want_x + push_x)
    return wheels_towards(obs, angle, obs.params.max_speed)


if __name__ == "__main__":
    run(decide)
