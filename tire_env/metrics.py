"""What the road could give: peak μ and its slip by speed, and the ideal stopping distance.

The kinetic friction decays with sliding speed, so the peak of the μ–slip curve (and the
slip where it sits) depends on the speed. The physical bound on a stop of the
quasi-static wheel is the body decelerating at a_max(v, x) = (μ_peak(v, x) + f_r)·Fz/m
at every instant, so

    d* = ∫ v / a_max(v, x) dv  (from v₀ to 0, through the road's segments),

which on a uniform road with a speed-independent peak is v₀²/(2g(μ_peak + f_r)).
"""

from __future__ import annotations

import bisect
from functools import lru_cache

import numpy as np

from tire_env.params import GRAVITY, TireParams, VehicleParams, get_vehicle
from tire_env.physics.tire import mu_slip_curve
from tire_env.surfaces import Road, Surface, as_road

SPEED_GRID = np.linspace(0.0, 80.0, 161)
_SLIP_GRID = np.linspace(0.0, 1.0, 2001)


@lru_cache(maxsize=256)
def _peak_table(surface: Surface, tire: TireParams, normal_load: float, braking: bool
                ) -> tuple[np.ndarray, np.ndarray]:
    sign = -1.0 if braking else 1.0
    mu_pk = np.empty_like(SPEED_GRID)
    k_pk = np.empty_like(SPEED_GRID)
    for i, v in enumerate(SPEED_GRID):
        mu = np.abs(mu_slip_curve(surface, sign * _SLIP_GRID, normal_load=normal_load,
                                  speed=float(v), tire=tire))
        j = int(np.argmax(mu))
        mu_pk[i], k_pk[i] = mu[j], sign * _SLIP_GRID[j]
    mu_pk.setflags(write=False)
    k_pk.setflags(write=False)
    return mu_pk, k_pk


# The envs look the peak up several times per control step: the tables as Python lists,
# found by the identity of their surface and tire (hashing the frozen dataclasses costs
# more than the lookup), and interpolated in Python with np.interp's own arithmetic.
_GRID = SPEED_GRID.tolist()
_PEAK_LISTS: dict[tuple[int, int, float, bool], tuple[Surface, TireParams, list, list]] = {}


def _peak_lists(surface: Surface, tire: TireParams, normal_load: float, braking: bool
                ) -> tuple[list, list]:
    key = (id(surface), id(tire), normal_load, braking)
    hit = _PEAK_LISTS.get(key)
    if hit is None or hit[0] is not surface or hit[1] is not tire:
        mu_pk, k_pk = _peak_table(surface, tire, normal_load, braking)
        if len(_PEAK_LISTS) >= 256:
            _PEAK_LISTS.clear()
        hit = _PEAK_LISTS[key] = (surface, tire, mu_pk.tolist(), k_pk.tolist())
    return hit[2], hit[3]


def _interp(x: float, j: int, fp: list) -> float:
    """``np.interp(x, SPEED_GRID, fp)`` for one float in the grid's range, j the index of
    its interval (``bisect_right(_GRID, x) - 1``): the same operations in the same order
    (numpy/_core/src/multiarray/compiled_base.c, ``arr_interp``)."""
    if x != x:
        return x
    xp = _GRID
    if j < 0:
        return fp[0]
    if j >= len(xp) - 1:
        return fp[-1]
    x0 = xp[j]
    if x0 == x:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - x0)
    y = slope * (x - x0) + fp[j]
    if y != y:
        y = slope * (x - xp[j + 1]) + fp[j + 1]
        if y != y and fp[j] == fp[j + 1]:
            y = fp[j]
    return y


# the last two lookups: the env asks for the same state's peak several times a step
_RECENT: list[tuple] = [(None,) * 6, (None,) * 6]


def peak_at(surface: Surface, vehicle: str | VehicleParams, speed: float,
            normal_load: float | None = None, *, braking: bool = True) -> tuple[float, float]:
    """(|μ| at the peak, slip κ at the peak) of the steady-state curve at ``speed``."""
    for r in _RECENT:
        if r[0] is surface and r[1] is vehicle and r[2] == speed and r[3] == normal_load \
                and r[4] is braking:
            return r[5]
    p = get_vehicle(vehicle)
    fz = p.normal_load if normal_load is None else float(normal_load)
    mu_pk, k_pk = _peak_lists(surface, p.tire, fz, braking)
    v = min(max(float(speed), 0.0), _GRID[-1])
    j = bisect.bisect_right(_GRID, v) - 1
    out = (_interp(v, j, mu_pk), _interp(v, j, k_pk))
    _RECENT[1] = _RECENT[0]
    _RECENT[0] = (surface, vehicle, speed, normal_load, braking, out)
    return out


