"""The contact patch of N wheels: R revolution windows estimated at once
(:func:`estimate_revolutions`, the compiled kernel of :mod:`estimators.patch_kernel` row
by row) and the revolution tracking of N wheels (:class:`BatchPatchTracker`: each wheel's
samples buffered in a shared pool until its encoder has turned through its own next
window). :mod:`estimators.batch` builds the batched pipeline on them and gives these
names too. Like the rest of ``estimators/`` this never imports ``tire_env``.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from estimators import patch_kernel as _kernel
from estimators.contact_patch import (
    OK,
    REASONS,
    TOO_FEW,
    TOO_LONG,
    TWO_PI,
    PatchConfig,
    _check_angle,
    _check_rate,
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


# --- the chunked sample pool -----------------------------------------------------------

_CHUNK = 128  # samples per pool chunk


class _SamplePool:
    """Per-row FIFO buffers of C channels, stored in chunks of one shared pool.

    A row's samples live in the chunks listed in its row of ``table``; ``start`` is the
    position of its first sample within the first chunk. Memory follows the number of
    pending samples over all rows, not the longest buffer times the rows.
    """

    def __init__(self, rows: int, channels: int, chunks_per_row: int = 4) -> None:
        self.rows = rows
        self.channels = channels
        cap = max(rows * chunks_per_row, 64)
        # np.zeros pages are mapped on first touch: the reserve costs nothing until used
        self.data = np.zeros((channels, cap, _CHUNK))
        self.free = np.arange(cap - 1, -1, -1, dtype=np.int64)  # pop from the end: low ids
        self.n_free = cap
        self.table = np.full((rows, 8), -1, dtype=np.int64)
        self.n_chunks = np.zeros(rows, dtype=np.int64)
        self.start = np.zeros(rows, dtype=np.int64)
        self.length = np.zeros(rows, dtype=np.int64)

    # chunk allocation
    def _alloc(self, m: int) -> np.ndarray:
        if m > self.n_free:
            cap = self.data.shape[1]
            new_cap = max(int(cap * 1.5) + 1, cap + m - self.n_free)
            grown = np.zeros((self.channels, new_cap, _CHUNK))
            grown[:, :cap] = self.data
            self.data = grown
            extra = np.arange(new_cap - 1, cap - 1, -1, dtype=np.int64)
            self.free = np.concatenate((extra, self.free[:self.n_free]))
            self.n_free += new_cap - cap
        ids = self.free[self.n_free - m:self.n_free][::-1].copy()
        self.n_free -= m
        return ids

    def _release(self, ids: np.ndarray) -> None:
        if ids.size == 0:
            return
        need = self.n_free + ids.size
        if need > self.free.size:
            self.free = np.concatenate((self.free, np.empty(need - self.free.size + 64,
                                                            dtype=np.int64)))
        self.free[self.n_free:need] = ids[::-1]
        self.n_free = need

    def _widen(self, width: int) -> None:
        if width > self.table.shape[1]:
            new = np.full((self.rows, max(width, 2 * self.table.shape[1])), -1, dtype=np.int64)
            new[:, :self.table.shape[1]] = self.table
            self.table = new

    def _flat(self, rows: np.ndarray, pos: np.ndarray) -> np.ndarray:
        """Flat indices into ``data[c]`` of buffer positions ``pos`` (R, W) of ``rows``."""
        p = self.start[rows, None] + pos
        chunk = _take(self.table[rows], p // _CHUNK)
        return chunk * _CHUNK + p % _CHUNK

    def append(self, rows: np.ndarray, values: list[np.ndarray]) -> None:
        """Append values[c] (R, k) to the rows' buffers."""
        k = values[0].shape[1]
        end = self.start[rows] + self.length[rows] + k
        need = -(-end // _CHUNK) - self.n_chunks[rows]
        if need.any():
            self._widen(int((self.n_chunks[rows] + need).max()))
            m = int(need.sum())
            ids = self._alloc(m)
            owner = np.repeat(rows, need)
            first = np.repeat(self.n_chunks[rows], need)
            offs = np.arange(m) - np.repeat(np.cumsum(need) - need, need)
            self.table[owner, first + offs] = ids
            self.n_chunks[rows] += need
        flat = self._flat(rows, self.length[rows, None] + np.arange(k)[None, :])
        for c, val in enumerate(values):
            self.data[c].reshape(-1)[flat] = val
        self.length[rows] += k

    def gather(self, rows: np.ndarray, first: np.ndarray, width: int, channel: int
               ) -> np.ndarray:
        """Channel values at buffer positions first + [0, width) (clipped at each row's end)."""
        pos = first[:, None] + np.arange(width)[None, :]
        pos = np.minimum(pos, np.maximum(self.length[rows, None] - 1, 0))
        return self.data[channel].reshape(-1)[self._flat(rows, pos)]

    def gather_all(self, rows: np.ndarray, width: int) -> list[np.ndarray]:
        """Every channel at buffer positions [0, width) (clipped at each row's end)."""
        pos = np.minimum(np.arange(width)[None, :], np.maximum(self.length[rows, None] - 1, 0))
        flat = self._flat(rows, pos)
        return [self.data[c].reshape(-1)[flat] for c in range(self.channels)]

    def drop_front(self, rows: np.ndarray, count: np.ndarray) -> None:
        """Forget the first ``count`` samples of each row."""
        self.start[rows] += count
        self.length[rows] -= count
        gone = self.start[rows] // _CHUNK
        if gone.any():
            width = self.table.shape[1]
            cols = np.arange(width)[None, :]
            tab = self.table[rows]
            self._release(tab[cols < gone[:, None]])
            src = cols + gone[:, None]
            shifted = _take(tab, np.minimum(src, width - 1))
            shifted[src >= width] = -1
            self.table[rows] = shifted
            self.n_chunks[rows] -= gone
            self.start[rows] -= gone * _CHUNK

    def clear(self, rows: np.ndarray) -> None:
        """Empty the rows' buffers."""
        if rows.size == 0:
            return
        cols = np.arange(self.table.shape[1])[None, :]
        tab = self.table[rows]
        self._release(tab[cols < self.n_chunks[rows, None]])
        self.table[rows] = -1
        self.n_chunks[rows] = 0
        self.start[rows] = 0
        self.length[rows] = 0

    @property
    def nbytes(self) -> int:
        return int(self.data.nbytes + self.table.nbytes)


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


def _bucket_groups(n: np.ndarray) -> list[np.ndarray]:
    """Indices grouped so that padding to a group's longest costs little: one group when
    the padded total is small or within 1.5× of the data, else lengths within √2×."""
    if n.size == 0:
        return []
    total = int(n.sum())
    padded = n.size * int(n.max())
    if padded <= max(50_000, int(1.5 * total)):
        return [np.arange(n.size)]
    key = np.floor(np.log2(np.maximum(n, 1) / 16.0) * 2.0).astype(np.int64)
    return [np.flatnonzero(key == k) for k in np.unique(key)]


class BatchPatchTracker:
    """N :class:`~estimators.contact_patch.ContactPatchTracker` s at once.

    Each wheel (row) keeps its own buffer and revolution window (centred on
    ``patch_angle + 2πk`` of its own encoder angle); :meth:`push` appends a chunk of
    samples to some rows and returns every revolution those samples complete, estimated
    together by :func:`estimate_revolutions`. The reports equal the scalar trackers'
    (tested), including the "too long" revolutions of a stuck wheel.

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
        if not (isinstance(max_revolution_time, int | float) and math.isfinite(max_revolution_time)
                and max_revolution_time > 0.0):
            raise ValueError(f"max_revolution_time={max_revolution_time!r} must be a positive "
                             f"number of seconds")
        self.max_revolution_time = float(max_revolution_time)
        self._capacity = int(math.ceil(max_revolution_time * self.sample_rate_hz)) + 1
        self._pool = _SamplePool(self.n, 4)
        self._rev = np.zeros(self.n, dtype=np.int64)
        self._hi = np.full(self.n, np.inf)
        self._has_rev = np.zeros(self.n, dtype=bool)
        self._last_phi = np.full(self.n, -np.inf)
        self._first_phi = np.full(self.n, np.nan)
        self._dirty = np.zeros(self.n, dtype=bool)  # holds a non-finite angle

    def reset(self, rows: Any = None) -> None:
        """Drop the buffered samples of ``rows`` (default all)."""
        idx = np.arange(self.n) if rows is None else np.arange(self.n)[np.asarray(rows)]
        self._pool.clear(idx)
        self._has_rev[idx] = False
        self._rev[idx] = 0
        self._hi[idx] = np.inf
        self._last_phi[idx] = -np.inf
        self._first_phi[idx] = np.nan
        self._dirty[idx] = False

    def pending(self, rows: Any = None) -> np.ndarray:
        """Buffered samples per row."""
        return self._pool.length.copy() if rows is None else self._pool.length[rows]

    def push(self, rows: Any, t: Any, circumferential: Any, encoder_angle: Any, speed: Any
             ) -> TrackerOutput:
        """Append a chunk of k samples to each of ``rows`` and return the revolutions they
        complete.

        Args:
            rows: wheel indices (R,) (distinct).
            t, circumferential, encoder_angle, speed: (R, k) arrays (times must continue
                each wheel's record at its sample rate; not re-checked here).
        """
        idx = np.asarray(rows, dtype=np.int64).reshape(-1)
        arrs = [np.asarray(a, dtype=float) for a in (t, circumferential, encoder_angle, speed)]
        shape = (idx.size, arrs[0].shape[-1] if arrs[0].ndim == 2 else -1)
        for name, a in zip(("t", "circumferential", "encoder_angle", "speed"), arrs,
                           strict=True):
            if a.ndim != 2 or a.shape != (idx.size, shape[1]):
                raise ValueError(f"{name} must have shape ({idx.size}, k) like rows, got "
                                 f"{a.shape}")
        if idx.size == 0 or shape[1] == 0:
            return _empty_output()
        tt, xx, phi, vv = arrs
        self._pool.append(idx, [tt, xx, phi, vv])
        fin = np.isfinite(phi)
        if not fin.all():
            self._dirty[idx[~fin.all(axis=1)]] = True
        anyf = fin.any(axis=1)
        last_pos = phi[:, -1] if fin.all() else _last_finite(phi, fin)
        self._last_phi[idx] = np.where(anyf, last_pos, self._last_phi[idx])
        need_first = ~self._has_rev[idx] & np.isnan(self._first_phi[idx]) & anyf
        if need_first.any():
            self._first_phi[idx[need_first]] = _first_finite(phi[need_first], fin[need_first])
        envs, rounds, parts, stats = [], [], [], []
        rnd = 0
        active = idx
        centre = self.patch_angle
        while active.size:
            start = active[~self._has_rev[active] & ~np.isnan(self._first_phi[active])]
            if start.size:
                first = self._first_phi[start]
                rev = np.floor((first - centre + math.pi) / TWO_PI).astype(np.int64) + 1
                self._rev[start] = rev
                # as the scalar tracker: the bound is set once, then advanced by 2π
                self._hi[start] = centre + TWO_PI * rev + math.pi
                self._has_rev[start] = True
            cand = active[self._has_rev[active]]
            hi = self._hi[cand]
            done = self._last_phi[cand] >= hi
            # an incomplete window that has outgrown the buffer: report and re-sync
            over = cand[~done & (self._pool.length[cand] > self._capacity)]
            if over.size:
                envs.append(over)
                rounds.append(np.full(over.size, rnd))
                parts.append(self._too_long_buffer(over))
                stats.append(np.zeros((over.size, 6)))
                self._pool.drop_front(over, self._pool.length[over] - 1)
                self._has_rev[over] = False
                self._first_phi[over] = self._pool.gather(over, np.zeros(over.size, np.int64),
                                                          1, 2)[:, 0]
            comp = cand[done]
            if comp.size == 0:
                break
            out, b, st = self._cut(comp, hi[done] - TWO_PI, hi[done])
            envs.append(comp)
            rounds.append(np.full(comp.size, rnd))
            parts.append(out)
            stats.append(st)
            self._pool.drop_front(comp, b)
            self._rev[comp] += 1
            self._hi[comp] += TWO_PI
            active = comp
            rnd += 1
        if not parts:
            return _empty_output()
        return TrackerOutput(np.concatenate(envs), np.concatenate(rounds),
                             RevolutionBatch.concatenate(parts), np.concatenate(stats))

    def _too_long_buffer(self, rows: np.ndarray) -> RevolutionBatch:
        pool = self._pool
        length = pool.length[rows]
        t0 = pool.gather(rows, np.zeros(rows.size, np.int64), 1, 0)[:, 0]
        t1 = pool.gather(rows, length - 1, 1, 0)[:, 0]
        return _invalid_batch(self._rev[rows], t0, t1, length, TOO_LONG)

    def _cut(self, rows: np.ndarray, lo: np.ndarray, hi: np.ndarray
             ) -> tuple[RevolutionBatch, np.ndarray, np.ndarray]:
        """Estimate the completed windows [lo, hi) of ``rows``; returns them, where each
        row's next window starts and the windows' speed statistics."""
        pool = self._pool
        length = pool.length[rows]
        b_all = np.zeros(rows.size, dtype=np.int64)
        stats = np.zeros((rows.size, 6))
        parts, order = [], []
        for g in _bucket_groups(length):
            rg = rows[g]
            width = int(length[g].max())
            tt, xx, pp, vv = pool.gather_all(rg, width)
            inside = np.arange(width)[None, :] < length[g, None]
            held = np.maximum.accumulate(np.where(inside & np.isfinite(pp), pp, -np.inf),
                                         axis=1)
            held = np.where(inside, held, np.inf)
            a = np.sum(held < lo[g, None], axis=1)
            b = np.sum(held < hi[g, None], axis=1)
            b_all[g] = b
            m = b - a
            wm = max(int(m.max()), 1)
            cols = np.minimum(a[:, None] + np.arange(wm)[None, :], width - 1)
            t_w = _take(tt, cols)
            v_w = _take(vv, cols)
            use = (np.arange(wm)[None, :] < m[:, None]) & np.isfinite(v_w)
            stats[g, 0] = np.cumsum(np.where(use, v_w, 0.0), axis=1)[:, -1]
            stats[g, 1] = use.sum(axis=1)
            stats[g, 2] = np.where(use, v_w, np.inf).min(axis=1)
            stats[g, 3] = np.where(use, v_w, -np.inf).max(axis=1)
            has = use.any(axis=1)
            stats[g, 4] = np.where(has, _at(v_w, np.argmax(use, axis=1)), 0.0)
            stats[g, 5] = np.where(has, _at(v_w, wm - 1 - np.argmax(use[:, ::-1], axis=1)),
                                   0.0)
            t_first = t_w[:, 0]
            t_last = _at(t_w, np.maximum(m - 1, 0))
            res = estimate_revolutions(
                t_w, _take(xx, cols),
                _take(pp, cols)
                - (self.patch_angle + TWO_PI * self._rev[rg])[:, None],
                v_w, m, sample_rate_hz=self.sample_rate_hz, revolution=self._rev[rg],
                full_scale=self.full_scale, config=self.config)
            long_ = (t_last - t_first > self.max_revolution_time) & (m > 0)
            if long_.any():
                bad = _invalid_batch(self._rev[rg], t_first, t_last, m, TOO_LONG)
                res = RevolutionBatch(*(np.where(long_, bf, rf) for rf, bf in zip(res, bad,
                                                                                  strict=True)))
            empty = m == 0
            if empty.any():  # as the scalar tracker: an empty window is "too few samples"
                z = np.zeros(rg.size)
                bad = _invalid_batch(self._rev[rg], z, z, m, TOO_FEW)
                res = RevolutionBatch(*(np.where(empty, bf, rf) for rf, bf in zip(res, bad,
                                                                                  strict=True)))
            parts.append(res)
            order.append(g)
        res = RevolutionBatch.concatenate(parts)
        inv = np.empty(rows.size, dtype=np.int64)
        inv[np.concatenate(order)] = np.arange(rows.size)
        return res.take(inv), b_all, stats


def _first_finite(phi: np.ndarray, fin: np.ndarray) -> np.ndarray:
    j = fin.argmax(axis=1)
    return _take(phi, j[:, None])[:, 0]


def _last_finite(phi: np.ndarray, fin: np.ndarray) -> np.ndarray:
    k = phi.shape[1]
    j = k - 1 - fin[:, ::-1].argmax(axis=1)
    return _take(phi, j[:, None])[:, 0]


def _invalid_batch(rev: np.ndarray, t0: np.ndarray, t1: np.ndarray, n: np.ndarray, code: int
                   ) -> RevolutionBatch:
    z = np.zeros(rev.size)
    return RevolutionBatch(rev.copy(), t0, t1, z, z, z, z, z, z, z, z, z, z,
                           np.asarray(n, dtype=np.int64).copy(), np.zeros(rev.size, bool),
                           np.full(rev.size, code, dtype=np.int64))


# --- N pipelines -------------------------------------------------------------------------

# the kinds of fault the scalar pipeline names, in the order it names them
