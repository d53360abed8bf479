"""The sensor-fault screening of the estimator pipeline, written once as compiled kernels.

:func:`screen` decides which of a control step's samples are to be believed and sets
the others missing (NaN), or, for missing torque samples, fills them from the wheel's
balance; :func:`monitor` tests the chassis a_x against that balance (bias steps, a
clipping sensor). Both are plain scalar per-wheel code compiled by numba
(:mod:`estimators._jit`) over some rows of per-wheel state arrays:
:class:`~estimators.pipeline.EstimatorPipeline` runs them for its one wheel,
:class:`~estimators.batch.BatchEstimatorPipeline` for N. The faults they name and why
are in :mod:`estimators.pipeline`'s docstring; the plain Python screening they replaced
is the reference the tests hold them to (``tests/pipeline_reference.py``).

The sums are taken as numpy takes them (:func:`np_sum`), so the kernels give the
reference's very numbers.
"""

from __future__ import annotations

import math

import numpy as np

from estimators._jit import njit

FAULTS = ("encoder_missing", "encoder_stuck", "encoder_glitch", "tire_accel_missing",
          "tire_accel_saturated", "accel_missing", "torque_missing", "gnss_outage",
          "accel_inconsistent", "load_stale")
"""The faults the pipeline names, in the order it names them (a row of ``det``)."""
(ENC_MISSING, STUCK, GLITCH, TIRE_MISSING, SATURATED, ACCEL_MISSING, TORQUE_MISSING,
 GNSS_OUTAGE, ACCEL_BAD, STALE) = range(len(FAULTS))

SAT_MIN = 20.0
"""In-tire peaks below this [m/s^2] are not tested for clipping."""
SAT_REPEATS = 6
"""A step maximum of the in-tire signal met exactly this often (no larger one between,
each within 0.5 s of the last) is a clipped sensor: noise makes real peaks differ."""
BLOCK = 10
"""Samples in one block of the a_x consistency residual (at least)."""
GROSS = 10.0
"""An a_x residual of one block beyond this many thresholds trips at once (≈3 m/s² for
the car; the model error of the single-wheel world stays below 1.1 m/s², lock-ups
included)."""
ROLLING_SPEED = 0.1
"""[m/s]: below this rolling speed R·|ω| the rolling-resistance moment fades linearly to 0
(the wheel model's ``tire_env.physics.wheel.ROLLING_SPEED``)."""

# the constants vector of screen and monitor (constants())
(C_DT, C_RES, C_GLITCH, C_INERTIA, C_RADIUS, C_MASS, C_ACCEL_INPUT, C_FR,
 C_THRESHOLD) = range(9)


def constants(dt: float, encoder_resolution: float, omega_glitch: float, inertia: float,
              radius: float, mass: float, accel_input: bool, rolling_resistance: float,
              bias_threshold: float) -> np.ndarray:
    """The kernels' constants as one float vector."""
    return np.array([dt, encoder_resolution, omega_glitch, inertia, radius, mass,
                     1.0 if accel_input else 0.0, rolling_resistance, bias_threshold])


@njit
def np_sum(a: np.ndarray) -> float:
    """``np.add.reduce`` of a contiguous float64 vector, summed in numpy's order: pairwise,
    eight accumulators per block of up to 128 values, halves above."""
    return _pairwise(a, 0, a.shape[0])


@njit
def _block(a: np.ndarray, lo: int, n: int) -> float:
    """numpy's pairwise sum of a[lo:lo + n] for n <= 128 (one leaf of the tree)."""
    if n < 8:
        res = 0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    top = n - n % 8
    while i < top:
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit
def _pairwise(a: np.ndarray, lo: int, n: int) -> float:
    """numpy's pairwise sum of a[lo:lo + n]: above 128 values the halves (the first a
    multiple of 8) summed apart and added, evaluated here without recursion."""
    if n <= 128:
        return _block(a, lo, n)
    # post-order walk of the split tree: (lo, n, visited) frames and a stack of sums
    f_lo = np.empty(128, dtype=np.int64)
    f_n = np.empty(128, dtype=np.int64)
    f_done = np.zeros(128, dtype=np.bool_)
    sums = np.empty(128)
    top, n_sums = 0, 0
    f_lo[0], f_n[0], f_done[0] = lo, n, False
    top = 1
    while top:
        top -= 1
        lo_, n_, done = f_lo[top], f_n[top], f_done[top]
        if n_ <= 128:
            sums[n_sums] = _block(a, lo_, n_)
            n_sums += 1
        elif done:  # both halves summed: combine them (left + right)
            n_sums -= 1
            sums[n_sums - 1] = sums[n_sums - 1] + sums[n_sums]
        else:
            n2 = n_ // 2
            n2 -= n2 % 8
            f_lo[top], f_n[top], f_done[top] = lo_, n_, True
            f_lo[top + 1], f_n[top + 1], f_done[top + 1] = lo_ + n2, n_ - n2, False
            f_lo[top + 2], f_n[top + 2], f_done[top + 2] = lo_, n2, False
            top += 3
    return sums[0]


