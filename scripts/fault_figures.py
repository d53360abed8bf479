"""Fault-detection figures: latency, and the estimates' errors during and after each fault.

    .venv/bin/python scripts/fault_figures.py [--json PATH] [--seeds 7,8,9]

The passenger car from 25 m/s on the default ("paper") sensor: a pid_slip stop on dry
asphalt with the fault at 0.4–1.0 s and a rule_based stop on snow with it at 1.0–2.0 s
(the cases of tests/test_reliability.py). Per fault and run, over the seeds: the latency
from the fault's start to the first step whose ``info["estimated"]["faults"]`` names what
it should (None: not detectable by design), then the largest relative speed error and the
largest absolute μ error from 0.5 s after the fault cleared until 3 m/s, and the largest
μ error while the fault is on.
"""

from __future__ import annotations

import argparse
import json
import math

import gymnasium as gym
import numpy as np

import tire_env  # noqa: F401  (registers the envs)
from agents.classical import make_controller
from tire_env.envs.faults import Fault

CASES: dict[str, tuple[dict, str | None]] = {
    "none": ({}, None),
    "dropout_tire": (dict(kind="dropout", sensor="tire_accel"), "tire_accel_missing"),
    "dropout_chassis": (dict(kind="dropout", sensor="chassis_accel"), "accel_missing"),
    "dropout_chassis_30pct": (dict(kind="dropout", sensor="chassis_accel", probability=0.3),
                              "accel_missing"),
    "dropout_encoder": (dict(kind="dropout", sensor="encoder"), "encoder_missing"),
    "dropout_torque": (dict(kind="dropout", sensor="torque"), "torque_missing"),
    "saturation_tire": (dict(kind="saturation", sensor="tire_accel"), None),
    "saturation_chassis": (dict(kind="saturation", sensor="chassis_accel"), None),
    "encoder_stuck": (dict(kind="encoder_stuck"), "encoder_stuck"),
    "missing_counts": (dict(kind="missing_counts"), "encoder_glitch"),
    "bias_step_+1": (dict(kind="bias_step", bias=1.0), "accel_inconsistent"),
    "bias_step_-0.5": (dict(kind="bias_step", bias=-0.5), "accel_inconsistent"),
    "bias_step_+3": (dict(kind="bias_step", bias=3.0), "accel_inconsistent"),
    "delay_encoder": (dict(kind="delay", sensor="encoder", delay=10), None),
    "delay_chassis": (dict(kind="delay", sensor="chassis_accel", delay=20), None),
    "delay_all": (dict(kind="delay", sensor="all", delay=5), None),
}
RUNS = (("dry_asphalt", "pid_slip", 0.4, 0.6), ("snow", "rule_based", 1.0, 1.0))


def one_stop(spec: dict, expected: str | None, run: tuple, seed: int) -> dict[str, float]:
    surface, controller, start, duration = run
    faults = [Fault(start=start, duration=duration, **spec)] if spec else None
    env = gym.make("tire_env/ABS-v0", surface=surface, initial_speed=25.0, faults=faults)
    ctrl = make_controller(controller, env)
    obs, info = env.reset(seed=seed)
    ctrl.reset()
    latency, after_v, after_mu, during_mu = math.nan, [], [], []
    while True:
        obs, _, term, trunc, info = env.step(ctrl.act(obs, info))
        e, t, now = info["estimated"], info["true"], info["time"]
        if start <= now < start + duration:
            during_mu.append(abs(e["mu"] - t["mu"]))
            if expected is not None and math.isnan(latency) and expected in e["faults"]:
                latency = now - start
        elif now >= start + duration + 0.5 and t["speed"] > 3.0:
            after_v.append(abs(e["speed"] - t["speed"]) / t["speed"])
            after_mu.append(abs(e["mu"] - t["mu"]))
        if term or trunc:
            break
    env.close()
    return {"latency_s": latency, "speed_after_pct": 100.0 * max(after_v, default=math.nan),
            "mu_after": max(after_mu, default=math.nan),
            "mu_during": max(during_mu, default=math.nan)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", default=None, metavar="PATH")
    ap.add_argument("--seeds", default="7,8,9")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    out: dict = {"sensor_realism": "paper", "seeds": seeds, "cases": {}}
    print(f"{'fault':24s} {'detected as':22s} {'latency ms':>10s} {'speed after %':>14s} "
          f"{'mu after':>9s} {'mu during':>10s}")
    for name, (spec, expected) in CASES.items():
        rows = [one_stop(spec, expected, run, s) for run in RUNS for s in seeds]
        lat = [r["latency_s"] for r in rows if not math.isnan(r["latency_s"])]
        agg = {"detected_as": expected,
               "latency_ms_max": 1000.0 * max(lat) if lat else None,
               "detected_fraction": len(lat) / len(rows) if expected else None,
               "speed_after_pct_max": float(np.nanmax([r["speed_after_pct"] for r in rows])),
               "mu_after_max": float(np.nanmax([r["mu_after"] for r in rows])),
               "mu_during_max": (float(np.nanmax([r["mu_during"] for r in rows]))
                                 if spec else None)}
        out["cases"][name] = agg
        lat_txt = "–" if agg["latency_ms_max"] is None else f"{agg['latency_ms_max']:.0f}"
        during = "–" if agg["mu_during_max"] is None else f"{agg['mu_during_max']:.3f}"
        print(f"{name:24s} {str(expected or '–'):22s} {lat_txt:>10s} "
              f"{agg['speed_after_pct_max']:14.2f} {agg['mu_after_max']:9.3f} {during:>10s}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2, sort_keys=True)
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
