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


@lru_cache(maxsize=256)
def _stop_table(surface: Surface, tire: TireParams, normal_load: float, mass: float,
                rolling_resistance: float) -> np.ndarray:
    """D(v) = ∫₀^v u/a_max(u) du on the speed grid (distance to stop from v)."""
    mu_pk, _ = _peak_table(surface, tire, normal_load, True)
    a_max = (mu_pk + rolling_resistance) * normal_load / mass
    integrand = SPEED_GRID / a_max
    d = np.concatenate([[0.0], np.cumsum(0.5 * (integrand[1:] + integrand[:-1])
                                          * np.diff(SPEED_GRID))])
    d.setflags(write=False)
    return d


def ideal_stopping_distance(initial_speed: float, road: str | Surface | Road,
                            vehicle: str | VehicleParams,
                            normal_load: float | None = None) -> float:
    """d* [m]: the shortest stop of this wheel from ``initial_speed`` on ``road``."""
    p = get_vehicle(vehicle)
    rd = as_road(road)
    fz = p.normal_load if normal_load is None else float(normal_load)
    v = float(initial_speed)
    x = 0.0
    starts = list(rd.starts) + [np.inf]
    for i, surf in enumerate(rd.surfaces):
        d_tab = _stop_table(surf, p.tire, fz, p.mass, p.tire.rolling_resistance)
        d_here = float(np.interp(v, SPEED_GRID, d_tab))
        length = starts[i + 1] - max(starts[i], x)
        if d_here <= length:
            return x + d_here
        x = starts[i + 1]
        v = float(np.interp(d_here - length, d_tab, SPEED_GRID))
    return x  # pragma: no cover - the last segment is unbounded


def ideal_distance_uniform(initial_speed: float, mu_peak: float, rolling_resistance: float
                           ) -> float:
    """v₀²/(2g(μ_peak + f_r)) [m] for a speed-independent peak."""
    return initial_speed**2 / (2.0 * GRAVITY * (mu_peak + rolling_resistance))
