"""One scoring of an episode for every evaluator (``compare`` and the RL evaluation).

The env reports ``info["episode_metrics"]`` when an episode ends (terminated, or
truncated by the env's own time limit), with −1 for a figure it could not compute.
:func:`score_episode` turns that into the row both evaluators use: ``None`` for what is
not defined (JSON ``null``), and for an episode that did not finish — a stop cut by the
time limit, or a launch that never reached its target speed — no stopping distance,
launch or stopping time and no efficiency: the distance at the cut is not a stopping
distance. ``finished`` says which it was.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym

UNFINISHED_UNDEFINED = ("stopping_distance", "stopping_time", "launch_time", "efficiency")
"""Figures an episode that did not finish does not have."""


def score_episode(env: gym.Env, info: dict[str, Any], terminated: bool) -> dict[str, Any]:
    """The metrics of the episode that just ended in ``env`` (its last step's ``info`` and
    ``terminated`` flag), with ``None`` for undefined figures and ``finished``."""
    raw = info.get("episode_metrics") or env.unwrapped._episode_metrics()
    finished = bool(terminated) and raw.get("finished", 1.0) == 1.0
    out: dict[str, Any] = {}
    for key, value in raw.items():
        if key == "finished":
            continue
        v = float(value)
        out[key] = v if math.isfinite(v) and v >= 0.0 else None  # −1: not computed
    if not finished:
        out.update(dict.fromkeys(k for k in UNFINISHED_UNDEFINED if k in out))
    out["finished"] = finished
    return out


def efficiency_or_zero(metrics: dict[str, Any]) -> float:
    """The efficiency for ranking models: an episode without one (it did not finish)
    counts as 0, the worst."""
    eff = metrics.get("efficiency")
    return 0.0 if eff is None else float(eff)
