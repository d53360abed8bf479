"""The contour model's numpy face (:mod:`tire_env.sensors.intelligent_tire`'s docstring
gives the model): the specific force on the liner for arrays of samples, the patch's
half-angle, and the interpolation of physics states to sample times. Each sample is
evaluated by the compiled kernels of :mod:`tire_env.core.liner`; everything here is
importable from :mod:`tire_env.sensors.intelligent_tire` too."""

from __future__ import annotations

from typing import Any

import numpy as np

from tire_env.core.liner import half_angles, liner_samples
from tire_env.params import GRAVITY


def patch_half_angle(half_length: Any, tire_radius: float) -> Any:
    """Half-angle θ = asin(a/R) that the contact patch subtends at the wheel centre [rad]
    (:func:`tire_env.core.liner.half_angle` of every element)."""
    hl = np.asarray(half_length, dtype=float)
    out = np.empty(hl.shape)
    half_angles(np.ascontiguousarray(hl).reshape(-1), tire_radius, out.reshape(-1))
    return out if out.ndim else float(out)


def liner_acceleration(position_angle: Any, omega: Any, alpha: Any, half_length: Any,
                       liner_radius: float, *, tire_radius: float, edge_length: float,
                       grade: Any = 0.0, hub_accel_x: Any = 0.0, hub_accel_z: Any = 0.0,
                       gravity: float = GRAVITY, radial: bool = True
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Specific force on the inner liner in the sensor axes, noise-free (module docstring).

    Every argument broadcasts (a leading batch axis of N wheels, a trailing axis of
    samples, or both).

    Args:
        position_angle: ψ, the sensor's angle from the contact centre, positive in the
            direction of rotation [rad] (any value; it is wrapped to [−π, π)).
        omega: wheel speed ω [rad/s].
        alpha: wheel angular acceleration α [rad/s^2].
        half_length: contact half-length a of the tire model [m].
        liner_radius: R_l [m].
        tire_radius: unloaded outer radius R [m] (sets θ = asin(a/R)).
        edge_length: length of each edge (transition) zone along the liner [m]; its
            half-width is clipped to θ/2 so that the two zones never overlap.
        grade: road grade angle β [rad], positive uphill in the direction of travel.
        hub_accel_x: hub acceleration along the road, forward positive [m/s^2].
        hub_accel_z: hub acceleration normal to the road, up positive [m/s^2].
        gravity: g [m/s^2] (0 removes gravity).
        radial: False skips the radial axis (returned as None).

    Returns:
        (radial, circumferential) [m/s^2]. Radial is positive toward the wheel centre
        (ω²R_l on the undeformed part at constant speed, plus g·cos(ψ − β) from
        gravity); circumferential is positive in the direction of the sensor's motion.
    """
    # gravity and hub acceleration: f = a_hub − g_vec, g_vec = −g(sin β, cos β) in the
    # road frame
    fx = hub_accel_x + gravity * np.sin(grade)
    fz = hub_accel_z + gravity * np.cos(grade)
    return _liner(np.asarray(position_angle, dtype=float), omega, alpha,
                  np.asarray(half_length, dtype=float), liner_radius, tire_radius,
                  edge_length, fx, fz, radial)  # type: ignore[return-value]


def _liner(angle: Any, omega: Any, alpha: Any, half_length: Any, liner_radius: float,
           tire_radius: float, edge_length: float, fx: Any, fz: Any, radial: bool
           ) -> tuple[np.ndarray | None, np.ndarray]:
    """:func:`liner_acceleration` from the unwrapped angle and the specific force of
    gravity and hub in the road frame (fx, fz); ``radial=False`` computes the
    circumferential axis only (radial None). The arguments broadcast; the compiled kernel
    :func:`tire_env.core.liner.liner_samples` evaluates each sample."""
    args = np.broadcast_arrays(angle, omega, alpha, half_length, fx, fz)
    shape = args[0].shape
    flat = [np.ascontiguousarray(v, dtype=float).reshape(-1) for v in args]
    circ = np.empty(shape)
    rad = np.empty(shape) if radial else _NO_RADIAL
    liner_samples(*flat, liner_radius, tire_radius, edge_length, radial, rad.reshape(-1),
                  circ.reshape(-1))
    return (rad if radial else None), circ


_NO_RADIAL = np.empty(0)  # the kernel's radial output when it is not wanted


def _interp_index(t_states: np.ndarray, times: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                                     np.ndarray]:
    """Physics step of each time, the fraction into it (held at the ends), its length."""
    k = len(t_states) - 1
    i = np.minimum(np.maximum(np.searchsorted(t_states, times, side="right") - 1, 0), k - 1)
    h = t_states[i + 1] - t_states[i]
    frac = np.minimum(np.maximum((times - t_states[i]) / h, 0.0), 1.0)
    return i, frac, h


def _lin_i(y: Any, i: np.ndarray, frac: np.ndarray, k1: int) -> Any:
    """A state interpolated linearly at step indices/fractions (scalars pass through)."""
    arr = np.asarray(y, dtype=float)
    if arr.ndim == 0:
        return float(arr)
    if arr.shape[-1] != k1:
        raise ValueError(f"a state array must have {k1} values along its last axis like t, "
                         f"got shape {arr.shape}")
    y0 = arr[..., i]
    return y0 + frac * (arr[..., i + 1] - y0)


def _lin_m(y: Any, lin: np.ndarray) -> Any:
    """A state interpolated linearly to the internal samples (scalars pass through)."""
    arr = np.asarray(y, dtype=float)
    if arr.ndim == 0:
        return float(arr)
    if arr.shape[-1] != lin.shape[0]:
        raise ValueError(f"a state array must have {lin.shape[0]} values along its last axis "
                         f"like t, got shape {arr.shape}")
    return arr @ lin
