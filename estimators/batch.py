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

from estimators import load_kernel as _load
from estimators import screen_kernel as _screen
from estimators import step_kernel as _step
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
from estimators.screen_kernel import FAULTS, STALE

__all__ = [
    "BatchEstimatorPipeline",
    "BatchPatchTracker",
    "RevolutionBatch",
    "TrackerOutput",
    "estimate_revolutions",
]



_FAULTS = FAULTS
_F_STALE = STALE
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

    Per wheel the same steps as the scalar pipeline: the sensor-fault screening, the
    steady-state Kalman filter advancing each control step's window in one batched
    product (the full filter, sample by sample, for the wheels whose samples are missing
    or distrusted, until they have been clean for ``REJOIN`` samples), the contact patch
    per revolution (:class:`BatchPatchTracker`), the load network on every valid steady
    revolution (batched inference), the zero-velocity update at standstill and the a_x
    consistency monitor. Wheels are updated in groups of equal window length (a wheel's
    first control step can hold one sample more than the others).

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
        idx = np.asarray(rows, dtype=np.int64).reshape(-1)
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
        # the kernels work on copies of the samples (they set the distrusted ones NaN)
        circ, phi, enc_w, accel, torque = (arrs[name].copy() for name in (
            "circumferential", "encoder_angle", "encoder_omega", "accel", "torque"))
        r_n, k = t.shape
        omega0 = self.x[idx, 1].copy()
        det = np.zeros((r_n, len(_FAULTS)), dtype=bool)
        detect = self.config.detect_faults
        sums = np.zeros((r_n, 2))
        finite_in = np.zeros(r_n, dtype=bool)
        if detect:
            _screen.screen(idx, t, circ, phi, enc_w, accel, torque, self.x, self.load,
                           self._w_hist, self._phi_prev, self._sat, self._tire_noisy,
                           self._accel_bad, self._c, det, finite_in, sums)
        else:
            finite_in[:] = (np.isfinite(accel).all(axis=1) & np.isfinite(enc_w).all(axis=1)
                            & np.isfinite(torque).all(axis=1))
        still, steady = np.zeros(r_n, dtype=bool), np.zeros(r_n, dtype=bool)
        m_rr, acc, tq, om = (np.empty((r_n, k)) for _ in range(4))
        ok_kf, nis = np.ones(r_n, dtype=bool), np.zeros(r_n)
        f = self._full
        _step.prepare(idx, t, enc_w, accel, torque, accel_raw, torque_raw,
                      np.full((r_n, k), np.nan), finite_in, det, sums, self.x, self.load,
                      self._last_torque, self._offset, self._block, self._resid,
                      self._resid_n, self._accel_bad, self._in_full, self._clean, f.P, f.P0,
                      f.last_torque, f.last_accel, f.v_hist, f.v_pos, *f.model, self._c,
                      self._pc, still, steady, m_rr, acc, tq, om, ok_kf, nis)
        st = np.flatnonzero(steady)
        if st.size:  # the steady-state gain: the window in one product
            g = idx[st]
            res = self._steady.run_window(self.x[g], tq[st], acc[st], om[st],
                                          prev_torque=self._last_torque[g])
            good = np.isfinite(res.x).all(axis=1)
            self.x[g] = np.where(good[:, None], res.x, self.x[g])
            self._last_torque[g] = res.last_torque
            ok_kf[st] = res.valid.all(axis=1) & good
        self._update_load(idx, t, circ, phi, enc_w)
        e = self._est
        out = (np.zeros(r_n), np.zeros(r_n), np.zeros(r_n, dtype=bool),
               np.zeros(r_n, dtype=bool), np.zeros(r_n, dtype=bool))
        _step.finish(idx, t, torque, finite_in, still, det, omega0, self.x, self._last_torque,
                     detect, self._kp.dt, ok_kf, *out)
        for key, val in zip(("torque", "wheel_accel", "valid_kf", "valid_torque",
                             "valid_wheel"), out, strict=True):
            e[key][idx] = val
        e["nis"][idx] = nis
        e["standstill"][idx] = still
        det[:, _F_STALE] = self._load_stale[idx] & (detect | still)
        self._det[idx] = det

    def _update_load(self, idx: np.ndarray, t: np.ndarray, circ: Any, angle: Any,
                     enc_w: np.ndarray) -> None:
        """EstimatorPipeline._update_load per wheel: the tracker, then the load kernels."""
        out = self.tracker.push(idx, t, circ, angle, self.radius * enc_w)
        if out.env.size == 0:
            return
        revs = out.revolutions
        use = np.zeros(out.env.size, dtype=bool)
        _load.use_revolutions(out.env, revs.reason_code, revs.noise_rms, revs.length,
                              out.speed_stats, _LOST_CODES, self._lc, self._load_stale,
                              self._tire_noisy, self.revolutions, self.contact_length,
                              self.load_speed_change, use)
        if self.load_net is None or not use.any():
            return
        m = np.flatnonzero(use)
        load, inside = self.load_net.predict(revs.length[m], revs.speed[m])
        good = np.isfinite(load) & (load > 0.0) & inside  # EstimatorPipeline: in range
        _load.apply_loads(out.env[m], np.ascontiguousarray(load), good, revs.t_start[m],
                          revs.t_end[m], self._a_step, self._a_hist, self._a_n, self._lc,
                          self._loads, self._loads_n, self.load, self.load_valid,
                          self._a_ref, self._last_rev)
