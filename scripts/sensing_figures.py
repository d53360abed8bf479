"""Figures of the in-tire load estimate in the envs, on the default ("paper") sensor.

    .venv/bin/python scripts/sensing_figures.py [--json PATH] [--seeds N]

* ``rates``: the passenger car rolling freely at 50 km/h for 1.5 s at each sample rate
  of 250 Hz–20 kHz (control at 50 Hz for 250 Hz, else 100 Hz), with the shipped family's
  network for that rate: the relative load error at the end, per seed, and its largest
  magnitude.
* ``abs_stop``: pid_slip ABS stops from 50 km/h on dry asphalt, estimated observations:
  the control steps after the first revolution that carry a load from the tire, the
  median and 90th percentile of the load error over them, the largest speed change
  (``load_speed_change``) of a revolution used.

docs/intelligent-tire.md describes the sensor and the estimator; the results command of
the docs reads the JSON.
"""

from __future__ import annotations

import argparse
import json

import gymnasium as gym
import numpy as np

import tire_env  # noqa: F401  (registers the envs)
from agents.classical import make_controller
from estimators.load_net import family_rate

RATES = (250.0, 500.0, 1000.0, 2000.0, 5000.0, 10000.0, 20000.0)


def steady_run(rate: float, seed: int, *, realism: str = "paper") -> dict[str, float]:
    """Free rolling at 50 km/h for 1.5 s: the relative load error [-] at the end, the
    revolutions used and whether the load came from the tire (else: the prior)."""
    control = 50.0 if rate == 250.0 else 100.0
    env = gym.make("tire_env/ABS-v0", initial_speed=50 / 3.6, sensor_rate_hz=rate,
                   control_rate_hz=control, sensor_realism=realism)
    _, info = env.reset(seed=seed)
    for _ in range(int(1.5 * control)):
        _, _, _, _, info = env.step(np.array([-1.0], dtype=np.float32))
    env.close()
    est = info["estimated"]
    return {"error": float(est["normal_load"] / info["true"]["normal_load"] - 1.0),
            "revolutions": int(est["revolutions"]), "valid": bool(est["valid_load"])}


def abs_stop(seed: int) -> dict[str, float]:
    """Tire-load coverage and error of one pid_slip stop from 50 km/h, dry asphalt."""
    env = gym.make("tire_env/ABS-v0", initial_speed=50 / 3.6, surface="dry_asphalt")
    ctrl = make_controller("pid_slip", env)
    obs, info = env.reset(seed=seed)
    ctrl.reset()
    steps, first, errs, change = 0, None, [], 0.0
    while True:
        obs, _, term, trunc, info = env.step(ctrl.act(obs, info))
        steps += 1
        est = info["estimated"]
        if est["revolutions"] >= 1:
            first = steps if first is None else first
            errs.append(abs(est["normal_load"] / info["true"]["normal_load"] - 1.0))
            change = max(change, float(est["load_speed_change"]))
        if term or trunc:
            break
    env.close()
    after = steps - first + 1 if first is not None else 0
    return {"steps": steps, "first_revolution_step": first or 0,
            "coverage_after_first": len(errs) / after if after else 0.0,
            "median_error_pct": 100.0 * float(np.median(errs)) if errs else float("nan"),
            "p90_error_pct": 100.0 * float(np.percentile(errs, 90)) if errs else float("nan"),
            "revolutions": int(info["estimated"]["revolutions"]),
            "largest_speed_change": change}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", default=None, metavar="PATH")
    ap.add_argument("--seeds", type=int, default=4)
    args = ap.parse_args()
    seeds = range(args.seeds)
    out: dict = {"sensor_realism": "paper", "rates": [], "abs_stop": []}
    print(f"{'rate Hz':>8s} {'network Hz':>10s} {'max |err| %':>12s}  per seed %")
    for rate in RATES:
        errs = [steady_run(rate, s)["error"] for s in seeds]
        row = {"sample_rate_hz": rate, "network_rate_hz": family_rate(rate),
               "errors_pct": [100.0 * e for e in errs],
               "max_abs_error_pct": 100.0 * max(abs(e) for e in errs)}
        out["rates"].append(row)
        print(f"{rate:8g} {row['network_rate_hz']:10g} {row['max_abs_error_pct']:12.2f}  "
              + " ".join(f"{e:+.2f}" for e in row["errors_pct"]))
    for s in seeds:
        row = abs_stop(s)
        out["abs_stop"].append(row)
        print(f"ABS stop seed {s}: tire load on {100 * row['coverage_after_first']:.0f} % of "
              f"the steps after the first revolution (step {row['first_revolution_step']} of "
              f"{row['steps']}), median error {row['median_error_pct']:.2f} %, p90 "
              f"{row['p90_error_pct']:.2f} %, largest speed change "
              f"{row['largest_speed_change']:.2f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2, sort_keys=True)
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
