"""Pick the PPO checkpoint of a training run that meets most of the project's ABS goals on the
full default ``tire-env compare`` suite (estimated observations).

    .venv/bin/python scripts/select_policy.py runs/A runs/A_keep       # score, pick
    .venv/bin/python scripts/select_policy.py runs/A runs/A_keep --ship
    .venv/bin/python scripts/select_policy.py runs/A runs/A_keep --steps 900000 --ship

The training keeps only its last three checkpoints, so copy ``RUN/checkpoints/ckpt_*``
elsewhere while it runs (``CKPT_DIR``; default ``RUN/checkpoints``). Each checkpoint is
written as a policy (the run's metadata, ``CKPT_DIR/policies/``) and run on the default
suite — the surfaces and μ-jumps of :mod:`agents.evaluate` at 50 and 100 km/h, seed 0,
the rows ``tire-env compare --controllers ppo --policy PATH`` prints — beside rule_based.
The goals: efficiency ≥ 0.95 from 100 km/h and ≥ 0.93 from 50 km/h on dry_asphalt,
wet_asphalt, snow, ice and cobblestone_wet, on both μ-jumps within 0.02 of the oracle
(run on the same suite), and a shorter stop than rule_based in every scenario.

``--task traction`` picks a traction policy the same way on the ``tire-env compare --task
traction`` suite (launches from rest and 20 km/h on snow, ice, wet asphalt, wet
cobblestone and μ-jumps both ways), beside the TCS (rule_based): the goals are
efficiency ≥ 0.95 from rest on snow and wet asphalt, and a launch no slower than the TCS
in every scenario.

A checkpoint qualifies if it stops (launches) shorter than rule_based everywhere and
meets every goal the reference policy (default: the shipped one) meets; among those the most goals
win, then the highest lowest margin to a goal, then the mean efficiency. ``--ship``
writes the winner (with the held-out figures of :data:`agents.rl.EVAL_SCENARIOS` in its
metadata, as the training's best model has) to ``agents/data/`` — only if it meets more
goals than the reference (or, with ``--force``, when the training itself has changed and
the shipped policy must be the one its command now trains).
"""

from __future__ import annotations

import argparse
import json
import math
import re
import shutil
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

ENV_ID = "tire_env/ABS-v0"
GOAL_SURFACES = ("dry_asphalt", "wet_asphalt", "snow", "ice", "cobblestone_wet")
GOAL = {100.0: 0.95, 50.0: 0.93}
JUMPS = ("dry_asphalt->ice", "ice->dry_asphalt")
JUMP_MARGIN = 0.02
"""On a μ-jump the goal is the oracle's efficiency on the same suite less this."""
TASKS = {
    "abs": {"env_id": ENV_ID, "surfaces": GOAL_SURFACES, "goal": GOAL, "jumps": JUMPS,
            "cost": "stopping_distance_m"},
    "traction": {"env_id": "tire_env/Traction-v0", "surfaces": ("snow", "wet_asphalt"),
                 "goal": {0.0: 0.95}, "jumps": (), "cost": "launch_time_s"},
}
CKPT_RE = re.compile(r"^ckpt_(\d+)\.zip$")
TASK = "abs"
"""The task being selected for (set by ``--task``)."""


def suite(controller: str, policy: Path | None = None) -> dict[tuple[str, float], dict]:
    """The default compare suite, estimated observations: rows by (surface, speed)."""
    from agents.evaluate import compare

    rows, _ = compare([controller], policy_path=None if policy is None else str(policy),
                      task=TASK)
    return {(r["surface"], float(r["initial_speed_kmh"])): r for r in rows}


