"""The contact-patch and load estimators on a CSV of in-tire accelerometer samples.

    python examples/estimate_from_csv.py [--quick] [--csv PATH]

Without ``--csv`` the script first writes one: the trailer's tire at 3000 N and 25 mph,
emulated by the calibration campaign's sensor model (what a logged run of the paper's
trailer would hold). The estimator then reads only the file — ``t``, the
circumferential acceleration, the encoder angle and the speed (format in
``estimators/csv_io.py``) — and the shipped load network of that tire turns each
revolution's contact length into a load. ``tire-env estimate-load CSV`` does the same
from the command line.
"""

import argparse
from pathlib import Path

import numpy as np

from estimators.csv_io import estimate_from_csv, write_samples_csv
from estimators.load_net import LoadNetwork, shipped_path

MPH = 0.44704
TRUE_LOAD = 3000.0


def write_emulated_csv(path: Path, revolutions: int) -> Path:
    from tire_env.calibration import CampaignSettings, TestCondition, simulate_run

    rec = simulate_run("trailer", TestCondition(TRUE_LOAD, 25 * MPH), 1, sample_rate_hz=1000.0,
                       rng=np.random.default_rng(0),
                       settings=CampaignSettings(revolutions=revolutions, settle_revolutions=1),
                       keep_samples=True)
    smp, v_meas, _ = rec.samples
    return write_samples_csv(path, smp.t, smp.circumferential, smp.encoder_angle, v_meas)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="8 revolutions instead of 30")
    ap.add_argument("--csv", default=None, help="your own samples (default: emulate some)")
    ap.add_argument("--out", default="out/examples", help="where the emulated CSV goes")
    args = ap.parse_args(argv)

    path = Path(args.csv) if args.csv else write_emulated_csv(
        Path(args.out) / "trailer_samples.csv", 8 if args.quick else 30)
    net = LoadNetwork.load(shipped_path("trailer", 1000.0))
    res = estimate_from_csv(path, network=net)
    revs = [r for r in res["revolutions"] if r["valid"]]
    loads = np.array([r["load"] for r in revs])
    print(f"{path}: {len(res['revolutions'])} revolutions at {res['sample_rate_hz']:.0f} Hz, "
          f"{len(revs)} valid")
    for r in revs[:5]:
        print(f"  revolution {r['revolution']:3d}: contact length {1000 * r['length']:.1f} mm, "
              f"speed {r['speed']:.2f} m/s, load {r['load']:.0f} N")
    print(f"mean load {loads.mean():.0f} N (the emulated run: {TRUE_LOAD:.0f} N)")
    assert len(revs) >= 3
    if args.csv is None:  # the emulated run: the estimate is near its true load
        assert abs(loads.mean() / TRUE_LOAD - 1.0) < 0.05
    return res


if __name__ == "__main__":
    main()
