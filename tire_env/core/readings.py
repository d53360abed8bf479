"""The chassis accelerometer's and the torque sensor's readings, written once as compiled
scalar kernels (for one wheel's samples or N wheels' rows).

A reading is the true value with the sensor's gain error and offsets, white noise
σ·z from standard normals drawn outside (``rng.normal(0, σ)`` is 0 + σ·z), saturation at
± the range and quantisation to the resolution (round half to even, as ``np.rint``).
:func:`tire_env.sensors.vehicle.read_acceleration` and
:func:`~tire_env.sensors.vehicle.read_torque` are their faces.
"""

from __future__ import annotations

import numpy as np

from tire_env.core._jit import njit


@njit(inline=True)
def saturate_quantise(v: float, full_range: float, resolution: float) -> float:
    """``v`` saturated at ± ``full_range`` and quantised to ``resolution`` (0: none)."""
    if v < -full_range:  # (a NaN passes through, as np.minimum / np.maximum give it)
        v = -full_range
    elif v > full_range:
        v = full_range
    if resolution > 0.0:
        v = np.rint(v / resolution) * resolution
    return v


@njit
def acceleration_rows(a: np.ndarray, bias: np.ndarray, extra: np.ndarray, z: np.ndarray,
                      std: float, full_range: float, resolution: float, out: np.ndarray
                      ) -> None:
    """The chassis accelerometer's readings (R, k) of the true a_x ``a`` (R, k) plus each
    row's ``bias`` (R,) and injected ``extra`` bias (R,): noise σ = ``std`` from the
    normals ``z`` (R, k) (unread when σ is 0), saturation at ± ``full_range``,
    quantisation to ``resolution``."""
    for r in range(a.shape[0]):
        for j in range(a.shape[1]):
            v = a[r, j] + bias[r] + extra[r]
            if std > 0.0:
                v = v + (0.0 + std * z[r, j])
            out[r, j] = saturate_quantise(v, full_range, resolution)


@njit
def torque_rows(tau: np.ndarray, relative_error: float, z: np.ndarray, std: float,
                full_range: float, resolution: float, out: np.ndarray) -> None:
    """The torque sensor's readings (R, k) of the true torque ``tau`` (R, k): gain error
    (1 + ``relative_error``)·τ, noise σ = ``std`` from ``z`` (R, k) (unread when σ is 0),
    saturation at ± ``full_range``, quantisation to ``resolution``."""
    gain = 1.0 + relative_error
    for r in range(tau.shape[0]):
        for j in range(tau.shape[1]):
            v = tau[r, j] * gain
            if std > 0.0:
                v = v + (0.0 + std * z[r, j])
            out[r, j] = saturate_quantise(v, full_range, resolution)
