"""The ``tire-env train`` sub-command (wired into :mod:`agents.cli` by ``register``).

    tire-env train --algo ppo --env tire_env/ABS-v0 --timesteps 300000 --out runs/ppo
    tire-env train ... --resume          # continue a killed run from its last checkpoint
    tire-env train ... --num-envs 64     # 64 envs in one native batched env
    tire-env plot runs/ppo               # its learning curves
    tire-env train --backend rllib --algo ppo --env tire_env/ABS-v0 --env-runners 2 \
        --num-envs 64 --timesteps 300000 --out runs/rllib   # RLlib (pip install 'tire-env[ray]')

A bad flag value prints one line naming it and exits with code 2. Also runnable alone:
``python -m agents.cmd_train --algo ppo ...``.
"""

from __future__ import annotations

import argparse
import ast
import sys
from collections.abc import Sequence
from typing import Any

from agents import _argtypes as at
from agents._argtypes import seed

ALGOS = ("ppo", "sac", "td3", "dqn")  # = agents.rl.ALGOS, kept here so --help stays light
ENV_IDS = ("tire_env/ABS-v0", "tire_env/Traction-v0")
OBSERVATIONS = ("estimated", "true", "both")


def _int_at_least(low: int) -> Any:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {value}")
        return value

    parse.__name__ = f"integer >= {low}"
    return parse


def _probability(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"must be in [0, 1], got {value}")
    return value


def _labels(text: str) -> list[str]:
    labels = [t.strip() for t in text.split(",") if t.strip()]
    if not labels:
        raise argparse.ArgumentTypeError("give at least one scenario label")
    return labels


def _key_value(text: str) -> tuple[str, Any]:
    key, sep, raw = text.partition("=")
    if not sep or not key.isidentifier():
        raise argparse.ArgumentTypeError(f"{text!r} is not KEY=VALUE")
    try:
        value = ast.literal_eval(raw)
    except (ValueError, SyntaxError):
        value = raw  # a bare word, e.g. activation names
    return key, value


