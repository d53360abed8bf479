"""The figures of docs/distributed.md, printed as JSON (needs the [ray] extra).

    python scripts/ray_bench.py --json docs/results/distributed.json            # ~10 min
    python scripts/ray_bench.py --skip rllib sb3 compare --train 120000 \
        --json docs/results/distributed_train.json

On one local Ray instance of ``--num-cpus`` CPUs (default 2):

* ``rllib``: RLlib PPO on ``tire_env/ABS-v0`` (agents/ray_train.py: 64 native envs per env
  runner, rollouts of 16 steps) with 1 and 2 env runners, ``--iterations`` training
  iterations after one warm-up: env steps per second of training (sampling and update),
  and of sampling alone per env runner (Ray's ``sample`` timer of each runner);
* ``sb3``: the SB3 route on the same machine for the same number of env steps (PPO,
  one native batched env of 64, ``agents.rl.default_hyperparams(native=True)``);
* ``compare``: the default ``tire-env compare`` suite serial and as Ray tasks
  (agents/ray_compare.py; ``--compare-speeds`` runs it at those speeds only), wall time
  of each and whether the rows are identical;
* ``train`` (with ``--train T``): an RLlib PPO run of T env steps (2 env runners × 64
  envs) evaluated on dry asphalt from 100 km/h every ``--eval-freq`` steps: the held-out
  efficiency against env steps and wall time.

Timings depend on the machine and on what else runs on it: the load average before and
after is recorded beside them. No test asserts a time.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _load() -> float:
    return round(os.getloadavg()[0], 2)


def rllib_throughput(env_runners: int, iterations: int, num_envs: int = 64) -> dict[str, Any]:
    """Training and sampling throughput of RLlib PPO with ``env_runners`` runners."""
    from agents import ray_train, rl

    spec = rl.TrainEnv("tire_env/ABS-v0", rl.default_env_kwargs("tire_env/ABS-v0"), 0.25, 0.5,
                       True, "log", 0.05)
    hp = ray_train.rllib_hyperparams(env_runners, num_envs)
    t0 = time.perf_counter()
    algo = ray_train.ppo_config(spec, hp, env_runners=env_runners, num_envs=num_envs,
                                timesteps=10**7, seed=0).build_algo()
    build = time.perf_counter() - t0
    try:
        algo.train()  # warm-up: the envs' first reset fills their caches
        steps = wall = sample = 0.0
        for _ in range(iterations):
            r = algo.train()
            steps += float(r["env_runners"]["num_env_steps_sampled"])
            wall += float(r["time_this_iter_s"])
            sample += float(r["env_runners"]["sample"])  # mean over the runners [s]
    finally:
        algo.stop()
    runners = max(env_runners, 1)
    return {"env_runners": env_runners, "num_envs_per_runner": num_envs,
            "env_steps_per_iteration": int(steps / iterations), "iterations": iterations,
            "build_s": round(build, 1),
            "train_env_steps_per_s": round(steps / wall, 1),
            "sample_env_steps_per_s_per_runner": round(steps / runners / sample, 1)}


def sb3_throughput(timesteps: int, num_envs: int = 64) -> dict[str, Any]:
    """PPO training throughput of the SB3 route (one native batched env)."""
    import torch
    from stable_baselines3 import PPO

    from agents import rl

    torch.set_num_threads(1)
    spec = rl.TrainEnv("tire_env/ABS-v0", rl.default_env_kwargs("tire_env/ABS-v0"), 0.25, 0.5,
                       True, "log", 0.05)
    hp = rl.default_hyperparams("ppo", num_envs, native=True)
    hp["learning_rate"] = 1e-3
    venv = spec.native(num_envs)
    try:
        model = PPO("MlpPolicy", venv, seed=0, device="cpu", verbose=0, **hp)
        model.learn(hp["n_steps"] * num_envs)  # warm-up, as for RLlib
        t0 = time.perf_counter()
        model.learn(timesteps, reset_num_timesteps=False)
        wall = time.perf_counter() - t0
        steps = model.num_timesteps - hp["n_steps"] * num_envs
    finally:
        venv.close()
    return {"num_envs": num_envs, "env_steps": int(steps),
            "train_env_steps_per_s": round(steps / wall, 1)}


def compare_wall_time(speeds_kmh: list[float] | None = None) -> dict[str, Any]:
    """The default ``tire-env compare`` suite (its controllers and surfaces; ``speeds_kmh``
    None: its speeds too), serial and as Ray tasks."""
    import ray

    from agents.cli import _default_controllers
    from agents.evaluate import compare
    from agents.ray_compare import compare_ray

    controllers = _default_controllers("abs")
    t0 = time.perf_counter()
    serial, _ = compare(controllers, speeds_kmh=speeds_kmh)
    t_serial = time.perf_counter() - t0
    t0 = time.perf_counter()
    remote, _ = compare_ray(controllers, speeds_kmh=speeds_kmh)
    t_ray = time.perf_counter() - t0
    return {"controllers": controllers, "episodes": len(serial),
            "speeds_kmh": sorted({r["initial_speed_kmh"] for r in serial}),
            "cpus": int(ray.cluster_resources().get("CPU", 0)),
            "serial_s": round(t_serial, 1), "ray_s": round(t_ray, 1),
            "speed_up": round(t_serial / t_ray, 2), "rows_identical": remote == serial}


def train_curve(timesteps: int, eval_freq: int) -> dict[str, Any]:
    """An RLlib PPO run evaluated on dry asphalt from 100 km/h."""
    from agents import ray_train

    with tempfile.TemporaryDirectory(prefix="ray-bench-") as tmp:
        res = ray_train.train("tire_env/ABS-v0", timesteps, Path(tmp) / "run", env_runners=2,
                              num_envs=64, eval_scenarios=["dry_asphalt@100"],
                              eval_freq=eval_freq, checkpoint_freq=0, verbose=1)
        lines = [json.loads(x) for x in (Path(tmp) / "run" / "eval.jsonl").read_text()
                 .splitlines()]
    curve = [{"env_steps": ln["num_timesteps"], "wall_time_s": round(ln["wall_time"], 1),
              "efficiency": round(ln["efficiency"]["dry_asphalt@100"], 4)} for ln in lines]
    best = max(curve, key=lambda c: c["efficiency"])
    return {"scenario": "dry_asphalt@100", "env_runners": 2, "num_envs_per_runner": 64,
            "timesteps": res.num_timesteps, "wall_time_s": round(res.wall_time, 1),
            "curve": curve, "best": best, "goal": 0.93, "reached": best["efficiency"] >= 0.93}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--num-cpus", type=int, default=2)
    p.add_argument("--iterations", type=int, default=4,
                   help="measured RLlib iterations per setting (after one warm-up)")
    p.add_argument("--train", type=int, default=0, metavar="T",
                   help="also an RLlib PPO run of T env steps on dry asphalt at 100 km/h")
    p.add_argument("--eval-freq", type=int, default=25_000)
    p.add_argument("--compare-speeds", nargs="+", type=float, default=None, metavar="KMH",
                   help="speeds of the compare suite (default: the suite's, 50 and 100)")
    p.add_argument("--skip", nargs="*", default=[], choices=["rllib", "sb3", "compare"])
    p.add_argument("--json", metavar="PATH", help="also write the JSON here")
    args = p.parse_args(argv)
    import ray

    from agents.ray_train import init_ray

    out: dict[str, Any] = {
        "command": "python scripts/ray_bench.py " + " ".join(argv or sys.argv[1:]),
        "python": platform.python_version(), "ray": ray.__version__,
        "cpus": os.cpu_count(), "ray_num_cpus": args.num_cpus, "load_before": _load()}
    t0 = time.perf_counter()
    init_ray(num_cpus=args.num_cpus)
    try:
        if "rllib" not in args.skip:
            out["rllib"] = [rllib_throughput(k, args.iterations) for k in (1, 2)]
        if "sb3" not in args.skip:
            steps = out["rllib"][-1]["env_steps_per_iteration"] * args.iterations \
                if "rllib" in out else 8192
            out["sb3"] = sb3_throughput(steps)
        if "compare" not in args.skip:
            out["compare"] = compare_wall_time(args.compare_speeds)
        if args.train:
            out["train"] = train_curve(args.train, args.eval_freq)
    finally:
        ray.shutdown()
    out["load_after"] = _load()
    out["wall_time_s"] = round(time.perf_counter() - t0, 1)
    text = json.dumps(out, indent=2)
    print(text)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
