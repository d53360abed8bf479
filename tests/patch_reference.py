"""The numpy reference of the contact-patch kernel (estimators/patch_kernel.py): the
processing of one revolution as the package wrote it before the kernel, with numpy array
operations (the method in the module docstring of estimators/contact_patch.py). Tests
hold the kernel to it to round-off (tests/test_contact_patch.py, tests/test_vector.py);
nothing in the package imports it.
"""

from __future__ import annotations

import math

import numpy as np

from estimators.contact_patch import (
    MISSING,
    NO_PEAKS,
    NON_FINITE,
    SATURATED,
    SLOW,
    TOO_FEW,
    TWO_PI,
    PatchConfig,
    RevolutionEstimate,
    _invalid,
)

_DEFAULT = PatchConfig()

# --- sub-sample refinement -----------------------------------------------------------

_UP = 8  # fine-grid points per sample
_HALF = 3  # fine grid spans ±_HALF samples around the peak
_TAPS = 6  # Lanczos-6: 6 samples either side
_WIDE = 5  # a lobe with this many samples above the threshold is refined on its samples
_RAW_HALF = 64  # raw lobes are looked for within ±this many samples


def _lanczos_kernel() -> tuple[np.ndarray, np.ndarray]:
    fine = np.arange(-_HALF * _UP, _HALF * _UP + 1) / _UP
    taps = np.arange(-(_HALF + _TAPS), _HALF + _TAPS + 1)
    d = fine[:, None] - taps[None, :]
    k = np.sinc(d) * np.sinc(d / _TAPS) * (np.abs(d) < _TAPS)
    return fine, k


_FINE, _KERNEL = _lanczos_kernel()
_NTAP = _HALF + _TAPS
_RAMP = np.arange(2 * _RAW_HALF + 1, dtype=float)


def _extent(y: np.ndarray, c: int, thr: float) -> tuple[int, int]:
    """Bounds [lo, hi] of the run of samples of ``y`` above ``thr`` that contains index c."""
    if len(y) <= 64:
        v = y.tolist()
        lo = c
        while lo > 0 and v[lo - 1] > thr:
            lo -= 1
        hi = c
        last = len(v) - 1
        while hi < last and v[hi + 1] > thr:
            hi += 1
        return lo, hi
    out = np.flatnonzero(y <= thr)
    k = int(out.searchsorted(c))
    lo = int(out[k - 1]) + 1 if k > 0 else 0
    hi = int(out[k]) - 1 if k < len(out) else len(y) - 1
    return lo, hi


def _centroid(y: np.ndarray, i: int, threshold: float) -> tuple[float, float]:
    """Sub-sample position of the peak of the positive lobe of ``y`` at index i, and the
    lobe's RMS width (both in samples)."""
    n = len(y)
    peak = float(y[i])
    if not peak > 0.0:
        return float(i), 0.0
    thr = threshold * peak
    near = y[max(i - 3, 0):i + 4].tolist()
    if sum(1 for v in near if v > thr) >= _WIDE:
        lo_w = max(i - _RAW_HALF, 0)
        lo, hi = _extent(y[lo_w:i + _RAW_HALF + 1], i - lo_w, thr)
        w = y[lo_w + lo:lo_w + hi + 1] - thr
        pos = _RAMP[:hi - lo + 1]
        total = float(w.sum())
        c = float(w.dot(pos)) / total
        var = float(w.dot(pos * pos)) / total - c * c
        return lo_w + lo + c, math.sqrt(max(var, 0.0))
    if i - _NTAP < 0 or i + _NTAP >= n:
        seg = np.zeros(2 * _NTAP + 1)
        a, b = max(i - _NTAP, 0), min(i + _NTAP + 1, n)
        seg[a - (i - _NTAP):b - (i - _NTAP)] = y[a:b]
    else:
        seg = y[i - _NTAP:i + _NTAP + 1]
    f = _KERNEL.dot(seg)
    j = int(f.argmax())
    thr = threshold * float(f[j])
    a, b = _extent(f, j, thr)
    w = f[a:b + 1] - thr
    total = float(w.sum())
    if not total > 0.0:
        return float(i), 0.0
    pos = _FINE[a:b + 1]
    c = float(w.dot(pos)) / total
    var = float(w.dot(pos * pos)) / total - c * c
    return i + c, math.sqrt(max(var, 0.0))


