"""The ``tire-env plot`` sub-command: the learning curves of a ``tire-env train`` run.

    tire-env plot runs/ppo                      runs/ppo/learning_curves.png
    tire-env plot runs/ppo --format pdf --out fig/ppo_curves

Held-out efficiency per scenario against env steps and against wall time (from
``RUN_DIR/eval.jsonl``), with the mean over the scenarios, and the levels of the
``rule_based`` and ``oracle`` controllers on the same scenarios and seeds as horizontal
lines (computed once and kept in ``RUN_DIR/references.json``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from agents import _argtypes as at

REFERENCE_CONTROLLERS = ("rule_based", "oracle")


def read_evals(run_dir: Path) -> list[dict[str, Any]]:
    """The evaluation lines of a run (a cut last line, from a killed run, is skipped)."""
    path = run_dir / "eval.jsonl"
    if not path.is_file():
        raise FileNotFoundError(f"RUN_DIR {str(run_dir)!r} has no eval.jsonl; give the --out "
                                "directory of a tire-env train run")
    evals = []
    for line in path.read_text().splitlines():
        try:
            e = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(e, dict) and "num_timesteps" in e and isinstance(e.get("efficiency"), dict):
            evals.append(e)
    if not evals:
        raise ValueError(f"{path} holds no evaluation yet")
    return evals


def run_settings(run_dir: Path) -> dict[str, Any]:
    """env_id, env_kwargs and seed of a run, from its policy or checkpoint metadata."""
    candidates = [run_dir / "model.json", run_dir / "best_model.json",
                  *sorted((run_dir / "checkpoints").glob("ckpt_*.json"), reverse=True)]
    for p in candidates:
        try:
            meta = json.loads(p.read_text())
        except (OSError, json.JSONDecodeError):
            continue
        if isinstance(meta, dict) and isinstance(meta.get("env_id"), str) \
                and isinstance(meta.get("env_kwargs"), dict):
            return {"env_id": meta["env_id"], "env_kwargs": meta["env_kwargs"],
                    "seed": int(meta.get("seed", 0))}
    raise ValueError(f"RUN_DIR {str(run_dir)!r} has no model.json, best_model.json or "
                     "checkpoint metadata to read the env from; pass --no-references")


def references(run_dir: Path, labels: list[str]) -> dict[str, dict[str, float]]:
    """Efficiency by scenario label of :data:`REFERENCE_CONTROLLERS` on the run's held-out
    scenarios and seeds (cached in ``RUN_DIR/references.json``)."""
    import gymnasium as gym

    import tire_env
    from agents import rl
    from agents.classical import CONTROLLERS, make_controller

    settings = run_settings(run_dir)
    key = {**settings, "labels": labels, "tire_env_version": tire_env.__version__}
    cache = run_dir / "references.json"
    try:
        stored = json.loads(cache.read_text())
        if stored.get("key") == key:
            return stored["efficiency"]
    except (OSError, json.JSONDecodeError, AttributeError, KeyError):
        pass
    scenarios = rl.select_scenarios(settings["env_id"], labels)
    kw = rl.eval_env_kwargs(settings["env_kwargs"])
    kw["action_type"] = "continuous"  # the classical controllers act on the torque
    env = gym.make(settings["env_id"], **kw)
    out: dict[str, dict[str, float]] = {}
    for name in REFERENCE_CONTROLLERS:
        if name not in CONTROLLERS or env.unwrapped.task not in CONTROLLERS[name].tasks:
            continue
        res = rl.run_scenarios(make_controller(name, env), env, scenarios,
                               seed=10_000 + settings["seed"])
        out[name] = {label: float(m.get("efficiency", 0.0)) for label, m in res.items()}
    env.close()
    cache.write_text(json.dumps({"key": key, "efficiency": out}, indent=2) + "\n")
    return out


def run(args: argparse.Namespace) -> int:
    """Handler of ``plot``."""
    from tire_env import _plotting

    run_dir = Path(args.run_dir)
    if not run_dir.is_dir():
        raise FileNotFoundError(f"RUN_DIR {str(run_dir)!r} is not a directory")
    evals = read_evals(run_dir)
    labels = list(dict.fromkeys(k for e in evals for k in e["efficiency"]))
    refs = None
    if not args.no_references:
        print(f"reference levels of {', '.join(REFERENCE_CONTROLLERS)} on {len(labels)} "
              "scenarios (cached in references.json) ...", flush=True)
        refs = references(run_dir, labels)
    fig = _plotting.learning_curves(
        evals, title=f"{run_dir.name}: held-out efficiency per scenario "
                     f"({len(evals)} evaluations, last at {evals[-1]['num_timesteps']} steps)",
        references=refs)
    out = _plotting.save(fig, args.out or run_dir / "learning_curves", args.format, args.dpi)
    print(f"wrote {out}")
    return 0


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``plot`` to the ``tire-env`` sub-parsers."""
    p = subparsers.add_parser(
        "plot", help="learning curves of a tire-env train run",
        description="Draw the learning curves of a `tire-env train --out RUN_DIR` run: "
                    "held-out efficiency per scenario (and their mean) against env steps and "
                    "wall time, with the rule_based and oracle levels on the same scenarios "
                    "as lines. Writes RUN_DIR/learning_curves.<format> (or --out) and "
                    "RUN_DIR/references.json (the reference levels, reused next time).")
    p.add_argument("run_dir", metavar="RUN_DIR", help="the --out directory of tire-env train")
    p.add_argument("--out", metavar="PATH", default=None,
                   help="figure path (default: RUN_DIR/learning_curves.<format>)")
    p.add_argument("--no-references", action="store_true",
                   help="no rule_based/oracle lines (nothing is simulated)")
    at.add_figure_flags(p)
    p.set_defaults(handler=run)
    return p
