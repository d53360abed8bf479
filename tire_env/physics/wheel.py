"""Single-wheel longitudinal dynamics: body, wheel spin, tire transient, actuators.

Equations (docs/physics.md; signs of docs/environments.md "Units and signs": forces on the
body positive forward, braking Fx < 0), one corner of mass m and spin inertia J:

    m·v̇  = Fx − F_aero                                  (body)
    J·ω̇  = τ_drive − τ_brake·sgn(ω) − R_e·Fx − M_rr     (wheel; the brake is Coulomb friction)
    u̇    = V_s − max(|v|, v_ε)·u/σ_κ                    (tire contact deflection, see tire.py)

with Fx = μ(u/σ_κ)·Fz from the brush model. On a flat road every horizontal force on the
body is contact shear, bounded by μ·Fz. Rolling resistance is the tire's hysteresis: the
normal pressure shifts ahead of the contact centre by e = f_r·R_e, a moment
M_rr = f_r·Fz·R_e on the wheel against its rolling (Wong 2008, *Theory of Ground
Vehicles*, 4th ed., §1.2 "Rolling resistance of tires"; Gillespie 1992, *Fundamentals of
Vehicle Dynamics*, ch. 4 "Road loads"), not a force on the body: it slows the wheel, and
the tire's shear then slows the body, so a free wheel coasts down at f_r·Fz/(m + J/R_e²). The moment fades linearly to 0
below the rolling speed ROLLING_SPEED (at standstill it is 0, and a locked, sliding tire,
ω = 0, has none); :func:`tire_env.core.wheel.rolling_moment`.

Integration (fixed step dt, default 1 ms): semi-implicit Euler — the force from the
current deflection, then v and ω, then u from the new speeds with its relaxation term
implicit, which keeps the stiff tire–wheel loop stable from 60 m/s to standstill. The
brake acts as Coulomb friction resolved within the step: if its impulse τ_b·dt can stop
the wheel, the wheel stops and is held, so a brake never spins a wheel backwards. The
body cannot reverse either: a step that would take v below zero ends at v = 0 and its
distance is the exact v²/(2|a|) of that step. The actuators are first-order lags,
discretised exactly, the brake's with separate rate limits while it builds and while it
dumps (:class:`~tire_env.params.BrakeParams`).

The step is written once, as the scalar kernels of :mod:`tire_env.core.wheel` (compiled
with numba); this module holds the model's constants, the state types and the
numpy-facing :func:`step` (one wheel of floats or a batch of arrays), :func:`simulate` and
:func:`simulate_batch`. The single env, the vector env and the multibody world call the
same kernels.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from tire_env._validation import check_real
from tire_env.core import wheel as kw
from tire_env.core.layout import (
    FRICTION_FIELDS,
    TIRE_FIELDS,
    WHEEL_FIELDS,
    friction_constants,
    tire_constants,
)
from tire_env.params import VehicleParams, get_vehicle
from tire_env.physics.tire import SPEED_EPS, Friction, contact_half_length, effective_radius
from tire_env.surfaces import Road, as_road


class WheelState(NamedTuple):
    """State of one corner (floats) or of a batch (arrays of equal shape)."""

    v: Any
    """forward speed of the body [m/s], ≥ 0"""
    omega: Any
    """wheel spin speed [rad/s]"""
    u: Any
    """longitudinal contact deflection of the tire [m]"""
    brake: Any
    """actual brake torque [N m], ≥ 0"""
    drive: Any
    """actual drive torque [N m]"""
    x: Any
    """travelled distance [m]"""
    ax: Any
    """body acceleration over the last step [m/s^2]"""
    angle: Any
    """wheel rotation angle since the start [rad] (what an encoder reads)"""


class WheelOutputs(NamedTuple):
    """Forces and derived quantities of the step that produced a state."""

    fz: Any
    """normal load [N]"""
    fx: Any
    """longitudinal tire force on the body [N] (braking < 0)"""
    mu: Any
    """signed utilised friction Fx/Fz [-]"""
    slip: Any
    """slip κ = (R_e ω − v)/max(v, v_ε) after the step [-]"""
    half_length: Any
    """contact half-length a [m]"""
    wheel_torque: Any
    """net torque the drive and brake actually put on the wheel [N m] (torque sensor)"""
    rolling_radius: Any
    """effective rolling radius R_e [m]"""


class WheelModel(NamedTuple):
    """The constants the step needs, taken once from a :class:`VehicleParams`."""

    mass: Any
    inertia: float
    normal_load: Any
    load_transfer_gain: float
    drag_coef: float
    tire: Any
    brake_max: float
    brake_time_constant: float
    brake_rate: float
    brake_dump_rate: float
    motor_max: float
    motor_power: float
    motor_time_constant: float

    @classmethod
    def from_vehicle(cls, vehicle: str | VehicleParams, *, load_transfer: bool = False,
                     normal_load: Any = None, mass: Any = None) -> WheelModel:
        """Build from a preset name or params; ``normal_load`` overrides the static load
        and ``mass`` the wheel's mass (default: the vehicle's share m)."""
        p = get_vehicle(vehicle)
        fz0 = p.normal_load if normal_load is None else normal_load
        return cls(
            mass=p.mass if mass is None else mass, inertia=p.wheel.inertia, normal_load=fz0,
            load_transfer_gain=p.load_transfer_gain if load_transfer else 0.0,
            drag_coef=0.5 * p.air_density * p.drag_area / p.wheels, tire=p.tire,
            brake_max=p.brake.max_torque, brake_time_constant=p.brake.time_constant,
            brake_rate=p.brake.rate_limit, brake_dump_rate=p.brake.dump_rate,
            motor_max=p.motor.max_torque,
            motor_power=p.motor.max_power, motor_time_constant=p.motor.time_constant,
        )


def initial_state(speed: Any, model: WheelModel, *, omega: Any = None) -> WheelState:
    """Free rolling at ``speed``: R_e·ω = v, no deflection, actuators at rest."""
    zero = speed * 0.0
    if omega is None:
        omega = speed / effective_radius(model.normal_load + zero, speed, model.tire)
    return WheelState(v=speed + zero, omega=omega + zero, u=zero, brake=zero, drive=zero,
                      x=zero, ax=zero, angle=zero)


def contact_damping(model: WheelModel, dt: float) -> Any:
    """τ_c [s], the low-speed damping of the tire–wheel mode.

    The carcass (stiffness k_x) between the rim and a patch that adheres is a spring on
    the wheel's inertia and the body's mass, Ω² = k_x (R²/J + 1/m) (≈ 215 rad/s for the
    car); its only damping in the relaxation model is |v|/σ_κ, which vanishes toward
    standstill. There a wheel released from a slide rings past rolling and back, and a
    braked wheel turns backwards. The carcass's own damping c_x = τ_c·k_x (Pacejka 2012,
    §7.2, the force k_x·u + c_x·u̇) is added at low speed: the force sees the slip
    (u + τ_c·w(v)·u̇)/σ_κ, u̇ = V_s − max(|v|, v_ε)·u/σ_κ, with w = 1 − 3s² + 2s³,
    s = min(|v|/LOW_SPEED, 1). It damps only the transient (u̇ = 0 in steady state, so
    the μ–slip curve is unchanged): critically at rest (τ_c = 2/Ω), not at all above
    LOW_SPEED, and capped at 0.5/(Ω² dt) so that the explicit force stays stable at
    coarse physics steps.
    """
    tire = model.tire
    omega2 = tire.carcass_stiffness * (tire.radius * tire.radius / model.inertia
                                       + 1.0 / np.asarray(model.mass, dtype=float))
    return np.minimum(2.0 / np.sqrt(omega2), 0.5 / (omega2 * dt))


def _lag_factor(time_constant: float, dt: float) -> float:
    """1 − exp(−dt/T) of an exact first-order lag, −1 for none (T = 0)."""
    return 1.0 - math.exp(-dt / time_constant) if time_constant > 0.0 else -1.0


_CONSTANTS: dict[tuple[int, float], tuple[WheelModel, np.ndarray]] = {}


def wheel_constants(model: WheelModel, dt: float) -> np.ndarray:
    """The constants vector of (model, dt) the kernels read
    (:data:`tire_env.core.layout.WHEEL_FIELDS`): one vector, or one row per wheel when
    the model's mass or static load are arrays. Vectors of float models are cached."""
    scalar = np.ndim(model.mass) == 0 and np.ndim(model.normal_load) == 0
    if scalar:
        hit = _CONSTANTS.get((id(model), dt))
        if hit is not None and hit[0] is model:
            return hit[1]
    wheel = (model.normal_load, model.load_transfer_gain, model.brake_max,
             _lag_factor(model.brake_time_constant, dt), model.brake_rate * dt,
             model.brake_dump_rate * dt, model.motor_max, model.motor_power,
             _lag_factor(model.motor_time_constant, dt), model.drag_coef, model.mass,
             model.inertia, contact_damping(model, dt), dt, 0.5 * dt)
    cols = np.broadcast_arrays(*(np.asarray(x, dtype=np.float64) for x in wheel))
    tire = np.broadcast_to(tire_constants(model.tire), cols[0].shape + (len(TIRE_FIELDS),))
    c = np.ascontiguousarray(np.concatenate([tire, np.stack(cols, axis=-1)], axis=-1))
    if scalar:
        if len(_CONSTANTS) >= 64:
            _CONSTANTS.clear()
        _CONSTANTS[(id(model), dt)] = (model, c)
    return c


