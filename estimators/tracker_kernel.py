"""The revolution tracking of one wheel or N, written once as a compiled kernel.

A wheel's in-tire samples are buffered until its encoder has turned through its next
revolution window (one turn centred on ``patch_angle + 2πk``); the completed window is
then estimated by :func:`estimators.patch_kernel.revolution` and dropped. Wheels at
different speeds complete revolutions at different pushes, so each keeps its own buffer,
window index and bound. :func:`push` does this for some rows of a :class:`TrackerState`
as plain scalar per-wheel code compiled by numba (:mod:`estimators._jit`);
:class:`~estimators.contact_patch.ContactPatchTracker` runs it for one wheel,
:class:`~estimators.batch_patch.BatchPatchTracker` for N. The plain Python tracker it
replaced is the reference the tests hold it to (``tests/tracker_reference.py``).

The buffers are chunks of :data:`CHUNK` samples of one shared pool, so memory follows the
samples pending over all wheels, not the longest buffer times the wheels: a locked wheel
holds up to ``max_revolution_time`` of samples, a rolling one about a revolution. The pool
grows (in :meth:`TrackerState.push`, before the kernel runs) so the kernel never
allocates it; everything is plain arrays, so the state pickles.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from estimators import patch_kernel as _kernel
from estimators._jit import njit

TWO_PI = 2.0 * math.pi
CHUNK = 128
"""Samples per pool chunk."""
CHANNELS = 4
"""Buffered channels: time, circumferential acceleration, encoder angle, speed."""
FLOAT_FIELDS = ("t_start", "t_end", *_kernel.OUT_FIELDS)
"""The float results per revolution (the columns of :attr:`Pushed.floats`)."""
N_FLOATS = len(FLOAT_FIELDS)
N_STATS = 6
"""Speed statistics per revolution (:class:`Pushed`)."""

# reason codes (contact_patch.REASONS)
_TOO_FEW, _TOO_LONG = 1, 5


class Pushed(NamedTuple):
    """The revolutions completed by one :func:`push`, wheel by wheel, each wheel's in the
    order they completed (row m of every array is one revolution)."""

    env: np.ndarray
    """wheel (row of the state) of each revolution"""
    round: np.ndarray
    """0 for a wheel's first revolution in this push, 1 for its second, ..."""
    floats: np.ndarray
    """(M, N_FLOATS): t_start, t_end, then ``patch_kernel.OUT_FIELDS``"""
    ints: np.ndarray
    """(M, 3): revolution index, samples, reason code"""
    stats: np.ndarray
    """(M, 6): sum (in sample order), count, min, max, first and last of the finite speed
    samples of each window (zeros for a buffer reported "too long" before it completed)"""


# --- the pool ---------------------------------------------------------------------------


