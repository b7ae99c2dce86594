#!/usr/bin/env python3
"""Read a pegsim MCAP file (from `pegsim export REC --format mcap`) with the `mcap` package.

Prints what is in it: the topics with their schemas and message counts, the events, and the
game's end as /game/state tells it. `--json` prints the same as one JSON object.

    python examples/python/read_mcap.py game.mcap
"""

import argparse
import json
import sys
from collections import Counter

from mcap.reader import make_reader


def read(path):
    topics, schemas, events = Counter(), {}, []
    last_state = None
    with open(path, "rb") as stream:
        reader = make_reader(stream, validate_crcs=True)
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        for schema, channel, message in reader.iter_messages():
            topics[channel.topic] += 1
            schemas[channel.topic] = schema.name if schema else None
            if channel.topic == "/events":
                event = json.loads(message.data)
                events.append((message.log_time / 1e9, event["message"]))
            elif channel.topic == "/game/state":
                last_state = json.loads(message.data)
    return {
        "metadata": metadata.get("pegsim", {}),
        "topics": {t: {"schema": schemas[t], "messages": n} for t, n in sorted(topics.items())},
        "events": [{"t": t, "message": m} for t, m in events],
        "last_state": last_state,
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("file")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    try:
        content = read(args.file)
    except (OSError, ValueError) as error:
        print(f"read_mcap.py: {args.file}: {error}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(content))
        return 0
    meta = content["metadata"]
    print(f"{args.file}: scenario {meta.get('scenario', '?')}, seed {meta.get('seed', '?')}")
    for topic, info in content["topics"].items():
        print(f"  {topic:22s} {info['schema']:26s} {info['messages']:7d} messages")
    for event in content["events"]:
        print(f"  {event['t']:8.2f} s  {event['message']}")
    state = content["last_state"]
    if state:
        print(f"  end: tick {state['tick']}, {state['outcome']}, "
              f"separations {state['separation_m']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