def _parabolic(y: np.ndarray, i: int) -> float:
    if i <= 0 or i >= len(y) - 1:
        return float(i)
    y0, y1, y2 = float(y[i - 1]), float(y[i]), float(y[i + 1])
    d = y0 - 2.0 * y1 + y2
    if d >= 0.0:
        return float(i)
    return i + min(max(0.5 * (y0 - y2) / d, -0.5), 0.5)


# --- one revolution --------------------------------------------------------------------


def estimate_revolution(t: np.ndarray, circumferential: np.ndarray, position_angle: np.ndarray,
                        speed: np.ndarray, *, sample_rate_hz: float, revolution: int = 0,
                        full_scale: float | None = None,
                        config: PatchConfig | None = None) -> RevolutionEstimate:
    """The length parameter of one revolution's samples.

    Args:
        t: sample times [s], increasing.
        circumferential: circumferential acceleration [m/s^2].
        position_angle: encoder angle minus the contact centre's, in about [−π, π) [rad].
        speed: vehicle speed at the samples [m/s].
        sample_rate_hz: nominal sample rate [Hz].
        revolution: index to report.
        full_scale: the sensor's saturation level [m/s^2], if known.
        config: processing settings.
    """
    cfg = config or _DEFAULT
    n = len(t)
    t0 = float(t[0]) if n else 0.0
    t1 = float(t[-1]) if n else 0.0
    if n < 16:
        return _invalid(revolution, t0, t1, n, TOO_FEW)
    x = circumferential
    psi = position_angle
    if not math.isfinite(float(x.sum()) + float(speed.sum()) + float(psi.sum())):
        return _invalid(revolution, t0, t1, n, NON_FINITE)
    period = 1.0 / sample_rate_hz
    # the spacing of the samples is checked at the input (ValueError unless it is the
    # sample period), so a gap shows as a span longer than n − 1 periods
    if float(t[-1] - t[0]) > (n - 2.0 + cfg.max_gap) * period or (
            float(psi[-1] - psi[0]) < cfg.min_coverage * TWO_PI * (n - 1) / n):
        return _invalid(revolution, t0, t1, n, MISSING)
    v_bar = float(speed.sum()) / n
    if v_bar < cfg.min_speed:
        return _invalid(revolution, t0, t1, n, SLOW, 0.0, max(v_bar, 0.0))
    # first harmonic c0 + c1 sin ψ + c2 cos ψ (gravity), fitted away from the patch
    far = np.abs(psi) > cfg.baseline_angle
    basis = np.empty((3, n))
    basis[0] = 1.0
    np.sin(psi, out=basis[1])
    np.cos(psi, out=basis[2])
    wb = basis * far
    gram = wb.dot(basis.T)
    rhs = wb.dot(x)
    coef = _solve3(gram, rhs)
    if coef is None:
        return _invalid(revolution, t0, t1, n, TOO_FEW)
    n_far = float(gram[0, 0])
    rss = float((x * far).dot(x)) - float(coef.dot(rhs))
    noise = math.sqrt(max(rss, 0.0) / max(n_far - 3.0, 1.0))
    # work near the patch only (ψ is monotonic: a contiguous slice)
    js = int(psi.searchsorted(-cfg.search_angle))
    je = int(psi.searchsorted(cfg.search_angle))
    jc = int(psi.searchsorted(0.0)) - js
    if je - js < 8 or not 0 < jc < je - js:
        return _invalid(revolution, t0, t1, n, TOO_FEW, noise, v_bar)
    ps = psi[js:je]
    full = coef.dot(basis[:, js:je])
    step = full - (coef[0] + coef[2])  # gravity that freezes where the sensor stops turning
    # odd, so the moving average does not shift, and no longer than the slice (a longer
    # box would make np.convolve(mode="same") return the box's length)
    width = min(int(cfg.smoothing * n) | 1, (je - js - 1) | 1)
    box = _box(width) if width >= 3 else None
    r0 = x[js:je] - full
    if box is not None:
        r0 = np.convolve(r0, box, mode="same")
        noise /= math.sqrt(width)
    sgn = cfg.entry_sign
    i1, i2, h1, h2 = _peaks(r0, jc, sgn)
    u1, u2 = i1, i2  # the peak samples before the in-patch level is removed (unrefined)
    r = r0
    gstep = abs(float(coef[1])) * math.sin(min(0.5 * abs(float(ps[i2] - ps[i1])), 1.5))
    cen = cfg.refinement == "centroid"
    found: tuple[float, float, float, float] | None = None  # centroids of the current r
    if cfg.gravity_iterations and sgn:
        # the sensor stops turning on the flat patch, so gravity there is frozen at its
        # value at the centre: remove it with a window W over the patch, its edges from
        # the peaks (or, where gravity dominates, from where the signal leaves the
        # harmonic), and iterate
        passes = cfg.gravity_iterations
        if min(h1, h2) < gstep:
            ia, ib = _step_edges(x[js:je], full, float(coef[0] + coef[2]), jc)
            edges = (_angle_at(ps, ia), _angle_at(ps, ib))
            passes += 1
        else:
            edges = (float(ps[i1]), float(ps[i2]))
        level = 0.0  # the in-patch level beyond the frozen gravity (patch_level)
        for _ in range(passes):
            win = _window(ps, edges, cfg.edge_half_width)
            corr = win * (step - level)
            if box is not None:
                corr = np.convolve(corr, box, mode="same")
                win = np.convolve(win, box, mode="same")
            r = r0 + corr
            i1, i2, h1, h2 = _peaks(r, jc, sgn)
            u1, u2 = i1, i2
            if cfg.patch_level:
                d = _inner_level(r, i1, i2)
                if d:
                    level += d
                    r = r - d * win
                    i1, i2, h1, h2 = _peaks(r, jc, sgn)
            p1, w1 = _centroid(r * sgn, i1, cfg.threshold)
            p2, w2 = _centroid(r * -sgn, i2, cfg.threshold)
            found = (p1, w1, p2, w2)
            edges = (_angle_at(ps, p1), _angle_at(ps, p2))
    # a clipped peak is reported as clipped, before its (clipped) height is judged
    if full_scale is not None:
        lim = full_scale * (1.0 - 1e-6)
        for i in (i1 + js, i2 + js):
            if float(np.abs(x[max(i - 3, 0):i + 4]).max()) >= lim:
                return _invalid(revolution, t0, t1, n, SATURATED, noise, v_bar)
    floor = max(cfg.min_snr * noise, 1e-12)
    smaller, larger = min(h1, h2), max(h1, h2)
    e1, e2 = float(ps[i1]), float(ps[i2])
    if (smaller <= floor or larger > cfg.max_peak_ratio * smaller or not e1 < 0.0 < e2
            or abs(e1 + e2) > cfg.max_asymmetry * (e2 - e1)):
        return _invalid(revolution, t0, t1, n, NO_PEAKS, noise, v_bar)
    lobe_w = 0.0
    if cen:
        if found is None:
            y1 = r if r[i1] > 0.0 else -r
            found = (*_centroid(y1, i1, cfg.threshold), *_centroid(-y1, i2, cfg.threshold))
        p1, w1, p2, w2 = found
        # RMS lobe width in time, the moving average's own width removed
        var = 0.5 * (w1 * w1 + w2 * w2) - ((width * width - 1) / 12.0 if box is not None else 0.0)
        lobe_w = math.sqrt(max(var, 0.0)) * period
    elif cfg.refinement == "parabolic":
        y1 = r if r[i1] > 0.0 else -r
        p1, p2 = _parabolic(y1, i1), _parabolic(-y1, i2)
    else:
        p1, p2 = float(i1), float(i2)
    ts = t[js:je]
    te = _time_at(ts, p1)
    tx = _time_at(ts, p2)
    if cfg.patch_speed:  # the speed while the sensor crosses the patch
        v_bar = float(speed[js + i1:js + i2 + 1].sum()) / (i2 - i1 + 1)
    length = (tx - te) * v_bar
    raw = (float(ts[u2]) - float(ts[u1])) * v_bar
    if not (length > 0.0 and math.isfinite(length)):
        return _invalid(revolution, t0, t1, n, NO_PEAKS, noise, v_bar)
    return RevolutionEstimate(revolution, t0, t1, te, tx, length, raw, v_bar, float(r[i1]),
                              float(r[i2]), noise, gstep, lobe_w, n, True, "")


