"""The flat observation vector and its `gymnasium.spaces` structure.

The fields and their order are the Rust table `pegsim_env::layout::FIELDS`
(python/pegsim-env/src/layout.rs), read from the native module, so there is one table.
`flatten(obs)` builds the same vector from a `pegsim_agent.Observation` (what a robot process
decodes from shared memory), so a policy trained in the env reads the same numbers as a
process: the suite checks both agree on every field of real observations.
"""

import numpy as np
from gymnasium import spaces

from . import _native

#: (name, length) of each field, in order.
FIELDS = [tuple(f) for f in _native.OBS_FIELDS]
#: Length of the flat vector.
LEN = _native.OBS_LEN

#: name -> slice of the flat vector.
SLICES = {}
_at = 0
for _name, _n in FIELDS:
    SLICES[_name] = slice(_at, _at + _n)
    _at += _n
assert _at == LEN


def flat_space():
    """The flat observation: a float64 Box of LEN values (unbounded: a field's range depends
    on the room)."""
    return spaces.Box(low=-np.inf, high=np.inf, shape=(LEN,), dtype=np.float64)


def dict_space():
    """The observation as a `gymnasium.spaces.Dict` of the protocol's fields, each a float64
    Box (nested structs flattened in their field order; layout.rs's doc lists them)."""
    return spaces.Dict(
        {name: spaces.Box(low=-np.inf, high=np.inf, shape=(n,), dtype=np.float64) for name, n in FIELDS}
    )


def to_dict(flat):
    """The Dict form of a flat vector (copies, so the result outlives the env's buffers)."""
    return {name: np.array(flat[s], dtype=np.float64) for name, s in SLICES.items()}


def flatten(obs):
    """The flat vector of a `pegsim_agent.Observation` (ctypes), in the order of FIELDS."""
    p = obs.params
    values = [
        obs.agent,
        obs.game_over,
        obs.variant,
        obs.strategy,
        obs.tick,
        obs.time,
        p.radius,
        p.axle,
        p.max_speed,
        p.sensing_range,
        p.dt,
        p.capture_epsilon,
        obs.pose.x,
        obs.pose.y,
        obs.pose.heading,
        obs.wheels[0],
        obs.wheels[1],
    ]
    for r in obs.robots:
        values += [r.present, r.index, r.pose.x, r.pose.y, r.pose.heading]
    values += list(obs.beams)
    values.append(obs.gate_visible)
    values += [obs.gate_seen[0][0], obs.gate_seen[0][1], obs.gate_seen[1][0], obs.gate_seen[1][1]]
    g = obs.gate
    values += [g.known, g.o1[0], g.o1[1], g.o2[0], g.o2[1], g.theta1, g.theta2]
    values += [obs.room.known, obs.room.count]
    for v in obs.room.vertices:
        values += [v[0], v[1]]
    out = np.array(values, dtype=np.float64)
    assert out.shape == (LEN,), out.shape
    return out
