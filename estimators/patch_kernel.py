"""The contact-patch estimate of one revolution, written once as a compiled scalar kernel.

:func:`revolution` is the processing of :mod:`estimators.contact_patch` (its module
docstring gives the method: first-harmonic baseline, frozen gravity over the flat patch,
the peaks, their sub-sample times, eq. (1)) as plain scalar code compiled with numba
(:mod:`estimators._jit`). :func:`~estimators.contact_patch.estimate_revolution` calls it
for one revolution, :func:`~estimators.batch.estimate_revolutions` through
:func:`revolutions` for many; the numpy implementation it replaced is the reference the
tests hold it to (``tests/patch_reference.py``).

The settings travel as one float vector (:func:`config_vector`), the result as one float
vector (the fields of :data:`OUT_FIELDS`) and a reason code (an index into
``contact_patch.REASONS``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from estimators._jit import njit

OUT_FIELDS = ("t_entry", "t_exit", "length", "length_unrefined", "speed", "entry_height",
              "exit_height", "noise_rms", "gravity_step", "lobe_width")
"""The float results of :func:`revolution`, in order (``RevolutionEstimate``'s fields)."""

(_T_ENTRY, _T_EXIT, _LENGTH, _RAW, _SPEED, _H_ENTRY, _H_EXIT, _NOISE, _GSTEP,
 _LOBE_W) = range(len(OUT_FIELDS))

# reason codes (contact_patch.REASONS)
_OK, _TOO_FEW, _MISSING, _NON_FINITE, _SLOW, _SATURATED, _NO_PEAKS = 0, 1, 2, 3, 4, 6, 7

REFINEMENT_CODES = {"centroid": 0, "parabolic": 1, "none": 2}

# the positions of the settings in the config vector (config_vector)
(_SIGN, _REFINE, _THRESHOLD, _SEARCH, _BASELINE, _MIN_SNR, _PEAK_RATIO, _GRAVITY_IT,
 _EDGE_HW, _ASYM, _MIN_SPEED, _MAX_GAP, _COVERAGE, _SMOOTHING, _PATCH_LEVEL,
 _PATCH_SPEED) = range(16)

UP = 8
"""Fine-grid points per sample of the Lanczos reconstruction."""
HALF = 3
"""The fine grid spans ±HALF samples around the peak."""
TAPS = 6
"""Lanczos-6: 6 samples either side."""
WIDE = 5
"""A lobe with this many samples above the threshold is refined on its own samples."""
RAW_HALF = 64
"""Raw lobes are looked for within ±this many samples."""
NTAP = HALF + TAPS


def lanczos_kernel() -> tuple[np.ndarray, np.ndarray]:
    """The fine grid (2·HALF·UP + 1,) [samples] and the Lanczos-6 interpolation matrix
    from the 2·NTAP + 1 samples around a peak to it."""
    fine = np.arange(-HALF * UP, HALF * UP + 1) / UP
    taps = np.arange(-NTAP, NTAP + 1)
    d = fine[:, None] - taps[None, :]
    k = np.sinc(d) * np.sinc(d / TAPS) * (np.abs(d) < TAPS)
    return fine, np.ascontiguousarray(k)


FINE, KERNEL = lanczos_kernel()
_SU = np.linspace(0.0, 1.0, 65)
_SS = _SU ** 3 * (10.0 + _SU * (6.0 * _SU - 15.0))  # quintic smootherstep, tabulated


def config_vector(cfg: Any) -> np.ndarray:
    """The settings of a ``PatchConfig`` as the kernel's float vector."""
    return np.array([cfg.entry_sign, REFINEMENT_CODES[cfg.refinement], cfg.threshold,
                     cfg.search_angle, cfg.baseline_angle, cfg.min_snr, cfg.max_peak_ratio,
                     cfg.gravity_iterations, cfg.edge_half_width, cfg.max_asymmetry,
                     cfg.min_speed, cfg.max_gap, cfg.min_coverage, cfg.smoothing,
                     float(cfg.patch_level), float(cfg.patch_speed)], dtype=float)


# --- small pieces ------------------------------------------------------------------------

@njit
def _search(a: np.ndarray, key: float) -> int:
    """numpy's ``searchsorted(a, key)`` (side "left"), the same bisection."""
    lo, hi = 0, a.shape[0]
    while lo < hi:
        mid = lo + ((hi - lo) >> 1)
        if a[mid] < key:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit
def _argmax(y: np.ndarray, lo: int, hi: int) -> int:
    """Index of the first largest of y[lo:hi]."""
    best = lo
    for i in range(lo + 1, hi):
        if y[i] > y[best]:
            best = i
    return best


@njit
def _argmin(y: np.ndarray, lo: int, hi: int) -> int:
    """Index of the first smallest of y[lo:hi]."""
    best = lo
    for i in range(lo + 1, hi):
        if y[i] < y[best]:
            best = i
    return best


@njit
def _moving_average(y: np.ndarray, width: int) -> np.ndarray:
    """``np.convolve(y, ones(width)/width, mode="same")`` for an odd width <= len(y)."""
    n = y.shape[0]
    h = (width - 1) // 2
    b = 1.0 / width
    out = np.empty(n)
    for i in range(n):
        acc = 0.0
        for j in range(max(i - h, 0), min(i + h + 1, n)):
            acc += y[j] * b
        out[i] = acc
    return out


@njit
def _peaks(r: np.ndarray, jc: int, sgn: int) -> tuple[int, int, float, float]:
    """Entry and exit peak indices and their heights (of the expected signs)."""
    m = r.shape[0]
    if sgn != 0:
        i1 = 0
        for i in range(1, jc):
            if r[i] * sgn > r[i1] * sgn:
                i1 = i
        i2 = jc
        for i in range(jc + 1, m):
            if r[i] * sgn < r[i2] * sgn:
                i2 = i
        return i1, i2, r[i1] * sgn, -(r[i2] * sgn)
    i_hi, i_lo = _argmax(r, 0, m), _argmin(r, 0, m)
    if i_lo < i_hi:
        i1, i2 = i_lo, i_hi
    else:
        i1, i2 = i_hi, i_lo
    if r[i1] * r[i2] >= 0.0:
        return i1, i2, 0.0, 0.0
    return i1, i2, abs(r[i1]), abs(r[i2])


@njit
def _inner_level(r: np.ndarray, i1: int, i2: int) -> float:
    """Median of the residual between the two lobes (the middle half of the samples
    strictly between the peaks; 0 with fewer than three there)."""
    m = i2 - i1 - 1
    if m < 3:
        return 0.0
    k = m // 4
    return float(np.median(r[i1 + 1 + k:i2 - k]))


@njit
def _step_edges(x: np.ndarray, full: np.ndarray, frozen: float, jc: int
                ) -> tuple[float, float]:
    """Indices where the signal leaves the first harmonic for the frozen value and where
    it returns (the least-squares change points each side of the centre)."""
    m = x.shape[0]
    ci = np.zeros(m + 1)
    co = np.zeros(m + 1)
    for i in range(m):
        ci[i + 1] = ci[i] + (x[i] - frozen) ** 2
        co[i + 1] = co[i] + (x[i] - full[i]) ** 2
    best_l, arg_l = np.inf, 0
    for j in range(jc + 1):
        e = co[j] + (ci[jc] - ci[j])
        if e < best_l:
            best_l, arg_l = e, j
    best_r, arg_r = np.inf, 0
    for j in range(jc, m + 1):
        e = (ci[j] - ci[jc]) + (co[m] - co[j])
        if e < best_r:
            best_r, arg_r = e, j - jc
    return float(arg_l), float(jc + arg_r)


@njit
def _window(ps: np.ndarray, a: float, b: float, half_width: float) -> np.ndarray:
    """1 on the patch [a, b], 0 off it, quintic smootherstep edges of the half-width."""
    eps = half_width if half_width > 0.0 else max(0.15 * (b - a), 1e-3)
    k = 0.5 / eps
    return np.interp((ps - (a - eps)) * k, _SU, _SS) * np.interp(((b + eps) - ps) * k, _SU,
                                                                 _SS)


@njit
def _at(a: np.ndarray, p: float) -> float:
    """Linear interpolation of a at the fractional index p (clamped to the ends)."""
    k = min(max(int(math.floor(p)), 0), a.shape[0] - 2)
    return a[k] + (p - k) * (a[k + 1] - a[k])


@njit
def _extent(y: np.ndarray, lo_b: int, hi_b: int, c: int, thr: float) -> tuple[int, int]:
    """Bounds [lo, hi] of the run of y[lo_b:hi_b] above ``thr`` that contains index c."""
    lo = c
    while lo > lo_b and y[lo - 1] > thr:
        lo -= 1
    hi = c
    while hi < hi_b - 1 and y[hi + 1] > thr:
        hi += 1
    return lo, hi


@njit
def _centroid(y: np.ndarray, i: int, threshold: float) -> tuple[float, float]:
    """Sub-sample position of the peak of the positive lobe of ``y`` at index i, and the
    lobe's RMS width (both in samples): the lobe's own samples when it is wide, else its
    Lanczos reconstruction on the fine grid."""
    n = y.shape[0]
    peak = y[i]
    if not peak > 0.0:
        return float(i), 0.0
    thr = threshold * peak
    count = 0
    for j in range(max(i - 3, 0), min(i + 4, n)):
        if y[j] > thr:
            count += 1
    if count >= WIDE:
        lo, hi = _extent(y, max(i - RAW_HALF, 0), min(i + RAW_HALF + 1, n), i, thr)
        total, s1, s2 = 0.0, 0.0, 0.0
        for j in range(lo, hi + 1):
            w = y[j] - thr
            pos = float(j - lo)
            total += w
            s1 += w * pos
            s2 += w * (pos * pos)
        c = s1 / total
        var = s2 / total - c * c
        return lo + c, math.sqrt(max(var, 0.0))
    seg = np.zeros(2 * NTAP + 1)
    for j in range(max(i - NTAP, 0), min(i + NTAP + 1, n)):
        seg[j - (i - NTAP)] = y[j]
    nf = KERNEL.shape[0]
    f = np.empty(nf)
    for p in range(nf):
        acc = 0.0
        for q in range(2 * NTAP + 1):
            acc += KERNEL[p, q] * seg[q]
        f[p] = acc
    jm = _argmax(f, 0, nf)
    thr = threshold * f[jm]
    a, b = _extent(f, 0, nf, jm, thr)
    total, s1, s2 = 0.0, 0.0, 0.0
    for j in range(a, b + 1):
        w = f[j] - thr
        total += w
        s1 += w * FINE[j]
        s2 += w * (FINE[j] * FINE[j])
    if not total > 0.0:
        return float(i), 0.0
    c = s1 / total
    var = s2 / total - c * c
    return i + c, math.sqrt(max(var, 0.0))


@njit
def _parabolic(y: np.ndarray, i: int) -> float:
    """Vertex of the parabola through the peak sample and its two neighbours."""
    if i <= 0 or i >= y.shape[0] - 1:
        return float(i)
    y0, y1, y2 = y[i - 1], y[i], y[i + 1]
    d = y0 - 2.0 * y1 + y2
    if d >= 0.0:
        return float(i)
    return i + min(max(0.5 * (y0 - y2) / d, -0.5), 0.5)


# --- one revolution ------------------------------------------------------------------------

@njit
def revolution(t: np.ndarray, x: np.ndarray, psi: np.ndarray, speed: np.ndarray,
               sample_rate_hz: float, full_scale: float, cfg: np.ndarray,
               out: np.ndarray) -> int:
    """The length parameter of one revolution's samples (contact_patch.estimate_revolution).

    Args:
        t, x, psi, speed: the samples' times [s], circumferential acceleration [m/s^2],
            encoder angle minus the contact centre's [rad] and speed [m/s], each (n,).
        sample_rate_hz: nominal sample rate [Hz].
        full_scale: the sensor's saturation level [m/s^2]; NaN if not known.
        cfg: the settings (:func:`config_vector`).
        out: the results (:data:`OUT_FIELDS`), written in place; all 0 but the speed and
            the noise where the revolution is not valid.

    Returns the reason code (0: valid).
    """
    for k in range(out.shape[0]):
        out[k] = 0.0
    n = t.shape[0]
    if n < 16:
        return _TOO_FEW
    sx, sv, sp = 0.0, 0.0, 0.0
    for i in range(n):
        sx += x[i]
        sv += speed[i]
        sp += psi[i]
    if not math.isfinite(sx + sv + sp):
        return _NON_FINITE
    period = 1.0 / sample_rate_hz
    if t[n - 1] - t[0] > (n - 2.0 + cfg[_MAX_GAP]) * period or (
            psi[n - 1] - psi[0] < cfg[_COVERAGE] * (2.0 * math.pi) * (n - 1) / n):
        return _MISSING
    v_bar = sv / n
    if v_bar < cfg[_MIN_SPEED]:
        out[_SPEED] = max(v_bar, 0.0)
        return _SLOW
    # first harmonic c0 + c1 sin ψ + c2 cos ψ (gravity), fitted away from the patch
    g00 = g01 = g02 = g11 = g12 = g22 = 0.0
    b0 = b1 = b2 = 0.0
    xx = 0.0
    for i in range(n):
        if abs(psi[i]) > cfg[_BASELINE]:
            s, c, xi = math.sin(psi[i]), math.cos(psi[i]), x[i]
            g00 += 1.0
            g01 += s
            g02 += c
            g11 += s * s
            g12 += s * c
            g22 += c * c
            b0 += xi
            b1 += s * xi
            b2 += c * xi
            xx += xi * xi
    # Cramer's rule on the symmetric 3×3 normal equations
    c00 = g11 * g22 - g12 * g12
    c01 = g02 * g12 - g01 * g22
    c02 = g01 * g12 - g02 * g11
    det = g00 * c00 + g01 * c01 + g02 * c02
    if not abs(det) > 1e-12 * (abs(g00) * abs(g11) * abs(g22) + 1e-300):
        return _TOO_FEW
    c11 = g00 * g22 - g02 * g02
    c12 = g01 * g02 - g00 * g12
    c22 = g00 * g11 - g01 * g01
    k0 = (c00 * b0 + c01 * b1 + c02 * b2) / det
    k1 = (c01 * b0 + c11 * b1 + c12 * b2) / det
    k2 = (c02 * b0 + c12 * b1 + c22 * b2) / det
    rss = xx - (k0 * b0 + k1 * b1 + k2 * b2)
    noise = math.sqrt(max(rss, 0.0) / max(g00 - 3.0, 1.0))
    # work near the patch only (ψ is monotonic: a contiguous slice)
    js = _search(psi, -cfg[_SEARCH])
    je = _search(psi, cfg[_SEARCH])
    jc = _search(psi, 0.0) - js
    out[_NOISE] = noise
    out[_SPEED] = v_bar
    if je - js < 8 or not 0 < jc < je - js:
        return _TOO_FEW
    m = je - js
    ps = psi[js:je]
    full = np.empty(m)
    for i in range(m):
        full[i] = k0 + k1 * math.sin(ps[i]) + k2 * math.cos(ps[i])
    frozen = k0 + k2
    step = full - frozen  # gravity that freezes where the sensor stops turning
    # odd, and no longer than the slice
    width = min(int(cfg[_SMOOTHING] * n) | 1, (m - 1) | 1)
    smooth = width >= 3
    r0 = x[js:je] - full
    if smooth:
        r0 = _moving_average(r0, width)
        noise /= math.sqrt(width)
        out[_NOISE] = noise
    sgn = int(cfg[_SIGN])
    i1, i2, h1, h2 = _peaks(r0, jc, sgn)
    u1, u2 = i1, i2  # the peak samples before the in-patch level is removed (unrefined)
    r = r0
    gstep = abs(k1) * math.sin(min(0.5 * abs(ps[i2] - ps[i1]), 1.5))
    threshold = cfg[_THRESHOLD]
    centroid = int(cfg[_REFINE]) == 0
    found = False
    p1 = w1 = p2 = w2 = 0.0
    passes = int(cfg[_GRAVITY_IT])
    if passes and sgn != 0:
        # gravity frozen over the flat patch: remove it with a window over the patch,
        # its edges from the peaks (or, where gravity dominates, from where the signal
        # leaves the harmonic), and iterate
        if min(h1, h2) < gstep:
            ia, ib = _step_edges(x[js:je], full, frozen, jc)
            ea, eb = _at(ps, ia), _at(ps, ib)
            passes += 1
        else:
            ea, eb = ps[i1], ps[i2]
        level = 0.0  # the in-patch level beyond the frozen gravity (patch_level)
        for _ in range(passes):
            win = _window(ps, ea, eb, cfg[_EDGE_HW])
            corr = win * (step - level)
            if smooth:
                corr = _moving_average(corr, width)
                win = _moving_average(win, width)
            r = r0 + corr
            i1, i2, h1, h2 = _peaks(r, jc, sgn)
            u1, u2 = i1, i2
            if cfg[_PATCH_LEVEL] != 0.0:
                d = _inner_level(r, i1, i2)
                if d != 0.0:
                    level += d
                    r = r - d * win
                    i1, i2, h1, h2 = _peaks(r, jc, sgn)
            p1, w1 = _centroid(r * sgn, i1, threshold)
            p2, w2 = _centroid(r * -sgn, i2, threshold)
            found = True
            ea, eb = _at(ps, p1), _at(ps, p2)
    # a clipped peak is reported as clipped, before its (clipped) height is judged
    if not math.isnan(full_scale):
        lim = full_scale * (1.0 - 1e-6)
        for i in (i1 + js, i2 + js):
            for j in range(max(i - 3, 0), min(i + 4, n)):
                if abs(x[j]) >= lim:
                    return _SATURATED
    floor = max(cfg[_MIN_SNR] * noise, 1e-12)
    smaller, larger = min(h1, h2), max(h1, h2)
    e1, e2 = ps[i1], ps[i2]
    if (smaller <= floor or larger > cfg[_PEAK_RATIO] * smaller or not e1 < 0.0 < e2
            or abs(e1 + e2) > cfg[_ASYM] * (e2 - e1)):
        return _NO_PEAKS
    lobe_w = 0.0
    if centroid:
        if not found:
            y1 = r if r[i1] > 0.0 else -r
            p1, w1 = _centroid(y1, i1, threshold)
            p2, w2 = _centroid(-y1, i2, threshold)
        # RMS lobe width in time, the moving average's own width removed
        var = 0.5 * (w1 * w1 + w2 * w2) - ((width * width - 1) / 12.0 if smooth else 0.0)
        lobe_w = math.sqrt(max(var, 0.0)) * period
    elif int(cfg[_REFINE]) == 1:
        y1 = r if r[i1] > 0.0 else -r
        p1, p2 = _parabolic(y1, i1), _parabolic(-y1, i2)
    else:
        p1, p2 = float(i1), float(i2)
    ts = t[js:je]
    te = _at(ts, p1)
    tx = _at(ts, p2)
    if cfg[_PATCH_SPEED] != 0.0:  # the speed while the sensor crosses the patch
        acc = 0.0
        for j in range(js + i1, js + i2 + 1):
            acc += speed[j]
        v_bar = acc / (i2 - i1 + 1)
        out[_SPEED] = v_bar
    length = (tx - te) * v_bar
    raw = (ts[u2] - ts[u1]) * v_bar
    if not (length > 0.0 and math.isfinite(length)):
        return _NO_PEAKS
    out[_T_ENTRY] = te
    out[_T_EXIT] = tx
    out[_LENGTH] = length
    out[_RAW] = raw
    out[_H_ENTRY] = r[i1]
    out[_H_EXIT] = r[i2]
    out[_GSTEP] = gstep
    out[_LOBE_W] = lobe_w
    return _OK


@njit
def revolutions(t: np.ndarray, x: np.ndarray, psi: np.ndarray, speed: np.ndarray,
                n: np.ndarray, sample_rate_hz: float, full_scale: float, cfg: np.ndarray,
                out: np.ndarray, code: np.ndarray) -> None:
    """:func:`revolution` of every window of (R, L) sample arrays, row r's window in
    columns [0, n[r]): results into ``out[r]`` (R, len(OUT_FIELDS)) and ``code[r]``."""
    for r in range(t.shape[0]):
        k = n[r]
        code[r] = revolution(t[r, :k], x[r, :k], psi[r, :k], speed[r, :k], sample_rate_hz,
                             full_scale, cfg, out[r])
