"""The two tasks of the native vector env: :class:`ABSVectorEnv` (braking, the batch of
``tire_env/ABS-v0``) and :class:`TractionVectorEnv` (launching, ``tire_env/Traction-v0``),
over :class:`~tire_env.envs.vector.WheelVectorEnv`; :func:`make_vector_env` picks one by
id. Both are importable from :mod:`tire_env.envs.vector` too."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from tire_env.envs.abs_env import LOCK_MIN_SPEED, LOCK_SLIP, ABSEnv, stop_time_limit
from tire_env.envs.traction_env import (
    LAUNCH_TIME_LIMIT,
    SPIN_SLIP,
    TractionEnv,
    beyond_peak_slip,
    check_launch_speed,
)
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
        self._acc = {k: np.zeros(n) for k in (
            "lock_time", "lock_run", "lock_max", "slip_sq", "slip_n", "v_sq", "mu_sq",
            "load_abs", "est_n", "win_t0", "win_t1", "win_amax", "win_n", "win_v0",
            "win_v1")}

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
        for k, arr in self._acc.items():
            arr[idx] = math.nan if k in ("win_t0", "win_t1") else 0.0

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
        decel = (v0 - v) / dt
        locked = (o["slip"] < LOCK_SLIP) & (v > tmpl.stop_speed)
        reward = (decel / a_max) * dt / self.ideal_time \
            - (s.x - prev["distance"]) / self.ideal_distance \
            - tmpl.lock_penalty * locked * dt / self.ideal_time
        self._accumulate(v0, v, o["slip"], a_max)
        return reward, v <= tmpl.stop_speed

    def _accumulate(self, v0: np.ndarray, v: np.ndarray, slip: np.ndarray, a_max: np.ndarray
                    ) -> None:
        acc, dt = self._acc, self.control_dt
        locked = (slip < LOCK_SLIP) & (v > LOCK_MIN_SPEED)
        acc["lock_time"] += dt * locked
        acc["lock_run"] = np.where(locked, acc["lock_run"] + dt, 0.0)
        acc["lock_max"] = np.maximum(acc["lock_max"], acc["lock_run"])
        fast = v > 2.0
        if fast.any():
            _, k_pk, _ = self._peak_now()
            acc["slip_sq"] = np.where(fast, acc["slip_sq"] + (slip - k_pk) ** 2, acc["slip_sq"])
            acc["slip_n"] += fast
        vi = self.initial_speed
        start = (v0 <= 0.8 * vi) & np.isnan(acc["win_t0"])
        acc["win_t0"] = np.where(start, self.time - self.control_dt, acc["win_t0"])
        acc["win_v0"] = np.where(start, v0, acc["win_v0"])
        inwin = ~np.isnan(acc["win_t0"]) & np.isnan(acc["win_t1"])
        acc["win_amax"] = np.where(inwin, acc["win_amax"] + a_max, acc["win_amax"])
        acc["win_n"] += inwin
        end = inwin & (v <= 0.2 * vi)
        acc["win_t1"] = np.where(end, self.time, acc["win_t1"])
        acc["win_v1"] = np.where(end, v, acc["win_v1"])
        if self.estimate:
            e = self._est()
            ok = e.valid_speed
            if ok.any():
                t_fz = self._out["fz"]
                acc["v_sq"] = np.where(ok, acc["v_sq"] + (e.speed - self.state.v) ** 2,
                                       acc["v_sq"])
                acc["mu_sq"] = np.where(ok, acc["mu_sq"] + (e.mu - self._out["mu"]) ** 2,
                                        acc["mu_sq"])
                acc["load_abs"] = np.where(ok, acc["load_abs"] + np.abs(
                    e.normal_load / t_fz - 1.0), acc["load_abs"])
                acc["est_n"] += ok

    def _episode_metrics(self, idx: np.ndarray) -> tuple[dict[str, Any], np.ndarray]:
        n = self.num_envs
        acc = self._acc
        d = self.state.x
        tmpl_stop = self._tmpl.stop_speed
        with np.errstate(invalid="ignore", divide="ignore"):
            have = ~np.isnan(acc["win_t1"]) & (acc["win_n"] > 0)
            mean_decel = (acc["win_v0"] - acc["win_v1"]) / (acc["win_t1"] - acc["win_t0"])
            eps = np.where(have, mean_decel / (acc["win_amax"] / acc["win_n"]), np.nan)
            k = np.maximum(acc["est_n"], 1)
            est = acc["est_n"] > 0
            finished = self.state.v <= tmpl_stop
            out = {
                "stopping_distance": np.where(finished, d, np.nan),
                "ideal_distance": self.ideal_distance,
                "efficiency": np.where(finished, np.where(d > 0, self.ideal_distance / d, 0.0),
                                       np.nan),
                "stopping_time": np.where(finished, self.time, np.nan),
                "ideal_time": self.ideal_time,
                "adhesion_utilization": eps, "lock_time": acc["lock_time"],
                "max_lock_duration": acc["lock_max"],
                "slip_rmse": np.sqrt(acc["slip_sq"] / np.maximum(acc["slip_n"], 1)),
                "speed_rmse": np.where(est, np.sqrt(acc["v_sq"] / k), np.nan),
                "mu_rmse": np.where(est, np.sqrt(acc["mu_sq"] / k), np.nan),
                "load_error_pct": np.where(est, 100 * acc["load_abs"] / k, np.nan),
                "initial_speed": self.initial_speed,
                "finished": finished.astype(float),
            }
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
        self._acc = {k: np.zeros(n) for k in (
            "spin_time", "slip_sq", "slip_n", "beyond_time", "beyond_distance",
            "beyond_run", "beyond_max", "contact_energy")}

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
        for arr in self._acc.values():
            arr[idx] = 0.0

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
        slip = o["slip"]
        spinning = slip > SPIN_SLIP
        reward = ((v - v0) / dt / a_max - 1.0 - tmpl.spin_penalty * spinning) \
            * dt / self.ideal_time
        acc = self._acc
        acc["spin_time"] += dt * spinning
        acc["slip_sq"] += (slip - k_pk) ** 2
        acc["slip_n"] += 1
        beyond = slip > beyond_peak_slip(k_pk)
        acc["beyond_time"] += dt * beyond
        acc["beyond_distance"] += (s.x - prev["distance"]) * beyond
        acc["beyond_run"] = np.where(beyond, acc["beyond_run"] + dt, 0.0)
        acc["beyond_max"] = np.maximum(acc["beyond_max"], acc["beyond_run"])
        acc["contact_energy"] += np.abs(o["fx"] * (o["rolling_radius"] * s.omega - v)) * dt
        return reward, v >= tmpl.target_speed

    def _episode_metrics(self, idx: np.ndarray) -> tuple[dict[str, Any], np.ndarray]:
        n = self.num_envs
        acc = self._acc
        with np.errstate(invalid="ignore", divide="ignore"):
            out = {"launch_time": self.time, "ideal_time": self.ideal_time,
                   "ideal_distance": self.ideal_distance,
                   "efficiency": np.where(self.time > 0, self.ideal_time / self.time, 0.0),
                   "spin_time": acc["spin_time"],
                   "slip_rmse": np.sqrt(acc["slip_sq"] / np.maximum(acc["slip_n"], 1)),
                   "beyond_peak_time": acc["beyond_time"],
                   "beyond_peak_distance": acc["beyond_distance"],
                   "max_beyond_peak_duration": acc["beyond_max"],
                   "contact_energy": acc["contact_energy"],
                   "distance": self.state.x, "initial_speed": self.initial_speed}
        mask = np.zeros(n, dtype=bool)
        mask[idx] = True
        res: dict[str, Any] = {}
        for key, val in out.items():
            arr = np.zeros(n)
            arr[idx] = np.asarray(val, dtype=float)[idx]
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
