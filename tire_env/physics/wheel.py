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
ω = 0, has none); :func:`rolling_moment`.

Integration (fixed step dt, default 1 ms): semi-implicit Euler — the force from the
current deflection, then v and ω, then u from the new speeds with its relaxation term
implicit, which keeps the stiff tire–wheel loop stable from 60 m/s to standstill. The
brake acts as Coulomb friction resolved within the step: if its impulse τ_b·dt can stop
the wheel, the wheel stops and is held, so a brake never spins a wheel backwards. The
body cannot reverse either: a step that would take v below zero ends at v = 0 and its
distance is the exact v²/(2|a|) of that step. The actuators are first-order lags,
discretised exactly, the brake's with separate rate limits while it builds and while it
dumps (:class:`~tire_env.params.BrakeParams`).

Everything is a pure function of (state, input, model, dt) that broadcasts over a
leading batch axis and also runs on plain floats (see ``_ops``); the single env, the
vector env and :func:`simulate` call the same functions.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from tire_env._validation import check_real
from tire_env.params import VehicleParams, get_vehicle
from tire_env.physics._ops import FLOAT, ops_for
from tire_env.physics.tire import (
    _TINY,
    SPEED_EPS,
    Friction,
    adhesion_parameter,
    brush_mu_at,
    contact_geometry,
    contact_half_length,
    effective_radius,
    relaxation_length,
    slip_stiffness,
)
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


ROLLING_SPEED = 0.1
"""[m/s]: below this rolling speed R_e·|ω| the rolling-resistance moment fades linearly to
0 (:func:`rolling_moment`); small beside every speed a stop is judged at, and large
enough that the moment, a damper of f_r·Fz·R_e²/ROLLING_SPEED on the spin there, stays
stable at the coarsest physics step (dt·f_r·Fz·R_e²/(ROLLING_SPEED·J) ≈ 0.003 for the
car, 0.3 for the robot at 10 ms)."""


def rolling_moment(fz: Any, omega: Any, r_e: Any, f_r: Any) -> Any:
    """M_rr = f_r·Fz·R_e·clip(R_e·ω/ROLLING_SPEED, −1, 1) [N m], the rolling-resistance
    moment against the wheel's rolling (module docstring): the full f_r·Fz·R_e while it
    rolls, linearly to 0 at standstill, none on a locked wheel."""
    xp = ops_for(omega)
    return f_r * fz * r_e * xp.clip(r_e * omega / ROLLING_SPEED, -1.0, 1.0)


def initial_state(speed: Any, model: WheelModel, *, omega: Any = None) -> WheelState:
    """Free rolling at ``speed``: R_e·ω = v, no deflection, actuators at rest."""
    zero = speed * 0.0
    if omega is None:
        omega = speed / effective_radius(model.normal_load + zero, speed, model.tire)
    return WheelState(v=speed + zero, omega=omega + zero, u=zero, brake=zero, drive=zero,
                      x=zero, ax=zero, angle=zero)


def _lag(actual: Any, command: Any, time_constant: float, dt: float) -> Any:
    """Exact step of a first-order lag toward a held command."""
    if time_constant <= 0.0:
        return command
    return actual + (command - actual) * (1.0 - math.exp(-dt / time_constant))


def actuators(brake: Any, drive: Any, brake_cmd: Any, drive_cmd: Any, omega: Any,
              model: WheelModel, dt: float) -> tuple[Any, Any]:
    """Brake and drive torques after one step: first-order lags (exact), the brake's rise
    limited to its build rate and its fall to its dump rate, commands clipped to
    [0, τ_max] (brake) and to the motor's torque and power (drive)."""
    xp = ops_for(brake)
    b_cmd = xp.clip(brake_cmd, 0.0, model.brake_max)
    b_step = _lag(brake, b_cmd, model.brake_time_constant, dt) - brake
    brake_new = brake + xp.clip(b_step, -model.brake_dump_rate * dt, model.brake_rate * dt)
    d_max = xp.minimum(model.motor_max, model.motor_power / xp.maximum(abs(omega), 1e-3))
    drive_new = _lag(drive, xp.clip(drive_cmd, -d_max, d_max), model.motor_time_constant, dt)
    return brake_new, drive_new


class TireForces(NamedTuple):
    """The brush tire's output at one instant (see :func:`tire_forces`)."""

    fx: Any
    """longitudinal force on the body [N]"""
    mu: Any
    """Fx/Fz [-]"""
    half_length: Any
    """contact half-length a [m]"""
    rolling_radius: Any
    """R_e [m]"""
    relaxation: Any
    """relaxation length σ_κ [m]"""
    slide_braking: Any
    """deflection at which the whole patch slides, braking: −σ_κ/(1 + θ) [m] (< 0)"""
    slide_driving: Any
    """the same, driving: σ_κ/(θ − 1) [m] (> 0; very large when θ ≤ 1)"""


