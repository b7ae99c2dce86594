#!/usr/bin/env python3
"""A pegsim pursuer in Python that follows only its own observation: straight at the evader
when it sees it, otherwise a wander that turns away from walls. It plays beside pegsim's other
two pursuers, sends its team message every tick (empty payload: it shares nothing), and is
deterministic. Run it in a game:

    pegsim run --agent pursuer2='target/python-env/bin/python examples/python/pursuer.py'
"""

import math

from pegsim_agent import run
from pegsim_agent.steer import wall_push, wheels_towards


def decide(obs):
    me = obs.pose
    for index, p in obs.seen():
        if index == 0:
            return wheels_towards(obs, math.atan2(p.y - me.y, p.x - me.x), obs.params.max_speed)
    push_x, push_y = wall_push(obs, margin=0.8)
    angle = math.atan2(math.sin(me.heading) + push_y, math.cos(me.heading) + push_x)
    return wheels_towards(obs, angle, obs.params.max_speed)


if __name__ == "__main__":
    run(decide)