@njit
def finite_mean(a: np.ndarray, buf: np.ndarray) -> tuple[float, int]:
    """(np.mean of the finite values of ``a`` — NaN when none —, their count); ``buf`` is
    scratch as long as ``a``."""
    m = 0
    for j in range(a.shape[0]):
        if math.isfinite(a[j]):
            buf[m] = a[j]
            m += 1
    if m == 0:
        return math.nan, 0
    return np_sum(buf[:m]) / m, m


@njit
def _finite_mean_times_n(a: np.ndarray, buf: np.ndarray) -> tuple[float, int]:
    """(np.mean of the finite values of ``a`` · len(a), their count)."""
    mean, m = finite_mean(a, buf)
    return mean * a.shape[0], m


@njit(inline=True)
def rolling_moment(w: float, omega_est: float, load: float, c: np.ndarray) -> float:
    """M_rr = f_r·F̂z·R·clip(R·ω/ROLLING_SPEED, −1, 1) at one speed sample [N m] (a
    missing ω is the estimate's)."""
    if c[C_FR] == 0.0:
        return 0.0
    if math.isnan(w):
        w = omega_est
    rolling = min(max(c[C_RADIUS] * w / ROLLING_SPEED, -1.0), 1.0)
    return c[C_FR] * load * c[C_RADIUS] * rolling


