"""The training env of the RLlib route: the native vector env with the training transforms.

RLlib's env runners build their envs with
``gym.make_vec(ENV, num_envs=N, vectorization_mode="vector_entry_point", **env_config)``
(Ray's recommendation for an external Gymnasium env that has its own vector env). ``ENV``
is a module-prefixed id, ``"agents.ray_env:tire_env_train/ABS-v0"``: Gymnasium imports the
module before it looks the id up, so every env-runner process registers it on its own
(:data:`RLLIB_ENV_IDS`). The vector entry points are :class:`ABSTrainVectorEnv` and
:class:`TractionTrainVectorEnv`: the native batched envs of :mod:`tire_env.envs.vector`
(Gymnasium's vector API, next-step autoreset) with the transforms the SB3 route applies
as wrappers (:func:`agents.rl.make_env`), each with the same draws and arithmetic per env:

* ``scenario_randomization``: each episode's road drawn by :func:`agents.rl.draw_road`
  from env i's own generator, seeded by :func:`agents.rl.scenario_rng` at each seeded
  reset (:class:`agents.rl.ScenarioRandomization`; explicit ``surface``/``road`` reset
  options win), also at the autoresets;
* ``per_step_reward``: rewards scaled by T*/Δt of the env's episode
  (:class:`agents.rl.PerStepReward`);
* ``action_rate_penalty``: minus coef·(a_t − a_{t−1})² of the agent's own (clipped)
  action, not on an episode's first step (:class:`agents.rl.ActionRatePenalty`);
* the log action scale is the env's own option ``action_scale="log"`` (as
  :func:`agents.rl.make_env` sets it).

So env i here follows env i of the SB3 native route (:mod:`agents.sb3_vec`) given the
same seeds; ``tests/test_ray.py`` steps them side by side.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

from agents.rl import JUMP_AT, draw_road, scenario_rng, surface_weights
from tire_env.envs.vector import ABSVectorEnv, TractionVectorEnv, WheelVectorEnv

__all__ = ["ABSTrainVectorEnv", "RLLIB_ENV_IDS", "TractionTrainVectorEnv", "register"]

TRAIN_IDS = {"tire_env/ABS-v0": "tire_env_train/ABS-v0",
             "tire_env/Traction-v0": "tire_env_train/Traction-v0"}
"""The training id of each tire-env id (registered by importing this module)."""
RLLIB_ENV_IDS = {k: f"{__name__}:{v}" for k, v in TRAIN_IDS.items()}
"""The module-prefixed ids handed to RLlib (``config.environment(env=...)``)."""


class _TrainingTransforms:
    """The training transforms over a :class:`WheelVectorEnv` subclass (module docstring).

    Args:
        num_envs: number of envs N.
        per_step_reward: scale each reward by T*/Δt of its episode.
        scenario_randomization: draw each episode's road (None: when ``randomize=True``,
            as :func:`agents.rl.make_env`).
        surface_alpha: surface draw probabilities ∝ μ_peak^alpha.
        mu_jump_prob: probability of a μ-jump road per randomised episode.
        action_rate_penalty: weight of the (a_t − a_{t−1})² penalty (0: none).
        **kwargs: the native vector env's keywords (the single env's, ``max_episode_steps``,
            ``autoreset_mode``).
    """

    def __init__(self, num_envs: int = 1, *, per_step_reward: bool = True,
                 scenario_randomization: bool | None = None, surface_alpha: float = 0.5,
                 mu_jump_prob: float = 0.25, action_rate_penalty: float = 0.0,
                 **kwargs: Any) -> None:
        if scenario_randomization is None:
            scenario_randomization = bool(kwargs.get("randomize", False))
        for name, flag in (("per_step_reward", per_step_reward),
                           ("scenario_randomization", scenario_randomization)):
            if not isinstance(flag, bool):
                raise ValueError(f"{name} must be True or False, got {flag!r}")
        if isinstance(mu_jump_prob, bool) or not isinstance(mu_jump_prob, int | float) or not (
                0.0 <= mu_jump_prob <= 1.0):
            raise ValueError(f"mu_jump_prob must be in [0, 1], got {mu_jump_prob!r}")
        if isinstance(action_rate_penalty, bool) or not isinstance(
                action_rate_penalty, int | float) or not 0.0 <= action_rate_penalty < np.inf:
            raise ValueError(f"action_rate_penalty must be a number >= 0, got "
                             f"{action_rate_penalty!r}")
        super().__init__(num_envs, **kwargs)  # type: ignore[call-arg]
        n = self.num_envs
        self.per_step_reward = per_step_reward
        self.scenario_randomization = scenario_randomization
        self.mu_jump_prob = float(mu_jump_prob)
        self.weights = surface_weights(surface_alpha, self.vehicle) \
            if scenario_randomization else None
        self.action_rate_penalty = float(action_rate_penalty)
        self._road_rngs = [np.random.default_rng() for _ in range(n)]
        self._prev = np.zeros((n, 1))
        self._has_prev = np.zeros(n, dtype=bool)

    def _reset(self, seed: Any, options: Any) -> tuple[np.ndarray, dict[str, Any]]:
        for i, s in enumerate(self._seed_list(seed)):  # type: ignore[attr-defined]
            if s is not None:
                self._road_rngs[i] = scenario_rng(s)
        return super()._reset(seed, options)  # type: ignore[misc]

    def _reset_envs(self, idx: np.ndarray, options: dict[str, Any] | None) -> None:
        """Every reset (the first, ``reset_envs`` and the autoresets) passes here: the
        road of each env is drawn from its own generator unless the options give one."""
        self._has_prev[idx] = False
        if not self.scenario_randomization or (
                options and ("road" in options or "surface" in options)):
            super()._reset_envs(idx, options)  # type: ignore[misc]
            return
        for i in np.asarray(idx).reshape(-1).tolist():
            opts = dict(options or {})
            opts.update(draw_road(self._road_rngs[i], self.weights, self.mu_jump_prob, JUMP_AT))
            super()._reset_envs(np.array([i]), opts)  # type: ignore[misc]

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                          dict[str, Any]]:
        n = self.num_envs
        resetting = self._autoreset.copy() \
            if self.autoreset_mode == AutoresetMode.NEXT_STEP else np.zeros(n, dtype=bool)
        scale = self.ideal_time / self.control_dt if self.per_step_reward else None
        agent = None
        if self.action_rate_penalty > 0:
            agent = np.clip(np.asarray(actions, dtype=np.float64).reshape(n, -1), -1.0, 1.0)
        obs, reward, terminated, truncated, info = super().step(actions)  # type: ignore[misc]
        if scale is not None:
            reward = reward * scale
        if agent is not None:
            live = ~resetting
            penalty = self.action_rate_penalty * np.sum((agent - self._prev) ** 2, axis=1)
            reward = np.where(self._has_prev & live, reward - penalty, reward)
            self._prev = np.where(live[:, None], agent, self._prev)
            self._has_prev = live & ~(terminated | truncated)
        return obs, reward, terminated, truncated, info

    def close_extras(self, **kwargs: Any) -> None:
        if hasattr(self, "_tmpl"):  # not when a keyword was refused before it was built
            super().close_extras(**kwargs)  # type: ignore[misc]


class ABSTrainVectorEnv(_TrainingTransforms, ABSVectorEnv):
    """``tire_env/ABS-v0`` batched, with the training transforms (module docstring)."""


class TractionTrainVectorEnv(_TrainingTransforms, TractionVectorEnv):
    """``tire_env/Traction-v0`` batched, with the training transforms (module docstring)."""


def _no_single_env(**kwargs: Any) -> gym.Env:
    raise ValueError("the tire_env_train ids are vector envs only; use gym.make_vec(..., "
                     "vectorization_mode='vector_entry_point')")


def register() -> None:
    """Register the training ids (idempotent; importing this module calls it)."""
    import tire_env

    for env_id, train_id in TRAIN_IDS.items():
        if train_id in gym.registry:
            continue
        cls = ABSTrainVectorEnv if env_id.startswith("tire_env/ABS") else TractionTrainVectorEnv
        gym.register(id=train_id, entry_point=_no_single_env,
                     max_episode_steps=tire_env.REGISTERED_STEPS[env_id],
                     vector_entry_point=f"{__name__}:{cls.__name__}")


def is_training_env(venv: Any) -> bool:
    """True for the vector envs of this module (for checks in the RLlib route)."""
    return isinstance(venv, _TrainingTransforms) and isinstance(venv, WheelVectorEnv)


register()
