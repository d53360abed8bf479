"""The ``tire-env`` sub-commands of the intelligent tire: the trailer reproduction, the
load network's retraining and the estimator on a user's CSV of samples.

``agents/cli.py`` owns the ``tire-env`` parser and calls :func:`register` with its
top-level sub-parsers (adds ``retrain-load`` and ``estimate-load``) and
:func:`add_reproduce_trailer` with the sub-parsers of ``reproduce`` (adds ``trailer``).
Each parser stores its handler as ``func`` and as ``handler`` (the name ``agents/cli.py``
uses); a handler returns the exit code. A bad flag value is reported by argparse (one
line naming the flag, exit code 2), never as a traceback. :func:`main` runs the same
commands stand-alone.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from agents._argtypes import add_figure_flags, seed

MIN_RATE = 250.0
MAX_RATE = 20000.0
VEHICLE_NAMES = ("passenger_car", "robot", "trailer")


def _rate(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(value) and MIN_RATE <= value <= MAX_RATE):
        raise argparse.ArgumentTypeError(
            f"{text!r} is out of range; allowed {MIN_RATE:g} to {MAX_RATE:g} Hz")
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if not 1 <= value <= 100000:
        raise argparse.ArgumentTypeError(f"{text!r} is out of range; allowed 1 to 100000")
    return value


def _writable_file(parser: argparse.ArgumentParser, flag: str, path: str | None) -> None:
    if path is None:
        return
    p = Path(path)
    if p.is_dir():
        parser.error(f"{flag}: {path!r} is a directory, not a file")
    parent = p.parent if str(p.parent) else Path(".")
    if parent.exists() and not parent.is_dir():
        parser.error(f"{flag}: the parent of {path!r} is not a directory")


REALISMS = ("paper", "ideal")


def _add_realism(p: argparse.ArgumentParser) -> None:
    p.add_argument("--sensor-realism", default="paper", choices=REALISMS,
                   help="in-tire sensor model: 'paper' (the error sources of a real sensor, "
                        "the default) or 'ideal' (the kinematic sensor); "
                        "docs/intelligent-tire.md")


# --- reproduce trailer -----------------------------------------------------------------


def add_reproduce_trailer(reproduce_subparsers: Any) -> argparse.ArgumentParser:
    """Add ``trailer`` to the sub-parsers of ``tire-env reproduce``."""
    p = reproduce_subparsers.add_parser(
        "trailer", help="the paper's trailer campaign: train and score the load network",
        description="Emulate the paper's trailer test matrix (Table 1, both directions), "
                    "train the load network on it and score it on an independent validation "
                    "campaign and on unseen conditions; print the error table.")
    p.add_argument("--sample-rate", type=_rate, default=1000.0, metavar="HZ",
                   help="accelerometer sample rate, 250 to 20000 Hz (default 1000, the paper's)")
    p.add_argument("--seed", type=seed, default=None, metavar="N",
                   help="seed of the campaigns and the training (default: the shipped one)")
    p.add_argument("--json", default=None, metavar="PATH", help="write the figures as JSON")
    p.add_argument("--plots", default=None, metavar="DIR",
                   help="write the Fig. 11/6/9-style plots and the error-vs-sample-rate study")
    p.add_argument("--revolutions", type=_positive_int, default=None, metavar="N",
                   help="evaluated revolutions per run (default 15)")
    p.add_argument("--tpms", action="store_true",
                   help="the load network reads the TPMS pressure as a third input, trained "
                        "on the matrix at 0.9/1.0/1.1 x the nominal pressure")
    p.add_argument("--radial-axis", action="store_true",
                   help="the estimator also reads the sensor's radial axis and removes the "
                        "axis tilt's share of it from the circumferential one")
    _add_realism(p)
    add_figure_flags(p)
    p.set_defaults(func=_run_reproduce_trailer, handler=_run_reproduce_trailer, _parser=p)
    return p


def _run_reproduce_trailer(args: argparse.Namespace) -> int:
    parser: argparse.ArgumentParser = args._parser
    _writable_file(parser, "--json", args.json)
    if args.plots is not None and Path(args.plots).exists() and not Path(args.plots).is_dir():
        parser.error(f"--plots: {args.plots!r} exists and is not a directory")
    from tire_env.calibration import (
        DEFAULT_SEED,
        CampaignSettings,
        format_report,
        reproduce_trailer,
        write_json,
    )

    settings = None if args.revolutions is None else CampaignSettings(revolutions=args.revolutions)
    report = reproduce_trailer(sample_rate_hz=args.sample_rate,
                               seed=DEFAULT_SEED if args.seed is None else args.seed,
                               plots_dir=args.plots, settings=settings,
                               realism=args.sensor_realism, fmt=args.format, dpi=args.dpi,
                               tpms=args.tpms, radial_axis=args.radial_axis)
    print(format_report(report))
    if args.json:
        write_json(report, args.json)
        print(f"wrote {args.json}")
    for path in report.get("plots", []):
        print(f"wrote {path}")
    return 0


# --- retrain-load ----------------------------------------------------------------------


def _add_retrain(subparsers: Any) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "retrain-load", help="train a load network for a tire and sample rate",
        description="Emulate the calibration campaign for a vehicle preset's tire at a "
                    "sample rate, train the load network on it (the paper: each tire size "
                    "needs its own network) and write its .npz. Deterministic: the same "
                    "arguments give the same file.")
    p.add_argument("--vehicle", default="trailer", choices=VEHICLE_NAMES,
                   help="preset whose tire the network is for (default trailer)")
    p.add_argument("--sample-rate", type=_rate, default=1000.0, metavar="HZ",
                   help="accelerometer sample rate, 250 to 20000 Hz (default 1000)")
    p.add_argument("--seed", type=seed, default=None, metavar="N",
                   help="seed (default: the shipped weights' seed)")
    p.add_argument("--tire", action="append", default=[], metavar="FIELD=VALUE",
                   help="change a field of the preset's tire (TireParams), e.g. "
                        "--tire radius=0.33; repeat for more")
    p.add_argument("--vehicle-file", default=None, metavar="PATH",
                   help="a JSON or TOML file with the vehicle: {\"vehicle\": preset name, "
                        "\"tire\": {field: value, ...}, other VehicleParams fields}")
    p.add_argument("--out", default=None, metavar="PATH",
                   help="output .npz (default: the per-user cache, where the envs find it: "
                        "$TIRE_ENV_CACHE, $XDG_CACHE_HOME/tire-env or ~/.cache/tire-env)")
    _add_realism(p)
    p.set_defaults(func=_run_retrain, handler=_run_retrain, _parser=p)
    return p


def _read_vehicle(parser: argparse.ArgumentParser, args: argparse.Namespace) -> Any:
    """The vehicle of --vehicle, --vehicle-file and --tire (errors name the flag)."""
    import dataclasses

    from tire_env.params import VehicleParams, get_vehicle

    base: dict[str, Any] = {}
    name = args.vehicle
    if args.vehicle_file is not None:
        path = Path(args.vehicle_file)
        if not path.is_file():
            parser.error(f"--vehicle-file: {args.vehicle_file!r} is not a file")
        try:
            if path.suffix.lower() == ".toml":
                import tomllib

                base = tomllib.loads(path.read_text())
            else:
                base = json.loads(path.read_text())
        except (ValueError, UnicodeDecodeError) as err:
            parser.error(f"--vehicle-file: {args.vehicle_file!r} is not valid JSON/TOML: {err}")
        if not isinstance(base, dict):
            parser.error(f"--vehicle-file: {args.vehicle_file!r} must hold a table/object")
        base = dict(base)
        name = base.pop("vehicle", name)
        if name not in VEHICLE_NAMES:
            parser.error(f"--vehicle-file: vehicle={name!r} is not a preset; choose one of "
                         f"{list(VEHICLE_NAMES)}")
    veh = get_vehicle(name)
    tire_changes = dict(base.pop("tire", {}) or {})
    if not isinstance(tire_changes, dict):
        parser.error("--vehicle-file: 'tire' must be a table/object of TireParams fields")
    for item in args.tire:
        key, sep, value = item.partition("=")
        if not sep:
            parser.error(f"--tire: {item!r} is not FIELD=VALUE")
        try:
            tire_changes[key.strip()] = float(value)
        except ValueError:
            parser.error(f"--tire: {item!r}: {value!r} is not a number")
    tire_fields = {f.name for f in dataclasses.fields(veh.tire)}
    veh_fields = {f.name for f in dataclasses.fields(VehicleParams)}
    for key in tire_changes:
        if key not in tire_fields:
            parser.error(f"--tire: {key!r} is not a TireParams field; allowed "
                         f"{sorted(tire_fields)}")
    for key in base:
        if key not in veh_fields or key in ("tire", "name"):
            parser.error(f"--vehicle-file: {key!r} is not a VehicleParams field")
    try:
        tire = dataclasses.replace(veh.tire, **tire_changes)
        return dataclasses.replace(veh, tire=tire, **base)
    except (TypeError, ValueError) as err:
        flag = "--tire" if tire_changes else "--vehicle-file"
        parser.error(f"{flag}: {err}")


def _run_retrain(args: argparse.Namespace) -> int:
    parser: argparse.ArgumentParser = args._parser
    _writable_file(parser, "--out", args.out)
    if args.out is not None and not str(args.out).endswith(".npz"):
        parser.error(f"--out: {args.out!r} must end in .npz")
    vehicle = _read_vehicle(parser, args)
    from tire_env.calibration import DEFAULT_SEED, retrain_load

    net, study, path = retrain_load(vehicle, sample_rate_hz=args.sample_rate,
                                    seed=DEFAULT_SEED if args.seed is None else args.seed,
                                    out=args.out, realism=args.sensor_realism)
    print(f"load network for {vehicle.name} at {args.sample_rate:g} Hz -> {path}")
    for kind, sc in study.scores.items():
        print(f"  {kind:15s} max {sc['max_error_pct']:6.2f} %  mean {sc['mean_error_pct']:6.2f} %"
              f"  p95/rev {sc['revolution_p95_error_pct']:6.2f} %  ({sc['tests']} tests)")
    lo, hi = net.input_low, net.input_high
    print(f"  trained range: length {lo[0] * 1e3:.1f}-{hi[0] * 1e3:.1f} mm, speed "
          f"{lo[1]:.2f}-{hi[1]:.2f} m/s")
    return 0


# --- estimate-load on a CSV ------------------------------------------------------------


def _add_estimate(subparsers: Any) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "estimate-load", help="contact length and load per revolution from a CSV of samples",
        description="Run the contact-patch estimator and the load network on a CSV of "
                    "in-tire accelerometer samples (columns t, circumferential, "
                    "encoder_angle, speed; see estimators/csv_io.py) and print a row per "
                    "revolution: contact length L, speed V and, with a load network "
                    "(--vehicle or --weights), the load Fz; --json writes the rows. A sample "
                    "file ships: estimators/data/sample_trailer_1000hz.csv (made by "
                    "scripts/make_sample_csv.py).")
    p.add_argument("csv", metavar="CSV", help="the samples")
    p.add_argument("--vehicle", default=None, choices=VEHICLE_NAMES,
                   help="use the shipped load network of this preset's tire (without it or "
                        "--weights the load column is empty)")
    p.add_argument("--weights", default=None, metavar="NPZ", help="or a load network file")
    p.add_argument("--sample-rate", type=_rate, default=None, metavar="HZ",
                   help="sample rate (default: from the sample times)")
    p.add_argument("--patch-angle", type=float, default=None, metavar="RAD",
                   help="encoder angle of the contact centre (default: located)")
    p.add_argument("--json", default=None, metavar="PATH", help="write the results as JSON")
    p.set_defaults(func=_run_estimate, handler=_run_estimate, _parser=p)
    return p


def _run_estimate(args: argparse.Namespace) -> int:
    parser: argparse.ArgumentParser = args._parser
    if not Path(args.csv).is_file():
        parser.error(f"CSV: {args.csv!r} is not a file")
    _writable_file(parser, "--json", args.json)
    if args.patch_angle is not None and not math.isfinite(args.patch_angle):
        parser.error("--patch-angle: must be finite")
    from estimators.csv_io import estimate_from_csv
    from estimators.load_net import LoadNetwork, load_shipped

    try:
        if args.weights is not None:
            net = LoadNetwork.load(args.weights)
        elif args.vehicle is not None:
            net = load_shipped(args.vehicle, args.sample_rate or 1000.0)
        else:
            net = None
        result = estimate_from_csv(args.csv, sample_rate_hz=args.sample_rate, network=net,
                                   patch_angle=args.patch_angle)
    except ValueError as exc:
        parser.error(str(exc))
    rows = result["revolutions"]
    print(f"{len(rows)} revolutions, {sum(r['valid'] for r in rows)} valid "
          f"(sample rate {result['sample_rate_hz']:g} Hz, patch angle "
          f"{result['patch_angle']:.3f} rad)")
    if net is None:
        print("Fz: no load network given, so no load (-); pass --vehicle "
              f"{'|'.join(VEHICLE_NAMES)} (the shipped network of that tire) or --weights NPZ")
    print(f"{'rev':>5s}{'t [s]':>10s}{'L [mm]':>9s}{'V [m/s]':>9s}{'Fz [N]':>9s}  status")
    for r in rows:
        load = f"{r['load']:9.1f}" if r.get("load") is not None else f"{'-':>9s}"
        status = "ok" if r["valid"] else r["reason"]
        if r["valid"] and r.get("load_in_range") is False:
            status = "outside the trained range"
        print(f"{r['revolution']:5d}{r['t_start']:10.3f}{r['length'] * 1e3:9.2f}"
              f"{r['speed']:9.2f}{load}  {status}")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0


# --- wiring ----------------------------------------------------------------------------


def register(subparsers: Any) -> None:
    """Add ``retrain-load`` and ``estimate-load`` to the top-level sub-parsers."""
    _add_retrain(subparsers)
    _add_estimate(subparsers)


def build_parser() -> argparse.ArgumentParser:
    """A stand-alone parser with these commands (``reproduce trailer``, ``retrain-load``,
    ``estimate-load``), the same layout as ``tire-env``'s."""
    parser = argparse.ArgumentParser(prog="tire-env")
    sub = parser.add_subparsers(dest="command", required=True)
    rep = sub.add_parser("reproduce", help="reproduce a study of the paper")
    rep_sub = rep.add_subparsers(dest="study", required=True)
    add_reproduce_trailer(rep_sub)
    register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run one of these commands; returns the exit code."""
    args = build_parser().parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
