"""The wheel and its actuators, one physics step, written once as scalar kernels (the
equations and sources are in :mod:`tire_env.physics.wheel`'s docstring).

:func:`substep` advances one wheel by one step dt (semi-implicit Euler: the tire force
from the current deflection, then the body and the wheel spin, then the deflection from
the new speeds with its relaxation term implicit). :func:`advance` runs ``n`` steps of
one wheel with the commands held (the single env, the quasi-static world);
:func:`advance_batch` does so for N wheels in struct-of-arrays form (the vector env). The
multibody world calls :func:`wheel` before pymunk's step and :func:`deflection` after it. Constants and field positions: :mod:`tire_env.core.layout`.
"""

from __future__ import annotations

import math

import numpy as np

from tire_env.core._jit import njit
from tire_env.core.layout import (
    BRAKE_DUMP,
    BRAKE_LAG,
    BRAKE_MAX,
    BRAKE_RATE,
    DAMPING,
    DRAG,
    DT,
    F_R,
    FZ0,
    HALF_DT,
    INERTIA,
    LOAD_GAIN,
    MASS,
    MOTOR_LAG,
    MOTOR_MAX,
    MOTOR_POWER,
)
from tire_env.core.tire import SPEED_EPS, TINY, transient

ROLLING_SPEED = 0.1
"""[m/s]: below this rolling speed R_e·|ω| the rolling-resistance moment fades linearly to
0 (:func:`rolling_moment`); small beside every speed a stop is judged at, and large
enough that the moment, a damper of f_r·Fz·R_e²/ROLLING_SPEED on the spin there, stays
stable at the coarsest physics step (dt·f_r·Fz·R_e²/(ROLLING_SPEED·J) ≈ 0.003 for the
car, 0.3 for the robot at 10 ms)."""


@njit
def actuators(brake: float, drive: float, brake_cmd: float, drive_cmd: float, omega: float,
              c: np.ndarray) -> tuple[float, float]:
    """Brake and drive torques after one step: first-order lags (exact), the brake's rise
    limited to its build rate and its fall to its dump rate, the commands clipped to
    [0, τ_max] (brake) and to the motor's torque and power (drive)."""
    b_max = c[BRAKE_MAX]
    b_cmd = 0.0 if brake_cmd < 0.0 else (b_max if brake_cmd > b_max else brake_cmd)
    b_step = (b_cmd if c[BRAKE_LAG] < 0.0 else brake + (b_cmd - brake) * c[BRAKE_LAG]) - brake
    dump, rate = c[BRAKE_DUMP], c[BRAKE_RATE]
    brake = brake + (-dump if b_step < -dump else (rate if b_step > rate else b_step))
    aw = abs(omega)
    d_cap = c[MOTOR_POWER] / (aw if aw > 1e-3 else 1e-3)
    d_lim = c[MOTOR_MAX] if c[MOTOR_MAX] < d_cap else d_cap
    d_cmd = -d_lim if drive_cmd < -d_lim else (d_lim if drive_cmd > d_lim else drive_cmd)
    drive = d_cmd if c[MOTOR_LAG] < 0.0 else drive + (d_cmd - drive) * c[MOTOR_LAG]
    return brake, drive


@njit
def rolling_moment(fz: float, omega: float, r_e: float, c: np.ndarray) -> float:
    """M_rr = f_r·Fz·R_e·clip(R_e·ω/ROLLING_SPEED, −1, 1) [N m] against the rolling: the
    full f_r·Fz·R_e while it rolls, linearly to 0 at standstill, none on a locked wheel."""
    rho = r_e * omega / ROLLING_SPEED
    return c[F_R] * fz * r_e * (-1.0 if rho < -1.0 else (1.0 if rho > 1.0 else rho))


@njit
def spin(omega: float, drive: float, brake: float, fx: float, r_e: float, m_rr: float,
         c: np.ndarray) -> tuple[float, float]:
    """(ω after the step, the net torque drive and brake put on the wheel [N m]) from
    J·ω̇ = τ_drive − τ_brake·sgn(ω) − R_e·Fx − M_rr, the brake as Coulomb friction resolved
    within the step (if its impulse can stop the wheel, the wheel stops and is held). The
    torque is what a hub torque sensor reads: M_rr acts at the road and is not in it."""
    dt, inertia = c[DT], c[INERTIA]
    rfx = r_e * fx
    w_free = omega + dt * (drive - rfx - m_rr) / inertia
    w_cap = dt * brake / inertia
    w_new = 0.0 * w_free if abs(w_free) <= w_cap else w_free - math.copysign(w_cap, w_free)
    return w_new, inertia * (w_new - omega) / dt + rfx + m_rr


