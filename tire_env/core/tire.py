"""The brush tire, written once as scalar kernels (the physics of
:mod:`tire_env.physics.tire`, whose module docstring gives the equations and sources).

Each function takes one wheel's floats and a constants vector: ``c`` (float64, the tire
part of :data:`tire_env.core.layout.WHEEL_FIELDS`, built by
:func:`tire_env.core.layout.tire_constants`) and ``fc`` (:data:`FRICTION_FIELDS` of the
surface, :func:`tire_env.core.layout.friction_constants`). The ``*_many`` kernels loop
them over flat arrays for the public numpy-facing functions of
:mod:`tire_env.physics.tire`; the wheel step (:mod:`tire_env.core.wheel`) and the
multibody world call the scalar ones.
"""

from __future__ import annotations

import math

import numpy as np

from tire_env.core._jit import njit
from tire_env.core.layout import (
    CARCASS,
    D_MAX,
    FZ_NOM,
    MU_DK,
    MU_INF,
    P_DX2,
    P_KX3,
    Q_LIN,
    Q_SQRT,
    RADIUS,
    STIFFENING,
    STIFFNESS,
    THREE_MU_S,
    TWO_CP,
    V_ST,
)

SPEED_EPS = 0.5
"""v_ε [m/s]: the speed floor of the slip definition and of the relaxation."""

TINY = 1e-9
"""Floor that keeps the brush formulas away from 0/0."""

LOAD_FACTOR_FLOOR = 0.1
"""Lowest friction load factor λ(Fz) (reached only far beyond any load of the presets)."""

RELAXATION_FLOOR = 1e-4
"""Shortest relaxation length σ_κ [m] (an unloaded tire)."""

LOW_SPEED = 5.0
"""[m/s]: the low-speed contact damping fades out between 0 and this speed
(:func:`tire_env.physics.wheel.contact_damping`)."""


@njit
def vertical_stiffness(v: float, c: np.ndarray) -> float:
    """k_z(v, p) [N/m]: pressure stiffening and centrifugal (speed) stiffening."""
    return c[STIFFNESS] * (1.0 + c[STIFFENING] * abs(v))


@njit
def contact_geometry(fz: float, v: float, c: np.ndarray) -> tuple[float, float]:
    """(half-length a, rolling radius R_e) [m]: MF-Swift's contact-length law on the
    deflection δ = Fz/k_z(v), kept in [0, 0.9 R]; R_e = R − δ/3."""
    d = fz / (c[STIFFNESS] * (1.0 + c[STIFFENING] * abs(v)))
    d = 0.0 if d < 0.0 else (c[D_MAX] if d > c[D_MAX] else d)
    xr = d / c[RADIUS]
    a = c[RADIUS] * (c[Q_LIN] * xr + c[Q_SQRT] * math.sqrt(xr))
    return a, c[RADIUS] - d / 3.0


@njit
def slip_stiffness(a: float, fz: float, c: np.ndarray) -> float:
    """C_κ = 2·c_p·a²·exp(p_Kx3·dfz) [N], dfz = (Fz − Fz0)/Fz0."""
    dfz = (fz - c[FZ_NOM]) / c[FZ_NOM]
    return c[TWO_CP] * a * a * math.exp(c[P_KX3] * dfz)


@njit
def load_factor(fz: float, c: np.ndarray) -> float:
    """λ(Fz) = max(1 + p_Dx2·dfz, LOAD_FACTOR_FLOOR), the friction's load sensitivity."""
    dfz = (fz - c[FZ_NOM]) / c[FZ_NOM]
    lf = 1.0 + c[P_DX2] * dfz
    return lf if lf > LOAD_FACTOR_FLOOR else LOAD_FACTOR_FLOOR


@njit
def relaxation_length(cx: float, c: np.ndarray) -> float:
    """σ_κ = C_κ/k_x [m], floored at RELAXATION_FLOOR."""
    sigma = cx / c[CARCASS]
    if not sigma > RELAXATION_FLOOR:
        sigma = RELAXATION_FLOOR
    return sigma


@njit
def adhesion(cx: float, fz: float, lf: float, fc: np.ndarray) -> float:
    """θ = C_κ/(3 λ μ_s Fz), floored away from 0/0."""
    return (cx if cx > TINY else TINY) / (fc[THREE_MU_S] * lf * (fz if fz > TINY else TINY))