LOW_SPEED = 5.0
"""[m/s]: the contact damping of :func:`contact_damping` fades out between 0 and this speed."""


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
    xp = ops_for(model.mass)
    tire = model.tire
    omega2 = tire.carcass_stiffness * (tire.radius * tire.radius / model.inertia
                                       + 1.0 / model.mass)
    return xp.minimum(2.0 / xp.sqrt(omega2), 0.5 / (omega2 * dt))


def tire_forces(v: Any, omega: Any, u: Any, fz: Any, tire: Any, f: Friction,
                damping: Any = 0.0) -> TireForces:
    """Fx from the transient slip κ' = u/σ_κ (damped at low speed by ``damping`` τ_c, see
    :func:`contact_damping`); one contact half-length sets stiffness, relaxation length
    and the patch the sensor sees."""
    xp = ops_for(fz)
    a, r_e = contact_geometry(fz, v, tire)
    cx = slip_stiffness(a, tire, f.stiffness_factor)
    sigma = relaxation_length(cx, tire)
    vs = r_e * omega - v
    av = abs(v)
    sp = xp.minimum(av / LOW_SPEED, 1.0)
    win = 1.0 - sp * sp * (3.0 - 2.0 * sp)
    u_rate = vs - xp.maximum(av, SPEED_EPS) * u / sigma
    theta = adhesion_parameter(cx, fz, f)
    mu = brush_mu_at((u + damping * win * u_rate) / sigma, theta, vs, f)
    return TireForces(fx=mu * fz, mu=mu, half_length=a, rolling_radius=r_e, relaxation=sigma,
                      slide_braking=-sigma / (1.0 + theta),
                      slide_driving=sigma / xp.maximum(theta - 1.0, _TINY))


def spin_update(omega: Any, drive: Any, brake: Any, fx: Any, r_e: Any, inertia: Any,
                dt: float, m_rr: Any = 0.0) -> tuple[Any, Any]:
    """Wheel speed after one step and the net torque drive and brake put on the wheel
    (what a torque sensor at the hub reads: the rolling-resistance moment ``m_rr``, which
    acts at the road, is not in it).

    J·ω̇ = τ_drive − τ_brake·sgn(ω) − R_e·Fx − M_rr, with the brake as Coulomb friction
    resolved within the step: if its impulse can stop the wheel, the wheel stops and is
    held.
    """
    xp = ops_for(omega)
    w_free = omega + dt * (drive - r_e * fx - m_rr) / inertia
    w_cap = dt * brake / inertia
    w_new = xp.where(abs(w_free) <= w_cap, 0.0 * w_free, w_free - xp.copysign(w_cap, w_free))
    return w_new, inertia * (w_new - omega) / dt + r_e * fx + m_rr


def deflection_update(u: Any, v: Any, omega: Any, r_e: Any, sigma: Any, dt: float,
                      lower: Any, upper: Any) -> Any:
    """Tire deflection after one step, u̇ = V_s − max(|v|, v_ε)·u/σ_κ, with the new speeds
    and the relaxation term implicit (stable at any speed), kept within [lower, upper], the
    deflections at which the whole patch slides (:class:`TireForces`).

    Beyond those the brush force no longer depends on u (the patch slides at μ_k), so the
    bound leaves every force unchanged; what it removes is deflection the real carcass
    cannot hold: without it a locked slide winds u up to −σ_κ, several times the elastic
    deflection at full sliding, and that stored energy spins a wheel released near
    standstill forward past rolling and then backwards against its brake.
    """
    xp = ops_for(u)
    u_new = (u + dt * (r_e * omega - v)) / (1.0 + dt * xp.maximum(abs(v), SPEED_EPS) / sigma)
    return xp.clip(u_new, lower, upper)


