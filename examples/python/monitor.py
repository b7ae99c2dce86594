#!/usr/bin/env python3
"""A live ground-truth monitor of a pegsim run, on the iceoryx2 Python package.

Subscribes to `pegsim/<run-id>/truth` (what `pegsim watch` reads), prints a line a few times a
second and a summary when the game ends:

    pegsim run --realtime --run-id demo &
    python examples/python/monitor.py --run-id demo

Exit codes: 0 when the game ended, 1 when nothing came for --quiet-s seconds, 2 for bad use.
"""

import argparse
import ctypes
import json
import math
import os
import sys
import time

import iceoryx2 as iox2

from pegsim_agent import pegsim_config
from pegsim_agent.messages import (GroundTruth, OUTCOMES, PHASES, PROTOCOL_VERSION, ROBOTS,
                                   ROLES_BY_CODE as ROLES, name_of)


def open_truth(run_id, quiet_s):
    """A subscriber to the run's ground truth; waits up to quiet_s for the world to create it."""
    node = (iox2.NodeBuilder.new()
            .config(pegsim_config())
            .name(iox2.NodeName.new(f"pegsim-{run_id}-pywatch{os.getpid()}"))
            .create(iox2.ServiceType.Ipc))
    service_name = iox2.ServiceName.new(f"pegsim/{run_id}/truth")
    deadline = time.monotonic() + quiet_s
    while True:
        try:
            service = node.service_builder(service_name).publish_subscribe(GroundTruth).open()
            return node, service.subscriber_builder().create()
        except iox2.PublishSubscribeOpenError as error:
            if "DoesNotExist" not in str(error) or time.monotonic() > deadline:
                raise
        node.wait(iox2.Duration.from_millis(20))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run-id", required=True)
    parser.add_argument("--quiet-s", type=float, default=10.0,
                        help="give up after this long without ground truth")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    args = parser.parse_args()
    if not (args.quiet_s > 0 and math.isfinite(args.quiet_s)):
        parser.error("--quiet-s must be a positive number")

    node, subscriber = open_truth(args.run_id, args.quiet_s)
    samples, first_tick, last = 0, None, None
    heard = time.monotonic()
    shown = 0.0
    while True:
        while True:
            sample = subscriber.receive()
            if sample is None:
                break
            truth = GroundTruth.from_buffer_copy(
                ctypes.string_at(sample.payload_ptr, ctypes.sizeof(GroundTruth)))
            sample.delete()
            if truth.version != PROTOCOL_VERSION:
                print(f"protocol version {truth.version}, this monitor reads "
                      f"{PROTOCOL_VERSION}", file=sys.stderr)
                return 2
            samples += 1
            first_tick = truth.tick if first_tick is None else first_tick
            last = truth
            heard = time.monotonic()
        if last is not None:
            over = last.outcome != 0
            if over or time.monotonic() - shown > 0.25:
                separations = [math.hypot(p.x - last.poses[0].x, p.y - last.poses[0].y)
                               for p in list(last.poses)[1:]]
                if not args.json:
                    print(f"tick {last.tick:6d}  t = {last.time:7.2f} s  "
                          f"{name_of(PHASES, last.phase):8s} "
                          + " ".join(f"P{i + 1} {d:5.2f} m" for i, d in enumerate(separations)),
                          flush=True)
                shown = time.monotonic()
            if over:
                break
        if time.monotonic() - heard > args.quiet_s:
            print(f"nothing from run {args.run_id} for {args.quiet_s} s", file=sys.stderr)
            return 1
        node.wait(iox2.Duration.from_millis(10))

    summary = {
        "run_id": args.run_id,
        "samples": samples,
        "first_tick": first_tick,
        "last_tick": last.tick,
        "time_s": last.time,
        "phase": name_of(PHASES, last.phase),
        "roles": [name_of(ROLES, r) for r in last.roles],
        "outcome": name_of(OUTCOMES, last.outcome),
        "poses": {ROBOTS[i]: [p.x, p.y, p.heading] for i, p in enumerate(last.poses)},
        "room": [list(v) for v in list(last.room)[: last.room_vertices]],
        "gate": [list(v) for v in last.gate],
    }
    print(json.dumps(summary) if args.json else
          f"game over at tick {last.tick}: {summary['outcome']} ({samples} samples seen)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
