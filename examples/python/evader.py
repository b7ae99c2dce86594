#!/usr/bin/env python3
"""A pegsim evader in Python: flee from the pursuers it sees, otherwise cruise, and steer clear
of walls using its own range beams. Deterministic (no randomness), so the same seed plays the
same game. Run it in a game:

    pegsim run --agent evader='python3 examples/python/evader.py'

Short on purpose: it shows the protocol (pegsim_agent), not a strong strategy.
"""

import math
import sys

from pegsim_agent import Agent, NO_HIT, N_BEAMS

WALL_MARGIN = 0.6   # m: walls nearer than this push the evader off
WALL_PUSH = 2.0     # how hard
TURN_GAIN = 4.0     # rad/s per rad of heading error


def wrap(a):
    return math.atan2(math.sin(a), math.cos(a))


def wheels_towards(obs, angle, speed):
    """Differential-drive wheel speeds that turn towards `angle` and drive at up to `speed`."""
    p = obs.params
    error = wrap(angle - obs.pose.heading)
    v = speed * max(math.cos(error), 0.0)
    omega_max = 2.0 * p.max_speed / p.axle
    omega = max(-omega_max, min(omega_max, TURN_GAIN * error))
    left, right = v - omega * p.axle / 2.0, v + omega * p.axle / 2.0
    peak = max(abs(left), abs(right))
    if peak > p.max_speed:
        left, right = left * p.max_speed / peak, right * p.max_speed / peak
    return left, right


def decide(obs):
    """Flee: away from every pursuer seen (nearer ones count more), pushed off the walls the
    beams see; with nobody in sight, cruise on, still pushed off the walls."""
    me = obs.pose
    want_x, want_y = 0.0, 0.0
    for index, p in obs.seen():
        if index == 0:
            continue
        dx, dy = me.x - p.x, me.y - p.y
        d2 = max(dx * dx + dy * dy, 1e-6)
        want_x += dx / d2
        want_y += dy / d2
    if want_x == 0.0 and want_y == 0.0:
        want_x, want_y = math.cos(me.heading), math.sin(me.heading)
    for i in range(N_BEAMS):
        hit = obs.beams[i]
        if hit == NO_HIT or hit > WALL_MARGIN:
            continue
        angle = me.heading + 2.0 * math.pi * i / N_BEAMS
        push = (WALL_MARGIN - hit) / max(hit, 1e-3) * WALL_PUSH
        want_x -= push * math.cos(angle)
        want_y -= push * math.sin(angle)
    return wheels_towards(obs, math.atan2(want_y, want_x), obs.params.max_speed)


def main():
    with Agent.from_environment() as agent:
        for obs in agent.observations():
            agent.command(*decide(obs))
        print(f"evader: {agent.exit_reason}", file=sys.stderr, flush=True)


if __name__ == "__main__":
    main()
