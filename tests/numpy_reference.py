"""The numpy reference of the compiled core (tire_env/core): the brush tire, the wheel
step and the encoder's M/T speed written as broadcasting numpy expressions, the
implementation the package used before the kernels. Tests hold the kernels to it to
round-off (tests/test_core.py, tests/test_intelligent_tire.py); nothing in the package
imports it.

The equations and their sources are those of tire_env/physics/tire.py,
tire_env/physics/wheel.py and tire_env/sensors/encoder.py (module docstrings); the operations are written here
independently of the kernels' scalar code.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

SPEED_EPS = 0.5
TINY = 1e-9
LOAD_FACTOR_FLOOR = 0.1
LOW_SPEED = 5.0
ROLLING_SPEED = 0.1


def contact_geometry(fz: Any, v: Any, tire: Any) -> tuple[Any, Any]:
    d = fz / (tire.pressure_stiffness * (1.0 + tire.speed_stiffening * np.abs(v)))
    d = np.clip(d, 0.0, 0.9 * tire.radius)
    x = d / tire.radius
    a = tire.radius * (tire.contact_length_linear * x + tire.contact_length_sqrt * np.sqrt(x))
    return a, tire.radius - d / 3.0


def vertical_stiffness(v: Any, tire: Any) -> Any:
    return tire.pressure_stiffness * (1.0 + tire.speed_stiffening * np.abs(v))


def relative_load(fz: Any, tire: Any) -> Any:
    return (fz - tire.nominal_load) / tire.nominal_load


def slip_stiffness(a: Any, fz: Any, tire: Any) -> Any:
    return (2.0 * tire.tread_stiffness * a * a
            * np.exp(tire.stiffness_load_exponent * relative_load(fz, tire)))


def friction_load_factor(fz: Any, tire: Any) -> Any:
    return np.maximum(1.0 + tire.friction_load_sensitivity * relative_load(fz, tire),
                      LOAD_FACTOR_FLOOR)


def relaxation_length(cx: Any, tire: Any) -> Any:
    return np.maximum(cx / tire.carcass_stiffness, 1e-4)


def kinetic_friction(vs: Any, f: Any) -> Any:
    return f.mu_sliding + (f.mu_kinetic - f.mu_sliding) * np.exp(-np.abs(vs) / f.stribeck_speed)


def adhesion_parameter(cx: Any, fz: Any, f: Any, lf: Any = 1.0) -> Any:
    return np.maximum(cx, TINY) / (3.0 * f.mu_static * lf * np.maximum(fz, TINY))


def brush_mu_at(slip: Any, theta: Any, vs: Any, f: Any, lf: Any = 1.0) -> Any:
    t_abs = theta * np.abs(slip)
    s = t_abs / np.maximum(1.0 + slip, np.maximum(t_abs, TINY))
    lam = 1.0 - s
    mu = lf * (3.0 * f.mu_static * s * lam * lam
               + kinetic_friction(vs, f) * s * s * (3.0 - 2.0 * s))
    return np.copysign(mu, slip)


def brush_mu(slip: Any, fz: Any, cx: Any, vs: Any, f: Any, lf: Any = 1.0) -> Any:
    return brush_mu_at(slip, adhesion_parameter(cx, fz, f, lf), vs, f, lf)


def mu_slip_curve(surface: Any, slip: Any, normal_load: float, speed: float, tire: Any) -> Any:
    k = np.asarray(slip, dtype=float)
    a, _ = contact_geometry(normal_load, speed, tire)
    cx = slip_stiffness(a, normal_load, tire)
    return brush_mu(k, np.full_like(k, normal_load), cx, np.abs(k) * speed, surface,
                    friction_load_factor(normal_load, tire))


class TireForces(NamedTuple):
    fx: Any
    mu: Any
    half_length: Any
    rolling_radius: Any
    relaxation: Any
    slide_braking: Any
    slide_driving: Any


def tire_forces(v: Any, omega: Any, u: Any, fz: Any, tire: Any, f: Any,
                damping: Any = 0.0) -> TireForces:
    a, r_e = contact_geometry(fz, v, tire)
    cx = slip_stiffness(a, fz, tire)
    lf = friction_load_factor(fz, tire)
    sigma = relaxation_length(cx, tire)
    vs = r_e * omega - v
    av = np.abs(v)
    sp = np.minimum(av / LOW_SPEED, 1.0)
    win = 1.0 - sp * sp * (3.0 - 2.0 * sp)
    u_rate = vs - np.maximum(av, SPEED_EPS) * u / sigma
    theta = adhesion_parameter(cx, fz, f, lf)
    mu = brush_mu_at((u + damping * win * u_rate) / sigma, theta, vs, f, lf)
    return TireForces(fx=mu * fz, mu=mu, half_length=a, rolling_radius=r_e, relaxation=sigma,
                      slide_braking=-sigma / (1.0 + theta),
                      slide_driving=sigma / np.maximum(theta - 1.0, TINY))


def _lag(actual: Any, command: Any, time_constant: float, dt: float) -> Any:
    if time_constant <= 0.0:
        return command
    return actual + (command - actual) * (1.0 - math.exp(-dt / time_constant))


def actuators(brake: Any, drive: Any, brake_cmd: Any, drive_cmd: Any, omega: Any,
              model: Any, dt: float) -> tuple[Any, Any]:
    b_cmd = np.clip(brake_cmd, 0.0, model.brake_max)
    b_step = _lag(brake, b_cmd, model.brake_time_constant, dt) - brake
    brake_new = brake + np.clip(b_step, -model.brake_dump_rate * dt, model.brake_rate * dt)
    d_max = np.minimum(model.motor_max, model.motor_power / np.maximum(np.abs(omega), 1e-3))
    drive_new = _lag(drive, np.clip(drive_cmd, -d_max, d_max), model.motor_time_constant, dt)
    return brake_new, drive_new


def rolling_moment(fz: Any, omega: Any, r_e: Any, f_r: Any) -> Any:
    return f_r * fz * r_e * np.clip(r_e * omega / ROLLING_SPEED, -1.0, 1.0)


def contact_damping(model: Any, dt: float) -> Any:
    tire = model.tire
    omega2 = tire.carcass_stiffness * (tire.radius * tire.radius / model.inertia
                                       + 1.0 / model.mass)
    return np.minimum(2.0 / np.sqrt(omega2), 0.5 / (omega2 * dt))


def spin_update(omega: Any, drive: Any, brake: Any, fx: Any, r_e: Any, inertia: Any,
                dt: float, m_rr: Any = 0.0) -> tuple[Any, Any]:
    w_free = omega + dt * (drive - r_e * fx - m_rr) / inertia
    w_cap = dt * brake / inertia
    w_new = np.where(np.abs(w_free) <= w_cap, 0.0 * w_free, w_free - np.copysign(w_cap, w_free))
    return w_new, inertia * (w_new - omega) / dt + r_e * fx + m_rr


def deflection_update(u: Any, v: Any, omega: Any, r_e: Any, sigma: Any, dt: float,
                      lower: Any, upper: Any) -> Any:
    u_new = (u + dt * (r_e * omega - v)) / (1.0 + dt * np.maximum(np.abs(v), SPEED_EPS) / sigma)
    return np.clip(u_new, lower, upper)


def step(s: Any, brake_cmd: Any, drive_cmd: Any, model: Any, f: Any, dt: float,
         normal_load: Any = None) -> tuple[dict[str, Any], dict[str, Any]]:
    """One physics step on arrays: (state dict, outputs dict) after it (``s`` has the
    fields of tire_env.physics.wheel.WheelState)."""
    tire = model.tire
    v, w = s.v, s.omega
    fz = np.maximum(model.normal_load - model.load_transfer_gain * s.ax, 0.0) \
        if normal_load is None else normal_load
    brake, drive = actuators(s.brake, s.drive, brake_cmd, drive_cmd, w, model, dt)
    tf = tire_forces(v, w, s.u, fz, tire, f, contact_damping(model, dt))
    r_e = tf.rolling_radius
    ax = (tf.fx - model.drag_coef * v * v) / model.mass
    v_raw = v + dt * ax
    v_new = np.maximum(v_raw, 0.0)
    dx = np.where(v_raw < 0.0, v * v / (2.0 * np.maximum(-ax, 1e-12)), 0.5 * dt * (v + v_new))
    m_rr = rolling_moment(fz, w, r_e, tire.rolling_resistance)
    w_new, torque = spin_update(w, drive, brake, tf.fx, r_e, model.inertia, dt, m_rr)
    u_new = deflection_update(s.u, v_new, w_new, r_e, tf.relaxation, dt, tf.slide_braking,
                              tf.slide_driving)
    slip = (r_e * w_new - v_new) / np.maximum(v_new, SPEED_EPS)
    state = dict(v=v_new, omega=w_new, u=u_new, brake=brake, drive=drive, x=s.x + dx,
                 ax=(v_new - v) / dt, angle=s.angle + 0.5 * dt * (w + w_new))
    out = dict(fz=fz + 0.0 * v, fx=tf.fx, mu=tf.mu, slip=slip, half_length=tf.half_length,
               wheel_torque=torque, rolling_radius=r_e)
    return state, out


# --- the encoder ---------------------------------------------------------------------------

def mt_speed(t: np.ndarray, ang: np.ndarray, c: np.ndarray, last_t: Any, last_a: np.ndarray,
             hist_c: np.ndarray, hist_e: np.ndarray, res: float, timer: float
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """M/T speed of samples (..., n) given the last sample before them and the history
    of the last ``window`` counts and edge times; returns (ω, new history counts, new
    history edge times). The array form the encoder used before the kernel
    (tire_env/core/encoder.py; the method in tire_env/sensors/encoder.py)."""
    n = ang.shape[-1]
    w = hist_c.shape[-1]
    prev_c = np.concatenate((hist_c[..., -1:], c[..., :-1]), axis=-1)
    prev_a = np.concatenate((last_a, ang[..., :-1]), axis=-1)
    tt = np.broadcast_to(t, ang.shape)
    prev_t = np.concatenate((np.broadcast_to(last_t, ang.shape[:-1] + (1,)), tt[..., :-1]),
                            axis=-1)
    cross = c != prev_c
    boundary = np.where(c > prev_c, c, c + 1.0) * res
    step = np.where(cross, ang - prev_a, 1.0)
    e_new = tt - (ang - boundary) * (tt - prev_t) / step
    if timer > 0.0:
        e_new = np.rint(e_new * (1.0 / timer)) * timer
    if cross.all():
        edge = e_new
    else:  # a sample without a new count keeps the last edge
        idx = np.where(cross, np.arange(n), -1)
        last = np.maximum.accumulate(idx, axis=-1)
        edge = np.where(last >= 0, np.take_along_axis(e_new, np.maximum(last, 0), axis=-1),
                        hist_e[..., -1:])
    all_c = np.concatenate((hist_c, c), axis=-1)
    all_e = np.concatenate((hist_e, edge), axis=-1)
    dc = all_c[..., w:] - all_c[..., :-w]
    de = all_e[..., w:] - all_e[..., :-w]
    ok = (dc != 0.0) & (de > 0.0)
    omega = dc * res / de if ok.all() else np.where(ok, dc * res / np.where(ok, de, 1.0), 0.0)
    return omega, all_c[..., -w:], all_e[..., -w:]


# --- the contour of the in-tire accelerometer (tire_env/core/liner.py) -----------------

THETA_MIN = 1e-4
THETA_MAX = 1.2


def liner(angle: Any, omega: Any, alpha: Any, half_length: Any, liner_radius: float,
          tire_radius: float, edge_length: float, fx: Any, fz: Any
          ) -> tuple[np.ndarray, np.ndarray]:
    """(radial, circumferential) specific force on the liner, broadcasting: the circle
    everywhere, the contour terms where a sample is within θ + ε of its patch centre
    (tire_env/sensors/intelligent_tire.py, module docstring)."""
    angle, omega, alpha, hl, fx, fz = (np.asarray(v, dtype=float) for v in np.broadcast_arrays(
        angle, omega, alpha, half_length, fx, fz))
    cb, sb = np.cos(angle), np.sin(angle)
    circ = alpha * liner_radius + (fz * sb - fx * cb)
    rad = omega * omega * liner_radius + (fx * sb + fz * cb)
    theta = np.maximum(np.arcsin(np.clip(hl / tire_radius, 0.0, math.sin(THETA_MAX))),
                       THETA_MIN)
    eps = np.minimum(0.5 * edge_length / liner_radius, 0.5 * theta)
    d_s = liner_radius * (np.sin(theta) / theta - 1.0)
    psi = np.remainder(angle + math.pi, 2.0 * math.pi) - math.pi
    near = np.abs(psi) < theta + eps
    x, sg = np.abs(psi), np.sign(psi)
    u = np.clip((theta + eps - x) * (0.5 / eps), 0.0, 1.0)
    w = u**3 * (10.0 + u * (6.0 * u - 15.0))
    dw = (15.0 / eps) * (u * u * (1.0 - u) ** 2)
    s = liner_radius + w * d_s
    ds = (sg * dw) * (-d_s)
    sig = u**4 * (2.5 + u * (u - 3.0))
    big_w = np.where(u >= 1.0, x, theta - (2.0 * eps) * sig)
    turn = sg * ((x - big_w) + theta * (1.0 - w))
    om2 = omega * omega
    cbn, sbn = np.cos(turn), np.sin(turn)
    circ_n = om2 * ds + alpha * s + (fz * sbn - fx * cbn)
    rad_n = om2 * (s * ((1.0 - w) + theta * dw)) + (fx * sbn + fz * cbn)
    return np.where(near, rad_n, rad), np.where(near, circ_n, circ)


def read_acceleration(a: Any, normals: Any, std: float, params: Any) -> Any:
    """The chassis accelerometer's reading of ``a`` (true a_x plus bias): noise, clip,
    quantisation (np.rint) — the numpy form tire_env.core.readings replaced."""
    if std > 0:
        a = a + (0.0 + std * normals)
    a = np.minimum(np.maximum(a, -params.range), params.range)
    return np.rint(a / params.resolution) * params.resolution if params.resolution > 0 else a


def read_torque(torque: Any, normals: Any, std: float, params: Any) -> Any:
    """The torque sensor's reading: gain error, noise, clip, quantisation."""
    tau = torque * (1.0 + params.relative_error)
    if std > 0:
        tau = tau + (0.0 + std * normals)
    tau = np.minimum(np.maximum(tau, -params.range), params.range)
    return np.rint(tau / params.resolution) * params.resolution if params.resolution > 0 \
        else tau
