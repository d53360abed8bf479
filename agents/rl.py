"""Reinforcement learning with stable-baselines3: training, checkpoints, shipped policies.

Train PPO, SAC, TD3 (continuous actions) or DQN (the discrete build/hold/dump valve) on
a registered tire-env id, with domain randomisation, a progress bar, TensorBoard logs,
periodic atomic checkpoints that a killed run resumes from, and an evaluation callback
on a fixed list of held-out scenarios that keeps the best model::

    result = train("ppo", "tire_env/ABS-v0", 200_000, "runs/ppo", seed=0)
    policy = load_policy(result.best_model_path, env=env)   # checks the metadata
    obs, info = env.reset(seed=0); policy.reset()
    action = policy.act(obs, info)                          # like a classical controller

What the agent trains on (all recorded in the policy metadata):

* domain randomisation: initial speed uniform in 40–120 km/h, normal load ×U(0.85, 1.15)
  (the env's ``randomize=True``), the surface drawn from the env's randomisation list
  with probabilities ∝ μ_peak^alpha (:func:`surface_weights`), and a share of episodes on
  a random μ-jump road (:class:`ScenarioRandomization`);
* the env's reward scaled by T*/Δt per episode (:class:`PerStepReward`), which leaves
  the ranking of stops unchanged and makes each step O(1) on every surface;
* for the continuous algos, a log action scale (the env option ``action_scale="log"``,
  :func:`tire_env.envs.options.log_scale`): the torque a road can take spans ~25× from
  ice to dry asphalt. :class:`Policy` applies the mapping itself in an env with the
  linear scale, so it acts in the plain env like a classical controller;
* or (``action_mode="slip"``, single envs) the slip action mode: the action is the
  target of a PI slip loop that sets the torque (:mod:`agents.slip_action`; the shipped
  ABS policy acts so), which :class:`Policy` runs beside the network.

Layout of an output directory ``DIR``::

    DIR/model.zip, DIR/model.json            final policy and its metadata
    DIR/best_model.zip, DIR/best_model.json  best mean held-out efficiency so far
    DIR/checkpoints/ckpt_<steps>.zip         periodic checkpoints (+ _replay.pkl for
    DIR/checkpoints/ckpt_<steps>.json        off-policy algos); the JSON is written last
    DIR/tb/                                  TensorBoard logs (tensorboard --logdir DIR/tb)
    DIR/eval.jsonl, DIR/eval.csv             one line of held-out metrics per evaluation
    DIR/episodes.csv                         every training episode's episode_metrics
                                             (TensorBoard: episode/<name>, eval/...)

Every file is written to a temporary name and moved into place with :func:`os.replace`,
so a run killed at any instant leaves only complete files; a checkpoint counts once its
JSON exists and the sizes it lists match. Resuming reloads the latest complete
checkpoint (model, step counter, replay buffer, best score) and continues with
``reset_num_timesteps=False`` until the requested total. The environments' random
streams restart from their seeds on resume, so a resumed run is reproducible but not
bit-identical to an uninterrupted one.

A policy file ``X.zip`` ships with ``X.json``: format name and version, algorithm, env
id, tire_env version, observation mode and field names, action type and the env
keywords it was trained with. :func:`load_policy` checks the file (zip integrity and the
SHA-256 recorded in the metadata) and :meth:`Policy.check_env` checks the env it is used
with; any mismatch is a :class:`ValueError` naming it.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import re
import sys
import time
import zipfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import tire_env
from tire_env.envs.options import LOG_FLOOR, RANDOM_SURFACES, log_scale
from tire_env.surfaces import Road

FORMAT = "tire-env-policy"
FORMAT_VERSION = 1
"""Version of the policy metadata layout; bumped when it changes incompatibly."""
CHECKPOINT_FORMAT_VERSION = 1

ALGOS = ("ppo", "sac", "td3", "dqn")
DISCRETE_ALGOS = ("dqn",)
OFF_POLICY_ALGOS = ("sac", "td3", "dqn")
VEC_ENVS = ("auto", "dummy", "subproc", "native")

DATA_DIR = Path(__file__).resolve().parent / "data"
DEFAULT_POLICY = DATA_DIR / "ppo_abs_estimated.zip"
"""The shipped PPO policy for ``tire_env/ABS-v0`` on estimated observations."""
TRACTION_POLICY = DATA_DIR / "ppo_traction_estimated.zip"
"""The shipped PPO policy for ``tire_env/Traction-v0`` on estimated observations."""
DEFAULT_POLICIES = {"tire_env/ABS-v0": DEFAULT_POLICY, "tire_env/Traction-v0": TRACTION_POLICY}


def default_policy(env_id: str) -> Path:
    """The shipped policy's path for ``env_id`` (it may not exist)."""
    return DEFAULT_POLICIES[check_env_id(env_id)]

TRAIN_SPEED_RANGE = {"tire_env/ABS-v0": (40 / 3.6, 120 / 3.6),
                     "tire_env/Traction-v0": (0.0, 25 / 3.6)}
"""Initial speeds [m/s] drawn at each training reset (the held-out 50 and 100 km/h lie
inside, not at the edge: the brake ramp-up from the start speed needs training there)."""


# ---- scenarios ------------------------------------------------------------------------------
@dataclass(frozen=True)
class EvalScenario:
    """One held-out evaluation episode: a label and its ``reset(options=...)``."""

    label: str
    options: dict[str, Any] = field(hash=False)


def _abs_scenarios() -> tuple[EvalScenario, ...]:
    out = []
    for kmh in (50, 100):
        v = kmh / 3.6
        for name in ("dry_asphalt", "wet_asphalt", "snow", "ice", "cobblestone_wet"):
            out.append(EvalScenario(f"{name}@{kmh}", {"surface": name, "initial_speed": v}))
        for a, b in (("dry_asphalt", "ice"), ("ice", "dry_asphalt")):
            out.append(EvalScenario(f"{a}->{b}@20m@{kmh}",
                                    {"road": Road.mu_jump(a, b, 20.0), "initial_speed": v}))
    return tuple(out)


def _traction_scenarios() -> tuple[EvalScenario, ...]:
    out = [EvalScenario(f"{name}@0", {"surface": name, "initial_speed": 0.0})
           for name in ("snow", "ice", "wet_asphalt", "cobblestone_wet")]
    for a, b, at in (("snow", "wet_asphalt", 20.0), ("wet_asphalt", "snow", 5.7)):
        out.append(EvalScenario(f"{a}->{b}@{at:g}m@0",
                                {"road": Road.mu_jump(a, b, at), "initial_speed": 0.0}))
    return tuple(out)


EVAL_SCENARIOS: dict[str, tuple[EvalScenario, ...]] = {
    "tire_env/ABS-v0": _abs_scenarios(),
    "tire_env/Traction-v0": _traction_scenarios(),
}
"""Held-out scenarios per env id (fixed surfaces/roads and speeds, nominal load)."""


def check_env_id(env_id: Any) -> str:
    """A registered tire-env id, else ValueError naming the valid ones."""
    if env_id not in tire_env.ENV_IDS:
        raise ValueError(f"env {env_id!r} is not valid; choose one of {list(tire_env.ENV_IDS)}")
    return str(env_id)


def select_scenarios(env_id: str, labels: Sequence[str] | None) -> tuple[EvalScenario, ...]:
    """The held-out scenarios of ``env_id`` whose labels are in ``labels`` (None: all)."""
    table = EVAL_SCENARIOS[check_env_id(env_id)]
    if labels is None:
        return table
    by_label = {sc.label: sc for sc in table}
    unknown = [lb for lb in labels if lb not in by_label]
    if unknown or not labels:
        raise ValueError(f"eval scenario(s) {unknown} are not valid; choose from "
                         f"{list(by_label)}")
    return tuple(by_label[lb] for lb in labels)


def check_algo(algo: Any) -> str:
    """A supported algorithm name (case-insensitive), else ValueError."""
    name = algo.lower() if isinstance(algo, str) else algo
    if name not in ALGOS:
        raise ValueError(f"algo {algo!r} is not valid; choose one of {list(ALGOS)}")
    return str(name)


def default_env_kwargs(env_id: str, algo: str = "ppo") -> dict[str, Any]:
    """Training env keywords: domain randomisation of surface and load, a speed range,
    estimated observations and the action type the algorithm needs.

    The drawn load is downforce (``load_model="downforce"``), not a payload: the Kalman
    filter takes the corner's nominal mass (the paper's m_b), and a payload it is not
    told of contradicts it — measured over drawn payloads of ±15 %, ABS stops on
    estimated observations had speed errors of 0.4–1.5 m/s RMS (0.02–0.08 with
    downforce) and some never finished under a slip controller (docs/intelligent-tire.md,
    "A payload the filter is not told of").
    """
    check_env_id(env_id)
    return {"observation": "estimated", "randomize": True, "load_model": "downforce",
            "initial_speed": TRAIN_SPEED_RANGE[env_id],
            "action_type": "discrete" if check_algo(algo) in DISCRETE_ALGOS else "continuous"}


