"""Ground truth of a live pegsim run over Zenoh, read from Python (tests/python_zenoh.rs).

    zenoh_truth.py ENDPOINT RUN_ID

Connects to the world at ENDPOINT (a client session of the PyPI package eclipse-zenoh
1.10.2), subscribes to pegsim/<RUN_ID>/truth and decodes every payload exactly as
docs/zenoh.md documents it: 776 bytes, protocol version 3 in the first 4 bytes, the fields at
the offsets of docs/layouts.md (little-endian). It reads until a truth whose outcome is not 0
(the game is over) and prints one JSON object: every truth received, as
[tick, time, outcome, [12 pose values]], and how many payloads it refused.
"""

import json
import struct
import sys

import zenoh

TRUTH_SIZE = 776
PROTOCOL_VERSION = 3


def decode(b):
    """(tick, time, outcome, poses) of one GroundTruth payload, or None if refused."""
    if len(b) != TRUTH_SIZE:
        return None
    (version,) = struct.unpack_from("<I", b, 0)
    if version != PROTOCOL_VERSION:
        return None
    outcome = b[5]
    tick, time = struct.unpack_from("<Qd", b, 16)
    poses = struct.unpack_from("<12d", b, 32)  # [x, y, heading] of robots 0..3
    return tick, time, outcome, list(poses)


def main():
    endpoint, run_id = sys.argv[1], sys.argv[2]
    config = zenoh.Config()
    config.insert_json5("mode", '"client"')
    config.insert_json5("connect/endpoints", json.dumps([endpoint]))
    config.insert_json5("scouting/multicast/enabled", "false")
    # The world may not listen yet: retry every 100-200 ms for up to 20 s (Zenoh's client
    # default tries once).
    config.insert_json5("connect/timeout_ms", "20000")
    config.insert_json5(
        "connect/retry", '{"period_init_ms": 100, "period_max_ms": 200, "period_increase_factor": 2}'
    )
    truths, refused = [], 0
    with zenoh.open(config) as session:
        subscriber = session.declare_subscriber(f"pegsim/{run_id}/truth")
        print("subscribed", file=sys.stderr, flush=True)
        for sample in subscriber:
            truth = decode(sample.payload.to_bytes())
            if truth is None:
                refused += 1
                continue
            truths.append(truth)
            if truth[2] != 0:
                break
    print(json.dumps({"truths": truths, "refused": refused}))


if __name__ == "__main__":
    main()