def step(s: WheelState, brake_cmd: Any, drive_cmd: Any, model: WheelModel, f: Friction,
         dt: float, normal_load: Any = None) -> tuple[WheelState, WheelOutputs]:
    """Advance one physics step of the quasi-static world.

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
        (state after the step, forces of the step).
    """
    xp = ops_for(s.v)
    if xp is FLOAT:
        return step_float(s, brake_cmd, drive_cmd, model, f, dt, normal_load)
    tire = model.tire
    v, w = s.v, s.omega
    if normal_load is None:
        fz = xp.maximum(model.normal_load - model.load_transfer_gain * s.ax, 0.0)
    else:
        fz = normal_load

    brake, drive = actuators(s.brake, s.drive, brake_cmd, drive_cmd, w, model, dt)
    tf = tire_forces(v, w, s.u, fz, tire, f, contact_damping(model, dt))
    r_e = tf.rolling_radius

    # Body: the contact shear and aero (rolling resistance is a moment on the wheel).
    ax = (tf.fx - model.drag_coef * v * v) / model.mass
    v_raw = v + dt * ax
    v_new = xp.maximum(v_raw, 0.0)
    # A step that would reverse the body ends at rest, its distance the exact v²/(2|a|).
    dx = xp.where(v_raw < 0.0, v * v / (2.0 * xp.maximum(-ax, 1e-12)), 0.5 * dt * (v + v_new))

    m_rr = rolling_moment(fz, w, r_e, tire.rolling_resistance)
    w_new, torque = spin_update(w, drive, brake, tf.fx, r_e, model.inertia, dt, m_rr)
    u_new = deflection_update(s.u, v_new, w_new, r_e, tf.relaxation, dt, tf.slide_braking,
                              tf.slide_driving)

    slip = (r_e * w_new - v_new) / xp.maximum(v_new, SPEED_EPS)
    state = WheelState(v=v_new, omega=w_new, u=u_new, brake=brake, drive=drive, x=s.x + dx,
                       ax=(v_new - v) / dt, angle=s.angle + 0.5 * dt * (w + w_new))
    return state, WheelOutputs(fz=fz, fx=tf.fx, mu=tf.mu, slip=slip,
                               half_length=tf.half_length, wheel_torque=torque,
                               rolling_radius=r_e)


# --- the float path, fused ---------------------------------------------------------------
#
# One wheel steps ten physics steps per control step, and the per-call overhead of the
# functions above (and of ``ops_for`` in each) dominates their few float operations. The
# same operations, in the same order (so the results are bit-identical to :func:`step` on
# floats), inlined into one function with the step's constants computed once per
# (model, dt). tests/test_physics.py holds this path equal to the array path.


class _FloatConstants(NamedTuple):
    normal_load: Any
    load_transfer_gain: float
    brake_max: float
    brake_lag: float  # 1 − exp(−dt/T_b), or −1 for no lag
    brake_rate: float  # build rate limit · dt
    brake_dump: float  # dump rate limit · dt
    motor_max: float
    motor_power: float
    motor_lag: float  # 1 − exp(−dt/T_m), or −1 for no lag
    stiffness: float  # k_z(0) at the inflation pressure
    speed_stiffening: float
    d_max: float  # 0.9 R
    two_r: float  # 2 R
    radius: float
    shape: float
    two_cp: float  # 2 c_p
    carcass: float
    rolling_resistance: float
    drag_coef: float
    mass: Any
    inertia: float
    half_dt: float
    damping: float  # τ_c, contact_damping(model, dt)


def _lag_factor(time_constant: float, dt: float) -> float:
    return 1.0 - math.exp(-dt / time_constant) if time_constant > 0.0 else -1.0


_CONSTANTS: dict[tuple[int, float], tuple[WheelModel, _FloatConstants]] = {}


def float_constants(model: WheelModel, dt: float) -> _FloatConstants:
    """The constants :func:`step_float` needs, computed once per (model, dt)."""
    hit = _CONSTANTS.get((id(model), dt))
    if hit is not None and hit[0] is model:
        return hit[1]
    tire = model.tire
    c = _FloatConstants(
        normal_load=model.normal_load, load_transfer_gain=model.load_transfer_gain,
        brake_max=model.brake_max, brake_lag=_lag_factor(model.brake_time_constant, dt),
        brake_rate=model.brake_rate * dt, brake_dump=model.brake_dump_rate * dt,
        motor_max=model.motor_max,
        motor_power=model.motor_power, motor_lag=_lag_factor(model.motor_time_constant, dt),
        stiffness=tire.pressure_stiffness, speed_stiffening=tire.speed_stiffening,
        d_max=0.9 * tire.radius, two_r=2.0 * tire.radius, radius=tire.radius,
        shape=tire.contact_shape_factor, two_cp=2.0 * tire.tread_stiffness,
        carcass=tire.carcass_stiffness, rolling_resistance=tire.rolling_resistance,
        drag_coef=model.drag_coef, mass=model.mass, inertia=model.inertia, half_dt=0.5 * dt,
        damping=contact_damping(model, dt))
    if len(_CONSTANTS) >= 64:
        _CONSTANTS.clear()
    _CONSTANTS[(id(model), dt)] = (model, c)
    return c