def default_hyperparams(algo: str, n_envs: int = 1, *, native: bool = False) -> dict[str, Any]:
    """Algorithm keywords for this short-horizon control task.

    PPO: rollouts of ~1024 steps in all (``n_steps`` per env), minibatches of 256,
    γ = 0.97 (a 0.33 s horizon: the slip dynamics settle in a few control steps, and the
    reward already credits each step's deceleration), lr 1e-3 decaying linearly to 2e-5
    (a constant 1e-3 learns fastest but drifts off after ~200 k steps), a [64, 64] tanh MLP with
    the initial action std e^−1 (0.37; on the log action scale a factor ~2.3 in torque).
    The off-policy algos use the same γ and network.

    ``native`` (PPO through the native batched env, :meth:`TrainEnv.native`): the same
    rollout of ~1024 steps and minibatches of 256, spread over more envs (N = 64:
    16 steps each; at least :data:`NATIVE_MIN_STEPS`). Measured at N = 64, 500 k steps,
    seed 0: held-out mean 0.956 after 150 k steps, where 4096-step rollouts in
    minibatches of 1024 (4 per rollout: a quarter of the gradient steps) reached 0.914
    after 500 k — the update, not the env, is then the cost of a step.
    """
    net = {"net_arch": [64, 64]}
    algo = check_algo(algo)
    n_envs = max(int(n_envs), 1)
    if algo == "ppo" and native:
        return {**default_hyperparams("ppo"), "n_steps": max(NATIVE_MIN_STEPS, 1024 // n_envs)}
    if algo == "ppo":
        return {"n_steps": max(64, 1024 // n_envs), "batch_size": 256,
                "n_epochs": 10, "gamma": 0.97, "gae_lambda": 0.95,
                "learning_rate": "linear:1e-3",
                "clip_range": 0.2, "ent_coef": 0.0,
                "policy_kwargs": {**net, "log_std_init": -1.0}}
    if algo == "sac":
        return {"buffer_size": 200_000, "learning_starts": 2000, "batch_size": 256,
                "gamma": 0.97, "learning_rate": 3e-4, "train_freq": 1, "policy_kwargs": net}
    if algo == "td3":
        return {"buffer_size": 200_000, "learning_starts": 2000, "batch_size": 256,
                "gamma": 0.97, "learning_rate": 1e-3, "train_freq": 1, "policy_kwargs": net,
                "action_noise_sigma": 0.1}
    return {"buffer_size": 200_000, "learning_starts": 2000, "batch_size": 128, "gamma": 0.97,
            "learning_rate": 1e-3, "train_freq": 4, "target_update_interval": 2000,
            "exploration_fraction": 0.2, "exploration_final_eps": 0.02, "policy_kwargs": net}


SLIP_LOG_STD_INIT = -2.0
"""PPO's initial log σ in the slip action mode (σ 0.14: the target moves by a factor
e^(0.14·ln(60)/2) ≈ 1.3 per σ, where at the default −1 it moves by ~2×). Measured, seed
0, 500 k-step schedule, held-out mean efficiency: at −2, 0.947 after 200 k steps and
0.962 after 400 k (0.930 on dry asphalt from 50 km/h); at −1, 0.943 after 200 k (that
run was stopped there); at −3 the noise collapsed before the policy found dry asphalt
(0.41 there after 100 k and 200 k)."""

NATIVE_MIN_STEPS = 16
"""Shortest PPO rollout per env on the native route (γ = 0.97, λ = 0.95: the advantage
looks ~13 steps ahead, so 16 steps before bootstrapping lose little)."""


# ---- wrappers used in training ---------------------------------------------------------------
def surface_weights(alpha: float, vehicle: str = "passenger_car") -> np.ndarray:
    """Draw probabilities of :data:`RANDOM_SURFACES` ∝ μ_peak^alpha (at 20 m/s).

    A stop lasts ∝ 1/μ_peak, so alpha = 0 gives every surface the same share of episodes
    (ice then takes most of the env steps) and alpha = 1 the same share of steps.
    """
    from tire_env.metrics import peak_at
    from tire_env.surfaces import get_surface

    mu = np.array([peak_at(get_surface(n), vehicle, 20.0)[0] for n in RANDOM_SURFACES])
    w = mu ** float(alpha)
    return w / w.sum()


SCENARIO_SALT = 0x6A75
"""Mixed into the reset seed for the road draws: ``default_rng([seed, SCENARIO_SALT])``."""
JUMP_AT = (5.0, 60.0)
"""Range of the distance of a training μ-jump [m]."""


def scenario_rng(seed: int) -> np.random.Generator:
    """The generator of the road draws of an env reset with ``seed`` (own stream, so the
    env's own draws are the same with or without the randomisation)."""
    return np.random.default_rng([int(seed), SCENARIO_SALT])


def draw_road(rng: np.random.Generator, weights: np.ndarray, jump_prob: float,
              jump_at: tuple[float, float] = JUMP_AT) -> dict[str, Any]:
    """One training road as reset options: with probability ``jump_prob`` a μ-jump
    between two distinct :data:`RANDOM_SURFACES` (uniform) at a distance uniform in
    ``jump_at`` [m], else a uniform surface drawn with probabilities ``weights``."""
    if rng.random() < jump_prob:
        i, j = rng.choice(len(RANDOM_SURFACES), size=2, replace=False)
        at = float(rng.uniform(*jump_at))
        return {"road": Road.mu_jump(RANDOM_SURFACES[i], RANDOM_SURFACES[j], at)}
    return {"surface": RANDOM_SURFACES[int(rng.choice(len(RANDOM_SURFACES), p=weights))]}


class ScenarioRandomization(gym.Wrapper):
    """Domain randomisation of the road on top of the env's own (load, speed).

    Each reset draws the road with :func:`draw_road`: the surface from
    :data:`RANDOM_SURFACES` with :func:`surface_weights` (``alpha``), or with probability
    ``jump_prob`` a μ-jump between two distinct surfaces at a distance uniform in
    ``jump_at`` [m]. The draws use the wrapper's own generator (:func:`scenario_rng`),
    seeded from each ``reset(seed=...)``, so a seeded run is reproducible. Explicit
    ``reset(options={"surface"|"road": ...})`` wins.
    """

    def __init__(self, env: gym.Env, *, alpha: float = 0.5, jump_prob: float = 0.25,
                 jump_at: tuple[float, float] = JUMP_AT):
        super().__init__(env)
        if not 0.0 <= jump_prob <= 1.0:
            raise ValueError(f"mu_jump_prob must be in [0, 1], got {jump_prob!r}")
        self.jump_prob = float(jump_prob)
        self.jump_at = jump_at
        self.weights = surface_weights(alpha, env.unwrapped.vehicle)
        self._rng = np.random.default_rng()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Any, dict[str, Any]]:
        if seed is not None:
            self._rng = scenario_rng(seed)
        options = dict(options or {})
        if "road" not in options and "surface" not in options:
            options.update(draw_road(self._rng, self.weights, self.jump_prob, self.jump_at))
        return self.env.reset(seed=seed, options=options)


ACTION_MODES = ("log", "direct", "slip")
"""How the agent's action reaches the env: "log" — the env option ``action_scale="log"``
(:func:`tire_env.envs.options.log_scale`) —, "direct" (the env's linear action) or
"slip" — the action is the target of a slip loop that sets the torque
(:mod:`agents.slip_action`)."""


def log_action(a: Any, floor: float = LOG_FLOOR) -> np.ndarray:
    """Log-scale action → linear env action, shape (1,) float32
    (:func:`tire_env.envs.options.log_scale` of the first value; what the env does itself
    with ``action_scale="log"``)."""
    return log_scale(np.asarray(a, dtype=np.float64).reshape(-1)[:1], floor
                     ).astype(np.float32)


def log_actions(a: Any, floor: float = LOG_FLOOR) -> np.ndarray:
    """:func:`log_action` for a batch: the first column of ``a`` (N, ...) → (N, 1) float32,
    each row bit-identical to :func:`log_action` of that row."""
    x = np.asarray(a, dtype=np.float64)
    return log_scale(x.reshape(x.shape[0], -1)[:, 0], floor).astype(np.float32).reshape(-1, 1)


class ActionRatePenalty(gym.Wrapper):
    """Subtract ``coef·(a_t − a_{t−1})²`` (the agent's own action, before any mapping)
    from the reward: discourages bang-bang chattering of the brake command."""

    def __init__(self, env: gym.Env, coef: float):
        super().__init__(env)
        self.coef = float(coef)
        self._prev: np.ndarray | None = None

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        self._prev = None
        return self.env.reset(**kwargs)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(-1), -1.0, 1.0)
        obs, reward, terminated, truncated, info = self.env.step(action)
        if self._prev is not None:
            reward = float(reward) - self.coef * float(np.sum((a - self._prev) ** 2))
        self._prev = a
        return obs, reward, terminated, truncated, info


class PerStepReward(gym.Wrapper):
    """Scale the reward by T*/Δt (ideal stop or launch time over the control step).

    The default ABS reward sums to ``1 − d/d*`` over an episode of T*/Δt steps, so its
    per-step size ranges from ~5e-3 (dry asphalt) to ~2e-4 (ice). The scale makes every
    step O(1) on every surface, so no surface drowns in PPO's advantage normalisation.
    It is constant within an episode: the ranking of stops is unchanged.
    """

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        base = self.env.unwrapped
        self._scale = float(base.ideal_time) / float(base.control_dt)
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, float(reward) * self._scale, terminated, truncated, info


class StepErrorGuard(gym.Wrapper):
    """Training only: an exception raised inside ``step`` ends the episode as truncated
    (with a warning naming it and the episode's seed and scenario) instead of killing a
    long training run. The count is in ``info["step_errors"]`` of that step."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.errors = 0
        self._last: tuple[Any, dict[str, Any]] | None = None
        self._where = ""

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        sc = self.env.unwrapped.scenario
        self._where = (f"reset seed {seed}, {sc.label} from {sc.initial_speed:.2f} m/s, "
                       f"Fz {sc.normal_load:.0f} N")
        self._last = (obs, info)
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        try:
            out = self.env.step(action)
        except (ValueError, IndexError, FloatingPointError, np.linalg.LinAlgError) as err:
            self.errors += 1
            gym.logger.warn(f"env step raised {type(err).__name__}: {err} ({self._where}); "
                            f"episode truncated ({self.errors} so far)")
            obs, info = self._last if self._last is not None else (None, {})
            return obs, 0.0, False, True, dict(info, step_errors=self.errors)
        self._last = (out[0], out[4])
        return out


def make_env(env_id: str, env_kwargs: dict[str, Any] | None = None, *, mu_jump_prob: float = 0.25,
             surface_alpha: float = 0.5, per_step_reward: bool = True,
             action_mode: str = "direct", action_rate_penalty: float = 0.0,
             monitor: bool = True, guard: bool = True) -> gym.Env:
    """One training env: ``gym.make(env_id, **env_kwargs)`` with the training wrappers."""
    check_env_id(env_id)
    kw = dict(env_kwargs or {})
    if action_mode == "log":
        kw["action_scale"] = "log"  # the env maps the action itself (a portable policy)
    env = gym.make(env_id, **kw)
    if action_mode == "slip":
        from agents.slip_action import SlipAction

        env = SlipAction(env)
    if guard:
        env = StepErrorGuard(env)
    if (env_kwargs or {}).get("randomize", False):
        env = ScenarioRandomization(env, alpha=surface_alpha, jump_prob=mu_jump_prob)
    if per_step_reward:
        env = PerStepReward(env)
    if action_rate_penalty > 0:
        env = ActionRatePenalty(env, action_rate_penalty)
    if monitor:
        from stable_baselines3.common.monitor import Monitor

        env = Monitor(env, info_keywords=())
    return env


@dataclass(frozen=True)
class TrainEnv:
    """How the training envs are built; picklable, so SubprocVecEnv can ship it.

    Calling it builds one env with :func:`make_env`.
    """

    env_id: str
    env_kwargs: dict[str, Any]
    mu_jump_prob: float = 0.25
    surface_alpha: float = 0.5
    per_step_reward: bool = True
    action_mode: str = "direct"
    action_rate_penalty: float = 0.0

    def __call__(self) -> gym.Env:
        return make_env(self.env_id, self.env_kwargs, mu_jump_prob=self.mu_jump_prob,
                        surface_alpha=self.surface_alpha, per_step_reward=self.per_step_reward,
                        action_mode=self.action_mode,
                        action_rate_penalty=self.action_rate_penalty)

    def native(self, num_envs: int, *, monitor: bool = True) -> Any:
        """The same training envs as ``num_envs`` of :meth:`__call__`, in one native batched
        env behind SB3's ``VecEnv`` interface (:mod:`agents.sb3_vec`); env i gets what
        ``DummyVecEnv`` env i gets from the same seed, except the :class:`StepErrorGuard`."""
        from agents.sb3_vec import make_sb3_vec_env

        randomize = bool(self.env_kwargs.get("randomize", False))
        return make_sb3_vec_env(self.env_id, num_envs, seed=None,
                                per_step_reward=self.per_step_reward,
                                scenario_randomization=randomize,
                                surface_alpha=self.surface_alpha, mu_jump_prob=self.mu_jump_prob,
                                action_mode=self.action_mode,
                                action_rate_penalty=self.action_rate_penalty, monitor=monitor,
                                **self.env_kwargs)

    def settings(self) -> dict[str, Any]:
        """The training-env settings as plain JSON values (for metadata and resume)."""
        return json.loads(json.dumps({"env_id": self.env_id, "env_kwargs": self.env_kwargs,
                                      "mu_jump_prob": self.mu_jump_prob,
                                      "surface_alpha": self.surface_alpha,
                                      "per_step_reward": self.per_step_reward,
                                      "action_mode": self.action_mode,
                                      "action_rate_penalty": self.action_rate_penalty},
                                     default=_jsonable, sort_keys=True))


# ---- evaluation ------------------------------------------------------------------------------
ActFn = Callable[[np.ndarray, dict[str, Any]], Any]


def eval_env_kwargs(env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """The training keywords without randomisation (the scenario sets surface and speed)."""
    kw = {k: v for k, v in env_kwargs.items() if k not in ("randomize", "initial_speed",
                                                          "surface", "road")}
    kw["randomize"] = False
    return kw


def run_scenarios(act: ActFn | Any, env: gym.Env, scenarios: Sequence[EvalScenario],
                  *, seed: int = 10_000) -> dict[str, dict[str, float]]:
    """Run one episode per scenario; ``act`` is a callable or an object with
    ``reset()``/``act(obs, info)``. Returns each label's metrics scored by
    :func:`agents.scoring.score_episode` (as ``compare`` scores them): an episode cut by
    the time limit has no stopping distance and no efficiency (None) and
    ``finished=False``."""
    from agents.scoring import score_episode

    reset = getattr(act, "reset", None)
    fn = act.act if hasattr(act, "act") else act
    out: dict[str, dict[str, float]] = {}
    for i, sc in enumerate(scenarios):
        obs, info = env.reset(seed=seed + i, options=sc.options)
        if reset is not None:
            reset()
        while True:
            obs, _, term, trunc, info = env.step(fn(obs, info))
            if term or trunc:
                break
        out[sc.label] = score_episode(env, info, term)
    return out


def mean_efficiency(results: dict[str, dict[str, float]]) -> float:
    """Mean of the scenarios' efficiencies; one that did not finish counts as 0."""
    from agents.scoring import efficiency_or_zero

    return float(np.mean([efficiency_or_zero(m) for m in results.values()]))


# ---- files -----------------------------------------------------------------------------------
def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _atomic_write(path: Path, write: Callable[[Path], None]) -> None:
    """``write(tmp)`` then rename onto ``path``; a crash leaves the old file or none."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        write(tmp)
        _fsync(tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _atomic_json(path: Path, data: dict[str, Any]) -> None:
    _atomic_write(path, lambda p: p.write_text(json.dumps(data, indent=2, sort_keys=True,
                                                          default=_jsonable) + "\n"))


def _plain(value: Any) -> Any:
    """``value`` as plain JSON values (what a JSON file gives back)."""
    return json.loads(json.dumps(value, default=_jsonable, sort_keys=True))


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, tuple):
        return list(value)
    return repr(value)


def _algo_class(algo: str) -> Any:
    import stable_baselines3 as sb3

    return {"ppo": sb3.PPO, "sac": sb3.SAC, "td3": sb3.TD3, "dqn": sb3.DQN}[check_algo(algo)]


def _env_facts(env: gym.Env) -> dict[str, Any]:
    base = env.unwrapped
    spec = base.spec if base.spec is not None else env.spec
    return {"env_id": spec.id if spec is not None else None,
            "tire_env_version": tire_env.__version__,
            "observation": base.observation_mode, "action_type": base.action_type,
            "observation_fields": list(base.observation_fields),
            "observation_shape": list(base.observation_space.shape)}


def portable_env_kwargs(train_kwargs: dict[str, Any], action_mode: str) -> dict[str, Any]:
    """The ``gym.make`` keywords a policy acts in without tire-env's own loader: the
    training keywords without the randomisation (the scenario comes from ``reset``
    options), and the action scale it was trained on. With them,
    ``PPO.load(zip).predict(obs, deterministic=True)`` in
    ``gym.make(meta["env_id"], **meta["env_kwargs"])`` is the policy's own action."""
    kw = _plain(eval_env_kwargs(train_kwargs))
    if action_mode == "log":
        kw["action_scale"] = "log"
    return kw


def policy_metadata(algo: str, env: gym.Env, env_kwargs: dict[str, Any], **extra: Any
                    ) -> dict[str, Any]:
    """The metadata written beside a policy zip (without its checksum). ``env_kwargs``:
    the env to act in (:func:`portable_env_kwargs`); the training env's keywords are in
    ``training["env_kwargs"]``."""
    import stable_baselines3 as sb3

    meta = {"format": FORMAT, "format_version": FORMAT_VERSION, "algo": check_algo(algo),
            **_env_facts(env), "env_kwargs": env_kwargs,
            "stable_baselines3_version": sb3.__version__}
    meta.update(extra)
    return meta


def save_policy(model: Any, path: str | os.PathLike, metadata: dict[str, Any]) -> Path:
    """Write ``model`` to ``path`` (.zip) and its metadata (+ SHA-256) beside it, atomically."""
    path = Path(path)
    if path.suffix != ".zip":
        raise ValueError(f"policy path must end in .zip, got {str(path)!r}")
    _atomic_write(path, lambda p: model.save(p))
    meta = dict(metadata, sha256=_sha256(path), size=path.stat().st_size)
    _atomic_json(path.with_suffix(".json"), meta)
    return path


# ---- reading SB3 zips without unpickling ------------------------------------------------------
# stable-baselines3 writes a zip with a JSON part ``data`` (the algorithm's attributes;
# objects it cannot write as JSON are pickled into ``":serialized:"`` strings) and torch
# ``state_dict`` parts (``policy.pth`` …). ``PPO.load`` unpickles every ``:serialized:``
# entry, which runs whatever code the file's author put there. The reader below never
# decodes them: the keys SB3 pickles (spaces, schedules, classes, buffers) are rebuilt
# from this project's own metadata and code, every other key must be plain JSON, and
# the tensors are read with ``torch.load(weights_only=True)`` (tensors and containers
# only; no code). See docs/reliability.md "Loading shared files".
SB3_REBUILT_KEYS = frozenset({
    "policy_class", "observation_space", "action_space", "lr_schedule", "learning_rate",
    "clip_range", "clip_range_vf", "rollout_buffer_class", "replay_buffer_class",
    "train_freq", "exploration_schedule", "action_noise", "_last_obs", "_last_original_obs",
    "_last_episode_starts", "ep_info_buffer", "ep_success_buffer"})
"""``data`` keys SB3 may pickle; their pickles are never decoded (rebuilt instead)."""
SB3_PLAIN_KEYS = frozenset({
    "_current_progress_remaining", "_episode_num", "_n_updates", "_n_calls",
    "_num_timesteps_at_start", "_stats_window_size", "_total_timesteps", "batch_size",
    "batch_norm_stats", "batch_norm_stats_target", "actor_batch_norm_stats",
    "actor_batch_norm_stats_target", "critic_batch_norm_stats",
    "critic_batch_norm_stats_target", "buffer_size", "ent_coef", "exploration_final_eps",
    "exploration_fraction", "exploration_initial_eps", "exploration_rate", "gae_lambda",
    "gamma", "gradient_steps", "learning_starts", "max_grad_norm", "n_envs", "n_epochs",
    "n_steps", "normalize_advantage", "num_timesteps", "optimize_memory_usage",
    "policy_delay", "policy_kwargs", "replay_buffer_kwargs", "rollout_buffer_kwargs",
    "sde_sample_freq", "seed", "start_time", "target_entropy", "target_kl",
    "target_noise_clip", "target_policy_noise", "target_update_interval", "tau",
    "tensorboard_log", "use_sde", "use_sde_at_warmup", "verbose", "vf_coef"})
"""``data`` keys that must hold plain JSON (no ``:serialized:`` anywhere inside)."""
SB3_MEMBERS = frozenset({"data", "policy.pth", "pytorch_variables.pth", "policy.optimizer.pth",
                         "actor.optimizer.pth", "critic.optimizer.pth",
                         "ent_coef_optimizer.pth", "_stable_baselines3_version",
                         "system_info.txt"})
"""The parts of an SB3 zip (``*.pth``: torch state dicts)."""
POLICY_KWARGS = {"net_arch": (list, dict), "log_std_init": (int, float),
                 "ortho_init": (bool,), "full_std": (bool,), "use_expln": (bool,),
                 "squash_output": (bool,), "share_features_extractor": (bool,),
                 "normalize_images": (bool,), "n_critics": (int,), "use_sde": (bool,),
                 "clip_mean": (int, float)}
"""``policy_kwargs`` entries a policy file may carry (all plain values; no classes)."""
MAX_DATA_BYTES = 16 << 20
MAX_PTH_BYTES = 512 << 20
MAX_JSON_DEPTH = 64
"""Deepest nesting accepted in a policy's JSON (its metadata nests 4 deep)."""


def _json_depth(value: Any, limit: int = MAX_JSON_DEPTH) -> int:
    """Nesting depth of a parsed JSON value (stops counting past ``limit``)."""
    depth, level = 0, [value]
    while level and depth <= limit:
        depth += 1
        nxt: list[Any] = []
        for v in level:
            if isinstance(v, dict):
                nxt.extend(v.values())
            elif isinstance(v, list):
                nxt.extend(v)
        level = nxt
    return depth - 1 if not level else depth


def parse_json(text: str | bytes, where: str) -> Any:
    """``json.loads`` for files users hand in: a bad or absurdly nested document is one
    ValueError naming ``where`` (the file), never a RecursionError."""
    try:
        value = json.loads(text)
    except RecursionError:
        raise ValueError(f"{where} nests deeper than {MAX_JSON_DEPTH} levels") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ValueError(f"{where} is not valid JSON (corrupt or truncated): {err}") from None
    if _json_depth(value) > MAX_JSON_DEPTH:
        raise ValueError(f"{where} nests deeper than {MAX_JSON_DEPTH} levels")
    return value


def read_json_file(path: Path, what: str) -> Any:
    """A JSON file as data (see :func:`parse_json`); OSError becomes ValueError."""
    try:
        text = path.read_bytes()
    except OSError as err:
        raise ValueError(f"{what} {str(path)!r} cannot be read: {err.strerror}") from None
    return parse_json(text, f"{what} {str(path)!r}")


def _has_serialized(value: Any) -> bool:
    stack = [value]
    while stack:
        v = stack.pop()
        if isinstance(v, dict):
            if ":serialized:" in v:
                return True
            stack.extend(v.values())
        elif isinstance(v, list):
            stack.extend(v)
    return False


@dataclass
class ModelFile:
    """The parts of an SB3 zip read as data: the plain ``data`` entries, and the torch
    state dicts by name (``"policy"``, ``"policy.optimizer"`` …) — only those asked for."""

    path: Path
    data: dict[str, Any]
    state_dicts: dict[str, Any]
    variables: dict[str, Any]
    shapes: dict[str, list[int]] = field(default_factory=dict)
    """The plain ``_shape`` SB3 writes beside its pickled spaces (checked, never trusted)."""


def read_model_file(path: str | os.PathLike, *, parts: Sequence[str] = ("policy",),
                    variables: bool = False) -> ModelFile:
    """Read an SB3 model zip without unpickling anything.

    Args:
        path: the zip.
        parts: the state dicts to read (``"<name>.pth"`` members), with
            ``torch.load(weights_only=True)``; missing ones are an error.
        variables: also read ``pytorch_variables.pth`` (SAC's entropy coefficient).

    Raises:
        ValueError: naming the file and what is wrong: not a zip, a damaged or unknown
            member, a ``data`` entry that is pickled where this reader expects plain JSON
            (the way SB3 files carry code), an unknown key, a cut tensor file.
    """
    import io

    import torch

    path = Path(path)
    where = f"model file {str(path)!r}"
    try:
        zf = zipfile.ZipFile(path)
    except (OSError, zipfile.BadZipFile, ValueError) as err:
        raise ValueError(f"{where} is not a valid zip (corrupt or truncated): {err}") from None
    with zf:
        infos = {i.filename: i for i in zf.infolist()}
        if "data" not in infos:  # a cut zip can show a nested .pth archive's directory
            raise ValueError(f"{where} has no 'data' member (corrupt or truncated, or not a "
                             f"stable-baselines3 model)")
        unknown = sorted(set(infos) - SB3_MEMBERS)
        if unknown:
            more = f" and {len(unknown) - 5} more" if len(unknown) > 5 else ""
            raise ValueError(f"{where} holds unknown member(s) {unknown[:5]}{more}; refused "
                             f"(a model zip holds only {sorted(SB3_MEMBERS)})")

        def member(name: str, limit: int) -> bytes:
            info = infos.get(name)
            if info is None:
                raise ValueError(f"{where} lacks its {name!r} member (corrupt or truncated)")
            if info.file_size > limit:
                raise ValueError(f"{where}: member {name!r} is {info.file_size} bytes; the "
                                 f"limit is {limit}")
            try:
                return zf.read(name)
            except (zipfile.BadZipFile, OSError, EOFError, ValueError) as err:  # CRC, cut
                raise ValueError(f"{where}: member {name!r} is damaged (corrupt or "
                                 f"truncated): {err}") from None

        raw = parse_json(member("data", MAX_DATA_BYTES), f"{where} part 'data'")
        if not isinstance(raw, dict):
            raise ValueError(f"{where}: part 'data' must be a JSON object")
        data: dict[str, Any] = {}
        shapes: dict[str, list[int]] = {}
        for key, value in raw.items():
            if key in SB3_REBUILT_KEYS:  # never decoded; rebuilt from the project's metadata
                shape = value.get("_shape") if isinstance(value, dict) else None
                if isinstance(shape, list) and all(isinstance(n, int) for n in shape):
                    shapes[key] = shape  # the plain copy SB3 writes beside the pickle
                continue
            if key not in SB3_PLAIN_KEYS:
                kind = "a pickled object" if _has_serialized(value) else "an unknown key"
                raise ValueError(f"{where}: part 'data' holds {kind} {key!r}; refused "
                                 f"(a shared model file may only hold the keys "
                                 f"stable-baselines3 writes)")
            if _has_serialized(value):
                raise ValueError(f"{where}: 'data' entry {key!r} is a pickled object where "
                                 f"plain JSON is expected; refused (pickles can run code)")
            data[key] = value

        def tensors(name: str) -> Any:
            blob = member(name, MAX_PTH_BYTES)
            try:
                return torch.load(io.BytesIO(blob), map_location="cpu", weights_only=True)
            except Exception as err:  # torch raises RuntimeError, UnpicklingError, EOFError …
                msg = str(err).splitlines()[0] if str(err) else type(err).__name__
                raise ValueError(f"{where}: member {name!r} is not a readable tensor file "
                                 f"(corrupt, truncated or not plain tensors): {msg}") from None

        state = {p: tensors(f"{p}.pth") for p in parts}
        extra = tensors("pytorch_variables.pth") if variables else {}
    for p, sd in state.items():
        if not isinstance(sd, dict):
            raise ValueError(f"{where}: member '{p}.pth' is not a state dict")
    if not isinstance(extra, dict):
        raise ValueError(f"{where}: member 'pytorch_variables.pth' is not a dict of tensors")
    n = data.get("num_timesteps")
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise ValueError(f"{where}: 'data' num_timesteps must be an integer >= 0, got {n!r}")
    return ModelFile(path, data, state, extra, shapes)


def _policy_kwargs(mf: ModelFile) -> dict[str, Any]:
    pk = mf.data.get("policy_kwargs") or {}
    if not isinstance(pk, dict):
        raise ValueError(f"model file {str(mf.path)!r}: policy_kwargs must be an object")
    arch = pk.get("net_arch", [])
    sizes = list(arch.values()) if isinstance(arch, dict) else [arch]
    if not all(isinstance(a, list) and all(isinstance(n, int) and not isinstance(n, bool)
                                           and 0 < n <= 4096 for n in a) for a in sizes):
        raise ValueError(f"model file {str(mf.path)!r}: policy_kwargs net_arch={arch!r} must "
                         f"be a list (or dict of lists) of layer sizes in [1, 4096]")
    for k, v in pk.items():
        if k not in POLICY_KWARGS or isinstance(v, bool) != (POLICY_KWARGS[k] == (bool,)) \
                or not isinstance(v, POLICY_KWARGS[k]):
            raise ValueError(f"model file {str(mf.path)!r}: policy_kwargs entry {k!r}={v!r} "
                             f"is not one this reader accepts ({sorted(POLICY_KWARGS)})")
    return dict(pk)


def policy_spaces(fields: Sequence[str], action_type: str) -> tuple[gym.Space, gym.Space]:
    """Observation and action spaces of a policy, rebuilt from its metadata: the bounds of
    each named observation field (the env's field tables) and the action type."""
    from gymnasium import spaces

    from tire_env.envs.base import ESTIMATED_FIELDS, TRUE_FIELDS

    table = {f[0]: f for f in ESTIMATED_FIELDS + TRUE_FIELDS}
    unknown = [f for f in fields if f not in table]
    if unknown or not fields:
        raise ValueError(f"observation_fields {unknown or list(fields)} are not fields of "
                         f"the tire-env observation")
    low = np.array([table[f][1] for f in fields], dtype=np.float32)
    high = np.array([table[f][2] for f in fields], dtype=np.float32)
    act = (spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32) if action_type == "continuous"
           else spaces.Discrete(3))
    return spaces.Box(low, high, dtype=np.float32), act