def step(s: WheelState, brake_cmd: Any, drive_cmd: Any, model: WheelModel, f: Friction,
         dt: float, normal_load: Any = None) -> tuple[WheelState, WheelOutputs]:
    """Advance one physics step of the quasi-static world (the kernel
    :func:`tire_env.core.wheel.substep`), for one wheel of floats or a batch of arrays.

    Args:
        s: state before the step.
        brake_cmd: commanded brake torque [N m] (clipped to [0, τ_max]).
        drive_cmd: commanded drive torque [N m] (clipped to the motor's torque and power).
        model: vehicle constants (:meth:`WheelModel.from_vehicle`).
        f: friction of the surface under the wheel (a Surface or arrays of its fields).
        dt: physics step [s].
        normal_load: Fz [N] imposed from outside; default the quasi-static load, static
            minus load transfer from the last step's acceleration.

    Returns:
        (state after the step, forces of the step): floats for a float state, else
        arrays of the batch's shape.
    """
    if np.ndim(s.v) == 0:
        fz_in = -1.0 if normal_load is None else float(normal_load)
        (v, w, u, brake, drive, x, ax, angle, fz, fx, mu, a, torque, r_e) = kw.substep(
            *map(float, s), float(brake_cmd), float(drive_cmd), fz_in,
            wheel_constants(model, dt), _friction_vector(f))
        slip = (r_e * w - v) / (v if v > SPEED_EPS else SPEED_EPS)
        return (WheelState(v, w, u, brake, drive, x, ax, angle),
                WheelOutputs(fz, fx, mu, slip, a, torque, r_e))
    shape = np.shape(s.v)
    n = int(np.prod(shape))
    st = np.stack([np.broadcast_to(np.asarray(x, dtype=np.float64), shape).reshape(n)
                   for x in s])
    out = np.empty((len(WheelOutputs._fields), n))
    c = wheel_constants(model, dt).reshape(-1, len(WHEEL_FIELDS))
    fc = friction_constants(f).reshape(-1, len(FRICTION_FIELDS))
    fz_in = np.full(n, -1.0) if normal_load is None else normal_load
    kw.advance_batch(st, out, np.broadcast_to(c, (n, c.shape[1])),
                     np.broadcast_to(fc, (n, fc.shape[1])), _flat(brake_cmd, shape),
                     _flat(drive_cmd, shape), _flat(fz_in, shape), 1, _NO_BATCH_ROWS)
    return (WheelState._make(r.reshape(shape) for r in st),
            WheelOutputs._make(r.reshape(shape) for r in out))