@njit
def brush_mu(slip: float, theta: float, slide_speed: float, lf: float,
             fc: np.ndarray) -> float:
    """Signed μ = Fx/Fz of the brush model at slip κ given θ (the equation of
    :mod:`tire_env.physics.tire`): λ·[3 μ_s s (1 − s)² + μ_k(v_s) s² (3 − 2 s)] with
    s = min(1, θ|κ|/(1 + κ)) and the Stribeck-like μ_k(v_s) = μ_∞ + (μ_k0 − μ_∞)e^(−v_s/v_St)."""
    t_abs = theta * abs(slip)
    # s without dividing by zero at lock (κ = −1): when 1 + κ <= θ|κ| the patch slides
    den = 1.0 + slip
    t_floor = t_abs if t_abs > TINY else TINY
    sz = t_abs / (den if den > t_floor else t_floor)
    lam = 1.0 - sz
    mu_k = fc[MU_INF] + fc[MU_DK] * math.exp(-abs(slide_speed) / fc[V_ST])
    return math.copysign(lf * (fc[THREE_MU_S] * sz * lam * lam
                               + mu_k * sz * sz * (3.0 - 2.0 * sz)), slip)


@njit
def transient(fz: float, v: float, w: float, u: float, damping: float, c: np.ndarray,
              fc: np.ndarray) -> tuple[float, float, float, float, float]:
    """The tire at one instant: Fx/Fz from the transient slip κ' = u/σ_κ, damped below
    LOW_SPEED by τ_c = ``damping`` (:func:`tire_env.physics.wheel.contact_damping`).

    Returns (half-length a, R_e, σ_κ, θ, μ); one half-length sets stiffness, relaxation
    length and the patch the sensor sees.
    """
    av = abs(v)
    a, r_e = contact_geometry(fz, v, c)
    cx = slip_stiffness(a, fz, c)
    lf = load_factor(fz, c)
    sigma = relaxation_length(cx, c)
    vs = r_e * w - v
    sp = av / LOW_SPEED
    sp = 1.0 if sp > 1.0 else sp
    win = 1.0 - sp * sp * (3.0 - 2.0 * sp)
    u_rate = vs - (av if av > SPEED_EPS else SPEED_EPS) * u / sigma
    theta = adhesion(cx, fz, lf, fc)
    mu = brush_mu((u + damping * win * u_rate) / sigma, theta, vs, lf, fc)
    return a, r_e, sigma, theta, mu


# --- loops over flat arrays, for the numpy-facing functions of physics.tire -----------------


@njit
def geometry_many(fz: np.ndarray, v: np.ndarray, c: np.ndarray, out: np.ndarray) -> None:
    """out[0] = a, out[1] = R_e, out[2] = k_z, out[3] = C_κ, out[4] = λ per element."""
    for i in range(fz.shape[0]):
        a, r_e = contact_geometry(fz[i], v[i], c)
        out[0, i] = a
        out[1, i] = r_e
        out[2, i] = vertical_stiffness(v[i], c)
        out[3, i] = slip_stiffness(a, fz[i], c)
        out[4, i] = load_factor(fz[i], c)


@njit
def stiffness_many(a: np.ndarray, fz: np.ndarray, c: np.ndarray, out: np.ndarray) -> None:
    """out[0] = C_κ(a, Fz), out[1] = λ(Fz) per element."""
    for i in range(fz.shape[0]):
        out[0, i] = slip_stiffness(a[i], fz[i], c)
        out[1, i] = load_factor(fz[i], c)


@njit
def brush_many(slip: np.ndarray, fz: np.ndarray, cx: np.ndarray, slide_speed: np.ndarray,
               lf: np.ndarray, fc: np.ndarray, out: np.ndarray) -> None:
    """out[i] = :func:`brush_mu` with θ from (C_κ, Fz, λ); ``fc`` holds one row per
    element or a single row for all."""
    one = fc.shape[0] == 1
    for i in range(slip.shape[0]):
        f = fc[0] if one else fc[i]
        theta = adhesion(cx[i], fz[i], lf[i], f)
        out[i] = brush_mu(slip[i], theta, slide_speed[i], lf[i], f)