def build_inference_model(algo: str, mf: ModelFile, obs_space: gym.Space,
                          act_space: gym.Space) -> Any:
    """An SB3 model of ``algo`` for acting: the network of ``mf`` (its plain
    ``policy_kwargs``), the given spaces, the weights of ``policy.pth`` (strict)."""
    cls = _algo_class(algo)
    kw: dict[str, Any] = {}
    if algo in OFF_POLICY_ALGOS:
        kw["buffer_size"] = 1  # acting needs no replay buffer
    if algo == "sac":
        ent = mf.data.get("ent_coef", "auto")
        kw["ent_coef"] = ent if isinstance(ent, str | int | float) and not isinstance(
            ent, bool) else "auto"
        kw["target_entropy"] = -float(np.prod(act_space.shape))  # SAC's "auto" (needs no env)
    model = cls(policy="MlpPolicy", env=None, device="cpu", _init_setup_model=False,
                policy_kwargs=_policy_kwargs(mf), **kw)
    model.observation_space, model.action_space = obs_space, act_space
    model.n_envs = 1
    try:
        model._setup_model()
        model.policy.load_state_dict(mf.state_dicts["policy"], strict=True)
    except (RuntimeError, ValueError, KeyError, TypeError) as err:
        msg = str(err).splitlines()[0]
        raise ValueError(f"model file {str(mf.path)!r}: its policy.pth does not fit a "
                         f"{algo} network for these spaces ({msg})") from None
    model.num_timesteps = int(mf.data["num_timesteps"])
    model.policy.set_training_mode(False)
    return model