def _peaks(r: np.ndarray, jc: int, sgn: int) -> tuple[int, int, float, float]:
    """Entry and exit peak indices and their heights (of the expected signs)."""
    if sgn:
        ys = r * sgn
        i1 = int(ys[:jc].argmax())
        i2 = jc + int(ys[jc:].argmin())
        return i1, i2, float(ys[i1]), -float(ys[i2])
    i_hi, i_lo = int(r.argmax()), int(r.argmin())
    i1, i2 = (i_lo, i_hi) if i_lo < i_hi else (i_hi, i_lo)
    if float(r[i1]) * float(r[i2]) >= 0.0:
        return i1, i2, 0.0, 0.0
    return i1, i2, abs(float(r[i1])), abs(float(r[i2]))


def _inner_level(r: np.ndarray, i1: int, i2: int) -> float:
    """Median of the residual between the two lobes (the middle half of the samples
    strictly between the peaks; 0 with fewer than three there)."""
    m = i2 - i1 - 1
    if m < 3:
        return 0.0
    k = m // 4
    return float(np.median(r[i1 + 1 + k:i2 - k]))


def _step_edges(x: np.ndarray, full: np.ndarray, frozen: float, jc: int) -> tuple[float, float]:
    """Indices where the signal leaves the first harmonic for the frozen value and where
    it returns (the least-squares change points each side of the centre)."""
    e_in = (x - frozen) ** 2
    e_out = (x - full) ** 2
    ci = np.concatenate(([0.0], np.cumsum(e_in)))
    co = np.concatenate(([0.0], np.cumsum(e_out)))
    m = len(x)
    left = co[:jc + 1] + (ci[jc] - ci[:jc + 1])
    right = (ci[jc:] - ci[jc]) + (co[m] - co[jc:])
    return float(int(left.argmin())), float(jc + int(right.argmin()))


