"""Benchmark the Kalman filter forms of estimators/kalman.py.

Prints µs per filter step (median over repeats) for the filterpy reference of the tests
(tests/filterpy_reference.py; needs the dev extra), the compiled filter, the steady-state
window path (per sample, window of k), and the batched forms at
N envs (per batch call, per env-sample and per env control step of k samples).

    python scripts/bench_kalman.py [--n-env 4096] [--window 10] [--repeats 7] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from estimators.kalman import (
    BatchKF,
    KalmanParams,
    NumpyKF,
    SteadyStateKF,
    initial_state,
)

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from filterpy_reference import SpeedFrictionKF  # noqa: E402  (the tests' reference)

PARAMS = KalmanParams(mass=375.0, radius=0.31, inertia=1.2, resistive_force=44.1)


def median_us(fn: Callable[[], object], calls: int, repeats: int) -> float:
    """Median over ``repeats`` of the mean wall time of ``calls`` calls [µs]."""
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        times.append((time.perf_counter() - t0) / calls * 1e6)
    return statistics.median(times)


def run(n_env: int, window: int, repeats: int) -> dict[str, float]:
    rng = np.random.default_rng(0)
    omega0 = 25.0 / PARAMS.radius
    tau, acc, om = -800.0, -6.0, omega0
    out: dict[str, float] = {}

    ref = SpeedFrictionKF(PARAMS, None, omega0)
    out["filterpy_us_per_step"] = median_us(lambda: ref.step(tau, acc, om), 2000, repeats)
    twin = NumpyKF(PARAMS, None, omega0)
    out["numpy_us_per_step"] = median_us(lambda: twin.step(tau, acc, om), 2000, repeats)

    ss = SteadyStateKF(PARAMS)
    x0 = initial_state(omega0, PARAMS.radius)
    T = tau + rng.normal(0.0, 10.0, window)
    A = acc + rng.normal(0.0, 0.05, window)
    W = om + rng.normal(0.0, 0.1, window)
    t_win = median_us(lambda: ss.run_window(x0, T, A, W), 5000, repeats)
    out["steady_state_us_per_window"] = t_win
    out["steady_state_us_per_sample"] = t_win / window

    batch = BatchKF(PARAMS, None, np.full(n_env, omega0))
    bt, ba, bw = np.full(n_env, tau), np.full(n_env, acc), np.full(n_env, om)
    t_batch = median_us(lambda: batch.step(bt, ba, bw), 20, repeats)
    out["batch_us_per_step"] = t_batch
    out["batch_us_per_env_sample"] = t_batch / n_env
    out["batch_us_per_env_step"] = t_batch * window / n_env

    X0 = np.tile(x0, (n_env, 1))
    BT, BA, BW = (np.tile(a, (n_env, 1)) for a in (T, A, W))
    t_ssb = median_us(lambda: ss.run_window(X0, BT, BA, BW), 200, repeats)
    out["steady_state_batch_us_per_window"] = t_ssb
    out["steady_state_batch_us_per_env_step"] = t_ssb / n_env
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-env", type=int, default=4096, help="batch size N")
    ap.add_argument("--window", type=int, default=10, help="samples per control step k")
    ap.add_argument("--repeats", type=int, default=7, help="repeats for the median")
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = ap.parse_args(argv)
    res = run(args.n_env, args.window, args.repeats)
    lines = [
        ("filterpy (SpeedFrictionKF.step)", res["filterpy_us_per_step"], "µs/step"),
        ("NumpyKF.step (the compiled kernel)", res["numpy_us_per_step"], "µs/step"),
        (f"SteadyStateKF window of {args.window}", res["steady_state_us_per_window"],
         "µs/window"),
        ("SteadyStateKF per sample", res["steady_state_us_per_sample"], "µs/sample"),
        (f"BatchKF N={args.n_env}, one sample", res["batch_us_per_step"], "µs/call"),
        ("BatchKF per env-sample", res["batch_us_per_env_sample"], "µs"),
        (f"BatchKF per env-step ({args.window} samples)", res["batch_us_per_env_step"], "µs"),
        (f"SteadyStateKF N={args.n_env}, window of {args.window}",
         res["steady_state_batch_us_per_window"], "µs/call"),
        ("SteadyStateKF batched per env-step", res["steady_state_batch_us_per_env_step"],
         "µs"),
    ]
    width = max(len(name) for name, _, _ in lines)
    for name, value, unit in lines:
        print(f"{name:<{width}}  {value:10.3f} {unit}")
    if args.json is not None:
        meta = {"n_env": args.n_env, "window": args.window, "repeats": args.repeats,
                "python": platform.python_version(), "numpy": np.__version__,
                "machine": platform.machine()}
        args.json.write_text(json.dumps({"meta": meta, "results": res}, indent=2) + "\n")


if __name__ == "__main__":
    main()
