"""Brush tire with a parabolic pressure distribution: geometry, steady state, transient.

Conventions (docs/environments.md, "Units and signs"): slip κ = (R_e·ω − v)/max(v, v_ε),
negative when braking; Fx is the force on the vehicle, positive forward, so braking gives
Fx < 0 and μ < 0.

The tire owns its patch and stiffness (:class:`~tire_env.params.TireParams`); a road
surface sets friction only. Contact half-length a by MF-Swift's contact-length law
(:func:`contact_geometry`), slip stiffness C_κ = 2 c_p a² exp(p_Kx3 dfz)
(:func:`slip_stiffness`), relaxation length σ_κ = C_κ/k_x: the same on every surface.
Load sensitivity: the surface's μ_s and μ_k scale by λ = 1 + p_Dx2·dfz,
dfz = (Fz − Fz0)/Fz0 (:func:`friction_load_factor`).

Steady state. With theoretical slip σ = κ/(1+κ) and the adhesion parameter
θ = C_κ/(3 λ μ_s Fz), the normalised breakaway position is s = min(1, θ|σ|): the front
part (1 − s) of the patch adheres, the rear part slides. Integrating the brush
deflection over the adhesion zone and the parabolic pressure times the kinetic
friction over the sliding zone gives (Svendenius & Wittenmark 2003, "Brush tire model
with increased flexibility", eqs. 10–12; Pacejka 2012, eq. 3.21 for μ_s = μ_k):

    μ(κ) = sgn(κ) · λ · [ 3 μ_s s (1 − s)² + μ_k(v_slide) s² (3 − 2 s) ]

With μ_s = μ_k this is Pacejka's 3θσ − 3(θσ)² + (θσ)³. A kinetic friction that is lower
than the static one and decays with the sliding speed (Stribeck-like,
μ_k(v_s) = μ_∞ + (μ_k0 − μ_∞)·exp(−v_s/v_St)) gives the curve its peak and its fall
toward the locked-wheel value, and the curve's fall with speed (docs/physics.md, "Tire
and surfaces").

Transient. The contact deflection u [m] relaxes with the relaxation length
σ_κ = C_κ/k_x (carcass stiffness k_x):

    du/dt = V_s − max(|v|, v_ε)·u/σ_κ ,   κ' = u/σ_κ ,   Fx = μ(κ')·Fz

(Pacejka 2012, eq. 7.8, with the low-speed floor v_ε). It has no division by the
speed, its steady state is κ' = V_s/max(|v|, v_ε) — the slip definition above — and
at standstill it simply relaxes, so a wheel held at rest stays at rest.

The formulas are written once, as the scalar kernels of :mod:`tire_env.core.tire`
(compiled with numba); the functions here are their numpy-facing form, and the wheel
step, the vector env and the multibody world call the kernels themselves.

All functions broadcast over numpy arrays and also take plain floats.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from tire_env._validation import check_real
from tire_env.core import tire as kt
from tire_env.core.layout import friction_constants, tire_constants
from tire_env.core.tire import LOAD_FACTOR_FLOOR, SPEED_EPS, TINY
from tire_env.params import TireParams, VehicleParams, get_vehicle

__all__ = ["LOAD_FACTOR_FLOOR", "SPEED_EPS", "Friction", "brush_mu", "contact_geometry",
           "contact_half_length", "effective_radius", "friction_load_factor", "mu_slip_curve",
           "peak", "slip_stiffness", "vertical_stiffness"]

_TINY = TINY


class Friction(Protocol):
    """Friction parameters of a road surface (a :class:`~tire_env.surfaces.Surface`,
    or the same attributes as arrays for a batch of wheels)."""

    mu_static: Any
    mu_kinetic: Any
    mu_sliding: Any
    stribeck_speed: Any


_TIRE_CONSTANTS: dict[int, tuple[TireParams, np.ndarray]] = {}


def _constants(tire: TireParams) -> np.ndarray:
    hit = _TIRE_CONSTANTS.get(id(tire))
    if hit is not None and hit[0] is tire:
        return hit[1]
    if len(_TIRE_CONSTANTS) >= 64:
        _TIRE_CONSTANTS.clear()
    c = tire_constants(tire)
    _TIRE_CONSTANTS[id(tire)] = (tire, c)
    return c


def _flat(*xs: Any) -> tuple[tuple[int, ...], list[np.ndarray]]:
    arrs = np.broadcast_arrays(*(np.asarray(x, dtype=np.float64) for x in xs))
    return arrs[0].shape, [np.ascontiguousarray(a).reshape(-1) for a in arrs]


def _shaped(row: np.ndarray, shape: tuple[int, ...]) -> Any:
    return float(row[0]) if shape == () else row.reshape(shape)


def _geometry(normal_load: Any, speed: Any, tire: TireParams) -> tuple[np.ndarray, tuple]:
    shape, (fz, v) = _flat(normal_load, speed)
    out = np.empty((5, fz.size))
    kt.geometry_many(fz, v, _constants(tire), out)
    return out, shape


def vertical_stiffness(speed: Any, tire: TireParams) -> Any:
    """k_z(v, p) [N/m]: pressure stiffening and centrifugal (speed) stiffening."""
    out, shape = _geometry(0.0, speed, tire)
    return _shaped(out[2], shape)


def contact_geometry(normal_load: Any, speed: Any, tire: TireParams) -> tuple[Any, Any]:
    """(contact half-length a, effective rolling radius R_e) [m] from one deflection δ.

    The half-length follows MF-Swift's contact-length law (Besselink 2000, *Tyre models
    for vehicle dynamics analysis*; Pacejka 2012, *Tire and Vehicle Dynamics*, 3rd ed.,
    ch. 10, and the [CONTACT_PATCH] section of the MF-Tyre/MF-Swift 6.1 property file):

        a = R0 · ( q_ra2 · δ/R0 + q_ra1 · √(δ/R0) )

    with δ = Fz / k_z(v, p) the vertical deflection (kept in [0, 0.9 R0]), so the patch
    grows with the load and shrinks with the inflation pressure and the speed
    (centrifugal stiffening) through k_z. q_ra1, q_ra2 are
    :attr:`TireParams.contact_length_sqrt` and :attr:`TireParams.contact_length_linear`
    (0.671, 0.733 by default, the values of the MF-Swift 6.1 example tyre).
    R_e ≈ R − δ/3 (Pacejka 2012, §7.2.2 for radial tires). Kernel:
    :func:`tire_env.core.tire.contact_geometry`.
    """
    out, shape = _geometry(normal_load, speed, tire)
    return _shaped(out[0], shape), _shaped(out[1], shape)


def contact_half_length(normal_load: Any, speed: Any, tire: TireParams) -> Any:
    """Contact half-length a [m] by MF-Swift's contact-length law (:func:`contact_geometry`)."""
    out, shape = _geometry(normal_load, speed, tire)
    return _shaped(out[0], shape)