def restore_training_state(model: Any, path: Path) -> ModelFile:
    """Load a checkpoint zip's tensors into ``model`` (built with the run's settings):
    every state dict SB3 saves for it (network and optimizers, ``weights_only``), its
    torch variables and the step/update counters."""
    names, var_names = model._get_torch_save_params()
    mf = read_model_file(path, parts=names, variables=bool(var_names))
    where = f"checkpoint {str(path)!r}"
    unknown = sorted(set(mf.variables) - set(var_names))
    if unknown:
        raise ValueError(f"{where}: unknown torch variable(s) {unknown}")
    try:
        model.set_parameters(mf.state_dicts, exact_match=True, device="cpu")
        for name in var_names:
            if mf.variables.get(name) is not None:
                import torch

                if not isinstance(mf.variables[name], torch.Tensor):
                    raise ValueError(f"torch variable {name!r} is not a tensor")
                getattr(model, name).data = mf.variables[name].data
    except (RuntimeError, ValueError, KeyError, TypeError, AttributeError) as err:
        msg = str(err).splitlines()[0]
        raise ValueError(f"{where} does not fit this run's model ({msg})") from None
    model.num_timesteps = int(mf.data["num_timesteps"])
    for key in ("_n_updates", "_episode_num", "_n_calls"):
        v = mf.data.get(key)
        if isinstance(v, int) and not isinstance(v, bool) and v >= 0 and hasattr(model, key):
            setattr(model, key, v)
    return mf


# ---- loading a policy ------------------------------------------------------------------------
_REQUIRED = ("format", "format_version", "algo", "env_id", "tire_env_version", "observation",
             "action_type", "observation_fields", "sha256")


