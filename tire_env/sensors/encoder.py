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

_min = np.minimum.reduce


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
        self.reset()

    def reset(self) -> None:
        """Forget the history (the next read starts a new record)."""
        self._hist_c: np.ndarray | None = None  # counts of the last `window` samples
        self._hist_e: np.ndarray | None = None  # their latched edge times

    def counts(self, angle: Any) -> np.ndarray:
        """Count at true wheel angle(s) [rad]."""
        return np.floor(np.asarray(angle, dtype=float) / self.resolution).astype(np.int64)

    def read(self, t: np.ndarray, true_angle: np.ndarray, *, true_omega: Any = None
             ) -> EncoderReading:
        """Encoder output at sample times ``t`` (n,) for true angles (..., n).

        The latched time of the last edge is the time the true angle crossed the current
        count's boundary, from the true speed at the sample (``true_omega``; default a
        finite difference of the angles). On the first read after :meth:`reset` the
        history is back-filled as if the wheel had turned at that speed before, so the
        speed estimate is valid from the first sample.
        """
        t = np.asarray(t, dtype=float)
        ang = np.asarray(true_angle, dtype=float)
        n = t.shape[-1]
        res = self.resolution
        c = np.floor(ang * (1.0 / res))
        if n == 0:
            empty = np.zeros(ang.shape)
            return EncoderReading(c.astype(np.int64), empty, empty)
        if true_omega is None:
            om = np.gradient(ang, t, axis=-1) if n > 1 else np.zeros(ang.shape)
        elif type(true_omega) is np.ndarray and true_omega.shape == ang.shape \
                and true_omega.dtype == np.float64:
            om = true_omega
        else:
            om = np.broadcast_to(np.asarray(true_omega, dtype=float), ang.shape)
        # time the angle crossed the boundary of the current count (forward or backward)
        quantized = None
        if float(_min(om, axis=None)) >= 1e-9:  # turning forward at every sample
            quantized = c * res
            edge = t - (ang - quantized) / om
        else:
            boundary = np.where(om >= 0.0, c, c + 1.0) * res
            small = np.abs(om) < 1e-9
            edge = t - np.where(small, 0.0, (ang - boundary) / np.where(small, 1.0, om))
        if self.timer_resolution > 0.0:
            edge = np.rint(edge * (1.0 / self.timer_resolution)) * self.timer_resolution
        w = self.window
        if self._hist_c is None:
            back = np.arange(-w, 0) / self.sample_rate_hz
            om0 = om[..., :1]
            past = ang[..., :1] + om0 * back
            pc = np.floor(past * (1.0 / res))
            pb = np.where(om0 >= 0.0, pc, pc + 1.0) * res
            sm0 = np.abs(om0) < 1e-9
            self._hist_c = pc
            self._hist_e = t[0] + back - np.where(sm0, 0.0, (past - pb) / np.where(sm0, 1.0, om0))
        all_c = np.concatenate((self._hist_c, c), axis=-1)
        all_e = np.concatenate((self._hist_e, edge), axis=-1)
        dc = all_c[..., w:] - all_c[..., :-w]
        de = all_e[..., w:] - all_e[..., :-w]
        ok = (dc != 0.0) & (de > 0.0)
        omega = dc * res / de if ok.all() else np.where(ok, dc * res / np.where(ok, de, 1.0),
                                                         0.0)
        self._hist_c = all_c[..., -w:]
        self._hist_e = all_e[..., -w:]
        return EncoderReading(c.astype(np.int64), c * res if quantized is None else quantized,
                              omega)
