"""Benchmark: steps per second of the Gymnasium environment (stitchsim/Stitch-v0).

One env: ``--episodes`` aim-policy episodes (``stitchsim.env.aim_policy``) on the scenario
(default the 10x10 object); per episode, steps / wall time of its ``step`` calls (the
reset, which builds the tissue model once per process, is timed apart). The vector env:
``gymnasium.vector.AsyncVectorEnv`` with ``--workers`` workers (default 2), the same
policy, steps of all workers per wall second, over ``--episodes`` chunks of one episode's
length each (the autoreset steps, which reset and do not turn the needle, are not
counted). Prints the medians, then where one episode's time goes: the insertion's own
timer (assembly, factorisation, triangular solves, matrix-free products, tip search),
the rest of the insertion step (Newton's and the loop's Python) and the env's own work
(clipping the action, the observation).

    python bench/env.py [SCENARIO.toml] [--episodes N] [--workers W] [--no-vector]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

import gymnasium
import numpy as np

import stitchsim.env
from stitchsim.env import ENV_ID, aim_policy

ROOT = Path(__file__).resolve().parents[1]


def _time_advance(insertion) -> list[float]:
    """Accumulate the wall time of ``insertion.advance`` (the insertion loop's step) into
    the returned one-element list."""
    spent = [0.0]
    advance = insertion.advance

    def timed():
        started = time.perf_counter()
        try:
            return advance()
        finally:
            spent[0] += time.perf_counter() - started

    insertion.advance = timed
    return spent


def one_env(scenario: str, episodes: int) -> tuple[list[float], float, dict[str, float]]:
    """(steps/s per episode, first reset's wall time, the last episode's time split)."""
    env = gymnasium.make(ENV_ID, scenario=scenario)
    started = time.perf_counter()
    observation, _ = env.reset(seed=0)
    first_reset = time.perf_counter() - started
    rates: list[float] = []
    split: dict[str, float] = {}
    for episode in range(episodes):
        if episode:
            observation, _ = env.reset(seed=episode)
        advancing = _time_advance(env.unwrapped.insertion)
        steps, started = 0, time.perf_counter()
        while True:
            observation, _, terminated, truncated, info = env.step(aim_policy(observation))
            steps += 1
            if terminated or truncated:
                break
        wall = time.perf_counter() - started
        rates.append(steps / wall)
        totals = dict(env.unwrapped.insertion.tissue.timer.totals)
        totals.pop("setup")
        env_own = wall - advancing[0]  # the env's own work: actions, observations
        split = {"wall": wall, "steps": steps, **totals, "env": env_own,
                 "rest": wall - sum(totals.values()) - env_own,
                 "exit_error_mm": info.get("exit_error_mm", float("nan"))}
    env.close()
    return rates, first_reset, split


def vector_env(scenario: str, episodes: int, workers: int, steps_per_chunk: int
               ) -> list[float]:
    """Steps (all workers) per wall second, per chunk of ``steps_per_chunk`` vector steps."""
    vector = gymnasium.vector.AsyncVectorEnv(
        [lambda: gymnasium.make(ENV_ID, scenario=scenario)] * workers)
    try:
        observations, _ = vector.reset(seed=list(range(workers)))
        resetting = np.zeros(workers, dtype=bool)
        rates = []
        for _ in range(episodes):
            counted, started = 0, time.perf_counter()
            for _ in range(steps_per_chunk):
                actions = np.stack([aim_policy(o) for o in observations])
                counted += int(np.sum(~resetting))
                observations, _, terminated, truncated, _ = vector.step(actions)
                resetting = terminated | truncated
            rates.append(counted / (time.perf_counter() - started))
    finally:
        vector.close()
    return rates


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default=str(stitchsim.env.DEFAULT_SCENARIO))
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--no-vector", action="store_true")
    args = parser.parse_args()
    print(f"{Path(args.scenario).name}, {os.cpu_count()} cores, load average "
          f"{os.getloadavg()[0]:.2f}, aim policy, {args.episodes} episodes")
    rates, first_reset, split = one_env(args.scenario, args.episodes)
    print(f"one env: median {statistics.median(rates):.2f} steps/s "
          f"(per episode: {', '.join(f'{r:.2f}' for r in rates)}); "
          f"first reset {first_reset:.2f} s")
    phases = ("assembly", "factorization", "solve", "matvec", "lm", "rest", "env")
    print(f"  last episode: {split['steps']} steps in {split['wall']:.2f} s, exit error "
          f"{split['exit_error_mm']:.4f} mm; "
          + ", ".join(f"{k} {split[k]:.2f} s ({100 * split[k] / split['wall']:.0f}%)"
                      for k in phases))
    if not args.no_vector:
        rates = vector_env(args.scenario, args.episodes, args.workers, split["steps"] + 1)
        print(f"vector env ({args.workers} workers, AsyncVectorEnv): median "
              f"{statistics.median(rates):.2f} steps/s "
              f"(per chunk: {', '.join(f'{r:.2f}' for r in rates)})")


if __name__ == "__main__":
    main()
