"""Incremental wheel encoder: counts per revolution, quantized angle and speed.

The encoder counts edges of its code wheel (``counts_per_rev`` per revolution) and,
like a capture timer, latches the time of the last edge with a finite resolution
(here the time the true angle crossed that edge, from the true speed at the sample).
The speed is the M/T estimate over a window: the counts that passed divided by the
time between the first and the last of their edges, ω = Δc·(2π/cpr)/(T_k − T_{k−w}),
which is free of the ±1-count quantization of a plain count-per-window estimate. With
no edge in the window the wheel reads as stopped (ω = 0).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from tire_env._validation import check_real
from tire_env.core import encoder as _kernel


class EncoderReading(NamedTuple):
    """What the encoder reports at each sample (arrays of shape (..., n))."""

    counts: np.ndarray
    """accumulated count (int64)"""
    angle: np.ndarray
    """quantized angle counts·2π/cpr [rad]"""
    omega: np.ndarray
    """M/T speed estimate [rad/s]"""


class Encoder:
    """An incremental encoder read at a fixed sample rate.

    Args:
        counts_per_rev: edges per revolution (e.g. 2048 for a high-accuracy encoder).
        sample_rate_hz: rate at which it is read [Hz].
        omega_window: length of the M/T speed window [s] (at least one sample).
        timer_resolution: resolution of the edge-time capture [s] (0: exact).
    """

    def __init__(self, counts_per_rev: int = 2048, *, sample_rate_hz: float = 1000.0,
                 omega_window: float = 0.01, timer_resolution: float = 1e-6) -> None:
        if isinstance(counts_per_rev, bool) or not isinstance(counts_per_rev, int | np.integer) \
                or not 1 <= counts_per_rev <= 10**7:
            raise ValueError(f"counts_per_rev={counts_per_rev!r} is not valid; allowed an integer "
                             f"in [1, 10000000]")
        self.counts_per_rev = int(counts_per_rev)
        self.sample_rate_hz = check_real("sample_rate_hz", sample_rate_hz, 0.0, 1e7, low_open=True)
        self.omega_window = check_real("omega_window", omega_window, 0.0, 10.0, low_open=True)
        self.timer_resolution = check_real("timer_resolution", timer_resolution, 0.0, 1.0)
        self.window = max(1, round(self.omega_window * self.sample_rate_hz))
        self.resolution = 2.0 * math.pi / self.counts_per_rev
        self.eccentricity = 0.0
        self.eccentricity_phase = 0.0
        self.reset()

    def set_eccentricity(self, amplitude: float, phase: float = 0.0) -> None:
        """A code wheel mounted off-centre: the read angle is φ + A·sin(φ + φ₀) (a run-out
        e on code radius r gives A = e/r; 0 switches it off). The M/T speed then ripples
        by ±A·ω once per revolution."""
        self.eccentricity = check_real("eccentricity", amplitude, 0.0, 0.1)
        self.eccentricity_phase = check_real("phase", phase)

    def _imperfect(self, ang: np.ndarray) -> np.ndarray:
        if not self.eccentricity:
            return ang
        return ang + self.eccentricity * np.sin(ang + self.eccentricity_phase)

    def reset(self) -> None:
        """Forget the history (the next read starts a new record)."""
        self._hist_c: np.ndarray | None = None  # counts of the last `window` samples
        self._hist_e: np.ndarray | None = None  # their latched edge times
        self._last_a: np.ndarray | None = None  # angle and time of the last sample
        self._last_t: Any = None

    def counts(self, angle: Any) -> np.ndarray:
        """Count at true wheel angle(s) [rad]."""
        return np.floor(np.asarray(angle, dtype=float) / self.resolution).astype(np.int64)

    def read(self, t: np.ndarray, true_angle: np.ndarray, *, true_omega: Any = None
             ) -> EncoderReading:
        """Encoder output at sample times ``t`` (n,) for true angles (..., n).

        The latched time of the last edge is when the true angle crossed the boundary of
        the current count, interpolated linearly between the samples that bracket the
        crossing (a sample with no new count keeps the last edge). On the first read
        after :meth:`reset` the history is back-filled as if the wheel had turned at the
        true speed of the first sample (``true_omega``; default a finite difference of
        the angles), so the speed estimate is valid from the first sample.
        """
        t = np.asarray(t, dtype=float)
        if self._hist_c is not None and t.ndim == 1 and type(true_angle) is np.ndarray \
                and true_angle.shape == t.shape and true_angle.dtype == np.float64 and t.size:
            return self._read_row(t, true_angle)  # one wheel, after its first read
        ang = self._imperfect(np.asarray(true_angle, dtype=float))
        n = t.shape[-1]
        res = self.resolution
        c = np.floor(ang * (1.0 / res))
        if n == 0:
            empty = np.zeros(ang.shape)
            return EncoderReading(c.astype(np.int64), empty, empty)
        w = self.window
        if self._hist_c is None:
            if true_omega is None:
                om0 = np.gradient(ang, t, axis=-1)[..., :1] if n > 1 else np.zeros(
                    ang.shape[:-1] + (1,))
            else:
                om0 = np.broadcast_to(np.asarray(true_omega, dtype=float), ang.shape)[..., :1]
            self._hist_c, self._hist_e, self._last_a, self._last_t = back_fill(
                t[..., :1], ang[..., :1], om0, w, self.sample_rate_hz, res)
        if ang.ndim == 1:  # one wheel: the kernel on this encoder's own history
            hist_c, hist_e, omega = self._hist_c.copy(), self._hist_e.copy(), np.empty(n)
            _kernel.mt_speed_row(t, ang, c, float(self._last_t[-1]), float(self._last_a[-1]),
                                 hist_c, hist_e, res, self.timer_resolution, omega)
        else:
            omega, hist_c, hist_e = mt_speed(t, ang, c, self._last_t, self._last_a,
                                             self._hist_c, self._hist_e, res,
                                             self.timer_resolution)
        self._hist_c, self._hist_e = hist_c, hist_e
        self._last_a, self._last_t = ang[..., -1:], t[..., -1:]
        return EncoderReading(c.astype(np.int64), c * res, omega)


    def _read_row(self, t: np.ndarray, true_angle: np.ndarray) -> EncoderReading:
        """:meth:`read` of one wheel's samples (n,) after its first read: the compiled
        :func:`tire_env.core.encoder.read_row` on this encoder's own history."""
        n = t.shape[0]
        read_angle, angle, omega = np.empty(n), np.empty(n), np.empty(n)
        counts = np.empty(n, dtype=np.int64)
        hist_c, hist_e = self._hist_c, self._hist_e
        if hist_c.ndim != 1 or not hist_c.flags.writeable:  # (a fresh history: its own)
            hist_c, hist_e = hist_c.reshape(-1).copy(), hist_e.reshape(-1).copy()
        _kernel.read_row(np.ascontiguousarray(t), np.ascontiguousarray(true_angle),
                         self.eccentricity, self.eccentricity_phase, self.resolution,
                         self.timer_resolution, float(self._last_t[-1]),
                         float(self._last_a[-1]), hist_c, hist_e, read_angle, counts, angle,
                         omega)
        self._hist_c, self._hist_e = hist_c, hist_e
        self._last_a, self._last_t = read_angle[-1:], t[-1:]
        return EncoderReading(counts, angle, omega)


