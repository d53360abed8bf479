"""Physics steps per second of the multibody (pymunk half-car) world.

Scenarios: the passenger car braking on a flat road, the car rolling over an ISO 8608
class B rough road with bumps, and the robot braking. Each figure is the median over
repeats of a run of ``--steps`` physics steps (1 ms each); "control steps/s" divides by
the 10 physics steps of one 10 ms control step (the world alone, no sensors or
estimators). Prints the figures and, with ``--json PATH``, writes them. A benchmark, not
a test: the machines are shared, so compare figures measured in the same run.
Run: ``python scripts/bench_multibody.py [--steps 20000] [--json PATH]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

from tire_env.physics.multibody import MultibodyWorld
from tire_env.physics.road_profile import Bump, RoadProfile, RoughRoad
from tire_env.physics.wheel import WheelModel, initial_state, step
from tire_env.surfaces import get_surface

PHYSICS_PER_CONTROL = 10


def _rate(world: MultibodyWorld, speed: float, brake: float, steps: int, repeats: int
          ) -> float:
    times = []
    for _ in range(repeats):
        world.reset(speed)
        t0 = time.perf_counter()
        for _ in range(steps):
            world.step(brake, 0.0)
        times.append(time.perf_counter() - t0)
    return steps / statistics.median(times)


def bench(steps: int = 20_000, repeats: int = 5) -> dict[str, float]:
    rough = RoadProfile(
        rough=(RoughRoad.iso8608("B", np.random.default_rng(0), length=1000.0),),
        bumps=tuple(Bump(position=20.0 + 40.0 * i, height=0.02, length=0.5) for i in range(20)))
    out = {
        "car_flat_braking": _rate(MultibodyWorld("passenger_car", "dry_asphalt"), 30.0,
                                  300.0, steps, repeats),
        "car_rough_road": _rate(MultibodyWorld("passenger_car", "dry_asphalt", rough), 30.0,
                                0.0, steps, repeats),
        "robot_braking": _rate(MultibodyWorld("robot", "wet_asphalt"), 1.3, 0.5, steps,
                               repeats),
    }
    model = WheelModel.from_vehicle("passenger_car")
    surf = get_surface("dry_asphalt")

    def quasi_static() -> None:
        s = initial_state(30.0, model)
        for _ in range(steps):
            s, _ = step(s, 300.0, 0.0, model, surf, 1e-3)

    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        quasi_static()
        times.append(time.perf_counter() - t0)
    result: dict[str, float] = {}
    for name, rate in out.items():
        result[f"{name}_physics_steps_per_s"] = rate
        result[f"{name}_control_steps_per_s"] = rate / PHYSICS_PER_CONTROL
    result["quasi_static_physics_steps_per_s"] = steps / statistics.median(times)
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json", metavar="PATH")
    args = parser.parse_args()
    out = bench(args.steps, args.repeats)
    for k, v in out.items():
        print(f"{k:44s} {v:>10,.0f}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)


if __name__ == "__main__":
    main()
