"""stable-baselines3 on the native batched env: an SB3 ``VecEnv`` over
:class:`tire_env.envs.vector.WheelVectorEnv`.

    from agents.sb3_vec import make_sb3_vec_env
    venv = make_sb3_vec_env("tire_env/ABS-v0", num_envs=256, seed=0, randomize=True)
    model = PPO("MlpPolicy", venv, seed=0).learn(100_000)

One process steps all N envs as arrays (no subprocesses, no per-env Python objects).
SB3's conventions hold: ``step_wait`` returns ``dones = terminated | truncated``; a done
env is reset in the same call, its last observation is in
``infos[i]["terminal_observation"]`` and ``infos[i]["TimeLimit.truncated"]`` says a time
limit ended it (so PPO bootstraps the value), ``infos[i]["episode_metrics"]`` holds the
single env's episode metrics when it terminated. ``seed(s)`` (SB3 calls it from the
model's ``seed=``) makes the next reset give env i the seed s + i, as SB3's
``DummyVecEnv`` would; each env then draws its episodes from its own generator exactly as
a single env does.

The training transforms that the single-env pipeline applies as wrappers
(:func:`agents.rl.make_env`) are built in, each with the same draws and arithmetic per
env, so env i here gives what ``DummyVecEnv`` env i over :func:`~agents.rl.make_env` gives
(``tests/test_rl.py`` compares them step by step):

* ``scenario_randomization``: each ABS episode's road drawn by
  :func:`agents.rl.draw_road` from env i's own generator, seeded by
  :func:`agents.rl.scenario_rng` at each seeded reset
  (:class:`agents.rl.ScenarioRandomization`: surfaces ∝ μ_peak^``surface_alpha``, a
  μ-jump with probability ``mu_jump_prob``);
* ``per_step_reward``: rewards scaled by T*/Δt of the env's episode
  (:class:`agents.rl.PerStepReward`);
* ``action_mode="log"``: the agent's action mapped by :func:`agents.rl.log_actions`
  (the single env's ``action_scale="log"``: the same function);
* ``action_rate_penalty``: minus coef·(a_t − a_{t−1})² of the agent's own action, not on
  an episode's first step (:class:`agents.rl.ActionRatePenalty`).

Not built in: :class:`agents.rl.StepErrorGuard` (an exception inside the batched step
cannot be pinned on one env; it ends the run).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecMonitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn

from agents.rl import ACTION_MODES, JUMP_AT, draw_road, log_actions, scenario_rng, surface_weights
from tire_env.envs.vector import WheelVectorEnv, make_vector_env

__all__ = ["NativeVecEnv", "make_sb3_vec_env"]


class NativeVecEnv(VecEnv):
    """SB3 ``VecEnv`` interface to a :class:`~tire_env.envs.vector.WheelVectorEnv`.

    Args:
        venv: the native vector env (any autoreset mode: this adapter resets done envs
            itself, so it is switched to ``"Disabled"``).
        per_step_reward: scale each reward by T*/Δt of its episode.
        scenario_randomization: draw each episode's road as
            :class:`agents.rl.ScenarioRandomization` does.
        surface_alpha: surface draw probabilities ∝ μ_peak^alpha.
        mu_jump_prob: probability of a μ-jump road per randomised episode.
        mu_jump_at: range of the jump distance [m].
        action_mode: "log" (:func:`agents.rl.log_actions`) or "direct".
        action_rate_penalty: weight of the (a_t − a_{t−1})² penalty (0: none).
    """

    def __init__(self, venv: WheelVectorEnv, *, per_step_reward: bool = False,
                 scenario_randomization: bool = False, surface_alpha: float = 0.5,
                 mu_jump_prob: float = 0.25, mu_jump_at: tuple[float, float] = JUMP_AT,
                 action_mode: str = "direct", action_rate_penalty: float = 0.0) -> None:
        from gymnasium.vector import AutoresetMode

        if not isinstance(venv, WheelVectorEnv):
            raise ValueError(f"venv must be a tire_env WheelVectorEnv, got {type(venv).__name__}")
        for name, flag in (("per_step_reward", per_step_reward),
                           ("scenario_randomization", scenario_randomization)):
            if not isinstance(flag, bool):
                raise ValueError(f"{name} must be True or False, got {flag!r}")
        if isinstance(mu_jump_prob, bool) or not isinstance(mu_jump_prob, int | float) or not (
                0.0 <= mu_jump_prob <= 1.0):
            raise ValueError(f"mu_jump_prob must be in [0, 1], got {mu_jump_prob!r}")
        lo, hi = (float(x) for x in mu_jump_at)
        if not 0.0 < lo <= hi:
            raise ValueError(f"mu_jump_at must be a (low, high) range of distances > 0, got "
                             f"{mu_jump_at!r}")
        if action_mode not in ACTION_MODES:
            raise ValueError(f"action_mode {action_mode!r} is not valid; choose one of "
                             f"{list(ACTION_MODES)}")
        if action_mode == "slip":
            raise ValueError("action_mode='slip' runs a slip loop beside each single env "
                             "(agents.slip_action); the native batched env takes 'log' or "
                             "'direct'")
        if action_mode == "log" and venv.action_type != "continuous":
            raise ValueError("the log action mode needs action_type='continuous'")
        if action_mode == "log" and venv.action_scale == "log":
            raise ValueError("action_mode='log' maps the actions itself; the env must have "
                             "action_scale='linear'")
        if isinstance(action_rate_penalty, bool) or not isinstance(
                action_rate_penalty, int | float) or not 0.0 <= action_rate_penalty < np.inf:
            raise ValueError(f"action_rate_penalty must be a number >= 0, got "
                             f"{action_rate_penalty!r}")
        self.venv = venv
        venv.autoreset_mode = AutoresetMode.DISABLED
        venv.metadata = {**venv.metadata, "autoreset_mode": AutoresetMode.DISABLED}
        n = venv.num_envs
        self.per_step_reward = per_step_reward
        self.scenario_randomization = scenario_randomization
        self.mu_jump_prob = float(mu_jump_prob)
        self.mu_jump_at = (lo, hi)
        self.weights = surface_weights(surface_alpha, venv.vehicle) if scenario_randomization \
            else None
        self.action_mode = action_mode
        self.action_rate_penalty = float(action_rate_penalty)
        self._road_rngs = [np.random.default_rng() for _ in range(n)]
        self._prev = np.zeros((n, 1))  # the agent's last action (clipped), for the penalty
        self._has_prev = np.zeros(n, dtype=bool)
        self._actions: np.ndarray | None = None
        super().__init__(n, venv.single_observation_space, venv.single_action_space)

    # ---- roads, drawn as ScenarioRandomization draws them ------------------------------------
    def _road_options(self, indices: Sequence[int], given: Sequence[dict[str, Any]] | None = None
                      ) -> list[dict[str, Any] | None]:
        out: list[dict[str, Any] | None] = []
        for j, i in enumerate(indices):
            opts = dict(given[j]) if given is not None and given[j] else {}
            if self.scenario_randomization and "road" not in opts and "surface" not in opts:
                opts.update(draw_road(self._road_rngs[i], self.weights, self.mu_jump_prob,
                                      self.mu_jump_at))
            out.append(opts or None)
        return out

    # ---- VecEnv API -------------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        n = self.num_envs
        seeds = list(self._seeds)
        for i, s in enumerate(seeds):
            if s is not None:
                self._road_rngs[i] = scenario_rng(s)
        # explicit reset options win over a drawn road, as in ScenarioRandomization
        opts = self._road_options(range(n), self._options)
        obs, _ = self.venv.reset(seed=seeds if any(s is not None for s in seeds) else None,
                                 options=opts if any(opts) else None)
        self._has_prev[:] = False
        self.reset_infos = [{} for _ in range(n)]
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_async() must be called before step_wait()")
        venv = self.venv
        actions = self._actions
        self._actions = None
        agent = np.clip(actions.astype(np.float64).reshape(self.num_envs, -1), -1.0, 1.0)
        if venv.action_type == "continuous":
            actions = actions.reshape(self.num_envs, -1)
            if self.action_mode == "log":
                actions = log_actions(actions)
        scale = venv.ideal_time / venv.control_dt if self.per_step_reward else None
        obs, reward, terminated, truncated, info = venv.step(actions)
        if scale is not None:
            reward = reward * scale
        if self.action_rate_penalty > 0:
            penalty = self.action_rate_penalty * np.sum((agent - self._prev) ** 2, axis=1)
            reward = np.where(self._has_prev, reward - penalty, reward)
            self._prev = agent
            self._has_prev[:] = True
        dones = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if dones.any():
            idx = np.flatnonzero(dones)
            metrics = info.get("episode_metrics")
            for i in idx.tolist():
                d = infos[i]
                d["terminal_observation"] = obs[i].copy()
                d["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                if metrics is not None and terminated[i]:
                    d["episode_metrics"] = {k: float(v[i]) for k, v in metrics.items()
                                            if not k.startswith("_")}
            self._has_prev[idx] = False
            opts = self._road_options(idx.tolist()) if self.scenario_randomization else None
            obs = venv.reset_envs(idx, opts)
        return obs, reward.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def _indices(self, indices: VecEnvIndices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int | np.integer):
            return [int(indices)]
        return [int(i) for i in indices]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        idx = self._indices(indices)
        value = getattr(self.venv, attr_name)
        if isinstance(value, np.ndarray) and value.shape[:1] == (self.num_envs,):
            return [value[i] for i in idx]
        return [value for _ in idx]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        if indices is not None and len(self._indices(indices)) != self.num_envs:
            raise ValueError("set_attr on a subset of the batched env is not supported")
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        idx = self._indices(indices)
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result for _ in idx]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None for _ in range(self.num_envs)]


def make_sb3_vec_env(env_id: str, num_envs: int, seed: int | None = 0, *,
                     per_step_reward: bool = False, scenario_randomization: bool = False,
                     surface_alpha: float = 0.5, mu_jump_prob: float = 0.25,
                     action_mode: str = "direct", action_rate_penalty: float = 0.0,
                     monitor: bool = True, **env_kwargs: Any) -> VecEnv:
    """An SB3 ``VecEnv`` of ``num_envs`` native batched envs of ``env_id``.

    Args:
        env_id: ``"tire_env/ABS-v0"`` or ``"tire_env/Traction-v0"``.
        num_envs: number of envs N.
        seed: env i's first episode is seeded with seed + i (None: random).
        per_step_reward: scale rewards by T*/Δt (as :class:`agents.rl.PerStepReward`).
        scenario_randomization: draw each episode's road (as
            :class:`agents.rl.ScenarioRandomization`, with ``surface_alpha`` and
            ``mu_jump_prob``).
        surface_alpha: surface draw probabilities ∝ μ_peak^alpha.
        mu_jump_prob: μ-jump road probability per randomised episode.
        action_mode: "log" (as the env option ``action_scale="log"``) or "direct".
        action_rate_penalty: as :class:`agents.rl.ActionRatePenalty` (0: none).
        monitor: wrap in SB3's ``VecMonitor`` (episode returns and lengths in
            ``infos[i]["episode"]``, what ``Monitor`` gives a single env).
        **env_kwargs: the env's keywords (``gym.make`` keywords of the single env).

    Returns:
        The VecEnv (a ``VecMonitor`` around :class:`NativeVecEnv` by default).
    """
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int | np.integer)
                             or seed < 0):
        raise ValueError(f"seed must be None or an integer >= 0, got {seed!r}")
    venv = make_vector_env(env_id, num_envs, **env_kwargs)
    vec = NativeVecEnv(venv, per_step_reward=per_step_reward,
                       scenario_randomization=scenario_randomization,
                       surface_alpha=surface_alpha, mu_jump_prob=mu_jump_prob,
                       action_mode=action_mode, action_rate_penalty=action_rate_penalty)
    if seed is not None:
        vec.seed(int(seed))
    return VecMonitor(vec) if monitor else vec
