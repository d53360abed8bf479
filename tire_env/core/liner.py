"""The specific force on the inner liner, written once as a compiled scalar kernel.

:func:`liner_samples` is the contour model of :mod:`tire_env.sensors.intelligent_tire`
(module docstring there): the sensor rides a circle of radius R_l outside the contact
patch and its edge zones, the flat chord of half-angle θ = asin(a/R) inside it, and turns
from one to the other over an edge zone of half-width ε with a quintic smoothstep S(u),
so that the speed factor s(ψ), its derivative and the tangent direction are continuous.
Every sample is evaluated on its own: away from its patch (|ψ| ≥ θ + ε) the
accelerations are ω²R_l and α·R_l plus gravity and hub; within it the exact contour
terms. The broadcasting numpy form the package used before is the tests' reference
(``tests/numpy_reference.py``).
"""

from __future__ import annotations

import math

import numpy as np

from tire_env.core._jit import njit

THETA_MIN = 1e-4
"""[rad] a patch narrower than this is treated as this wide"""
THETA_MAX = 1.2
"""[rad] a patch wider than this is treated as this wide"""

_SIN_THETA_MAX = math.sin(THETA_MAX)
_TWO_PI = 2.0 * math.pi
_HALF_PI = 0.5 * math.pi
_FAR = 1.5 * (1.0 + 1e-9)  # (θ + ε <= 1.5·θ, with room for the rounding)


@njit(inline=True)
def _sine(half_length: float, tire_radius: float) -> float:
    """sin θ = a/R of the patch's half-angle, clipped to [0, sin THETA_MAX]."""
    return min(max(half_length / tire_radius, 0.0), _SIN_THETA_MAX)


@njit(inline=True)
def _angle(sine: float) -> float:
    return max(math.asin(sine), THETA_MIN)


@njit(inline=True)
def half_angle(half_length: float, tire_radius: float) -> float:
    """Half-angle θ = asin(a/R) that the contact patch subtends at the wheel centre [rad]."""
    return _angle(_sine(half_length, tire_radius))


@njit(inline=True)
def _on_circle(ang: float, om: float, al: float, fx: float, fz: float, liner_radius: float,
               radial: bool) -> tuple[float, float]:
    """:func:`liner_point` away from the patch: ω²R_l and α·R_l plus gravity and hub."""
    cb, sb = math.cos(ang), math.sin(ang)
    rad = om * om * liner_radius + (fx * sb + fz * cb) if radial else 0.0
    return rad, al * liner_radius + (fz * sb - fx * cb)


@njit(inline=True)
def liner_point(ang: float, om: float, al: float, half_length: float, fx: float, fz: float,
                liner_radius: float, tire_radius: float, eps_max: float, radial: bool
                ) -> tuple[float, float]:
    """(radial, circumferential) specific force of one sample [m/s^2] (arguments as
    :func:`liner_samples`'; ``eps_max`` is the edge zone's largest half-angle). The radial
    is 0.0 where ``radial`` is False."""
    psi = (ang + math.pi) % _TWO_PI - math.pi
    x = abs(psi)
    # on the circle beyond θ + ε <= 1.5·θ <= 1.5·max(r·π/2, θ_min), r = a/R (asin r <= r·π/2
    # on [0, 1]): most samples are, and need no asin to tell
    sine = _sine(half_length, tire_radius)
    if x >= _FAR * max(sine * _HALF_PI, THETA_MIN):
        return _on_circle(ang, om, al, fx, fz, liner_radius, radial)
    theta = _angle(sine)  # (half_angle)
    eps = min(eps_max, 0.5 * theta)
    if x >= theta + eps:  # on the circle
        return _on_circle(ang, om, al, fx, fz, liner_radius, radial)
    sg = 1.0 if psi > 0.0 else (-1.0 if psi < 0.0 else 0.0)
    d_s = liner_radius * (math.sin(theta) / theta - 1.0)
    # u: 0 on the circle side of an edge zone, 1 on the chord side
    u = min(max((theta + eps - x) * (0.5 / eps), 0.0), 1.0)
    u2 = u * u
    w = u2 * u * (10.0 + u * (6.0 * u - 15.0))  # weight of the chord, S(u)
    v = 1.0 - u
    dw = (15.0 / eps) * (u2 * v * v)  # |dw/dψ| = S'(u)/(2ε)
    # speed factor s(ψ) = R_l + w·(s_chord − R_l) and ds/dψ
    s = liner_radius + w * d_s
    ds = (sg * dw) * (-d_s)
    # tangent direction γ = π − sgn(ψ)·B(|ψ|), B = |ψ| − W + θ(1 − w), W = ∫₀^|ψ| w
    # = θ − 2ε·Σ(u) in and inside the zone (Σ = ∫S = u⁶ − 3u⁵ + 2.5u⁴)
    sig = u2 * u2 * (2.5 + u * (u - 3.0))
    big_w = x if u >= 1.0 else theta - (2.0 * eps) * sig
    turn = sg * ((x - big_w) + theta * (1.0 - w))
    om2 = om * om
    cb, sb = math.cos(turn), math.sin(turn)
    # projected on T = (−cos B, sin B) and the inward normal N = (sin B, cos B)
    circ = (om2 * ds + al * s) + (fz * sb - fx * cb)
    rad = 0.0
    if radial:
        # bending rate b(ψ) = −dγ/dψ: 1 − w on the circle/flat, plus the edge kink
        b = (1.0 - w) + theta * dw
        rad = om2 * (s * b) + (fx * sb + fz * cb)
    return rad, circ


@njit
def liner_samples(angle: np.ndarray, omega: np.ndarray, alpha: np.ndarray,
                  half_length: np.ndarray, fx: np.ndarray, fz: np.ndarray,
                  liner_radius: float, tire_radius: float, edge_length: float,
                  radial: bool, rad_out: np.ndarray, circ_out: np.ndarray) -> None:
    """(radial, circumferential) specific force of n samples (all arguments (n,)) into
    ``rad_out`` and ``circ_out`` [m/s^2] (:func:`liner_point` of each).

    ``angle`` is the sensor's angle from the contact centre (any value), ``omega`` and
    ``alpha`` the wheel speed and angular acceleration, ``half_length`` the patch the
    sensor sees, ``fx``/``fz`` the specific force of gravity and hub along and normal to
    the road. ``radial=False`` leaves ``rad_out`` untouched.
    """
    eps_max = 0.5 * edge_length / liner_radius
    for k in range(angle.shape[0]):
        rad, circ = liner_point(angle[k], omega[k], alpha[k], half_length[k], fx[k], fz[k],
                                liner_radius, tire_radius, eps_max, radial)
        circ_out[k] = circ
        if radial:
            rad_out[k] = rad


@njit
def half_angles(half_length: np.ndarray, tire_radius: float, out: np.ndarray) -> None:
    """:func:`half_angle` of n half-lengths (n,) into ``out`` (n,)."""
    for k in range(half_length.shape[0]):
        out[k] = half_angle(half_length[k], tire_radius)