def _flat(x: Any, shape: tuple[int, ...]) -> np.ndarray:
    return np.ascontiguousarray(np.broadcast_to(np.asarray(x, dtype=np.float64), shape)
                                ).reshape(-1)


_FRICTION: dict[int, tuple[Any, np.ndarray]] = {}


def _friction_vector(f: Friction) -> np.ndarray:
    """:func:`~tire_env.core.layout.friction_constants` of one surface, cached per object
    (surfaces are frozen; a tuple of arrays is not cached)."""
    if isinstance(f, tuple):
        return friction_constants(f).reshape(-1)
    hit = _FRICTION.get(id(f))
    if hit is not None and hit[0] is f:
        return hit[1]
    vec = friction_constants(f).reshape(-1)
    if len(_FRICTION) >= 256:
        _FRICTION.clear()
    _FRICTION[id(f)] = (f, vec)
    return vec


_NO_BATCH_ROWS = np.zeros((5, 0, 0))


# --- simulate ------------------------------------------------------------------------------

Torque = float | Callable[[float, WheelState], float]

TRACE_KEYS = ("t", "speed", "wheel_speed", "slip", "normal_load", "friction_force", "mu",
              "distance", "brake_torque", "drive_torque", "wheel_torque", "contact_length",
              "acceleration")