def friction_constants(f: Friction) -> tuple[float, float, float, float, float, float]:
    """(stiffness factor, μ_s, 3 μ_s, μ_∞, μ_k0 − μ_∞, v_St) of a surface for
    :func:`step_float`."""
    mu_s = f.mu_static
    return (f.stiffness_factor, mu_s, 3.0 * mu_s, f.mu_sliding, f.mu_kinetic - f.mu_sliding,
            f.stribeck_speed)


_new = tuple.__new__
_sqrt = math.sqrt
_exp = math.exp
_copysign = math.copysign


def tire_float(fz: float, v: float, w: float, u: float, c: _FloatConstants,
               fc: tuple) -> tuple[float, float, float, float, float]:
    """:func:`tire_forces` on floats, with the constants of :func:`float_constants` and
    :func:`friction_constants` (the same operations in the same order: bit-identical).
    Returns (half-length a, R_e, σ_κ, θ, μ); shared by :func:`step_float` and the
    multibody world's fused step."""
    sf, _, three_mu_s, mu_inf, mu_dk, v_st = fc
    av0 = abs(v)
    d = fz / (c.stiffness * (1.0 + c.speed_stiffening * av0))
    d = 0.0 if d < 0.0 else (c.d_max if d > c.d_max else d)
    chord = d * (c.two_r - d)
    a = c.shape * _sqrt(chord if chord > 0.0 else 0.0)
    r_e = c.radius - d / 3.0
    cx = c.two_cp * sf * a * a
    sigma = cx / c.carcass
    if not sigma > 1e-4:
        sigma = 1e-4
    vs0 = r_e * w - v
    sp = av0 / LOW_SPEED
    sp = 1.0 if sp > 1.0 else sp
    win = 1.0 - sp * sp * (3.0 - 2.0 * sp)
    u_rate = vs0 - (av0 if av0 > SPEED_EPS else SPEED_EPS) * u / sigma
    slip_t = (u + c.damping * win * u_rate) / sigma
    theta = (cx if cx > _TINY else _TINY) / (three_mu_s * (fz if fz > _TINY else _TINY))
    t_abs = theta * abs(slip_t)
    den = 1.0 + slip_t
    t_floor = t_abs if t_abs > _TINY else _TINY
    sz = t_abs / (den if den > t_floor else t_floor)
    lam = 1.0 - sz
    mu_k = mu_inf + mu_dk * _exp(-abs(vs0) / v_st)
    mu = _copysign(three_mu_s * sz * lam * lam + mu_k * sz * sz * (3.0 - 2.0 * sz), slip_t)
    return a, r_e, sigma, theta, mu


def step_float(s: WheelState, brake_cmd: Any, drive_cmd: Any, model: WheelModel,
               f: Friction, dt: float, normal_load: Any = None,
               c: _FloatConstants | None = None, fc: tuple | None = None
               ) -> tuple[WheelState, WheelOutputs]:
    """:func:`step` for one wheel of floats (bit-identical to it): one step of
    :func:`advance_float`. ``c`` is :func:`float_constants` of (model, dt) and ``fc``
    :func:`friction_constants` of ``f``, computed here when not given."""
    if c is None:
        c = float_constants(model, dt)
    if fc is None:
        fc = friction_constants(f)
    state, out, _ = advance_float(s, brake_cmd, drive_cmd, c, fc, dt, 1, 0.0,
                                  normal_load=normal_load)
    return state, out