@njit
def screen(rows: np.ndarray, t: np.ndarray, circ: np.ndarray, phi: np.ndarray,
           w: np.ndarray, accel: np.ndarray, torque: np.ndarray, x: np.ndarray,
           load: np.ndarray, w_hist: np.ndarray, phi_prev: np.ndarray, sat: np.ndarray,
           tire_noisy: np.ndarray, accel_bad: np.ndarray, c: np.ndarray, det: np.ndarray,
           finite_in: np.ndarray, sums: np.ndarray) -> None:
    """Screen one control step's samples (R, k) of ``rows``, in place.

    Per wheel: the encoder (missing samples; stuck — the angle frozen while the speed says
    it turns; glitches — a second difference of ω beyond ``omega_glitch``), the in-tire
    signal (missing samples; clipped — a step maximum met :data:`SAT_REPEATS` times), the
    chassis a_x and the torque (missing samples; the missing torque filled with
    τ = J·ω̇ + R·m·a_x + M_rr, or R·F̂x for the vehicle form). Distrusted samples of
    ``phi``, ``w``, ``circ`` and all of ``accel`` while the a_x monitor distrusts it are
    set NaN. Writes ``det[r]`` (the :data:`FAULTS` found), ``finite_in[r]`` (a_x, ω and τ
    all finite after it) and ``sums[r]`` (the raw a_x and τ summed in sample order, for
    :func:`monitor`); updates the rows' screening state (ω history, last angle, the
    in-tire record peak).
    """
    r_n, k = t.shape
    dt = c[C_DT]
    res = c[C_RES]
    bad_w = np.zeros(k, dtype=np.bool_)
    bad_phi = np.zeros(k, dtype=np.bool_)
    frozen = np.zeros(k, dtype=np.bool_)
    for r in range(r_n):
        i = rows[r]
        for j in range(k):
            bad_w[j] = False
            bad_phi[j] = False
        # second differences of ω, and the angle the speeds say the wheel turned
        a0 = w_hist[i, 0]
        b0 = w_hist[i, 1]
        a, b = a0, b0
        d2max, wsum = 0.0, 0.0
        for j in range(k):
            xj = w[r, j]
            d = abs(xj - 2.0 * b + a)
            if d > d2max or d != d:  # NaN counts as a jump
                d2max = d if d == d else math.inf
            wsum += xj
            a, b = b, xj
        w_hist[i, 0] = a
        w_hist[i, 1] = b
        pp = phi_prev[i]
        last = phi[r, k - 1]
        phi_prev[i] = last
        if not math.isfinite(wsum) or not math.isfinite(last):
            for j in range(k):
                if not (math.isfinite(w[r, j]) and math.isfinite(phi[r, j])):
                    det[r, ENC_MISSING] = True
                    break
        replaced = False
        # stuck: the angle did not advance while the speed says it must
        advance = last - pp
        if not (abs(advance - wsum * dt) <= max(2.0 * res, 0.05 * abs(wsum) * dt)):
            prev = pp
            any_stuck = False
            for j in range(k):
                frozen[j] = phi[r, j] - prev == 0.0
                prev = phi[r, j]
                if frozen[j] and abs(w[r, j]) * dt > 3.0 * res:
                    any_stuck = True
            if any_stuck:
                det[r, STUCK] = True
                replaced = True
                for j in range(k):
                    if frozen[j] and (abs(w[r, j]) * dt > 3.0 * res or w[r, j] != 0.0):
                        bad_w[j] = True
                        bad_phi[j] = True
        if d2max > c[C_GLITCH]:
            p2, p1 = a0, b0
            for j in range(k):
                d = abs(w[r, j] - 2.0 * p1 + p2)
                if d > c[C_GLITCH]:  # NaN compares False
                    det[r, GLITCH] = True
                    replaced = True
                    bad_w[j] = True
                p2, p1 = p1, w[r, j]
        # a clipped in-tire sensor: its lobes all peak at exactly the same value
        csum = 0.0
        for j in range(k):
            csum += circ[r, j]
        c_ok = math.isfinite(csum)
        any_c = False
        if not c_ok:
            for j in range(k):
                if not math.isfinite(circ[r, j]):
                    det[r, TIRE_MISSING] = True
                if math.isfinite(circ[r, j]):
                    any_c = True
        cmax = 0.0
        if tire_noisy[i] and x[i, 0] > 1.0 and (c_ok or any_c):
            for j in range(k):
                v = abs(circ[r, j])
                if v > cmax:  # (NaN skipped)
                    cmax = v
        if cmax >= SAT_MIN:
            t_end = t[r, k - 1]
            if cmax > sat[i, 0] or t_end - sat[i, 2] > 0.5:
                sat[i, 0] = cmax  # a new record (or the old one has aged)
                sat[i, 1] = 1.0
                sat[i, 2] = t_end
            elif cmax == sat[i, 0]:
                sat[i, 1] += 1.0
                sat[i, 2] = t_end
                if sat[i, 1] >= SAT_REPEATS:
                    det[r, SATURATED] = True
                    replaced = True
                    for j in range(k):
                        if abs(circ[r, j]) == cmax:
                            circ[r, j] = math.nan
        # the raw sums: NaN (or an absurd value) anywhere shows; the monitor uses them
        sa, st = 0.0, 0.0
        for j in range(k):
            sa += accel[r, j]
            st += torque[r, j]
        sums[r, 0] = sa
        sums[r, 1] = st
        a_ok, t_ok = math.isfinite(sa), math.isfinite(st)
        if not a_ok:
            for j in range(k):
                if not math.isfinite(accel[r, j]):
                    det[r, ACCEL_MISSING] = True
                    break
        if not t_ok:
            miss = False
            for j in range(k):
                if not math.isfinite(torque[r, j]):
                    miss = True
                    break
            if miss:
                det[r, TORQUE_MISSING] = True
                replaced = True
                if not accel_bad[i]:
                    _virtual_torque(r, i, w, accel, torque, x, load, bad_w, b0, c)
        if accel_bad[i]:
            replaced = True
        for j in range(k):
            if bad_w[j]:
                w[r, j] = math.nan
            if bad_phi[j]:
                phi[r, j] = math.nan
            if accel_bad[i]:
                accel[r, j] = math.nan
        if not replaced:
            finite_in[r] = a_ok and t_ok and math.isfinite(wsum)
        else:
            ok = True
            for j in range(k):
                if not (math.isfinite(accel[r, j]) and math.isfinite(w[r, j])
                        and math.isfinite(torque[r, j])):
                    ok = False
                    break
            finite_in[r] = ok


@njit
def _virtual_torque(r: int, i: int, w: np.ndarray, accel: np.ndarray, torque: np.ndarray,
                    x: np.ndarray, load: np.ndarray, bad_w: np.ndarray, w_before: float,
                    c: np.ndarray) -> None:
    """Missing torque samples from the wheel's balance, τ = J·ω̇ + R·m·a_x + M_rr: without
    it the filter would hold the last torque, and the ω row, fed a wrong input, would drag
    F̂x (and so v̂) away while the torque is out. M_rr is taken at the raw speed samples."""
    prev = w_before
    for j in range(w.shape[1]):
        wj = math.nan if bad_w[j] else w[r, j]
        dw = (wj - prev) / c[C_DT]
        prev = wj
        if math.isfinite(torque[r, j]):
            continue
        m_rr = rolling_moment(w[r, j], x[i, 1], load[i], c)
        if c[C_ACCEL_INPUT] != 0.0:  # a_x is the vehicle's: the wheel's force is F̂x
            virt = c[C_INERTIA] * dw + c[C_RADIUS] * x[i, 2] + m_rr
        else:
            virt = c[C_INERTIA] * dw + c[C_RADIUS] * (c[C_MASS] * accel[r, j]) + m_rr
        if math.isfinite(virt):
            torque[r, j] = virt


