"""One control step of the estimator pipeline, for one wheel or N, as one compiled kernel.

:func:`update` runs, for some rows of the pipeline's state arrays, the whole step:

1. the fault screening (:func:`estimators.screen_kernel.screen`);
2. the zero-velocity update, the rolling moment, the a_x monitor, the filter's inputs and
   its path, and the full filter where it runs (:func:`estimators.step_kernel.prepare`);
3. the steady-state gain's window product, x_k = W_k [x_0; τ; a; ω] + g_k
   (:func:`steady_window`, summed in column order);
4. the step's torque, wheel acceleration and validity (:func:`estimators.step_kernel.finish`);
5. the revolutions the screened samples complete (:func:`estimators.tracker_kernel.push`),
   which of them count and the load the network gives for them (:func:`loads`).

:class:`~estimators.pipeline.EstimatorPipeline` calls it for its one wheel,
:class:`~estimators.batch.BatchEstimatorPipeline` for N: one call per control step, so
what Python does around it is validation and the estimates' dict. Plain scalar per-wheel
code compiled by numba (:mod:`estimators._jit`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from estimators import load_kernel as _load
from estimators import screen_kernel as _screen
from estimators import step_kernel as _step
from estimators import tracker_kernel as _tracker
from estimators._jit import njit

# columns of the load network's arrays (network_arrays)
N_LO0, N_LO1, N_HI0, N_HI1, N_B2, N_Y_SCALE, N_Y_MEAN = range(7)
# the per-row outputs of update: floats (R, 3) and flags (R, 5)
O_TORQUE, O_WHEEL_ACCEL, O_NIS = range(3)
O_STILL, O_VALID_KF, O_VALID_TORQUE, O_VALID_WHEEL, O_FINITE = range(5)
# the tracker's float fields the load uses
_F_T0, _F_T1 = 0, 1
_F_LENGTH = _tracker.FLOAT_FIELDS.index("length")
_F_SPEED = _tracker.FLOAT_FIELDS.index("speed")
_F_NOISE = _tracker.FLOAT_FIELDS.index("noise_rms")
_I_ENV, _I_CODE = 0, 4  # the tracker's int fields: env, round, revolution, samples, code


def network_arrays(net: Any) -> tuple[np.ndarray, np.ndarray]:
    """The load network (a two-input :class:`~estimators.load_net.LoadNetwork`, or None)
    as the kernel's arrays (:meth:`~estimators.load_net.LoadNetwork.kernel_arrays`); None
    gives empty weights (no load from the revolutions)."""
    if net is None:
        return np.zeros((0, 4)), np.zeros(7)
    return net.kernel_arrays()


@njit
def network_load(length: float, speed: float, weights: np.ndarray, consts: np.ndarray
                 ) -> tuple[float, bool]:
    """The load network's load [N] at (length, speed) and whether the point lies in its
    trained range (outside it the inputs are clipped to the range): one hidden layer of
    sigmoids, as :meth:`~estimators.load_net.LoadNetwork.predict`, summed in order."""
    lo0, lo1, hi0, hi1 = consts[N_LO0], consts[N_LO1], consts[N_HI0], consts[N_HI1]
    inside = lo0 <= length <= hi0 and lo1 <= speed <= hi1
    xl = min(max(length, lo0), hi0)
    xs = min(max(speed, lo1), hi1)
    y = 0.0
    for j in range(weights.shape[0]):
        z = weights[j, 0] * xl + weights[j, 1] * xs + weights[j, 2]
        y += weights[j, 3] * (1.0 / (1.0 + math.exp(-z)))
    y += consts[N_B2]
    return y * consts[N_Y_SCALE] + consts[N_Y_MEAN], inside


@njit
def loads(ints: np.ndarray, floats: np.ndarray, stats: np.ndarray, lost: np.ndarray,
          lc: np.ndarray, load_stale: np.ndarray, tire_noisy: np.ndarray,
          revolutions: np.ndarray, contact_length: np.ndarray,
          load_speed_change: np.ndarray, weights: np.ndarray, consts: np.ndarray,
          a_step: np.ndarray, a_hist: np.ndarray, a_n: np.ndarray, window: np.ndarray,
          window_n: np.ndarray, load: np.ndarray, load_valid: np.ndarray,
          a_ref: np.ndarray, last_rev: np.ndarray) -> None:
    """The revolutions of one tracker push (its ``ints``, ``floats``, ``stats``) into the
    wheels' load: which count (:func:`estimators.load_kernel.use_revolutions`), the
    network's load of each (:func:`network_load`; no network: none) and the load window
    (:func:`estimators.load_kernel.apply_loads`)."""
    m = ints.shape[0]
    if m == 0:
        return
    env = ints[:, _I_ENV].copy()
    use = np.zeros(m, dtype=np.bool_)
    _load.use_revolutions(env, ints[:, _I_CODE].copy(), floats[:, _F_NOISE].copy(),
                          floats[:, _F_LENGTH].copy(), stats, lost, lc, load_stale,
                          tire_noisy, revolutions, contact_length, load_speed_change, use)
    n_use = 0
    for q in range(m):
        if use[q]:
            n_use += 1
    if weights.shape[0] == 0 or n_use == 0:
        return
    env_u = np.empty(n_use, dtype=np.int64)
    new = np.empty(n_use)
    good = np.empty(n_use, dtype=np.bool_)
    t0 = np.empty(n_use)
    t1 = np.empty(n_use)
    u = 0
    for q in range(m):
        if not use[q]:
            continue
        value, inside = network_load(floats[q, _F_LENGTH], floats[q, _F_SPEED], weights,
                                     consts)
        # outside the network's trained range (e.g. the first turn of a spin-up from
        # rest, below the campaign's slowest test) the map is an extrapolation: unused
        env_u[u] = env[q]
        new[u] = value
        good[u] = math.isfinite(value) and value > 0.0 and inside
        t0[u] = floats[q, _F_T0]
        t1[u] = floats[q, _F_T1]
        u += 1
    _load.apply_loads(env_u, new, good, t0, t1, a_step, a_hist, a_n, lc, window, window_n,
                      load, load_valid, a_ref, last_rev)


@njit
def steady_window(i: int, r: int, x: np.ndarray, tq: np.ndarray, acc: np.ndarray,
                  om: np.ndarray, W: np.ndarray, g: np.ndarray, Ys: np.ndarray,
                  gys: np.ndarray, last_torque: np.ndarray) -> tuple[bool, float]:
    """The steady-state filter over row r's window (wheel i): x_k = W_k X + g_k with
    X = [x_0; τ_1..k; a_1..k; ω_1..k] (:meth:`~estimators.kalman_steady.SteadyStateKF.
    window_matrix`), each state summed over X in order. Returns (the state is finite —
    else x is kept —, the window's mean NIS from the innovation rows ``Ys`` (k, nz, C) /
    ``gys`` (k, nz), 0 when they are empty)."""
    k = tq.shape[1]
    c_n = 4 + 3 * k
    X = np.empty(c_n)
    for a in range(4):
        X[a] = x[i, a]
    for j in range(k):
        X[4 + j] = tq[r, j]
        X[4 + k + j] = acc[r, j]
        X[4 + 2 * k + j] = om[r, j]
    new = np.empty(4)
    ok = True
    for a in range(4):
        s = 0.0
        for c in range(c_n):
            s += W[a, c] * X[c]
        new[a] = s + g[a]
        if not math.isfinite(new[a]):
            ok = False
    last_torque[i] = tq[r, k - 1]
    nis = 0.0
    if Ys.shape[0]:
        eps = np.empty(k)
        for j in range(k):
            e2 = 0.0
            for z in range(Ys.shape[1]):
                s = 0.0
                for c in range(c_n):
                    s += Ys[j, z, c] * X[c]
                e = s + gys[j, z]
                e2 += e * e
            eps[j] = e2
        nis = _screen.np_sum(eps) / k
    if ok:
        for a in range(4):
            x[i, a] = new[a]
    return ok, nis


@njit
def update(rows: np.ndarray, t: np.ndarray, circ: np.ndarray, phi: np.ndarray,
           w: np.ndarray, accel: np.ndarray, torque: np.ndarray, accel_raw: np.ndarray,
           torque_raw: np.ndarray, gnss: np.ndarray, det: np.ndarray, out_f: np.ndarray,
           out_b: np.ndarray,
           # the filter and the screening
           x: np.ndarray, load: np.ndarray, w_hist: np.ndarray, phi_prev: np.ndarray,
           sat: np.ndarray, tire_noisy: np.ndarray, accel_bad: np.ndarray, c: np.ndarray,
           pc: np.ndarray, last_torque: np.ndarray, accel_offset: np.ndarray,
           block: np.ndarray, resid: np.ndarray, resid_n: np.ndarray, in_full: np.ndarray,
           clean: np.ndarray, P: np.ndarray, P0: np.ndarray, kf_torque: np.ndarray,
           kf_accel: np.ndarray, v_hist: np.ndarray, v_pos: np.ndarray, F: np.ndarray,
           B: np.ndarray, Q: np.ndarray, H: np.ndarray, r_diag: np.ndarray,
           kf_offset: np.ndarray, W: np.ndarray, g: np.ndarray, Ys: np.ndarray,
           gys: np.ndarray, dt: float, radius: float,
           # the revolutions (track: the patch angle is known)
           track: bool, data: np.ndarray, free: np.ndarray, n_free: np.ndarray,
           table: np.ndarray, n_chunks: np.ndarray, start: np.ndarray, length: np.ndarray,
           rev: np.ndarray, hi: np.ndarray, has_rev: np.ndarray, centre: float,
           capacity: int, max_revolution_time: float, sample_rate_hz: float,
           full_scale: float, cfg: np.ndarray, scratch: np.ndarray,
           # the load
           lost: np.ndarray, lc: np.ndarray, load_stale: np.ndarray,
           revolutions: np.ndarray, contact_length: np.ndarray,
           load_speed_change: np.ndarray, weights: np.ndarray, consts: np.ndarray,
           a_step: np.ndarray, a_hist: np.ndarray, a_n: np.ndarray, window: np.ndarray,
           window_n: np.ndarray, load_valid: np.ndarray, a_ref: np.ndarray,
           last_rev: np.ndarray) -> None:
    """One control step of ``rows`` (samples (R, k), copies the screening sets NaN where
    it distrusts them; ``accel_raw``/``torque_raw`` as measured), in place on the state
    arrays (N, ...). ``det`` (R, faults) must come in cleared but for faults the caller
    found (GNSS); out: ``out_f`` (R, 3) the step's torque, wheel acceleration and NIS,
    ``out_b`` (R, 5) standstill, valid filter, torque, wheel sensors, finite inputs."""
    r_n, k = t.shape
    omega0 = np.empty(r_n)
    for r in range(r_n):
        omega0[r] = x[rows[r], 1]
    detect = pc[_step.P_DETECT] != 0.0
    finite = np.zeros(r_n, dtype=np.bool_)
    sums = np.zeros((r_n, 2))
    if detect:
        _screen.screen(rows, t, circ, phi, w, accel, torque, x, load, w_hist, phi_prev, sat,
                       tire_noisy, accel_bad, c, det, finite, sums)
    else:
        for r in range(r_n):
            ok = True
            for j in range(k):
                if not (math.isfinite(accel[r, j]) and math.isfinite(w[r, j])
                        and math.isfinite(torque[r, j])):
                    ok = False
            finite[r] = ok
    still = np.zeros(r_n, dtype=np.bool_)
    steady = np.zeros(r_n, dtype=np.bool_)
    m_rr = np.empty((r_n, k))
    acc = np.empty((r_n, k))
    tq = np.empty((r_n, k))
    om = np.empty((r_n, k))
    ok_kf = np.ones(r_n, dtype=np.bool_)
    nis = np.zeros(r_n)
    _step.prepare(rows, t, w, accel, torque, accel_raw, torque_raw, gnss, finite, det,
                  sums, x, load, last_torque, accel_offset, block, resid, resid_n,
                  accel_bad, in_full, clean, P, P0, kf_torque, kf_accel, v_hist, v_pos, F,
                  B, Q, H, r_diag, kf_offset, c, pc, still, steady, m_rr, acc, tq, om,
                  ok_kf, nis)
    for r in range(r_n):
        if steady[r]:
            ok_kf[r], nis[r] = steady_window(rows[r], r, x, tq, acc, om, W, g, Ys, gys,
                                             last_torque)
    torque_out = np.empty(r_n)
    wheel_accel = np.empty(r_n)
    valid_kf = np.empty(r_n, dtype=np.bool_)
    valid_torque = np.empty(r_n, dtype=np.bool_)
    valid_wheel = np.empty(r_n, dtype=np.bool_)
    _step.finish(rows, t, torque, finite, still, det, omega0, x, last_torque, detect, dt,
                 ok_kf, torque_out, wheel_accel, valid_kf, valid_torque, valid_wheel)
    if lc[_load.C_GAIN] != 0.0:  # the load transfer: the step's mean a_x, kept
        buf = np.empty(k)
        for r in range(r_n):
            i = rows[r]
            mean, n_ok = _screen.finite_mean(accel[r], buf)
            if n_ok:
                a_step[i] = mean
                slot = a_n[i] % a_hist.shape[1]
                a_hist[i, slot, 0] = t[r, k - 1]
                a_hist[i, slot, 1] = a_step[i]
                a_n[i] += 1
    if track:
        speed = np.empty((r_n, k))
        for r in range(r_n):
            for j in range(k):
                speed[r, j] = radius * w[r, j]
        ints, floats, stats = _tracker.push(rows, t, circ, phi, speed, data, free, n_free,
                                            table, n_chunks, start, length, rev, hi,
                                            has_rev, centre, capacity, max_revolution_time,
                                            sample_rate_hz, full_scale, cfg, scratch)
        loads(ints, floats, stats, lost, lc, load_stale, tire_noisy, revolutions,
              contact_length, load_speed_change, weights, consts, a_step, a_hist, a_n,
              window, window_n, load, load_valid, a_ref, last_rev)
    for r in range(r_n):
        i = rows[r]
        if load_stale[i] and (detect or still[r]):
            det[r, _screen.STALE] = True
        out_f[r, O_TORQUE] = torque_out[r]
        out_f[r, O_WHEEL_ACCEL] = wheel_accel[r]
        out_f[r, O_NIS] = 0.0 if still[r] else nis[r]
        out_b[r, O_STILL] = still[r]
        out_b[r, O_VALID_KF] = valid_kf[r]
        out_b[r, O_VALID_TORQUE] = valid_torque[r]
        out_b[r, O_VALID_WHEEL] = valid_wheel[r]
        out_b[r, O_FINITE] = finite[r]
