"""PPO with RLlib (Ray's new API stack): ``tire-env train --backend rllib``.

    tire-env train --backend rllib --algo ppo --env tire_env/ABS-v0 \\
        --env-runners 2 --num-envs 64 --timesteps 300000 --out runs/rllib
    tire-env train ... --resume --trust-pickle   # continue from the last checkpoint
    tire-env train ... --address auto           # on a running Ray cluster

The training problem is the SB3 route's (:func:`agents.rl.train`), env for env: the same
env keywords (:func:`agents.rl.default_env_kwargs`: randomised load and speed, estimated
observations), road randomisation, per-step reward, action-rate penalty and log action
scale, built into the native vector env each env runner makes with
``gym.make_vec(..., vectorization_mode="vector_entry_point")`` (:mod:`agents.ray_env`);
the same PPO settings where RLlib has them (:func:`rllib_hyperparams`); the same
held-out evaluation.

Layout of ``DIR`` (as the SB3 route's, :mod:`agents.rl`):

    DIR/model.zip, DIR/model.json            final policy (the project's policy format)
    DIR/best_model.zip, DIR/best_model.json  best mean held-out efficiency so far
    DIR/checkpoints/rllib_<steps>/           RLlib checkpoints (``Algorithm.save_to_path``)
    DIR/checkpoints/rllib_<steps>.json       what the run must agree on to resume; last
    DIR/eval.jsonl, DIR/eval.csv             one line of held-out metrics per evaluation

The policies are exported, not pickled: the RLlib module's actor and critic weights are
copied into the network of a stable-baselines3 PPO ``MlpPolicy`` of the same shape
(:func:`export_weights`) and written by :func:`agents.rl.save_policy`, so
:func:`agents.rl.load_policy` (``tire-env compare --policy DIR/model.zip``) reads them as
data. The RLlib checkpoints are Ray's own format, which holds pickles:
``Algorithm.from_checkpoint`` unpickles them, so resuming needs ``trust_pickle=True``
(``--trust-pickle``) and is for runs you made yourself. See docs/distributed.md.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents import rl

CHECKPOINT_FORMAT_VERSION = 1
_CKPT_RE = re.compile(r"^rllib_(\d+)\.json$")
KEEP_CHECKPOINTS = 2
HIDDEN = [64, 64]
"""The policy and value networks' hidden layers (the SB3 route's ``net_arch``, tanh)."""
LOG_STD_INIT = -1.0
"""Initial log standard deviation of the Gaussian policy (the SB3 route's)."""
HP_KEYS = ("lr", "gamma", "lambda_", "minibatch_size", "num_epochs", "clip_param",
           "entropy_coeff", "vf_loss_coeff", "grad_clip", "rollout_fragment_length",
           "log_std_init")
"""The hyper-parameters ``hyperparams`` (``--hp``) may set."""


def rllib_hyperparams(env_runners: int, num_envs: int) -> dict[str, Any]:
    """RLlib PPO settings that match :func:`agents.rl.default_hyperparams` (native route).

    Rollouts of ``max(16, 1024 // (K·N))`` steps per env (the SB3 native route's
    ``n_steps`` over all K·N envs), minibatches of 256, 10 epochs, γ = 0.97, λ = 0.95,
    clip 0.2, no entropy bonus, lr 1e-3 decaying linearly to 2 % of it over the run, the
    value loss weighted 0.5 and gradients clipped to norm 0.5 (SB3's ``vf_coef`` and
    ``max_grad_norm``), no KL penalty and no value clipping (SB3 uses neither), initial
    log std −1. RLlib's actor and critic keep separate [64, 64] tanh networks, as SB3's.
    """
    steps = max(rl.NATIVE_MIN_STEPS, 1024 // max(env_runners * num_envs, 1))
    return {"lr": "linear:1e-3", "gamma": 0.97, "lambda_": 0.95, "minibatch_size": 256,
            "num_epochs": 10, "clip_param": 0.2, "entropy_coeff": 0.0, "vf_loss_coeff": 0.5,
            "grad_clip": 0.5, "rollout_fragment_length": steps, "log_std_init": LOG_STD_INIT}


def _lr(value: Any, timesteps: int) -> Any:
    if isinstance(value, str):
        kind, _, start = value.partition(":")
        try:
            x = float(start)
        except ValueError:
            x = math.nan
        if kind != "linear" or not math.isfinite(x) or x <= 0:
            raise ValueError(f"hyper-parameter lr must be a number or 'linear:<start>', got "
                             f"{value!r}")
        return [[0, x], [int(timesteps), 0.02 * x]]
    if isinstance(value, bool) or not isinstance(value, int | float) or not 0 < value < math.inf:
        raise ValueError(f"hyper-parameter lr={value!r} must be a number > 0")
    return float(value)


def _check_hyperparams(hp: dict[str, Any]) -> None:
    unknown = sorted(set(hp) - set(HP_KEYS))
    if unknown:
        raise ValueError(f"unknown rllib ppo hyper-parameter(s) {unknown}; allowed "
                         f"{list(HP_KEYS)}")
    for key in ("minibatch_size", "num_epochs", "rollout_fragment_length"):
        v = hp[key]
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ValueError(f"hyper-parameter {key}={v!r} must be an integer >= 1")
    for key in ("gamma", "lambda_"):
        v = hp[key]
        if isinstance(v, bool) or not isinstance(v, int | float) or not 0.0 <= v <= 1.0:
            raise ValueError(f"hyper-parameter {key}={v!r} must be a number in [0, 1]")
    for key in ("clip_param", "vf_loss_coeff", "grad_clip"):
        v = hp[key]
        if isinstance(v, bool) or not isinstance(v, int | float) or not 0.0 < v < math.inf:
            raise ValueError(f"hyper-parameter {key}={v!r} must be a number > 0")
    for key in ("entropy_coeff", "log_std_init"):
        v = hp[key]
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise ValueError(f"hyper-parameter {key}={v!r} must be a finite number")


def ppo_config(spec: rl.TrainEnv, hp: dict[str, Any], *, env_runners: int, num_envs: int,
               timesteps: int, seed: int) -> Any:
    """The RLlib ``PPOConfig`` of a run (new API stack, torch, one local learner)."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig

    from agents.ray_env import RLLIB_ENV_IDS

    env_config = dict(spec.env_kwargs)
    if spec.action_mode == "log":
        env_config["action_scale"] = "log"  # the env maps the action (as agents.rl.make_env)
    env_config.update(per_step_reward=spec.per_step_reward, surface_alpha=spec.surface_alpha,
                      mu_jump_prob=spec.mu_jump_prob,
                      action_rate_penalty=spec.action_rate_penalty)
    fragment = int(hp["rollout_fragment_length"])
    return (PPOConfig()
            .framework("torch")
            .environment(env=RLLIB_ENV_IDS[spec.env_id], env_config=env_config)
            .env_runners(num_env_runners=env_runners, num_envs_per_env_runner=num_envs,
                         gym_env_vectorize_mode="vector_entry_point",
                         rollout_fragment_length=fragment, num_cpus_per_env_runner=1)
            .learners(num_learners=0)
            .training(train_batch_size_per_learner=fragment * num_envs * max(env_runners, 1),
                      minibatch_size=int(hp["minibatch_size"]),
                      num_epochs=int(hp["num_epochs"]), gamma=float(hp["gamma"]),
                      lambda_=float(hp["lambda_"]), lr=_lr(hp["lr"], timesteps),
                      clip_param=float(hp["clip_param"]),
                      entropy_coeff=float(hp["entropy_coeff"]), use_kl_loss=False,
                      vf_clip_param=float("inf"), vf_loss_coeff=float(hp["vf_loss_coeff"]),
                      grad_clip=float(hp["grad_clip"]), grad_clip_by="global_norm")
            .rl_module(model_config=DefaultModelConfig(
                fcnet_hiddens=list(HIDDEN), fcnet_activation="tanh", free_log_std=True,
                vf_share_layers=False))
            .debugging(seed=int(seed)))


# ---- the policy in the project's format -------------------------------------------------------
WEIGHT_MAP = {
    "mlp_extractor.policy_net.0": "encoder.actor_encoder.net.mlp.0",
    "mlp_extractor.policy_net.2": "encoder.actor_encoder.net.mlp.2",
    "mlp_extractor.value_net.0": "encoder.critic_encoder.net.mlp.0",
    "mlp_extractor.value_net.2": "encoder.critic_encoder.net.mlp.2",
    "action_net": "pi.net.mlp.0",
    "value_net": "vf.net.mlp.0",
}
"""SB3 ``MlpPolicy`` layer ← RLlib ``DefaultPPOTorchRLModule`` layer (weight and bias)."""


def _module_weights(algo: Any) -> dict[str, np.ndarray]:
    from ray.rllib.core import DEFAULT_MODULE_ID

    weights = algo.learner_group.get_weights()
    return {k: np.asarray(v) for k, v in weights[DEFAULT_MODULE_ID].items()}


def export_weights(weights: dict[str, np.ndarray], num_timesteps: int,
                   observation_fields: Sequence[str]) -> Any:
    """An SB3 PPO model (for acting and saving) holding the RLlib module's weights.

    The actor is ``tanh(W2·tanh(W1·x + b1) + b2)`` → the Gaussian's mean, the critic the
    same shape → the value; SB3's ``MlpPolicy`` with ``net_arch=[64, 64]`` (tanh) is the
    same function, layer for layer (:data:`WEIGHT_MAP`), and its deterministic action —
    the mean, clipped to [−1, 1] — is what RLlib sends the env with ``explore=False``
    (its module-to-env connector clips to the action space).
    """
    import torch
    from stable_baselines3 import PPO

    log_std = np.asarray(weights["pi.log_std"], dtype=np.float32).reshape(-1)
    obs_space, act_space = rl.policy_spaces(list(observation_fields), "continuous")
    model = PPO(policy="MlpPolicy", env=None, device="cpu", _init_setup_model=False,
                policy_kwargs={"net_arch": list(HIDDEN), "log_std_init": float(log_std[0])})
    model.observation_space, model.action_space = obs_space, act_space
    model.n_envs = 1
    model._setup_model()
    state = model.policy.state_dict()
    for dst, src in WEIGHT_MAP.items():
        for part in ("weight", "bias"):
            value = torch.as_tensor(np.asarray(weights[f"{src}.{part}"], dtype=np.float32))
            if tuple(value.shape) != tuple(state[f"{dst}.{part}"].shape):
                raise ValueError(f"RLlib layer {src}.{part} has shape {tuple(value.shape)}; the "
                                 f"policy format needs {tuple(state[f'{dst}.{part}'].shape)}")
            state[f"{dst}.{part}"] = value
    state["log_std"] = torch.as_tensor(log_std)
    model.policy.load_state_dict(state, strict=True)
    model.policy.set_training_mode(False)
    model.num_timesteps = int(num_timesteps)
    return model


# ---- checkpoints ------------------------------------------------------------------------------
@dataclass(frozen=True)
class RLlibCheckpoint:
    """A complete RLlib checkpoint: its directory and the JSON written after it."""

    steps: int
    path: Path
    state: dict[str, Any]


def _dir_files(path: Path) -> dict[str, int]:
    return {str(p.relative_to(path)): p.stat().st_size
            for p in sorted(path.rglob("*")) if p.is_file()}


def list_checkpoints(out_dir: str | os.PathLike) -> list[RLlibCheckpoint]:
    """Complete RLlib checkpoints of a run, oldest first (a JSON whose directory holds
    every file it lists, with the recorded sizes)."""
    ckdir = Path(out_dir) / "checkpoints"
    found = []
    for p in ckdir.glob("rllib_*.json") if ckdir.is_dir() else ():
        if not _CKPT_RE.match(p.name):
            continue
        try:
            state = rl.read_json_file(p, "checkpoint")
            path = ckdir / state["checkpoint"]
            files = state["files"]
            ok = path.is_dir() and all((path / name).is_file()
                                       and (path / name).stat().st_size == size
                                       for name, size in files.items())
            steps = int(state["num_timesteps"])
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            continue
        if ok and files:
            found.append(RLlibCheckpoint(steps, path, state))
    return sorted(found, key=lambda c: c.steps)


def _save_checkpoint(algo: Any, run: rl._Run, steps: int, extra: dict[str, Any]) -> Path:
    ckdir = run.out_dir / "checkpoints"
    name = f"rllib_{steps}"
    final = ckdir / name
    tmp = ckdir / f".{name}.{os.getpid()}.tmp"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    algo.save_to_path(str(tmp.resolve()))
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    state = {"checkpoint_format_version": CHECKPOINT_FORMAT_VERSION, "num_timesteps": steps,
             "checkpoint": name, "files": _dir_files(final),
             "best_efficiency": run.best_efficiency, "last_eval": run.last_eval,
             "wall_time": run.elapsed(), "eval_time": run.eval_time, **extra,
             **run.identity()}
    rl._atomic_json(ckdir / f"{name}.json", state)
    for old in list_checkpoints(run.out_dir)[:-KEEP_CHECKPOINTS]:
        (old.path.parent / f"{old.path.name}.json").unlink(missing_ok=True)
        shutil.rmtree(old.path, ignore_errors=True)
    return final


# ---- Ray ---------------------------------------------------------------------------------------
def init_ray(address: str | None = None, num_cpus: int | None = None) -> bool:
    """Connect to Ray: the cluster at ``address`` ("auto": the one ``ray start`` runs on
    this machine), else a local instance with ``num_cpus`` CPUs (None: all). Returns True
    when this call started it (the caller then shuts it down); an instance already
    running in this process is used as it is."""
    import ray

    if ray.is_initialized():
        return False
    kw: dict[str, Any] = {"include_dashboard": False, "logging_level": "ERROR",
                          "log_to_driver": False}
    os.environ.setdefault("RAY_DEDUP_LOGS", "1")
    if address:
        ray.init(address=address, **kw)
    else:
        ray.init(num_cpus=num_cpus, object_store_memory=256 * 2**20, **kw)
    return True


def _check_cpus(env_runners: int) -> None:
    import ray

    cpus = float(ray.cluster_resources().get("CPU", 0.0))
    if env_runners > cpus:
        raise ValueError(f"env_runners={env_runners} needs {env_runners} CPUs (one per env "
                         f"runner) but the Ray instance has {cpus:g}")


# ---- training ---------------------------------------------------------------------------------
def train(env_id: str, timesteps: int, out_dir: str | os.PathLike, *, seed: int = 0,
          env_runners: int = 2, num_envs: int = 64, address: str | None = None,
          num_cpus: int | None = None, env_kwargs: dict[str, Any] | None = None,
          eval_freq: int = 50_000, checkpoint_freq: int = 20_000, resume: bool = False,
          trust_pickle: bool = False, hyperparams: dict[str, Any] | None = None,
          mu_jump_prob: float = 0.25, surface_alpha: float = 0.5,
          action_rate_penalty: float | None = None,
          eval_scenarios: Sequence[str] | None = None, verbose: int = 1) -> rl.TrainResult:
    """Train PPO with RLlib on ``env_id`` for ``timesteps`` env steps into ``out_dir``.

    Args:
        env_id: ``tire_env/ABS-v0`` or ``tire_env/Traction-v0``.
        timesteps: total env steps (whole training iterations: the run stops at the first
            iteration that reaches it; a resumed run continues up to this total).
        out_dir: output directory (layout in the module docstring).
        seed: seeds RLlib (its env runners seed their envs from it) and the evaluation.
        env_runners: K env runners (Ray actors, one CPU each; 0: sample in this process).
        num_envs: N envs per env runner, in one native vector env.
        address: a Ray cluster to run on ("auto" or host:port); None starts a local
            instance with ``num_cpus`` CPUs.
        num_cpus: CPUs of the local instance (None: all of the machine's).
        env_kwargs: ``gym.make`` keywords over :func:`agents.rl.default_env_kwargs`.
        eval_freq: env steps between held-out evaluations (0: only at the end).
        checkpoint_freq: env steps between checkpoints (0: only at the end).
        resume: continue from the latest complete checkpoint in ``out_dir`` (the env
            settings, seed, hyper-parameters, K and N must match).
        trust_pickle: needed with ``resume``: ``Algorithm.from_checkpoint`` unpickles the
            checkpoint, which runs any code its author put in it.
        hyperparams: overrides of :func:`rllib_hyperparams` (keys :data:`HP_KEYS`).
        mu_jump_prob, surface_alpha, action_rate_penalty, eval_scenarios: as
            :func:`agents.rl.train`.
        verbose: 1 prints evaluations and a summary, 0 is silent.

    Returns:
        An :class:`agents.rl.TrainResult` (``model_path``: the exported final policy).
    """
    import ray  # noqa: F401  (the [ray] extra: fail before any work without it)

    env_id = rl.check_env_id(env_id)
    timesteps = rl._check_int("timesteps", timesteps, 1)
    seed = rl._check_int("seed", seed, 0)
    env_runners = rl._check_int("env_runners", env_runners, 0)
    num_envs = rl._check_int("num_envs", num_envs, 1)
    eval_freq = rl._check_int("eval_freq", eval_freq, 0)
    checkpoint_freq = rl._check_int("checkpoint_freq", checkpoint_freq, 0)
    if num_cpus is not None:
        num_cpus = rl._check_int("num_cpus", num_cpus, 1)
    if env_kwargs is not None and not isinstance(env_kwargs, dict):
        raise ValueError(f"env_kwargs must be a dict, got {type(env_kwargs).__name__}")
    kw = {**rl.default_env_kwargs(env_id, "ppo"), **(env_kwargs or {})}
    if kw["action_type"] != "continuous":
        raise ValueError(f"rllib ppo needs action_type='continuous', got {kw['action_type']!r}")
    hp = {**rllib_hyperparams(env_runners, num_envs), **(hyperparams or {})}
    _check_hyperparams(hp)
    _lr(hp["lr"], timesteps)
    if not 0.0 <= mu_jump_prob <= 1.0:
        raise ValueError(f"mu_jump_prob must be in [0, 1], got {mu_jump_prob!r}")
    if action_rate_penalty is None:
        action_rate_penalty = 0.05
    if isinstance(action_rate_penalty, bool) or not isinstance(action_rate_penalty, int | float) \
            or not 0.0 <= action_rate_penalty < math.inf:
        raise ValueError(f"action_rate_penalty must be a number >= 0, got "
                         f"{action_rate_penalty!r}")
    scenarios = rl.select_scenarios(env_id, eval_scenarios)
    from agents._paths import check_output

    out = check_output("out_dir", out_dir, "dir")
    t_start = time.perf_counter()
    import gymnasium as gym

    probe = gym.make(env_id, **kw)  # bad env keywords fail here, before Ray starts
    probe.close()
    ckpt = None
    if resume:
        cks = list_checkpoints(out)
        ckpt = cks[-1] if cks else None
        if ckpt is not None and not trust_pickle:
            raise ValueError(f"resuming loads the RLlib checkpoint {str(ckpt.path)!r} with "
                             f"Ray's Algorithm.from_checkpoint, which unpickles it (a pickle "
                             f"can run code); pass trust_pickle=True (--trust-pickle) only "
                             f"for a run you made yourself")
    elif list_checkpoints(out) or rl.list_checkpoints(out):
        raise ValueError(f"{str(out)!r} already holds checkpoints; pass resume=True "
                         f"(--resume) to continue that run or choose another output directory")
    spec = rl.TrainEnv(env_id, kw, float(mu_jump_prob), float(surface_alpha), True, "log",
                       float(action_rate_penalty))
    vectorization = {"backend": "rllib", "env_runners": env_runners, "num_envs": num_envs}
    run = rl._Run("ppo", spec, out, seed, hp, scenarios, verbose, vectorization=vectorization)
    if ckpt is not None:
        want = {**run.identity(), **vectorization, "hyperparams": rl._plain(hp)}
        for key, value in want.items():
            if ckpt.state.get(key) != value:
                raise ValueError(f"cannot resume: the checkpoint {ckpt.path.name!r} in "
                                 f"{str(out)!r} was made with {key}={ckpt.state.get(key)!r}, "
                                 f"this run asks for {key}={value!r}")
        run.best_efficiency = ckpt.state.get("best_efficiency")
        run.last_eval = ckpt.state.get("last_eval")
        run.elapsed_before = float(ckpt.state.get("wall_time", 0.0))
        run.eval_time = float(ckpt.state.get("eval_time", 0.0))

    import torch

    torch.set_num_threads(1)
    started = init_ray(address, num_cpus)
    algo = None
    try:
        _check_cpus(env_runners)
        out.mkdir(parents=True, exist_ok=True)
        if ckpt is not None:
            from ray.rllib.algorithms.algorithm import Algorithm

            algo = Algorithm.from_checkpoint(str(ckpt.path.resolve()))
            steps = _sampled(algo, ckpt.steps)
            if steps != ckpt.steps:
                raise ValueError(f"checkpoint {str(ckpt.path)!r} holds {steps} steps but its "
                                 f"JSON says num_timesteps={ckpt.steps}")
            if verbose:
                print(f"resuming rllib ppo on {env_id} from {ckpt.path} ({steps} steps)",
                      flush=True)
        else:
            algo = ppo_config(spec, hp, env_runners=env_runners, num_envs=num_envs,
                              timesteps=timesteps, seed=seed).build_algo()
            _set_log_std(algo, float(hp["log_std_init"]))
            steps = 0
        fields = run.eval_env.unwrapped.observation_fields
        last_ck = last_ev = steps
        extra = {**vectorization, "hyperparams": rl._plain(hp)}
        while steps < timesteps:
            result = algo.train()
            steps = int(result["num_env_steps_sampled_lifetime"])
            if verbose:
                ret = result.get("env_runners", {}).get("episode_return_mean")
                print(f"[rllib] {steps} steps, iteration {result['training_iteration']} in "
                      f"{result['time_this_iter_s']:.1f} s"
                      + (f", mean episode return {ret:.2f}" if ret is not None
                         and math.isfinite(ret) else ""), flush=True)
            if steps >= timesteps:
                break
            if eval_freq and steps - last_ev >= eval_freq:
                last_ev = steps
                _evaluate(run, export_weights(_module_weights(algo), steps, fields), steps)
            if checkpoint_freq and steps - last_ck >= checkpoint_freq:
                last_ck = steps
                _save_checkpoint(algo, run, steps, extra)
        model = export_weights(_module_weights(algo), steps, fields)
        results, mean = _evaluate(run, model, steps, final=True)
        if not list_checkpoints(out) or list_checkpoints(out)[-1].steps != steps:
            _save_checkpoint(algo, run, steps, extra)
        model_path = run.save(model, out / "model.zip", eval_results=results,
                              mean_efficiency=mean, **_provenance())
        best = out / "best_model.zip"
        result = rl.TrainResult(model_path=model_path,
                                best_model_path=best if best.is_file() else None,
                                wall_time=time.perf_counter() - t_start, num_timesteps=steps,
                                resumed_from=ckpt.steps if ckpt is not None else None,
                                eval=results, mean_efficiency=mean,
                                best_efficiency=run.best_efficiency)
    finally:
        if algo is not None:
            algo.stop()
        run.close()
        if started:
            import ray

            ray.shutdown()
    if verbose:
        print(f"trained rllib ppo on {env_id}: {result.num_timesteps} steps in "
              f"{result.wall_time:.1f} s; held-out mean efficiency {mean:.3f} "
              f"(best {result.best_efficiency:.3f}); wrote {model_path}", flush=True)
    return result


def _provenance() -> dict[str, Any]:
    import ray

    return {"trained_with": f"ray[rllib] {ray.__version__}"}


def _sampled(algo: Any, default: int) -> int:
    from ray.rllib.utils.metrics import ENV_RUNNER_RESULTS, NUM_ENV_STEPS_SAMPLED_LIFETIME

    value = algo.metrics.peek((ENV_RUNNER_RESULTS, NUM_ENV_STEPS_SAMPLED_LIFETIME),
                              default=default)
    return int(value)


def _set_log_std(algo: Any, log_std: float) -> None:
    """Start the policy's free log std at ``log_std`` (RLlib starts it at 0), on the
    learner and the env runners."""
    from ray.rllib.core import DEFAULT_MODULE_ID

    weights = algo.learner_group.get_weights()
    mod = dict(weights[DEFAULT_MODULE_ID])
    mod["pi.log_std"] = np.full_like(np.asarray(mod["pi.log_std"]), log_std)
    algo.learner_group.set_weights({DEFAULT_MODULE_ID: mod})
    algo.env_runner_group.sync_weights(from_worker_or_learner_group=algo.learner_group,
                                       inference_only=True)


def _evaluate(run: rl._Run, model: Any, steps: int, *, final: bool = False
              ) -> tuple[dict[str, dict[str, float]], float]:
    """The held-out scenarios with the exported policy (as the SB3 route evaluates):
    eval.jsonl/eval.csv, and best_model.zip when the mean improved."""
    results = run.evaluate(model, progress=final and run.verbose > 0)
    mean = rl.mean_efficiency(results)
    if not final or run.last_eval is None or run.last_eval.get("num_timesteps") != steps:
        run.last_eval = run.log_eval(steps, results, mean, **({"final": True} if final else {}))
    if run.best_efficiency is None or mean > run.best_efficiency:
        run.best_efficiency = mean
        run.save(model, run.out_dir / "best_model.zip", eval_results=results,
                 mean_efficiency=mean, **_provenance())
    if run.verbose:
        print(f"[eval] {steps} steps: mean efficiency {mean:.3f} "
              f"(best {run.best_efficiency:.3f})", flush=True)
    return results, mean
