"""``tire-env sweep``: a grid search of a classical controller's parameters with Ray Tune.

    tire-env sweep --controller pid_slip --grid target=-0.06,-0.08,-0.10,-0.12 \\
        --grid kp=2,4,8 --grid ki=20,40 --surfaces dry_asphalt wet_asphalt snow ice \\
        --speeds 100 --json sweep.json

Each point of the grid is one Tune trial (one CPU): the controller built with those
keywords (:func:`agents.classical.make_controller`) stops on every surface and speed,
``--episodes`` times (seeds seed, seed + 1, ...; the same episodes for every trial, as
``tire-env compare`` runs them, :func:`agents.evaluate.run_episode`), and reports its
efficiency per surface (a stop the time limit cut scores 0). The command prints, and
writes as JSON, the best parameters per surface and the best over all surfaces (the
highest mean efficiency), with every trial's figures. See docs/distributed.md.
"""

from __future__ import annotations

import argparse
import inspect
import json
import math
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from agents import _argtypes as at

MAX_TRIALS = 4096
"""Largest grid accepted (the product of the --grid value counts)."""


def _grid_item(text: str) -> tuple[str, list[float]]:
    key, sep, raw = text.partition("=")
    if not sep or not key.isidentifier():
        raise argparse.ArgumentTypeError(f"{text!r} is not NAME=V1,V2,...")
    values = []
    for part in raw.split(","):
        try:
            v = float(part)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{key}: {part!r} is not a number") from None
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"{key}: {part!r} is not a finite number")
        values.append(v)
    if len(set(values)) != len(values):
        raise argparse.ArgumentTypeError(f"{key}: a value is given twice in {raw!r}")
    return key, values


def check_grid(controller: str, grid: dict[str, Sequence[float]]) -> dict[str, list[float]]:
    """The grid as lists of floats; ValueError naming an unknown parameter or a bad value."""
    from agents.classical import CONTROLLERS

    if controller not in CONTROLLERS:
        raise ValueError(f"controller {controller!r} is not valid; choose one of "
                         f"{sorted(CONTROLLERS)}")
    params = [p for p in inspect.signature(CONTROLLERS[controller].__init__).parameters.values()
              if p.kind == p.KEYWORD_ONLY]
    allowed = {p.name for p in params}
    if not grid:
        raise ValueError("give at least one --grid NAME=V1,V2,...")
    out = {}
    for key, values in grid.items():
        if key not in allowed:
            raise ValueError(f"{controller} has no parameter {key!r}; it takes "
                             f"{sorted(allowed)}")
        vals = [float(v) for v in values]
        if not vals or not all(math.isfinite(v) for v in vals):
            raise ValueError(f"--grid {key}: give finite numbers, got {list(values)!r}")
        out[key] = vals
    size = math.prod(len(v) for v in out.values())
    if size > MAX_TRIALS:
        raise ValueError(f"the grid has {size} points; the limit is {MAX_TRIALS}")
    return out


def evaluate_params(controller: str, params: dict[str, float], surfaces: Sequence[str],
                    speeds_kmh: Sequence[float], *, observation: str = "estimated",
                    episodes: int = 1, seed: int = 0, vehicle: str = "passenger_car"
                    ) -> dict[str, float]:
    """Mean efficiency per surface (over speeds and episodes; a cut stop scores 0) of
    ``controller`` built with ``params``."""
    import gymnasium as gym

    from agents.classical import make_controller
    from agents.evaluate import ENV_ID, parse_surface, run_episode

    env = gym.make(ENV_ID, vehicle=vehicle, observation=observation)
    try:
        actor = make_controller(controller, env, **params)
        out = {}
        for label in surfaces:
            effs = []
            for v in speeds_kmh:
                road = parse_surface(label, v / 3.6, vehicle)
                for ep in range(episodes):
                    row = run_episode(env, actor, seed=seed + ep,
                                      options={"road": road, "initial_speed": v / 3.6}).row
                    eff = row["efficiency"]
                    effs.append(float(eff) if row["finished"] and eff is not None else 0.0)
            out[label] = float(sum(effs) / len(effs))
    finally:
        env.close()
    return out