def _torque_fn(name: str, torque: Any) -> Callable[[float, WheelState], Any]:
    if callable(torque):
        return torque
    if isinstance(torque, np.ndarray) and torque.ndim > 0:
        arr = torque.astype(float)
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must be finite")
        return lambda t, s: arr
    value = check_real(name, torque)
    return lambda t, s: value


def _check_command(name: str, value: Any, t: float) -> None:
    if not np.all(np.isfinite(value)):
        raise ValueError(f"{name} returned a non-finite torque {value!r} at t={t:g} s")


def simulate(vehicle: str | VehicleParams, road: Any, initial_speed: float,
             brake_torque: Torque, *, drive_torque: Torque = 0.0, dt: float = 1e-3,
             t_max: float = 30.0, load_transfer: bool = False, stop_at_rest: bool = True,
             initial_omega: float | None = None) -> dict[str, np.ndarray]:
    """Run one corner on a road until it is at rest (or ``t_max``).

    Args:
        vehicle: preset name or :class:`VehicleParams`.
        road: surface name, :class:`Surface` (uniform road) or :class:`Road`.
        initial_speed: v₀ [m/s], free rolling.
        brake_torque: commanded brake torque [N m], a number or ``f(t, state)``.
        drive_torque: commanded drive torque [N m], a number or ``f(t, state)``.
        dt: physics step [s].
        t_max: time limit [s].
        load_transfer: quasi-static front-wheel load transfer (off: the paper's model).
        stop_at_rest: end at the step where v reaches 0 and the wheel is still.
        initial_omega: wheel speed at t = 0 [rad/s] (default: free rolling).

    Returns:
        Equal-length arrays keyed by :data:`TRACE_KEYS`; index 0 is the initial state.
    """
    model = WheelModel.from_vehicle(vehicle, load_transfer=load_transfer)
    rd = as_road(road)
    v0 = check_real("initial_speed", initial_speed, 0.0, 100.0)
    dt = check_real("dt", dt, 0.0, 0.01, low_open=True)
    t_max = check_real("t_max", t_max, 0.0, 3600.0, low_open=True)
    brake_fn = _torque_fn("brake_torque", brake_torque)
    drive_fn = _torque_fn("drive_torque", drive_torque)
    w0 = None if initial_omega is None else check_real("initial_omega", initial_omega)
    s = initial_state(v0, model, omega=w0)
    return _run(s, model, [rd], brake_fn, drive_fn, dt, t_max, stop_at_rest, batch=False)


