"""ctypes mirrors of the pegsim messages an agent reads and writes (docs/protocol.md).

Each class has the field order, types and size of its Rust `#[repr(C)]` twin in
`interfaces/src/`, and the same iceoryx2 type name (`type_name()`), so that iceoryx2 accepts a
Python port on the Rust services. `PROTOCOL_VERSION` must equal the Rust constant; a mismatch
means this package and the pegsim build speak different protocols (the world refuses every
message of another version). The Rust test `tests/python_agent.rs` checks the sizes.
"""

import ctypes

PROTOCOL_VERSION = 3
N_PURSUERS = 3
N_ROBOTS = N_PURSUERS + 1
N_BEAMS = 16
MEMORY_BYTES = 1024
TEAM_PAYLOAD_BYTES = 768
MAX_ROOM_VERTICES = 32
HELLO_TICK = 2**64 - 1
NO_HIT = -1.0

f64 = ctypes.c_double
u8 = ctypes.c_uint8
u32 = ctypes.c_uint32
u64 = ctypes.c_uint64


class _Message(ctypes.Structure):
    """A fixed-size message: its iceoryx2 type name is `pegsim::<class name>`."""

    @classmethod
    def type_name(cls):
        return "pegsim::" + cls.__name__


class Pose(_Message):
    _fields_ = [("x", f64), ("y", f64), ("heading", f64)]


class RobotParams(_Message):
    _fields_ = [
        ("radius", f64),
        ("axle", f64),
        ("max_speed", f64),
        ("sensing_range", f64),
        ("dt", f64),
        ("capture_epsilon", f64),
    ]


class SeenRobot(_Message):
    _fields_ = [("present", u8), ("index", u8), ("reserved", u8 * 6), ("pose", Pose)]


class GateKnowledge(_Message):
    _fields_ = [
        ("known", u8),
        ("reserved", u8 * 7),
        ("o1", f64 * 2),
        ("o2", f64 * 2),
        ("theta1", f64),
        ("theta2", f64),
    ]


class RoomKnowledge(_Message):
    _fields_ = [
        ("known", u8),
        ("count", u8),
        ("reserved", u8 * 6),
        ("vertices", (f64 * 2) * MAX_ROOM_VERTICES),
    ]


class Observation(_Message):
    """World → agent, tick k: what the agent's own sensors give it (never ground truth)."""

    _fields_ = [
        ("version", u32),
        ("agent", u8),
        ("game_over", u8),
        ("variant", u8),
        ("strategy", u8),
        ("tick", u64),
        ("time", f64),
        ("seed", u64),
        ("params", RobotParams),
        ("pose", Pose),
        ("wheels", f64 * 2),
        ("robots", SeenRobot * (N_ROBOTS - 1)),
        ("beams", f64 * N_BEAMS),
        ("gate_visible", u8),
        ("reserved2", u8 * 7),
        ("gate_seen", (f64 * 2) * 2),
        ("gate", GateKnowledge),
        ("room", RoomKnowledge),
        ("memory", u8 * MEMORY_BYTES),
        ("sensor_bytes", u64),
        ("sent_ns", u64),
    ]

    def seen(self):
        """The robots in sensing range: (robot index, Pose); index 0 is the evader."""
        return [(r.index, r.pose) for r in self.robots if r.present == 1]


class WheelCommand(_Message):
    """Agent → world, tick k: the wheel speeds (m/s) to hold through tick k."""

    _fields_ = [
        ("version", u32),
        ("agent", u8),
        ("phase", u8),
        ("role", u8),
        ("reserved", u8),
        ("tick", u64),
        ("left", f64),
        ("right", f64),
        ("memory", u8 * MEMORY_BYTES),
        ("sensor_sum", u64),
        ("obs_received_ns", u64),
        ("sensor_done_ns", u64),
        ("sent_ns", u64),
        ("cpu_ns", u64),
    ]


class GroundTruth(_Message):
    """World → monitors, tick k: the whole state of the game (never sent to agents)."""

    _fields_ = [
        ("version", u32),
        ("phase", u8),
        ("outcome", u8),
        ("roles", u8 * N_PURSUERS),
        ("reserved", u8),
        ("tick", u64),
        ("time", f64),
        ("poses", Pose * N_ROBOTS),
        ("wheels", (f64 * 2) * N_ROBOTS),
        ("distances", f64 * N_ROBOTS),
        ("room_vertices", u8),
        ("reserved2", u8 * 7),
        ("room", (f64 * 2) * MAX_ROOM_VERTICES),
        ("gate", (f64 * 2) * 2),
    ]


# Codes that travel in the messages, by name (interfaces/src/common.rs).
PHASES = {0: "sweep", 1: "pursuit", 2: "capture"}
ROLES_BY_CODE = {0: "none", 1: "follower", 2: "guard", 3: "encloser"}
OUTCOMES = {0: "running", 1: "captured", 2: "escaped", 3: "timeout"}
ROBOTS = ["evader", "p1", "p2", "p3"]


def name_of(table, code):
    """The name of a code, or unknown(<n>)."""
    return table.get(code, f"unknown({code})")


class TeamMessage(_Message):
    """Pursuer → coordinator, tick k (read by the team at k+1)."""

    _fields_ = [
        ("version", u32),
        ("from_", u8),
        ("reserved", u8 * 3),
        ("tick", u64),
        ("pose", Pose),
        ("payload", u8 * TEAM_PAYLOAD_BYTES),
        ("sent_ns", u64),
    ]


class TeamState(_Message):
    """Coordinator → pursuers: every pursuer's message of one tick."""

    _fields_ = [
        ("version", u32),
        ("alive", u8 * N_PURSUERS),
        ("valid", u8),
        ("tick", u64),
        ("messages", TeamMessage * N_PURSUERS),
        ("gathered_ns", u64),
        ("sent_ns", u64),
        ("cpu_ns", u64),
    ]


SIZES = {
    cls.__name__: ctypes.sizeof(cls)
    for cls in (Pose, RobotParams, SeenRobot, GateKnowledge, RoomKnowledge, Observation,
                WheelCommand, TeamMessage, TeamState, GroundTruth)
}
