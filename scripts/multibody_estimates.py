"""Estimation accuracy in the multibody world beside the quasi-static one.

    .venv/bin/python scripts/multibody_estimates.py [--json PATH] [--quick]

Two studies, figures printed and optionally written as JSON:

* ``stops``: oracle ABS stops (``agents.classical`` "oracle": true slip at the true
  peak, so both worlds brake alike) on dry asphalt, wet asphalt and snow from 100 and
  50 km/h, ``observation="both"``, seed 0, default sensor noise. Per stop: the largest
  speed error |v̂ − v| [m/s] and as % of v₀, and while v > 1 m/s the RMS and largest μ
  error |μ̂ − μ| and the RMS load error |F̂z − Fz| [N] of every control step.
* ``loads``: the half car coasting (brake released) at 50 km/h over one cosine bump
  (3 cm high, 2 m long: about one revolution of the tire) and over 150 m of ISO 8608
  class-B road. Per revolution the load network's estimate is compared with the true
  load averaged over that revolution (and with the true load at the middle of the
  revolution window, when the sensor is in the patch): RMS and largest error in N
  and in % of the static load.
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

import gymnasium as gym
import numpy as np

import tire_env  # noqa: F401  (registers the envs)
from agents.classical import make_controller
from tire_env.physics.road_profile import Bump, RoadProfile, RoughRoad

SURFACES = ("dry_asphalt", "wet_asphalt", "snow")
SPEEDS_KMH = (100.0, 50.0)


def stop_figures(world: str, surface: str, speed_kmh: float, seed: int = 0
                 ) -> dict[str, float]:
    """Estimation errors of one oracle ABS stop (module docstring)."""
    v0 = speed_kmh / 3.6
    env = gym.make("tire_env/ABS-v0", world=world, observation="both", surface=surface,
                   initial_speed=v0)
    obs, info = env.reset(seed=seed)
    ctrl = make_controller("oracle", env)
    ctrl.reset()
    rows = []
    done = False
    while not done:
        obs, _, term, trunc, info = env.step(ctrl.act(obs, info))
        done = term or trunc
        t, e = info["true"], info["estimated"]
        rows.append((t["speed"], e["speed"], t["mu"], e["mu"], t["normal_load"],
                     e["normal_load"]))
    env.close()
    r = np.array(rows)
    dv = np.abs(r[:, 1] - r[:, 0])
    moving = r[:, 0] > 1.0
    dmu = np.abs(r[moving, 3] - r[moving, 2])
    dfz = r[moving, 5] - r[moving, 4]
    return {"speed_error_max": float(dv.max()),
            "speed_error_max_pct_v0": float(100.0 * dv.max() / v0),
            "mu_error_rms": float(np.sqrt(np.mean(dmu ** 2))),
            "mu_error_max": float(dmu.max()),
            "load_error_rms": float(np.sqrt(np.mean(dfz ** 2))),
            "steps": len(rows)}


def load_profile(kind: str, seed: int = 7) -> RoadProfile:
    """The road of the ``loads`` study: "bump" or "rough" (class B)."""
    if kind == "bump":
        return RoadProfile(bumps=(Bump(position=12.0, height=0.03, length=2.0),))
    if kind == "rough":
        section = RoughRoad.iso8608("B", np.random.default_rng(seed), start=2.0, length=150.0)
        return RoadProfile(rough=(section,))
    raise ValueError(f"kind={kind!r} must be 'bump' or 'rough'")


def load_tracking(kind: str, *, speed_kmh: float = 50.0, duration: float = 4.0,
                  seed: int = 0) -> dict[str, Any]:
    """Per-revolution load estimate against the true load (module docstring)."""
    env = gym.make("tire_env/ABS-v0", world="multibody", observation="estimated",
                   initial_speed=speed_kmh / 3.6, road_profile=load_profile(kind),
                   max_episode_steps=100_000)
    base = env.unwrapped
    env.reset(seed=seed)
    static = float(base.world.static_loads[0])
    t_all, fz_all, revs = [], [], []
    last = None
    for _ in range(int(round(duration * base.control_rate_hz))):
        _, _, term, trunc, _ = env.step(np.array([-1.0], dtype=np.float32))
        st = base.sensing._states[1:]
        t_all += [s[0] for s in st]
        fz_all += [s[7] for s in st]
        rev = base.sensing.pipeline.last_revolution
        if rev is not None and rev != last:
            revs.append(rev)
            last = rev
        if term or trunc:
            break
    env.close()
    t, fz = np.array(t_all), np.array(fz_all)
    est, mean, mid = [], [], []
    for t0, t1, load in revs:
        sel = (t >= t0) & (t <= t1)
        if not sel.any():
            continue
        est.append(load)
        mean.append(float(fz[sel].mean()))
        mid.append(float(np.interp(0.5 * (t0 + t1), t, fz)))
    est_a, mean_a, mid_a = map(np.array, (est, mean, mid))
    e_mean, e_mid = est_a - mean_a, est_a - mid_a
    true_range = (float(mean_a.min()), float(mean_a.max())) if len(mean_a) else (0.0, 0.0)
    return {
        "kind": kind, "revolutions": len(est), "static_load": static,
        "true_revolution_mean_range": true_range,
        "true_excursion_pct": float(100.0 * (np.abs(fz - static).max()) / static),
        "rms_error": float(np.sqrt(np.mean(e_mean ** 2))),
        "max_error": float(np.abs(e_mean).max()),
        "rms_error_pct": float(100.0 * np.sqrt(np.mean(e_mean ** 2)) / static),
        "max_error_pct": float(100.0 * np.abs(e_mean).max() / static),
        "rms_error_vs_patch_instant": float(np.sqrt(np.mean(e_mid ** 2))),
        "max_error_vs_patch_instant": float(np.abs(e_mid).max()),
        "per_revolution": [[float(a), float(b), float(c)]
                           for a, b, c in zip(est_a, mean_a, mid_a, strict=True)],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", default=None, help="write the figures here")
    ap.add_argument("--quick", action="store_true", help="100 km/h dry only, bump only")
    args = ap.parse_args()
    surfaces = SURFACES[:1] if args.quick else SURFACES
    speeds = SPEEDS_KMH[:1] if args.quick else SPEEDS_KMH
    out: dict[str, Any] = {"stops": [], "loads": []}
    print(f"{'world':13s} {'surface':12s} {'km/h':>5s} {'|dv|max':>8s} {'%v0':>6s} "
          f"{'dmu rms':>8s} {'dmu max':>8s} {'dFz rms':>8s}")
    for world in ("quasi_static", "multibody"):
        for surface in surfaces:
            for kmh in speeds:
                f = stop_figures(world, surface, kmh)
                out["stops"].append({"world": world, "surface": surface, "speed_kmh": kmh, **f})
                print(f"{world:13s} {surface:12s} {kmh:5.0f} {f['speed_error_max']:8.3f} "
                      f"{f['speed_error_max_pct_v0']:6.2f} {f['mu_error_rms']:8.3f} "
                      f"{f['mu_error_max']:8.3f} {f['load_error_rms']:8.0f}")
    for kind in ("bump",) if args.quick else ("bump", "rough"):
        f = load_tracking(kind)
        out["loads"].append(f)
        print(f"{kind}: {f['revolutions']} revolutions, static {f['static_load']:.0f} N, "
              f"true excursion {f['true_excursion_pct']:.1f} %, revolution means "
              f"{f['true_revolution_mean_range'][0]:.0f}-{f['true_revolution_mean_range'][1]:.0f}"
              f" N; error vs revolution mean RMS {f['rms_error']:.0f} N "
              f"({f['rms_error_pct']:.2f} %), max {f['max_error']:.0f} N "
              f"({f['max_error_pct']:.2f} %); vs the load at the patch RMS "
              f"{f['rms_error_vs_patch_instant']:.0f} N, max "
              f"{f['max_error_vs_patch_instant']:.0f} N")
    text = json.dumps(out, indent=1, default=lambda o: o if math.isfinite(o) else None)
    if args.json:
        with open(args.json, "w") as fh:
            fh.write(text)
    else:
        print(json.dumps({"loads": [{k: v for k, v in d.items() if k != "per_revolution"}
                                    for d in out["loads"]]}, indent=1))


if __name__ == "__main__":
    main()