def advance_float(s: WheelState, brake_cmd: float, drive_cmd: float, c: _FloatConstants,
                  fc: tuple, dt: float, n: int, time: float,
                  rows: list[tuple[float, ...]] | None = None, *, normal_load: Any = None
                  ) -> tuple[WheelState, WheelOutputs, float]:
    """``n`` steps of :func:`step` on floats (commands held; the load from the state, or
    ``normal_load``) in one loop: the array path's operations in its order, so the same
    floats, without per-step calls and tuples (:func:`tire_float` is inlined here for the
    same reason). ``time`` is advanced by ``dt`` per step; with ``rows`` each step
    appends (time, angle, ω, a, a_x, wheel torque, v, Fz) after it (what
    :class:`~tire_env.envs.sensing.Sensing` records). Returns (state, outputs, time)."""
    if n < 1:
        raise ValueError(f"n must be >= 1 steps, got {n!r}")
    (fz0, load_gain, brake_max, brake_lag, rate, dump, motor_max, motor_power, motor_lag,
     stiffness, stiffening, d_max, two_r, radius, shape, two_cp, carcass, f_r, drag, mass,
     inertia, half_dt, damping) = c
    sf, _, three_mu_s, mu_inf, mu_dk, v_st = fc
    v, w, u, brake, drive, x, s_ax, angle = s
    b_cmd = 0.0 if brake_cmd < 0.0 else (brake_max if brake_cmd > brake_max else brake_cmd)
    record = rows.append if rows is not None else None
    for _ in range(n):
        if normal_load is None:
            fz = fz0 - load_gain * s_ax
            if not fz > 0.0:
                fz = 0.0
        else:
            fz = normal_load
        # actuators (step_float)
        b_step = (b_cmd if brake_lag < 0.0 else brake + (b_cmd - brake) * brake_lag) - brake
        brake = brake + (-dump if b_step < -dump else (rate if b_step > rate else b_step))
        aw = abs(w)
        d_cap = motor_power / (aw if aw > 1e-3 else 1e-3)
        d_lim = motor_max if motor_max < d_cap else d_cap
        d_cmd = -d_lim if drive_cmd < -d_lim else (d_lim if drive_cmd > d_lim else drive_cmd)
        drive = d_cmd if motor_lag < 0.0 else drive + (d_cmd - drive) * motor_lag
        # tire forces (tire_float)
        av0 = abs(v)
        d = fz / (stiffness * (1.0 + stiffening * av0))
        d = 0.0 if d < 0.0 else (d_max if d > d_max else d)
        chord = d * (two_r - d)
        a = shape * _sqrt(chord if chord > 0.0 else 0.0)
        r_e = radius - d / 3.0
        cx = two_cp * sf * a * a
        sigma = cx / carcass
        if not sigma > 1e-4:
            sigma = 1e-4
        vs0 = r_e * w - v
        sp = av0 / LOW_SPEED
        sp = 1.0 if sp > 1.0 else sp
        win = 1.0 - sp * sp * (3.0 - 2.0 * sp)
        u_rate = vs0 - (av0 if av0 > SPEED_EPS else SPEED_EPS) * u / sigma
        slip_t = (u + damping * win * u_rate) / sigma
        theta = (cx if cx > _TINY else _TINY) / (three_mu_s * (fz if fz > _TINY else _TINY))
        t_abs = theta * abs(slip_t)
        den = 1.0 + slip_t
        t_floor = t_abs if t_abs > _TINY else _TINY
        sz = t_abs / (den if den > t_floor else t_floor)
        lam = 1.0 - sz
        mu_k = mu_inf + mu_dk * _exp(-abs(vs0) / v_st)
        mu = _copysign(three_mu_s * sz * lam * lam + mu_k * sz * sz * (3.0 - 2.0 * sz), slip_t)
        fx = mu * fz
        # body
        ax = (fx - drag * v * v) / mass
        v_raw = v + dt * ax
        v_new = v_raw if v_raw > 0.0 else 0.0
        if v_raw < 0.0:
            neg = -ax
            dx = v * v / (2.0 * (neg if neg > 1e-12 else 1e-12))
        else:
            dx = half_dt * (v + v_new)
        # wheel spin, with the rolling-resistance moment (rolling_moment)
        rho = r_e * w / ROLLING_SPEED
        m_rr = f_r * fz * r_e * (-1.0 if rho < -1.0 else (1.0 if rho > 1.0 else rho))
        rfx = r_e * fx
        w_free = w + dt * (drive - rfx - m_rr) / inertia
        w_cap = dt * brake / inertia
        w_new = 0.0 * w_free if abs(w_free) <= w_cap else w_free - _copysign(w_cap, w_free)
        torque = inertia * (w_new - w) / dt + rfx + m_rr
        # deflection
        av = abs(v_new)
        vs = r_e * w_new - v_new
        u = (u + dt * vs) / (1.0 + dt * (av if av > SPEED_EPS else SPEED_EPS) / sigma)
        u_lo = -sigma / (1.0 + theta)
        tm1 = theta - 1.0
        u_hi = sigma / (tm1 if tm1 > _TINY else _TINY)
        u = u_lo if u < u_lo else (u_hi if u > u_hi else u)
        s_ax = (v_new - v) / dt
        angle = angle + half_dt * (w + w_new)
        x = x + dx
        v, w = v_new, w_new
        time += dt
        if record is not None:
            record((time, angle, w, a, s_ax, torque, v, fz))
    slip = vs / (v if v > SPEED_EPS else SPEED_EPS)
    return (_new(WheelState, (v, w, u, brake, drive, x, s_ax, angle)),
            _new(WheelOutputs, (fz, fx, mu, slip, a, torque, r_e)), time)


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
    stiffness_factor: np.ndarray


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
