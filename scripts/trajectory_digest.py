"""Digests of a few env trajectories, pinned by tests/test_references.py.

Each case runs one configuration from a fixed seed with a fixed action sequence (drawn
from its own generator) and hashes the rounded trajectory — observations, rewards, flags
and the true and estimated states of every step — with SHA-256. Values are rounded to
10 significant digits, so the digest holds the physics and the estimators to ~1e-10 and
is blind to the last bits a different libm may give.

    PYTHONPATH=. python scripts/trajectory_digest.py           # print {case: digest} (JSON)
    PYTHONPATH=. python scripts/trajectory_digest.py --write   # re-pin tests/data/...json

Re-pin only after a deliberate change of the physics, sensors or estimators, and say in
the commit which change moved the trajectories.
"""

from __future__ import annotations

import argparse
import hashlib
import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import tire_env  # noqa: F401  (registers the ids)
from tire_env.physics.road_profile import Bump, RoadProfile, RoughRoad
from tire_env.surfaces import Road

PINNED = Path(__file__).resolve().parents[1] / "tests" / "data" / "trajectory_digests.json"


def _rough_profile() -> RoadProfile:
    rough = RoughRoad.iso8608("B", np.random.default_rng(2), start=1.0, length=30.0)
    return RoadProfile(rough=(rough,), bumps=(Bump(position=8.0, height=0.02, length=0.6),))


# name -> (env id, env kwargs factory, reset seed, action seed, steps)
CASES: dict[str, tuple[str, Any, int, int, int]] = {
    "abs_estimated_randomized": (
        "tire_env/ABS-v0", lambda: {"randomize": True}, 7, 0, 120),
    "abs_mu_jump_gnss_faults": (
        "tire_env/ABS-v0", lambda: {"road": Road.mu_jump("dry_asphalt", "ice", 15.0),
                                    "gnss": True, "faults": "random"}, 3, 1, 120),
    "abs_multibody_rough_both": (
        "tire_env/ABS-v0", lambda: {"world": "multibody", "observation": "both",
                                    "road_profile": _rough_profile()}, 5, 2, 60),
    "traction_estimated": (
        "tire_env/Traction-v0", lambda: {}, 11, 3, 120),
}

_TRUE = ("speed", "wheel_speed", "slip", "normal_load", "mu", "distance")
_EST = ("speed", "slip", "mu", "normal_load")


def _fmt(x: Any) -> str:
    return f"{float(x):.10g}"


def digest(name: str) -> str:
    """SHA-256 of the rounded trajectory of case ``name``."""
    env_id, kwargs, seed, action_seed, steps = CASES[name]
    env = gym.make(env_id, **kwargs())
    actions = np.random.default_rng(action_seed).uniform(-1.0, 1.0, size=(steps, 1))
    h = hashlib.sha256()

    def row(obs: np.ndarray, info: dict[str, Any], *rest: Any) -> None:
        parts = [_fmt(v) for v in obs] + [_fmt(v) for v in rest]
        parts += [_fmt(info["true"][k]) for k in _TRUE]
        parts += [_fmt(info["estimated"][k]) for k in _EST]
        h.update((" ".join(parts) + "\n").encode())

    obs, info = env.reset(seed=seed)
    row(obs, info)
    for a in actions.astype(np.float32):
        obs, reward, term, trunc, info = env.step(a)
        row(obs, info, reward, term, trunc)
        if term or trunc:
            break
    env.close()
    return h.hexdigest()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true",
                        help=f"write the digests to {PINNED.relative_to(PINNED.parents[2])}")
    args = parser.parse_args(argv)
    out = {name: digest(name) for name in CASES}
    text = json.dumps(out, indent=2, sort_keys=True) + "\n"
    if args.write:
        PINNED.parent.mkdir(parents=True, exist_ok=True)
        PINNED.write_text(text)
    print(text, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