def _one_line_errors(parser: argparse.ArgumentParser) -> None:
    """Make ``parser.error`` print only ``prog: error: message`` (no usage block)."""

    def error(message: str) -> None:  # argparse calls this, then expects no return
        parser.exit(2, f"{parser.prog}: error: {message}\n")

    parser.error = error  # type: ignore[method-assign]


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The ``train`` flags."""
    p.add_argument("--algo", required=True, choices=ALGOS, type=str.lower,
                   help="PPO, SAC, TD3 (continuous brake torque) or DQN (discrete valve)")
    p.add_argument("--env", required=True, choices=ENV_IDS, metavar="ID",
                   help=f"registered env id, one of {', '.join(ENV_IDS)}")
    p.add_argument("--timesteps", required=True, type=_int_at_least(1), metavar="N",
                   help="total env steps (a resumed run continues up to this total)")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output directory: model.zip/.json, best_model.zip/.json, "
                        "checkpoints/, tb/ (TensorBoard), eval.jsonl + eval.csv (held-out "
                        "evaluations), episodes.csv (every training episode's metrics)")
    p.add_argument("--seed", type=seed, default=0, metavar="N",
                   help="seed of torch, numpy, envs and evaluation")
    p.add_argument("--observations", choices=OBSERVATIONS, default="estimated",
                   dest="observation", help="what the agent observes (estimated: as a real car)")
    p.add_argument("--observation", choices=OBSERVATIONS, default=argparse.SUPPRESS,
                   dest="observation", help=argparse.SUPPRESS)  # deprecated spelling
    p.add_argument("--vehicle", type=at.vehicle, default=None, metavar="NAME|FILE",
                   help="vehicle preset or .toml/.json parameter file (default: the env's, "
                        "passenger_car)")
    p.add_argument("--num-envs", type=_int_at_least(1), default=None, metavar="N",
                   help="training envs (8 when not given); with --num-envs alone they run in "
                        "one native batched env (agents/sb3_vec.py: the same training "
                        "problem, cheaper env steps); --backend rllib: envs per env runner, "
                        "in one native vector env (default 64)")
    p.add_argument("--vec-env", choices=("auto", "dummy", "subproc", "native"), default=None,
                   help="how the envs run: native (the batched env; the default with "
                        "--num-envs), auto or dummy (single envs in process; the default "
                        "without it), subproc (one process per env)")
    p.add_argument("--n-envs", type=_int_at_least(1), default=None, dest="n_envs",
                   help=argparse.SUPPRESS)  # deprecated: --num-envs N --vec-env auto
    p.add_argument("--eval-freq", type=_int_at_least(0), default=50_000, metavar="N",
                   help="env steps between held-out evaluations (0: only at the end)")
    p.add_argument("--checkpoint-freq", type=_int_at_least(0), default=20_000, metavar="N",
                   help="env steps between atomic checkpoints (0: only at the end)")
    p.add_argument("--resume", action="store_true",
                   help="continue from the latest complete checkpoint in DIR")
    p.add_argument("--trust-pickle", action="store_true",
                   help="allow --resume of a SAC/TD3/DQN run from a checkpoint with a replay "
                        "buffer: stable-baselines3 stores it as a pickle, and loading a "
                        "pickle runs any code its author put in it; use only on runs you "
                        "made yourself (model files are always read as data); with --backend "
                        "rllib every --resume needs it (Ray's checkpoints are pickles)")
    p.add_argument("--eval-scenarios", type=_labels, default=None, metavar="LABELS",
                   help="comma-separated held-out scenario labels (default: all), "
                        "e.g. dry_asphalt@50,snow@100")
    p.add_argument("--mu-jump-prob", type=_probability, default=0.25, metavar="P",
                   help="share of training episodes on a random μ-jump road (ABS)")
    p.add_argument("--surface-alpha", type=float, default=0.5, metavar="A",
                   help="surface draw probabilities ∝ μ_peak^A (0: equal episodes per "
                        "surface, 1: equal env steps; default 0.5)")
    p.add_argument("--action-mode", choices=("log", "direct", "slip"), default=None,
                   help="how the action reaches the env: log (the torque on a log scale; "
                        "the default for ppo/sac/td3), direct (the env's own action; dqn), "
                        "slip (the target of a slip loop, agents/slip_action.py; single "
                        "envs only)")
    p.add_argument("--action-rate-penalty", type=float, default=None, metavar="C",
                   help="reward penalty C·(a_t − a_{t−1})² against chattering (default 0.05; "
                        "0 for dqn and --action-mode slip)")
    p.add_argument("--hp", action="append", type=_key_value, default=[], metavar="KEY=VALUE",
                   help="algorithm hyper-parameter override, repeatable (e.g. n_steps=256)")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar (nor the final evaluation's progress line)")
    p.add_argument("--no-tensorboard", action="store_true", help="no TensorBoard logs")
    p.add_argument("--backend", choices=("sb3", "rllib"), default="sb3",
                   help="sb3: stable-baselines3 on this machine (default); rllib: Ray RLlib's "
                        "PPO with --env-runners env runners of --num-envs native vector envs "
                        "each (the [ray] extra; docs/distributed.md)")
    p.add_argument("--env-runners", type=_int_at_least(0), default=2, metavar="K",
                   help="rllib: env runners (Ray actors, one CPU each; 0: sample in the "
                        "driver; default 2)")
    p.add_argument("--address", default=None, metavar="ADDR",
                   help="rllib: the Ray cluster to run on (auto, or host:port of `ray start "
                        "--head`); default: a local Ray instance")
    p.add_argument("--num-cpus", type=_int_at_least(1), default=None, metavar="N",
                   help="rllib: CPUs of the local Ray instance (default: the machine's)")


def run(args: argparse.Namespace) -> int:
    """Handler of ``train``: returns the exit code (2 for a bad value, one line)."""
    prog = getattr(args, "prog", "tire-env train")
    if args.n_envs is not None:
        if args.num_envs is not None:
            print(f"{prog}: error: give --num-envs only (--n-envs is its old spelling)",
                  file=sys.stderr)
            return 2
        print(f"{prog}: --n-envs is deprecated; use --num-envs {args.n_envs} --vec-env "
              f"{args.vec_env or 'auto'}", file=sys.stderr)
        n_envs, vec_env = args.n_envs, args.vec_env or "auto"
    elif args.num_envs is not None:
        n_envs, vec_env = args.num_envs, args.vec_env or "native"
    else:
        n_envs, vec_env = 8, args.vec_env or "auto"
    env_kwargs: dict[str, Any] = {"observation": args.observation}
    if args.vehicle is not None:
        env_kwargs["vehicle"] = args.vehicle
    if args.backend == "rllib":
        return _run_rllib(args, prog, env_kwargs)
    try:
        from agents import rl

        result = rl.train(args.algo, args.env, args.timesteps, args.out, seed=args.seed,
                          env_kwargs=env_kwargs, n_envs=n_envs,
                          vec_env=vec_env, eval_freq=args.eval_freq,
                          checkpoint_freq=args.checkpoint_freq, resume=args.resume,
                          progress_bar=not args.no_progress,
                          tensorboard=not args.no_tensorboard, hyperparams=dict(args.hp),
                          mu_jump_prob=args.mu_jump_prob, surface_alpha=args.surface_alpha,
                          action_mode=args.action_mode,
                          action_rate_penalty=args.action_rate_penalty,
                          eval_scenarios=args.eval_scenarios,
                          trust_pickle=args.trust_pickle)
    except (ValueError, TypeError, FileNotFoundError) as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 2
    except ImportError as err:
        print(f"{prog}: error: training needs the [rl] extra (pip install 'tire-env[rl]'): "
              f"{err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted; continue with the same command and --resume",
              file=sys.stderr)
        return 130
    print(rl.format_eval(result.eval, name=args.algo))
    print(f"model: {result.model_path}  best: {result.best_model_path}  "
          f"steps: {result.num_timesteps}  wall time: {result.wall_time:.1f} s")
    return 0


def _run_rllib(args: argparse.Namespace, prog: str, env_kwargs: dict[str, Any]) -> int:
    """``train --backend rllib``: PPO on Ray RLlib (:mod:`agents.ray_train`)."""
    if args.algo != "ppo":
        print(f"{prog}: error: --backend rllib trains ppo only, got --algo {args.algo}",
              file=sys.stderr)
        return 2
    for flag, given in (("--vec-env", args.vec_env is not None),
                        ("--n-envs", args.n_envs is not None)):
        if given:
            print(f"{prog}: error: {flag} applies to --backend sb3; with rllib give "
                  f"--env-runners K --num-envs N", file=sys.stderr)
            return 2
    if args.action_mode not in (None, "log"):
        print(f"{prog}: error: --backend rllib trains on the log torque action only, got "
              f"--action-mode {args.action_mode}", file=sys.stderr)
        return 2
    if args.address is not None and args.num_cpus is not None:
        print(f"{prog}: error: --num-cpus sizes a local Ray instance; a cluster "
              f"(--address) has its own CPUs", file=sys.stderr)
        return 2
    try:
        from agents import ray_train, rl

        result = ray_train.train(args.env, args.timesteps, args.out, seed=args.seed,
                                 env_runners=args.env_runners, num_envs=args.num_envs or 64,
                                 address=args.address, num_cpus=args.num_cpus,
                                 env_kwargs=env_kwargs, eval_freq=args.eval_freq,
                                 checkpoint_freq=args.checkpoint_freq, resume=args.resume,
                                 trust_pickle=args.trust_pickle, hyperparams=dict(args.hp),
                                 mu_jump_prob=args.mu_jump_prob,
                                 surface_alpha=args.surface_alpha,
                                 action_rate_penalty=args.action_rate_penalty,
                                 eval_scenarios=args.eval_scenarios,
                                 verbose=0 if args.no_progress else 1)
    except (ValueError, TypeError, FileNotFoundError) as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 2
    except ImportError as err:
        print(f"{prog}: error: --backend rllib needs the [ray] extra (pip install "
              f"'tire-env[ray]'): {err}", file=sys.stderr)
        return 2
    except ConnectionError as err:
        print(f"{prog}: error: cannot reach the Ray cluster at --address {args.address}: "
              f"{err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted; continue with the same command and --resume "
              f"--trust-pickle", file=sys.stderr)
        return 130
    print(rl.format_eval(result.eval, name="ppo"))
    print(f"model: {result.model_path}  best: {result.best_model_path}  "
          f"steps: {result.num_timesteps}  wall time: {result.wall_time:.1f} s")
    return 0


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``train`` to the ``tire-env`` sub-parsers; returns its parser."""
    p = subparsers.add_parser(
        "train", help="train an RL agent (PPO, SAC, TD3, DQN) with stable-baselines3, or "
                      "PPO with Ray RLlib (--backend rllib)",
        description="Train PPO/SAC/TD3/DQN on a tire-env id with domain randomisation, "
                    "atomic checkpoints (--resume) and a held-out evaluation that keeps the "
                    "best model. Writes into --out DIR: model.zip/.json (final policy), "
                    "best_model.zip/.json, checkpoints/, tb/ (TensorBoard: train/*, "
                    "episode/* = every training episode's efficiency, stopping distance, "
                    "lock time, slip RMSE and estimator errors; eval/* = the held-out "
                    "scenarios), eval.jsonl + eval.csv and episodes.csv. "
                    "`tire-env plot DIR` draws the learning curves.")
    add_arguments(p)
    _one_line_errors(p)
    p.set_defaults(handler=run, prog=p.prog)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m agents.cmd_train``: the sub-command on its own."""
    parser = argparse.ArgumentParser(prog="tire-env train",
                                     description="Train an RL agent on a tire-env id.")
    add_arguments(parser)
    _one_line_errors(parser)
    args = parser.parse_args(argv)
    args.prog = parser.prog
    return run(args)


if __name__ == "__main__":
    sys.exit(main())
