"""Control steps per second of ``tire_env/ABS-v0`` (estimated and true observations),
with ``CartPole-v1`` measured in the same run as the reference, and a cProfile.

A benchmark, not a test: the machines are shared and noisy, so every figure is the
median of several repeats and the ratios to CartPole are what compares across runs.
Run: ``python scripts/profile_env.py [--steps 2000] [--repeats 5] [--profile estimated]
[--top 30] [--json PATH]``.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import pstats
import statistics
import time
from typing import Any

import gymnasium as gym
import numpy as np

import tire_env  # noqa: F401  (registers the ids)

CASES: dict[str, tuple[str, dict[str, Any]]] = {
    "cartpole": ("CartPole-v1", {}),
    "estimated": ("tire_env/ABS-v0", {}),
    "true": ("tire_env/ABS-v0", {"observation": "true"}),
}


def _actions(env: gym.Env, n: int, seed: int = 0) -> list[Any]:
    """A fixed, seeded action sequence (a braking policy that varies the command)."""
    rng = np.random.default_rng(seed)
    if isinstance(env.action_space, gym.spaces.Discrete):
        return [int(a) for a in rng.integers(0, env.action_space.n, size=n)]
    return [np.array([a], dtype=np.float32) for a in rng.uniform(-0.2, 0.6, size=n)]


def _run(env: gym.Env, actions: list[Any], seed: int) -> None:
    env.reset(seed=seed)
    for k, a in enumerate(actions):
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset(seed=seed + k + 1)


def steps_per_second(case: str, steps: int, repeats: int) -> float:
    env_id, kwargs = CASES[case]
    env = gym.make(env_id, **kwargs)
    actions = _actions(env, steps)
    _run(env, actions[:50], 0)  # warm-up: caches, lazy imports
    rates = []
    for r in range(repeats):
        t0 = time.perf_counter()
        _run(env, actions, r)
        rates.append(steps / (time.perf_counter() - t0))
    env.close()
    return statistics.median(rates)


def profile(case: str, steps: int, top: int) -> None:
    env_id, kwargs = CASES[case]
    env = gym.make(env_id, **kwargs)
    actions = _actions(env, steps)
    _run(env, actions[:50], 0)
    pr = cProfile.Profile()
    pr.enable()
    _run(env, actions, 0)
    pr.disable()
    env.close()
    print(f"\n--- cProfile of {steps} steps, {case} (tottime) ---")
    pstats.Stats(pr).strip_dirs().sort_stats("tottime").print_stats(top)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--profile", choices=[*CASES, "none"], default="estimated")
    ap.add_argument("--top", type=int, default=30)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    # interleave the cases over the repeats so load changes hit them alike
    samples: dict[str, list[float]] = {c: [] for c in CASES}
    for _ in range(args.repeats):
        for c in CASES:
            n = args.steps * (10 if c == "cartpole" else 1)
            samples[c].append(steps_per_second(c, n, 1))
    res = {c: statistics.median(v) for c, v in samples.items()}
    ref = res["cartpole"]
    for c, v in res.items():
        print(f"{c:>10}: {v:10.0f} steps/s  (median of {args.repeats}; "
              f"{v / ref:.4f} × CartPole; spread {min(samples[c]):.0f}–{max(samples[c]):.0f})")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"steps_per_s": res, "samples": samples}, fh, indent=2)
    if args.profile != "none":
        profile(args.profile, args.steps, args.top)


if __name__ == "__main__":
    main()