def effective_radius(normal_load: Any, speed: Any, tire: TireParams) -> Any:
    """Effective rolling radius R_e ≈ R − δ/3 [m] (Pacejka 2012, §7.2.2 for radial tires)."""
    out, shape = _geometry(normal_load, speed, tire)
    return _shaped(out[1], shape)


def _stiffness(half_length: Any, normal_load: Any, tire: TireParams) -> tuple[np.ndarray, tuple]:
    shape, (a, fz) = _flat(half_length, normal_load)
    out = np.empty((2, fz.size))
    kt.stiffness_many(a, fz, _constants(tire), out)
    return out, shape


def slip_stiffness(half_length: Any, normal_load: Any, tire: TireParams) -> Any:
    """Longitudinal slip stiffness C_κ = 2·c_p·a²·exp(p_Kx3·dfz) [N], dfz = (Fz − Fz0)/Fz0.

    2·c_p·a² is the brush model's (Pacejka 2012, eq. 3.10) with the tire's own tread
    stiffness c_p and contact half-length a. With MF-Swift's patch, a² grows slightly
    faster than the load; a real tire's slip stiffness grows less than linearly
    (Pacejka 2012, eq. 4.E15, K_xκ = Fz (p_Kx1 + p_Kx2 dfz) exp(p_Kx3 dfz)), so the
    tread stiffness softens with the load by the Magic Formula's exponential factor,
    p_Kx3 = :attr:`TireParams.stiffness_load_exponent` (Fz0 = :attr:`TireParams.nominal_load`).
    """
    out, shape = _stiffness(half_length, normal_load, tire)
    return _shaped(out[0], shape)


