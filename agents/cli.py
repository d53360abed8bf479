"""The ``tire-env`` command: one entry point, one sub-command per job.

A bad flag value prints one error line naming it and exits with code 2 (argparse's
convention); nothing a user types produces a traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

Handler = Callable[[argparse.Namespace], int]


def _curves(args: argparse.Namespace) -> int:
    from tire_env.curves import calibration_table, format_table, plot_curves

    print("Steady-state μ–slip of the surface catalogue vs Burckhardt's reference "
          "(passenger car, static load, 20 m/s; braking side):")
    print(format_table(calibration_table()))
    if args.plot:
        print(f"wrote {plot_curves(args.plot)}")
    return 0


def _demo(args: argparse.Namespace) -> int:
    return _curves(argparse.Namespace(plot=args.plot))


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every sub-command."""
    parser = argparse.ArgumentParser(
        prog="tire-env",
        description="ABS and traction control on an intelligent tire (tire-env).")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser("curves", help="print the μ–slip table of the surface catalogue")
    p.add_argument("--plot", metavar="PATH", help="also write a PNG of all curves")
    p.set_defaults(handler=_curves)

    p = sub.add_parser("demo", help="the default demonstration (what `make demo` runs)")
    p.add_argument("--plot", metavar="PATH", default=None, help="also write a PNG")
    p.set_defaults(handler=_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    handler: Handler = args.handler
    try:
        return handler(args)
    except (ValueError, TypeError, FileNotFoundError) as err:
        parser.error(str(err))  # one line, exit code 2
    return 2  # pragma: no cover


if __name__ == "__main__":
    sys.exit(main())
