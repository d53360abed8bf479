"""Contact-patch length parameter per revolution from the circumferential acceleration.

The method of Khaleghian, Ghasemalizadeh and Taheri (2016): segment the signal into
revolutions with the wheel encoder, find the two peaks of the circumferential
acceleration where the sensor enters and leaves the contact patch, and multiply the
time between them by the vehicle speed,

    contact patch length parameter = (t_second peak − t_first peak)·V_average    (eq. 1)

This module works on arrays of samples only (time, circumferential acceleration,
encoder angle, speed), so it runs the same on emulated and on logged data; it never
imports ``tire_env``.

Per revolution (a window of one turn of the encoder centred on the contact patch):

1. checks: enough samples, no gap in the sample times, finite values, a speed above
   the minimum; otherwise the revolution is returned invalid with the reason.
2. baseline: gravity (and a slowly varying hub acceleration) turns with the wheel and
   enters the circumferential axis as c₀ + c₁ sin ψ + c₂ cos ψ; it is fitted by least
   squares on the part of the turn away from the patch and removed. Where a turn has
   many samples (low speed, high rate) the residual is smoothed by a short symmetric
   moving average (``smoothing``), which leaves a lobe's centroid where it is. The
   residual's RMS away from the patch is the noise level.
3. peaks: the entry peak is the extreme of the expected sign (``entry_sign``: negative,
   the point slows down entering the patch) before the patch centre, the exit peak the
   extreme of the opposite sign after it. Both must stand clear of the noise
   (``min_snr``), be of comparable size and straddle the centre; no clear pair means an
   invalid revolution, never a guess.

   Gravity frozen on the patch. While the sensor crosses the flat patch it does not
   turn, so gravity there stays at its value at the centre instead of following the
   harmonic: removing the harmonic leaves a ramp of ±g·sin θ with steps at the edges,
   of the opposite sign to the peaks and as large as them at low speed (the peaks grow
   with ω², the ramp does not; below ~3 m/s on a car tire, ~1 m/s on the robot's it
   dominates). So the harmonic is replaced by its centre value over the patch, through a
   window with smooth edges at the peaks found (``gravity_iterations`` passes; when the
   ramp dominates, the first window's edges are where the signal leaves the harmonic).
4. sub-sample time of each peak (``refinement``):

   * ``"centroid"`` (default): the centroid of the peak's lobe above ``threshold`` of its
     height, weighted by the height above the threshold (so a sample entering the lobe
     enters with zero weight). A lobe that is only a few samples wide is first
     reconstructed on an 8× finer grid by Lanczos (windowed-sinc) interpolation of the
     samples, so the centroid is nearly free of the sampling phase; a wide lobe uses the
     samples themselves and averages the noise over all of them.
   * ``"parabolic"``: the vertex of the parabola through the peak sample and its two
     neighbours.
   * ``"none"``: the peak sample's own time.

   The unrefined length is always returned as well (``length_unrefined``: the peak
   samples as found before the in-patch level is removed, the paper's peak picking).
5. V_average is the mean of the revolution's speed samples: the window is centred on the
   patch, so under a steady acceleration or deceleration this is the speed at the patch,
   and it averages the speed sensor's noise over the whole turn. With ``patch_speed`` it
   is the mean over the patch crossing itself (entry to exit peak): under ABS braking the
   wheel's speed swings within a turn, and the crossing is what the peak time measures.

The contact centre's encoder angle (``patch_angle``) is the sensor's mounting angle; it
is constant for a given installation. Give it if it is known, otherwise it is located
from the first revolutions of data (:func:`locate_patch`).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any, NamedTuple

import numpy as np

from estimators import patch_kernel as _kernel
from estimators import tracker_kernel as _tracker

TWO_PI = 2.0 * math.pi

REFINEMENTS = ("centroid", "parabolic", "none")
_DEFAULT_THRESHOLD = 0.3

REASONS = (
    "",
    "too few samples",
    "missing samples",
    "non-finite samples",
    "speed below minimum",
    "revolution longer than the buffer (stuck encoder or standstill)",
    "saturated near a peak",
    "no clear pair of peaks",
)
"""Reasons for an invalid revolution, indexed by :attr:`PatchEstimates.reason_code`."""

(OK, TOO_FEW, MISSING, NON_FINITE, SLOW, TOO_LONG, SATURATED, NO_PEAKS) = range(len(REASONS))


@dataclass(frozen=True)
class PatchConfig:
    """Settings of the per-revolution processing (module docstring)."""

    entry_sign: int = -1
    """sign of the entry peak: −1 (the point slows down entering the patch, with the
    circumferential axis positive in the direction of motion), +1 for a sensor mounted
    the other way round, 0 for either (the earlier extreme is the entry)"""
    refinement: str = "centroid"
    """sub-sample peak timing: "centroid", "parabolic" or "none" """
    threshold: float = _DEFAULT_THRESHOLD
    """lobe level, as a fraction of the peak, above which the centroid is taken [-]"""
    search_angle: float = 0.7
    """peaks are searched within ±this angle of the patch centre [rad]"""
    baseline_angle: float = 0.8
    """the baseline is fitted beyond ±this angle of the patch centre [rad]"""
    min_snr: float = 5.0
    """each peak must exceed this many noise RMS [-]: the peaks are searched among the
    ~22 % of a turn's samples within ±``search_angle`` (≈ 70 at 1 kHz and 25 km/h on the
    trailer), where Gaussian noise passes 5 RMS with probability ~70·3e-7 ≈ 2e-5 per
    revolution; a higher floor drops the real lobes of a light load at low speed (the
    MF-Swift footprint of 2 kN at 15 mph gives peaks of ~8 RMS)"""
    max_peak_ratio: float = 4.0
    """largest allowed ratio of the two peak heights [-]"""
    gravity_iterations: int = 1
    """passes that remove gravity frozen over the flat patch (0: first harmonic only; one
    more is made when gravity dominates the peaks)"""
    edge_half_width: float = 0.0
    """half-width ε of the edge zones over which the sensor turns from the circle to the
    flat, in wheel angle [rad]; 0: 0.3 × the patch half-angle"""
    max_asymmetry: float = 0.25
    """largest |ψ_entry + ψ_exit| / (ψ_exit − ψ_entry): the peaks straddle the centre [-]"""
    min_speed: float = 0.2
    """lowest speed at which a revolution is evaluated [m/s]"""
    max_gap: float = 1.5
    """largest sample spacing within a revolution, in sample periods [-]"""
    min_coverage: float = 0.97
    """fraction of the turn the samples must span [-]"""
    smoothing: float = 0.01
    """moving-average width as a fraction of the samples per turn (applied from 3 samples
    on: low speeds and high rates, where a lobe spans many samples) [-]"""

    patch_level: bool = True
    """the level between the lobes is measured (the median of the middle half of the
    samples between the peaks) and removed over the patch window, instead of taken as the
    baseline's value at the centre: a sensor axis tilted by τ against the circumferential
    direction reads sin τ·ω²R of the radial acceleration off the patch and nothing on the
    flat chord, a step that otherwise widens one lobe into the patch and shortens the
    length (a 1° tilt, within the cross-axis sensitivity of in-tire accelerometers, costs
    ~40 % of the load without it)"""
    patch_speed: bool = False
    """the speed of eq. (1) is the mean speed over the patch crossing (the samples from
    the entry to the exit peak) instead of the revolution's: under braking the wheel slows
    within the turn, and the crossing is what the peak time measures"""

    def __post_init__(self) -> None:
        if not isinstance(self.patch_level, bool):
            raise ValueError(f"PatchConfig.patch_level={self.patch_level!r} must be True or "
                             f"False")
        if not isinstance(self.patch_speed, bool):
            raise ValueError(f"PatchConfig.patch_speed={self.patch_speed!r} must be True or "
                             "False")
        if self.entry_sign not in (-1, 0, 1) or isinstance(self.entry_sign, bool):
            raise ValueError(f"PatchConfig.entry_sign={self.entry_sign!r} is not valid; allowed "
                             f"-1, 0 or 1")
        if self.refinement not in REFINEMENTS:
            raise ValueError(f"refinement={self.refinement!r} is not valid; choose one of "
                             f"{list(REFINEMENTS)}")
        gi = self.gravity_iterations
        if isinstance(gi, bool) or not isinstance(gi, int) or not 0 <= gi <= 10:
            raise ValueError(f"PatchConfig.gravity_iterations={gi!r} is not valid; allowed an "
                             f"integer in [0, 10]")
        checks = (("threshold", 0.0, 0.95), ("edge_half_width", 0.0, 1.0), ("search_angle", 0.05, 3.0),
                  ("baseline_angle", 0.05, 3.0), ("min_snr", 0.0, 1e6),
                  ("max_peak_ratio", 1.0, 1e6), ("max_asymmetry", 0.0, 1.0), ("min_speed", 0.0, 1e3), ("max_gap", 1.0, 100.0),
                  ("min_coverage", 0.5, 1.0), ("smoothing", 0.0, 0.05))
        for name, low, high in checks:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not (
                    math.isfinite(value) and low <= value <= high):
                raise ValueError(f"PatchConfig.{name}={value!r} is out of range; allowed "
                                 f"[{low:g}, {high:g}]")
            object.__setattr__(self, name, float(value))
        if self.baseline_angle < self.search_angle:
            raise ValueError(f"PatchConfig.baseline_angle={self.baseline_angle!r} must be >= "
                             f"search_angle={self.search_angle!r}")


class RevolutionEstimate(NamedTuple):
    """The length parameter of one revolution. When ``valid`` is False the timing and
    length fields are 0.0 and ``reason`` says why; they are never NaN."""

    revolution: int
    """index k of the revolution (window centred on patch_angle + 2πk)"""
    t_start: float
    """time of the first sample of the revolution [s]"""
    t_end: float
    """time of the last sample [s]"""
    t_entry: float
    """refined time of the entry peak [s]"""
    t_exit: float
    """refined time of the exit peak [s]"""
    length: float
    """(t_exit − t_entry)·V_average, eq. (1) [m]"""
    length_unrefined: float
    """the same from the peak samples' own times [m]"""
    speed: float
    """V_average over the revolution [m/s]"""
    entry_height: float
    """signed height of the entry peak above the baseline [m/s^2]"""
    exit_height: float
    """signed height of the exit peak [m/s^2]"""
    noise_rms: float
    """residual RMS away from the patch (after the smoothing) [m/s^2]"""
    gravity_step: float
    """step of the gravity signal at the patch edges, g·sin θ [m/s^2]"""
    lobe_width: float
    """RMS width of the peaks' lobes above the threshold, in time [s] (centroid only)"""
    n_samples: int
    """samples in the revolution"""
    valid: bool
    reason: str
    """empty when valid, else one of :data:`REASONS`"""


