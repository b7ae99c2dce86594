"""Small steering helpers for example agents: wheel speeds that turn a differential-drive robot
towards a heading, and a push away from the walls its own range beams see."""

import math

from .messages import N_BEAMS, NO_HIT


def wrap(angle):
    """An angle in (-pi, pi]."""
    return math.atan2(math.sin(angle), math.cos(angle))


def beam_angle(obs, i):
    """The direction of range beam `i` (beam 0 points along the heading)."""
    return obs.pose.heading + 2.0 * math.pi * i / N_BEAMS


def wheels_towards(obs, angle, speed, turn_gain=4.0):
    """(left, right) wheel speeds that turn towards `angle` and drive at up to `speed`, slower
    the further off the heading is, never beyond the robot's top speed."""
    p = obs.params
    error = wrap(angle - obs.pose.heading)
    v = speed * max(math.cos(error), 0.0)
    omega_max = 2.0 * p.max_speed / p.axle
    omega = max(-omega_max, min(omega_max, turn_gain * error))
    left, right = v - omega * p.axle / 2.0, v + omega * p.axle / 2.0
    peak = max(abs(left), abs(right))
    if peak > p.max_speed:
        left, right = left * p.max_speed / peak, right * p.max_speed / peak
    return left, right


def wall_push(obs, margin=0.6, gain=2.0):
    """A vector (x, y) away from every wall a beam sees nearer than `margin`, stronger the
    nearer it is."""
    x = y = 0.0
    for i in range(N_BEAMS):
        hit = obs.beams[i]
        if hit == NO_HIT or hit > margin:
            continue
        push = (margin - hit) / max(hit, 1e-3) * gain
        a = beam_angle(obs, i)
        x -= push * math.cos(a)
        y -= push * math.sin(a)
    return x, y
