"""pegsim_agent: play a role of a pegsim game from Python (docs/protocol.md).

`Agent` runs the lockstep protocol over iceoryx2; `messages` holds the ctypes mirrors of the
messages; `run(decide)` is the whole main of an agent (examples/python/evader.py). Start an
agent with `pegsim run --agent ROLE='python3 my_agent.py'`.
"""

from .agent import Agent, DuplicateRole, ProtocolError, ROLES, limits, pegsim_config, run
from .messages import (
    HELLO_TICK,
    NO_HIT,
    N_BEAMS,
    PROTOCOL_VERSION,
    SIZES,
    Observation,
    TeamMessage,
    TeamState,
    WheelCommand,
)

__all__ = [
    "Agent",
    "DuplicateRole",
    "ProtocolError",
    "limits",
    "pegsim_config",
    "run",
    "ROLES",
    "HELLO_TICK",
    "NO_HIT",
    "N_BEAMS",
    "PROTOCOL_VERSION",
    "SIZES",
    "Observation",
    "TeamMessage",
    "TeamState",
    "WheelCommand",
]
