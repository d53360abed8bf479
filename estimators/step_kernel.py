"""The estimator pipeline's steps around its Kalman filter, written once as compiled
kernels.

A control step of the pipeline is: the screening (:mod:`estimators.screen_kernel`), then
:func:`prepare` — the zero-velocity update of a wheel at rest, the rolling-resistance
moment, the a_x monitor, the filter's inputs and the choice of its path (the full filter,
run here by :func:`~estimators.kf_kernel.kf_window`, or the steady-state gain, whose
window product :func:`estimators.update_kernel.steady_window` takes) — then
:func:`finish` (the step's mean torque, the wheel's acceleration, the validity flags),
and the revolutions and the load (:mod:`estimators.tracker_kernel`,
:mod:`estimators.load_kernel`). Plain scalar per-wheel code compiled by numba
(:mod:`estimators._jit`); :func:`estimators.update_kernel.update` runs the whole
sequence, for one wheel (:class:`~estimators.pipeline.EstimatorPipeline`) or N
(:class:`~estimators.batch.BatchEstimatorPipeline`). The plain Python pipeline it
replaced is the tests' reference (``tests/pipeline_reference.py``).
"""

from __future__ import annotations

import math

import numpy as np

from estimators import screen_kernel as _screen
from estimators._jit import njit
from estimators.kf_kernel import kf_window

STANDSTILL_SPEED = 0.1
"""Below this estimated speed [m/s], a wheel that did not turn in a step is at rest."""
REJOIN = 1000
"""Clean samples after a fault before the steady-state filter takes over again (its gain
is within 1e-12 of the limit after ≈700 samples from a fresh covariance)."""
_BIG = 1.7976931348623157e308  # np.nan_to_num's stand-in for an infinite value

# the constants vector of prepare (constants())
P_OMEGA_LAG, P_DETECT, P_CONSISTENCY, P_GNSS, P_ACCEL_INPUT = range(5)


def constants(omega_lag: float, detect_faults: bool, consistency_checks: bool,
              gnss: bool, accel_input: bool) -> np.ndarray:
    """:func:`prepare`'s settings as one float vector."""
    return np.array([omega_lag, float(detect_faults), float(consistency_checks),
                     float(gnss), float(accel_input)])


@njit
def prepare(rows: np.ndarray, t: np.ndarray, w: np.ndarray, accel: np.ndarray,
            torque: np.ndarray, accel_raw: np.ndarray, torque_raw: np.ndarray,
            gnss: np.ndarray, finite_in: np.ndarray, det: np.ndarray, sums: np.ndarray,
            x: np.ndarray, load: np.ndarray, last_torque: np.ndarray,
            accel_offset: np.ndarray, block: np.ndarray, resid: np.ndarray,
            resid_n: np.ndarray, accel_bad: np.ndarray, in_full: np.ndarray,
            clean: np.ndarray, P: np.ndarray, P0: np.ndarray, kf_torque: np.ndarray,
            kf_accel: np.ndarray, v_hist: np.ndarray, v_pos: np.ndarray, F: np.ndarray,
            B: np.ndarray, Q: np.ndarray, H: np.ndarray, r_diag: np.ndarray,
            offset: np.ndarray, c: np.ndarray, pc: np.ndarray, still: np.ndarray,
            steady: np.ndarray, m_rr: np.ndarray, acc: np.ndarray, tq: np.ndarray,
            om: np.ndarray, ok_kf: np.ndarray, nis: np.ndarray) -> None:
    """The step of ``rows`` (screened samples (R, k)) up to the steady-state product.

    Per wheel: at rest (speed below :data:`STANDSTILL_SPEED` and the encoder's every
    finite sample 0) the zero-velocity update (``still[r]``; v, ω and ω̇ set 0). Else the
    rolling-resistance moment per sample (``m_rr``), the a_x monitor (a_x distrusted by
    this step is not used now), the filter's inputs — a_x less its offset (``acc``), the
    net torque τ − M_rr (``tq``), ω with the encoder lag's torque term (``om``) — and the
    filter's path: a step with missing or distrusted samples switches to the full filter
    (from ``P0``), :data:`REJOIN` clean samples later back to the steady-state gain; with
    GNSS the full filter runs throughout. The full filter's wheels are filtered here
    (``x`` updated, ``ok_kf``, ``nis``); ``steady[r]`` marks the others for the caller's
    window product.
    """
    r_n, k = t.shape
    one = np.zeros(1, dtype=np.int64)
    for r in range(r_n):
        i = rows[r]
        steady[r] = False
        ok_kf[r] = True
        nis[r] = 0.0
        still[r] = x[i, 0] < STANDSTILL_SPEED and _finite_zero(w, r)
        if still[r]:
            # Zero-velocity update: the wheel has not turned in the whole step and the
            # speed estimate is down to a crawl, so the vehicle stands.
            x[i, 0] = 0.0
            x[i, 1] = 0.0
            x[i, 3] = 0.0
            block[i, 3] = 0.0  # the residual blocks restart when the wheel moves
            block[i, 4] = math.nan
            continue
        for j in range(k):
            m_rr[r, j] = _screen.rolling_moment(w[r, j], x[i, 1], load[i], c)
        if pc[P_DETECT] != 0.0 and pc[P_CONSISTENCY] != 0.0:
            was = accel_bad[i]
            one[0] = i
            _screen.monitor(one, t[r:r + 1], w[r:r + 1], accel_raw[r:r + 1],
                            torque_raw[r:r + 1], m_rr[r:r + 1], sums[r:r + 1], block, resid,
                            resid_n, accel_bad, c)
            if accel_bad[i]:
                det[r, _screen.ACCEL_BAD] = True
                if not was:  # tripped by this step: not used now
                    for j in range(k):
                        accel[r, j] = math.nan
                    finite_in[r] = False
                    _choose(i, False, k, in_full, clean, P, P0, kf_torque, kf_accel,
                            last_torque)
        for j in range(k):
            acc[r, j] = accel[r, j] - accel_offset[i]
            tq[r, j] = torque[r, j] - m_rr[r, j]
            tf = tq[r, j]
            if not math.isfinite(tf):  # (np.nan_to_num)
                tf = last_torque[i] if math.isnan(tf) else (_BIG if tf > 0.0 else -_BIG)
            om[r, j] = w[r, j] + pc[P_OMEGA_LAG] * tf / c[_screen.C_INERTIA]
        if pc[P_GNSS] == 0.0:
            fault = False
            for f in range(_screen.STALE):
                if det[r, f]:
                    fault = True
            _choose(i, finite_in[r] and not fault, k, in_full, clean, P, P0, kf_torque,
                    kf_accel, last_torque)
        if pc[P_GNSS] != 0.0 or in_full[i]:
            one[0] = i
            kf_window(one, tq[r:r + 1], acc[r:r + 1], om[r:r + 1], gnss[r:r + 1], x, P,
                      kf_torque, kf_accel, v_hist, v_pos, F, B, Q, H, r_diag, offset,
                      pc[P_ACCEL_INPUT] != 0.0, ok_kf[r:r + 1], nis[r:r + 1])
        else:
            steady[r] = True


