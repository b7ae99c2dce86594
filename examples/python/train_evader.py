#!/usr/bin/env python3
"""Train an evader against pegsim's pursuers with the cross-entropy method, in the env, then
measure it on held-out seeds; the saved policy plays as a robot process unchanged:

    target/python-env/bin/python examples/python/train_evader.py --out policy.npz
    target/release/pegsim run --agent evader='target/python-env/bin/python examples/python/policy_evader.py policy.npz'

The policy is pegsim_env.policy's small MLP (32 features of the evader's own observation, 16
tanh units, two wheel speeds). Each generation draws a population of parameter vectors around
the mean, plays each on the same training games (common seeds, so candidates are compared on
equal terms), and moves the mean and spread to the best quarter. All games of a generation are
stepped together through pegsim_env.VectorGames, split over `--threads` threads (the native step
releases the GIL, so two threads use two cores).

The evader's return is the env's reward with `capture`, `escape` and `time` terms: -1 when
caught, +1 on escape, plus 0.5 over a whole 120 s game survived, so escaping beats holding out,
which beats being caught; `--distance W` adds the distance shaping term (W per metre the
nearest pursuer falls back).

`--eval-games` held-out seeds (from 1,000,000) measure the capture rate with its 95 % Wilson
interval, against each pursuer strategy in `--against`, beside pegsim's own evader on the same
games. `--play SEED --policy FILE` plays one game in the env with the policy, one observation at
a time exactly as the process does, and prints its summary (the suite compares it with the
process's game).
"""

import argparse
import json
import math
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

import pegsim_env
from pegsim_env import _native, policy

REWARDS = {"capture": 1.0, "escape": 1.0, "time": 0.5 / 120.0}
TRAIN_SEEDS = 1
HELD_OUT_SEEDS = 1_000_000
STRATEGIES = ["paper", "improved", "voronoi", "gate-guard", "greedy", "paper-matched", "paper-matched-capture"]


def play_batch(mlp, thetas, seeds, scenario, rewards=REWARDS):
    """Play every parameter vector of `thetas` [P, size] on every seed: returns (evader returns
    [P, G], outcomes [P, G], ticks [P, G])."""
    p, g = len(thetas), len(seeds)
    games = pegsim_env.VectorGames(
        p * g, roles=["evader"], scenario=scenario, rewards=rewards, autoreset=False, seeds=list(seeds) * p
    )
    # Slot k plays seed k % G for candidate k // G.
    obs = games.reset()
    actions = np.zeros((p * g, 4, 2))
    total = np.zeros(p * g)
    outcome = np.zeros(p * g, dtype=np.uint8)
    ticks = np.zeros(p * g, dtype=np.int64)
    running = np.ones(p * g, dtype=bool)
    while running.any():
        actions[:, 0] = mlp.act_population(thetas, obs[:, 0].reshape(p, g, -1)).reshape(p * g, 2)
        obs, got, _, _, now = games.step(actions)
        total += np.where(running, got[:, 0], 0.0)
        ticks += running
        ended = running & (now != 0)
        outcome[ended] = now[ended]
        running &= now == 0
    return total.reshape(p, g), outcome.reshape(p, g), ticks.reshape(p, g)


def play_split(mlp, thetas, seeds, scenario, threads, rewards=REWARDS):
    """play_batch over `threads` threads, the population split between them."""
    parts = [t for t in np.array_split(np.arange(len(thetas)), threads) if len(t)]
    if len(parts) == 1:
        return play_batch(mlp, thetas, seeds, scenario, rewards)
    with ThreadPoolExecutor(len(parts)) as pool:
        results = list(pool.map(lambda idx: play_batch(mlp, thetas[idx], seeds, scenario, rewards), parts))
    return tuple(np.concatenate([r[i] for r in results]) for i in range(3))


def pegsim_evader(seeds, scenario):
    """pegsim's own evader on the same games: outcomes [G]."""
    games = pegsim_env.VectorGames(len(seeds), roles=[], scenario=scenario, autoreset=False, seeds=seeds)
    games.reset()
    still = np.zeros((len(seeds), 4, 2))
    outcome = np.zeros(len(seeds), dtype=np.uint8)
    while (outcome == 0).any():
        _, _, _, _, now = games.step(still)
        outcome = np.where(outcome == 0, now, outcome)
    return outcome


def wilson(k, n, z=1.96):
    """The 95 % Wilson score interval of k successes in n."""
    if n == 0:
        return [0.0, 1.0]
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return [max(0.0, centre - half), min(1.0, centre + half)]


def rates(outcomes):
    n = len(outcomes)
    captured = int((outcomes == 1).sum())
    return {
        "games": n,
        "capture_rate": captured / n,
        "capture_95": wilson(captured, n),
        "escaped": int((outcomes == 2).sum()),
        "timeout": int((outcomes == 3).sum()),
    }


