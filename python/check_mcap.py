#!/usr/bin/env python3
"""Independent check of a pegsim MCAP file, with the PyPI `mcap` and `jsonschema` packages.

    check_mcap.py FILE --dt 0.01 --schemas services/pegsim/schemas

Checks, failing (exit 1) with every problem listed:
- the file reads with CRC validation (chunk CRCs and the data section's);
- every schema's name is one pegsim uses and its encoding is `jsonschema`; each embedded
  schema is byte for byte the vendored file (foxglove.* from @foxglove/schemas 2.1.0, see
  schemas/foxglove/NOTICE.md; pegsim.GameState its own);
- every channel has the topic's schema and the `json` message encoding;
- every message parses as JSON and is valid against its channel's schema;
- log times never decrease, and each /tf and /game/state message sits at tick × dt;
- one /tf message per tick: as many as /game/state messages, at consecutive ticks.
Prints one line per check and `N passed, M failed` at the end.
"""

import argparse
import json
import re
import sys
from pathlib import Path

import jsonschema
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader

SCHEMA_FILES = {
    "foxglove.SceneUpdate": "foxglove/SceneUpdate.json",
    "foxglove.FrameTransforms": "foxglove/FrameTransforms.json",
    "foxglove.PosesInFrame": "foxglove/PosesInFrame.json",
    "foxglove.Log": "foxglove/Log.json",
    "pegsim.GameState": "pegsim/GameState.json",
}
TOPIC_SCHEMAS = {
    "/room": "foxglove.SceneUpdate",
    "/robots": "foxglove.SceneUpdate",
    "/tf": "foxglove.FrameTransforms",
    "/events": "foxglove.Log",
    "/game/state": "pegsim.GameState",
}
for robot in ("evader", "p1", "p2", "p3"):
    TOPIC_SCHEMAS[f"/trajectory/{robot}"] = "foxglove.PosesInFrame"


class Checks:
    def __init__(self):
        self.passed, self.failed = 0, 0

    def check(self, ok, what, detail=""):
        if ok:
            self.passed += 1
            print(f"ok     {what}")
        else:
            self.failed += 1
            print(f"FAILED {what}{': ' + detail if detail else ''}")
        return ok


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("file")
    parser.add_argument("--dt", type=float, required=True, help="the game's control step, s")
    parser.add_argument("--schemas", required=True, help="the vendored schema directory")
    args = parser.parse_args()
    checks = Checks()
    schema_dir = Path(args.schemas)

    # 1. Every record, with the data section's and every chunk's CRC checked.
    with open(args.file, "rb") as stream:
        records = sum(1 for _ in StreamReader(stream, validate_crcs=True).records)
    checks.check(records > 0, f"{records} records read with CRC validation")

    with open(args.file, "rb") as stream:
        reader = make_reader(stream, validate_crcs=True)
        summary = reader.get_summary()
        checks.check(summary is not None, "the file has a summary (Foxglove seeks with it)")

        # 2. Schemas: names, encodings, bytes equal to the vendored files.
        validators = {}
        for schema in summary.schemas.values():
            known = checks.check(schema.name in SCHEMA_FILES, f"schema {schema.name} is known")
            checks.check(schema.encoding == "jsonschema", f"schema {schema.name} is jsonschema",
                         schema.encoding)
            if known:
                vendored = (schema_dir / SCHEMA_FILES[schema.name]).read_bytes()
                checks.check(schema.data == vendored,
                             f"schema {schema.name} equals {SCHEMA_FILES[schema.name]}")
                document = json.loads(schema.data)
                cls = jsonschema.validators.validator_for(document,
                                                          jsonschema.Draft202012Validator)
                cls.check_schema(document)
                validators[schema.id] = cls(document)

        # 3. Channels: topic → schema, JSON messages.
        topics = {}
        for channel in summary.channels.values():
            schema = summary.schemas.get(channel.schema_id)
            want = TOPIC_SCHEMAS.get(channel.topic)
            checks.check(schema is not None and schema.name == want,
                         f"channel {channel.topic} has schema {want}",
                         schema.name if schema else "none")
            checks.check(channel.message_encoding == "json",
                         f"channel {channel.topic} is json", channel.message_encoding)
            topics[channel.id] = channel.topic
        checks.check(sorted(topics.values()) == sorted(TOPIC_SCHEMAS),
                     "every topic is declared once", str(sorted(topics.values())))

        # 4. Every message: valid JSON, valid against its schema, log times in order.
        invalid, previous, backwards = [], -1, 0
        tf_ticks, state_ticks, time_errors = [], [], []
        counts = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if message.log_time < previous:
                backwards += 1
            previous = message.log_time
            try:
                value = json.loads(message.data)
            except ValueError as error:
                invalid.append(f"{channel.topic} #{message.sequence}: not JSON: {error}")
                continue
            errors = list(validators[schema.id].iter_errors(value)) if schema.id in validators \
                else ["no validator"]
            if errors:
                invalid.append(f"{channel.topic} #{message.sequence}: {errors[0]}")
            if channel.topic == "/game/state":
                tick = value.get("tick", -1)
                state_ticks.append(tick)
                if message.log_time != round(tick * args.dt * 1e9):
                    time_errors.append(f"/game/state tick {tick} at {message.log_time} ns")
            elif channel.topic == "/tf":
                tf_ticks.append(message.log_time)
        checks.check(not invalid, f"{sum(counts.values())} messages valid against their schemas",
                     "; ".join(invalid[:5]) + (f" (and {len(invalid) - 5} more)"
                                               if len(invalid) > 5 else ""))
        checks.check(backwards == 0, "log times never decrease", f"{backwards} steps back")
        checks.check(not time_errors, "log times are tick × dt", "; ".join(time_errors[:5]))
        checks.check(len(tf_ticks) == len(state_ticks) and len(tf_ticks) > 0,
                     f"one /tf per tick ({len(tf_ticks)} /tf, {len(state_ticks)} ticks)")
        expected_tf = [round(t * args.dt * 1e9) for t in state_ticks]
        checks.check(tf_ticks == expected_tf, "each /tf sits at its tick's time")
        checks.check(state_ticks == list(range(state_ticks[0], state_ticks[0] + len(state_ticks)))
                     if state_ticks else False, "ticks are consecutive")
        checks.check(counts.get("/room") == 1, "/room is sent once", str(counts.get("/room")))
        events = counts.get("/events", 0)
        checks.check(events >= 2, f"{events} events (start and end at least)")

    print(f"{checks.passed} passed, {checks.failed} failed")
    return 0 if checks.failed == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
