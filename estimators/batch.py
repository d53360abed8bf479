"""Batched estimator pieces: N wheels' samples in, N wheels' estimates out.

The forms of :mod:`estimators.contact_patch` and :mod:`estimators.pipeline` over a
leading batch axis, for the native vector env (and any logged fleet of tires); the first
two live in :mod:`estimators.batch_patch`:

* :func:`estimate_revolutions` — :func:`~estimators.contact_patch.estimate_revolution`
  on R revolution windows at once (padded to a common length, each with its own sample
  count): the same compiled kernel (:mod:`estimators.patch_kernel`) row by row.
* :class:`BatchPatchTracker` — :class:`~estimators.contact_patch.ContactPatchTracker`
  for N wheels: each wheel's samples are buffered until its encoder has turned through
  its own next revolution window, so wheels at different speeds finish revolutions at
  different steps; the windows completed by a push are estimated together. The buffers
  are chunks of a shared pool, so memory follows the samples actually pending (a locked
  wheel buffers up to ``max_revolution_time`` of samples, as the scalar tracker does).
* :class:`BatchEstimatorPipeline` — :class:`~estimators.pipeline.EstimatorPipeline`
  (steady-state Kalman filter on [a_x, ω], contact patch per revolution, load network)
  for N wheels; estimates as arrays.

Like the rest of ``estimators/`` this works on arrays of samples and never imports
``tire_env``.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from estimators import update_kernel as _update
from estimators.batch_patch import (
    BatchPatchTracker,
    RevolutionBatch,
    TrackerOutput,
    estimate_revolutions,
)
from estimators.kalman import (
    SteadyStateKF,
)
from estimators.load_net import LoadNetwork
from estimators.pipeline import (
    _LOST_CODES,
    SPEED_EPS,
    EstimatorPipeline,
    PipelineConfig,
)
from estimators.screen_kernel import FAULTS

__all__ = [
    "BatchEstimatorPipeline",
    "BatchPatchTracker",
    "RevolutionBatch",
    "TrackerOutput",
    "estimate_revolutions",
]



_FAULTS = FAULTS
_NO_NIS = (np.zeros((0, 1, 1)), np.zeros((0, 1)))  # (no NIS: no innovation rows)
_TIRE_FAULTS = [i for i, f in enumerate(_FAULTS) if f.startswith("tire_accel")]


class BatchEstimates(NamedTuple):
    """The estimates of N wheels (arrays (N,)), keys as the scalar pipeline's dict."""

    speed: np.ndarray
    wheel_speed: np.ndarray
    friction_force: np.ndarray
    normal_load: np.ndarray
    mu: np.ndarray
    slip: np.ndarray
    contact_length: np.ndarray
    wheel_accel: np.ndarray
    torque: np.ndarray
    nis: np.ndarray
    valid_speed: np.ndarray
    valid_friction: np.ndarray
    valid_load: np.ndarray
    valid: np.ndarray
    valid_wheel: np.ndarray
    valid_gnss: np.ndarray
    faults: np.ndarray
    """a tuple of fault names per wheel (object array), as the scalar pipeline's"""
    revolutions: np.ndarray
    standstill: np.ndarray
    gnss_fix: np.ndarray
    load_speed_change: np.ndarray


class _FullFilter:
    """The full (covariance-propagating) filter's state of N wheels: the window kernel
    :func:`~estimators.kf_kernel.kf_window` runs it (inside
    :func:`~estimators.step_kernel.prepare`), without GNSS."""

    def __init__(self, one: EstimatorPipeline, n: int) -> None:
        self.model = one._kf_model  # (the GNSS row is never used)
        self.P0 = one._P_rejoin
        self.P = np.zeros((n, 4, 4))
        self.last_torque = np.zeros(n)
        self.last_accel = np.zeros(n)
        self.v_hist = np.zeros((n, 1))  # (no GNSS: no latency to compensate)
        self.v_pos = np.zeros(n, dtype=np.int64)


