"""The two tasks' per-step reward and episode bookkeeping, written once as compiled scalar
kernels for one wheel or N.

A task's running sums over an episode (lock time, slip error, the estimators' errors, the
deceleration window, the spin figures) are one row of an accumulator array per wheel,
fields named by the constants below; :func:`abs_rows` and :func:`traction_rows` advance
rows 0..N−1 by one control step and return each wheel's reward. The single env
(:class:`tire_env.envs.abs_env.ABSEnv`, :class:`~tire_env.envs.traction_env.TractionEnv`)
runs them for its one row, the vector env (:mod:`tire_env.envs.vector_tasks`) for its N;
the episode metrics are read off the rows by :func:`abs_metrics` and
:func:`traction_metrics` (numpy, on (N,) arrays). What each env computes beside them
(the deceleration or launch limit a_max, the peak slip κ* under the wheel) it passes in.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from tire_env.core._jit import njit

LOCK_SLIP = -0.9
"""A wheel with slip below this is counted as locked."""
LOCK_MIN_SPEED = 5.0
"""Lock-up is counted above this speed [m/s] (ECE R13-H: above 15 km/h)."""
SPIN_SLIP = 0.5
"""A driven wheel with slip above this is counted as spinning (the reward's penalty)."""
BEYOND_PEAK_SHARE = 0.5
BEYOND_PEAK_MIN = 0.05
"""A driven wheel is counted as beyond the peak (the spin metrics) when its slip exceeds
the peak slip κ*(v) of the surface under it by more than max(BEYOND_PEAK_SHARE·κ*,
BEYOND_PEAK_MIN): past the band in which a slip controller's dither and its estimates'
noise move it around the peak (on ice κ* is 0.013 and μ is flat to full spin, so a
share of κ* alone would count noise)."""

# ABS: the accumulator's fields
(LOCK_TIME, LOCK_RUN, LOCK_MAX, SLIP_SQ, SLIP_N, V_SQ, MU_SQ, LOAD_ABS, EST_N, CONTACT_N,
 WIN_T0, WIN_V0, WIN_T1, WIN_V1, WIN_AMAX, WIN_N) = range(16)
ABS_FIELDS = 16
# traction: the accumulator's fields
(SPIN_TIME, T_SLIP_SQ, T_SLIP_N, BEYOND_TIME, BEYOND_DISTANCE, BEYOND_RUN, BEYOND_MAX,
 CONTACT_ENERGY) = range(8)
TRACTION_FIELDS = 8


def abs_accumulator(n: int) -> np.ndarray:
    """ABS accumulator rows of ``n`` wheels at an episode's start."""
    acc = np.zeros((n, ABS_FIELDS))
    abs_reset(acc, np.arange(n))
    return acc


def abs_reset(acc: np.ndarray, rows: Any) -> None:
    """The rows ``rows`` at an episode's start (the window's times not yet set: NaN)."""
    acc[rows] = 0.0
    acc[rows, WIN_T0] = math.nan
    acc[rows, WIN_T1] = math.nan


@njit
def abs_row(acc: np.ndarray, v0: float, v: float, x0: float, x: float, slip: float,
            a_max: float, k_pk: float, time: float, dt: float, v_init: float,
            ideal_time: float, ideal_distance: float, lock_penalty: float,
            stop_speed: float, est_valid: bool, est_speed: float, est_mu: float,
            est_load: float, true_mu: float, true_fz: float) -> float:
    """One wheel's ABS control step from speed ``v0`` and distance ``x0`` to ``v``, ``x``
    at ``time`` (after the step): its reward, and its accumulator row ``acc`` advanced.

    The reward is the step's deceleration over the limit ``a_max`` (the surface's under the
    wheel before the step), less the distance gained over d*, less the lock penalty, each
    over the ideal time t*. The row sums the lock time (slip < LOCK_SLIP above
    LOCK_MIN_SPEED) and its longest run, the slip's squared error against the peak slip
    ``k_pk`` above 2 m/s (k_pk is read only there), the mean-deceleration window (0.8 to
    0.2 of the initial speed ``v_init``) with its limits, and, where the estimated speed
    is valid, the estimators' squared speed and μ errors and absolute load error (μ and
    load only while the tire touches the road, ``true_fz`` > 0).
    """
    decel = (v0 - v) / dt
    locked = slip < LOCK_SLIP and v > stop_speed
    reward = (decel / a_max) * dt / ideal_time - (x - x0) / ideal_distance \
        - lock_penalty * (1.0 if locked else 0.0) * dt / ideal_time
    if slip < LOCK_SLIP and v > LOCK_MIN_SPEED:
        acc[LOCK_TIME] += dt
        acc[LOCK_RUN] = acc[LOCK_RUN] + dt
    else:
        acc[LOCK_RUN] = 0.0
    acc[LOCK_MAX] = max(acc[LOCK_MAX], acc[LOCK_RUN])
    if v > 2.0:
        d = slip - k_pk
        acc[SLIP_SQ] += d * d
        acc[SLIP_N] += 1.0
    if v0 <= 0.8 * v_init and math.isnan(acc[WIN_T0]):
        acc[WIN_T0] = time - dt
        acc[WIN_V0] = v0
    if not math.isnan(acc[WIN_T0]) and math.isnan(acc[WIN_T1]):
        acc[WIN_AMAX] += a_max
        acc[WIN_N] += 1.0
        if v <= 0.2 * v_init:
            acc[WIN_T1] = time
            acc[WIN_V1] = v
    if est_valid:
        d = est_speed - v
        acc[V_SQ] += d * d
        acc[EST_N] += 1.0
        if true_fz > 0.0:  # airborne (Fz = 0): the true μ and load ratio are undefined
            d = est_mu - true_mu
            acc[MU_SQ] += d * d
            acc[LOAD_ABS] += abs(est_load / true_fz - 1.0)
            acc[CONTACT_N] += 1.0
    return reward


@njit
def abs_rows(acc: np.ndarray, v0: np.ndarray, v: np.ndarray, x0: np.ndarray,
             x: np.ndarray, slip: np.ndarray, a_max: np.ndarray, k_pk: np.ndarray,
             time: np.ndarray, dt: float, v_init: np.ndarray, ideal_time: np.ndarray,
             ideal_distance: np.ndarray, lock_penalty: float, stop_speed: float,
             est_valid: np.ndarray, est_speed: np.ndarray, est_mu: np.ndarray,
             est_load: np.ndarray, true_mu: np.ndarray, true_fz: np.ndarray,
             reward: np.ndarray) -> None:
    """:func:`abs_row` for rows 0..N−1 (arrays (N,); ``acc`` (N, ABS_FIELDS))."""
    for i in range(acc.shape[0]):
        reward[i] = abs_row(acc[i], v0[i], v[i], x0[i], x[i], slip[i], a_max[i], k_pk[i],
                            time[i], dt, v_init[i], ideal_time[i], ideal_distance[i],
                            lock_penalty, stop_speed, est_valid[i], est_speed[i],
                            est_mu[i], est_load[i], true_mu[i], true_fz[i])


def abs_metrics(acc: np.ndarray, distance: np.ndarray, finished: np.ndarray,
                time: np.ndarray, ideal_distance: np.ndarray, ideal_time: np.ndarray,
                initial_speed: np.ndarray, ideal_applies: Any = True) -> dict[str, Any]:
    """The ABS episode metrics of accumulator rows ``acc`` (N, ABS_FIELDS) as (N,) arrays
    (NaN where a figure is undefined: a stop cut by the time limit has no distance, time
    or efficiency; no estimates, no estimator errors; ``ideal_applies`` False, on a road
    d* does not bound, no efficiency or adhesion utilisation)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        have = ~np.isnan(acc[:, WIN_T1]) & (acc[:, WIN_N] > 0)
        mean_decel = (acc[:, WIN_V0] - acc[:, WIN_V1]) / (acc[:, WIN_T1] - acc[:, WIN_T0])
        eps = np.where(have, mean_decel / (acc[:, WIN_AMAX] / acc[:, WIN_N]), np.nan)
        eff = np.where(distance > 0, ideal_distance / distance, 0.0)
        eff = np.where(ideal_applies, eff, np.nan)
        eps = np.where(ideal_applies, eps, np.nan)
        n = np.maximum(acc[:, EST_N], 1.0)
        nc = np.maximum(acc[:, CONTACT_N], 1.0)
        est, touch = acc[:, EST_N] > 0, acc[:, CONTACT_N] > 0
        return {
            "stopping_distance": np.where(finished, distance, np.nan),
            "ideal_distance": ideal_distance,
            "efficiency": np.where(finished, eff, np.nan),
            "stopping_time": np.where(finished, time, np.nan),
            "ideal_time": ideal_time,
            "adhesion_utilization": eps, "lock_time": acc[:, LOCK_TIME],
            "max_lock_duration": acc[:, LOCK_MAX],
            "slip_rmse": np.sqrt(acc[:, SLIP_SQ] / np.maximum(acc[:, SLIP_N], 1.0)),
            "speed_rmse": np.where(est, np.sqrt(acc[:, V_SQ] / n), np.nan),
            "mu_rmse": np.where(touch, np.sqrt(acc[:, MU_SQ] / nc), np.nan),
            "load_error_pct": np.where(touch, 100 * acc[:, LOAD_ABS] / nc, np.nan),
            "initial_speed": initial_speed,
            "finished": np.asarray(finished, dtype=float),
        }


@njit
def beyond_peak(slip_peak: float) -> float:
    """The slip above which a driven wheel is beyond the peak."""
    return slip_peak + max(BEYOND_PEAK_SHARE * slip_peak, BEYOND_PEAK_MIN)


@njit
def traction_row(acc: np.ndarray, v0: float, v: float, x0: float, x: float, slip: float,
                 a_max: float, k_pk: float, dt: float, ideal_time: float,
                 spin_penalty: float, fx: float, wheel_speed: float) -> float:
    """One driven wheel's traction control step from ``v0``, ``x0`` to ``v``, ``x``: its
    reward, and its accumulator row ``acc`` advanced.

    The reward is the step's acceleration over the launch limit ``a_max``, less 1, less
    the spin penalty, over the ideal time t*. The row sums the spin time (slip >
    SPIN_SLIP), the slip's squared error against the peak slip ``k_pk``, the time,
    distance and longest run beyond the peak (:func:`beyond_peak`), and the energy the
    contact patch dissipates, |Fx·(r_e·ω − v)|·dt (``wheel_speed`` = r_e·ω).
    """
    spinning = slip > SPIN_SLIP
    reward = ((v - v0) / dt / a_max - 1.0 - spin_penalty * (1.0 if spinning else 0.0)) \
        * dt / ideal_time
    if spinning:
        acc[SPIN_TIME] += dt
    d = slip - k_pk
    acc[T_SLIP_SQ] += d * d
    acc[T_SLIP_N] += 1.0
    if slip > beyond_peak(k_pk):
        acc[BEYOND_TIME] += dt
        acc[BEYOND_DISTANCE] += x - x0
        acc[BEYOND_RUN] = acc[BEYOND_RUN] + dt
    else:
        acc[BEYOND_RUN] = 0.0
    acc[BEYOND_MAX] = max(acc[BEYOND_MAX], acc[BEYOND_RUN])
    acc[CONTACT_ENERGY] += abs(fx * (wheel_speed - v)) * dt
    return reward


@njit
def traction_rows(acc: np.ndarray, v0: np.ndarray, v: np.ndarray, x0: np.ndarray,
                  x: np.ndarray, slip: np.ndarray, a_max: np.ndarray, k_pk: np.ndarray,
                  dt: float, ideal_time: np.ndarray, spin_penalty: float, fx: np.ndarray,
                  wheel_speed: np.ndarray, reward: np.ndarray) -> None:
    """:func:`traction_row` for rows 0..N−1 (arrays (N,); ``acc`` (N, TRACTION_FIELDS))."""
    for i in range(acc.shape[0]):
        reward[i] = traction_row(acc[i], v0[i], v[i], x0[i], x[i], slip[i], a_max[i],
                                 k_pk[i], dt, ideal_time[i], spin_penalty, fx[i],
                                 wheel_speed[i])


@njit
def peak_rows(table_row: np.ndarray, seg: np.ndarray, speed: np.ndarray, grid: np.ndarray,
              mu_tab: np.ndarray, k_tab: np.ndarray, mu_out: np.ndarray,
              k_out: np.ndarray) -> None:
    """The peak |μ| and its slip at each wheel's speed (N,), interpolated in the speed
    grid ``grid`` from the rows ``table_row[i, seg[i]]`` of the peak tables (the
    surface's under wheel i): :func:`tire_env.metrics.peak_at`'s np.interp, the grid's
    last value held beyond it."""
    m = grid.shape[0]
    g_last = grid[m - 1]
    for i in range(speed.shape[0]):
        r = table_row[i, seg[i]]
        v = speed[i]
        v = 0.0 if v < 0.0 else v
        v = g_last if v > g_last else v
        j = min(np.searchsorted(grid, v, side="right") - 1, m - 2)
        x0, x1 = grid[j], grid[j + 1]
        for tab, out in ((mu_tab, mu_out), (k_tab, k_out)):
            y0, y1 = tab[r, j], tab[r, j + 1]
            val = (y1 - y0) / (x1 - x0) * (v - x0) + y0
            if v == x0:
                val = y0
            if v >= g_last:
                val = tab[r, m - 1]
            out[i] = val


def traction_metrics(acc: np.ndarray) -> dict[str, np.ndarray]:
    """The spin and slip figures of traction accumulator rows ``acc`` (N, TRACTION_FIELDS)
    as (N,) arrays (the envs add the times, distances and speeds)."""
    return {"spin_time": acc[:, SPIN_TIME],
            "slip_rmse": np.sqrt(acc[:, T_SLIP_SQ] / np.maximum(acc[:, T_SLIP_N], 1.0)),
            "beyond_peak_time": acc[:, BEYOND_TIME],
            "beyond_peak_distance": acc[:, BEYOND_DISTANCE],
            "max_beyond_peak_duration": acc[:, BEYOND_MAX],
            "contact_energy": acc[:, CONTACT_ENERGY]}