def sweep(controller: str, grid: dict[str, Sequence[float]], surfaces: Sequence[str],
          speeds_kmh: Sequence[float], *, observation: str = "estimated", episodes: int = 1,
          seed: int = 0, vehicle: str = "passenger_car", address: str | None = None,
          num_cpus: int | None = None) -> dict[str, Any]:
    """Run the grid as Ray Tune trials; returns the trials and the best per surface.

    Returns:
        ``{"controller", "grid", "surfaces", "speeds_kmh", "observation", "episodes",
        "seed", "trials": [{"params", "efficiency": {surface: e}, "mean_efficiency"}],
        "best_per_surface": {surface: {"params", "efficiency"}}, "best_overall":
        {"params", "mean_efficiency"}}``; trials in the grid's order, ties resolved to
        the earlier trial.
    """
    from agents.evaluate import parse_surface
    from agents.ray_train import init_ray

    grid = check_grid(controller, grid)
    surfaces, speeds_kmh = list(surfaces), [float(v) for v in speeds_kmh]
    if not surfaces or not speeds_kmh:
        raise ValueError("give at least one surface and one speed")
    for s in surfaces:
        parse_surface(s)
    for v in speeds_kmh:
        if not (math.isfinite(v) and 5.0 <= v <= 250.0):
            raise ValueError(f"speed {v!r} km/h is not valid; allowed [5, 250]")
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes={episodes!r} must be a positive integer")
    started = init_ray(address, num_cpus)
    try:
        from ray import tune

        def trial(config: dict[str, Any]) -> None:
            params = {k: config[k] for k in grid}
            eff = evaluate_params(controller, params, surfaces, speeds_kmh,
                                  observation=observation, episodes=episodes, seed=seed,
                                  vehicle=vehicle)
            tune.report({"mean_efficiency": sum(eff.values()) / len(eff),
                         **{f"efficiency/{k}": v for k, v in eff.items()}})

        with tempfile.TemporaryDirectory(prefix="tire-env-sweep-") as tmp:
            tuner = tune.Tuner(
                tune.with_resources(trial, {"cpu": 1}),
                param_space={k: tune.grid_search(v) for k, v in grid.items()},
                tune_config=tune.TuneConfig(metric="mean_efficiency", mode="max"),
                run_config=tune.RunConfig(storage_path=tmp, name="sweep", verbose=0))
            results = tuner.fit()
            errors = [r.error for r in results if r.error is not None]
            if errors:
                raise ValueError(f"{len(errors)} trial(s) failed; the first: {errors[0]}")
            trials = []
            for r in results:
                params = {k: float(r.config[k]) for k in grid}
                trials.append({"params": params,
                               "efficiency": {s: float(r.metrics[f"efficiency/{s}"])
                                              for s in surfaces},
                               "mean_efficiency": float(r.metrics["mean_efficiency"])})
    finally:
        if started:
            import ray

            ray.shutdown()
    order = {tuple(p): i for i, p in enumerate(_product(grid))}
    trials.sort(key=lambda t: order[tuple(t["params"][k] for k in grid)])
    best = {}
    for s in surfaces:
        top = max(trials, key=lambda t, s=s: t["efficiency"][s])  # max keeps the first tie
        best[s] = {"params": top["params"], "efficiency": top["efficiency"][s]}
    top = max(trials, key=lambda t: t["mean_efficiency"])
    return {"controller": controller, "grid": grid, "surfaces": surfaces,
            "speeds_kmh": speeds_kmh, "observation": observation, "episodes": episodes,
            "seed": seed, "trials": trials, "best_per_surface": best,
            "best_overall": {"params": top["params"],
                             "mean_efficiency": top["mean_efficiency"]}}


def _product(grid: dict[str, list[float]]) -> list[list[float]]:
    import itertools

    return [list(p) for p in itertools.product(*grid.values())]