class BatchEstimatorPipeline:
    """N :class:`~estimators.pipeline.EstimatorPipeline` s (without GNSS) at once.

    Per wheel the scalar pipeline's step, the same compiled kernel
    (:func:`estimators.update_kernel.update`) over N rows: the sensor-fault screening, the
    steady-state Kalman filter advancing each control step's window in one product (the
    full filter, sample by sample, for the wheels whose samples are missing or
    distrusted, until they have been clean for ``REJOIN`` samples), the contact patch per
    revolution (:class:`BatchPatchTracker`'s state), the load network on every valid
    steady revolution, the zero-velocity update at standstill and the a_x consistency
    monitor; wheel i's estimates are those of an :class:`EstimatorPipeline` fed wheel
    i's samples, bit for bit. Wheels are updated in groups of equal window length (a
    wheel's first control step can hold one sample more than the others).

    Args:
        n: number of wheels.
        config: the wheel's and the sensors' constants (``patch_angle`` must be given).
        load_net: the trained load network (None: the load stays nominal, invalid).
    """

    def __init__(self, n: int, config: PipelineConfig, load_net: LoadNetwork | None = None
                 ) -> None:
        if not isinstance(config, PipelineConfig):
            raise TypeError("config must be a PipelineConfig")
        if config.track_nis:
            raise ValueError("track_nis is not supported by the batched pipeline")
        if config.load_transfer_gain:
            raise ValueError("load_transfer_gain is not supported by the batched pipeline "
                             "(a single wheel's load does not move)")
        self.n = int(n)
        self.config = config
        self.load_net = load_net
        kp = config.kalman
        self.radius = kp.radius
        self._kp = kp
        self._steady = SteadyStateKF(kp)
        self.tracker = BatchPatchTracker(self.n, config.sample_rate_hz,
                                         patch_angle=config.patch_angle,
                                         full_scale=config.full_scale, config=config.patch)
        # the one-wheel pipeline's constants: the a_x threshold, the kernels' vectors, the
        # full filter's model
        one = EstimatorPipeline(config, None)
        self._full = _FullFilter(one, self.n)
        self.bias_threshold = one.bias_threshold
        self._c = one._c
        n = self.n
        w = config.bias_window
        self.x = np.zeros((n, 4))
        self._last_torque = np.zeros(n)
        self.load = np.full(n, float(config.nominal_load))
        self.load_valid = np.zeros(n, dtype=bool)
        self.contact_length = np.zeros(n)
        self.revolutions = np.zeros(n, dtype=np.int64)
        self.load_speed_change = np.zeros(n)
        self._loads = np.zeros((n, config.load_window))  # the last loads (ring buffer)
        self._loads_n = np.zeros(n, dtype=np.int64)
        self._lc = one._lc
        self._pc = one._pc[False]
        self._offset = np.zeros(n)  # (no accelerometer offset here)
        # (no load transfer here: the load kernels' transfer state, unused)
        self._a_step, self._a_ref = np.zeros(n), np.zeros(n)
        self._a_hist, self._a_n = np.zeros((n, 1, 2)), np.zeros(n, dtype=np.int64)
        self._last_rev = np.zeros((n, 3))
        self._w_hist = np.zeros((n, 2))
        self._phi_prev = np.full(n, np.nan)
        self._accel_bad = np.zeros(n, dtype=bool)
        self._resid = np.zeros((n, w))
        self._resid_n = np.zeros(n, dtype=np.int64)
        self._block = np.zeros((n, 6))
        self._load_stale = np.zeros(n, dtype=bool)
        self._clean = np.zeros(n, dtype=np.int64)
        self._in_full = np.zeros(n, dtype=bool)
        self._sat = np.zeros((n, 3))
        self._tire_noisy = np.zeros(n, dtype=bool)
        self._det = np.zeros((n, len(_FAULTS)), dtype=bool)
        z, f = np.zeros(n), np.zeros(n, dtype=bool)
        self._net = _update.network_arrays(load_net)
        self._windows: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._est = {"wheel_accel": z.copy(), "torque": z.copy(), "nis": z.copy(),
                     "valid_kf": np.ones(n, dtype=bool), "valid_torque": np.ones(n, dtype=bool),
                     "valid_wheel": np.ones(n, dtype=bool), "standstill": f.copy()}

    def reset(self, rows: Any, omega0: Any, torque0: Any = 0.0) -> None:
        """Start the episodes of ``rows`` from free rolling at wheel speeds ``omega0``."""
        idx = np.arange(self.n)[np.asarray(rows)]
        w = np.broadcast_to(np.asarray(omega0, dtype=float), idx.shape)
        tau = np.broadcast_to(np.asarray(torque0, dtype=float), idx.shape)
        if not np.all(np.isfinite(w)):
            raise ValueError("omega0 must be finite")
        r = self.radius
        # estimators.kalman.initial_state, per wheel
        self.x[idx] = np.stack([r * w, w, (tau - 0.0) / r, np.zeros(idx.size)], axis=1)
        self._last_torque[idx] = np.where(np.isfinite(tau), tau, 0.0)
        self.tracker.reset(idx)
        self.load[idx] = self.config.nominal_load
        self.load_valid[idx] = False
        self.contact_length[idx] = 0.0
        self.revolutions[idx] = 0
        self.load_speed_change[idx] = 0.0
        self._loads_n[idx] = 0
        self._w_hist[idx] = self.x[idx, 1:2]
        self._phi_prev[idx] = np.nan
        self._accel_bad[idx] = False
        self._resid_n[idx] = 0
        self._block[idx] = [0.0, 0.0, 0.0, 0.0, np.nan, np.nan]
        self._load_stale[idx] = False
        self._clean[idx] = 0
        self._in_full[idx] = False
        self._sat[idx] = [0.0, 0.0, -np.inf]
        self._tire_noisy[idx] = False
        self._det[idx] = False
        e = self._est
        e["wheel_accel"][idx] = 0.0
        e["torque"][idx] = self._last_torque[idx]
        e["nis"][idx] = 0.0
        e["valid_kf"][idx] = True
        e["valid_torque"][idx] = True
        e["valid_wheel"][idx] = True
        e["standstill"][idx] = False

    def estimates(self) -> BatchEstimates:
        """The current estimates of all wheels (fresh arrays)."""
        v = np.maximum(self.x[:, 0], 0.0)
        w = self.x[:, 1].copy()
        fx = self.x[:, 2].copy()
        e = self._est
        valid_kf, valid_torque = e["valid_kf"], e["valid_torque"]
        n = self.n
        valid_load = self.load_valid & ~self._load_stale & ~self._det[:, _TIRE_FAULTS].any(axis=1)
        faults = np.empty(n, dtype=object)
        faults[:] = [()] * n
        for i in np.flatnonzero(self._det.any(axis=1)).tolist():
            faults[i] = tuple(_FAULTS[j] for j in np.flatnonzero(self._det[i]).tolist())
        return BatchEstimates(
            speed=v, wheel_speed=w, friction_force=fx, normal_load=self.load.copy(),
            mu=fx / np.maximum(self.load, 1e-9),
            slip=(self.radius * w - v) / np.maximum(v, SPEED_EPS),
            contact_length=self.contact_length.copy(), wheel_accel=e["wheel_accel"].copy(),
            torque=e["torque"].copy(), nis=e["nis"].copy(), valid_speed=valid_kf.copy(),
            valid_friction=valid_kf & valid_torque, valid_load=valid_load,
            valid=valid_kf & valid_torque & valid_load & e["valid_wheel"],
            valid_wheel=e["valid_wheel"].copy(), valid_gnss=np.ones(n, dtype=bool),
            faults=faults, revolutions=self.revolutions.copy(),
            standstill=e["standstill"].copy(), gnss_fix=np.zeros(n, dtype=bool),
            load_speed_change=self.load_speed_change.copy())

    # ---- one control step ------------------------------------------------------------
    def update(self, rows: Any, t: np.ndarray, circumferential: np.ndarray,
               encoder_angle: np.ndarray, encoder_omega: np.ndarray, accel: np.ndarray,
               torque: np.ndarray) -> None:
        """Feed one control step's samples (R, k) of ``rows`` (equal k); see
        :meth:`estimates` for the result."""
        idx = np.ascontiguousarray(np.asarray(rows, dtype=np.int64).reshape(-1))
        t = np.ascontiguousarray(t, dtype=float)
        if t.ndim != 2 or t.shape[0] != idx.size or t.shape[1] == 0:
            raise ValueError(f"samples must have shape ({idx.size}, k) with k >= 1, got "
                             f"{t.shape}")
        arrs = {}
        for name, a in (("circumferential", circumferential), ("encoder_angle", encoder_angle),
                        ("encoder_omega", encoder_omega), ("accel", accel), ("torque", torque)):
            arrs[name] = np.ascontiguousarray(a, dtype=float)
            if arrs[name].shape != t.shape:
                raise ValueError(f"samples.{name} must have shape {t.shape} like t, got "
                                 f"{np.shape(a)}")
        accel_raw, torque_raw = arrs["accel"], arrs["torque"]
        # the kernel works on copies of the samples (it sets the distrusted ones NaN)
        circ, phi, enc_w, accel, torque = (arrs[name].copy() for name in (
            "circumferential", "encoder_angle", "encoder_omega", "accel", "torque"))
        r_n, k = t.shape
        det = np.zeros((r_n, len(_FAULTS)), dtype=bool)
        out_f, out_b = np.zeros((r_n, 3)), np.zeros((r_n, 5), dtype=bool)
        ws = self._windows.get(k)
        if ws is None:  # the window product and "no GNSS" (all the wheels) of k samples
            ws = self._windows[k] = (*self._steady.window_matrix(k),
                                     np.full((self.n, k), np.nan))
        W, g, no_gnss = ws
        f = self._full
        ts = self.tracker._state
        ts._reserve(idx, k)
        _update.update(
            idx, t, circ, phi, enc_w, accel, torque, accel_raw, torque_raw,
            no_gnss[:r_n], det, out_f, out_b, self.x, self.load,
            self._w_hist, self._phi_prev, self._sat, self._tire_noisy, self._accel_bad,
            self._c, self._pc, self._last_torque, self._offset, self._block, self._resid,
            self._resid_n, self._in_full, self._clean, f.P, f.P0, f.last_torque,
            f.last_accel, f.v_hist, f.v_pos, *f.model, W, g, _NO_NIS[0], _NO_NIS[1],
            self._kp.dt, self.radius, True, ts.data, ts.free, ts.n_free, ts.table,
            ts.n_chunks, ts.start, ts.length, ts.rev, ts.hi, ts.has_rev,
            self.tracker.patch_angle, ts.capacity, ts.max_revolution_time,
            ts.sample_rate_hz, ts.full_scale, ts.cfg, ts.scratch, _LOST_CODES, self._lc,
            self._load_stale, self.revolutions, self.contact_length, self.load_speed_change,
            *self._net, self._a_step, self._a_hist, self._a_n, self._loads, self._loads_n,
            self.load_valid, self._a_ref, self._last_rev)
        e = self._est
        e["torque"][idx] = out_f[:, _update.O_TORQUE]
        e["wheel_accel"][idx] = out_f[:, _update.O_WHEEL_ACCEL]
        e["nis"][idx] = out_f[:, _update.O_NIS]
        for key, col in (("standstill", _update.O_STILL), ("valid_kf", _update.O_VALID_KF),
                         ("valid_torque", _update.O_VALID_TORQUE),
                         ("valid_wheel", _update.O_VALID_WHEEL)):
            e[key][idx] = out_b[:, col]
        self._det[idx] = det
