"""Write the sample CSV of in-tire accelerometer data that ships for ``tire-env
estimate-load`` (estimators/data/sample_trailer_1000hz.csv).

    python scripts/make_sample_csv.py [--out PATH] [--seed N]

One emulated run of the paper's trailer (:func:`tire_env.calibration.simulate_run`):
3000 N at 25 mph, 1000 Hz, five evaluated revolutions, in the format of
:mod:`estimators.csv_io` (t, circumferential, encoder_angle, speed, radial), with the
command and the run's true mean load in its comment header. Deterministic: the same
arguments write the same file. Try it with
``tire-env estimate-load estimators/data/sample_trailer_1000hz.csv --vehicle trailer``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

DEFAULT_OUT = ROOT / "estimators" / "data" / "sample_trailer_1000hz.csv"


def main(argv: list[str] | None = None) -> int:
    from estimators.csv_io import write_samples_csv
    from tire_env.calibration import MPH, CampaignSettings, TestCondition, simulate_run

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default=str(DEFAULT_OUT), help="output CSV")
    p.add_argument("--seed", type=int, default=2016, help="seed of the run")
    args = p.parse_args(argv)
    cond = TestCondition(load=3000.0, speed=25 * MPH)
    run = simulate_run("trailer", cond, 1, sample_rate_hz=1000.0,
                       rng=np.random.default_rng(args.seed),
                       settings=CampaignSettings(revolutions=5), keep_samples=True)
    smp, v_meas, _ = run.samples
    out = write_samples_csv(args.out, np.round(smp.t, 9), np.round(smp.circumferential, 4),
                            np.round(smp.encoder_angle, 6), np.round(v_meas, 4),
                            radial=np.round(smp.radial, 3))
    body = out.read_text()
    header = (f"# emulated trailer run (tire-env): 3000 N set load at 25 mph, 1000 Hz, seed "
              f"{args.seed}; true mean load {run.mean_load:.0f} N\n"
              f"# made by: python scripts/make_sample_csv.py --seed {args.seed}\n"
              "# units: t [s], accelerations [m/s^2], encoder_angle [rad], speed [m/s]\n")
    out.write_text(header + body)
    print(f"wrote {out} ({len(smp.t)} samples, true mean load {run.mean_load:.0f} N)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