def format_best(result: dict[str, Any]) -> str:
    """A Markdown table of the best parameters per surface."""
    keys = list(result["grid"])
    lines = [f"| surface | efficiency | {' | '.join(keys)} |",
             "|---|---|" + "---|" * len(keys)]
    rows = [(s, b["efficiency"], b["params"]) for s, b in result["best_per_surface"].items()]
    rows.append(("all (mean)", result["best_overall"]["mean_efficiency"],
                 result["best_overall"]["params"]))
    for s, e, p in rows:
        lines.append(f"| {s} | {e:.3f} | " + " | ".join(f"{p[k]:g}" for k in keys) + " |")
    return "\n".join(lines)


# ---- the command -------------------------------------------------------------------------------
def run(args: argparse.Namespace) -> int:
    """Handler of ``sweep``."""
    try:
        import ray  # noqa: F401
    except ImportError:
        raise ValueError("sweep needs the [ray] extra (pip install 'tire-env[ray]')") from None
    grid: dict[str, list[float]] = {}
    for key, values in args.grid:
        if key in grid:
            raise ValueError(f"--grid {key} is given twice")
        grid[key] = values
    result = sweep(args.controller, grid, args.surfaces, args.speeds,
                   observation=args.observation, episodes=args.episodes, seed=args.seed,
                   vehicle=args.vehicle, address=args.address)
    n = len(result["trials"])
    print(f"{args.controller}: {n} trials on {', '.join(args.surfaces)} at "
          f"{', '.join(f'{v:g}' for v in args.speeds)} km/h ({args.observation} "
          f"observations); the best per surface:")
    print(format_best(result))
    if args.json:
        path = Path(args.json)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(result, indent=2) + "\n")
        print(f"wrote {path}")
    return 0


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``sweep`` to the ``tire-env`` sub-parsers."""
    p = subparsers.add_parser(
        "sweep", help="grid search of a classical controller's parameters (Ray Tune)",
        description="Grid search of a classical controller's keyword parameters with Ray "
                    "Tune (the [ray] extra): one trial per grid point, each stopping on "
                    "every surface and speed; prints the best parameters per surface and "
                    "over all, --json writes every trial (docs/distributed.md).")
    p.add_argument("--controller", default="pid_slip",
                   help="controller whose keywords to search (default pid_slip)")
    p.add_argument("--grid", action="append", type=_grid_item, default=[], required=True,
                   metavar="NAME=V1,V2,...",
                   help="a parameter and its values, repeatable (pid_slip: target, kp, ki, "
                        "kd; the target slip is negative when braking)")
    p.add_argument("--surfaces", nargs="+", metavar="NAME",
                   default=["dry_asphalt", "wet_asphalt", "snow", "ice"],
                   help="surfaces or FROM->TO μ-jumps (default: dry_asphalt wet_asphalt "
                        "snow ice)")
    p.add_argument("--speeds", nargs="+", type=float, metavar="KMH", default=[100.0],
                   help="initial speeds [km/h] (default 100)")
    p.add_argument("--observations", choices=["estimated", "true"], default="estimated",
                   dest="observation", help="what the controller reads (default estimated)")
    p.add_argument("--episodes", type=at.positive_int, default=1,
                   help="episodes per scenario (seeds seed, seed+1, ...)")
    p.add_argument("--seed", type=at.seed, default=0)
    p.add_argument("--vehicle", type=at.vehicle, default="passenger_car", metavar="NAME|FILE")
    p.add_argument("--address", default=None, metavar="ADDR",
                   help="the Ray cluster (auto, or host:port); default: a local instance")
    p.add_argument("--json", metavar="PATH", help="write the trials and the best as JSON")
    p.set_defaults(handler=run)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m agents.ray_sweep``."""
    from agents.cli import main as cli_main

    return cli_main(["sweep", *(argv or sys.argv[1:])])


if __name__ == "__main__":
    sys.exit(main())
