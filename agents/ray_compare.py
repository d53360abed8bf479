"""``tire-env compare --ray``: the scenario grid as Ray tasks, row for row the serial run.

    tire-env compare --ray                       # a local Ray instance (all CPUs)
    tire-env compare --ray --address auto        # the cluster `ray start` runs here

The grid is cut into units — one (observation mode, surface, speed) scenario with every
controller and episode — in the serial order of :func:`agents.evaluate.compare`, and the
units into chunks of consecutive units; each chunk is one Ray task (one CPU) that runs
its units through :func:`agents.evaluate.compare` itself, so a row is computed by the
same code from the same seeds as in the serial run, and the chunks' rows, concatenated in
order, are the serial rows exactly (``tests/test_ray.py`` compares the JSON rows).
The native vector env is not used here: it agrees with the single env to round-off
(``tests/test_vector.py``), not bit for bit, and these rows must be identical.

A policy file given with ``policy_path`` is read here and shipped to the tasks as bytes
(so the nodes of a cluster need not see the driver's files); the shipped policy of the
package is loaded by each worker from its own installation. See docs/distributed.md.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents import evaluate

TASKS_PER_CPU = 16
"""Tasks per CPU before units are chunked: a task costs its env and controllers (the
worker process, and its imports, are reused by the next task), and a stop lasts from
~1 s (dry asphalt, 50 km/h) to a minute (ice, 100 km/h), so small tasks keep the CPUs
busy to the end."""
Unit = tuple[str, str, float]
"""(observation mode, surface label, initial speed [km/h])."""


def units(surfaces: Sequence[str], speeds_kmh: Sequence[float],
          observations: Sequence[str]) -> list[Unit]:
    """The grid's units in the order :func:`agents.evaluate.compare` runs them."""
    return [(o, s, float(v)) for o in observations for s in surfaces for v in speeds_kmh]


def chunks(items: Sequence[Unit], size: int) -> list[list[Unit]]:
    """Consecutive runs of ``size`` units (the last may be shorter)."""
    return [list(items[i:i + size]) for i in range(0, len(items), size)]


def run_units(work: Sequence[Unit], controllers: Sequence[str], *, episodes: int, seed: int,
              policy: tuple[str, bytes, bytes] | None, vehicle: str, keep_traces: bool,
              task: str) -> tuple[list[dict[str, Any]], dict[tuple, dict[str, np.ndarray]]]:
    """One chunk: each unit through :func:`agents.evaluate.compare` (what a Ray task
    runs). ``policy``: (file name, zip bytes, JSON bytes) of the policy to load, or None
    for the shipped one."""
    rows: list[dict[str, Any]] = []
    traces: dict[tuple, dict[str, np.ndarray]] = {}
    with tempfile.TemporaryDirectory(prefix="tire-env-policy-") as tmp:
        policy_path = None
        if policy is not None:
            name, zip_bytes, json_bytes = policy
            policy_path = str(Path(tmp) / name)
            Path(policy_path).write_bytes(zip_bytes)
            Path(policy_path).with_suffix(".json").write_bytes(json_bytes)
        for obs_mode, label, v_kmh in work:
            r, t = evaluate.compare(controllers, [label], [v_kmh], [obs_mode],
                                    episodes=episodes, seed=seed, policy_path=policy_path,
                                    vehicle=vehicle, keep_traces=keep_traces, task=task)
            rows.extend(r)
            traces.update(t)
    return rows, traces


def _read_policy(policy_path: str | None) -> tuple[str, bytes, bytes] | None:
    if policy_path is None:
        return None
    path = Path(policy_path)
    if not path.is_file():
        raise FileNotFoundError(f"policy file {str(path)!r} does not exist")
    meta = path.with_suffix(".json")
    if not meta.is_file():
        raise ValueError(f"policy {str(path)!r} has no metadata file {meta.name!r} beside it")
    return path.name, path.read_bytes(), meta.read_bytes()


def compare_ray(controllers: Sequence[str], surfaces: Sequence[str] | None = None,
                speeds_kmh: Sequence[float] | None = None,
                observations: Sequence[str] = ("estimated",), *, episodes: int = 1,
                seed: int = 0, policy_path: str | None = None, vehicle: str = "passenger_car",
                keep_traces: bool = False, progress: Callable[[str], None] | None = None,
                task: str = "abs", address: str | None = None, num_cpus: int | None = None,
                chunk: int | None = None
                ) -> tuple[list[dict[str, Any]], dict[tuple, dict[str, np.ndarray]]]:
    """:func:`agents.evaluate.compare` as Ray tasks; the same rows in the same order.

    Args:
        controllers, surfaces, speeds_kmh, observations, episodes, seed, policy_path,
            vehicle, keep_traces, task: as :func:`agents.evaluate.compare`.
        progress: called with one line per finished chunk.
        address: the Ray cluster ("auto" or host:port); None: a local instance with
            ``num_cpus`` CPUs (None: all) — or the instance this process already runs.
        chunk: units per task (None: one, up to :data:`TASKS_PER_CPU` tasks per CPU of
            the instance; more units are shared out into that many tasks).
    """
    from agents.ray_train import init_ray

    suite = evaluate.get_suite(task)
    surfaces = list(suite.surfaces if surfaces is None else surfaces)
    speeds_kmh = list(suite.speeds_kmh if speeds_kmh is None else speeds_kmh)
    for s in surfaces:  # bad input fails here, before Ray starts
        evaluate.parse_surface(s, task=task)
    lo, hi = suite.speed_limits_kmh
    for v in speeds_kmh:
        if not (isinstance(v, int | float) and math.isfinite(v) and lo <= v <= hi):
            raise ValueError(f"speed {v!r} km/h is not valid for the {task} task; "
                             f"allowed [{lo:g}, {hi:g}]")
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes={episodes!r} must be a positive integer")
    if chunk is not None and (isinstance(chunk, bool) or not isinstance(chunk, int)
                              or chunk < 1):
        raise ValueError(f"chunk={chunk!r} must be a positive integer")
    policy = _read_policy(policy_path)
    grid = units(surfaces, speeds_kmh, observations)
    started = init_ray(address, num_cpus)
    try:
        import ray

        cpus = max(int(ray.cluster_resources().get("CPU", 1)), 1)
        size = chunk or max(1, math.ceil(len(grid) / (TASKS_PER_CPU * cpus)))
        remote = ray.remote(num_cpus=1)(run_units)
        policy_ref = ray.put(policy)
        parts = chunks(grid, size)
        refs = [remote.remote(part, list(controllers), episodes=episodes, seed=seed,
                              policy=policy_ref, vehicle=vehicle, keep_traces=keep_traces,
                              task=task) for part in parts]
        rows: list[dict[str, Any]] = []
        traces: dict[tuple, dict[str, np.ndarray]] = {}
        for k, (ref, part) in enumerate(zip(refs, parts, strict=True)):
            r, t = ray.get(ref)
            rows.extend(r)
            traces.update(t)
            if progress:
                progress(f"chunk {k + 1}/{len(parts)}: {len(part)} scenario(s), "
                         f"{len(r)} episodes")
    finally:
        if started:
            import ray

            ray.shutdown()
    return rows, traces