def _invalid(rev: int, t0: float, t1: float, n: int, code: int, noise: float = 0.0,
             speed: float = 0.0) -> RevolutionEstimate:
    return RevolutionEstimate(rev, t0, t1, 0.0, 0.0, 0.0, 0.0, speed, 0.0, 0.0, noise, 0.0, 0.0,
                              n, False, REASONS[code])


@dataclass(frozen=True)
class PatchEstimates:
    """Per-revolution results of :func:`estimate_contact_patch` as equal-length arrays
    (fields of :class:`RevolutionEstimate`; ``reason_code`` indexes :data:`REASONS`)."""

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
    patch_angle: float
    """encoder angle of the contact centre used for the segmentation [rad]"""

    def __len__(self) -> int:
        return len(self.revolution)

    @property
    def reasons(self) -> list[str]:
        """Reason of each revolution ('' when valid)."""
        return [REASONS[int(c)] for c in self.reason_code]

    @classmethod
    def from_list(cls, estimates: Sequence[RevolutionEstimate], patch_angle: float
                  ) -> PatchEstimates:
        """Collect a list of :class:`RevolutionEstimate` into arrays."""
        cols: dict[str, Any] = {}
        for f in fields(cls):
            if f.name in ("reason_code", "patch_angle"):
                continue
            dtype = {"revolution": np.int64, "n_samples": np.int64, "valid": bool}.get(f.name,
                                                                                      float)
            cols[f.name] = np.array([getattr(e, f.name) for e in estimates], dtype=dtype)
        cols["reason_code"] = np.array([REASONS.index(e.reason) for e in estimates],
                                       dtype=np.int64)
        return cls(**cols, patch_angle=float(patch_angle))

    def summary(self) -> dict[str, Any]:
        """Counts of valid and invalid revolutions by reason."""
        out: dict[str, Any] = {"revolutions": len(self), "valid": int(np.sum(self.valid))}
        for code in np.unique(self.reason_code):
            if code:
                out[REASONS[int(code)]] = int(np.sum(self.reason_code == code))
        return out


