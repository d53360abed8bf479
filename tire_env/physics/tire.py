"""Brush tire with a parabolic pressure distribution: geometry, steady state, transient.

Conventions (docs/environments.md, "Units and signs"): slip κ = (R_e·ω − v)/max(v, v_ε), negative when braking;
Fx is the force on the vehicle, positive forward, so braking gives Fx < 0 and μ < 0.

Steady state. With theoretical slip σ = κ/(1+κ) and the adhesion parameter
θ = C_κ/(3 μ_s Fz), the normalised breakaway position is s = min(1, θ|σ|): the front
part (1 − s) of the patch adheres, the rear part slides. Integrating the brush
deflection over the adhesion zone and the parabolic pressure times the kinetic
friction over the sliding zone gives (Svendenius & Wittenmark 2003, "Brush tire model
with increased flexibility", eqs. 10–12; Pacejka 2012, eq. 3.21 for μ_s = μ_k):

    μ(κ) = sgn(κ) · [ 3 μ_s s (1 − s)² + μ_k(v_slide) s² (3 − 2 s) ]

With μ_s = μ_k this is Pacejka's 3θσ − 3(θσ)² + (θσ)³. A kinetic friction that is lower
than the static one and decays with the sliding speed (Stribeck-like,
μ_k(v_s) = μ_∞ + (μ_k0 − μ_∞)·exp(−v_s/v_St)) gives the curve its peak and its fall
toward the locked-wheel value.

Transient. The contact deflection u [m] relaxes with the relaxation length
σ_κ = C_κ/k_x (carcass stiffness k_x):

    du/dt = V_s − max(|v|, v_ε)·u/σ_κ ,   κ' = u/σ_κ ,   Fx = μ(κ')·Fz

(Pacejka 2012, eq. 7.8, with the low-speed floor v_ε). It has no division by the
speed, its steady state is κ' = V_s/max(|v|, v_ε) — the slip definition above — and
at standstill it simply relaxes, so a wheel held at rest stays at rest.

All functions broadcast over numpy arrays and also take plain floats.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from tire_env._validation import check_real
from tire_env.params import TireParams, VehicleParams, get_vehicle
from tire_env.physics._ops import ops_for

SPEED_EPS = 0.5
"""v_ε [m/s]: the speed floor of the slip definition and of the relaxation."""

_TINY = 1e-9


class Friction(Protocol):
    """Friction parameters of a road surface (a :class:`~tire_env.surfaces.Surface`,
    or the same attributes as arrays for a batch of wheels)."""

    mu_static: Any
    mu_kinetic: Any
    mu_sliding: Any
    stribeck_speed: Any
    stiffness_factor: Any


def vertical_stiffness(speed: Any, tire: TireParams) -> Any:
    """k_z(v, p) [N/m]: pressure stiffening and centrifugal (speed) stiffening."""
    return tire.pressure_stiffness * (1.0 + tire.speed_stiffening * abs(speed))


def deflection(normal_load: Any, speed: Any, tire: TireParams) -> Any:
    """Vertical deflection δ = Fz / k_z(v, p) [m], kept below the radius."""
    d = normal_load / vertical_stiffness(speed, tire)
    return ops_for(d).clip(d, 0.0, 0.9 * tire.radius)


def contact_geometry(normal_load: Any, speed: Any, tire: TireParams) -> tuple[Any, Any]:
    """(contact half-length a, effective rolling radius R_e) [m] from one deflection δ.

    a = shape·√(2Rδ − δ²), the chord of the deflected circle; R_e ≈ R − δ/3
    (Pacejka 2012, §7.2.2 for radial tires).
    """
    d = normal_load / (tire.pressure_stiffness * (1.0 + tire.speed_stiffening * abs(speed)))
    xp = ops_for(d)
    d = xp.clip(d, 0.0, 0.9 * tire.radius)
    a = tire.contact_shape_factor * xp.sqrt(xp.maximum(d * (2.0 * tire.radius - d), 0.0))
    return a, tire.radius - d / 3.0


def contact_half_length(normal_load: Any, speed: Any, tire: TireParams) -> Any:
    """Contact half-length a = shape·√(2Rδ − δ²) [m] (chord of the deflected circle)."""
    return contact_geometry(normal_load, speed, tire)[0]


def effective_radius(normal_load: Any, speed: Any, tire: TireParams) -> Any:
    """Effective rolling radius R_e ≈ R − δ/3 [m] (Pacejka 2012, §7.2.2 for radial tires)."""
    return contact_geometry(normal_load, speed, tire)[1]


def slip_stiffness(half_length: Any, tire: TireParams, stiffness_factor: Any = 1.0) -> Any:
    """Longitudinal slip stiffness C_κ = 2·c_p·a² [N] (Pacejka 2012, eq. 3.10).

    ``stiffness_factor`` is the surface's effective scaling of the tread stiffness
    (compliant surfaces such as snow or loose cobblestones make the tread look softer).
    """
    return 2.0 * tire.tread_stiffness * stiffness_factor * half_length * half_length


def relaxation_length(cx: Any, tire: TireParams) -> Any:
    """Longitudinal relaxation length σ_κ = C_κ/k_x [m] (Pacejka 2012, eq. 7.14)."""
    xp = ops_for(cx)
    return xp.maximum(cx / tire.carcass_stiffness, 1e-4)


def kinetic_friction(slide_speed: Any, f: Friction) -> Any:
    """μ_k(v_s) = μ_∞ + (μ_k0 − μ_∞)·exp(−v_s/v_St): Stribeck-like decay with sliding speed."""
    xp = ops_for(slide_speed)
    return f.mu_sliding + (f.mu_kinetic - f.mu_sliding) * xp.exp(-abs(slide_speed) / f.stribeck_speed)


def brush_mu(slip: Any, normal_load: Any, cx: Any, slide_speed: Any, f: Friction) -> Any:
    """Signed μ = Fx/Fz of the brush model at slip κ (module docstring).

    Args:
        slip: κ (steady state) or the transient slip κ' = u/σ_κ [-].
        normal_load: Fz [N].
        cx: slip stiffness C_κ [N].
        slide_speed: sliding speed |R_e ω − v| [m/s] for the kinetic friction.
        f: surface friction parameters.
    """
    return brush_mu_at(slip, adhesion_parameter(cx, normal_load, f), slide_speed, f)


def adhesion_parameter(cx: Any, normal_load: Any, f: Friction) -> Any:
    """θ = C_κ/(3 μ_s Fz) of the brush model (floored away from 0/0)."""
    xp = ops_for(normal_load)
    return xp.maximum(cx, _TINY) / (3.0 * f.mu_static * xp.maximum(normal_load, _TINY))


def brush_mu_at(slip: Any, theta: Any, slide_speed: Any, f: Friction) -> Any:
    """:func:`brush_mu` given the adhesion parameter θ (:func:`adhesion_parameter`)."""
    xp = ops_for(slip)
    t_abs = theta * abs(slip)
    # s = min(1, θ|κ|/(1+κ)) without dividing by zero at lock (κ = −1): when
    # 1 + κ <= θ|κ| the whole patch slides.
    s = t_abs / xp.maximum(1.0 + slip, xp.maximum(t_abs, _TINY))
    lam = 1.0 - s
    mu_k = kinetic_friction(slide_speed, f)
    mu = 3.0 * f.mu_static * s * lam * lam + mu_k * s * s * (3.0 - 2.0 * s)
    return xp.copysign(mu, slip)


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
    cx = slip_stiffness(a, tp, surf.stiffness_factor)
    karr = np.atleast_1d(k)
    mu = brush_mu(karr, np.full_like(karr, fz), cx, np.abs(karr) * v, surf)
    return mu.reshape(k.shape)


def peak(surface: Friction, *, normal_load: float, speed: float,
         tire: TireParams | VehicleParams | str | None = None,
         braking: bool = True, points: int = 4001) -> tuple[float, float]:
    """(slip at the peak, |μ| at the peak) of the steady-state curve, braking or driving."""
    k = np.linspace(0.0, -1.0 if braking else 1.0, points)
    mu = np.abs(mu_slip_curve(surface, k, normal_load=normal_load, speed=speed, tire=tire))
    i = int(np.argmax(mu))
    return float(k[i]), float(mu[i])
