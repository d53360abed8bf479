"""The ``tire-env params`` sub-command: presets as parameter files, and files checked.

    tire-env params                                       list the presets and surfaces
    tire-env params --vehicle passenger_car               print the preset as TOML
    tire-env params --vehicle passenger_car --dump my_car.toml   write it to start from
    tire-env params --vehicle my_car.toml                 check a file, print what it gives
    tire-env params --surface ice --dump my_ice.json

The file format is :mod:`tire_env.param_files`' (TOML or JSON by the file's ending).
"""

from __future__ import annotations

import argparse
import sys
from typing import Any


def add_arguments(p: argparse.ArgumentParser) -> None:
    what = p.add_mutually_exclusive_group()
    what.add_argument("--vehicle", metavar="NAME|FILE",
                      help="a vehicle preset (passenger_car, trailer, robot) or a file")
    what.add_argument("--tire", metavar="NAME|FILE",
                      help="the tire of a vehicle preset, or a tire file")
    what.add_argument("--surface", metavar="NAME|FILE", help="a catalogue surface or a file")
    what.add_argument("--road", metavar="FILE", help="a road file ([[segments]])")
    p.add_argument("--dump", metavar="FILE",
                   help="write the parameters to FILE (.toml or .json) instead of printing "
                        "them as TOML")


def _load(args: argparse.Namespace) -> Any:
    from tire_env import param_files as pf
    from tire_env.params import get_vehicle
    from tire_env.surfaces import get_surface

    if args.vehicle is not None:
        return get_vehicle(args.vehicle)
    if args.tire is not None:
        return pf.load_tire(args.tire) if pf.is_param_file(args.tire) else \
            get_vehicle(args.tire).tire
    if args.surface is not None:
        return get_surface(args.surface)
    return pf.load_road(args.road)


def run(args: argparse.Namespace) -> int:
    """Handler of ``params``."""
    from tire_env import param_files as pf
    from tire_env.params import VEHICLES
    from tire_env.surfaces import SURFACES

    if args.vehicle is None and args.tire is None and args.surface is None \
            and args.road is None:
        if args.dump:
            raise ValueError("--dump needs --vehicle, --tire, --surface or --road")
        print("vehicle presets (--vehicle, also the tires for --tire):", ", ".join(VEHICLES))
        print("surfaces (--surface):", ", ".join(SURFACES))
        print("e.g. tire-env params --vehicle passenger_car --dump my_car.toml")
        return 0
    obj = _load(args)
    if args.dump:
        print(f"wrote {pf.dump(obj, args.dump)}")
    else:
        sys.stdout.write(pf.to_toml(pf.to_dict(obj), docs=pf.field_docs(obj)))
    return 0


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``params`` to the ``tire-env`` sub-parsers."""
    p = subparsers.add_parser(
        "params", help="presets as TOML/JSON parameter files; check a file",
        description="Print a vehicle, tire, surface or road as TOML, or write it with --dump "
                    "FILE (.toml or .json) as a file to edit and pass back with --vehicle "
                    "FILE / gym.make(..., vehicle=FILE). A file given here is checked: a bad "
                    "key or value is one error naming it.")
    add_arguments(p)
    p.set_defaults(handler=run)
    return p
