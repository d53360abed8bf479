"""What the road could give: peak μ and its slip by speed, and the ideal stopping distance.

The kinetic friction decays with sliding speed, so the peak of the μ–slip curve (and the
slip where it sits) depends on the speed. The physical bound on a stop of the
quasi-static wheel is the body decelerating at a_max(v, x) = (μ_peak(v, x) + f_r)·Fz/m
at every instant, so

    d* = ∫ v / a_max(v, x) dv  (from v₀ to 0, through the road's segments),

which on a uniform road with a speed-independent peak is v₀²/(2g(μ_peak + f_r)).
"""

from __future__ import annotations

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


def peak_at(surface: Surface, vehicle: str | VehicleParams, speed: float,
            normal_load: float | None = None, *, braking: bool = True) -> tuple[float, float]:
    """(|μ| at the peak, slip κ at the peak) of the steady-state curve at ``speed``."""
    p = get_vehicle(vehicle)
    fz = p.normal_load if normal_load is None else float(normal_load)
    mu_pk, k_pk = _peak_table(surface, p.tire, fz, braking)
    v = min(max(float(speed), 0.0), SPEED_GRID[-1])
    return float(np.interp(v, SPEED_GRID, mu_pk)), float(np.interp(v, SPEED_GRID, k_pk))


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
