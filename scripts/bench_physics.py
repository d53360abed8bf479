"""Wheel-steps per second of the physics step: one wheel (floats) and a batch of 4096.

Prints medians over repeats and, with ``--json PATH``, writes them. A benchmark, not a
test: the machines are shared, so compare figures measured in the same run.
Run: ``python scripts/bench_physics.py [--batch 4096] [--json PATH]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

from tire_env.physics.wheel import WheelModel, _FrictionArrays, initial_state, step
from tire_env.surfaces import get_surface


def _time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def bench(batch: int, steps: int = 2000, repeats: int = 5) -> dict[str, float]:
    model = WheelModel.from_vehicle("passenger_car")
    surf = get_surface("dry_asphalt")
    dt = 1e-3

    def single() -> None:
        s = initial_state(27.0, model)
        for _ in range(steps):
            s, _ = step(s, 1200.0, 0.0, model, surf, dt)

    fr = _FrictionArrays(*(np.full(batch, getattr(surf, k)) for k in _FrictionArrays._fields))
    brake = np.full(batch, 1200.0)
    v0 = np.linspace(10.0, 40.0, batch)

    def batched() -> None:
        s = initial_state(v0, model)
        for _ in range(steps // 10):
            s, _ = step(s, brake, 0.0, model, fr, dt)

    t_single = _time(single, repeats)
    t_batch = _time(batched, repeats)
    return {
        "single_wheel_steps_per_s": steps / t_single,
        f"batch_{batch}_wheel_steps_per_s": batch * (steps // 10) / t_batch,
        "batch": batch,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=4096)
    parser.add_argument("--json", metavar="PATH")
    args = parser.parse_args()
    out = bench(args.batch)
    for k, v in out.items():
        print(f"{k:36s} {v:,.0f}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)


if __name__ == "__main__":
    main()
