"""The load estimate's scatter per revolution, and the error of each load window, at one
sensor rate: the measurement behind :func:`estimators.pipeline.load_window_for`.

    .venv/bin/python scripts/load_window.py --rate 500 [--seeds 12] [--json PATH]

The car rolls free at 50 km/h on dry asphalt for 3 s per seed (estimated observations,
the "paper" sensor, the rate's shipped network). Every revolution's load (the network
on that revolution's patch length and speed) is recorded; the script prints their mean
and standard deviation relative to the true load, then for windows of 3–16 revolutions
the largest and the 95th-percentile error of their trimmed mean (without the lowest
and the highest, as the estimator takes it) over every full window of every run, and
the largest error of the env's own estimate after 1.5 s.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

WINDOWS = (3, 5, 8, 12, 16)


def run(rate: float, seeds: int) -> dict:
    import gymnasium as gym

    import tire_env  # noqa: F401
    from estimators.pipeline import _trimmed_mean

    runs, at_15 = [], []
    for seed in range(seeds):
        env = gym.make("tire_env/ABS-v0", initial_speed=50 / 3.6, sensor_rate_hz=rate)
        env.reset(seed=seed)
        pipe = env.unwrapped.sensing.pipeline
        loads, last = [], None
        for k in range(300):
            _, _, _, _, info = env.step(np.array([-1.0], np.float32))  # no brake
            rev = pipe.last_revolution
            if rev is not None and rev != last:
                loads.append(rev[2])
                last = rev
            if k == 149:
                at_15.append(info["estimated"]["normal_load"] / info["true"]["normal_load"] - 1)
        runs.append(np.array(loads) / info["true"]["normal_load"] - 1.0)
    every = np.concatenate(runs)
    out = {"rate_hz": rate, "seeds": seeds, "revolutions": int(every.size),
           "per_revolution_mean_pct": 100 * float(every.mean()),
           "per_revolution_sd_pct": 100 * float(every.std()),
           "env_estimate_at_1_5_s_max_pct": 100 * float(np.max(np.abs(at_15))), "windows": {}}
    for w in WINDOWS:
        errs = np.abs([_trimmed_mean(e[i - w:i].tolist()) for e in runs
                       for i in range(w, len(e) + 1)])
        out["windows"][w] = {"max_pct": 100 * float(errs.max()),
                             "p95_pct": 100 * float(np.percentile(errs, 95))}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rate", type=float, default=500.0, help="sensor rate [Hz]")
    ap.add_argument("--seeds", type=int, default=12)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    res = run(args.rate, args.seeds)
    print(f"{args.rate:g} Hz, {res['revolutions']} revolutions over {args.seeds} seeds: "
          f"per revolution {res['per_revolution_mean_pct']:+.2f} % mean, "
          f"{res['per_revolution_sd_pct']:.2f} % sd")
    for w, r in res["windows"].items():
        print(f"  window {w:2d}: max {r['max_pct']:.2f} %, p95 {r['p95_pct']:.2f} %")
    print(f"  the env's estimate after 1.5 s: max {res['env_estimate_at_1_5_s_max_pct']:.2f} %")
    if args.json:
        args.json.write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