@njit(inline=True)
def _finite_zero(w: np.ndarray, r: int) -> bool:
    """Every finite sample of row r is 0 (and one is finite)."""
    seen = False
    for j in range(w.shape[1]):
        if math.isfinite(w[r, j]):
            seen = True
            if w[r, j] != 0.0:
                return False
    return seen


@njit
def _choose(i: int, clean_step: bool, k: int, in_full: np.ndarray, clean: np.ndarray,
            P: np.ndarray, P0: np.ndarray, kf_torque: np.ndarray, kf_accel: np.ndarray,
            last_torque: np.ndarray) -> None:
    """The steady-state gain holds only while both measurements arrive: with a_x missing,
    (I − K H) F of the gain's ω column alone has an eigenvalue above 1 (the estimate
    diverges within a second). So a step with missing or distrusted samples switches to
    the full filter, which propagates P; after ``REJOIN`` clean samples (P has
    re-converged) it returns to the steady-state path."""
    if not clean_step:
        clean[i] = 0
        if not in_full[i]:
            in_full[i] = True
            for a in range(4):
                for b in range(4):
                    P[i, a, b] = P0[a, b]
            kf_torque[i] = last_torque[i]
            kf_accel[i] = 0.0
    elif in_full[i]:
        clean[i] += k
        if clean[i] >= REJOIN:
            in_full[i] = False


@njit
def finish(rows: np.ndarray, t: np.ndarray, torque: np.ndarray, finite_in: np.ndarray,
           still: np.ndarray, det: np.ndarray, omega0: np.ndarray, x: np.ndarray,
           last_torque: np.ndarray, detect: bool, dt: float, ok_kf: np.ndarray,
           torque_out: np.ndarray, wheel_accel: np.ndarray, valid_kf: np.ndarray,
           valid_torque: np.ndarray, valid_wheel: np.ndarray) -> None:
    """The step's estimates besides the state: the mean measured torque (of its finite
    samples, numpy's sum; the last torque when none), the wheel's acceleration over the
    step, and the validity of the filter, the torque and the wheel's own sensors (any
    encoder fault, or an a_x or torque fault, invalidates the filter's estimates)."""
    r_n, k = t.shape
    buf = np.empty(k)
    for r in range(r_n):
        i = rows[r]
        mean, m = _screen.finite_mean(torque[r], buf)
        torque_out[r] = mean if m else last_torque[i]
        enc = det[r, _screen.ENC_MISSING] or det[r, _screen.STUCK] or det[r, _screen.GLITCH]
        valid_wheel[r] = not enc
        if still[r]:
            wheel_accel[r] = 0.0
            valid_kf[r] = True
            valid_torque[r] = False
            continue
        wheel_accel[r] = (x[i, 1] - omega0[r]) / ((t[r, k - 1] - t[r, 0]) + dt)
        ok = ok_kf[r] and finite_in[r]
        if detect and (enc or det[r, _screen.ACCEL_MISSING] or det[r, _screen.ACCEL_BAD]
                       or det[r, _screen.TORQUE_MISSING]):
            ok = False
        valid_kf[r] = ok
        valid_torque[r] = True