_SU = np.linspace(0.0, 1.0, 65)
_SS = _SU ** 3 * (10.0 + _SU * (6.0 * _SU - 15.0))  # quintic smootherstep, tabulated


def _window(ps: np.ndarray, edges: tuple[float, float], half_width: float) -> np.ndarray:
    """1 on the patch, 0 off it, quintic smootherstep edges of the given half-width."""
    a, b = edges
    eps = half_width if half_width > 0.0 else max(0.15 * (b - a), 1e-3)
    k = 0.5 / eps
    return (np.interp((ps - (a - eps)) * k, _SU, _SS)
            * np.interp(((b + eps) - ps) * k, _SU, _SS))


def _angle_at(ps: np.ndarray, p: float) -> float:
    k = min(max(int(math.floor(p)), 0), len(ps) - 2)
    return float(ps[k]) + (p - k) * float(ps[k + 1] - ps[k])


def _box(width: int) -> np.ndarray:
    box = _BOXES.get(width)
    if box is None:
        box = np.full(width, 1.0 / width)
        if len(_BOXES) < 256:
            _BOXES[width] = box
    return box


_BOXES: dict[int, np.ndarray] = {}


def _solve3(g: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """Solve the symmetric 3x3 system g·x = b by Cramer's rule (None if singular)."""
    (a, d, e), (_, f, h), (_, _, k) = g.tolist()
    b0, b1, b2 = b.tolist()
    c00 = f * k - h * h
    c01 = e * h - d * k
    c02 = d * h - e * f
    det = a * c00 + d * c01 + e * c02
    if not abs(det) > 1e-12 * (abs(a) * abs(f) * abs(k) + 1e-300):
        return None
    c11 = a * k - e * e
    c12 = d * e - a * h
    c22 = a * f - d * d
    return np.array((c00 * b0 + c01 * b1 + c02 * b2, c01 * b0 + c11 * b1 + c12 * b2,
                     c02 * b0 + c12 * b1 + c22 * b2)) / det


def _time_at(t: np.ndarray, p: float) -> float:
    k = min(max(int(math.floor(p)), 0), len(t) - 2)
    return float(t[k]) + (p - k) * float(t[k + 1] - t[k])


