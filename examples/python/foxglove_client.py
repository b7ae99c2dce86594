#!/usr/bin/env python3
"""A live client of `pegsim run --foxglove`: the Foxglove WebSocket protocol, by hand.

Connects with the subprotocol `foxglove.sdk.v1`, waits for the server to advertise the topics,
subscribes to some (default /tf and /game/state) and prints what arrives; with --count N it
stops after N /tf messages and prints a JSON summary. What Foxglove or Lichtblick does when you
open a `ws://` connection, in a few lines:

    pegsim run --realtime --foxglove &
    python examples/python/foxglove_client.py ws://127.0.0.1:8765 --count 50
"""

import argparse
import asyncio
import json
import struct
import sys

import websockets

MESSAGE_DATA = 0x01  # binary opcode: u8 op, u32 subscription id, u64 log time (ns), payload


async def run(url, topics, count, timeout_s):
    summary = {"advertised": [], "received": {}, "tf_times_ns": [], "last_tf": None}
    async with websockets.connect(url, subprotocols=["foxglove.sdk.v1"],
                                  open_timeout=timeout_s, max_size=None) as ws:
        summary["subprotocol"] = ws.subprotocol
        subscribed = {}
        async for frame in ws:
            if isinstance(frame, str):
                message = json.loads(frame)
                if message.get("op") == "advertise":
                    for channel in message["channels"]:
                        summary["advertised"].append(
                            {"topic": channel["topic"], "encoding": channel["encoding"],
                             "schemaName": channel["schemaName"]})
                        if channel["topic"] in topics and channel["topic"] not in subscribed.values():
                            sid = len(subscribed) + 1
                            subscribed[sid] = channel["topic"]
                            await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                                {"id": sid, "channelId": channel["id"]}]}))
                continue
            if frame[0] != MESSAGE_DATA:
                continue
            sid, log_time = struct.unpack_from("<IQ", frame, 1)
            topic = subscribed.get(sid)
            payload = json.loads(frame[13:])
            summary["received"][topic] = summary["received"].get(topic, 0) + 1
            if topic == "/tf":
                summary["tf_times_ns"].append(log_time)
                summary["last_tf"] = payload
                if count and len(summary["tf_times_ns"]) >= count:
                    break
            elif count == 0:
                print(f"{log_time / 1e9:9.3f} s {topic}: {json.dumps(payload)[:100]}")
    return summary


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("url", nargs="?", default="ws://127.0.0.1:8765")
    parser.add_argument("--topics", default="/tf,/game/state")
    parser.add_argument("--count", type=int, default=0,
                        help="stop after this many /tf messages and print a JSON summary")
    parser.add_argument("--timeout-s", type=float, default=10.0,
                        help="give up when nothing has come for this long")
    args = parser.parse_args()

    async def bounded():
        return await asyncio.wait_for(run(args.url, set(args.topics.split(",")), args.count,
                                          args.timeout_s), args.timeout_s * 6)
    try:
        summary = asyncio.run(bounded())
    except (OSError, asyncio.TimeoutError, websockets.exceptions.WebSocketException) as error:
        print(f"foxglove_client.py: {args.url}: {error!r}", file=sys.stderr)
        return 1
    if args.count:
        print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
