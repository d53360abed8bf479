"""µs per revolution of the contact-patch estimator plus one load-network query, and µs
per control step of the in-tire accelerometer emulator.

Measures, on emulated trailer samples (25 mph, 3000 N) at each sample rate:

* ``revolution_us``: :func:`estimators.contact_patch.estimate_revolution` on one
  revolution's samples and :meth:`LoadNetwork.predict_one` on its result (the goal:
  ≤ 50 µs at 1 kHz);
* ``tracker_us``: the same through :class:`ContactPatchTracker`, the revolution pushed in
  10-sample chunks (one control step each), per revolution;
* ``batch_us``: :func:`estimate_contact_patch` over a whole record, per revolution;
* ``emulator_us``: one :meth:`IntelligentTire.step` over a 10 ms control step (10 physics
  steps), one wheel and a batch of 64.

Prints medians over repeats and, with ``--json PATH``, writes them. A benchmark, not a
test: the machines are shared, so compare figures measured in the same run.
Run: ``python scripts/bench_contact_patch.py [--rates 1000 10000] [--json PATH]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable

import numpy as np

from estimators.contact_patch import (
    ContactPatchTracker,
    estimate_contact_patch,
    estimate_revolution,
)
from estimators.load_net import load_shipped
from tire_env.calibration import MPH, CampaignSettings, TestCondition, simulate_run
from tire_env.params import get_vehicle
from tire_env.physics.tire import contact_half_length, effective_radius
from tire_env.sensors import AccelerometerSpec, IntelligentTire


def _median_us(fn: Callable[[], object], number: int, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - t0) / number)
    return 1e6 * statistics.median(times)


def bench_estimator(rate: float, repeats: int) -> dict[str, float]:
    settings = CampaignSettings(revolutions=30, settle_revolutions=1)
    rec = simulate_run("trailer", TestCondition(3000.0, 25 * MPH), 1, sample_rate_hz=rate,
                       rng=np.random.default_rng(0), settings=settings, keep_samples=True)
    smp, v, est = rec.samples
    net = load_shipped("trailer", 1000.0)
    k = len(est) // 2
    sel = (smp.t >= est.t_start[k]) & (smp.t <= est.t_end[k])
    args = (smp.t[sel], smp.circumferential[sel],
            smp.encoder_angle[sel] - (est.patch_angle + 2 * np.pi * est.revolution[k]), v[sel])

    def one() -> None:
        r = estimate_revolution(*args, sample_rate_hz=rate)
        net.predict_one(r.length, r.speed)

    n_rev = max(1, len(est))

    def tracker() -> None:
        tr = ContactPatchTracker(rate, patch_angle=est.patch_angle)
        for i in range(0, len(smp.t), 10):
            for r in tr.push(smp.t[i:i + 10], smp.circumferential[i:i + 10],
                             smp.encoder_angle[i:i + 10], v[i:i + 10]):
                if r.valid:
                    net.predict_one(r.length, r.speed)

    def batch() -> None:
        estimate_contact_patch(smp.t, smp.circumferential, smp.encoder_angle, v,
                               sample_rate_hz=rate, patch_angle=est.patch_angle)

    return {
        "samples_per_revolution": int(np.sum(sel)),
        "revolution_us": _median_us(one, 300, repeats),
        "tracker_us": _median_us(tracker, 1, repeats) / n_rev,
        "batch_us": _median_us(batch, 1, repeats) / n_rev,
    }


def bench_emulator(rate: float, repeats: int, batch: int = 64) -> dict[str, float]:
    veh = get_vehicle("passenger_car")
    dt = 1e-3
    steps = 2000
    t = np.arange(steps * 10 + 1) * dt
    v = np.full_like(t, 25.0)
    fz = np.full_like(t, veh.normal_load)
    a = contact_half_length(fz, v, veh.tire)
    w = v / effective_radius(fz, v, veh.tire)
    ang = np.concatenate(([0.0], np.cumsum(0.5 * dt * (w[1:] + w[:-1]))))
    spec = AccelerometerSpec(sample_rate_hz=rate)
    out = {}
    for n, key in ((1, "emulator_us"), (batch, f"emulator_batch{batch}_us")):
        aa, ww, hh = (ang, w, a) if n == 1 else (np.tile(ang, (n, 1)), np.tile(w, (n, 1)),
                                                np.tile(a, (n, 1)))
        times = []
        for _ in range(repeats):
            sensor = IntelligentTire(veh, spec, rng=0)
            t0 = time.perf_counter()
            for k in range(0, steps * 10, 10):
                sensor.step(t[k:k + 11], aa[..., k:k + 11], ww[..., k:k + 11], hh[..., k:k + 11])
            times.append((time.perf_counter() - t0) / steps)
        out[key] = 1e6 * statistics.median(times)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rates", type=float, nargs="+", default=[1000.0, 10000.0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", default=None, metavar="PATH")
    args = ap.parse_args()
    results = {}
    for rate in args.rates:
        r = bench_estimator(rate, args.repeats)
        r.update(bench_emulator(rate, args.repeats))
        results[f"{rate:g}"] = r
        print(f"{rate:7g} Hz  {r['samples_per_revolution']:5d} samples/rev  "
              f"revolution+query {r['revolution_us']:7.1f} µs  tracker {r['tracker_us']:7.1f} µs/rev"
              f"  batch {r['batch_us']:7.1f} µs/rev  emulator {r['emulator_us']:6.1f} µs/step "
              f"(64 wheels {r['emulator_batch64_us']:6.1f} µs/step)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=2)
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