# --- one revolution --------------------------------------------------------------------


def estimate_revolution(t: np.ndarray, circumferential: np.ndarray, position_angle: np.ndarray,
                        speed: np.ndarray, *, sample_rate_hz: float, revolution: int = 0,
                        full_scale: float | None = None,
                        config: PatchConfig | None = None) -> RevolutionEstimate:
    """The length parameter of one revolution's samples (the compiled kernel
    :func:`estimators.patch_kernel.revolution`; the method in the module docstring).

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
    t = np.ascontiguousarray(t, dtype=float)
    out = np.empty(len(_kernel.OUT_FIELDS))
    code = _kernel.revolution(t, np.ascontiguousarray(circumferential, dtype=float),
                              np.ascontiguousarray(position_angle, dtype=float),
                              np.ascontiguousarray(speed, dtype=float), float(sample_rate_hz),
                              math.nan if full_scale is None else float(full_scale),
                              _config_vector(cfg), out)
    n = len(t)
    t0 = float(t[0]) if n else 0.0
    t1 = float(t[-1]) if n else 0.0
    te, tx, length, raw, v_bar, h1, h2, noise, gstep, lobe_w = out.tolist()
    return RevolutionEstimate(revolution, t0, t1, te, tx, length, raw, v_bar, h1, h2, noise,
                              gstep, lobe_w, n, code == OK, REASONS[code])


@functools.lru_cache(maxsize=64)
def _config_vector(cfg: PatchConfig) -> np.ndarray:
    """The kernel's settings vector of ``cfg`` (a frozen config: made once per config)."""
    return _kernel.config_vector(cfg)


