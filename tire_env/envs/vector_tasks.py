"""The two tasks of the native vector env: :class:`ABSVectorEnv` (braking, the batch of
``tire_env/ABS-v0``) and :class:`TractionVectorEnv` (launching, ``tire_env/Traction-v0``),
over :class:`~tire_env.envs.vector.WheelVectorEnv`; :func:`make_vector_env` picks one by
id. Both are importable from :mod:`tire_env.envs.vector` too."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from tire_env.core import tasks as _tasks
from tire_env.envs.abs_env import ABSEnv, stop_time_limit
from tire_env.envs.traction_env import LAUNCH_TIME_LIMIT, TractionEnv, check_launch_speed
from tire_env.envs.vector import WheelVectorEnv
from tire_env.metrics import (
    SPEED_GRID,
    decel_limit,
    ideal_launch,
    ideal_stop,
    launch_limit_table,
)


class ABSVectorEnv(WheelVectorEnv):
    """N ``tire_env/ABS-v0`` envs as one vector env (module docstring; the single env's
    docstring for observation, action, reward and episode end)."""

    single_env_class = ABSEnv
    task = "abs"

    def _task_init(self) -> None:
        n = self.num_envs
        self.ideal_distance = np.ones(n)
        self.ideal_time = np.ones(n)
        self._acc = _tasks.abs_accumulator(n)  # the episodes' sums (core.tasks)

    def _commands(self, level: np.ndarray) -> tuple[Any, Any]:
        return level * self.vehicle.brake.max_torque, 0.0

    def _hold_levels(self) -> np.ndarray:
        return self.state.brake / self.vehicle.brake.max_torque  # ABSEnv._hold_level

    def _task_reset(self, idx: np.ndarray) -> None:
        lt = self._tmpl.load_transfer
        for i in idx.tolist():
            sc = self.scenarios[i]
            assert sc is not None
            self.ideal_distance[i], self.ideal_time[i] = ideal_stop(
                sc.initial_speed, sc.road, self.vehicle, sc.normal_load,
                mass=sc.mass or None, load_transfer=lt)
            self._time_limit[i] = stop_time_limit(self.ideal_distance[i], sc.initial_speed)
        _tasks.abs_reset(self._acc, idx)

    def _task_step(self, prev: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        s, o = self.state, self._out
        dt = self.control_dt
        v0, v = prev["speed"], s.v
        fz = self.normal_load
        tmpl = self._tmpl
        # decel_limit at the surface under the wheel before the step
        seg = self._roads.segment(prev["distance"])
        if tmpl.load_transfer or self.vehicle.drag_area > 0.0:
            a_max = np.array([decel_limit(
                sc.road.surface_at(float(x)), self.vehicle, float(v), float(f),
                mass=sc.mass or None, load_transfer=tmpl.load_transfer)
                for sc, x, v, f in zip(self.scenarios, prev["distance"], v0, fz, strict=True)])
        else:
            mu_prev, _ = self._roads.peak(seg, v0)
            a_max = mu_prev * fz / self.model.mass
        _, k_pk, _ = self._peak_now()
        n = self.num_envs
        if self.estimate:
            e = self._est()
            est = (e.valid_speed, e.speed, e.mu, e.normal_load)
        else:
            est = (np.zeros(n, dtype=bool), *(np.zeros(n) for _ in range(3)))
        reward = np.empty(n)
        _tasks.abs_rows(self._acc, v0, v, prev["distance"], s.x, o["slip"],
                        np.ascontiguousarray(a_max, dtype=np.float64), k_pk, self.time, dt,
                        self.initial_speed, self.ideal_time, self.ideal_distance,
                        tmpl.lock_penalty, tmpl.stop_speed, *est, o["mu"], o["fz"], reward)
        return reward, v <= tmpl.stop_speed

    def _episode_metrics(self, idx: np.ndarray) -> tuple[dict[str, Any], np.ndarray]:
        out = _tasks.abs_metrics(self._acc, self.state.x, self.state.v <= self._tmpl.stop_speed,
                                 self.time, self.ideal_distance, self.ideal_time,
                                 self.initial_speed)
        return _masked_metrics(out, idx, self.num_envs)


class TractionVectorEnv(WheelVectorEnv):
    """N ``tire_env/Traction-v0`` envs as one vector env (module docstring; the single
    env's docstring for the task)."""

    single_env_class = TractionEnv
    task = "traction"

    def _task_init(self) -> None:
        n = self.num_envs
        self.ideal_time = np.ones(n)
        self.ideal_distance = np.ones(n)
        self.launch_mass = np.full(n, float(self.vehicle.mass))
        # a_max on SPEED_GRID of each env's road segments (launch_limit_table)
        self._amax = np.zeros((n, 1, len(SPEED_GRID)))
        self._acc = np.zeros((n, _tasks.TRACTION_FIELDS))  # the episodes' sums (core.tasks)

    def _commands(self, level: np.ndarray) -> tuple[Any, Any]:
        return 0.0, level * self.vehicle.motor.max_torque

    def _task_reset(self, idx: np.ndarray) -> None:
        tmpl = self._tmpl
        for i in idx.tolist():
            sc = self.scenarios[i]
            assert sc is not None
            check_launch_speed(sc.initial_speed, tmpl.target_speed)
            self._time_limit[i] = LAUNCH_TIME_LIMIT
            mass = getattr(sc, "mass", 0.0) or None  # a payload carried changes it
            self.launch_mass[i] = self.vehicle.mass if mass is None else mass
            t_star, d_star = ideal_launch(sc.initial_speed, tmpl.target_speed, sc.road,
                                          self.vehicle, sc.normal_load, None, mass)
            segs = sc.road.segments
            if len(segs) > self._amax.shape[1]:
                self._amax = np.pad(self._amax, ((0, 0), (0, len(segs) - self._amax.shape[1]),
                                                 (0, 0)))
            for k, (_, surf) in enumerate(segs):
                self._amax[i, k] = launch_limit_table(surf, self.vehicle,
                                                      float(sc.normal_load), None, mass)
            self.ideal_time[i] = max(t_star, self.control_dt)
            self.ideal_distance[i] = d_star
        self._acc[idx] = 0.0

    def _task_step(self, prev: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        s, o = self.state, self._out
        dt = self.control_dt
        v0, v = prev["speed"], s.v
        tmpl = self._tmpl
        seg = self._roads.segment(prev["distance"])
        _, k_pk = self._roads.peak(seg, v0)
        tab = self._amax[np.arange(self.num_envs), seg]
        grid = SPEED_GRID
        u = np.minimum(np.maximum(v0, 0.0), grid[-1])  # np.interp of the table at v0
        j = np.minimum(np.searchsorted(grid, u, side="right") - 1, len(grid) - 2)
        rows = np.arange(self.num_envs)
        y0, y1 = tab[rows, j], tab[rows, j + 1]
        a_max = np.where(u >= grid[-1], tab[:, -1],
                         (y1 - y0) / (grid[j + 1] - grid[j]) * (u - grid[j]) + y0)
        reward = np.empty(self.num_envs)
        _tasks.traction_rows(self._acc, v0, v, prev["distance"], s.x, o["slip"],
                             np.ascontiguousarray(a_max), np.ascontiguousarray(k_pk), dt,
                             self.ideal_time, tmpl.spin_penalty, o["fx"],
                             o["rolling_radius"] * s.omega, reward)
        return reward, v >= tmpl.target_speed

    def _episode_metrics(self, idx: np.ndarray) -> tuple[dict[str, Any], np.ndarray]:
        with np.errstate(invalid="ignore", divide="ignore"):
            eff = np.where(self.time > 0, self.ideal_time / self.time, 0.0)
        out = {"launch_time": self.time, "ideal_time": self.ideal_time,
               "ideal_distance": self.ideal_distance, "efficiency": eff,
               **_tasks.traction_metrics(self._acc),
               "distance": self.state.x, "initial_speed": self.initial_speed}
        return _masked_metrics(out, idx, self.num_envs)


def _masked_metrics(out: dict[str, Any], idx: np.ndarray, n: int
                    ) -> tuple[dict[str, Any], np.ndarray]:
    """The metrics of the envs ``idx`` (−1 where undefined, as the single env reports),
    each with its Gymnasium mask."""
    mask = np.zeros(n, dtype=bool)
    mask[idx] = True
    res: dict[str, Any] = {}
    for key, val in out.items():
        arr = np.zeros(n)
        vals = np.asarray(val, dtype=float)[idx]
        arr[idx] = np.where(np.isfinite(vals), vals, -1.0)
        res[key] = arr
        res[f"_{key}"] = mask.copy()
    return res, mask


def make_vector_env(env_id: str, num_envs: int, **kwargs: Any) -> WheelVectorEnv:
    """The native vector env of a registered id (``gym.make_vec`` does the same)."""
    classes = {"tire_env/ABS-v0": ABSVectorEnv, "tire_env/Traction-v0": TractionVectorEnv}
    if env_id not in classes:
        raise ValueError(f"env_id {env_id!r} has no native vector env; choose one of "
                         f"{sorted(classes)}")
    spec = gym.spec(env_id)
    kwargs.setdefault("max_episode_steps", spec.max_episode_steps)
    return classes[env_id](num_envs, **kwargs)
