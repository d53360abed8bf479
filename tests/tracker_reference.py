"""The plain Python revolution tracker the compiled one (estimators/tracker_kernel.py)
replaced: one wheel's samples in a growing numpy buffer, each completed window estimated
by ``estimate_revolution``. Tests hold both trackers of the package
(``ContactPatchTracker``, ``BatchPatchTracker``) to it, report for report
(tests/test_contact_patch.py, tests/test_vector.py); nothing in the package imports it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from estimators.contact_patch import (
    _DEFAULT,
    TOO_FEW,
    TOO_LONG,
    TWO_PI,
    PatchConfig,
    RevolutionEstimate,
    _as_chunk,
    _check_angle,
    _check_rate,
    _check_spacing,
    _check_times,
    _invalid,
    estimate_revolution,
    locate_patch,
)


class ReferenceTracker:
    """Streaming form of :func:`estimate_contact_patch`: push chunks of samples as they
    arrive, get back the revolutions they complete.

    Args:
        sample_rate_hz: nominal sample rate [Hz]; chunks whose times do not match it are
            a ValueError.
        patch_angle: encoder angle of the contact centre [rad]; default: located once
            from the first two revolutions of data.
        full_scale: sensor saturation level [m/s^2], to flag clipped peaks.
        config: processing settings.
        max_revolution_time: buffer length [s]; a revolution that does not complete
            within it is reported invalid and dropped (stuck encoder, standstill).
    """

    def __init__(self, sample_rate_hz: float, *, patch_angle: float | None = None,
                 full_scale: float | None = None, config: PatchConfig | None = None,
                 max_revolution_time: float = 10.0) -> None:
        self.sample_rate_hz = _check_rate(sample_rate_hz)
        self.full_scale = None if full_scale is None else float(full_scale)
        self.config = config or _DEFAULT
        if not (isinstance(max_revolution_time, int | float) and math.isfinite(max_revolution_time)
                and max_revolution_time > 0.0):
            raise ValueError(f"max_revolution_time={max_revolution_time!r} must be a positive "
                             f"number of seconds")
        self.max_revolution_time = float(max_revolution_time)
        self._capacity = int(math.ceil(max_revolution_time * self.sample_rate_hz)) + 1
        self._given_angle = None if patch_angle is None else _check_angle(patch_angle)
        self.reset()

    def reset(self) -> None:
        """Drop buffered samples (the patch angle, if located, is kept)."""
        located = getattr(self, "patch_angle", None)
        self.patch_angle: float | None = self._given_angle if located is None else located
        self._buf = np.empty((4, 2 * self._capacity + 64))
        self._n = 0  # samples in the buffer
        self._rev: int | None = None  # window being filled
        self._hi = math.inf  # encoder angle that completes it
        self._last_t = -math.inf
        self._checked = 0  # samples whose spacing has been checked against the rate

    def _append(self, *cols: np.ndarray) -> None:
        m = len(cols[0])
        if self._n + m > self._buf.shape[1]:
            grown = np.empty((4, 2 * (self._n + m)))
            grown[:, :self._n] = self._buf[:, :self._n]
            self._buf = grown
        k = self._n
        for row, col in enumerate(cols):
            self._buf[row, k:k + m] = col
        self._n += m

    def _drop(self, k: int) -> None:
        """Forget the first k buffered samples."""
        rest = self._n - k
        if rest > 0:
            self._buf[:, :rest] = self._buf[:, k:self._n]
        self._n = max(rest, 0)
        self._checked = max(self._checked - k, 0)

    def push(self, t: Any, circumferential: Any, encoder_angle: Any, speed: Any
             ) -> list[RevolutionEstimate]:
        """Add samples; return the revolutions completed by them (possibly none)."""
        tt, x, phi, v = _as_chunk(t, circumferential, encoder_angle, speed)
        _check_times(tt)
        n = len(tt)
        if n == 0:
            return []
        if tt[0] <= self._last_t:
            raise ValueError(f"t must continue after the last pushed sample (t={self._last_t!r}),"
                             f" got t[0]={tt[0]!r}")
        fs = self.sample_rate_hz
        first_gap = tt[0] - self._last_t
        if first_gap < 0.98 / fs:
            raise ValueError(f"sample_rate_hz={fs:g} does not match the sample times: samples are "
                             f"{first_gap * 1e3:.4g} ms apart ({1.0 / first_gap:.6g} Hz)")
        self._last_t = float(tt[-1])
        self._append(tt, x, phi, v)
        # the spacing against the rate, over what has arrived (cheap: every 64 samples)
        if self._n - self._checked >= 64:
            _check_spacing(self._buf[0, self._checked:self._n], fs)
            self._checked = self._n
        out: list[RevolutionEstimate] = []
        if self.patch_angle is None:
            self._try_locate()
            if self.patch_angle is None:
                if self._n > self._capacity:
                    self._drop(self._n - self._capacity // 2)
                return out
        last = float(phi[-1]) if math.isfinite(phi[-1]) else self._last_angle()
        while True:
            if self._rev is None:
                first = self._first_angle()
                if first is None:
                    break
                self._rev = int(math.floor((first - self.patch_angle + math.pi) / TWO_PI)) + 1
                self._hi = self.patch_angle + TWO_PI * self._rev + math.pi
            if not last >= self._hi:
                if self._n > self._capacity:
                    # the window has not completed within the buffer: report and re-sync
                    buf = self._buf
                    out.append(_invalid(self._rev, float(buf[0, 0]), float(buf[0, self._n - 1]),
                                        self._n, TOO_LONG))
                    self._drop(self._n - 1)
                    self._rev = None
                break
            out.append(self._process())
            self._rev += 1
            self._hi += TWO_PI
        return out

    def _first_angle(self) -> float | None:
        phis = self._buf[2, :self._n]
        fin = np.flatnonzero(np.isfinite(phis))
        return float(phis[fin[0]]) if len(fin) else None

    def _last_angle(self) -> float:
        phis = self._buf[2, :self._n]
        fin = np.flatnonzero(np.isfinite(phis))
        return float(phis[fin[-1]]) if len(fin) else -math.inf

    def _process(self) -> RevolutionEstimate:
        """Estimate the completed window and drop it from the buffer."""
        buf = self._buf[:, :self._n]
        centre = self.patch_angle
        assert centre is not None and self._rev is not None
        lo = self._hi - TWO_PI
        held = np.maximum.accumulate(np.nan_to_num(buf[2], nan=-np.inf))
        a = int(np.searchsorted(held, lo, side="left"))
        b = int(np.searchsorted(held, self._hi, side="left"))
        seg = buf[:, a:b]
        if seg.shape[1] == 0:
            est = _invalid(self._rev, 0.0, 0.0, 0, TOO_FEW)
        elif seg[0, -1] - seg[0, 0] > self.max_revolution_time:
            est = _invalid(self._rev, float(seg[0, 0]), float(seg[0, -1]), seg.shape[1],
                           TOO_LONG)
        else:
            est = estimate_revolution(
                seg[0], seg[1], seg[2] - (centre + TWO_PI * self._rev), seg[3],
                sample_rate_hz=self.sample_rate_hz, revolution=self._rev,
                full_scale=self.full_scale, config=self.config)
        self._drop(b)
        return est

    def _try_locate(self) -> None:
        buf = self._buf[:, :self._n]
        phis = buf[2]
        fin = np.isfinite(phis)
        if not np.any(fin) or phis[fin][-1] - phis[fin][0] < 3.0 * TWO_PI:
            return
        try:
            self.patch_angle = locate_patch(buf[0], buf[1], phis, revolutions=3)
        except ValueError:
            self._drop(int(np.flatnonzero(phis >= phis[fin][-1] - TWO_PI)[0]))
