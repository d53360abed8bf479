"""What the road could give: peak μ and its slip by speed, and the ideal stopping distance.

The kinetic friction decays with sliding speed, so the peak of the μ–slip curve (and the
slip where it sits) depends on the speed. The physical bound on a stop of the
quasi-static wheel is the body decelerating at a_max(v, x) = (μ_peak(v, x) + f_r)·Fz/m
at every instant, so

    d* = ∫ v / a_max(v, x) dv  (from v₀ to 0, through the road's segments),

which on a uniform road with a speed-independent peak is v₀²/(2g(μ_peak + f_r)).

The bound on a launch of the driven corner is the body accelerating at the lesser of
the road's and the motor's limit (:func:`launch_limit`) at every instant:
T* = ∫ dv/a_max(v, x) (:func:`ideal_launch`).
"""

from __future__ import annotations

import bisect
import math
from functools import lru_cache
from typing import Any, NamedTuple

import numpy as np

from tire_env.params import GRAVITY, TireParams, VehicleParams, get_vehicle
from tire_env.physics.tire import effective_radius, mu_slip_curve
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


# ---- the ideal launch ------------------------------------------------------------------------

LAUNCH_GRID = np.linspace(0.0, 80.0, 1601)
"""Speeds [m/s] on which the ideal launch is integrated (0.05 m/s apart: the power limit
P/v is exact there and the trapezoid rule's error on 1/a_max stays below 1e-5 of T*)."""


class LaunchBody(NamedTuple):
    """What a launch accelerates besides the driven corner of the quasi-static world:
    the multibody half car (:meth:`for_world`). All loads are static, on the grade."""

    mass: float
    """body mass accelerated [kg] (wheels included)"""
    driven_load: float
    """normal load on the driven wheel(s) [N]"""
    free_load: float = 0.0
    """normal load on the undriven wheel(s) [N]"""
    driven_wheels: int = 1
    free_wheels: int = 0
    grade: float = 0.0
    """rise over run, uphill positive [%]"""

    @classmethod
    def for_world(cls, world: Any, normal_load: float) -> LaunchBody:
        """The multibody half car of ``world`` (front-wheel drive, or both wheels driven
        when its drive distribution is below 1), its front load ``normal_load``."""
        front, rear = world.static_loads
        rear = rear * normal_load / front if front > 0 else rear
        both = world.params.drive_distribution < 1.0
        return cls(mass=float(world.masses["half_car"]), driven_load=normal_load + both * rear,
                   free_load=0.0 if both else rear, driven_wheels=2 if both else 1,
                   free_wheels=0 if both else 1, grade=float(world.profile.grade))


def launch_limit(mu_peak: Any, speed: Any, vehicle: VehicleParams, normal_load: Any,
                 body: LaunchBody | None = None) -> Any:
    """a_max [m/s^2]: the largest acceleration of the driven corner at ``speed`` — the
    lesser of what the road and what the motor can give (floats or arrays).

    Road: the only horizontal forces on the body besides aero and gravity are the contact
    shears, the driven wheel's at most the curve's driving peak,

        m·a ≤ μ_peak(v)·Fz − F_aero(v).

    Motor: the wheel's spin balance J·ω̇ = τ − R_e·Fx − f_r·Fz·R_e (rolling resistance a
    moment on the wheel) with the body's m·a = Fx − F_aero gives, for a wheel that keeps
    at least rolling speed (ω ≥ v/R_e, ω̇ ≥ a/R_e),

        (m + J/R_e²)·a ≤ τ_lim(v/R_e)/R_e − f_r·Fz − F_aero(v),

    τ_lim(ω) = min(τ_max, P_max/ω) the motor's torque and power curve
    (:meth:`~tire_env.params.MotorParams.torque_limit`), largest at the smallest wheel
    speed. Both are bounds whether rolling resistance acts on the wheel or, as a drag
    f_r·Fz, on the body (the motor bound's momentum loses f_r·Fz either way; the road
    bound does not subtract it). The motor's lag and any slip above rolling only lower
    what is reachable, so a_max is an upper bound of every launch; a wheel that is spun up
    and then let down again as a flywheel could in principle return a little of its spin
    energy (J ω²/2 at the peak slip, < 1 % of the body's kinetic energy for the car),
    which the property test in tests/test_traction.py bounds in practice.

    ``body`` (the multibody half car, :class:`LaunchBody`): m is its mass, the grade adds
    m·g·sin θ to both sides, an undriven wheel costs its rolling resistance and spin-up
    (J/R_e²) on both, every driven wheel gives at most its peak force and its motor's
    curve. The loads are the static ones; load transfer under acceleration takes load off
    the front wheel, so the bound stays one (by μ·h/L of the front wheel's share, ~4 % on
    snow, looser for front-wheel drive).
    """
    tire = vehicle.tire
    v = np.maximum(np.asarray(speed, dtype=float), 0.0)
    if body is None:
        body = LaunchBody(mass=vehicle.mass, driven_load=float(np.mean(normal_load)))
        fz = np.asarray(normal_load, dtype=float)
    else:
        fz = np.asarray(body.driven_load, dtype=float)
    n_wheels = body.driven_wheels + body.free_wheels
    drag = 0.5 * vehicle.air_density * vehicle.drag_area / vehicle.wheels * n_wheels * v * v
    theta = math.atan(body.grade / 100.0)
    grade_force = body.mass * GRAVITY * math.sin(theta)
    r_e = effective_radius(fz / body.driven_wheels, v, tire)
    j = vehicle.wheel.inertia
    free = body.free_wheels * j / (r_e * r_e)
    free_force = tire.rolling_resistance * body.free_load
    motor = vehicle.motor
    tau = np.minimum(motor.max_torque, motor.max_power * r_e / np.maximum(v, 1e-9))
    a_road = (np.asarray(mu_peak, dtype=float) * fz - drag - grade_force - free_force) \
        / (body.mass + free)
    a_motor = (body.driven_wheels * tau / r_e
               - tire.rolling_resistance * (fz + body.free_load) - drag - grade_force) \
        / (body.mass + free + body.driven_wheels * j / (r_e * r_e))
    out = np.minimum(a_road, a_motor)
    return float(out) if out.ndim == 0 else out