@njit
def _get(data: np.ndarray, table: np.ndarray, start: np.ndarray, i: int, j: int, c: int
         ) -> float:
    """Channel c of buffered sample j of row i."""
    p = start[i] + j
    return data[table[i, p // CHUNK], c, p % CHUNK]


@njit
def _drop(i: int, count: int, free: np.ndarray, n_free: np.ndarray, table: np.ndarray,
          n_chunks: np.ndarray, start: np.ndarray, length: np.ndarray) -> None:
    """Forget the first ``count`` buffered samples of row i (their chunks go back)."""
    start[i] += count
    length[i] -= count
    gone = start[i] // CHUNK
    if gone == 0:
        return
    nc = n_chunks[i]
    for c in range(gone):
        free[n_free[0]] = table[i, c]
        n_free[0] += 1
    for c in range(gone, nc):
        table[i, c - gone] = table[i, c]
    for c in range(nc - gone, nc):
        table[i, c] = -1
    n_chunks[i] = nc - gone
    start[i] -= gone * CHUNK


@njit
def clear(rows: np.ndarray, free: np.ndarray, n_free: np.ndarray, table: np.ndarray,
          n_chunks: np.ndarray, start: np.ndarray, length: np.ndarray) -> None:
    """Empty the buffers of ``rows``."""
    for r in range(rows.shape[0]):
        i = rows[r]
        for c in range(n_chunks[i]):
            free[n_free[0]] = table[i, c]
            n_free[0] += 1
            table[i, c] = -1
        n_chunks[i] = 0
        start[i] = 0
        length[i] = 0


# --- the tracker ------------------------------------------------------------------------


@njit
def _grow_ints(a: np.ndarray) -> np.ndarray:
    """``a`` (M, c) int64 in an array twice as long."""
    b = np.zeros((2 * a.shape[0], a.shape[1]), dtype=np.int64)
    b[:a.shape[0]] = a
    return b


@njit
def _grow_floats(a: np.ndarray) -> np.ndarray:
    """``a`` (M, c) float64 in an array twice as long."""
    b = np.zeros((2 * a.shape[0], a.shape[1]))
    b[:a.shape[0]] = a
    return b


@njit
def push(rows: np.ndarray, t: np.ndarray, x: np.ndarray, phi: np.ndarray, v: np.ndarray,
         data: np.ndarray, free: np.ndarray, n_free: np.ndarray, table: np.ndarray,
         n_chunks: np.ndarray, start: np.ndarray, length: np.ndarray, rev: np.ndarray,
         hi: np.ndarray, has_rev: np.ndarray, centre: float, capacity: int,
         max_revolution_time: float, sample_rate_hz: float, full_scale: float,
         cfg: np.ndarray, scratch: np.ndarray
         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Append samples (R, k) to ``rows`` and estimate the revolutions they complete.

    Per wheel, as a streaming tracker does: the window being filled is the turn centred
    on ``centre + 2π·rev`` (set from the first finite angle buffered, then advanced by 2π);
    it is complete when the last finite angle reaches its upper bound ``hi``. A complete
    window is the buffered samples whose running maximum of the angle lies in
    [hi − 2π, hi): none is "too few samples", one spanning more than
    ``max_revolution_time`` is "too long", else the estimate of
    :func:`~estimators.patch_kernel.revolution`; its samples are then dropped. A window
    that has not completed although the buffer holds more than ``capacity`` samples is
    reported "too long" and the buffer dropped but for its last sample (the wheel is
    stuck or stands; the next window is set from what follows).

    The pool must have a free chunk for every chunk the samples can open
    (:meth:`TrackerState.push` sees to it) and ``scratch`` (4, L) room for the longest
    buffer. Returns the :class:`Pushed` arrays.
    """
    r_n, k = t.shape
    m_cap = max(16, r_n)
    # per revolution: wheel, round, revolution index, samples, reason (ints); the floats
    int_o = np.zeros((m_cap, 5), dtype=np.int64)
    flo_o = np.zeros((m_cap, N_FLOATS))
    sta_o = np.zeros((m_cap, N_STATS))
    out = np.empty(N_FLOATS - 2)
    m = 0
    for r in range(r_n):
        i = rows[r]
        # append the chunk (the pool has the chunks it needs)
        for j in range(k):
            p = start[i] + length[i] + j
            c = p // CHUNK
            if c >= n_chunks[i]:
                n_free[0] -= 1
                table[i, c] = free[n_free[0]]
                n_chunks[i] = c + 1
            ch = table[i, c]
            o = p % CHUNK
            data[ch, 0, o] = t[r, j]
            data[ch, 1, o] = x[r, j]
            data[ch, 2, o] = phi[r, j]
            data[ch, 3, o] = v[r, j]
        length[i] += k
        # the last finite angle: the chunk's last sample's, else the buffer's
        last = phi[r, k - 1]
        if not math.isfinite(last):
            last = -math.inf
            for j in range(length[i] - 1, -1, -1):
                a = _get(data, table, start, i, j, 2)
                if math.isfinite(a):
                    last = a
                    break
        rnd = 0
        while True:
            if not has_rev[i]:
                first = math.nan
                for j in range(length[i]):
                    a = _get(data, table, start, i, j, 2)
                    if math.isfinite(a):
                        first = a
                        break
                if not math.isfinite(first):
                    break
                rev[i] = int(math.floor((first - centre + math.pi) / TWO_PI)) + 1
                hi[i] = centre + TWO_PI * rev[i] + math.pi
                has_rev[i] = True
            if m == int_o.shape[0]:
                int_o = _grow_ints(int_o)
                flo_o = _grow_floats(flo_o)
                sta_o = _grow_floats(sta_o)
            if not last >= hi[i]:
                n = length[i]
                if n > capacity:  # not completed within the buffer: report and re-sync
                    int_o[m, 0] = i
                    int_o[m, 1] = rnd
                    flo_o[m, 0] = _get(data, table, start, i, 0, 0)
                    flo_o[m, 1] = _get(data, table, start, i, n - 1, 0)
                    int_o[m, 2] = rev[i]
                    int_o[m, 3] = n
                    int_o[m, 4] = _TOO_LONG
                    m += 1
                    _drop(i, n - 1, free, n_free, table, n_chunks, start, length)
                    has_rev[i] = False
                break
            # the window [lo, hi) of the running maximum of the finite angles
            lo = hi[i] - TWO_PI
            held = -math.inf
            a_i = length[i]
            b_i = length[i]
            for j in range(length[i]):
                ang = _get(data, table, start, i, j, 2)
                if math.isfinite(ang) and ang > held:
                    held = ang
                if held >= lo and a_i == length[i]:
                    a_i = j
                if held >= hi[i]:
                    b_i = j
                    break
            w = b_i - a_i
            # the finite speeds of the window
            s_sum, s_cnt, s_min, s_max, s_first, s_last = 0.0, 0, math.inf, -math.inf, 0.0, 0.0
            for j in range(a_i, b_i):
                sp = _get(data, table, start, i, j, 3)
                if math.isfinite(sp):
                    s_sum += sp
                    if s_cnt == 0:
                        s_first = sp
                    s_cnt += 1
                    s_min = min(s_min, sp)
                    s_max = max(s_max, sp)
                    s_last = sp
            sta_o[m, 0] = s_sum
            sta_o[m, 1] = s_cnt
            sta_o[m, 2] = s_min
            sta_o[m, 3] = s_max
            sta_o[m, 4] = s_first
            sta_o[m, 5] = s_last
            int_o[m, 0] = i
            int_o[m, 1] = rnd
            int_o[m, 2] = rev[i]
            int_o[m, 3] = w
            if w == 0:
                int_o[m, 4] = _TOO_FEW
            else:
                t0 = _get(data, table, start, i, a_i, 0)
                t1 = _get(data, table, start, i, b_i - 1, 0)
                flo_o[m, 0] = t0
                flo_o[m, 1] = t1
                if t1 - t0 > max_revolution_time:
                    int_o[m, 4] = _TOO_LONG
                else:
                    offset = centre + TWO_PI * rev[i]
                    for j in range(w):
                        p = start[i] + a_i + j
                        ch = table[i, p // CHUNK]
                        o = p % CHUNK
                        scratch[0, j] = data[ch, 0, o]
                        scratch[1, j] = data[ch, 1, o]
                        scratch[2, j] = data[ch, 2, o] - offset
                        scratch[3, j] = data[ch, 3, o]
                    int_o[m, 4] = _kernel.revolution(
                        scratch[0, :w], scratch[1, :w], scratch[2, :w], scratch[3, :w],
                        sample_rate_hz, full_scale, cfg, out)
                    for f in range(N_FLOATS - 2):
                        flo_o[m, 2 + f] = out[f]
            m += 1
            _drop(i, b_i, free, n_free, table, n_chunks, start, length)
            rev[i] += 1
            hi[i] += TWO_PI
            rnd += 1
    return int_o[:m], flo_o[:m], sta_o[:m]


# --- the state --------------------------------------------------------------------------


class TrackerState:
    """The buffers and windows of ``n`` wheels' trackers (plain arrays: it pickles).

    Args:
        n: wheels.
        sample_rate_hz: the samples' rate [Hz].
        max_revolution_time: longest revolution kept [s] (the buffer holds this many
            seconds of samples).
        full_scale: the sensor's saturation level [m/s^2] (NaN: not known).
        cfg: the patch settings vector (:func:`estimators.patch_kernel.config_vector`).
    """

    def __init__(self, n: int, sample_rate_hz: float, max_revolution_time: float,
                 full_scale: float, cfg: np.ndarray, chunks_per_row: int = 4) -> None:
        self.n = n
        self.sample_rate_hz = sample_rate_hz
        self.max_revolution_time = max_revolution_time
        self.capacity = int(math.ceil(max_revolution_time * sample_rate_hz)) + 1
        self.full_scale = full_scale
        self.cfg = cfg
        cap = max(n * chunks_per_row, 64)
        # np.zeros pages are mapped on first touch: the reserve costs nothing until used
        self.data = np.zeros((cap, CHANNELS, CHUNK))  # chunk by chunk
        self.free = np.arange(cap - 1, -1, -1, dtype=np.int64)  # taken from the end
        self.n_free = np.array([cap], dtype=np.int64)
        self.table = np.full((n, 8), -1, dtype=np.int64)
        self.n_chunks = np.zeros(n, dtype=np.int64)
        self.start = np.zeros(n, dtype=np.int64)
        self.length = np.zeros(n, dtype=np.int64)
        self.rev = np.zeros(n, dtype=np.int64)
        self.hi = np.full(n, np.inf)
        self.has_rev = np.zeros(n, dtype=bool)
        self.scratch = np.zeros((CHANNELS, 256))

    def reset(self, rows: np.ndarray) -> None:
        """Drop the buffered samples and the windows of ``rows``."""
        clear(rows, self.free, self.n_free, self.table, self.n_chunks, self.start,
              self.length)
        self.rev[rows] = 0
        self.hi[rows] = np.inf
        self.has_rev[rows] = False

    def _reserve(self, rows: np.ndarray, k: int) -> None:
        """Room for k more samples in each of ``rows``: free chunks, table width, scratch."""
        if rows.size == 1:  # one wheel: the same in Python numbers, without numpy's overhead
            i = int(rows[0])
            length = int(self.length[i])
            width = -(-(int(self.start[i]) + length + k) // CHUNK)
            if (width - int(self.n_chunks[i]) <= int(self.n_free[0])
                    and width <= self.table.shape[1] and length + k <= self.scratch.shape[1]):
                return
        end = self.start[rows] + self.length[rows] + k
        chunks = -(-end // CHUNK)
        need = int(np.maximum(chunks - self.n_chunks[rows], 0).sum())
        if need > self.n_free[0]:
            cap = self.data.shape[0]
            new_cap = max(int(cap * 1.5) + 1, cap + need - int(self.n_free[0]))
            try:  # in place (the allocator remaps a large block: no copy held beside it)
                self.data.resize((new_cap, CHANNELS, CHUNK))
            except ValueError:  # (another reference to it: a copy)
                grown = np.zeros((new_cap, CHANNELS, CHUNK))
                grown[:cap] = self.data
                self.data = grown
            nf = int(self.n_free[0])
            free = np.empty(new_cap, dtype=np.int64)
            free[:new_cap - cap] = np.arange(new_cap - 1, cap - 1, -1)
            free[new_cap - cap:new_cap - cap + nf] = self.free[:nf]
            self.free = free
            self.n_free[0] = nf + new_cap - cap
        width = int(chunks.max()) if rows.size else 0
        if width > self.table.shape[1]:
            new = np.full((self.n, max(width, 2 * self.table.shape[1])), -1, dtype=np.int64)
            new[:, :self.table.shape[1]] = self.table
            self.table = new
        longest = int(self.length[rows].max()) + k if rows.size else k
        if longest > self.scratch.shape[1]:
            self.scratch = np.zeros((CHANNELS, max(longest, 2 * self.scratch.shape[1])))

    def push(self, rows: np.ndarray, t: np.ndarray, x: np.ndarray, phi: np.ndarray,
             v: np.ndarray, centre: float) -> Pushed:
        """:func:`push` (rows (R,) int64, distinct; samples (R, k) float64 C arrays)."""
        self._reserve(rows, t.shape[1])
        ints, floats, stats = push(rows, t, x, phi, v, self.data, self.free, self.n_free,
                                   self.table, self.n_chunks, self.start, self.length,
                                   self.rev, self.hi, self.has_rev, centre, self.capacity,
                                   self.max_revolution_time, self.sample_rate_hz,
                                   self.full_scale, self.cfg, self.scratch)
        return Pushed(ints[:, 0], ints[:, 1], floats, ints[:, 2:], stats)

    @property
    def nbytes(self) -> int:
        return int(self.data.nbytes + self.table.nbytes)


@njit
def spacing(t: np.ndarray) -> tuple[float, float, float]:
    """(Σ t — finite when every time is, bar an overflow —, the smallest and the largest
    spacing t[j+1] − t[j]; ±inf for fewer than two times): a chunk's time checks in one
    pass."""
    total = 0.0
    lo, hi = math.inf, -math.inf
    for j in range(t.shape[0]):
        total += t[j]
        if j:
            d = t[j] - t[j - 1]
            lo = min(lo, d)
            hi = max(hi, d)
    return total, lo, hi


SPACING_CHECK = 64
"""Times gathered before their spacing is checked against the sample rate."""


@njit
def accept_times(tt: np.ndarray, clock: np.ndarray, times: np.ndarray, fs: float
                 ) -> tuple[int, float]:
    """Check a chunk's sample times ``tt`` (1-D, not empty) and take them as the record's
    end. ``clock`` (2,) holds the last time taken and how many of the times in ``times``
    are not yet checked against the rate ``fs`` (room for ``tt`` after them); every
    SPACING_CHECK times or more their smallest and largest spacing are. Returns (0, 0.0),
    or the first failure (code, value): 1 a time not finite, 2 not increasing, 3 not after
    the last taken (value: that time), 4 the first spacing too short (value: it), after
    which the times are taken: 5 the smallest spacing too short (value: it), 6 a spacing
    more than 2 % off the rate (the caller decides on their median)."""
    n = tt.shape[0]
    total, lo, _ = spacing(tt)
    if not math.isfinite(total):
        return 1, 0.0
    if n > 1 and not lo > 0.0:
        return 2, 0.0
    last = clock[0]
    if tt[0] <= last:
        return 3, last
    gap = tt[0] - last
    if gap < 0.98 / fs:
        return 4, gap
    clock[0] = tt[n - 1]
    u = int(clock[1])
    for j in range(n):
        times[u + j] = tt[j]
    u += n
    clock[1] = u
    if u >= SPACING_CHECK:
        _, dmin, dmax = spacing(times[:u])
        if dmin < 0.98 / fs:
            return 5, dmin
        # the median lies in [min, max]: when both pass, so does it (and no sort is needed)
        if not (abs(dmin * fs - 1.0) <= 0.02 and abs(dmax * fs - 1.0) <= 0.02):
            return 6, 0.0
        clock[1] = 0
    return 0, 0.0


def as_samples(*arrays: Any) -> tuple[np.ndarray, ...]:
    """float64 C-contiguous copies (or the arrays themselves) for the kernel."""
    return tuple(np.ascontiguousarray(a, dtype=np.float64) for a in arrays)
