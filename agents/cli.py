"""The ``tire-env`` command: one entry point, one sub-command per job.

    tire-env curves [--plot PATH]            μ–slip table of the surface catalogue
    tire-env compare [...]                   the controller comparison (``make demo``)
    tire-env compare --task traction [...]   the traction launches (TCS, slip controllers, PPO)
    tire-env demo                            both default comparisons on the shipped defaults
    tire-env reproduce robot|trailer [...]   the paper's experiments
    tire-env train / retrain-load / bench    training and benchmarks
    tire-env report [--quick] [--check]      regenerate (or check) every published table

A bad flag value prints one error line naming it and exits with code 2 (argparse's
convention); nothing a user types produces a traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from agents._argtypes import seed

Handler = Callable[[argparse.Namespace], int]

DEMO_DIR = "demo_output"


def _curves(args: argparse.Namespace) -> int:
    from tire_env.curves import calibration_table, format_table, plot_curves

    print("Steady-state μ–slip of the surface catalogue vs Burckhardt's reference "
          "(passenger car, static load, 20 m/s; braking side):")
    print(format_table(calibration_table()))
    if args.plot:
        print(f"wrote {plot_curves(args.plot)}")
    return 0


def _default_controllers(task: str = "abs") -> list[str]:
    from agents.evaluate import get_suite
    from agents.rl import default_policy

    suite = get_suite(task)
    names = list(suite.controllers)
    return names + ["ppo"] if default_policy(suite.env_id).is_file() else names


def _add_compare_flags(p: argparse.ArgumentParser, *, demo: bool) -> None:
    if not demo:
        p.add_argument("--task", choices=["abs", "traction"], default="abs",
                       help="abs: stops of tire_env/ABS-v0 (default); traction: launches of "
                            "tire_env/Traction-v0")
    p.add_argument("--controllers", nargs="+", metavar="NAME", default=None,
                   help="controllers: full_brake rule_based tcs pid_slip adaptive_slip oracle "
                        "ppo (default: the task's all; ppo when its policy is shipped in "
                        "agents/data/; rule_based is the TCS on the traction task, full_brake "
                        "full throttle)")
    p.add_argument("--surfaces", nargs="+", metavar="NAME", default=None,
                   help="surface names or FROM->TO μ-jumps (at min(20 m, 0.4·d* of FROM); "
                        "default: the task's suite)")
    p.add_argument("--speeds", nargs="+", type=float, metavar="KMH", default=None,
                   help="initial speeds [km/h] (default: 50 100 for abs, 0 20 for traction)")
    p.add_argument("--observations", nargs="+", choices=["estimated", "true", "both"],
                   default=["estimated"],
                   help="observation modes (with 'true', ppo — trained on estimates — is fed "
                        "the true states in their place)")
    p.add_argument("--policy", metavar="PATH", default=None,
                   help="PPO policy zip (default: the shipped one)")
    p.add_argument("--episodes", type=int, default=1, help="episodes per scenario")
    p.add_argument("--seed", type=seed, default=0)
    p.add_argument("--json", metavar="PATH", default=f"{DEMO_DIR}/compare.json" if demo else None)
    p.add_argument("--csv", metavar="PATH", default=f"{DEMO_DIR}/compare.csv" if demo else None)
    p.add_argument("--plots", metavar="DIR", default=f"{DEMO_DIR}/plots" if demo else None)
    p.add_argument("--verbose", action="store_true", help="a line per episode")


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
    if args.episodes < 1:
        raise ValueError(f"--episodes={args.episodes} must be >= 1")
    rc = run_compare(args)
    if args.plots:
        print(f"plots of every scenario are in {args.plots}/")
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
    figs = reproduce(args.surface, args.seed, args.json, args.plots)
    print(f"Robot braking experiment on {args.surface} (paper Figs. 12-14):")
    for k, v in figs.items():
        if k != "plots":
            print(f"  {k:28s} {v:.4g}" if isinstance(v, float) else f"  {k:28s} {v}")
    if args.json:
        print(f"wrote {args.json}")
    for p in figs.get("plots", []):
        print(f"wrote {p}")
    return 0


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

    p = sub.add_parser("compare", help="compare controllers on the scenario suite")
    _add_compare_flags(p, demo=False)
    p.set_defaults(handler=_compare)

    p = sub.add_parser("demo", help="the default comparisons of both tasks (what `make demo` "
                                    "runs)")
    _add_compare_flags(p, demo=True)
    p.set_defaults(handler=_demo)

    rep = sub.add_parser("reproduce", help="the paper's experiments")
    rsub = rep.add_subparsers(dest="experiment", metavar="EXPERIMENT")
    rsub.required = True
    p = rsub.add_parser("robot", help="the robot braking experiment (Figs. 12-14)")
    p.add_argument("--surface", default="wet_asphalt")
    p.add_argument("--seed", type=seed, default=0)
    p.add_argument("--json", metavar="PATH")
    p.add_argument("--plots", metavar="DIR")
    p.set_defaults(handler=_robot)
    for module in ("agents.cmd_trailer", "agents.cmd_train", "agents.cmd_bench",
                   "agents.cmd_report"):
        _register(module, sub, rsub)
    return parser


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
        return handler(args)
    except (ValueError, TypeError, FileNotFoundError, json.JSONDecodeError) as err:
        parser.error(str(err))  # one line, exit code 2
    return 2  # pragma: no cover


if __name__ == "__main__":
    sys.exit(main())