@njit
def monitor(rows: np.ndarray, t: np.ndarray, w: np.ndarray, accel_raw: np.ndarray,
            torque_raw: np.ndarray, m_rr: np.ndarray, sums: np.ndarray, block: np.ndarray,
            resid: np.ndarray, resid_n: np.ndarray, accel_bad: np.ndarray,
            c: np.ndarray) -> None:
    """The a_x consistency monitor of one control step of ``rows`` (wheels that move).

    The residual a_x − (τ − J·ω̇ − M_rr)/(R·m) over blocks of at least :data:`BLOCK`
    samples goes into each wheel's window of the last ``resid.shape[1]`` blocks; a_x is
    distrusted (``accel_bad``) when one block is beyond :data:`GROSS` thresholds, the
    median of the last three beyond three, or the window's median beyond one, and
    trusted again when both medians fall below half of it. ``w`` is the screened speed,
    ``accel_raw``/``torque_raw`` the samples as measured, ``sums`` their sums from
    :func:`screen`, ``m_rr`` the rolling-resistance moment per sample.
    """
    r_n, n = t.shape
    thr = c[C_THRESHOLD]
    width = resid.shape[1]
    buf = np.empty(n)
    window = np.empty(width)
    for r in range(r_n):
        i = rows[r]
        w_end = w[r, n - 1]
        t_end = t[r, n - 1]
        a_sum, tau_sum = sums[r, 0], sums[r, 1]
        if not (math.isfinite(a_sum) and math.isfinite(tau_sum)):
            a_sum, fa = _finite_mean_times_n(accel_raw[r], buf)
            tau_sum, ft = _finite_mean_times_n(torque_raw[r], buf)
            if fa < 0.5 * n or ft < 0.5 * n:
                block[i, 3] = 0.0  # too little to judge: start again
                block[i, 4] = math.nan
                continue
        fr_sum = 0.0
        for j in range(n):
            fr_sum += m_rr[r, j]
        if not math.isfinite(w_end):
            block[i, 3] = 0.0
            block[i, 4] = math.nan
            continue
        if block[i, 3] == 0.0:
            if not math.isfinite(block[i, 4]):  # a block starts at a good speed sample
                block[i, 4] = t_end
                block[i, 5] = w_end
                continue
            block[i, 0] = 0.0
            block[i, 1] = 0.0
            block[i, 2] = 0.0
        block[i, 0] += a_sum
        block[i, 1] += tau_sum
        block[i, 2] += fr_sum
        block[i, 3] += n
        if block[i, 3] < BLOCK:
            continue
        m = block[i, 3]
        span = t_end - block[i, 4]
        a_w = ((block[i, 1] / m - block[i, 2] / m
                - c[C_INERTIA] * (w_end - block[i, 5]) / span) / c[C_RADIUS]) / c[C_MASS]
        newest = block[i, 0] / m - a_w
        resid[i, resid_n[i] % width] = newest
        resid_n[i] += 1
        block[i, 3] = 0.0
        block[i, 4] = t_end
        block[i, 5] = w_end
        count = min(resid_n[i], width)
        bad = accel_bad[i]
        if not bad and count == width:
            quiet = True
            for q in range(width):
                if not abs(resid[i, q]) <= thr:
                    quiet = False
                    break
            if quiet:  # all within the threshold: nothing to test
                continue
        if count >= 3:
            p = resid_n[i] - 1
            r1 = resid[i, p % width]
            r2 = resid[i, (p - 1) % width]
            r3 = resid[i, (p - 2) % width]
            last3 = max(min(r1, r2), min(max(r1, r2), r3))  # the median of three
        else:
            last3 = newest
        level = math.nan
        if count == width:
            for q in range(width):
                window[q] = resid[i, q]
            window.sort()
            level = window[width // 2]
        if not bad:
            # gross: one block beyond GROSS thresholds, or the median of three beyond
            # three (clipping in hard braking); else the median of the window
            accel_bad[i] = (abs(newest) > GROSS * thr
                            or (count >= 3 and abs(last3) > max(1.0, 3.0 * thr))
                            or abs(level) > thr)
        elif abs(level) < 0.5 * thr and abs(last3) < 0.5 * thr:
            accel_bad[i] = False  # consistent again