def _actor(model: Any) -> Callable[[np.ndarray], np.ndarray]:
    """The deterministic action of an SB3 model for one observation: what
    ``model.predict(x, deterministic=True)`` returns, bit for bit (the same torch ops),
    without its per-call input checks (~4× faster for one observation)."""
    import torch
    from gymnasium import spaces

    pol = model.policy
    box = isinstance(pol.action_space, spaces.Box)

    def forward(x: np.ndarray) -> np.ndarray:
        obs = torch.as_tensor(np.asarray(x, dtype=np.float32).reshape(1, -1))
        with torch.no_grad():
            act = pol._predict(obs, deterministic=True)
        out = act.cpu().numpy().reshape((-1, *pol.action_space.shape))[0]
        if box:
            out = pol.unscale_action(out) if pol.squash_output else \
                np.clip(out, pol.action_space.low, pol.action_space.high)
        return out

    return forward


# estimated-layout field ← true-layout field, for running an estimated-observation policy
# on the truth (a perfect estimator); "torque" and "valid" are filled in by Policy.
TRUTH_FOR_ESTIMATE = {"speed_est": "speed", "slip_est": "slip", "mu_est": "mu",
                      "load_est": "load", "wheel_speed": "wheel_speed_true",
                      "wheel_accel": "wheel_accel_true", "last_action": "last_action_true"}


class Policy:
    """A trained policy with the controllers' interface: ``reset()``, ``act(obs, info)``.

    Actions are deterministic (the distribution's mode) and are env actions: a policy
    trained in the log action mode maps its output to the env's linear action itself
    (:func:`log_action`), unless it is bound to an env with ``action_scale="log"``. Build one with :func:`load_policy`;
    :attr:`metadata` holds what it was trained for. Unbound, ``act`` takes observations
    in the policy's own layout; :meth:`bind` adapts it to an env whose observation holds
    more fields (``"both"``) or, with ``true_inputs=True``, feeds an estimated-observation
    policy the true states instead of the estimates.
    """

    def __init__(self, model: Any, metadata: dict[str, Any], path: Path):
        self.model = model
        self.metadata = metadata
        self.path = path
        self.name = f"{metadata['algo']}:{path.name}"
        self.fields: list[str] = list(metadata["observation_fields"])
        self.discrete = metadata["action_type"] == "discrete"
        self.action_mode = metadata.get("action_mode", "direct")
        if self.action_mode not in ACTION_MODES:
            raise ValueError(f"policy {str(path)!r} has an unknown action_mode "
                             f"{self.action_mode!r}")
        self._index: np.ndarray | None = None
        self._torque_scale: float | None = None
        self.true_inputs = False
        self._forward = _actor(model)
        # map log-scale outputs to linear env actions here, unless the env does it
        self._map_log = self.action_mode == "log"
        self._loop: Any = None  # the slip mode's inner loop, made by bind()

    def _bind_action_scale(self, env: gym.Env) -> None:
        scale = getattr(env.unwrapped, "action_scale", "linear")
        if scale == "log" and self.action_mode != "log":
            raise ValueError(f"policy {str(self.path)!r} acts on the linear action scale but "
                             f"the env has action_scale='log'")
        self._map_log = self.action_mode == "log" and scale == "linear"

    def check_env(self, env: gym.Env) -> None:
        """Raise ValueError naming the first difference between this policy's metadata and
        ``env`` (id, tire_env version, observation mode and fields, action type)."""
        facts = _env_facts(env)
        for key in ("env_id", "tire_env_version", "observation", "action_type",
                    "observation_fields"):
            self._compare(key, facts[key])

    def _compare(self, key: str, got: Any) -> None:
        want = self.metadata.get(key)
        if want != got:
            raise ValueError(f"policy {str(self.path)!r} was trained for {key}={want!r} but "
                             f"the env has {key}={got!r}")

    def bind(self, env: gym.Env, *, true_inputs: bool = False) -> Policy:
        """Check ``env`` and adapt :meth:`act` to its observation layout; returns self.

        Args:
            env: the env to act in (wrapped or not).
            true_inputs: feed the true states in place of the estimates (the env must
                observe "true" or "both"; the policy must be an estimated-observation one).
                Its figures show what the policy does with a perfect estimator.
        """
        facts = _env_facts(env)
        env_fields = facts["observation_fields"]
        self._index, self._torque_scale, self.true_inputs = None, None, False
        self._bind_action_scale(env)
        if not true_inputs and env_fields == self.fields:
            self.check_env(env)
            self._bind_loop(env)
            return self
        for key in ("env_id", "tire_env_version", "action_type"):
            self._compare(key, facts[key])
        pos = {f: k for k, f in enumerate(env_fields)}
        if true_inputs:
            if self.metadata["observation"] != "estimated":
                raise ValueError(f"true_inputs needs a policy trained on estimated observations;"
                                 f" {str(self.path)!r} observes "
                                 f"{self.metadata['observation']!r}")
            missing = sorted(set(TRUTH_FOR_ESTIMATE.values()) - set(pos))
            if missing:
                raise ValueError(f"true_inputs needs an env with observation='true' or 'both'; "
                                 f"this one observes {facts['observation']!r}")
            src = [pos.get(TRUTH_FOR_ESTIMATE.get(f, ""), -1) for f in self.fields]
            base = env.unwrapped
            self._torque_scale = 1.0 / float(base.vehicle.brake.max_torque)
            self.true_inputs = True
        else:
            missing = [f for f in self.fields if f not in pos]
            if missing:
                self._compare("observation", facts["observation"])
                self._compare("observation_fields", env_fields)
            src = [pos[f] for f in self.fields]
        self._index = np.array(src, dtype=np.int64)
        self._bind_loop(env)
        return self

    def _bind_loop(self, env: gym.Env) -> None:
        if self.action_mode == "slip":
            from agents.slip_action import SlipLoop

            self._loop = SlipLoop(env, self.fields)

    def inputs(self, obs: np.ndarray, info: dict[str, Any] | None = None) -> np.ndarray:
        """The observation in the policy's own layout."""
        obs = np.asarray(obs, dtype=np.float32).reshape(-1)
        if self._index is None:
            return obs
        x = obs[np.maximum(self._index, 0)].copy()
        if self.true_inputs:
            if info is None:
                raise ValueError("a policy bound with true_inputs=True needs the step's info")
            for k, f in enumerate(self.fields):
                if f == "torque":  # net wheel torque τ = τ_drive − τ_brake, over brake τ_max
                    x[k] = np.clip((info["drive_torque"] - info["brake_torque"])
                                   * self._torque_scale, -2.0, 2.0)
                elif f == "valid":
                    x[k] = 1.0
        return x

    def reset(self) -> None:
        """Start of an episode (the network is memoryless; the slip mode's loop is not)."""
        if self._loop is not None:
            self._loop.reset()

    def act(self, obs: np.ndarray, info: dict[str, Any] | None = None) -> Any:
        """The deterministic env action for one observation."""
        x = self.inputs(obs, info)
        action = self._forward(x)
        if self.action_mode == "slip":
            if self._loop is None:
                raise ValueError(f"policy {str(self.path)!r} sets a slip target; bind it to "
                                 f"an env (load_policy(path, env=env) or policy.bind(env)) "
                                 f"so its slip loop knows the env")
            return self._loop.action(x, action)
        if self.discrete:
            return int(np.asarray(action).reshape(-1)[0])
        if self._map_log:
            return log_action(action)
        return np.asarray(action, dtype=np.float32).reshape(-1)

    def __call__(self, obs: np.ndarray, info: dict[str, Any] | None = None) -> Any:
        return self.act(obs, info)


def read_metadata(path: str | os.PathLike) -> dict[str, Any]:
    """The metadata JSON of the policy ``path`` (.zip), validated; ValueError if bad."""
    path = Path(path)
    meta_path = path.with_suffix(".json")
    if not meta_path.is_file():
        raise ValueError(f"policy {str(path)!r} has no metadata file {meta_path.name!r} beside "
                         f"it")
    meta = read_json_file(meta_path, "policy metadata")
    if not isinstance(meta, dict):
        raise ValueError(f"policy metadata {str(meta_path)!r} must be a JSON object")
    missing = [k for k in _REQUIRED if k not in meta]
    if missing:
        raise ValueError(f"policy metadata {str(meta_path)!r} lacks {missing}")
    if meta["format"] != FORMAT:
        raise ValueError(f"{str(meta_path)!r} is not a tire-env policy (format "
                         f"{meta['format']!r}, expected {FORMAT!r})")
    if meta["format_version"] != FORMAT_VERSION:
        raise ValueError(f"policy {str(path)!r} has format version {meta['format_version']!r}; "
                         f"this tire-env reads version {FORMAT_VERSION}")
    if meta["algo"] not in ALGOS:
        raise ValueError(f"policy {str(path)!r} names an unknown algo {meta['algo']!r}")
    fields = meta["observation_fields"]
    if not isinstance(fields, list) or not all(isinstance(f, str) for f in fields):
        raise ValueError(f"policy metadata {str(meta_path)!r}: observation_fields must be a "
                         f"list of names")
    if meta["action_type"] not in ("continuous", "discrete"):
        raise ValueError(f"policy metadata {str(meta_path)!r}: action_type "
                         f"{meta['action_type']!r} is not 'continuous' or 'discrete'")
    return meta


def load_policy(path: str | os.PathLike | None = None, env: gym.Env | None = None, *,
                true_inputs: bool = False) -> Policy:
    """Load a policy zip and its metadata; check ``env`` and bind to it when given.

    Safe on files from anyone: nothing in the zip is unpickled (:func:`read_model_file`);
    the spaces are rebuilt from the metadata (:func:`policy_spaces`) and only the network
    weights (``policy.pth``, ``torch.load(weights_only=True)``) are read. The SHA-256 in
    the metadata catches a damaged or swapped zip; it is not a signature (whoever writes
    the zip can write the JSON).

    Args:
        path: the ``.zip`` (its ``.json`` must sit beside it); None loads the shipped
            :data:`DEFAULT_POLICY`.
        env: the env the policy will act in (wrapped or not); see :meth:`Policy.bind`.
        true_inputs: with ``env``, feed the true states in place of the estimates.

    Raises:
        FileNotFoundError: no such file.
        ValueError: corrupt or truncated file, a pickled or unknown entry in it, checksum
            or format mismatch, a step count that differs from the metadata's, or an env
            that differs from the one the policy was trained for.
    """
    path = Path(DEFAULT_POLICY if path is None else path)
    if not path.is_file():
        raise FileNotFoundError(f"policy file {str(path)!r} does not exist")
    meta = read_metadata(path)
    if not zipfile.is_zipfile(path):
        raise ValueError(f"policy {str(path)!r} is not a valid zip (corrupt or truncated)")
    if _sha256(path) != meta["sha256"]:
        raise ValueError(f"policy {str(path)!r} does not match the checksum in its metadata "
                         f"(corrupt or truncated, or replaced without its metadata)")
    mf = read_model_file(path)
    if "num_timesteps" in meta and meta["num_timesteps"] != mf.data["num_timesteps"]:
        raise ValueError(f"policy {str(path)!r} holds a model of {mf.data['num_timesteps']} "
                         f"steps but its metadata says num_timesteps={meta['num_timesteps']!r}")
    obs_space, act_space = policy_spaces(meta["observation_fields"], meta["action_type"])
    shape = mf.shapes.get("observation_space")
    if shape is not None and shape != list(obs_space.shape):
        raise ValueError(f"policy {str(path)!r} has observation shape {shape} but its metadata "
                         f"lists {len(meta['observation_fields'])} fields")
    model = build_inference_model(meta["algo"], mf, obs_space, act_space)
    policy = Policy(model, meta, path)
    if env is not None:
        policy.bind(env, true_inputs=true_inputs)
    return policy