def simulate_batch(vehicle: str | VehicleParams, roads: list[Any], initial_speeds: Any,
                   brake_torque: Any, *, drive_torque: Any = 0.0, dt: float = 1e-3,
                   t_max: float = 30.0, load_transfer: bool = False,
                   stop_at_rest: bool = True) -> list[dict[str, np.ndarray]]:
    """N scenarios stepped at once with the same functions as :func:`simulate`.

    ``roads`` holds one road per scenario; ``brake_torque`` and ``drive_torque`` are
    arrays of N commands, numbers, or ``f(t, state)`` returning N commands. Returns one
    trace per scenario, each cut where that scenario came to rest, equal to the one
    :func:`simulate` gives for it alone.
    """
    model = WheelModel.from_vehicle(vehicle, load_transfer=load_transfer)
    rds = [as_road(r) for r in roads]
    v0 = np.asarray(initial_speeds, dtype=float)
    if v0.ndim != 1 or len(v0) != len(rds) or len(rds) == 0:
        raise ValueError(f"initial_speeds must be a 1-D array of len(roads)={len(rds)} speeds")
    for i, v in enumerate(v0):
        check_real(f"initial_speeds[{i}]", v, 0.0, 100.0)
    dt = check_real("dt", dt, 0.0, 0.01, low_open=True)
    t_max = check_real("t_max", t_max, 0.0, 3600.0, low_open=True)
    s = initial_state(v0, model)
    return _run(s, model, rds, _torque_fn("brake_torque", brake_torque),
                _torque_fn("drive_torque", drive_torque), dt, t_max, stop_at_rest, batch=True)


class _FrictionArrays(NamedTuple):
    mu_static: np.ndarray
    mu_kinetic: np.ndarray
    mu_sliding: np.ndarray
    stribeck_speed: np.ndarray


def _friction(roads: list[Road], x: Any, batch: bool) -> Friction:
    if not batch:
        return roads[0].surface_at(x)
    surfs = [r.surface_at(xi) for r, xi in zip(roads, x, strict=True)]
    return _FrictionArrays(*(np.array([getattr(sf, k) for sf in surfs])
                             for k in _FrictionArrays._fields))


def _run(s: WheelState, model: WheelModel, roads: list[Road], brake_fn: Callable,
         drive_fn: Callable, dt: float, t_max: float, stop_at_rest: bool,
         batch: bool) -> Any:
    n_steps = int(math.ceil(t_max / dt - 1e-9))
    rows: list[tuple] = []
    fz0 = model.normal_load + 0.0 * s.v
    a0 = contact_half_length(fz0, s.v, model.tire)
    r0 = effective_radius(fz0, s.v, model.tire)
    zero = 0.0 * s.v
    rows.append((0.0, s.v, s.omega, (r0 * s.omega - s.v) / np.maximum(s.v, SPEED_EPS), fz0,
                 zero, zero, s.x, s.brake, s.drive, zero, 2.0 * a0, zero))
    done = np.zeros(np.shape(s.v), dtype=bool)
    stop_index = np.full(np.shape(s.v), n_steps, dtype=int)
    for k in range(1, n_steps + 1):
        t = (k - 1) * dt
        b = brake_fn(t, s)
        d = drive_fn(t, s)
        _check_command("brake_torque", b, t)
        _check_command("drive_torque", d, t)
        s, o = step(s, b, d, model, _friction(roads, s.x, batch), dt)
        rows.append((k * dt, s.v, s.omega, o.slip, o.fz, o.fx, o.mu, s.x, s.brake, s.drive,
                     o.wheel_torque, 2.0 * o.half_length, s.ax))
        if stop_at_rest:
            at_rest = (np.asarray(s.v) <= 0.0) & (np.abs(np.asarray(s.omega)) <= 1e-6)
            newly = at_rest & ~done
            stop_index = np.where(newly, k, stop_index)
            done |= at_rest
            if np.all(done):
                break
    cols = [np.array(c, dtype=float) for c in zip(*rows, strict=True)]
    if not batch:
        return dict(zip(TRACE_KEYS, cols, strict=True))
    out = []
    for i in range(len(roads)):
        n = int(stop_index[i]) + 1
        out.append({key: (col[:n] if col.ndim == 1 else col[:n, i])
                    for key, col in zip(TRACE_KEYS, cols, strict=True)})
    return out
