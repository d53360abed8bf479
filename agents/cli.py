"""The ``tire-env`` command: one entry point, one sub-command per job.

    tire-env curves [--plot PATH]            μ–slip table of the surface catalogue
    tire-env compare [...]                   the controller comparison (``make demo``)
    tire-env compare --task traction [...]   the traction launches (TCS, slip controllers, PPO)
    tire-env demo                            both default comparisons on the shipped defaults
    tire-env reproduce robot|trailer [...]   the paper's experiments
    tire-env train / plot RUN_DIR            training and its learning curves
    tire-env params --vehicle NAME --dump F  a preset as a TOML/JSON file to start from
    tire-env retrain-load / estimate-load / bench
    tire-env report [--quick] [--check]      regenerate (or check) every published table

Every sub-command's ``--help`` says what it writes and shows the defaults; commands that
write figures take ``--format png|svg|pdf`` and ``--dpi``. A bad flag value prints one
error line naming the sub-command and the flag and exits with code 2 (argparse's
convention); nothing a user types produces a traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from agents import _argtypes as at
from agents._argtypes import seed

Handler = Callable[[argparse.Namespace], int]

DEMO_DIR = "demo_output"


def _curves(args: argparse.Namespace) -> int:
    from tire_env.curves import calibration_table, format_table, plot_curves

    print("Steady-state μ–slip of the surface catalogue vs Burckhardt's speed-extended "
          "reference (passenger car, static load, 10/20/30 m/s; braking side):")
    print(format_table(calibration_table()))
    if args.plot:
        print(f"wrote {plot_curves(args.plot, fmt=args.format, dpi=args.dpi)}")
    return 0


def _default_controllers(task: str = "abs") -> list[str]:
    from agents.evaluate import get_suite
    from agents.rl import default_policy

    suite = get_suite(task)
    names = list(suite.controllers)
    return names + ["ppo"] if default_policy(suite.env_id).is_file() else names


def _surface_label(text: str) -> str:
    """A scenario label of either task (the task's own check follows in compare)."""
    from agents.evaluate import parse_surface

    try:
        parse_surface(text, task="traction" if "@" in text else "abs")
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return text


def _speed_kmh(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not 0.0 <= value <= 250.0:  # also refuses nan; the task's range is checked next
        raise argparse.ArgumentTypeError(f"speed {text!r} km/h is out of range; allowed 0 "
                                         "to 250 (abs: 5 to 250)")
    return value


def _controller(text: str) -> str:
    from agents.classical import CONTROLLERS

    names = sorted(CONTROLLERS) + ["ppo"]
    if text not in names:
        raise argparse.ArgumentTypeError(f"controller {text!r} is not valid; choose from "
                                         f"{names}")
    return text


def _add_compare_flags(p: argparse.ArgumentParser, *, demo: bool) -> None:
    if not demo:
        p.add_argument("--task", choices=["abs", "traction"], default="abs",
                       help="abs: stops of tire_env/ABS-v0; traction: launches of "
                            "tire_env/Traction-v0")
    p.add_argument("--controllers", nargs="+", metavar="NAME", default=None, type=_controller,
                   help="controllers: full_brake rule_based tcs pid_slip adaptive_slip oracle "
                        "ppo (default: the task's all; ppo when its policy is shipped in "
                        "agents/data/; rule_based is the TCS on the traction task, full_brake "
                        "full throttle)")
    p.add_argument("--surfaces", nargs="+", metavar="NAME", default=None, type=_surface_label,
                   help="surface names or FROM->TO μ-jumps (at min(20 m, 0.4·d* of FROM); "
                        "default: the task's suite)")
    p.add_argument("--speeds", nargs="+", type=_speed_kmh, metavar="KMH", default=None,
                   help="initial speeds [km/h] (default: 50 100 for abs, 0 20 for traction)")
    p.add_argument("--observations", nargs="+", choices=["estimated", "true", "both"],
                   default=["estimated"],
                   help="observation modes (with 'true', ppo — trained on estimates — is fed "
                        "the true states in their place)")
    p.add_argument("--vehicle", type=at.vehicle, default="passenger_car", metavar="NAME|FILE",
                   help="vehicle preset (passenger_car, trailer, robot) or a .toml/.json "
                        "parameter file (tire-env params --dump writes one)")
    p.add_argument("--policy", metavar="PATH", default=None,
                   help="PPO policy zip (default: the shipped one)")
    p.add_argument("--episodes", type=at.positive_int, default=1,
                   help="episodes per scenario (seeds seed, seed+1, ...); rows give the mean "
                        "± standard deviation")
    p.add_argument("--seed", type=seed, default=0)
    p.add_argument("--json", metavar="PATH", default=f"{DEMO_DIR}/compare.json" if demo else None,
                   help="write the rows (mean, *_std, episodes, finished) as JSON")
    p.add_argument("--csv", metavar="PATH", default=f"{DEMO_DIR}/compare.csv" if demo else None,
                   help="write the rows as CSV (empty cell: does not apply)")
    p.add_argument("--plots", metavar="DIR", default=f"{DEMO_DIR}/plots" if demo else None,
                   help="write summary_<observation> (the headline bars) and one figure per "
                        "scenario into DIR")
    at.add_figure_flags(p)
    p.add_argument("--verbose", action="store_true", help="a line per episode")
    p.add_argument("--ray", action="store_true",
                   help="run the grid as Ray tasks (the [ray] extra; the same rows as the "
                        "serial run; docs/distributed.md)")
    p.add_argument("--address", default=None, metavar="ADDR",
                   help="with --ray: the Ray cluster (auto, or host:port of `ray start "
                        "--head`); default: a local Ray instance on this machine's CPUs")


COMPARE_WRITES = ("Prints a Markdown table (mean ± s.d. over --episodes; 'ended' = "
                  "episodes that ended before the time limit). Writes --json/--csv rows and, "
                  "with --plots DIR, DIR/summary_<observation>.<format> (stopping distance "
                  "with d* marked, or launch time with T*, and efficiency, grouped bars) and "
                  "a figure per scenario (speed, slip, μ true and estimated, κ*, the μ-jump, "
                  "the μ–slip curve).")


def _with_task_defaults(args: argparse.Namespace, task: str) -> argparse.Namespace:
    from agents.evaluate import get_suite

    suite = get_suite(task)
    out = argparse.Namespace(**vars(args))
    out.task = task
    out.controllers = args.controllers or _default_controllers(task)
    out.surfaces = args.surfaces or list(suite.surfaces)
    out.speeds = args.speeds or list(suite.speeds_kmh)
    return out


def _compare(args: argparse.Namespace) -> int:
    from agents.evaluate import get_suite, parse_surface, run_compare
    from agents.rl import default_policy

    args = _with_task_defaults(args, args.task)
    policy = default_policy(get_suite(args.task).env_id)
    if "ppo" not in args.controllers and not policy.is_file() and args.policy is None:
        print(f"(no PPO policy at {policy}; comparing the classical controllers)")

    for s in args.surfaces:
        parse_surface(s, task=args.task)
    rc = run_compare(args)
    if args.plots:
        print(f"figures are in {args.plots}/")
    return rc


def _demo(args: argparse.Namespace) -> int:
    """Both tasks' default comparisons: ABS stops, then traction launches (their JSON, CSV
    and plots under demo_output/, the traction ones with a traction_ prefix)."""
    print("== ABS: stops of tire_env/ABS-v0 ==")
    rc = _compare(_with_task_defaults(args, "abs"))
    if rc:
        return rc
    print("\n== Traction: launches of tire_env/Traction-v0 ==")
    # the traction suite's own surfaces and speeds (ABS speeds are above its target)
    tr = _with_task_defaults(argparse.Namespace(**{**vars(args), "surfaces": None,
                                                   "speeds": None}), "traction")
    for key in ("json", "csv"):
        path = getattr(tr, key)
        if path:
            setattr(tr, key, str(Path(path).with_name("traction_" + Path(path).name)))
    if args.controllers is None:
        tr.controllers = _default_controllers("traction")
    return _compare(tr)


def _robot(args: argparse.Namespace) -> int:
    from tire_env.robot_experiment import reproduce
    from tire_env.surfaces import surface_choice

    surface_choice(args.surface)
    figs = reproduce(args.surface, args.seed, args.json, args.plots, fmt=args.format,
                     dpi=args.dpi)
    print(f"Robot braking experiment on {args.surface} (paper Figs. 12-14):")
    for k, v in figs.items():
        if k != "plots":
            print(f"  {k:28s} {v:.4g}" if isinstance(v, float) else f"  {k:28s} {v}")
    if args.json:
        print(f"wrote {args.json}")
    for p in figs.get("plots", []):
        print(f"wrote {p}")
    return 0


def _version() -> str:
    from importlib import metadata

    import tire_env

    try:
        return metadata.version("tire-env")
    except metadata.PackageNotFoundError:  # pragma: no cover - not installed
        return tire_env.__version__


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every sub-command."""
    parser = at.Parser(
        prog="tire-env",
        description="ABS and traction control on an intelligent tire (tire-env). "
                    "`tire-env COMMAND --help` says what each command writes.")
    parser.add_argument("--version", action="version", version=f"tire-env {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=at.Parser)
    sub.required = True

    p = sub.add_parser("curves", help="print the μ–slip table of the surface catalogue",
                       description="Print the steady-state μ–slip table of every catalogue "
                                   "surface against Burckhardt's reference; with --plot, "
                                   "write a figure of all curves.")
    p.add_argument("--plot", metavar="PATH", help="also write a figure of all curves (the "
                   "ending, or --format, sets its format)")
    at.add_figure_flags(p, default_format=None)
    p.set_defaults(handler=_curves)

    p = sub.add_parser("compare", help="compare controllers on the scenario suite",
                       description="Run every controller on every surface, speed and "
                                   "observation mode (one ABS stop, or with --task traction "
                                   "one launch, each). " + COMPARE_WRITES)
    _add_compare_flags(p, demo=False)
    p.set_defaults(handler=_compare)

    p = sub.add_parser("demo", help="the default comparisons of both tasks (what `make demo` "
                                    "runs)",
                       description="The default controller comparisons of both tasks (ABS "
                                   "stops, then traction launches) on the shipped defaults, "
                                   f"writing into {DEMO_DIR}/: compare.json, compare.csv, "
                                   "traction_compare.json, traction_compare.csv and plots/ "
                                   "(the headline summary figures and one figure per "
                                   "scenario). Takes compare's flags.")
    _add_compare_flags(p, demo=True)
    p.set_defaults(handler=_demo)

    rep = sub.add_parser("reproduce", help="the paper's experiments",
                         description="Reproduce an experiment of the paper and print its "
                                     "figures (see each experiment's --help).")
    rsub = rep.add_subparsers(dest="experiment", metavar="EXPERIMENT", parser_class=at.Parser)
    rsub.required = True
    p = rsub.add_parser("robot", help="the robot braking experiment (Figs. 12-14)",
                        description="The paper's robot braking experiment: print the "
                                    "estimation figures; --json writes them, --plots DIR "
                                    "writes Figs. 12-13 (estimate, truth and residual) and "
                                    "Fig. 14 (μ̂ against κ̂ over the true curve).")
    p.add_argument("--surface", default="wet_asphalt")
    p.add_argument("--seed", type=seed, default=0)
    p.add_argument("--json", metavar="PATH", help="write the figures as JSON")
    p.add_argument("--plots", metavar="DIR", help="write the figures' plots into DIR")
    at.add_figure_flags(p)
    p.set_defaults(handler=_robot)
    for module in ("agents.cmd_trailer", "agents.cmd_train", "agents.cmd_bench",
                   "agents.cmd_report", "agents.cmd_params", "agents.cmd_plot",
                   "agents.ray_sweep"):
        _register(module, sub, rsub)
    _name_parsers(parser)
    return parser


def _name_parsers(parser: argparse.ArgumentParser) -> None:
    """Store each sub-command's own parser in its defaults (``_parser``), so an error
    raised by its handler names that sub-command, not the top-level usage."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                if "_parser" not in sub._defaults:
                    sub.set_defaults(_parser=sub)
                _name_parsers(sub)


def _register(module: str, sub: argparse._SubParsersAction,
              rsub: argparse._SubParsersAction) -> None:
    import importlib

    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError as err:
        if err.name == module:
            return
        raise
    if hasattr(mod, "register"):
        mod.register(sub)
    if hasattr(mod, "add_reproduce_trailer"):
        mod.add_reproduce_trailer(rsub)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    handler: Handler = args.handler
    try:
        from agents._paths import check_output_args

        check_output_args(args, dirs=("train",))  # before any work: results are not lost
        return handler(args)
    except BrokenPipeError:  # the reader (e.g. `| head`) went away: stop quietly
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except (ValueError, TypeError, OSError, json.JSONDecodeError) as err:
        # the project's validation errors (and a file the OS refuses): one line, exit 2;
        # anything else is a bug and keeps its traceback
        msg = str(err) if not isinstance(err, OSError) or not err.filename else \
            f"{err.filename}: {err.strerror}"
        getattr(args, "_parser", parser).error(msg)
    except KeyboardInterrupt:
        print(f"{parser.prog}: interrupted", file=sys.stderr)
        return 130
    return 2  # pragma: no cover


if __name__ == "__main__":
    sys.exit(main())
