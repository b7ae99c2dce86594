#!/usr/bin/env python3
"""The pegsim_env checks the suite runs (tests/python_env.rs runs each by name, in the project's
environment): `checks.py NAME [ARGS...]`. Each check raises (exit 1, with the traceback) when it
fails and prints what it found, as JSON when the Rust test reads it."""

import json
import sys
import time
import warnings

import numpy as np

import pegsim_env
from pegsim_env import layout


def parallel_api():
    """PettingZoo's own API test, on the env with every role a learner's, and on one learner
    pursuer among pegsim's with the Dict observation."""
    from pettingzoo.test import parallel_api_test

    with warnings.catch_warnings():
        # The test warns about what it cannot see (no state(), ...); the assertions are what count.
        warnings.simplefilter("ignore")
        parallel_api_test(pegsim_env.parallel_env(seed=3), num_cycles=600)
        parallel_api_test(pegsim_env.parallel_env(seed=4, roles=["p2"], observation="dict"), num_cycles=600)
    print("parallel_api_test passed")


def seed():
    """PettingZoo's seed test (same seed, same episode), and its converse here: another seed
    starts another game."""
    from pettingzoo.test import parallel_seed_test

    parallel_seed_test(lambda: pegsim_env.parallel_env(roles=["evader", "p1"]), num_cycles=300)
    env = pegsim_env.parallel_env(roles=["evader"])
    a, _ = env.reset(seed=1)
    b, _ = env.reset(seed=2)
    assert not np.array_equal(a["evader"], b["evader"]), "seeds 1 and 2 start the same game"
    print("parallel_seed_test passed")


def check_env():
    """Gymnasium's env checker on the single-agent wrapper: the evader and a pursuer, flat and
    Dict observations, rendering included."""
    from gymnasium.utils.env_checker import check_env as gym_check

    for role, observation in [("evader", "flat"), ("p1", "dict")]:
        env = pegsim_env.single_agent(role=role, seed=5, observation=observation, render_mode="rgb_array")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            gym_check(env, skip_render_check=False)
        env.close()
    print("check_env passed")


def hashes(*seeds):
    """Every role pegsim's, played through the ParallelEnv: each seed's summary, as JSON."""
    out = {}
    for s in seeds:
        env = pegsim_env.parallel_env(seed=int(s), roles=[])
        env.reset()
        steps = 0
        while env.outcome == "running":
            env.step({})
            steps += 1
        summary = env.summary()
        assert summary["ticks"] == steps == env.tick, (summary, steps)
        out[s] = summary
    print(json.dumps(out))


def same_observation():
    """The env's flat observation of every agent, tick after tick, is `layout.flatten` of the
    protocol's Observation bytes as pegsim_agent decodes them from shared memory."""
    from pegsim_agent import Observation

    env = pegsim_env.parallel_env(seed=7)
    obs, _ = env.reset()
    rng = np.random.default_rng(0)
    compared = seen = 0
    while env.agents and compared < 4 * 400:
        for agent in env.agents:
            decoded = Observation.from_buffer_copy(env.observation_bytes(agent))
            assert np.array_equal(obs[agent], layout.flatten(decoded)), (agent, env.tick)
            d = layout.to_dict(obs[agent])
            assert d["tick"][0] == decoded.tick == env.tick
            seen += int(d["robots"][0::5].sum())
            compared += 1
        obs, *_ = env.step({a: rng.uniform(-0.5, 0.5, 2) for a in env.agents})
    # Robots came into each other's sensing range, so the seen-robot fields were compared too.
    assert seen > 0, "no robot ever in range: the robots fields were not exercised"
    print(json.dumps({"compared": compared, "seen": seen}))


def vector():
    """The vectorised API plays, slot by slot, the game the ParallelEnv plays with the same
    seed and actions (trajectory hash), and resets a finished slot to its next seed."""
    n, first_seed = 3, 20
    games = pegsim_env.VectorGames(n, roles=["evader"], seed=first_seed)
    obs = games.reset()
    envs = [pegsim_env.parallel_env(seed=first_seed + i, roles=["evader"]) for i in range(n)]
    for env in envs:
        env.reset()
    # A fixed, seed-independent evader: turn gently, full speed (deterministic actions).
    actions = np.zeros((n, 4, 2))
    actions[:, 0] = [0.5, 0.42]
    ended = [None] * n
    while any(e is None for e in ended):
        obs, rewards, terminated, truncated, outcome = games.step(actions)
        for i, env in enumerate(envs):
            if ended[i] is not None:
                continue
            o, r, term, trunc, _ = env.step({"evader": actions[i, 0]})
            assert r["evader"] == rewards[i, 0], (i, r, rewards[i])
            assert bool(terminated[i]) == term["evader"] and bool(truncated[i]) == trunc["evader"]
            if outcome[i] != 0:
                ended[i] = env.summary()
                assert games.seed_of(i) == first_seed + i + n, "the slot's next seed"
                assert obs[i, 0, layout.SLICES["tick"]][0] == 0, "the next game's first observation"
            else:
                np.testing.assert_array_equal(obs[i, 0], o["evader"])
    print(json.dumps({str(first_seed + i): e["trajectory_hash"] for i, e in enumerate(ended)}))


def gil():
    """VectorGames.step releases the GIL: with the interpreter's thread switching turned off,
    another Python thread can run only while the running one lets go of the GIL, so a counter
    that thread bumps moves during a step only if the step let go. (Tried on up to 50 long
    steps, since the other thread also needs the kernel to run it meanwhile; without the
    release it never moves.)"""
    import threading

    games = pegsim_env.VectorGames(2000, roles=[], seed=1)
    games.reset()
    actions = np.zeros((2000, 4, 2))
    counter = [0]
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            counter[0] += 1
            time.sleep(0)  # hand the GIL back, so the main thread gets it after each step

    sys.setswitchinterval(1000.0)
    worker = threading.Thread(target=spin)
    worker.start()
    moved = 0
    try:
        for tries in range(1, 51):
            before = counter[0]
            games.step(actions)
            if counter[0] != before:
                moved = tries
                break
    finally:
        stop.set()
        sys.setswitchinterval(0.005)
        worker.join()
    assert moved, "another thread never ran during a step: the GIL was held"
    print(json.dumps({"moved_on_try": moved}))


def picture_and_mcap(path, seed):
    """render() draws the robots; write_mcap writes the whole episode (all roles pegsim's, so
    the Rust test can compare it with `pegsim sim --record x.mcap`'s file)."""
    env = pegsim_env.parallel_env(seed=2, roles=["evader"], render_mode="rgb_array", record=True)
    env.reset()
    first = env.render()
    assert first.shape == (400, 480, 3) and first.dtype == np.uint8, first.shape
    colours = {tuple(c) for c in first.reshape(-1, 3)}
    assert (215, 40, 40) in colours, "the evader's colour"
    for _ in range(200):
        env.step({"evader": np.array([0.5, 0.5])})
    assert not np.array_equal(first, env.render()), "the picture follows the game"
    full = pegsim_env.parallel_env(seed=int(seed), roles=[], record=True)
    full.reset()
    while full.outcome == "running":
        full.step({})
    full.write_mcap(path)
    print(json.dumps(full.summary()))


if __name__ == "__main__":
    globals()[sys.argv[1]](*sys.argv[2:])