def _cumulative(integrand: np.ndarray) -> np.ndarray:
    out = np.concatenate([[0.0], np.cumsum(0.5 * (integrand[1:] + integrand[:-1])
                                            * np.diff(SPEED_GRID))])
    out.setflags(write=False)
    return out


@lru_cache(maxsize=256)
def _stop_table(surface: Surface, tire: TireParams, normal_load: float, mass: float,
                rolling_resistance: float) -> tuple[np.ndarray, np.ndarray]:
    """D(v) = ∫₀^v u/a_max du and T(v) = ∫₀^v 1/a_max du on the speed grid."""
    mu_pk, _ = _peak_table(surface, tire, normal_load, True)
    a_max = (mu_pk + rolling_resistance) * normal_load / mass
    return _cumulative(SPEED_GRID / a_max), _cumulative(1.0 / a_max)


def decel_limit(surface: Surface, vehicle: VehicleParams, speed: float,
                normal_load: float) -> float:
    """a_max = (μ_peak(v) + f_r)·Fz/m [m/s^2], the largest deceleration the road gives."""
    mu_pk, _ = peak_at(surface, vehicle, speed, normal_load)
    return (mu_pk + vehicle.tire.rolling_resistance) * normal_load / vehicle.mass


def ideal_stop(initial_speed: float, road: str | Surface | Road, vehicle: str | VehicleParams,
               normal_load: float | None = None) -> tuple[float, float]:
    """(d* [m], T* [s]): distance and time of the shortest stop of this wheel on ``road``."""
    p = get_vehicle(vehicle)
    rd = as_road(road)
    fz = p.normal_load if normal_load is None else float(normal_load)
    v = float(initial_speed)
    x = t = 0.0
    starts = list(rd.starts) + [np.inf]
    for i, surf in enumerate(rd.surfaces):
        d_tab, t_tab = _stop_table(surf, p.tire, fz, p.mass, p.tire.rolling_resistance)
        d_here = float(np.interp(v, SPEED_GRID, d_tab))
        t_here = float(np.interp(v, SPEED_GRID, t_tab))
        length = starts[i + 1] - max(starts[i], x)
        if d_here <= length:
            return x + d_here, t + t_here
        x = starts[i + 1]
        v = float(np.interp(d_here - length, d_tab, SPEED_GRID))
        t += t_here - float(np.interp(v, SPEED_GRID, t_tab))
    return x, t  # pragma: no cover - the last segment is unbounded


def ideal_stopping_distance(initial_speed: float, road: str | Surface | Road,
                            vehicle: str | VehicleParams,
                            normal_load: float | None = None) -> float:
    """d* [m]: the shortest stop of this wheel from ``initial_speed`` on ``road``."""
    return ideal_stop(initial_speed, road, vehicle, normal_load)[0]


def ideal_stop_time_window(v_high: float, v_low: float, surface: Surface,
                           vehicle: str | VehicleParams, normal_load: float | None = None
                           ) -> float:
    """Shortest time [s] to brake from ``v_high`` to ``v_low`` on one surface."""
    p = get_vehicle(vehicle)
    fz = p.normal_load if normal_load is None else float(normal_load)
    _, t_tab = _stop_table(surface, p.tire, fz, p.mass, p.tire.rolling_resistance)
    return float(np.interp(v_high, SPEED_GRID, t_tab) - np.interp(v_low, SPEED_GRID, t_tab))


@lru_cache(maxsize=256)
def _launch_table(surface: Surface, tire: TireParams, normal_load: float, mass: float,
                  rolling_resistance: float) -> np.ndarray:
    mu_pk, _ = _peak_table(surface, tire, normal_load, False)
    a_max = np.maximum((mu_pk - rolling_resistance) * normal_load / mass, 1e-3)
    return _cumulative(1.0 / a_max)


def ideal_launch_time(initial_speed: float, target_speed: float, surface: Surface,
                      vehicle: str | VehicleParams, normal_load: float | None = None) -> float:
    """Shortest time [s] to accelerate from ``initial_speed`` to ``target_speed`` on a
    surface, the body accelerating at (μ_peak,drive(v) − f_r)·Fz/m throughout (the drive
    motor's own limits aside)."""
    p = get_vehicle(vehicle)
    fz = p.normal_load if normal_load is None else float(normal_load)
    t_tab = _launch_table(surface, p.tire, fz, p.mass, p.tire.rolling_resistance)
    return float(np.interp(target_speed, SPEED_GRID, t_tab)
                 - np.interp(initial_speed, SPEED_GRID, t_tab))


def ideal_distance_uniform(initial_speed: float, mu_peak: float, rolling_resistance: float
                           ) -> float:
    """v₀²/(2g(μ_peak + f_r)) [m] for a speed-independent peak."""
    return initial_speed**2 / (2.0 * GRAVITY * (mu_peak + rolling_resistance))