@lru_cache(maxsize=256)
def _launch_table(surface: Surface, vehicle: VehicleParams, normal_load: float,
                  body: LaunchBody | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(a_max, T(v) = ∫₀^v du/a_max, D(v) = ∫₀^v u du/a_max) on :data:`LAUNCH_GRID`;
    T and D are +inf from the first speed the corner cannot accelerate past."""
    per_wheel = normal_load if body is None else body.driven_load / body.driven_wheels
    mu_pk, _ = _peak_table(surface, vehicle.tire, per_wheel, False)
    a_max = launch_limit(np.interp(LAUNCH_GRID, SPEED_GRID, mu_pk), LAUNCH_GRID, vehicle,
                         normal_load, body)
    with np.errstate(divide="ignore"):
        inv = np.where(a_max > 0.0, 1.0 / np.maximum(a_max, 1e-300), np.inf)
    du = np.diff(LAUNCH_GRID)
    t_tab = np.concatenate([[0.0], np.cumsum(0.5 * (inv[1:] + inv[:-1]) * du)])
    d_tab = np.concatenate([[0.0], np.cumsum(0.5 * (LAUNCH_GRID[1:] * inv[1:]
                                                    + LAUNCH_GRID[:-1] * inv[:-1]) * du)])
    for arr in (a_max, t_tab, d_tab):
        arr.setflags(write=False)
    return a_max, t_tab, d_tab


def ideal_launch(initial_speed: float, target_speed: float, road: str | Surface | Road,
                 vehicle: str | VehicleParams, normal_load: float | None = None,
                 body: LaunchBody | None = None) -> tuple[float, float]:
    """(T* [s], D* [m]): time and distance of the quickest launch of this driven corner
    from ``initial_speed`` to ``target_speed`` on ``road``, accelerating at
    :func:`launch_limit` of the surface under the wheel all the way.

    ``body``: the multibody half car (:class:`LaunchBody`; default the quasi-static
    corner). Accelerating at the limit everywhere is the quickest launch also across μ-jumps: it
    is faster than any other launch at every point of the road (the comparison theorem
    for dv²/dx = 2·a_max(v, x)), so it reaches the target speed first. Raises
    ValueError when the corner cannot reach the target speed on a surface it meets.
    """
    p = get_vehicle(vehicle)
    rd = as_road(road)
    fz = p.normal_load if normal_load is None else float(normal_load)
    v, v_t = float(initial_speed), float(target_speed)
    if not 0.0 <= v < v_t <= LAUNCH_GRID[-1]:
        raise ValueError(f"initial_speed={v!r} and target_speed={v_t!r} [m/s] must satisfy "
                         f"0 <= initial < target <= {LAUNCH_GRID[-1]:g}")
    x = t = 0.0
    starts = list(rd.starts) + [np.inf]
    for i, surf in enumerate(rd.surfaces):
        if starts[i + 1] <= x:
            continue
        _, t_tab, d_tab = _launch_table(surf, p, fz, body)
        t0, d0 = float(np.interp(v, LAUNCH_GRID, t_tab)), float(np.interp(v, LAUNCH_GRID, d_tab))
        t_end, d_end = float(np.interp(v_t, LAUNCH_GRID, t_tab)), \
            float(np.interp(v_t, LAUNCH_GRID, d_tab))
        if not math.isfinite(t_end):
            raise ValueError(f"the corner cannot accelerate to target_speed={v_t:g} m/s on "
                             f"{surf.name} (its friction or motor limit is used up by "
                             f"rolling resistance and aero before that)")
        length = starts[i + 1] - x
        if d_end - d0 <= length:
            return t + t_end - t0, x + d_end - d0
        fin = np.isfinite(d_tab)  # a prefix of the grid, past v_t here
        v = float(np.interp(d0 + length, d_tab[fin], LAUNCH_GRID[fin]))
        t += float(np.interp(v, LAUNCH_GRID, t_tab)) - t0
        x = starts[i + 1]
    raise AssertionError("unreachable: the last segment is unbounded")  # pragma: no cover


def ideal_launch_time(initial_speed: float, target_speed: float,
                      road: str | Surface | Road, vehicle: str | VehicleParams,
                      normal_load: float | None = None, body: LaunchBody | None = None
                      ) -> float:
    """T* [s]: the quickest launch of this corner on ``road`` (:func:`ideal_launch`)."""
    return ideal_launch(initial_speed, target_speed, road, vehicle, normal_load, body)[0]


def ideal_distance_uniform(initial_speed: float, mu_peak: float, rolling_resistance: float
                           ) -> float:
    """v₀²/(2g(μ_peak + f_r)) [m] for a speed-independent peak."""
    return initial_speed**2 / (2.0 * GRAVITY * (mu_peak + rolling_resistance))