@njit
def deflection(u: float, v: float, omega: float, r_e: float, sigma: float, theta: float,
               c: np.ndarray) -> float:
    """The tire's deflection after the step, u̇ = V_s − max(|v|, v_ε)·u/σ_κ with the new
    speeds and the relaxation implicit, kept between the deflections at which the whole
    patch slides, −σ_κ/(1 + θ) (braking) and σ_κ/(θ − 1) (driving): beyond them the force
    no longer depends on u, and the carcass cannot hold more."""
    av = abs(v)
    u = (u + c[DT] * (r_e * omega - v)) / (1.0 + c[DT] * (av if av > SPEED_EPS else SPEED_EPS)
                                          / sigma)
    lo = -sigma / (1.0 + theta)
    tm1 = theta - 1.0
    hi = sigma / (tm1 if tm1 > TINY else TINY)
    return lo if u < lo else (hi if u > hi else u)


@njit
def wheel(omega: float, u: float, brake: float, drive: float, brake_cmd: float,
          drive_cmd: float, fz: float, v: float, c: np.ndarray, fc: np.ndarray
          ) -> tuple[float, float, float, float, float, float, float, float, float, float]:
    """The wheel in one step at the load Fz and hub speed v: actuators, tire force, spin.

    Returns (brake, drive torques, half-length a, R_e, σ_κ, θ, μ, Fx, ω after the step,
    wheel torque); the deflection follows from the body's new speed (:func:`deflection`).
    """
    brake, drive = actuators(brake, drive, brake_cmd, drive_cmd, omega, c)
    a, r_e, sigma, theta, mu = transient(fz, v, omega, u, c[DAMPING], c, fc)
    fx = mu * fz
    m_rr = rolling_moment(fz, omega, r_e, c)
    w_new, torque = spin(omega, drive, brake, fx, r_e, m_rr, c)
    return brake, drive, a, r_e, sigma, theta, mu, fx, w_new, torque


@njit
def substep(v: float, w: float, u: float, brake: float, drive: float, x: float, ax: float,
            angle: float, brake_cmd: float, drive_cmd: float, fz_in: float, c: np.ndarray,
            fc: np.ndarray) -> tuple[float, float, float, float, float, float, float, float,
                                     float, float, float, float, float, float]:
    """One physics step of one wheel. ``fz_in`` < 0: the quasi-static load (static minus
    the load transfer of the last step's acceleration), else the load imposed.

    Returns the state after the step (:data:`~tire_env.core.layout.STATE_FIELDS`) and
    (Fz, Fx, μ, a, wheel torque, R_e) of the step.
    """
    dt = c[DT]
    if fz_in < 0.0:
        fz = c[FZ0] - c[LOAD_GAIN] * ax
        if not fz > 0.0:
            fz = 0.0
    else:
        fz = fz_in
    brake, drive, a, r_e, sigma, theta, mu, fx, w_new, torque = wheel(
        w, u, brake, drive, brake_cmd, drive_cmd, fz, v, c, fc)
    # the body: contact shear and aero (rolling resistance is a moment on the wheel); a
    # step that would reverse it ends at rest, its distance the exact v²/(2|a|)
    acc = (fx - c[DRAG] * v * v) / c[MASS]
    v_raw = v + dt * acc
    v_new = v_raw if v_raw > 0.0 else 0.0
    if v_raw < 0.0:
        neg = -acc
        dx = v * v / (2.0 * (neg if neg > 1e-12 else 1e-12))
    else:
        dx = c[HALF_DT] * (v + v_new)
    u = deflection(u, v_new, w_new, r_e, sigma, theta, c)
    return (v_new, w_new, u, brake, drive, x + dx, (v_new - v) / dt,
            angle + c[HALF_DT] * (w + w_new), fz, fx, mu, a, torque, r_e)


