"""What the road could give: peak μ and its slip by speed, and the ideal stopping distance.

The kinetic friction decays with sliding speed, so the peak of the μ–slip curve (and the
slip where it sits) depends on the speed. On a road every horizontal force on the
vehicle is contact shear (rolling resistance is a moment on the wheel,
:mod:`tire_env.physics.wheel`), so the physical bound on a stop is the body decelerating
at the largest deceleration the tires can give, a_max(v, x), at every instant:

    d* = ∫ v / a_max(v, x) dv  (from v₀ to 0, through the road's segments).

Each world's a_max is what that world can physically do (docs/physics.md, "Wheel, brake,
body and the ideal stop"):

* the quasi-static single wheel of mass m (the payload it carries included): a_max =
  (μ_peak(v)·Fz + c_a·v²)/m, c_a the wheel's share of the aero drag; with quasi-static
  load transfer Fz = Fz0 + G·a, so a_max = (μ_peak·Fz0 + c_a v²)/(m − μ_peak·G) (μ_peak
  at the static load: with a load-sensitive tire this bounds the stop from below). On a
  uniform road with a speed-independent peak and no aero, d* = v₀²/(2g·μ_peak);
* the half car (:class:`HalfCar`): its whole mass decelerated through both axles with
  the fixed brake distribution it has: the first axle to reach its peak sets a_max, or
  that axle locked (its sliding μ) while the other is braked up to its peak, whichever
  decelerates more (:func:`half_car_decel_limit`).

The bound on a launch of the driven corner is the body accelerating at the best steady
operating point of the road's μ–slip curve and the motor's torque and power curve
(:func:`launch_limit_table`) at every instant: T* = ∫ dv/a_max(v, x) (:func:`ideal_launch`).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable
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


class HalfCar(NamedTuple):
    """What :func:`half_car_decel_limit` needs of the multibody half car (one side of the
    vehicle: a front and a rear wheel; :class:`~tire_env.physics.multibody.MultibodyWorld`
    gives it as ``ideal_model``)."""

    mass: float
    """half-car mass m, hubs and payload included [kg]"""
    front_load: float
    """static front load on the level, m g b/L [N]"""
    rear_load: float
    """static rear load on the level, m g a/L [N]"""
    brake_ratio: float
    """rear brake torque per unit front torque, (1 − φ_b)/φ_b [-]"""
    wheelbase: float
    """L [m]"""
    cg_height: float
    """h [m]"""
    inertia: float
    """spin inertia J of one wheel [kg m^2]"""
    rolling_radius: float
    """R_e [m]: a wheel decelerating with the body at a spins down at a/R_e, which takes
    J·a/R_e of its brake torque and moves J·a/R_e of pitch moment forward"""
    grade: float = 0.0
    """road angle θ, uphill positive [rad] (gravity helps by g·sin θ, loads scale by cos θ)"""
    drag: float = 0.0
    """aero drag of the half car per v² [N s^2/m^2]"""


_LOAD_STEPS = np.linspace(0.1, 2.5, 25)  # × the static load: μ_peak's load grid


@lru_cache(maxsize=64)
def _peak_by_load(surface: Surface, tire: TireParams, reference_load: float
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(loads (K,), μ_peak (K, speeds)) on a grid of loads around ``reference_load``."""
    loads = reference_load * _LOAD_STEPS
    return loads, np.array([_peak_table(surface, tire, float(fz), True)[0] for fz in loads])


def _mu_at_load(table: tuple[np.ndarray, np.ndarray], fz: np.ndarray) -> np.ndarray:
    """μ_peak on the speed grid at the loads ``fz`` (one per speed), linear in load."""
    loads, mu = table
    j = np.clip(np.searchsorted(loads, fz) - 1, 0, len(loads) - 2)
    w = np.clip((fz - loads[j]) / (loads[j + 1] - loads[j]), 0.0, 1.0)
    cols = np.arange(mu.shape[1])
    return mu[j, cols] * (1.0 - w) + mu[j + 1, cols] * w