def train(args, log):
    mlp = policy.MLP(args.hidden)
    rng = np.random.default_rng(args.seed)
    mean = np.zeros(mlp.size)
    std = np.full(mlp.size, args.init_std)
    n_elite = max(1, int(round(args.population * args.elite)))
    rewards = dict(REWARDS, distance=args.distance)
    history = []
    for gen in range(args.generations):
        start = time.perf_counter()
        thetas = mean + std * rng.standard_normal((args.population, mlp.size))
        thetas[0] = mean  # the current mean is always a candidate
        seeds = [TRAIN_SEEDS + gen * args.games + i for i in range(args.games)]
        returns, outcomes, ticks = play_split(mlp, thetas, seeds, "paper", args.threads, rewards)
        score = returns.mean(axis=1)
        elite = thetas[np.argsort(-score)[:n_elite]]
        mean = elite.mean(axis=0)
        # Extra noise that shrinks over the run keeps the spread from collapsing early.
        std = elite.std(axis=0) + args.init_std * 0.2 * (1 - gen / max(1, args.generations))
        row = {
            "generation": gen,
            "best": float(score.max()),
            "mean": float(score.mean()),
            "capture_rate": float((outcomes == 1).mean()),
            "ticks": int(ticks.sum()),
            "seconds": round(time.perf_counter() - start, 2),
        }
        history.append(row)
        log(f"generation {gen}: best {row['best']:+.3f}, mean {row['mean']:+.3f}, "
            f"captured {row['capture_rate']:.0%} of {outcomes.size}, {row['ticks']} ticks in {row['seconds']} s")
    return mlp, mean, history


def evaluate(mlp, theta, n, strategies, threads, log):
    seeds = [HELD_OUT_SEEDS + i for i in range(n)]
    out = {}
    for strategy in strategies:
        scenario = _native.scenario_toml("paper", pursuers=strategy)
        # One policy on many games: the games, not the population, split over the threads.
        parts = [list(p) for p in np.array_split(seeds, threads) if len(p)]
        with ThreadPoolExecutor(len(parts)) as pool:
            played = list(pool.map(lambda part: play_batch(mlp, theta[None], part, scenario)[1][0], parts))
        mine = rates(np.concatenate(played))
        theirs = rates(pegsim_evader(seeds, scenario))
        out[strategy] = {"learned": mine, "pegsim_evader": theirs}
        log(f"against {strategy}: learned evader captured {mine['capture_rate']:.1%} "
            f"[{mine['capture_95'][0]:.1%}, {mine['capture_95'][1]:.1%}], pegsim's evader "
            f"{theirs['capture_rate']:.1%} [{theirs['capture_95'][0]:.1%}, {theirs['capture_95'][1]:.1%}] ({n} games)")
    return out


def play_one(path, seed):
    """One game in the env, the policy fed one observation at a time (as the process is)."""
    mlp, theta = policy.load(path)
    env = pegsim_env.parallel_env(seed=seed, roles=["evader"])
    obs, _ = env.reset()
    while env.agents:
        obs, *_ = env.step({"evader": np.array(mlp.act(theta, obs["evader"]))})
    return env.summary()


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--generations", type=int, default=30)
    ap.add_argument("--population", type=int, default=24)
    ap.add_argument("--games", type=int, default=4, help="training games per candidate and generation")
    ap.add_argument("--elite", type=float, default=0.25)
    ap.add_argument("--hidden", type=int, default=16)
    ap.add_argument("--init-std", type=float, default=0.5)
    ap.add_argument("--distance", type=float, default=0.2, help="weight of the distance shaping term")
    ap.add_argument("--seed", type=int, default=0, help="the search's own random seed")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--eval-games", type=int, default=200)
    ap.add_argument("--against", default="paper", help=f"pursuer strategies, comma-separated, or 'all' ({','.join(STRATEGIES)})")
    ap.add_argument("--out", default="policy.npz")
    ap.add_argument("--json", action="store_true", help="print one JSON report on stdout at the end")
    ap.add_argument("--play", type=int, metavar="SEED", help="play one game with --policy and print its summary")
    ap.add_argument("--policy", help="a policy file, for --play")
    args = ap.parse_args()

    if args.play is not None:
        print(json.dumps(play_one(args.policy, args.play)))
        return

    def log(line):
        print(line, file=sys.stderr if args.json else sys.stdout, flush=True)

    start = time.perf_counter()
    mlp, theta, history = train(args, log)
    trained_s = time.perf_counter() - start
    policy.save(args.out, theta, args.hidden, rewards=json.dumps(dict(REWARDS, distance=args.distance)), generations=args.generations)
    log(f"saved {args.out} ({mlp.size} parameters) after {trained_s:.0f} s")
    strategies = STRATEGIES if args.against == "all" else args.against.split(",")
    report = evaluate(mlp, theta, args.eval_games, strategies, args.threads, log)
    if args.json:
        first = report[strategies[0]]["learned"]
        print(json.dumps({"train_seconds": trained_s, "history": history, "against": report, "eval": first}))


if __name__ == "__main__":
    main()