def friction_load_factor(normal_load: Any, tire: TireParams) -> Any:
    """λ(Fz) = 1 + p_Dx2·dfz: the friction coefficients' load sensitivity (floored at
    :data:`LOAD_FACTOR_FLOOR`).

    The Magic Formula's peak factor μ_x = p_Dx1 + p_Dx2·dfz (Pacejka 2012, eq. 4.E13,
    §4.3.2) with p_Dx2/p_Dx1 = :attr:`TireParams.friction_load_sensitivity`: μ_s and
    μ_k of the surface both scale by λ, so the whole curve falls as the load rises.
    """
    out, shape = _stiffness(0.0, normal_load, tire)
    return _shaped(out[1], shape)


def brush_mu(slip: Any, normal_load: Any, cx: Any, slide_speed: Any, f: Friction,
             load_factor: Any = 1.0) -> Any:
    """Signed μ = Fx/Fz of the brush model at slip κ (module docstring; kernel
    :func:`tire_env.core.tire.brush_mu`).

    Args:
        slip: κ (steady state) or the transient slip κ' = u/σ_κ [-].
        normal_load: Fz [N].
        cx: slip stiffness C_κ [N].
        slide_speed: sliding speed |R_e ω − v| [m/s] for the kinetic friction.
        f: surface friction parameters (fields of floats, or arrays of the inputs' shape).
        load_factor: λ(Fz) that scales μ_s and μ_k (:func:`friction_load_factor`).
    """
    shape, (k, fz, c, vs, lf) = _flat(slip, normal_load, cx, slide_speed, load_factor)
    fc = friction_constants(f).reshape(-1, 5)
    if fc.shape[0] > 1:
        fc = np.ascontiguousarray(np.broadcast_to(fc.reshape(np.shape(f.mu_static) + (5,)),
                                                  shape + (5,))).reshape(-1, 5)
    out = np.empty(k.size)
    kt.brush_many(k, fz, c, vs, lf, fc, out)
    return _shaped(out, shape)


def mu_slip_curve(surface: Friction, slip: Any, *, normal_load: float, speed: float,
                  tire: TireParams | VehicleParams | str | None = None) -> np.ndarray:
    """Steady-state signed μ = Fx/Fz for an array of slips in [−1, 1].

    Args:
        surface: a :class:`~tire_env.surfaces.Surface` (or its name).
        slip: slip ratio(s) κ; negative slip (braking) gives negative μ.
        normal_load: Fz [N].
        speed: forward speed v [m/s]; the sliding speed is |κ|·v.
        tire: tire (or vehicle preset / name); default the passenger car's.

    Returns:
        μ with the shape of ``slip``.
    """
    from tire_env.surfaces import get_surface

    surf = get_surface(surface)
    if tire is None:
        tire = "passenger_car"
    tp = tire if isinstance(tire, TireParams) else get_vehicle(tire).tire
    fz = check_real("normal_load", normal_load, 0.0, low_open=True)
    v = check_real("speed", speed, 0.0)
    k = np.asarray(slip, dtype=float)
    if not np.all(np.isfinite(k)):
        raise ValueError("slip must be finite")
    if np.any((k < -1.0) | (k > 1.0)):
        raise ValueError(f"slip must lie in [-1, 1], got values in [{k.min():g}, {k.max():g}]")
    a = contact_half_length(fz, v, tp)
    cx = slip_stiffness(a, fz, tp)
    karr = np.atleast_1d(k)
    mu = brush_mu(karr, np.full_like(karr, fz), cx, np.abs(karr) * v, surf,
                  friction_load_factor(fz, tp))
    return mu.reshape(k.shape)


def peak(surface: Friction, *, normal_load: float, speed: float,
         tire: TireParams | VehicleParams | str | None = None,
         braking: bool = True, points: int = 4001) -> tuple[float, float]:
    """(slip at the peak, |μ| at the peak) of the steady-state curve, braking or driving."""
    k = np.linspace(0.0, -1.0 if braking else 1.0, points)
    mu = np.abs(mu_slip_curve(surface, k, normal_load=normal_load, speed=speed, tire=tire))
    i = int(np.argmax(mu))
    return float(k[i]), float(mu[i])
