"""The wheel encoder's M/T speed, written once as a compiled scalar kernel.

:func:`mt_speed_row` is the speed estimate of :mod:`tire_env.sensors.encoder` for one
wheel: each sample with a new count latches the time its angle crossed that count's
boundary (interpolated between the samples that bracket the crossing, rounded to the
capture timer's resolution); a sample without one keeps the last edge; the speed is the
counts of the last ``w`` samples over the time between their first and last edges,
ω = Δc·res/(T_k − T_{k−w}), and 0 with no edge in the window. :func:`mt_speed_rows`
runs it over N wheels. The numpy form it replaced is the tests' reference
(``tests/numpy_reference.py``).
"""

from __future__ import annotations

import math

import numpy as np

from tire_env.core._jit import njit


@njit
def mt_speed_row(t: np.ndarray, ang: np.ndarray, c: np.ndarray, last_t: float,
                 last_a: float, hist_c: np.ndarray, hist_e: np.ndarray, res: float,
                 timer: float, omega: np.ndarray) -> None:
    """One wheel's M/T speed at its samples (n,) into ``omega`` (n,).

    ``last_t``/``last_a`` are the time and angle of the sample before these, ``hist_c``/
    ``hist_e`` (w,) the counts and latched edge times of the last w samples; both
    histories are advanced in place.
    """
    n = ang.shape[0]
    w = hist_c.shape[0]
    inv_timer = 1.0 / timer if timer > 0.0 else 0.0
    all_c = np.empty(w + n)
    all_e = np.empty(w + n)
    all_c[:w] = hist_c
    all_e[:w] = hist_e
    pc, pa, pt, pe = hist_c[w - 1], last_a, last_t, hist_e[w - 1]
    for i in range(n):
        ti, ai, ci = t[i], ang[i], c[i]
        if ci != pc:  # a new count: the time the angle crossed its boundary
            boundary = (ci if ci > pc else ci + 1.0) * res
            pe = ti - (ai - boundary) * (ti - pt) / (ai - pa)
            if timer > 0.0:
                pe = np.rint(pe * inv_timer) * timer
        all_c[w + i] = ci
        all_e[w + i] = pe  # a sample without a new count keeps the last edge
        pc, pa, pt = ci, ai, ti
    for j in range(n):
        dc = all_c[j + w] - all_c[j]
        de = all_e[j + w] - all_e[j]
        omega[j] = dc * res / de if dc != 0.0 and de > 0.0 else 0.0
    hist_c[:] = all_c[n:]
    hist_e[:] = all_e[n:]


@njit
def mt_speed_rows(t: np.ndarray, ang: np.ndarray, c: np.ndarray, last_t: np.ndarray,
                  last_a: np.ndarray, hist_c: np.ndarray, hist_e: np.ndarray, res: float,
                  timer: float, omega: np.ndarray) -> None:
    """:func:`mt_speed_row` of N wheels: rows of (N, n) samples, (N,) last samples and
    (N, w) histories (advanced in place); speeds into ``omega`` (N, n)."""
    for r in range(ang.shape[0]):
        mt_speed_row(t[r], ang[r], c[r], last_t[r], last_a[r], hist_c[r], hist_e[r], res,
                     timer, omega[r])


@njit
def read_angles(true_angle: np.ndarray, eccentricity: float, phase: float, res: float,
                read_angle: np.ndarray, counts: np.ndarray, angle: np.ndarray) -> None:
    """The angles (n,) the code wheel shows at true angles ``true_angle`` (φ + A·sin(φ + φ₀)
    off-centre, else φ; into ``read_angle``), their counts (``counts``, as floats) and
    quantised angles (``angle``)."""
    inv = 1.0 / res
    for i in range(true_angle.shape[0]):
        a = true_angle[i]
        if eccentricity != 0.0:
            a = a + eccentricity * math.sin(a + phase)
        read_angle[i] = a
        c = math.floor(a * inv)
        counts[i] = c
        angle[i] = c * res


@njit
def read_row(t: np.ndarray, true_angle: np.ndarray, eccentricity: float, phase: float,
             res: float, timer: float, last_t: float, last_a: float, hist_c: np.ndarray,
             hist_e: np.ndarray, read_angle: np.ndarray, counts: np.ndarray,
             angle: np.ndarray, omega: np.ndarray) -> None:
    """One wheel's encoder reading of its true angles (n,) at times ``t`` (n,): the read
    angle, count (``counts``, int64) and quantised angle of :func:`read_angles`, and the
    M/T speed (:func:`mt_speed_row`, the histories advanced in place; ``last_t``/``last_a``
    the previous sample's time and read angle)."""
    n = t.shape[0]
    c = np.empty(n)
    read_angles(true_angle, eccentricity, phase, res, read_angle, c, angle)
    for i in range(n):
        counts[i] = np.int64(c[i])
    mt_speed_row(t, read_angle, c, last_t, last_a, hist_c, hist_e, res, timer, omega)