@njit
def advance(s: np.ndarray, o: np.ndarray, c: np.ndarray, fc: np.ndarray, brake_cmd: float,
            drive_cmd: float, fz_in: float, n: int, time: float, rec: np.ndarray) -> float:
    """``n`` steps of one wheel with the commands held, in place on the state ``s`` and
    the outputs ``o``; ``time`` advances by dt a step and is returned. ``rec`` of shape
    (n, 8) receives each step's :data:`~tire_env.core.layout.RECORD_FIELDS` (a (0, 8)
    array records nothing)."""
    v, w, u, brake, drive, x, ax, angle = s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7]
    fz = fx = mu = a = torque = r_e = 0.0
    keep = rec.shape[0] >= n
    for k in range(n):
        (v, w, u, brake, drive, x, ax, angle, fz, fx, mu, a, torque, r_e) = substep(
            v, w, u, brake, drive, x, ax, angle, brake_cmd, drive_cmd, fz_in, c, fc)
        time += c[DT]
        if keep:
            rec[k, 0] = time
            rec[k, 1] = angle
            rec[k, 2] = w
            rec[k, 3] = a
            rec[k, 4] = ax
            rec[k, 5] = torque
            rec[k, 6] = v
            rec[k, 7] = fz
    s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7] = v, w, u, brake, drive, x, ax, angle
    o[0], o[1], o[2], o[4], o[5], o[6] = fz, fx, mu, a, torque, r_e
    o[3] = (r_e * w - v) / (v if v > SPEED_EPS else SPEED_EPS)
    return time


@njit
def advance_one(v: float, w: float, u: float, brake: float, drive: float, x: float,
                ax: float, angle: float, brake_cmd: float, drive_cmd: float, fz_in: float,
                n: int, time: float, c: np.ndarray, fc: np.ndarray, rec: np.ndarray
                ) -> tuple[float, float, float, float, float, float, float, float, float,
                           float, float, float, float, float, float, float]:
    """:func:`advance` on a state passed and returned as floats (what the single env's
    world holds): returns the state (:data:`~tire_env.core.layout.STATE_FIELDS`), the
    outputs (:data:`~tire_env.core.layout.OUTPUT_FIELDS`) and the advanced time."""
    s = np.empty(8)
    o = np.empty(7)
    s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7] = v, w, u, brake, drive, x, ax, angle
    time = advance(s, o, c, fc, brake_cmd, drive_cmd, fz_in, n, time, rec)
    return (s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], o[0], o[1], o[2], o[3], o[4],
            o[5], o[6], time)


@njit
def advance_batch(s: np.ndarray, o: np.ndarray, c: np.ndarray, fc: np.ndarray,
                  brake_cmd: np.ndarray, drive_cmd: np.ndarray, fz_in: np.ndarray, n: int,
                  rec: np.ndarray) -> None:
    """:func:`advance` for N wheels: ``s`` (8, N), ``o`` (7, N), ``c`` (N, 27), ``fc``
    (N, 5), commands and ``fz_in`` (N,). ``rec`` of shape (5, N, n + 1) receives at
    [:, i, k + 1] wheel i's angle, ω, a, a_x and wheel torque after step k (the vector
    env's sensor records); a (5, 0, 0) array records nothing."""
    advance_rows(s, o, c, fc, brake_cmd, drive_cmd, fz_in, n, rec, 0, s.shape[1])


@njit
def advance_rows(s: np.ndarray, o: np.ndarray, c: np.ndarray, fc: np.ndarray,
                 brake_cmd: np.ndarray, drive_cmd: np.ndarray, fz_in: np.ndarray, n: int,
                 rec: np.ndarray, lo: int, hi: int) -> None:
    """:func:`advance_batch` for the wheels lo..hi−1 only (the vector env's threads each
    take a range)."""
    keep = rec.shape[1] > 0
    for i in range(lo, hi):
        ci, fi = c[i], fc[i]
        v, w, u, brake, drive, x, ax, angle = (s[0, i], s[1, i], s[2, i], s[3, i], s[4, i],
                                               s[5, i], s[6, i], s[7, i])
        fz = fx = mu = a = torque = r_e = 0.0
        for k in range(n):
            (v, w, u, brake, drive, x, ax, angle, fz, fx, mu, a, torque, r_e) = substep(
                v, w, u, brake, drive, x, ax, angle, brake_cmd[i], drive_cmd[i], fz_in[i],
                ci, fi)
            if keep:
                rec[0, i, k + 1] = angle
                rec[1, i, k + 1] = w
                rec[2, i, k + 1] = a
                rec[3, i, k + 1] = ax
                rec[4, i, k + 1] = torque
        s[0, i], s[1, i], s[2, i], s[3, i] = v, w, u, brake
        s[4, i], s[5, i], s[6, i], s[7, i] = drive, x, ax, angle
        o[0, i], o[1, i], o[2, i], o[4, i], o[5, i], o[6, i] = fz, fx, mu, a, torque, r_e
        o[3, i] = (r_e * w - v) / (v if v > SPEED_EPS else SPEED_EPS)