def _lock_by_load(surface: Surface, tire: TireParams, reference_load: float
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(loads (K,), μ of the locked wheel (K, speeds)): the steady-state |μ| at slip −1,
    sliding at the vehicle speed, on the grid of :func:`_peak_by_load`."""
    loads = reference_load * _LOAD_STEPS
    mu = np.array([[abs(float(mu_slip_curve(surface, -1.0, normal_load=float(fz),
                                            speed=float(v), tire=tire)))
                    for v in SPEED_GRID] for fz in loads])
    return loads, mu


def _fixed_point(step: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """a = num(a)/den(a) on the speed grid by fixed-point iteration from 0.5 g, until every
    speed moves by < 1e-12 m/s^2 (at most 100 rounds; ``step(a)`` gives (num, den)). Where
    den ≤ 0 the case has no finite bound (inf); such speeds restart the next round at 2 g."""
    a = np.full_like(SPEED_GRID, 0.5 * GRAVITY)
    for _ in range(100):
        num, den = step(a)
        a_new = np.where(den > 0.0, num / np.where(den > 0.0, den, 1.0), np.inf)
        done = np.all(~np.isfinite(a_new) | (np.abs(a_new - a) < 1e-12))
        a = a_new
        if done:
            break
        a = np.where(np.isfinite(a), a, 2.0 * GRAVITY)
    return a


def half_car_decel_limit(front: Surface, rear: Surface, tire: TireParams, car: HalfCar
                         ) -> np.ndarray:
    """a_max [m/s^2] of the half car at each speed of SPEED_GRID.

    In braking-force magnitudes B (on the body, positive when braking): a rolling wheel
    decelerating with the body at a takes τ + f_r·Fz·R_e = R_e·B + J·a/R_e of brake torque
    τ and rolling-resistance moment (the moment brakes too, :mod:`tire_env.physics.wheel`),
    so the fixed rear/front torque ratio ρ gives
    B_r = ρ·B_f + (ρ − 1)·J a/R_e² + f_r·(Fz_r − ρ·Fz_f). The body:
    m·a = B_f + B_r + P, P = m g sin θ + c_a v² (gravity uphill and aero); the loads
    Fz_f,r = Fz_f0,r0·cos θ ± ΔFz, ΔFz = ((m a − P)·h + 2 J a/R_e)/L (the pitch balance of
    body and spinning wheels about the centre of gravity). With the front at its peak,
    B_f = μ_f·Fz_f, this is linear in a (ℓ = (m h + 2J/R_e)/L):

        a·[(m − (ρ−1)J/R_e²)/(1+ρ) − (μ_f − f_r) ℓ]
            = μ_f Fz_f0 + f_r (Fz_r0 − ρ Fz_f0)/(1+ρ) − (μ_f − f_r) P h/L + P/(1+ρ)

    and with the rear at its peak, B_r = μ_r·Fz_r:

        a·[(m − (1/ρ−1)J/R_e²)·ρ/(1+ρ) + (μ_r − f_r) ℓ]
            = μ_r Fz_r0 + f_r (ρ Fz_f0 − Fz_r0)/(1+ρ) + (μ_r − f_r) P h/L + P ρ/(1+ρ).

    The smaller of the two is the most the car decelerates with both wheels rolling (the
    first axle to reach its peak bounds a fixed distribution). Braked harder, that axle's
    wheel runs past its peak to lock (a wheel beyond the peak under a steady torque is
    unstable: whatever torque a cycling wheel takes above its friction it must give back
    to spin up again, so on average the torque ratio holds); once it is locked its torque
    no longer sets its force, and the other axle can be braked up to its own peak. With
    the front locked (B_f = μ_l,f·Fz_f, sliding at the vehicle speed, and only the rear
    spinning down, so the pitch lever is (m h + J/R_e)/L):

        a·[m − (μ_l,f − μ_r)(m h + J/R_e)/L] = μ_l,f Fz_f0 + μ_r Fz_r0 − (μ_l,f − μ_r) P h/L + P

    and with the rear locked likewise with μ_f and μ_l,r. a_max is the rolling bound or
    the locked case of the axle that limits it, whichever is larger: on dry asphalt the
    locked tire gives far less than its peak and the rolling bound holds; on snow and
    ice, whose locked μ is near the peak, a front-biased car stops shorter with its
    front locked and its rear at the peak (a lock the oracle finds). μ_f,r = μ_peak(v,
    Fz_f,r) and μ_l = μ_lock(v, Fz) depend on the loads (load-sensitive tire): each case
    is iterated on μ at the loads of its a until it changes by < 1e-12 m/s^2.
    """
    m, rho = car.mass, car.brake_ratio
    j, r = car.inertia, car.rolling_radius
    f_r = tire.rolling_resistance  # the rolling wheels' moment f_r·Fz·R_e
    c, s_g = math.cos(car.grade), math.sin(car.grade)
    fz_f0, fz_r0 = car.front_load * c, car.rear_load * c
    push = m * GRAVITY * s_g + car.drag * SPEED_GRID**2
    lever = (m * car.cg_height + 2.0 * j / r) / car.wheelbase
    tab_f = _peak_by_load(front, tire, car.front_load)
    tab_r = _peak_by_load(rear, tire, car.rear_load)

    def transfer(a: np.ndarray) -> np.ndarray:
        return ((m * a - push) * car.cg_height + 2.0 * j * a / r) / car.wheelbase

    def solve(front_limits: bool) -> np.ndarray:
        def step(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            dfz = transfer(a)
            if front_limits:
                fz = np.maximum(fz_f0 + dfz, 1e-6)
                mu = _mu_at_load(tab_f, fz)
                den = (m - (rho - 1.0) * j / r**2) / (1.0 + rho) - (mu - f_r) * lever
                num = mu * fz_f0 + f_r * (fz_r0 - rho * fz_f0) / (1.0 + rho) \
                    - (mu - f_r) * push * car.cg_height / car.wheelbase + push / (1.0 + rho)
            else:
                fz = np.maximum(fz_r0 - dfz, 1e-6)
                mu = _mu_at_load(tab_r, fz)
                den = (m - (1.0 / rho - 1.0) * j / r**2) * rho / (1.0 + rho) \
                    + (mu - f_r) * lever
                num = mu * fz_r0 + f_r * (rho * fz_f0 - fz_r0) / (1.0 + rho) \
                    + (mu - f_r) * push * car.cg_height / car.wheelbase \
                    + push * rho / (1.0 + rho)
            # den ≤ 0: that axle never reaches its peak (the load it gains outruns it)
            return num, den

        return _fixed_point(step)

    def locked(front_locked: bool) -> np.ndarray:
        tab_l = _lock_by_load(front if front_locked else rear, tire,
                              car.front_load if front_locked else car.rear_load)
        lever1 = (m * car.cg_height + j / r) / car.wheelbase  # one wheel spins down

        def step(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            dfz = ((m * a - push) * car.cg_height + j * a / r) / car.wheelbase
            fz_f = np.maximum(fz_f0 + dfz, 1e-6)
            fz_r = np.maximum(fz_r0 - dfz, 1e-6)
            mu_f = _mu_at_load(tab_l if front_locked else tab_f, fz_f)
            mu_r = _mu_at_load(tab_r if front_locked else tab_l, fz_r)
            den = m - (mu_f - mu_r) * lever1
            num = mu_f * fz_f0 + mu_r * fz_r0 - (mu_f - mu_r) * push * car.cg_height \
                / car.wheelbase + push
            return num, den

        return _fixed_point(step)

    a_front = solve(True)
    if rho <= 0.0:  # without a rear brake the rear never reaches its peak, nor locks
        return np.maximum(a_front, 1e-6)
    a_rear = solve(False)
    front_limits = a_front <= a_rear
    a_roll = np.where(front_limits, a_front, a_rear)
    if front_limits.all():
        a_lock = locked(True)
    elif not front_limits.any():
        a_lock = locked(False)
    else:
        a_lock = np.where(front_limits, locked(True), locked(False))
    return np.maximum(np.maximum(a_roll, a_lock), 1e-6)


@lru_cache(maxsize=256)
def _single_limit(surface: Surface, tire: TireParams, normal_load: float, mass: float,
                  drag: float, load_transfer_gain: float) -> np.ndarray:
    """a_max of the single wheel on the speed grid (module docstring)."""
    mu_pk, _ = _peak_table(surface, tire, normal_load, True)
    return (mu_pk * normal_load + drag * SPEED_GRID**2) / (mass - mu_pk * load_transfer_gain)


@lru_cache(maxsize=256)
def _stop_table(a_max: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """D(v) = ∫₀^v u/a_max du and T(v) = ∫₀^v 1/a_max du on the speed grid."""
    am = np.asarray(a_max)
    return _cumulative(SPEED_GRID / am), _cumulative(1.0 / am)


def _wheel_mass(p: VehicleParams, fz: float, mass: float | None) -> float:
    return p.mass * fz / p.normal_load if mass is None else float(mass)


def limit_table(surface: Surface, vehicle: str | VehicleParams,
                normal_load: float | None = None, *, mass: float | None = None,
                load_transfer: bool = False, rear: Surface | None = None,
                half_car: HalfCar | None = None) -> np.ndarray:
    """a_max [m/s^2] on SPEED_GRID for the single wheel (``mass`` default: the payload
    ``m·Fz/Fz0``, the vehicle's own mass at its own load) or, with ``half_car``, for the
    half car with ``surface`` under the front wheel and ``rear`` (default the same) under
    the rear."""
    p = get_vehicle(vehicle)
    if half_car is not None:
        return _half_car_table(surface, surface if rear is None else rear, p.tire, half_car)
    fz = p.normal_load if normal_load is None else float(normal_load)
    drag = 0.5 * p.air_density * p.drag_area / p.wheels
    return _single_limit(surface, p.tire, fz, _wheel_mass(p, fz, mass), drag,
                         p.load_transfer_gain if load_transfer else 0.0)


@lru_cache(maxsize=256)
def _half_car_table(front: Surface, rear: Surface, tire: TireParams, car: HalfCar
                    ) -> np.ndarray:
    out = half_car_decel_limit(front, rear, tire, car)
    out.setflags(write=False)
    return out


def decel_limit(surface: Surface, vehicle: VehicleParams, speed: float,
                normal_load: float, *, mass: float | None = None, load_transfer: bool = False,
                rear: Surface | None = None, half_car: HalfCar | None = None) -> float:
    """a_max [m/s^2] at ``speed``, the largest deceleration the road gives this world
    (:func:`limit_table`, linear in speed between its grid points). The default single
    wheel without aero and load transfer takes the fast path μ_peak(v)·Fz/m."""
    if half_car is None and not load_transfer and vehicle.drag_area == 0.0:
        mu_pk, _ = peak_at(surface, vehicle, speed, normal_load)
        return mu_pk * normal_load / _wheel_mass(vehicle, normal_load, mass)
    tab = limit_table(surface, vehicle, normal_load, mass=mass, load_transfer=load_transfer,
                      rear=rear, half_car=half_car)
    v = min(max(float(speed), 0.0), _GRID[-1])
    return float(np.interp(v, SPEED_GRID, tab))


def ideal_stop(initial_speed: float, road: str | Surface | Road, vehicle: str | VehicleParams,
               normal_load: float | None = None, *, mass: float | None = None,
               load_transfer: bool = False, half_car: HalfCar | None = None
               ) -> tuple[float, float]:
    """(d* [m], T* [s]): distance and time of the shortest stop of this world on ``road``.

    The single wheel by default (``normal_load`` default the static load, ``mass`` the
    payload m·Fz/Fz0); with ``half_car`` the half car, whose front wheel starts at 0 and
    rear wheel at −L, each on the surface under it (a μ-jump reaches the rear L later).
    """
    p = get_vehicle(vehicle)
    rd = as_road(road)
    fz = p.normal_load if normal_load is None else float(normal_load)
    starts = list(rd.starts)
    lag = half_car.wheelbase if half_car is not None else 0.0
    # the distances (of the front wheel) at which the pair of surfaces changes
    events = sorted({st for st in starts[1:]} | {st + lag for st in starts[1:]}) \
        if half_car is not None else starts[1:]
    bounds = [0.0] + [e for e in events if e > 0.0] + [np.inf]
    v = float(initial_speed)
    x = t = 0.0
    for i in range(len(bounds) - 1):
        lo, hi = bounds[i], bounds[i + 1]
        mid = lo + 0.5 * min(hi - lo, 1.0)  # a point inside the interval
        front = rd.surface_at(mid)
        rear = rd.surface_at(max(mid - lag, 0.0)) if half_car is not None else None
        a_tab = limit_table(front, p, fz, mass=mass, load_transfer=load_transfer,
                            rear=rear, half_car=half_car)
        d_tab, t_tab = _stop_table(tuple(a_tab.tolist()))
        d_here = float(np.interp(v, SPEED_GRID, d_tab))
        t_here = float(np.interp(v, SPEED_GRID, t_tab))
        length = hi - max(lo, x)
        if d_here <= length:
            return x + d_here, t + t_here
        x = hi
        v_end = float(np.interp(d_here - length, d_tab, SPEED_GRID))
        t += t_here - float(np.interp(v_end, SPEED_GRID, t_tab))
        v = v_end
    return x, t  # pragma: no cover - the last interval is unbounded


def ideal_stopping_distance(initial_speed: float, road: str | Surface | Road,
                            vehicle: str | VehicleParams,
                            normal_load: float | None = None, **kwargs: Any) -> float:
    """d* [m]: the shortest stop of this world from ``initial_speed`` on ``road``
    (keywords of :func:`ideal_stop`)."""
    return ideal_stop(initial_speed, road, vehicle, normal_load, **kwargs)[0]


def ideal_stop_time_window(v_high: float, v_low: float, surface: Surface,
                           vehicle: str | VehicleParams, normal_load: float | None = None,
                           **kwargs: Any) -> float:
    """Shortest time [s] to brake from ``v_high`` to ``v_low`` on one surface
    (keywords of :func:`limit_table`)."""
    _, t_tab = _stop_table(tuple(limit_table(surface, vehicle, normal_load,
                                             **kwargs).tolist()))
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


_LAUNCH_SLIPS = np.concatenate([np.linspace(0.0, 0.3, 601), np.linspace(0.3, 1.0, 351)[1:]])
"""Drive slips over which :func:`launch_limit_table` looks for the best operating point."""


@lru_cache(maxsize=512)
def launch_limit_table(surface: Surface, vehicle: VehicleParams, normal_load: float,
                       body: LaunchBody | None = None, mass: float | None = None
                       ) -> np.ndarray:
    """a_max [m/s^2] on :data:`SPEED_GRID`: the largest acceleration of the driven corner
    — the best steady operating point of what the road and the motor can give together.

    At a drive slip κ the road gives the body m·a = μ(κ, v)·Fz − F_aero(v), μ the
    steady-state μ–slip curve (the only horizontal forces on the body besides aero are
    the contact shears). The wheel then turns at ω = (1 + κ)·v/R_e, where the motor's
    torque and power curve gives τ_lim(ω) = min(τ_max, P_max/ω)
    (:meth:`~tire_env.params.MotorParams.torque_limit`), and its spin balance
    J·ω̇ = τ − R_e·Fx − f_r·Fz·R_e (rolling resistance a moment on the wheel) with
    ω̇ = (1 + κ)·a/R_e leaves the body

        (m + (1 + κ)·J/R_e²)·a = τ_lim(ω)/R_e − f_r·Fz − F_aero(v).

    a_max(v) = max over κ of the lesser of the two. Both sides are bounds whether rolling
    resistance acts on the wheel or, as a drag f_r·Fz, on the body (the motor side's
    momentum loses f_r·Fz either way; the road side does not subtract it). The slip the
    force needs matters once the power limits: at the force it transmits the wheel turns
    faster than the body, so P/ω gives less than P/v, by the factor 1/(1 + κ) (more on
    a surface of low static μ, whose brush curve needs more slip for the same force). The
    motor's lag and the transients only lower what is
    reachable. What the bound does not cover is a wheel driven through slip oscillations
    (the power curve is convex in ω) or used as a flywheel; the property test in
    tests/test_traction.py checks that no controller and no random action sequence
    beats it.

    ``mass``: the corner's m [kg] (default the vehicle's; a payload carried changes it).
    ``body`` (the multibody half car, :class:`LaunchBody`): m is its mass, the grade adds
    m·g·sin θ to both sides, an undriven wheel costs its rolling resistance and spin-up
    (J/R_e²) on both, every driven wheel gives at most its share and its motor's curve.
    The loads are the static ones; load transfer under acceleration takes load off the
    front wheel, so the bound stays one (loose by μ·h/L of the front wheel's share, ~4 %
    on snow).
    """
    tire = vehicle.tire
    if body is None:
        body = LaunchBody(mass=vehicle.mass if mass is None else float(mass),
                          driven_load=float(normal_load))
    m, fz, n_d = body.mass, body.driven_load, body.driven_wheels
    per_wheel = fz / n_d
    j = vehicle.wheel.inertia
    f_r = tire.rolling_resistance
    grade_force = m * GRAVITY * math.sin(math.atan(body.grade / 100.0))
    motor = vehicle.motor
    k = _LAUNCH_SLIPS
    out = np.empty_like(SPEED_GRID)
    for i, v in enumerate(SPEED_GRID):
        r_e = float(effective_radius(per_wheel, v, tire))
        drag = 0.5 * vehicle.air_density * vehicle.drag_area / vehicle.wheels \
            * (n_d + body.free_wheels) * v * v
        free = body.free_wheels * j / (r_e * r_e)
        mu = mu_slip_curve(surface, k, normal_load=per_wheel, speed=float(v), tire=tire)
        a_road = (mu * fz - drag - grade_force - f_r * body.free_load) / (m + free)
        omega = (1.0 + k) * v / r_e
        tau = np.minimum(motor.max_torque, motor.max_power / np.maximum(omega, 1e-9))
        a_motor = (n_d * tau / r_e - f_r * (fz + body.free_load) - drag - grade_force) \
            / (m + free + n_d * (1.0 + k) * j / (r_e * r_e))
        out[i] = float(np.max(np.minimum(a_road, a_motor)))
    out.setflags(write=False)
    return out


def launch_limit(surface: Surface, vehicle: VehicleParams, speed: Any, normal_load: float,
                 body: LaunchBody | None = None, mass: float | None = None) -> Any:
    """a_max [m/s^2] at ``speed`` (a float or an array) on ``surface``
    (:func:`launch_limit_table`, interpolated in speed)."""
    tab = launch_limit_table(surface, vehicle, float(normal_load), body,
                             None if mass is None else float(mass))
    out = np.interp(np.asarray(speed, dtype=float), SPEED_GRID, tab)
    return float(out) if np.ndim(out) == 0 else out


@lru_cache(maxsize=256)
def _launch_table(surface: Surface, vehicle: VehicleParams, normal_load: float,
                  body: LaunchBody | None = None, mass: float | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(a_max, T(v) = ∫₀^v du/a_max, D(v) = ∫₀^v u du/a_max) on :data:`LAUNCH_GRID`;
    T and D are +inf from the first speed the corner cannot accelerate past."""
    a_max = np.interp(LAUNCH_GRID, SPEED_GRID,
                      launch_limit_table(surface, vehicle, normal_load, body, mass))
    with np.errstate(divide="ignore"):
        inv = np.where(a_max > 0.0, 1.0 / np.maximum(a_max, 1e-300), np.inf)
    du = np.diff(LAUNCH_GRID)
    t_tab = np.concatenate([[0.0], np.cumsum(0.5 * (inv[1:] + inv[:-1]) * du)])
    # u/a_max: +inf where the corner cannot accelerate, at rest too (not 0·inf = NaN)
    u_inv = np.where(np.isinf(inv), np.inf, LAUNCH_GRID * np.where(np.isinf(inv), 0.0, inv))
    d_tab = np.concatenate([[0.0], np.cumsum(0.5 * (u_inv[1:] + u_inv[:-1]) * du)])
    for arr in (a_max, t_tab, d_tab):
        arr.setflags(write=False)
    return a_max, t_tab, d_tab


def ideal_launch(initial_speed: float, target_speed: float, road: str | Surface | Road,
                 vehicle: str | VehicleParams, normal_load: float | None = None,
                 body: LaunchBody | None = None, mass: float | None = None
                 ) -> tuple[float, float]:
    """(T* [s], D* [m]): time and distance of the quickest launch of this driven corner
    from ``initial_speed`` to ``target_speed`` on ``road``, accelerating at
    :func:`launch_limit` of the surface under the wheel all the way.

    ``body``: the multibody half car (:class:`LaunchBody`; default the quasi-static
    corner, of mass ``mass``, default the vehicle's). Accelerating at the limit everywhere is the quickest launch also across μ-jumps: it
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
        _, t_tab, d_tab = _launch_table(surf, p, fz, body,
                                        None if mass is None else float(mass))
        t0, d0 = float(np.interp(v, LAUNCH_GRID, t_tab)), float(np.interp(v, LAUNCH_GRID, d_tab))
        t_end, d_end = float(np.interp(v_t, LAUNCH_GRID, t_tab)), \
            float(np.interp(v_t, LAUNCH_GRID, d_tab))
        if not math.isfinite(t_end):
            up = f" up a {body.grade:g} % grade" if body is not None and body.grade > 0 else ""
            raise ValueError(f"the corner cannot accelerate to target_speed={v_t:g} m/s on "
                             f"{surf.name}{up} (its friction or motor limit is used up by "
                             f"rolling resistance, aero{' and the grade' if up else ''} "
                             f"before that)")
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
                      normal_load: float | None = None, body: LaunchBody | None = None,
                      mass: float | None = None) -> float:
    """T* [s]: the quickest launch of this corner on ``road`` (:func:`ideal_launch`)."""
    return ideal_launch(initial_speed, target_speed, road, vehicle, normal_load, body,
                        mass)[0]


def ideal_distance_uniform(initial_speed: float, mu_peak: float) -> float:
    """v₀²/(2g·μ_peak) [m] for a speed-independent peak (single wheel, no aero)."""
    return initial_speed**2 / (2.0 * GRAVITY * mu_peak)
