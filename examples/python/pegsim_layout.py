"""ctypes mirrors of pegsim's shared-memory messages (docs/layouts.md has the tables).

The Rust types are `#[repr(C)]` and carry stable iceoryx2 type names (`pegsim::GroundTruth`),
so a `ctypes.Structure` with the same fields in the same order has the same size, alignment
and offsets, and iceoryx2 opens the service for it. Layouts change only with a protocol-version
bump; `PROTOCOL_VERSION` here must equal the one in the messages.
"""

import ctypes

PROTOCOL_VERSION = 3
N_PURSUERS = 3
N_ROBOTS = N_PURSUERS + 1
MAX_TRUTH_VERTICES = 32

PHASES = {0: "sweep", 1: "pursuit", 2: "capture"}
ROLES = {0: "none", 1: "follower", 2: "guard", 3: "encloser"}
OUTCOMES = {0: "running", 1: "captured", 2: "escaped", 3: "timeout"}
ROBOTS = ["evader", "p1", "p2", "p3"]


def name_of(table, code):
    """The name of a code, or unknown(<n>)."""
    return table.get(code, f"unknown({code})")


class Pose(ctypes.Structure):
    """pegsim::Pose: x, y in metres, heading in radians."""

    _fields_ = [("x", ctypes.c_double), ("y", ctypes.c_double), ("heading", ctypes.c_double)]

    @staticmethod
    def type_name():
        return "pegsim::Pose"


class GroundTruth(ctypes.Structure):
    """pegsim::GroundTruth: the world's state at tick k, for monitors (never for agents)."""

    _fields_ = [
        ("version", ctypes.c_uint32),
        ("phase", ctypes.c_uint8),
        ("outcome", ctypes.c_uint8),
        ("roles", ctypes.c_uint8 * N_PURSUERS),
        ("reserved", ctypes.c_uint8),
        ("tick", ctypes.c_uint64),
        ("time", ctypes.c_double),
        ("poses", Pose * N_ROBOTS),
        ("wheels", (ctypes.c_double * 2) * N_ROBOTS),
        ("distances", ctypes.c_double * N_ROBOTS),
        ("room_vertices", ctypes.c_uint8),
        ("reserved2", ctypes.c_uint8 * 7),
        ("room", (ctypes.c_double * 2) * MAX_TRUTH_VERTICES),
        ("gate", (ctypes.c_double * 2) * 2),
    ]

    @staticmethod
    def type_name():
        return "pegsim::GroundTruth"


def layout(struct):
    """(field, ctypes type name, offset, size) per field of a ctypes structure."""
    return [
        (name, getattr(kind, "__name__", str(kind)), getattr(struct, name).offset,
         getattr(struct, name).size)
        for name, kind in struct._fields_
    ]
