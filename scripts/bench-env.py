#!/usr/bin/env python3
"""How fast a learner can step pegsim_env (issue #33): agent-steps per second through the plain
PettingZoo API and through the vectorised API, on one core and on two, and the Python overhead
per ParallelEnv step. An agent-step is one agent's decision in one tick: every tick of a game is
four (the evader and three pursuers), whoever plays them.

    target/python-env/bin/python scripts/bench-env.py [--seconds 3] [--repeats 3] [--json]

Build the wheel first (scripts/python-env.sh; PEGSIM_WHEEL_PROFILE=release for the release
profile's game). Each figure is the median of --repeats runs of --seconds each; the load
average before and after is printed with them, since two cores shared with anything else move
every figure. Cases:

- `game`: the native game alone, one game, pegsim in every role (VectorGames of 1): the floor.
- `parallel_env`: PettingZoo's step() with all four agents learners (fixed actions), resets
  included; `overhead_us` = its time per step minus the native step of the same game through
  VectorGames of 1.
- `parallel_env_evader`: the same with only the evader a learner (pegsim's pursuers decide).
- `vector N`: VectorGames of N games, all four agents learners, numpy arrays in and out.
- `vector N evader`: the same with only the evader a learner.
- `x2` cases: two threads, each with its own VectorGames of N (the step releases the GIL).
- with `--pegsim target/release/pegsim`: `pegsim bench throughput`'s in-process tick beside
  them (its batch at --jobs 1 and 2, as ticks/s, and its tick taken apart).
"""

import argparse
import json
import os
import statistics
import subprocess
import threading
import time

import numpy as np

import pegsim_env

ALL = ["evader", "p1", "p2", "p3"]


def actions_for(n):
    """Fixed, full-range wheel speeds: every robot drives a gentle curve."""
    a = np.zeros((n, 4, 2))
    a[..., 0], a[..., 1] = 0.5, 0.4
    return a


def time_vector(n, roles, seconds, threads=1):
    """Ticks per second summed over `threads` threads, each stepping its own n games."""
    counts = [0] * threads
    start_line = threading.Barrier(threads + 1)
    stop = [False]

    def work(k):
        games = pegsim_env.VectorGames(n, roles=roles, seed=1 + 1000 * k)
        games.reset()
        actions = actions_for(n)
        start_line.wait()
        steps = 0
        while not stop[0]:
            games.step(actions)
            steps += 1
        counts[k] = steps * n

    pool = [threading.Thread(target=work, args=(k,)) for k in range(threads)]
    for t in pool:
        t.start()
    start_line.wait()
    t0 = time.perf_counter()
    time.sleep(seconds)  # a benchmark's measuring window, not a synchronisation
    stop[0] = True
    for t in pool:
        t.join()
    return sum(counts) / (time.perf_counter() - t0)


def time_parallel_env(roles, seconds):
    """PettingZoo steps per second (resets included) for the learners `roles`."""
    env = pegsim_env.parallel_env(seed=1, roles=roles)
    env.reset()
    fixed = {a: np.array([0.5, 0.4]) for a in roles}
    steps = 0
    t0 = time.perf_counter()
    end = t0 + seconds
    while True:
        for _ in range(200):
            if not env.agents:
                env.reset()
            env.step(fixed)
        steps += 200
        if time.perf_counter() >= end:
            break
    return steps / (time.perf_counter() - t0)


def pegsim_throughput(pegsim):
    """`pegsim bench throughput`'s batch ticks/s at 1 and 2 jobs, and its tick in ns."""
    out = subprocess.run(
        [pegsim, "bench", "throughput", "--games", "200", "--jobs", "1,2", "--json"],
        check=True, capture_output=True, text=True,
    ).stdout
    report = json.loads(out)
    per_game = report["breakdown"]["ticks_per_game"]
    rows = {}
    for b in report["batch"]:
        rows[f"pegsim bench throughput, {b['jobs']} job(s)"] = {"ticks_per_s": b["games_per_s"] * per_game}
    return rows, report["breakdown"]["tick_ns"]


def load():
    return [round(x, 2) for x in os.getloadavg()]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--sizes", default="64,256")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--pegsim", help="a pegsim binary, to put `pegsim bench throughput` beside")
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]

    def median(f):
        return statistics.median(f() for _ in range(args.repeats))

    load_before = load()
    rows = {}
    rows["game"] = {"ticks_per_s": median(lambda: time_vector(1, [], args.seconds))}
    for name, roles in [("parallel_env", ALL), ("parallel_env_evader", ["evader"])]:
        env_steps = median(lambda: time_parallel_env(roles, args.seconds))
        native = median(lambda: time_vector(1, roles, args.seconds))
        rows[name] = {
            "ticks_per_s": env_steps,
            "overhead_us": (1.0 / env_steps - 1.0 / native) * 1e6,
            "native_step_us": 1e6 / native,
        }
    for n in sizes:
        for suffix, roles in [("", ALL), (" evader", ["evader"])]:
            rows[f"vector {n}{suffix}"] = {"ticks_per_s": median(lambda: time_vector(n, roles, args.seconds))}
            rows[f"vector {n}{suffix} x2"] = {
                "ticks_per_s": median(lambda: time_vector(n, roles, args.seconds, threads=2))
            }
    tick_ns = None
    if args.pegsim:
        more, tick_ns = pegsim_throughput(args.pegsim)
        rows.update(more)
    for row in rows.values():
        row["agent_steps_per_s"] = 4 * row["ticks_per_s"]
        row["us_per_tick"] = 1e6 / row["ticks_per_s"]
    report = {"load_before": load_before, "load_after": load(), "cpus": os.cpu_count(), "results": rows}
    if tick_ns is not None:
        report["pegsim_tick_ns"] = tick_ns
    if args.json:
        print(json.dumps(report, indent=1))
        return
    print(f"load average before {load_before}, after {report['load_after']} ({os.cpu_count()} CPUs)")
    if tick_ns is not None:
        print(f"pegsim bench throughput's in-process tick: {tick_ns / 1000:.2f} us")
    print(f"{'case':<24} {'agent-steps/s':>14} {'ticks/s':>10} {'us/tick':>8}  notes")
    for name, row in rows.items():
        note = ""
        if "overhead_us" in row:
            note = f"Python overhead {row['overhead_us']:.1f} us/step over the native {row['native_step_us']:.1f}"
        print(f"{name:<24} {row['agent_steps_per_s']:>14,.0f} {row['ticks_per_s']:>10,.0f} {row['us_per_tick']:>8.2f}  {note}")


if __name__ == "__main__":
    main()
