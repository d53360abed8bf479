"""The documented full PPO training run for tire_env/ABS-v0 on estimated observations.

    .venv/bin/python scripts/train_ppo.py                      # train, evaluate, report
    .venv/bin/python scripts/train_ppo.py --ship               # ... and ship the policy
    .venv/bin/python scripts/train_ppo.py --report-only PATH   # only the report of a policy
    .venv/bin/python scripts/train_ppo.py --num-envs 64        # the native batched route
    .venv/bin/python scripts/train_ppo.py --ent-coef 0.005     # with an entropy bonus
    .venv/bin/python scripts/train_ppo.py --action-mode slip   # the action sets a slip target

It runs the same training as ``tire-env train --algo ppo --env tire_env/ABS-v0
--timesteps N --out DIR --n-envs E`` (domain randomisation over surfaces, μ-jumps,
speeds 40–120 km/h and loads; estimated observations), then scores the best model on
the held-out scenarios with estimated observations and with the true states fed in
their place, beside rule_based, pid_slip, adaptive_slip and the oracle, and writes
``DIR/report.md`` and ``DIR/report.json``. ``--ship`` copies the best model and its
metadata to ``agents/data/`` (the policy the demo uses). A killed run continues with
``--resume``.

``--task traction`` trains the traction policy on ``tire_env/Traction-v0`` the same way
(randomised surfaces, μ-jumps and loads, starts from rest to 25 km/h, estimated
observations) and reports it beside the TCS (rule_based), pid_slip, adaptive_slip and
the oracle; ``--ship`` then writes ``agents/data/ppo_traction_estimated.*``.

Measured on the 2-core reference machine (seed 0, the defaults): 500 736 steps in 330 s of
training (6 min with the report); the best model (301 056 steps) has a held-out mean
efficiency of 0.952 on estimated observations — see DIR/report.md. With
``--action-mode slip`` (seed 0) the best model on the held-out scenarios is the
checkpoint at 401 408 steps (held-out mean 0.969); ``scripts/select_policy.py`` picks the
one at 351 232 steps on the project's goals (held-out mean 0.971): the shipped ABS
policy. The same seed gives the same figures.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

ENV_ID = "tire_env/ABS-v0"
TASK_ENV_IDS = {"abs": ENV_ID, "traction": "tire_env/Traction-v0"}
TIMESTEPS = 500_000
N_ENVS = 8
CONTROLLERS = ("rule_based", "pid_slip", "adaptive_slip", "oracle")


def report(policy_path: Path) -> tuple[str, dict[str, Any]]:
    """Held-out figures of the policy (estimated and true inputs) and the controllers."""
    import gymnasium as gym

    from agents import rl
    from agents.classical import make_controller

    if ENV_ID == TASK_ENV_IDS["traction"]:
        return traction_report(policy_path)

    scenarios = rl.EVAL_SCENARIOS[ENV_ID]
    est_env = gym.make(ENV_ID, observation="estimated")
    true_env = gym.make(ENV_ID, observation="true")
    policy = rl.load_policy(policy_path, env=est_env)
    t0 = time.perf_counter()
    results = {"ppo": rl.run_scenarios(policy, est_env, scenarios)}
    policy_s = time.perf_counter() - t0
    policy.bind(true_env, true_inputs=True)
    results["ppo (true inputs)"] = rl.run_scenarios(policy, true_env, scenarios)
    for name in CONTROLLERS:
        results[name] = rl.run_scenarios(make_controller(name, est_env), est_env, scenarios)
        results[f"{name} (true)"] = rl.run_scenarios(make_controller(name, true_env), true_env,
                                                     scenarios)
    main = ["ppo", "ppo (true inputs)", "rule_based", "pid_slip", "adaptive_slip", "oracle"]
    table = rl.format_eval(results["ppo"], *[(n, results[n]) for n in main[1:]], name="ppo")
    true_table = rl.format_eval(results["ppo (true inputs)"],
                                *[(f"{n} (true)", results[f"{n} (true)"]) for n in CONTROLLERS],
                                name="ppo (true inputs)")
    checks = []
    for label, m in results["ppo"].items():
        if label.startswith(("ice@", "cobblestone_wet@")) or label.endswith("ice@20m@50"):
            continue  # not in the targets (the 50 km/h dry stop ends before the jump)
        goal = 0.95 if label.endswith("@100") else 0.93
        rb = results["rule_based"][label]["stopping_distance"]
        checks.append(f"| {label} | {m['efficiency']:.3f} | ≥ {goal} | "
                      f"{'yes' if m['efficiency'] >= goal else 'NO'} | "
                      f"{m['stopping_distance']:.1f} < {rb:.1f} | "
                      f"{'yes' if m['stopping_distance'] < rb else 'NO'} |")
    meta = policy.metadata
    text = "\n".join([
        f"# PPO policy `{policy_path.name}`",
        "",
        f"{meta['num_timesteps']} steps, seed {meta['seed']}, trained in "
        f"{meta.get('wall_time', float('nan')):.0f} s on observation={meta['observation']!r}; "
        f"{policy_path.stat().st_size / 1024:.0f} KiB. Held-out episodes (nominal load); "
        f"efficiency = d*/d.",
        "",
        "## Estimated observations (ppo (true inputs): the same policy fed the true states)",
        "", table, "",
        "## True observations", "", true_table, "",
        "## Targets (estimated observations)", "",
        "| scenario | efficiency | goal | met | distance vs rule_based [m] | shorter |",
        "|---|---|---|---|---|---|", *checks, "",
        f"Policy evaluation time, estimated observations: {policy_s:.1f} s for "
        f"{len(scenarios)} episodes.",
    ])
    return text, results


def traction_report(policy_path: Path) -> tuple[str, dict[str, Any]]:
    """Held-out launches of a traction policy beside the TCS, the slip controllers and the
    oracle (estimated observations); goals: ≥ 0.95 from rest on snow and wet asphalt, a
    launch no slower than the TCS (rule_based) everywhere."""
    import gymnasium as gym

    from agents import rl
    from agents.classical import make_controller

    scenarios = rl.EVAL_SCENARIOS[ENV_ID]
    env = gym.make(ENV_ID, observation="estimated")
    policy = rl.load_policy(policy_path, env=env)
    results = {"ppo": rl.run_scenarios(policy, env, scenarios)}
    for name in CONTROLLERS:
        results[name] = rl.run_scenarios(make_controller(name, env), env, scenarios)
    table = rl.format_eval(results["ppo"], *[(n, results[n]) for n in CONTROLLERS], name="ppo")
    checks = []
    for label, m in results["ppo"].items():
        goal = 0.95 if label in ("snow@0", "wet_asphalt@0") else None
        tcs = results["rule_based"][label]["efficiency"]
        checks.append(f"| {label} | {m['efficiency']:.3f} | "
                      f"{'≥ 0.95' if goal else '-'} | "
                      f"{'-' if goal is None else ('yes' if m['efficiency'] >= goal else 'NO')} "
                      f"| {tcs:.3f} | {'yes' if m['efficiency'] >= tcs else 'NO'} |")
    meta = policy.metadata
    text = "\n".join([
        f"# PPO traction policy `{policy_path.name}`", "",
        f"{meta['num_timesteps']} steps, seed {meta['seed']}, trained in "
        f"{meta.get('wall_time', float('nan')):.0f} s on observation={meta['observation']!r}. "
        "Held-out launches (nominal load); efficiency = T*/T; rule_based is the TCS.", "",
        table, "", "| scenario | efficiency | goal | met | TCS | ≥ TCS |",
        "|---|---|---|---|---|---|", *checks])
    return text, results


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=None,
                    help="output directory (default runs/ppo_TASK)")
    ap.add_argument("--timesteps", type=int, default=TIMESTEPS)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--n-envs", type=int, default=N_ENVS)
    ap.add_argument("--vec-env", choices=("auto", "dummy", "subproc"), default="auto")
    ap.add_argument("--num-envs", type=int, default=None, metavar="N",
                    help="train on N envs in one native batched env (instead of --n-envs)")
    ap.add_argument("--eval-freq", type=int, default=100_000)
    ap.add_argument("--checkpoint-freq", type=int, default=50_000)
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--ship", action="store_true",
                    help="copy the best model to agents/data/ (the shipped policy)")
    ap.add_argument("--report-only", type=Path, metavar="POLICY",
                    help="skip training; report on this policy zip")
    ap.add_argument("--no-progress", action="store_true")
    ap.add_argument("--task", choices=sorted(TASK_ENV_IDS), default="abs",
                    help="abs (tire_env/ABS-v0, default) or traction (tire_env/Traction-v0)")
    ap.add_argument("--ent-coef", type=float, default=0.0, metavar="C",
                    help="PPO's entropy bonus (default 0): keeps the action noise from "
                         "collapsing before rare, low-torque optima are found (ice)")
    ap.add_argument("--action-mode", choices=("log", "slip"), default="log",
                    help="log: the action sets the brake (or drive) torque on a log scale "
                         "(default); slip: it sets the target of a slip loop "
                         "(agents/slip_action.py; single envs, not --num-envs)")
    args = ap.parse_args(argv)
    if args.action_mode == "slip" and args.num_envs is not None:
        ap.error("--action-mode slip trains on single envs (--n-envs), not --num-envs")
    if not 0.0 <= args.ent_coef <= 1.0:
        ap.error(f"--ent-coef={args.ent_coef} is out of range; allowed [0, 1]")
    global ENV_ID
    ENV_ID = TASK_ENV_IDS[args.task]
    if args.out is None:
        args.out = ROOT / "runs" / f"ppo_{args.task}"

    from agents import rl

    if args.report_only is not None:
        text, _ = report(args.report_only)
        print(text)
        return 0
    if args.num_envs is not None:
        args.n_envs, args.vec_env = args.num_envs, "native"
    result = rl.train("ppo", ENV_ID, args.timesteps, args.out, seed=args.seed,
                      n_envs=args.n_envs, vec_env=args.vec_env, eval_freq=args.eval_freq,
                      checkpoint_freq=args.checkpoint_freq, resume=args.resume,
                      progress_bar=not args.no_progress, action_mode=args.action_mode,
                      hyperparams={"ent_coef": args.ent_coef} if args.ent_coef else None)
    best = result.best_model_path or result.model_path
    print(f"training wall time {result.wall_time:.1f} s for {result.num_timesteps} steps "
          f"({args.n_envs} envs, {args.vec_env}); best mean held-out efficiency "
          f"{result.best_efficiency:.3f}")
    text, results = report(best)
    envs = f"--num-envs {args.n_envs}" if args.vec_env == "native" else f"--n-envs {args.n_envs}"
    if args.ent_coef:
        envs += f" --ent-coef {args.ent_coef:g}"
    if args.action_mode != "log":
        envs += f" --action-mode {args.action_mode}"
    text += (f"\n\nTraining: `scripts/train_ppo.py --task {args.task} --timesteps "
             f"{args.timesteps} --seed {args.seed} {envs}`; wall time {result.wall_time:.0f} s "
             f"(this call) for {result.num_timesteps} steps.\n")
    (args.out / "report.md").write_text(text)
    (args.out / "report.json").write_text(json.dumps(results, indent=1))
    print(text)
    if args.ship:
        rl.DATA_DIR.mkdir(parents=True, exist_ok=True)
        dst = rl.default_policy(ENV_ID)
        for src, target in ((best, dst), (best.with_suffix(".json"), dst.with_suffix(".json"))):
            tmp = target.with_name(f".{target.name}.tmp")
            shutil.copyfile(src, tmp)
            tmp.replace(target)
        rl.load_policy(dst)  # the shipped pair loads and matches its checksum
        print(f"shipped {dst} ({dst.stat().st_size / 1024:.0f} KiB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