# ---- checkpoints -----------------------------------------------------------------------------
_CKPT_RE = re.compile(r"^ckpt_(\d+)\.json$")


@dataclass(frozen=True)
class Checkpoint:
    """A complete checkpoint on disk."""

    steps: int
    model: Path
    replay: Path | None
    state: dict[str, Any]


def list_checkpoints(out_dir: str | os.PathLike) -> list[Checkpoint]:
    """Complete checkpoints of a run, oldest first (a JSON whose listed files exist with
    the recorded sizes)."""
    ckdir = Path(out_dir) / "checkpoints"
    found = []
    for p in ckdir.glob("ckpt_*.json") if ckdir.is_dir() else ():
        m = _CKPT_RE.match(p.name)
        if not m:
            continue
        try:
            state = read_json_file(p, "checkpoint")
            files = state["files"]
            ok = all((ckdir / name).is_file() and (ckdir / name).stat().st_size == size
                     for name, size in files.items())
            steps, model, replay = int(state["num_timesteps"]), state["model"], state["replay"]
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            continue
        if ok and model in files and (replay is None or replay in files):
            found.append(Checkpoint(steps, ckdir / model, ckdir / replay if replay else None,
                                    state))
    return sorted(found, key=lambda c: c.steps)


def latest_checkpoint(out_dir: str | os.PathLike) -> Checkpoint | None:
    """The latest complete checkpoint, or None."""
    cks = list_checkpoints(out_dir)
    return cks[-1] if cks else None


def _sb3_callbacks() -> Any:
    from stable_baselines3.common.callbacks import BaseCallback

    class Periodic(BaseCallback):
        """Calls :meth:`fire` every ``freq`` steps, at a rollout boundary (after the
        update, so every counted step is learnt from); ``fire`` sets ``last``."""

        def __init__(self, run: _Run, freq: int):
            super().__init__()
            self.run, self.freq = run, freq
            self.last = 0

        def _init_callback(self) -> None:
            self.last = self.model.num_timesteps

        def _on_rollout_start(self) -> None:
            if self.model.num_timesteps - self.last >= self.freq:
                self.fire()

        def _on_step(self) -> bool:
            return True

        def fire(self) -> None:
            raise NotImplementedError

    class AtomicCheckpoint(Periodic):
        """Every ``freq`` steps (and at the end of training) write model [+ replay buffer]
        then the JSON, each atomically."""

        def __init__(self, run: _Run, freq: int, keep: int = 3):
            super().__init__(run, freq)
            self.keep = keep

        def _on_training_end(self) -> None:
            if self.model.num_timesteps > self.last:
                self.save()

        def fire(self) -> None:
            self.save()

        def save(self) -> None:
            n = self.model.num_timesteps
            ckdir = self.run.out_dir / "checkpoints"
            model_p = ckdir / f"ckpt_{n}.zip"
            _atomic_write(model_p, lambda p: self.model.save(p))
            files = {model_p.name: model_p.stat().st_size}
            replay = None
            if self.run.algo in OFF_POLICY_ALGOS:
                rp = ckdir / f"ckpt_{n}_replay.pkl"
                _atomic_write(rp, lambda p: self.model.save_replay_buffer(p))
                files[rp.name] = rp.stat().st_size
                replay = rp.name
            state = {"checkpoint_format_version": CHECKPOINT_FORMAT_VERSION,
                     "num_timesteps": n, "model": model_p.name, "replay": replay,
                     "files": files, "best_efficiency": self.run.best_efficiency,
                     "last_eval": self.run.last_eval, "wall_time": self.run.elapsed(),
                     "eval_time": self.run.eval_time, **self.run.vectorization,
                     "hyperparams": _plain(self.run.hyperparams),
                     **self.run.identity()}
            _atomic_json(ckdir / f"ckpt_{n}.json", state)
            self.last = n
            self._prune()

        def _prune(self) -> None:
            for ck in list_checkpoints(self.run.out_dir)[:-self.keep]:
                for p in (ck.model.with_suffix(".json"), ck.model, ck.replay):
                    if p is not None and p.exists():
                        p.unlink()

    class ScenarioEval(Periodic):
        """Every ``freq`` steps run the held-out scenarios deterministically, log the
        efficiencies to TensorBoard and eval.jsonl, and keep the best model."""

        def fire(self) -> None:
            self.evaluate()

        def evaluate(self) -> float:
            n = self.model.num_timesteps
            self.last = n
            results = self.run.evaluate(self.model)
            mean = mean_efficiency(results)
            self.logger.record("eval/mean_efficiency", mean)
            for label, m in results.items():
                self.logger.record(f"eval/efficiency/{label}", m.get("efficiency") or 0.0)
                for key in ("stopping_distance", "launch_time"):
                    if isinstance(m.get(key), int | float) and m[key] >= 0:
                        self.logger.record(f"eval/{key}/{label}", m[key])
            self.logger.dump(n)
            line = self.run.log_eval(n, results, mean)
            self.run.last_eval = line
            if self.run.best_efficiency is None or mean > self.run.best_efficiency:
                self.run.best_efficiency = mean
                self.run.save(self.model, self.run.out_dir / "best_model.zip",
                              eval_results=results, mean_efficiency=mean)
            if self.run.verbose:
                print(f"[eval] {n} steps: mean efficiency {mean:.3f} "
                      f"(best {self.run.best_efficiency:.3f})", flush=True)
            return mean

    class EpisodeMetrics(BaseCallback):
        """Every training episode's ``info["episode_metrics"]`` (the envs give them when
        the episode ends; not when the time limit cuts it): the mean of each figure over
        the episodes of a logging interval as TensorBoard scalars ``episode/<name>``,
        ``episode/truncated`` the share of all episodes the time limit cut, and one CSV
        row per episode with metrics in ``DIR/episodes.csv``. A figure the env marks as
        not computed (−1) is left out."""

        def __init__(self, run: _Run):
            super().__init__()
            self.run = run
            self.columns: list[str] | None = None

        def _on_step(self) -> bool:
            infos, dones = self.locals.get("infos"), self.locals.get("dones")
            if infos is None or dones is None:
                return True
            for i, done in enumerate(dones):
                if not done:
                    continue
                truncated = bool(infos[i].get("TimeLimit.truncated", False))
                self.logger.record_mean("episode/truncated", float(truncated))
                metrics = infos[i].get("episode_metrics")
                if not metrics:  # the envs report metrics of the episodes that ended
                    continue
                for k, v in metrics.items():
                    if isinstance(v, int | float) and math.isfinite(v) and v >= 0:
                        self.logger.record_mean(f"episode/{k}", float(v))
                self._write(i, truncated, metrics)
            return True

        def _write(self, env_index: int, truncated: bool, metrics: dict[str, Any]) -> None:
            path = self.run.out_dir / "episodes.csv"
            if self.columns is None:
                if path.is_file() and path.stat().st_size > 0:
                    with open(path, newline="") as fh:
                        self.columns = next(csv.reader(fh), None)
                if not self.columns:
                    self.columns = ["num_timesteps", "wall_time", "env", "truncated",
                                    *metrics]
                    with open(path, "w", newline="") as fh:
                        csv.writer(fh).writerow(self.columns)
            row = {"num_timesteps": self.model.num_timesteps,
                   "wall_time": round(self.run.elapsed(), 3), "env": env_index,
                   "truncated": int(truncated), **metrics}
            with open(path, "a", newline="") as fh:
                csv.writer(fh).writerow(
                    ["" if (v := row.get(c)) is None or (isinstance(v, float) and v < 0)
                     else v for c in self.columns])

    return AtomicCheckpoint, ScenarioEval, EpisodeMetrics


def _append_eval_csv(path: Path, line: dict[str, Any]) -> None:
    """One held-out evaluation as a CSV row (steps, wall time, mean, each scenario)."""
    labels = list(line["efficiency"])
    new = not path.is_file() or path.stat().st_size == 0
    with open(path, "a", newline="") as fh:
        w = csv.writer(fh)
        if new:
            w.writerow(["num_timesteps", "wall_time", "mean_efficiency",
                        *(f"efficiency/{k}" for k in labels)])
        w.writerow([line["num_timesteps"], round(line["wall_time"], 3),
                    line["mean_efficiency"], *(line["efficiency"][k] for k in labels)])


# ---- training --------------------------------------------------------------------------------
@dataclass
class TrainResult:
    """What :func:`train` produced."""

    model_path: Path
    """The final policy (``DIR/model.zip``)."""
    best_model_path: Path | None
    """The policy with the best mean held-out efficiency (``DIR/best_model.zip``)."""
    wall_time: float
    """Seconds spent in this call (construction, training, evaluations) [s]."""
    num_timesteps: int
    """Env steps the final model has been trained on (counting resumed ones)."""
    resumed_from: int | None
    """Step counter of the checkpoint the run resumed from, or None."""
    eval: dict[str, dict[str, float]]
    """Final held-out metrics of the final model, by scenario label."""
    mean_efficiency: float
    """Mean of the final held-out efficiencies."""
    best_efficiency: float | None
    """Best mean held-out efficiency seen during training."""