def goal_table(oracle: dict | None) -> dict[tuple[str, float], float]:
    """The efficiency goal of each (surface, speed): the task's fixed goals, and on the
    μ-jumps the oracle's efficiency there less :data:`JUMP_MARGIN`."""
    task = TASKS[TASK]
    goals = {(s, v): g for s in task["surfaces"] for v, g in task["goal"].items()}
    for s in task["jumps"]:
        for v in task["goal"]:
            assert oracle is not None
            goals[(s, v)] = (oracle[(s, v)]["efficiency"] or 0.0) - JUMP_MARGIN
    return goals


def score(rows: dict, rule: dict, goals: dict[tuple[str, float], float]) -> dict[str, Any]:
    """Goals met, the lowest margin to a goal, whether every episode beats rule_based
    (shorter stop, or a launch no slower)."""
    task = TASKS[TASK]
    met, margins = [], []
    for (s, v), goal in goals.items():
        margin = (rows[(s, v)]["efficiency"] or 0.0) - goal
        margins.append(margin)
        if margin >= 0:
            met.append(f"{s}@{v:.0f}")
    cost = task["cost"]

    def _cost(r: dict) -> float:  # a stop or launch that never ended costs the most
        return math.inf if r[cost] is None else float(r[cost])

    if TASK == "abs":
        longer = [f"{s}@{v:.0f}" for (s, v), r in rows.items()
                  if _cost(r) >= _cost(rule[(s, v)])]
    else:
        longer = [f"{s}@{v:.0f}" for (s, v), r in rows.items()
                  if _cost(r) > _cost(rule[(s, v)])]
    effs = [r["efficiency"] or 0.0 for r in rows.values()]
    return {"met": met, "min_margin": min(margins), "longer_than_rule_based": longer,
            "mean_efficiency": sum(effs) / len(effs)}


