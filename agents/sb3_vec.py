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

Training options that the single-env pipeline applies as wrappers
(:mod:`agents.rl`) are built in, with the same draws per env:

* ``per_step_reward``: rewards scaled by T*/Δt of the env's episode
  (:class:`agents.rl.PerStepReward`);
* ``mu_jump_prob``: probability that an ABS episode's road is a μ-jump between two
  distinct randomisation surfaces at a distance drawn from ``mu_jump_at``
  (:class:`agents.rl.MuJumpRandomization`, env i's draws seeded by [seed + i, 0x6A75]).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecMonitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn

from tire_env.envs.options import RANDOM_SURFACES
from tire_env.envs.vector import WheelVectorEnv, make_vector_env
from tire_env.surfaces import Road

__all__ = ["NativeVecEnv", "make_sb3_vec_env"]

_MU_JUMP_SALT = 0x6A75  # agents.rl.MuJumpRandomization's


class NativeVecEnv(VecEnv):
    """SB3 ``VecEnv`` interface to a :class:`~tire_env.envs.vector.WheelVectorEnv`.

    Args:
        venv: the native vector env (any autoreset mode: this adapter resets done envs
            itself, so it is switched to ``"Disabled"``).
        per_step_reward: scale each reward by T*/Δt of its episode.
        mu_jump_prob: probability of a μ-jump road per ABS episode (0: the env's own road).
        mu_jump_at: range of the jump distance [m].
    """

    def __init__(self, venv: WheelVectorEnv, *, per_step_reward: bool = False,
                 mu_jump_prob: float = 0.0, mu_jump_at: tuple[float, float] = (5.0, 60.0)
                 ) -> None:
        from gymnasium.vector import AutoresetMode

        if not isinstance(venv, WheelVectorEnv):
            raise ValueError(f"venv must be a tire_env WheelVectorEnv, got {type(venv).__name__}")
        if not isinstance(per_step_reward, bool):
            raise ValueError(f"per_step_reward must be True or False, got {per_step_reward!r}")
        if isinstance(mu_jump_prob, bool) or not isinstance(mu_jump_prob, int | float) or not (
                0.0 <= mu_jump_prob <= 1.0):
            raise ValueError(f"mu_jump_prob must be in [0, 1], got {mu_jump_prob!r}")
        if mu_jump_prob > 0 and venv.task != "abs":
            raise ValueError("mu_jump_prob applies to tire_env/ABS-v0 only")
        lo, hi = (float(x) for x in mu_jump_at)
        if not 0.0 < lo <= hi:
            raise ValueError(f"mu_jump_at must be a (low, high) range of distances > 0, got "
                             f"{mu_jump_at!r}")
        self.venv = venv
        venv.autoreset_mode = AutoresetMode.DISABLED
        venv.metadata = {**venv.metadata, "autoreset_mode": AutoresetMode.DISABLED}
        self.per_step_reward = per_step_reward
        self.mu_jump_prob = float(mu_jump_prob)
        self.mu_jump_at = (lo, hi)
        self._jump_rngs = [np.random.default_rng() for _ in range(venv.num_envs)]
        self._actions: np.ndarray | None = None
        super().__init__(venv.num_envs, venv.single_observation_space,
                         venv.single_action_space)

    # ---- μ-jump roads, drawn as MuJumpRandomization draws them -------------------------------
    def _jump_options(self, indices: Sequence[int], given: Sequence[dict[str, Any]] | None = None
                      ) -> list[dict[str, Any] | None]:
        out: list[dict[str, Any] | None] = []
        for j, i in enumerate(indices):
            rng = self._jump_rngs[i]
            explicit = given is not None and ("road" in given[j] or "surface" in given[j])
            if self.mu_jump_prob > 0 and not explicit and rng.random() < self.mu_jump_prob:
                a, b = rng.choice(len(RANDOM_SURFACES), size=2, replace=False)
                at = float(rng.uniform(*self.mu_jump_at))
                out.append({"road": Road.mu_jump(RANDOM_SURFACES[a], RANDOM_SURFACES[b], at)})
            else:
                out.append(None)
        return out

    # ---- VecEnv API -------------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        n = self.num_envs
        seeds = list(self._seeds)
        if any(s is not None for s in seeds):
            for i, s in enumerate(seeds):
                if s is not None:
                    self._jump_rngs[i] = np.random.default_rng([int(s), _MU_JUMP_SALT])
        jump = self._jump_options(range(n), self._options) if self.mu_jump_prob > 0 \
            else [None] * n
        # explicit reset options win over a μ-jump road, as in MuJumpRandomization
        merged = [dict(o) if o else j for o, j in zip(self._options, jump, strict=True)]
        obs, _ = self.venv.reset(seed=seeds if any(s is not None for s in seeds) else None,
                                 options=merged if any(m for m in merged) else None)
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
        if venv.action_type == "continuous":
            actions = actions.reshape(self.num_envs, -1)
        scale = venv.ideal_time / venv.control_dt if self.per_step_reward else None
        obs, reward, terminated, truncated, info = venv.step(actions)
        if scale is not None:
            reward = reward * scale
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
            opts = self._jump_options(idx.tolist()) if self.mu_jump_prob > 0 else None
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
                     per_step_reward: bool = False, mu_jump_prob: float = 0.0,
                     monitor: bool = True, **env_kwargs: Any) -> VecEnv:
    """An SB3 ``VecEnv`` of ``num_envs`` native batched envs of ``env_id``.

    Args:
        env_id: ``"tire_env/ABS-v0"`` or ``"tire_env/Traction-v0"``.
        num_envs: number of envs N.
        seed: env i's first episode is seeded with seed + i (None: random).
        per_step_reward: scale rewards by T*/Δt (as :class:`agents.rl.PerStepReward`).
        mu_jump_prob: μ-jump road probability per ABS episode (as
            :class:`agents.rl.MuJumpRandomization`).
        monitor: wrap in SB3's ``VecMonitor`` (episode returns and lengths in
            ``infos[i]["episode"]``, what ``Monitor`` gives a single env).
        **env_kwargs: the env's keywords (``gym.make`` keywords of the single env).

    Returns:
        The VecEnv (a ``VecMonitor`` around :class:`NativeVecEnv` by default).
    """
    venv = make_vector_env(env_id, num_envs, **env_kwargs)
    vec = NativeVecEnv(venv, per_step_reward=per_step_reward, mu_jump_prob=mu_jump_prob)
    if seed is not None:
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise ValueError(f"seed must be None or an integer >= 0, got {seed!r}")
        vec.seed(int(seed))
    return VecMonitor(vec) if monitor else vec