class _Run:
    """Shared state of one training run (callbacks, saving, evaluation)."""

    def __init__(self, algo: str, spec: TrainEnv, out_dir: Path, seed: int,
                 hyperparams: dict[str, Any], scenarios: tuple[EvalScenario, ...],
                 verbose: int, vectorization: dict[str, Any] | None = None):
        self.algo, self.spec, self.out_dir, self.seed = algo, spec, out_dir, seed
        self.vectorization = dict(vectorization or {})
        self.eval_time = 0.0
        self.env_id, self.env_kwargs = spec.env_id, spec.env_kwargs
        self.hyperparams = _plain(hyperparams)
        self.scenarios = scenarios
        self.verbose = verbose
        self.best_efficiency: float | None = None
        self.last_eval: dict[str, Any] | None = None
        self.t0 = time.perf_counter()
        self.elapsed_before = 0.0
        self._eval_env: gym.Env | None = None

    def elapsed(self) -> float:
        return self.elapsed_before + time.perf_counter() - self.t0

    def identity(self) -> dict[str, Any]:
        """What a resumed run must agree on."""
        return {"algo": self.algo, "seed": self.seed, **self.spec.settings(),
                "tire_env_version": tire_env.__version__}

    @property
    def eval_env(self) -> gym.Env:
        if self._eval_env is None:
            self._eval_env = gym.make(self.env_id, **eval_env_kwargs(self.env_kwargs))
        return self._eval_env

    def metadata(self, model: Any, **extra: Any) -> dict[str, Any]:
        settings = self.spec.settings()
        return policy_metadata(self.algo, self.eval_env,
                               portable_env_kwargs(settings["env_kwargs"], self.spec.action_mode),
                               action_mode=self.spec.action_mode, seed=self.seed,
                               num_timesteps=int(model.num_timesteps),
                               hyperparams=self.hyperparams, training=settings,
                               eval_scenarios=[sc.label for sc in self.scenarios],
                               vectorization=self.vectorization,
                               wall_time=self.elapsed(), **extra)

    def evaluate(self, model: Any, *, progress: bool = False) -> dict[str, dict[str, float]]:
        """The held-out scenarios (one at a time, seed 10 000 + seed + i as one call);
        ``progress`` prints a line per scenario (the final evaluation takes ~20 s)."""
        t0 = time.perf_counter()
        policy = Policy(model, self.metadata(model), self.out_dir / "live").bind(
            self.eval_env)
        out: dict[str, dict[str, float]] = {}
        n = len(self.scenarios)
        tty = progress and sys.stdout.isatty()
        if progress and not tty:
            print(f"final evaluation: {n} held-out scenarios ...", flush=True)
        for i, sc in enumerate(self.scenarios):
            if tty:
                print(f"\rfinal evaluation: scenario {i + 1}/{n} ({sc.label})".ljust(64),
                      end="", flush=True)
            out.update(run_scenarios(policy, self.eval_env, [sc], seed=10_000 + self.seed + i))
        if progress:
            print(f"{chr(13) if tty else ''}final evaluation: {n} scenarios in "
                  f"{time.perf_counter() - t0:.1f} s".ljust(64), flush=True)
        self.eval_time += time.perf_counter() - t0
        return out

    def save(self, model: Any, path: Path, **extra: Any) -> Path:
        return save_policy(model, path, self.metadata(model, **extra))

    def log_eval(self, n: int, results: dict[str, dict[str, float]], mean: float,
                 **extra: Any) -> dict[str, Any]:
        """Append one evaluation to ``eval.jsonl`` and ``eval.csv``; returns its line."""
        line = {"num_timesteps": n, "mean_efficiency": mean, "wall_time": self.elapsed(),
                "eval_time": self.eval_time,
                "efficiency": {k: m.get("efficiency", 0.0) for k, m in results.items()},
                **extra}
        with open(self.out_dir / "eval.jsonl", "a") as f:
            f.write(json.dumps(line) + "\n")
        _append_eval_csv(self.out_dir / "eval.csv", line)
        return line

    def close(self) -> None:
        if self._eval_env is not None:
            self._eval_env.close()