def _fmt(x: float | None, spec: str) -> str:
    """``x`` formatted, or "-" for null (an episode that never ended)."""
    return "-".rjust(int(spec.split(".")[0] or 1)) if x is None else format(x, spec)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", type=Path, help="training output directory (its best_model.json "
                                           "gives the metadata)")
    ap.add_argument("ckpt_dir", type=Path, nargs="?", help="where the ckpt_N.zip files are")
    ap.add_argument("--reference", type=Path, default=None,
                    help="policy whose goals must be kept (default: the shipped one)")
    ap.add_argument("--steps", type=int, default=None, help="only this checkpoint")
    ap.add_argument("--ship", action="store_true", help="copy the winner to agents/data/")
    ap.add_argument("--force", action="store_true",
                    help="with --ship: ship the winner even if it meets no more goals than "
                         "the reference (when the training itself changed, e.g. the slip "
                         "loop, so that the shipped policy is the one its command trains)")
    ap.add_argument("--task", choices=sorted(TASKS), default="abs")
    args = ap.parse_args(argv)
    global TASK
    TASK = args.task
    env_id = TASKS[TASK]["env_id"]

    import gymnasium as gym

    from agents import rl

    ckpt_dir = args.ckpt_dir or args.run / "checkpoints"
    template = json.loads((args.run / "best_model.json").read_text())
    for key in ("sha256", "size", "eval_results", "mean_efficiency"):
        template.pop(key, None)
    ckpts = sorted((int(m[1]), p) for p in ckpt_dir.glob("ckpt_*.zip")
                   if (m := CKPT_RE.match(p.name)))
    if args.steps is not None:
        ckpts = [c for c in ckpts if c[0] == args.steps]
    if not ckpts:
        print(f"no checkpoints in {ckpt_dir}", file=sys.stderr)
        return 2

    rule = suite("rule_based")
    goals = goal_table(suite("oracle") if TASKS[TASK]["jumps"] else None)
    ref_path = args.reference or rl.default_policy(env_id)
    if ref_path.is_file():
        ref = score(suite("ppo", ref_path), rule, goals)
    else:  # nothing shipped yet: any checkpoint that beats rule_based qualifies
        ref = {"met": [], "mean_efficiency": 0.0, "min_margin": -1.0}
    print(f"reference: {len(ref['met'])} goals, mean {ref['mean_efficiency']:.3f}, "
          f"misses {sorted(set(f'{s}@{v:.0f}' for s, v in goals) - set(ref['met']))}")
    out_dir = ckpt_dir / "policies"
    out_dir.mkdir(exist_ok=True)
    table: list[tuple[int, Path, dict, dict]] = []
    for n, path in ckpts:
        model = rl.build_inference_model(  # read as data: nothing is unpickled
            "ppo", rl.read_model_file(path),
            *rl.policy_spaces(template["observation_fields"], template["action_type"]))
        state_p = path.with_suffix(".json")
        state = json.loads(state_p.read_text()) if state_p.is_file() else {}
        meta = dict(template, num_timesteps=n, wall_time=state.get("wall_time"))
        pol = rl.save_policy(model, out_dir / path.name, meta)
        rows = suite("ppo", pol)
        sc = score(rows, rule, goals)
        table.append((n, pol, rows, sc))
        ok = not sc["longer_than_rule_based"] and set(ref["met"]) <= set(sc["met"])
        print(f"{n:8d}  goals {len(sc['met']):2d}  min margin {sc['min_margin']:+.3f}  "
              f"mean {sc['mean_efficiency']:.3f}  {'qualifies' if ok else 'no'}  "
              + " ".join(_fmt(rows[key]['efficiency'], '.3f') for key in goals)
              + (f"  longer: {sc['longer_than_rule_based']}" if sc["longer_than_rule_based"]
                 else ""), flush=True)
    fit = [t for t in table if not t[3]["longer_than_rule_based"]
           and set(ref["met"]) <= set(t[3]["met"])]
    if not fit:
        print("no checkpoint keeps the reference's goals and beats rule_based everywhere")
        return 1
    n, pol, rows, sc = max(fit, key=lambda t: (len(t[3]["met"]), t[3]["min_margin"],
                                                 t[3]["mean_efficiency"]))
    print(f"best: {n} steps, {len(sc['met'])} goals (reference {len(ref['met'])})")
    cost = TASKS[TASK]["cost"]

    for (s, v), r in rows.items():
        b = rule[(s, v)]
        print(f"  {s:18s} {v:5.0f}  ppo {_fmt(r['efficiency'], '5.3f')}  "
              f"{_fmt(r[cost], '7.2f')}  rule_based {_fmt(b['efficiency'], '5.3f')} "
              f"{_fmt(b[cost], '7.2f')}  ({cost})")
    if args.ship:
        if len(sc["met"]) <= len(ref["met"]) and ref_path.is_file() and not args.force:
            print("not shipped: it meets no more goals than the reference")
            return 1
        env = gym.make(env_id, observation="estimated")
        policy = rl.load_policy(pol, env=env)
        results = rl.run_scenarios(policy, env, rl.EVAL_SCENARIOS[env_id],
                                   seed=10_000 + int(template["seed"]))
        run_steps = json.loads((args.run / "model.json").read_text())["num_timesteps"] \
            if (args.run / "model.json").is_file() else None
        meta = dict(policy.metadata, eval_results=results,
                    mean_efficiency=rl.mean_efficiency(results),
                    selection={"by": "scripts/select_policy.py", "checkpoint": n,
                               "run_timesteps": run_steps, "goals_met": sc["met"]})
        for key in ("sha256", "size"):
            meta.pop(key)
        final = rl.save_policy(policy.model, args.run / "selected.zip", meta)
        dst = rl.default_policy(env_id)
        for src, target in ((final, dst), (final.with_suffix(".json"),
                                           dst.with_suffix(".json"))):
            tmp = target.with_name(f".{target.name}.tmp")
            shutil.copyfile(src, tmp)
            tmp.replace(target)
        rl.load_policy(dst)
        print(f"shipped {dst} ({dst.stat().st_size / 1024:.0f} KiB), held-out mean "
              f"{meta['mean_efficiency']:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
