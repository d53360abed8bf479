"""The contact patch of N wheels: R revolution windows estimated at once
(:func:`estimate_revolutions`, the compiled kernel of :mod:`estimators.patch_kernel` row
by row) and the revolution tracking of N wheels (:class:`BatchPatchTracker`: the compiled
tracker of :mod:`estimators.tracker_kernel`, each wheel's samples buffered in a shared
pool until its encoder has turned through its own next window). :mod:`estimators.batch`
builds the batched pipeline on them and gives these
names too. Like the rest of ``estimators/`` this never imports ``tire_env``.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from estimators import patch_kernel as _kernel
from estimators import tracker_kernel as _tracker
from estimators.contact_patch import (
    OK,
    REASONS,
    PatchConfig,
    _check_angle,
    _check_rate,
    _check_revolution_time,
    _config_vector,
)

_DEFAULT = PatchConfig()


# --- R revolutions at once -------------------------------------------------------------


class RevolutionBatch(NamedTuple):
    """Results of :func:`estimate_revolutions`: the fields of
    :class:`~estimators.contact_patch.RevolutionEstimate` as arrays of length R, the
    reason as ``reason_code`` (an index into :data:`~estimators.contact_patch.REASONS`)."""

    revolution: np.ndarray
    t_start: np.ndarray
    t_end: np.ndarray
    t_entry: np.ndarray
    t_exit: np.ndarray
    length: np.ndarray
    length_unrefined: np.ndarray
    speed: np.ndarray
    entry_height: np.ndarray
    exit_height: np.ndarray
    noise_rms: np.ndarray
    gravity_step: np.ndarray
    lobe_width: np.ndarray
    n_samples: np.ndarray
    valid: np.ndarray
    reason_code: np.ndarray

    def __len__(self) -> int:  # type: ignore[override]
        return len(self.revolution)

    @property
    def reasons(self) -> list[str]:
        """Reason of each revolution ('' when valid)."""
        return [REASONS[int(c)] for c in self.reason_code]

    def take(self, index: Any) -> RevolutionBatch:
        """The rows selected by ``index``."""
        return RevolutionBatch(*(np.asarray(f)[index] for f in self))

    @classmethod
    def empty(cls) -> RevolutionBatch:
        f = np.zeros(0)
        i = np.zeros(0, dtype=np.int64)
        return cls(i, f, f, f, f, f, f, f, f, f, f, f, f, i, np.zeros(0, dtype=bool), i)

    @classmethod
    def concatenate(cls, parts: list[RevolutionBatch]) -> RevolutionBatch:
        if not parts:
            return cls.empty()
        return cls(*(np.concatenate(cols) for cols in zip(*parts, strict=True)))


_FLOAT_FIELDS = ("t_start", "t_end", "t_entry", "t_exit", "length", "length_unrefined",
                 "speed", "entry_height", "exit_height", "noise_rms", "gravity_step",
                 "lobe_width")


def _take(a: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """a[r, cols[r, j]] for a (R, L) array and per-row integer columns (R, W)
    (``np.take_along_axis`` without its per-call overhead)."""
    return a[np.arange(a.shape[0])[:, None], cols]


def _at(a: np.ndarray, i: np.ndarray) -> np.ndarray:
    """a[r, i[r]] for each row r."""
    return a[np.arange(a.shape[0]), i]


def estimate_revolutions(t: np.ndarray, circumferential: np.ndarray,
                         position_angle: np.ndarray, speed: np.ndarray, n: np.ndarray, *,
                         sample_rate_hz: float, revolution: Any = 0,
                         full_scale: float | None = None,
                         config: PatchConfig | None = None) -> RevolutionBatch:
    """:func:`~estimators.contact_patch.estimate_revolution` of R windows at once: the
    same compiled kernel (:func:`estimators.patch_kernel.revolutions`) over the rows.

    Args:
        t: sample times (R, L) [s]; row r holds its window in columns [0, n[r]).
        circumferential: circumferential acceleration (R, L) [m/s^2].
        position_angle: encoder angle minus the window's contact centre (R, L) [rad].
        speed: speed at the samples (R, L) [m/s].
        n: samples in each window (R,); columns beyond are ignored.
        sample_rate_hz: nominal sample rate [Hz].
        revolution: the index reported for each window (scalar or (R,)).
        full_scale: the sensor's saturation level [m/s^2], if known.
        config: processing settings.

    Returns:
        The :class:`RevolutionBatch` (row r is what ``estimate_revolution`` gives for
        row r's samples).
    """
    cfg = config or _DEFAULT
    arrays = [np.ascontiguousarray(a, dtype=float)
              for a in (t, circumferential, position_angle, speed)]
    t = arrays[0]
    if t.ndim != 2 or not all(a.shape == t.shape for a in arrays):
        raise ValueError(f"t, circumferential, position_angle and speed must be (R, L) arrays of "
                         f"one shape, got {', '.join(str(a.shape) for a in arrays)}")
    n = np.asarray(n, dtype=np.int64).reshape(-1)
    r_n, l_n = t.shape
    if n.shape != (r_n,) or np.any(n < 0) or np.any(n > l_n):
        raise ValueError(f"n must hold R={r_n} sample counts in [0, {l_n}]")
    fs = _check_rate(sample_rate_hz)
    if r_n == 0:
        return RevolutionBatch.empty()
    rev = np.broadcast_to(np.asarray(revolution, dtype=np.int64), (r_n,)).copy()
    out = np.zeros((r_n, len(_kernel.OUT_FIELDS)))
    code = np.zeros(r_n, dtype=np.int64)
    _kernel.revolutions(*arrays, n, fs,
                        math.nan if full_scale is None else float(full_scale),
                        _config_vector(cfg), out, code)
    last = np.maximum(n - 1, 0)
    has = n > 0
    t_start = np.where(has, t[:, 0], 0.0) if l_n else np.zeros(r_n)
    t_end = np.where(has, _at(t, last), 0.0) if l_n else np.zeros(r_n)
    cols = {f: out[:, k] for k, f in enumerate(_kernel.OUT_FIELDS)}
    return RevolutionBatch(rev, t_start, t_end, *(cols[f] for f in _FLOAT_FIELDS[2:]),
                           n.copy(), code == OK, code)


# --- N trackers --------------------------------------------------------------------------


class TrackerOutput(NamedTuple):
    """Revolutions completed by one :meth:`BatchPatchTracker.push`, in the order the
    scalar trackers would report them (``round`` 0 is each wheel's first)."""

    env: np.ndarray
    """wheel (row) index of each revolution"""
    round: np.ndarray
    """0 for a wheel's first revolution in this push, 1 for its second, ..."""
    revolutions: RevolutionBatch
    speed_stats: np.ndarray
    """(M, 6): sum (in sample order), count, min, max, first and last of the finite speed
    samples of each revolution's window (zeros for a buffer reported "too long")"""


def _empty_output() -> TrackerOutput:
    return TrackerOutput(np.zeros(0, np.int64), np.zeros(0, np.int64), RevolutionBatch.empty(),
                         np.zeros((0, 6)))


def revolution_batch(p: _tracker.Pushed) -> RevolutionBatch:
    """The :class:`RevolutionBatch` of the tracker kernel's revolutions."""
    f, ints = p.floats, p.ints
    return RevolutionBatch(ints[:, 0].copy(), *(f[:, j] for j in range(f.shape[1])),
                           ints[:, 1].copy(), ints[:, 2] == OK, ints[:, 2].copy())


class BatchPatchTracker:
    """N :class:`~estimators.contact_patch.ContactPatchTracker` s at once: the compiled
    tracker of :mod:`estimators.tracker_kernel` over N rows.

    Each wheel (row) keeps its own buffer and revolution window (centred on
    ``patch_angle + 2πk`` of its own encoder angle); :meth:`push` appends a chunk of
    samples to some rows and returns every revolution those samples complete. The reports
    equal the scalar tracker's (tested), including the "too long" revolutions of a stuck
    wheel.

    Args:
        n: number of wheels.
        sample_rate_hz: nominal sample rate [Hz].
        patch_angle: encoder angle of the contact centre [rad] (required here: locating
            it per wheel is the scalar tracker's job).
        full_scale: sensor saturation level [m/s^2], to flag clipped peaks.
        config: processing settings.
        max_revolution_time: buffer length [s], as the scalar tracker's.
    """

    def __init__(self, n: int, sample_rate_hz: float, *, patch_angle: float,
                 full_scale: float | None = None, config: PatchConfig | None = None,
                 max_revolution_time: float = 10.0) -> None:
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise ValueError(f"n must be a positive integer, got {n!r}")
        self.n = int(n)
        self.sample_rate_hz = _check_rate(sample_rate_hz)
        if patch_angle is None:
            raise ValueError("patch_angle is required by the batched tracker (locate it once "
                             "with estimators.contact_patch.locate_patch)")
        self.patch_angle = _check_angle(patch_angle)
        self.full_scale = None if full_scale is None else float(full_scale)
        self.config = config or _DEFAULT
        self.max_revolution_time = _check_revolution_time(max_revolution_time)
        self._state = _tracker.TrackerState(
            self.n, self.sample_rate_hz, self.max_revolution_time,
            math.nan if self.full_scale is None else self.full_scale,
            _config_vector(self.config))

    def reset(self, rows: Any = None) -> None:
        """Drop the buffered samples of ``rows`` (default all)."""
        idx = np.arange(self.n) if rows is None else np.arange(self.n)[np.asarray(rows)]
        self._state.reset(idx.astype(np.int64))

    def pending(self, rows: Any = None) -> np.ndarray:
        """Buffered samples per row."""
        length = self._state.length
        return length.copy() if rows is None else length[rows]

    @property
    def nbytes(self) -> int:
        """Bytes of the sample pool."""
        return self._state.nbytes

    def push(self, rows: Any, t: Any, circumferential: Any, encoder_angle: Any, speed: Any
             ) -> TrackerOutput:
        """Append a chunk of k samples to each of ``rows`` and return the revolutions they
        complete.

        Args:
            rows: wheel indices (R,) (distinct).
            t, circumferential, encoder_angle, speed: (R, k) arrays (times must continue
                each wheel's record at its sample rate; not re-checked here).
        """
        idx = np.ascontiguousarray(np.asarray(rows, dtype=np.int64).reshape(-1))
        arrs = _tracker.as_samples(t, circumferential, encoder_angle, speed)
        shape = (idx.size, arrs[0].shape[-1] if arrs[0].ndim == 2 else -1)
        for name, a in zip(("t", "circumferential", "encoder_angle", "speed"), arrs,
                           strict=True):
            if a.ndim != 2 or a.shape != (idx.size, shape[1]):
                raise ValueError(f"{name} must have shape ({idx.size}, k) like rows, got "
                                 f"{a.shape}")
        if idx.size == 0 or shape[1] == 0:
            return _empty_output()
        out = self._state.push(idx, *arrs, self.patch_angle)
        if out.env.size == 0:
            return _empty_output()
        order = np.argsort(out.round, kind="stable")  # round by round, as documented
        return TrackerOutput(out.env[order], out.round[order],
                             revolution_batch(out).take(order), out.stats[order])