def _check_int(name: str, value: Any, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def _schedule(name: str, value: Any) -> Any:
    """A float, or "linear:<start>" — decays linearly to 2 % of start over the run."""
    if isinstance(value, str):
        kind, _, start = value.partition(":")
        try:
            x = float(start)
        except ValueError:
            x = math.nan
        if kind != "linear" or not math.isfinite(x) or x <= 0:
            raise ValueError(f"{name} must be a number or 'linear:<start>', got {value!r}")
        from stable_baselines3.common.utils import LinearSchedule

        return LinearSchedule(x, 0.02 * x, 1.0)
    return value


def _build_model(algo: str, vec_env: Any, hp: dict[str, Any], seed: int, tb: str | None) -> Any:
    cls = _algo_class(algo)
    import copy

    hp = copy.deepcopy(hp)  # SB3 writes into policy_kwargs
    if "learning_rate" in hp:
        hp["learning_rate"] = _schedule("learning_rate", hp["learning_rate"])
    sigma = hp.pop("action_noise_sigma", None)
    if sigma is not None:
        from stable_baselines3.common.noise import NormalActionNoise

        n = vec_env.action_space.shape[0]
        hp["action_noise"] = NormalActionNoise(np.zeros(n), sigma * np.ones(n))
    import inspect

    allowed = set(inspect.signature(cls.__init__).parameters) - {"self", "policy", "env"}
    unknown = sorted(set(hp) - allowed)
    if unknown:
        raise ValueError(f"unknown {algo} hyper-parameter(s) {unknown}")
    for key, value in hp.items():
        _check_hp(key, value)
    try:
        return cls("MlpPolicy", vec_env, seed=seed, tensorboard_log=tb, verbose=0,
                   device="cpu", **hp)
    except (AssertionError, TypeError, ValueError) as err:  # SB3 checks with assert
        raise ValueError(f"{algo} hyper-parameters rejected: {err or type(err).__name__}"
                         ) from None


_HP_INTS = {"n_steps": 2, "batch_size": 1, "n_epochs": 1, "buffer_size": 1,
            "learning_starts": 0, "target_update_interval": 1, "policy_delay": 1}
"""Integer hyper-parameters and their least value (SB3 asserts n_steps > 1)."""
_HP_UNIT = ("gamma", "gae_lambda", "tau", "exploration_fraction",
            "exploration_initial_eps", "exploration_final_eps")
"""Hyper-parameters in [0, 1]."""
_HP_POSITIVE = ("clip_range", "max_grad_norm", "vf_coef", "action_noise_sigma",
                "target_policy_noise", "target_noise_clip")


def _check_hp(key: str, value: Any) -> None:
    """A clear error naming a hyper-parameter out of its range (before SB3 asserts)."""
    real = isinstance(value, int | float) and not isinstance(value, bool)
    if key in _HP_INTS:
        if isinstance(value, bool) or not isinstance(value, int) or value < _HP_INTS[key]:
            raise ValueError(f"hyper-parameter {key}={value!r} must be an integer >= "
                             f"{_HP_INTS[key]}")
    elif key in _HP_UNIT:
        if not real or not 0.0 <= value <= 1.0:
            raise ValueError(f"hyper-parameter {key}={value!r} must be a number in [0, 1]")
    elif key in _HP_POSITIVE and (not real or not 0.0 < value < math.inf):
        raise ValueError(f"hyper-parameter {key}={value!r} must be a number > 0")


def train(algo: str, env_id: str, timesteps: int, out_dir: str | os.PathLike, *, seed: int = 0,
          env_kwargs: dict[str, Any] | None = None, n_envs: int = 1, vec_env: str = "auto",
          eval_freq: int = 50_000, checkpoint_freq: int = 20_000, resume: bool = False,
          progress_bar: bool = True, tensorboard: bool = True,
          hyperparams: dict[str, Any] | None = None, mu_jump_prob: float = 0.25,
          surface_alpha: float = 0.5, per_step_reward: bool = True,
          action_mode: str | None = None, action_rate_penalty: float | None = None,
          eval_scenarios: Sequence[str] | None = None, trust_pickle: bool = False,
          torch_threads: int | None = 1, verbose: int = 1) -> TrainResult:
    """Train ``algo`` on ``env_id`` for ``timesteps`` env steps, writing into ``out_dir``.

    Args:
        algo: "ppo", "sac", "td3" (continuous actions) or "dqn" (discrete valve).
        env_id: a registered id, ``tire_env/ABS-v0`` or ``tire_env/Traction-v0``.
        timesteps: total env steps (a resumed run continues up to this total).
        out_dir: output directory (layout in the module docstring).
        seed: seeds torch, numpy, the envs (env i gets seed + i) and the evaluation.
        env_kwargs: ``gym.make`` keywords, merged over :func:`default_env_kwargs`
            (randomised surface/load, a speed range, estimated observations).
        n_envs: parallel training envs.
        vec_env: "dummy" (in process), "subproc" (one process per env), "auto"
            (in process; measured as fast on 2 cores) — each over ``n_envs`` single envs
            with the training wrappers — or "native": the ``n_envs`` envs in one native
            batched env (:meth:`TrainEnv.native`; the same training problem, env for
            env; the env steps cost a fraction, so the PPO update dominates).
        eval_freq: env steps between held-out evaluations (0: only at the end).
        checkpoint_freq: env steps between checkpoints (0: only at the end).
        resume: continue from the latest complete checkpoint in ``out_dir`` (its network
            and optimizer tensors, step counter and replay buffer; the algo, env settings,
            hyper-parameters and seed must match) or start afresh when there is none;
            without it an ``out_dir`` that already holds checkpoints is refused. The
            checkpoint zip is read as data (:func:`restore_training_state`).
        progress_bar: show a tqdm/rich progress bar.
        tensorboard: write TensorBoard logs to ``out_dir/tb``.
        hyperparams: algorithm keywords merged over :func:`default_hyperparams`.
        mu_jump_prob: probability of a random μ-jump road per training episode (ABS).
        surface_alpha: surface draw probabilities ∝ μ_peak^alpha (:func:`surface_weights`;
            0: equal episodes per surface, 1: equal env steps).
        per_step_reward: scale rewards by T*/Δt (:class:`PerStepReward`).
        action_mode: "log" (the action sets the command on a log scale: the env option
            ``action_scale="log"``), "direct" (the env's linear action) or "slip" (the
            action sets the target of a slip loop, :mod:`agents.slip_action`; single
            envs only); None: log for the continuous algos, direct for DQN.
        action_rate_penalty: weight of the (a_t − a_{t−1})² penalty on the agent's action
            (:class:`ActionRatePenalty`; 0: none). None: 0.05 for the continuous algos on
            the torque — it stops the bang-bang chattering PPO otherwise learns (held-out
            mean 0.952 vs 0.935 at 300 k steps) — and 0 for DQN and the slip mode (the
            loop smooths the torque). The slip mode also starts PPO's action noise at
            :data:`SLIP_LOG_STD_INIT` unless ``hyperparams`` sets ``policy_kwargs``.
        eval_scenarios: labels of the held-out scenarios to evaluate on (None: all of
            :data:`EVAL_SCENARIOS` for the env id).
        trust_pickle: allow resuming an off-policy run (SAC, TD3, DQN) whose checkpoint
            holds a replay buffer: SB3 writes it as a pickle, and unpickling a file runs
            any code its author put in it. Only for checkpoints you made yourself.
        torch_threads: torch intra-op threads (None: torch's default).
        verbose: 1 prints evaluations and a summary, 0 is silent.

    Returns:
        A :class:`TrainResult`.

    Raises:
        ValueError: a bad argument, or a checkpoint to resume from that was made with a
            different algo, env, seed or env keywords.
    """
    algo = check_algo(algo)
    env_id = check_env_id(env_id)
    timesteps = _check_int("timesteps", timesteps, 1)
    seed = _check_int("seed", seed, 0)
    n_envs = _check_int("n_envs", n_envs, 1)
    eval_freq = _check_int("eval_freq", eval_freq, 0)
    checkpoint_freq = _check_int("checkpoint_freq", checkpoint_freq, 0)
    if vec_env not in VEC_ENVS:
        raise ValueError(f"vec_env {vec_env!r} is not valid; choose one of {list(VEC_ENVS)}")
    if env_kwargs is not None and not isinstance(env_kwargs, dict):
        raise ValueError(f"env_kwargs must be a dict, got {type(env_kwargs).__name__}")
    kw = {**default_env_kwargs(env_id, algo), **(env_kwargs or {})}
    want_action = "discrete" if algo in DISCRETE_ALGOS else "continuous"
    if kw["action_type"] != want_action:
        raise ValueError(f"algo {algo!r} needs action_type={want_action!r}, got "
                         f"{kw['action_type']!r}")
    hp = {**default_hyperparams(algo, n_envs, native=vec_env == "native"),
          **(hyperparams or {})}
    scenarios = select_scenarios(env_id, eval_scenarios)
    from agents._paths import check_output

    out = check_output("out_dir", out_dir, "dir")

    t_start = time.perf_counter()
    # build one env up front: bad env keywords fail here, before any process is started
    probe = gym.make(env_id, **kw)
    probe.close()

    ckpt = None
    if resume:
        ckpt = latest_checkpoint(out)
    elif list_checkpoints(out):
        raise ValueError(f"{str(out)!r} already holds checkpoints; pass resume=True "
                         f"(--resume) to continue that run or choose another output directory")
    if not 0.0 <= mu_jump_prob <= 1.0:
        raise ValueError(f"mu_jump_prob must be in [0, 1], got {mu_jump_prob!r}")
    if action_mode is None:
        action_mode = "direct" if algo in DISCRETE_ALGOS else "log"
    if action_mode not in ACTION_MODES:
        raise ValueError(f"action_mode {action_mode!r} is not valid; choose one of "
                         f"{list(ACTION_MODES)}")
    if action_mode in ("log", "slip") and algo in DISCRETE_ALGOS:
        raise ValueError(f"algo {algo!r} acts on the discrete valve; action_mode must be "
                         f"'direct'")
    if action_mode == "slip" and vec_env == "native":
        raise ValueError("action_mode='slip' runs a slip loop beside each env; train it on "
                         "single envs (vec_env 'auto', 'dummy' or 'subproc'), not 'native'")
    if action_rate_penalty is None:
        action_rate_penalty = 0.0 if algo in DISCRETE_ALGOS or action_mode == "slip" else 0.05
    if isinstance(action_rate_penalty, bool) or not isinstance(action_rate_penalty, int | float) \
            or not 0.0 <= action_rate_penalty < math.inf:
        raise ValueError(f"action_rate_penalty must be a number >= 0, got "
                         f"{action_rate_penalty!r}")
    if action_mode == "slip" and "policy_kwargs" not in (hyperparams or {}) \
            and "policy_kwargs" in hp:
        hp["policy_kwargs"] = {**hp["policy_kwargs"], "log_std_init": SLIP_LOG_STD_INIT}
    spec = TrainEnv(env_id, kw, float(mu_jump_prob), float(surface_alpha),
                    bool(per_step_reward), action_mode, float(action_rate_penalty))
    run = _Run(algo, spec, out, seed, hp, scenarios, verbose,
               vectorization={"vec_env": vec_env, "n_envs": n_envs})
    if ckpt is not None:
        ident = run.identity()
        for key, value in ident.items():
            if ckpt.state.get(key) != value:
                raise ValueError(f"cannot resume: the checkpoint {ckpt.model.name!r} in "
                                 f"{str(out)!r} was made with {key}={ckpt.state.get(key)!r}, "
                                 f"this run asks for {key}={value!r}")
        recorded_hp = ckpt.state.get("hyperparams")
        if recorded_hp is not None and recorded_hp != _plain(hp):
            raise ValueError(f"cannot resume: the checkpoint {ckpt.model.name!r} in "
                             f"{str(out)!r} was made with hyper-parameters {recorded_hp!r}, "
                             f"this run asks for {_plain(hp)!r}")
        if ckpt.replay is not None and not trust_pickle:
            raise ValueError(f"checkpoint {str(ckpt.model)!r} comes with a replay buffer "
                             f"{ckpt.replay.name!r}, which is a pickle and can run code when "
                             f"loaded; pass trust_pickle=True (--trust-pickle) only for a run "
                             f"you made yourself")
        run.best_efficiency = ckpt.state.get("best_efficiency")
        try:  # a best model saved after that checkpoint (then the run was killed) counts
            best_meta = read_json_file(out / "best_model.json", "policy metadata")
            best_on_disk = float(best_meta["mean_efficiency"])
            if run.best_efficiency is None or best_on_disk > run.best_efficiency:
                run.best_efficiency = best_on_disk
        except (OSError, ValueError, KeyError, TypeError):
            pass
        run.last_eval = ckpt.state.get("last_eval")
        run.elapsed_before = float(ckpt.state.get("wall_time", 0.0))
        run.eval_time = float(ckpt.state.get("eval_time", 0.0))
        for stale in (out / "checkpoints").glob(".*.tmp"):  # left by a killed write
            stale.unlink()
    out.mkdir(parents=True, exist_ok=True)

    import torch
    from stable_baselines3.common.callbacks import CallbackList
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    if torch_threads is not None:
        torch.set_num_threads(torch_threads)
    set_random_seed(seed)
    # "auto" is in-process: on the 2-core reference machine PPO ran at 1.66 k steps/s with
    # DummyVecEnv(8) against 1.56 k with SubprocVecEnv(8) and 1.07 k with one env — the
    # update and the inference are serial, and the pipes cost what the second core gives.
    if vec_env == "native":
        venv = spec.native(n_envs)
    elif vec_env == "subproc":
        venv = SubprocVecEnv([spec] * n_envs)
    else:
        venv = DummyVecEnv([spec] * n_envs)
    tb = str(out / "tb") if tensorboard else None
    try:
        if ckpt is not None:
            # a fresh model of this run's settings, then the checkpoint's tensors (read
            # as data: nothing in the zip is unpickled)
            model = _build_model(algo, venv, hp, seed, tb)
            mf = restore_training_state(model, ckpt.model)
            if mf.data["num_timesteps"] != ckpt.steps:
                raise ValueError(f"checkpoint {str(ckpt.model)!r} holds a model of "
                                 f"{mf.data['num_timesteps']} steps but its JSON says "
                                 f"num_timesteps={ckpt.steps}")
            if ckpt.replay is not None:  # trust_pickle was checked before any work
                model.load_replay_buffer(ckpt.replay)
            model.set_random_seed(seed + ckpt.steps)
            if verbose:
                print(f"resuming {algo} on {env_id} from {ckpt.model} "
                      f"({ckpt.steps} steps)", flush=True)
        else:
            model = _build_model(algo, venv, hp, seed, tb)
        AtomicCheckpoint, ScenarioEval, EpisodeMetrics = _sb3_callbacks()
        ck_cb = AtomicCheckpoint(run, checkpoint_freq or timesteps + 1)
        ev_cb = ScenarioEval(run, eval_freq or timesteps + 1)
        ep_cb = EpisodeMetrics(run)
        remaining = timesteps - model.num_timesteps
        if remaining > 0:
            model.learn(remaining, callback=CallbackList([ck_cb, ev_cb, ep_cb]),
                        reset_num_timesteps=ckpt is None, progress_bar=progress_bar,
                        tb_log_name=algo)
        else:
            ck_cb.init_callback(model)
            ev_cb.init_callback(model)
        results = run.evaluate(model, progress=verbose > 0 and progress_bar)
        mean = mean_efficiency(results)
        if run.last_eval is None or run.last_eval.get("num_timesteps") != model.num_timesteps:
            run.last_eval = run.log_eval(int(model.num_timesteps), results, mean, final=True)
        if run.best_efficiency is None or mean > run.best_efficiency:
            run.best_efficiency = mean
            run.save(model, out / "best_model.zip", eval_results=results,
                     mean_efficiency=mean)
        model_path = run.save(model, out / "model.zip", eval_results=results,
                              mean_efficiency=mean)
        best = out / "best_model.zip"
        result = TrainResult(model_path=model_path,
                             best_model_path=best if best.is_file() else None,
                             wall_time=time.perf_counter() - t_start,
                             num_timesteps=int(model.num_timesteps),
                             resumed_from=ckpt.steps if ckpt is not None else None,
                             eval=results, mean_efficiency=mean,
                             best_efficiency=run.best_efficiency)
    finally:
        venv.close()
        run.close()
    if verbose:
        print(f"trained {algo} on {env_id}: {result.num_timesteps} steps in "
              f"{result.wall_time:.1f} s; held-out mean efficiency {mean:.3f} "
              f"(best {result.best_efficiency:.3f}); wrote {model_path}", flush=True)
    return result


def format_eval(results: dict[str, dict[str, float]], *others: tuple[str, dict[str, dict[str,
                float]]], name: str = "policy") -> str:
    """A Markdown table of efficiency and stopping distance per scenario, with columns for
    other result sets ``(name, results)`` beside it."""
    cols = [(name, results), *others]
    head = "| scenario | " + " | ".join(f"{n} eff | {n} d [m]" for n, _ in cols) + " |"
    rule = "|---|" + "---|---|" * len(cols)
    rows = [head, rule]
    unfinished = False
    for label in results:
        cells = []
        for _, res in cols:
            m = res.get(label, {})
            eff = m.get("efficiency", math.nan)
            d = m.get("stopping_distance", m.get("launch_time", math.nan))
            # run_scenarios scores an episode the time limit cut with efficiency 0
            done = bool(m) and m.get("finished", not m.get("truncated", False)) \
                and eff != 0.0
            unfinished |= not done
            d_cell = f"{d:.1f}" if done and isinstance(d, int | float) and math.isfinite(d) \
                and d >= 0 else "not ended"
            e_cell = f"{eff:.3f}" if isinstance(eff, int | float) and math.isfinite(eff) else "–"
            cells.append(f"{e_cell} | {d_cell}")
        rows.append(f"| {label} | " + " | ".join(cells) + " |")
    rows.append("| mean | " + " | ".join(f"{mean_efficiency(r):.3f} | " for _, r in cols) + " |")
    if unfinished:
        rows.append("\nnot ended: the time limit cut the episode before the stop (or the "
                    "launch) ended; it scores efficiency 0")
    return "\n".join(rows)