def back_fill(t0: np.ndarray, a0: np.ndarray, om0: np.ndarray, window: int, rate: float,
              res: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """History before the first sample (time t0, angle a0) as if the wheel had turned at
    om0: (counts and latched edge times of the ``window`` samples before it, angle and
    time of the sample just before it)."""
    back = np.arange(-window, 0) / rate
    past = a0 + om0 * back
    pc = np.floor(past * (1.0 / res))
    pb = np.where(om0 >= 0.0, pc, pc + 1.0) * res
    sm0 = np.abs(om0) < 1e-9
    pe = t0 + back - np.where(sm0, 0.0, (past - pb) / np.where(sm0, 1.0, om0))
    return pc, pe, past[..., -1:], t0 + back[-1]


def mt_speed(t: np.ndarray, ang: np.ndarray, c: np.ndarray, last_t: Any, last_a: np.ndarray,
             hist_c: np.ndarray, hist_e: np.ndarray, res: float, timer: float
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """M/T speed of samples (..., n) given the last sample before them and the history
    of the last ``window`` counts and edge times; returns (ω, new history counts, new
    history edge times). The compiled kernel :func:`tire_env.core.encoder.mt_speed_rows`,
    shared by :class:`Encoder` and the batched env."""
    shape = ang.shape
    n = shape[-1]
    w = hist_c.shape[-1]
    a2 = np.ascontiguousarray(ang, dtype=float).reshape(-1, n)
    rows = a2.shape[0]
    t2 = np.ascontiguousarray(np.broadcast_to(t, shape), dtype=float).reshape(rows, n)
    c2 = np.ascontiguousarray(c, dtype=float).reshape(rows, n)
    lt = np.ascontiguousarray(np.broadcast_to(last_t, shape[:-1] + (1,)),
                              dtype=float).reshape(rows)
    la = np.ascontiguousarray(np.broadcast_to(last_a, shape[:-1] + (1,)),
                              dtype=float).reshape(rows)
    hc = np.array(np.broadcast_to(hist_c, shape[:-1] + (w,)), dtype=float).reshape(rows, w)
    he = np.array(np.broadcast_to(hist_e, shape[:-1] + (w,)), dtype=float).reshape(rows, w)
    omega = np.empty((rows, n))
    _kernel.mt_speed_rows(t2, a2, c2, lt, la, hc, he, float(res), float(timer), omega)
    return (omega.reshape(shape), hc.reshape(shape[:-1] + (w,)),
            he.reshape(shape[:-1] + (w,)))
