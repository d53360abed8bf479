"""The native vector env's pieces that hold no env state of their own: the sensors' sample
schedule by step index (:class:`_Schedule`), the per-env noise drawn ahead in blocks
(:class:`_Stream`), the road under each wheel (:class:`_Roads`), BLAS on one thread.
(:mod:`tire_env.envs.vector` has the env.)"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any, NamedTuple

import numpy as np

from tire_env.core import tasks as _tasks
from tire_env.core.accelerometer import Pattern, pattern
from tire_env.envs.sensing import ENCODER_COUNTS
from tire_env.metrics import SPEED_GRID, _peak_table
from tire_env.physics.wheel import _FrictionArrays
from tire_env.sensors.encoder import Encoder
from tire_env.sensors.intelligent_tire import (
    _SMALL_N,
    IntelligentTire,
)
from tire_env.sensors.realism import texture_of
from tire_env.surfaces import Road

_FRICTION = _FrictionArrays._fields


class _OneBlasThread:
    """Run numpy's BLAS on one thread inside ``with`` (restored on exit).

    The batch's matrix products are small (at most N × 80 by 80 × 10); OpenBLAS's threads
    only cost there, and on a machine with fewer free cores than BLAS threads they cost a
    lot (2× on the whole step of N = 4096 on the 2-core test machine). The thread-local
    ``openblas_set_num_threads_local`` (OpenBLAS >= 0.3.27) changes nothing outside the
    calling thread; without it (another BLAS) this does nothing.
    """

    _fn: Any = None
    _searched = False

    @classmethod
    def _find(cls) -> Any:
        if not cls._searched:
            cls._searched = True
            import ctypes
            import glob
            import os

            libs = os.path.join(os.path.dirname(os.path.dirname(np.__file__)), "numpy.libs")
            for path in sorted(glob.glob(os.path.join(libs, "*openblas*"))):
                try:
                    fn = ctypes.CDLL(path).openblas_set_num_threads_local
                except (OSError, AttributeError):
                    continue
                fn.argtypes, fn.restype = [ctypes.c_int], ctypes.c_int
                cls._fn = fn
                break
        return cls._fn

    def __enter__(self) -> None:
        fn = self._find()
        self._prev = fn(1) if fn is not None else None

    def __exit__(self, *exc: Any) -> None:
        if self._prev is not None:
            self._fn(self._prev)


_BLAS1 = _OneBlasThread()


MAX_NUM_ENVS = 1 << 20
"""Most envs in one vector env (~1 M: each holds ~2 kB of state and its sensor rows, so
this is already ~GBs; beyond it numpy's MemoryError would be the message)."""


def _check_num_threads(num_threads: Any) -> int:
    """``num_threads`` of a vector env: None (one per core this process may use, at most
    :data:`MAX_THREADS`) or a positive integer."""
    if num_threads is None:
        cores = os.process_cpu_count() if hasattr(os, "process_cpu_count") else (
            len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count())
        return max(1, min(MAX_THREADS, cores or 1))
    if isinstance(num_threads, bool) or not isinstance(num_threads, int | np.integer) \
            or num_threads < 1:
        raise ValueError(f"num_threads must be None or a positive integer, got {num_threads!r}")
    return int(num_threads)


MAX_THREADS = 8
"""Most threads a vector env uses by default (``num_threads=None``)."""

SHARD_ROWS = 256
"""Fewest wheels a thread's range of the physics gets: below it, one thread does the
whole batch (a hand-over to a thread costs about what 256 wheels' physics step does; two
threads on 512 wheels' true observations gave 1.17× one, on 256 nothing)."""


class _Threads:
    """The vector env's worker threads: they run the compiled kernels (which release the
    GIL) on disjoint ranges of wheels. Each wheel's numbers do not depend on the split."""

    def __init__(self, count: int) -> None:
        self.count = count
        self._pool: ThreadPoolExecutor | None = None
        self._pid = 0

    def ranges(self, n: int) -> list[tuple[int, int]]:
        """[lo, hi) ranges of n wheels, one per thread used (contiguous, in order)."""
        k = max(1, min(self.count, n // SHARD_ROWS))
        cuts = [n * i // k for i in range(k + 1)]
        return list(zip(cuts[:-1], cuts[1:], strict=True))

    def map(self, fn: Callable[[Any], Any], items: list[Any]) -> list[Any]:
        """[fn(item) for item in items], the items spread over the threads."""
        if self.count == 1 or len(items) < 2:
            return [fn(x) for x in items]
        if self._pool is None or self._pid != os.getpid():  # (a forked child has no threads)
            self._pool = ThreadPoolExecutor(self.count, thread_name_prefix="tire_env")
            self._pid = os.getpid()
        return list(self._pool.map(fn, items))

    def close(self) -> None:
        if self._pool is not None and self._pid == os.getpid():
            self._pool.shutdown(wait=True)
        self._pool = None

    def __getstate__(self) -> dict[str, Any]:
        return {"count": self.count}  # (the pool is made again on first use)

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.count = state["count"]
        self._pool = None
        self._pid = 0


def _check_num_envs(num_envs: Any) -> int:
    if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) or not (
            1 <= num_envs <= MAX_NUM_ENVS):
        raise ValueError(f"num_envs must be an integer in [1, {MAX_NUM_ENVS}], got "
                         f"{num_envs!r}")
    return int(num_envs)


def _accumulated(step_: float, n: int) -> np.ndarray:
    """t_k = t_{k−1} + step for k = 0..n, t_0 = 0 — the sums the single env's clocks make."""
    out = np.empty(n + 1)
    out[0] = 0.0
    out[1:] = step_
    return np.cumsum(out)  # sequential, as repeated +=


# --- the sensor schedule ---------------------------------------------------------------


class _Group(NamedTuple):
    """Matrices and sizes that a set of control-step indices share."""

    n_int: int
    first_out: int
    n_out: int
    h_phi: np.ndarray
    h_w: np.ndarray
    lin: np.ndarray
    dif: np.ndarray
    mat_t: np.ndarray
    decay_out: np.ndarray
    last_row: np.ndarray
    zoh: np.ndarray
    pattern: Pattern
    """the same for the accelerometer kernel (:func:`tire_env.core.accelerometer.pattern`)"""
    a_n: float
    """the lag's decay over the step's internal samples"""


class _Schedule:
    """What the single env's sensors do at control step n of an episode, for every n.

    Sample clock, interpolation and filter matrices and the zero-order hold depend only
    on the step index since reset (the times are sums of the physics step), not on the
    state; a template :class:`IntelligentTire` replays the single env's clock and caches
    once, so each step index gets the very matrices the single env would use.
    """

    def __init__(self, vehicle: Any, spec: Any, substeps: int, dt: float, rate: float,
                 realism: Any = None):
        enc = Encoder(ENCODER_COUNTS, sample_rate_hz=rate, omega_window=1.0 / rate)
        # (with the envs' error sources: its constants are the kernel's; its own draws,
        # from generator 0, are never used)
        self._tire = IntelligentTire(vehicle, spec, encoder=enc, rng=0, realism=realism)
        self.m = self._tire._m
        self.k = substeps
        self.dt = dt
        self.rate_int = self._tire.clock.rate_hz
        self._t = _accumulated(dt, 0)
        self.groups: list[_Group] = []
        self._keys: dict[tuple, int] = {}
        self._built: dict[tuple, _Group] = {}  # every group built, by key (partial steps too)
        self.group_of = np.zeros(0, dtype=np.int64)
        self.out_j = np.zeros((0, 1), dtype=np.int64)
        self.first_lag: int | None = None  # internal samples from the start to output 0
        self._j0 = 0
        self._extend(2)

    def _times(self, n: int) -> np.ndarray:
        need = n * self.k + self.k + 1
        if len(self._t) < need:
            self._t = _accumulated(self.dt, max(need, 2 * len(self._t)))
        return self._t[n * self.k:n * self.k + self.k + 1]

    def _extend(self, n_to: int) -> None:
        n0 = len(self.group_of)
        gids, outs = list(self.group_of), [row for row in self.out_j]
        tire = self._tire
        for n in range(n0, n_to):
            ts = self._times(n)
            j = tire.clock.take(float(ts[0]), float(ts[-1]))
            first_out = int(-j[0] % self.m) if len(j) else 0
            out_j = j[first_out::self.m]
            if n == 0 and len(j):
                self._j0 = int(j[0])
            if self.first_lag is None and len(out_j):
                self.first_lag = int(out_j[0]) - self._j0
            key, group = self._group(ts, j, self.k)
            gid = self._keys.get(key)
            if gid is None:
                gid = len(self.groups)
                self._keys[key] = gid
                self.groups.append(group)
            gids.append(gid)
            outs.append(out_j)
        width = max(len(o) for o in outs)
        table = np.zeros((len(outs), width), dtype=np.int64)
        for i, o in enumerate(outs):
            table[i, :len(o)] = o
        self.group_of = np.asarray(gids, dtype=np.int64)
        self.out_j = table
        self.t_out = table / self.rate_int  # the output samples' times [s]

    def _group(self, ts: np.ndarray, j: np.ndarray, k: int) -> tuple[tuple, _Group]:
        """The :class:`_Group` of a step of ``k`` physics steps at state times ``ts`` whose
        internal samples are ``j``, with its key (steps of one key share the group: it is
        built once)."""
        tire = self._tire
        n_int = len(j)
        if n_int == 0 or n_int > _SMALL_N:
            raise ValueError(
                f"the sensor rows need 1 to {_SMALL_N} internal accelerometer samples per "
                f"control step, got {n_int}: lower sensor_rate_hz or raise control_rate_hz")
        d = ts[1:] - ts[:-1]
        (h_phi, h_w), lin, dif = tire._interp(ts, j, float(d.min()), float(d.max()))
        first_out = int(-j[0] % self.m)
        out_j = j[first_out::self.m]
        n_out = len(out_j)
        mats = tire._mats.get((n_int, first_out))
        if mats is None:  # (the template's filter builds and caches them)
            tire._filter(np.zeros((3, n_int)), first_out, n_out)
            mats = tire._mats.get((n_int, first_out))
        if mats is None:  # pragma: no cover - the single env's cache holds 64 keys
            raise RuntimeError("sensor filter cache overflow")
        t_out = tire.clock.times(out_j)
        zoh = np.clip(np.ceil((t_out - ts[0]) / self.dt - 1e-9).astype(int), 1, k)
        key = (n_int, first_out, n_out, id(h_phi), id(mats[0]), zoh.tobytes())
        group = self._built.get(key)
        if group is None:  # (the matrices are the template's cached ones: their ids hold)
            group = self._built[key] = _Group(
                n_int, first_out, n_out, h_phi, h_w, lin, dif, mats[0], mats[1], mats[2], zoh,
                pattern(h_phi, h_w, lin, dif, mats[0]), tire._a ** n_int)
        return key, group

    def partial(self, n: int, k: int) -> tuple[_Group, np.ndarray]:
        """The group and output times of step ``n`` cut short after ``k`` of its physics
        steps (an episode that ends within a step: the multibody ABS stop), as the sensor
        objects sample it: the samples up to the k-th state's time."""
        ts = self._times(n)[:k + 1]
        clock = self._tire.clock
        saved = clock._next
        # where the clock stands after step n − 1 (its last sample is at or before ts[0])
        clock._next = None if n == 0 else \
            math.floor((float(ts[0]) - clock.offset) * clock.rate_hz + 1e-7) + 1
        try:
            j = clock.take(float(ts[0]), float(ts[-1]))
            group = self._group(ts, j, k)[1]
        finally:
            clock._next = saved
        return group, clock.times(j[group.first_out::self.m])

    def lookup(self, n: np.ndarray) -> np.ndarray:
        """Group index of each step index."""
        top = int(n.max()) + 1
        if top > len(self.group_of):
            self._extend(max(top, 2 * len(self.group_of)))
        return self.group_of[n]

    def max_samples(self) -> tuple[int, int]:
        """(largest internal, largest output) sample count per step seen so far."""
        return (max(g.n_int for g in self.groups), max(g.n_out for g in self.groups))


# --- per-env noise drawn ahead -----------------------------------------------------------


class _Stream:
    """Standard normals of N generators, drawn ahead in blocks."""

    def __init__(self, n: int, capacity: int):
        self.buf = np.zeros((n, capacity))
        self.ptr = np.zeros(n, dtype=np.int64)
        self.fill = np.zeros(n, dtype=np.int64)
        self.gens: list[np.random.Generator | None] = [None] * n

    def reset(self, i: int, gen: np.random.Generator | None) -> None:
        self.gens[i] = gen
        self.ptr[i] = 0
        self.fill[i] = 0

    def ensure(self, count: int) -> None:
        """Room for ``count`` values a row (grown here, so that :meth:`reserve` and
        :meth:`take` of disjoint rows can then run in several threads)."""
        cap = self.buf.shape[1]
        if count > cap:
            grown = np.zeros((self.buf.shape[0], count * 4))
            grown[:, :cap] = self.buf
            self.buf = grown

    def reserve(self, rows: np.ndarray, count: int) -> None:
        """Make the next ``count`` values of each row's generator ready in ``buf`` from
        ``ptr`` on (a kernel reads them there and advances ``ptr``)."""
        if rows.size == 1:  # one wheel: Python numbers, without numpy's overhead
            i = int(rows[0])
            if int(self.ptr[i]) + count > int(self.fill[i]):
                self._refill(rows, count)
            return
        short = rows[self.ptr[rows] + count > self.fill[rows]]
        if short.size:
            self._refill(short, count)

    def take(self, rows: np.ndarray, count: int) -> np.ndarray:
        """The next ``count`` values of each row's generator (R, count)."""
        self.reserve(rows, count)
        ptr = self.ptr[rows]
        p0 = int(ptr[0])
        if rows.size == self.buf.shape[0] and np.all(ptr == p0):  # all in step: a slice
            out = self.buf[:, p0:p0 + count].copy()
        else:
            out = self.buf[rows[:, None], ptr[:, None] + np.arange(count)[None, :]]
        self.ptr[rows] += count
        return out

    def _refill(self, rows: np.ndarray, count: int) -> None:
        self.ensure(count)
        buf = self.buf
        cap = buf.shape[1]
        ptr, fill = self.ptr[rows].tolist(), self.fill[rows].tolist()
        for i, p, f in zip(rows.tolist(), ptr, fill, strict=True):
            row = buf[i]
            if f > p:
                row[:f - p] = row[p:f]
            gen = self.gens[i]
            assert gen is not None
            gen.standard_normal(out=row[f - p:])
        self.ptr[rows] = 0
        self.fill[rows] = cap

    @property
    def nbytes(self) -> int:
        return int(self.buf.nbytes)


# --- the surface under each wheel --------------------------------------------------------


class _Roads:
    """Each env's road as padded arrays: segment starts, friction, peak-table rows."""

    def __init__(self, n: int, tire: Any, braking: bool):
        self.n = n
        self.tire = tire
        self.braking = braking
        self.starts = np.full((n, 1), np.inf)
        self.starts[:, 0] = 0.0
        self.fric = np.ones((n, 1, len(_FRICTION)))
        self.table_row = np.zeros((n, 1), dtype=np.int64)
        self.surface_id = np.zeros((n, 1), dtype=np.int64)
        self.names: list[str] = []
        self._name_ids: dict[str, int] = {}
        self._textures: list[float] = []  # realism.texture_of of each name
        self._rows: dict[tuple, int] = {}
        self._refs: list[int] = []
        self._keys: list[tuple | None] = []
        self.mu_tab = np.zeros((0, len(SPEED_GRID)))
        self.k_tab = np.zeros((0, len(SPEED_GRID)))
        self._free: list[int] = []
        self._has = np.zeros(n, dtype=bool)
        self.uniform = True

    def _row(self, surface: Any, fz: float) -> int:
        key = (surface, fz)
        row = self._rows.get(key)
        if row is None:
            mu_pk, k_pk = _peak_table(surface, self.tire, fz, self.braking)
            if self._free:
                row = self._free.pop()
                self._refs[row] = 0
                self._keys[row] = key
            else:
                row = len(self._refs)
                self._refs.append(0)
                self._keys.append(key)
                if row >= len(self.mu_tab):
                    size = max(8, 2 * len(self.mu_tab))
                    for name in ("mu_tab", "k_tab"):
                        old = getattr(self, name)
                        new = np.zeros((size, len(SPEED_GRID)))
                        new[:len(old)] = old
                        setattr(self, name, new)
            self.mu_tab[row] = mu_pk
            self.k_tab[row] = k_pk
            self._rows[key] = row
        self._refs[row] += 1
        return row

    def _release(self, i: int) -> None:
        for row in self.table_row[i][np.isfinite(self.starts[i])].tolist():
            self._refs[row] -= 1
            if self._refs[row] == 0:
                key = self._keys[row]
                del self._rows[key]
                self._keys[row] = None
                self._free.append(row)

    def _name(self, name: str) -> int:
        i = self._name_ids.get(name)
        if i is None:
            i = self._name_ids[name] = len(self.names)
            self.names.append(name)
            self._textures.append(texture_of(name))
        return i

    def set(self, i: int, road: Road, fz: float) -> None:
        if self._has[i]:
            self._release(i)
        self._has[i] = True
        segs = road.segments
        if len(segs) > self.starts.shape[1]:
            extra = len(segs) - self.starts.shape[1]
            self.starts = np.pad(self.starts, ((0, 0), (0, extra)), constant_values=np.inf)
            self.fric = np.pad(self.fric, ((0, 0), (0, extra), (0, 0)), constant_values=1.0)
            self.table_row = np.pad(self.table_row, ((0, 0), (0, extra)))
            self.surface_id = np.pad(self.surface_id, ((0, 0), (0, extra)))
        self.starts[i] = np.inf
        for s, (start, surf) in enumerate(segs):
            self.starts[i, s] = start
            self.fric[i, s] = [getattr(surf, f) for f in _FRICTION]
            self.table_row[i, s] = self._row(surf, fz)
            self.surface_id[i, s] = self._name(surf.name)
        self.uniform = self.starts.shape[1] == 1

    def segment(self, x: np.ndarray) -> np.ndarray:
        """Segment index at travelled distance x (Road.index_at, per env)."""
        if self.uniform:
            return np.zeros(self.n, dtype=np.int64)
        return np.maximum(np.sum(self.starts <= x[:, None], axis=1) - 1, 0)

    def friction(self, seg: np.ndarray) -> _FrictionArrays:
        f = self.fric[np.arange(self.n), seg]
        return _FrictionArrays(*(np.ascontiguousarray(f[:, k]) for k in range(len(_FRICTION))))

    def peak(self, seg: np.ndarray, speed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(|μ| at the peak, slip at the peak) at each env's speed, as
        :func:`tire_env.metrics.peak_at` (np.interp on the same table)."""
        mu_pk, k_pk = np.empty(self.n), np.empty(self.n)
        _tasks.peak_rows(self.table_row, np.ascontiguousarray(seg, dtype=np.int64),
                         np.ascontiguousarray(speed, dtype=np.float64), SPEED_GRID,
                         self.mu_tab, self.k_tab, mu_pk, k_pk)
        return mu_pk, k_pk

    def textures(self, seg: np.ndarray) -> np.ndarray:
        """The texture factor (realism.texture_of) of the surface under each wheel."""
        return np.array(self._textures)[self.surface_id[np.arange(self.n), seg]]

    def surface_names(self, seg: np.ndarray) -> np.ndarray:
        names = np.array(self.names, dtype=object)
        return names[self.surface_id[np.arange(self.n), seg]]


# --- the env -------------------------------------------------------------------------------