_DEFAULT = PatchConfig()


# --- inputs ----------------------------------------------------------------------------


def _check_rate(sample_rate_hz: Any) -> float:
    if isinstance(sample_rate_hz, bool) or not isinstance(sample_rate_hz, int | float | np.number):
        raise TypeError(f"sample_rate_hz must be a number, got {type(sample_rate_hz).__name__}")
    fs = float(sample_rate_hz)
    if not (math.isfinite(fs) and 1.0 <= fs <= 1e6):
        raise ValueError(f"sample_rate_hz={sample_rate_hz!r} is out of range; allowed [1, 1e6]")
    return fs


def _as_arrays(t: Any, circumferential: Any, encoder_angle: Any, speed: Any
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    arrs = []
    for name, value in (("t", t), ("circumferential", circumferential),
                        ("encoder_angle", encoder_angle), ("speed", speed)):
        a = np.asarray(value, dtype=float)
        if a.ndim != 1:
            raise ValueError(f"{name} must be a 1-D array, got shape {a.shape}")
        arrs.append(a)
    n = len(arrs[0])
    for name, a in zip(("circumferential", "encoder_angle", "speed"), arrs[1:], strict=True):
        if len(a) != n:
            raise ValueError(f"{name} has {len(a)} samples but t has {n}")
    if not np.all(np.isfinite(arrs[0])):
        raise ValueError("t must be finite (a missing sample is left out, not NaN-timed)")
    if n > 1 and not np.all(np.diff(arrs[0]) > 0.0):
        raise ValueError("t must be strictly increasing")
    return arrs[0], arrs[1], arrs[2], arrs[3]


def _as_chunk(t: Any, circumferential: Any, encoder_angle: Any, speed: Any
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_as_arrays` with the few operations a 10-sample chunk can afford (the
    times are checked by :func:`_check_times`)."""
    arrs = (np.asarray(t, dtype=float), np.asarray(circumferential, dtype=float),
            np.asarray(encoder_angle, dtype=float), np.asarray(speed, dtype=float))
    n = arrs[0].shape
    if len(n) != 1 or arrs[1].shape != n or arrs[2].shape != n or arrs[3].shape != n:
        for name, a in zip(("t", "circumferential", "encoder_angle", "speed"), arrs,
                           strict=True):
            if a.ndim != 1 or a.shape != n:
                raise ValueError(f"{name} must be a 1-D array like t, got shape {a.shape} (t "
                                 f"has {n[0] if len(n) else 0} samples)")
    return arrs


def _check_times(tt: np.ndarray) -> None:
    """Sample times (1-D) that are not finite or not strictly increasing: a ValueError."""
    total, dmin, _ = _tracker.spacing(tt)
    if len(tt) and not math.isfinite(total):
        raise ValueError("t must be finite (a missing sample is left out, not NaN-timed)")
    if len(tt) > 1 and not dmin > 0.0:
        raise ValueError("t must be strictly increasing")


_min = np.minimum.reduce
_max = np.maximum.reduce


def _check_spacing(t: np.ndarray, fs: float) -> None:
    """A sample rate that does not match the sample times is a ValueError."""
    if len(t) < 2:
        return
    d = t[1:] - t[:-1]
    dmin = float(_min(d))
    if dmin < 0.98 / fs:
        raise ValueError(f"sample_rate_hz={fs:g} does not match the sample times: samples are "
                         f"{dmin * 1e3:.4g} ms apart ({1.0 / dmin:.6g} Hz)")
    # the median lies in [min, max]: when both pass, so does it (and no sort is needed)
    if len(t) >= 8 and not (abs(dmin * fs - 1.0) <= 0.02
                            and abs(float(_max(d)) * fs - 1.0) <= 0.02):
        med = float(np.median(d))
        if abs(med * fs - 1.0) > 0.02:
            raise ValueError(f"sample_rate_hz={fs:g} does not match the sample times: their "
                             f"median spacing is {med * 1e3:.4g} ms ({1.0 / med:.6g} Hz)")


# --- locating the patch ----------------------------------------------------------------


def locate_patch(t: Any, circumferential: Any, encoder_angle: Any, *,
                 revolutions: int = 8) -> float:
    """Encoder angle of the contact centre, in [0, 2π), from the first revolutions.

    The samples of up to ``revolutions`` turns are averaged in encoder-angle bins (the
    patch adds up, the noise does not) and the first harmonic (gravity) is removed. What
    is left is the patch: the entry and exit lobes and the frozen-gravity ramp between
    them, all odd about the centre, so their energy is even about it. The centre is the
    energy's centroid over the window of the peak search around the strongest such
    window.

    Raises:
        ValueError: less than one full turn of data, or no patch found in it.
    """
    tt, x, phi, _ = _as_arrays(t, circumferential, encoder_angle, np.zeros(np.shape(t)))
    good = np.isfinite(x) & np.isfinite(phi)
    x, phi = x[good], phi[good]
    if len(phi) < 32 or phi[-1] - phi[0] < TWO_PI:
        raise ValueError("encoder_angle spans less than one revolution: cannot locate the "
                         "contact patch (give patch_angle)")
    keep = phi < phi[0] + TWO_PI * max(1, revolutions)
    x, phi = x[keep], phi[keep]
    nbins = 360
    ang = np.remainder(phi, TWO_PI)
    idx = np.minimum((ang / TWO_PI * nbins).astype(int), nbins - 1)
    total = np.bincount(idx, weights=x, minlength=nbins)
    count = np.bincount(idx, minlength=nbins)
    centres = (np.arange(nbins) + 0.5) / nbins * TWO_PI
    filled = count > 0
    prof = np.zeros(nbins)
    prof[filled] = total[filled] / count[filled]
    a = centres[filled]
    basis = np.stack((np.ones_like(a), np.sin(a), np.cos(a)), axis=1)
    coef, *_ = np.linalg.lstsq(basis, prof[filled], rcond=None)
    energy = np.zeros(nbins)
    energy[filled] = (prof[filled] - basis @ coef) ** 2
    # the half-turn window with the most energy holds the whole patch; then the energy
    # centroid, re-centred twice (mean shift) so that both lobes weigh in fully
    half = int(round(_DEFAULT.search_angle / TWO_PI * nbins))
    ring = np.concatenate((energy[-half:], energy, energy[:half]))
    csum = np.concatenate(([0.0], np.cumsum(ring)))
    sums = csum[2 * half + 1:] - csum[:-2 * half - 1]
    if not sums.max() > 0.0:
        raise ValueError("no contact patch found in the circumferential signal (give "
                         "patch_angle)")
    centre = float(centres[int(np.argmax(sums))])
    offs = np.arange(-half, half + 1)
    for _ in range(3):
        k = int(round(centre / TWO_PI * nbins - 0.5)) % nbins
        e = energy[(offs + k) % nbins]
        if not e.sum() > 0.0:
            break
        centre = float(centres[k] + np.dot(e, offs) / e.sum() * (TWO_PI / nbins))
    # refine: the midpoint of the refined peaks of each revolution, median over them
    centre = float(np.remainder(centre, TWO_PI))
    mids = []
    loose = PatchConfig(max_asymmetry=1.0)
    k_all = np.floor((phi - centre + math.pi) / TWO_PI).astype(np.int64)
    tt_g = tt[good][keep]
    for k in np.unique(k_all)[1:-1]:
        sel = np.flatnonzero(k_all == k)
        if len(sel) < 32:
            continue
        psi = phi[sel] - (centre + TWO_PI * k)
        est = estimate_revolution(tt_g[sel], x[sel], psi, np.ones(len(sel)),
                                  sample_rate_hz=(len(sel) - 1) / float(tt_g[sel][-1] - tt_g[sel][0]),
                                  config=loose)
        if est.valid:
            pe = np.interp(est.t_entry, tt_g[sel], psi)
            px = np.interp(est.t_exit, tt_g[sel], psi)
            mids.append(0.5 * (pe + px))
    if mids:
        centre += float(np.median(mids))
    return float(np.remainder(centre, TWO_PI))


# --- whole records ---------------------------------------------------------------------


def estimate_contact_patch(t: Any, circumferential: Any, encoder_angle: Any, speed: Any, *,
                           sample_rate_hz: float, patch_angle: float | None = None,
                           full_scale: float | None = None, config: PatchConfig | None = None,
                           max_revolution_time: float = 10.0,
                           radial: Any = None) -> PatchEstimates:
    """The length parameter of every complete revolution in a record.

    With the ``radial`` axis of a triaxial sensor (the paper's is one), the share of it
    that a tilted circumferential axis reads is removed first (:func:`axis_tilt`): the
    tilt's radial edge spikes and the drop over the chord otherwise add to one lobe and
    take from the other.

    Args:
        t: sample times [s], strictly increasing (missing samples simply absent).
        circumferential: circumferential acceleration [m/s^2] (NaN for a lost sample).
        encoder_angle: wheel encoder angle, unwrapped (increasing while rolling) [rad].
        speed: vehicle speed [m/s] at each sample (e.g. GNSS/VBOX, held between fixes).
        sample_rate_hz: the nominal rate of ``t`` [Hz]; a mismatch is a ValueError.
        patch_angle: encoder angle of the contact centre [rad] (default: located).
        full_scale: sensor saturation level [m/s^2], to flag clipped peaks.
        config: processing settings.
        max_revolution_time: a revolution lasting longer is invalid (stuck encoder) [s].
        radial: radial acceleration at the same samples [m/s^2] (optional).

    Returns:
        One entry per revolution window [patch_angle + 2πk − π, patch_angle + 2πk + π)
        that the record covers completely.
    """
    fs = _check_rate(sample_rate_hz)
    tt, x, phi, v = _as_arrays(t, circumferential, encoder_angle, speed)
    _check_spacing(tt, fs)
    cfg = config or _DEFAULT
    if radial is not None:
        r = np.asarray(radial, dtype=float)
        if r.shape != x.shape:
            raise ValueError(f"radial must have the shape of circumferential {x.shape}, got "
                             f"{r.shape}")
        x = x - axis_tilt(x, r, phi, full_scale) * r
    if patch_angle is None:
        patch_angle = locate_patch(tt, x, phi)
    centre = _check_angle(patch_angle)
    out: list[RevolutionEstimate] = []
    ok = np.isfinite(phi)
    if not np.any(ok):
        return PatchEstimates.from_list(out, centre)
    phi_f = np.where(ok, phi, -np.inf)
    phi_f = np.maximum.accumulate(phi_f)  # a lost encoder sample holds the last angle
    phi_f[~np.isfinite(phi_f)] = phi_f[np.isfinite(phi_f)][0]
    k = np.floor((phi_f - centre + math.pi) / TWO_PI).astype(np.int64)
    bounds = np.flatnonzero(np.diff(k)) + 1
    starts = np.concatenate(([0], bounds))
    ends = np.concatenate((bounds, [len(k)]))
    # only windows the record covers completely: drop the first and the last one
    for a, b in zip(starts[1:-1], ends[1:-1], strict=True):
        rev = int(k[a])
        if tt[b - 1] - tt[a] > max_revolution_time:
            out.append(_invalid(rev, float(tt[a]), float(tt[b - 1]), int(b - a), TOO_LONG))
            continue
        psi = phi[a:b] - (centre + TWO_PI * rev)
        out.append(estimate_revolution(tt[a:b], x[a:b], psi, v[a:b], sample_rate_hz=fs,
                                       revolution=rev, full_scale=full_scale, config=cfg))
    return PatchEstimates.from_list(out, centre)


def axis_tilt(circumferential: Any, radial: Any, encoder_angle: Any,
              full_scale: float | None = None) -> float:
    """sin τ of a circumferential axis tilted by τ toward the radial one: the least-squares
    share of the radial reading in the circumferential one, c ≈ a + b·sin φ + d·cos φ +
    sin τ·r, over the samples where both are finite and neither is clipped.

    Gravity turns with the wheel (the harmonic terms), the radial reading ω²R off the
    patch drops to ~0 on the chord with a spike at each edge, and the circumferential
    lobes are odd about the patch centre where that drop is even: they hardly project on
    it. 0 when the record has too few usable samples.
    """
    c = np.asarray(circumferential, dtype=float)
    r = np.asarray(radial, dtype=float)
    phi = np.asarray(encoder_angle, dtype=float)
    use = np.isfinite(c) & np.isfinite(r) & np.isfinite(phi)
    if full_scale is not None:
        lim = 0.999 * float(full_scale)
        use &= (np.abs(c) < lim) & (np.abs(r) < lim)
    if np.count_nonzero(use) < 16:
        return 0.0
    p = phi[use]
    a = np.stack([np.ones(p.size), np.sin(p), np.cos(p), r[use]], axis=1)
    coef, *_ = np.linalg.lstsq(a, c[use], rcond=None)
    return float(coef[3])


def _check_revolution_time(max_revolution_time: Any) -> float:
    """A tracker's buffer length [s], checked."""
    if not (isinstance(max_revolution_time, int | float) and math.isfinite(max_revolution_time)
            and max_revolution_time > 0.0):
        raise ValueError(f"max_revolution_time={max_revolution_time!r} must be a positive "
                         f"number of seconds")
    return float(max_revolution_time)


def _check_angle(patch_angle: Any) -> float:
    if isinstance(patch_angle, bool) or not isinstance(patch_angle, int | float | np.number):
        raise TypeError(f"patch_angle must be a number, got {type(patch_angle).__name__}")
    a = float(patch_angle)
    if not math.isfinite(a):
        raise ValueError(f"patch_angle must be finite, got {patch_angle!r}")
    return float(np.remainder(a, TWO_PI))


# --- streaming -------------------------------------------------------------------------


class ContactPatchTracker:
    """Streaming form of :func:`estimate_contact_patch`: push chunks of samples as they
    arrive, get back the revolutions they complete (the compiled tracker of
    :mod:`estimators.tracker_kernel` for one wheel).

    Args:
        sample_rate_hz: nominal sample rate [Hz]; chunks whose times do not match it are
            a ValueError.
        patch_angle: encoder angle of the contact centre [rad]; default: located once
            from the first two revolutions of data.
        full_scale: sensor saturation level [m/s^2], to flag clipped peaks.
        config: processing settings.
        max_revolution_time: buffer length [s]; a revolution that does not complete
            within it is reported invalid and dropped (stuck encoder, standstill).
    """

    def __init__(self, sample_rate_hz: float, *, patch_angle: float | None = None,
                 full_scale: float | None = None, config: PatchConfig | None = None,
                 max_revolution_time: float = 10.0) -> None:
        self.sample_rate_hz = _check_rate(sample_rate_hz)
        self.full_scale = None if full_scale is None else float(full_scale)
        self.config = config or _DEFAULT
        self.max_revolution_time = _check_revolution_time(max_revolution_time)
        self._given_angle = None if patch_angle is None else _check_angle(patch_angle)
        self._state = _tracker.TrackerState(
            1, self.sample_rate_hz, self.max_revolution_time,
            math.nan if self.full_scale is None else self.full_scale,
            _config_vector(self.config), chunks_per_row=2)
        self._row = np.zeros(1, dtype=np.int64)
        self.reset()

    def reset(self) -> None:
        """Drop buffered samples (the patch angle, if located, is kept)."""
        located = getattr(self, "patch_angle", None)
        self.patch_angle: float | None = self._given_angle if located is None else located
        self._state.reset(self._row)
        self._locating: list[np.ndarray] = []  # (4, k) chunks while the angle is unknown
        # the last time taken, and how many of _times are not yet checked against the rate
        self._clock = np.array([-math.inf, 0.0])
        self._times = np.zeros(2 * _tracker.SPACING_CHECK)

    def push(self, t: Any, circumferential: Any, encoder_angle: Any, speed: Any
             ) -> list[RevolutionEstimate]:
        """Add samples; return the revolutions completed by them (possibly none)."""
        batch = self.push_arrays(t, circumferential, encoder_angle, speed)
        if batch is None:
            return []
        f, ints = batch.floats.tolist(), batch.ints.tolist()
        return [RevolutionEstimate(r, *fl, n, code == OK, REASONS[code])
                for fl, (r, n, code) in zip(f, ints, strict=True)]

    def push_arrays(self, t: Any, circumferential: Any, encoder_angle: Any, speed: Any
                    ) -> _tracker.Pushed | None:
        """:meth:`push` with the revolutions as the kernel's arrays (with each window's
        speed statistics, :class:`~estimators.tracker_kernel.Pushed`), None when none."""
        tt, x, phi, v = _as_chunk(t, circumferential, encoder_angle, speed)
        if len(tt) == 0:
            return None
        self.accept_times(tt)
        return self.push_accepted(tt, x, phi, v)

    def accept_times(self, tt: np.ndarray) -> None:
        """Check that the sample times ``tt`` (1-D float64, not empty) are finite,
        increase and continue the record at the sample rate (ValueError if not) and take
        them as its end: what
        :meth:`push_arrays` checks before it buffers samples (the pipeline checks a step's
        times so before it runs, then buffers through its own kernel)."""
        # one compiled pass (tracker_kernel.accept_times); the spacing against the rate
        # over what has arrived, every SPACING_CHECK samples
        held = int(self._clock[1])
        if held + len(tt) > len(self._times):
            grown = np.zeros(2 * (held + len(tt)))
            grown[:held] = self._times[:held]
            self._times = grown
        fs = self.sample_rate_hz
        code, value = _tracker.accept_times(tt, self._clock, self._times, fs)
        if code == 0:
            return
        if code in (1, 2):
            _check_times(tt)  # (its message)
        if code == 3:
            raise ValueError(f"t must continue after the last pushed sample (t={value!r}),"
                             f" got t[0]={tt[0]!r}")
        if code in (4, 5):
            raise ValueError(f"sample_rate_hz={fs:g} does not match the sample times: samples are "
                             f"{value * 1e3:.4g} ms apart ({1.0 / value:.6g} Hz)")
        # code 6: a spacing more than 2 % off; their median decides
        _check_spacing(self._times[:int(self._clock[1])], fs)
        self._clock[1] = 0.0

    def push_accepted(self, tt: np.ndarray, x: np.ndarray, phi: np.ndarray, v: np.ndarray
                      ) -> _tracker.Pushed | None:
        """Buffer samples whose times :meth:`accept_times` took (while the patch angle is
        not known, until it is located) and return the revolutions they complete."""
        if self.patch_angle is None:
            self._locating.append(np.stack((tt, x, phi, v)))
            self._try_locate()
            if self.patch_angle is None:
                return None
            held = np.concatenate(self._locating, axis=1)  # located: track what is held
            self._locating.clear()
            tt, x, phi, v = held
        out = self._state.push(self._row, *(np.ascontiguousarray(a).reshape(1, -1)
                                            for a in (tt, x, phi, v)), self.patch_angle)
        return out if out.env.size else None

    def _try_locate(self) -> None:
        buf = np.concatenate(self._locating, axis=1)
        self._locating = [buf]
        phis = buf[2]
        fin = np.isfinite(phis)
        if np.any(fin) and phis[fin][-1] - phis[fin][0] >= 3.0 * TWO_PI:
            try:
                self.patch_angle = locate_patch(buf[0], buf[1], phis, revolutions=3)
                return
            except ValueError:
                self._locating = [buf[:, int(np.flatnonzero(phis >= phis[fin][-1] - TWO_PI)[0]):]]
        held = self._locating[0]
        capacity = self._state.capacity
        if held.shape[1] > capacity:
            self._locating = [held[:, held.shape[1] - capacity // 2:]]

    @property
    def pending(self) -> int:
        """Samples buffered."""
        held = sum(c.shape[1] for c in self._locating)
        return held + int(self._state.length[0])
