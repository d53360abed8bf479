"""Road profile of the multibody world: constant grade, single bumps, ISO 8608 rough road.

Frame. ``x`` is the distance along the road's mean plane [m], the same distance by which
a :class:`~tire_env.surfaces.Road` places its surfaces; ``height(x)`` is the local
elevation of the surface *normal to* that mean plane [m] and ``slope(x)`` its derivative
dh/dx [-]. A constant grade tilts the mean plane as a whole; the multibody world keeps
the road frame horizontal and tilts gravity instead (``g = (−g sin θ, −g cos θ)`` in road
axes), which is exact for a constant grade and keeps bumps and roughness simple heights.
Uphill is positive: a grade of −5 % is a 5 % downhill.

Components, all placed by distance and summed:

* :class:`Bump` — one smooth cosine bump (or dip, for a negative height) of a given
  length, ``h = H/2·(1 − cos(2π(x − x₀)/ℓ))`` on ``[x₀, x₀ + ℓ]``.
* :class:`RoughRoad` — a random road of an ISO 8608 class, a sum of sinusoids over a
  spatial-frequency band (Shinozuka's spectral representation; ISO 8608:2016, Annex C):
  ``h(x) = Σ A_i cos(2π n_i (x − x₀) + φ_i)``, ``A_i = √(2 G_d(n_i) Δn_i)``, phases
  uniform from a :class:`numpy.random.Generator` handed in, with the class's
  displacement PSD ``G_d(n) = G_d(n₀)(n/n₀)^(−w)``, ``n₀ = 0.1`` cycle/m, waviness
  ``w = 2``, and cosine tapers at both ends of the section.

``height`` and ``slope`` are exact and vectorised (numpy). :meth:`RoadProfile.evaluator`
returns a fast scalar function ``x -> (h, dh/dx)`` for the physics step: bumps exactly,
rough sections from a fine table of exact values and slopes with cubic Hermite
interpolation (C¹; at the default 25 mm spacing the errors are ~1e-5 of the
height's and ~1e-3 of the slope's RMS).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from tire_env._validation import bounded, check_choice, check_real, validate_fields

ISO_8608_N0 = 0.1
"""Reference spatial frequency n₀ of ISO 8608 [cycle/m]."""

ISO_8608_CLASSES = MappingProxyType({
    "A": 16e-6, "B": 64e-6, "C": 256e-6, "D": 1024e-6,
    "E": 4096e-6, "F": 16384e-6, "G": 65536e-6, "H": 262144e-6,
})
"""G_d(n₀) [m^3] of each ISO 8608 road class: the geometric mean of the class band
(ISO 8608:2016, Table 2; class A is very good, C average, E and worse are off-road)."""

Evaluator = Callable[[float], tuple[float, float]]

MAX_BUMP_SLOPE = 2.0
"""Steepest flank a :class:`Bump` may have, max dh/dx = π·|H|/ℓ [-] (63°; the steepest
peaks of an ISO 8608 class H road reach ~1.9). The tire model follows the profile at the
contact point; a steeper flank is a step (a kerb), which it cannot represent."""
MAX_ROUGH_RMS = 1.0
"""Largest RMS height [m] and RMS slope [-] of a :class:`RoughRoad` — about twice those
of ISO 8608 class H (the roughest class; 0.49 m and 0.54 over the ISO band 0.011–2.83
cycle/m), so every class is accepted and absurd amplitudes are not."""


def iso8608_psd(n: Any, iso_class: str = "B", *, waviness: float = 2.0) -> Any:
    """Displacement PSD G_d(n) = G_d(n₀)·(n/n₀)^(−w) [m^3] of an ISO 8608 class."""
    gd0 = ISO_8608_CLASSES[check_choice("iso_class", iso_class, ISO_8608_CLASSES)]
    return gd0 * (np.asarray(n, dtype=float) / ISO_8608_N0) ** (-waviness)


@dataclass(frozen=True)
class Bump:
    """One smooth cosine bump: h = H/2·(1 − cos(2π(x − x₀)/ℓ)) on [x₀, x₀ + ℓ]."""

    position: float = bounded(10.0, doc="start x₀ of the bump along the road [m]")
    height: float = bounded(0.03, -1.0, 1.0, doc="peak height H [m] (negative: a dip)")
    length: float = bounded(0.5, 0.0, 100.0, low_open=True, doc="length ℓ along the road [m]")

    def __post_init__(self) -> None:
        validate_fields(self)
        slope = math.pi * abs(self.height) / self.length
        if slope > MAX_BUMP_SLOPE:
            raise ValueError(
                f"Bump.height={self.height!r} m over Bump.length={self.length!r} m gives a "
                f"flank slope of {slope:.3g}; the limit is {MAX_BUMP_SLOPE} (make the bump "
                f"longer than {math.pi * abs(self.height) / MAX_BUMP_SLOPE:.3g} m)")

    @property
    def end(self) -> float:
        """End of the bump along the road [m]."""
        return self.position + self.length

    def height_at(self, x: np.ndarray) -> np.ndarray:
        """Height [m] at the distances ``x`` (zero outside the bump)."""
        phase = 2.0 * np.pi * (x - self.position) / self.length
        inside = (x >= self.position) & (x <= self.end)
        return np.where(inside, 0.5 * self.height * (1.0 - np.cos(phase)), 0.0)

    def slope_at(self, x: np.ndarray) -> np.ndarray:
        """dh/dx [-] at the distances ``x``."""
        k = 2.0 * np.pi / self.length
        inside = (x >= self.position) & (x <= self.end)
        return np.where(inside, 0.5 * self.height * k * np.sin(k * (x - self.position)), 0.0)


def _as_float_tuple(name: str, values: Iterable[Any]) -> tuple[float, ...]:
    arr = np.asarray(tuple(values), dtype=float)
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D sequence of numbers")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return tuple(float(v) for v in arr)


@dataclass(frozen=True)
class RoughRoad:
    """A random rough-road section: a sum of sinusoids with an ISO 8608 spectrum.

    Build one with :meth:`iso8608`; the fields hold the drawn sinusoids so the profile is
    a plain, comparable, picklable value.

    Attributes:
        iso_class: ISO 8608 class letter the sinusoids were drawn for ("A" … "H").
        start: where the section begins along the road [m].
        length: section length [m].
        frequencies: spatial frequencies n_i [cycle/m].
        amplitudes: amplitudes A_i [m].
        phases: phases φ_i [rad].
        taper: length of the raised-cosine fade-in and fade-out at the ends [m].
    """

    iso_class: str
    start: float
    length: float
    frequencies: tuple[float, ...]
    amplitudes: tuple[float, ...]
    phases: tuple[float, ...]
    taper: float = 2.0

    def __post_init__(self) -> None:
        check_choice("RoughRoad.iso_class", self.iso_class, ISO_8608_CLASSES)
        object.__setattr__(self, "start", check_real("RoughRoad.start", self.start))
        object.__setattr__(self, "length", check_real("RoughRoad.length", self.length, 0.0,
                                                      1e5, low_open=True))
        object.__setattr__(self, "taper", check_real("RoughRoad.taper", self.taper, 0.0,
                                                     0.5 * self.length))
        freqs = _as_float_tuple("RoughRoad.frequencies", self.frequencies)
        amps = _as_float_tuple("RoughRoad.amplitudes", self.amplitudes)
        phases = _as_float_tuple("RoughRoad.phases", self.phases)
        if not len(freqs) == len(amps) == len(phases):
            raise ValueError(
                f"RoughRoad.frequencies, amplitudes and phases must have equal lengths, got "
                f"{len(freqs)}, {len(amps)}, {len(phases)}")
        if min(freqs) <= 0.0:
            raise ValueError("RoughRoad.frequencies must be > 0 cycle/m")
        if min(amps) < 0.0:
            raise ValueError("RoughRoad.amplitudes must be >= 0 m")
        a, k = np.asarray(amps), 2.0 * np.pi * np.asarray(freqs)
        with np.errstate(over="ignore"):  # an absurd amplitude overflows: refused below
            rms_h = math.sqrt(0.5 * float(np.sum(a * a)))
            rms_s = math.sqrt(0.5 * float(np.sum((a * k) ** 2)))
        if not (math.isfinite(rms_h) and math.isfinite(rms_s)) or rms_h > MAX_ROUGH_RMS \
                or rms_s > MAX_ROUGH_RMS:
            raise ValueError(
                f"RoughRoad.amplitudes give an RMS height of {rms_h:.3g} m and an RMS slope "
                f"of {rms_s:.3g}; the limit of each is {MAX_ROUGH_RMS} (about twice ISO 8608 "
                f"class H)")
        object.__setattr__(self, "frequencies", freqs)
        object.__setattr__(self, "amplitudes", amps)
        object.__setattr__(self, "phases", phases)

    @classmethod
    def iso8608(cls, iso_class: str, rng: np.random.Generator, *, start: float = 0.0,
                length: float = 200.0, n_min: float = 0.011, n_max: float = 2.83,
                components: int = 200, waviness: float = 2.0, taper: float = 2.0
                ) -> RoughRoad:
        """Draw a section of class ``iso_class`` with phases from ``rng``.

        Args:
            iso_class: "A" (very good) … "H"; A–C are paved roads.
            rng: the generator the phases are drawn from (e.g. the env's ``np_random``).
            start: start of the section along the road [m].
            length: section length [m].
            n_min: lowest spatial frequency [cycle/m] (ISO 8608 band: 0.011).
            n_max: highest spatial frequency [cycle/m] (ISO 8608 band: 2.83).
            components: number of sinusoids, on log-spaced frequency bands.
            waviness: PSD exponent w (ISO 8608: 2).
            taper: fade-in / fade-out length at the ends [m].
        """
        check_choice("iso_class", iso_class, ISO_8608_CLASSES)
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        n_min = check_real("n_min", n_min, 0.0, low_open=True)
        n_max = check_real("n_max", n_max, n_min, 100.0, low_open=True)
        waviness = check_real("waviness", waviness, 0.0, 5.0)
        if isinstance(components, bool) or not isinstance(components, int) or not (
                1 <= components <= 10_000):
            raise ValueError(f"components={components!r} is not valid; allowed 1 … 10000")
        edges = np.geomspace(n_min, n_max, components + 1)
        n = np.sqrt(edges[:-1] * edges[1:])  # band centres (geometric)
        dn = np.diff(edges)
        amps = np.sqrt(2.0 * iso8608_psd(n, iso_class, waviness=waviness) * dn)
        phases = rng.uniform(0.0, 2.0 * np.pi, components)
        return cls(iso_class, start, length, tuple(n), tuple(amps), tuple(phases), taper)

    @property
    def end(self) -> float:
        """End of the section along the road [m]."""
        return self.start + self.length

    @property
    def variance(self) -> float:
        """Variance of the untapered profile, Σ A_i²/2 [m^2]."""
        return float(0.5 * np.sum(np.square(self.amplitudes)))

    def _window(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Raised-cosine taper w(x) and dw/dx (zero outside the section)."""
        s = x - self.start
        w = np.where((s >= 0.0) & (s <= self.length), 1.0, 0.0)
        dw = np.zeros_like(x)
        if self.taper > 0.0:
            k = np.pi / self.taper
            for dist, sign in ((s, 1.0), (self.length - s, -1.0)):
                ramp = (dist >= 0.0) & (dist < self.taper)
                w = np.where(ramp, 0.5 * (1.0 - np.cos(k * dist)), w)
                dw = np.where(ramp, sign * 0.5 * k * np.sin(k * dist), dw)
        return w, dw

    def _series(self, x: np.ndarray, chunk: int = 4096) -> tuple[np.ndarray, np.ndarray]:
        """Untapered sum of sinusoids and its derivative at ``x``."""
        k = 2.0 * np.pi * np.asarray(self.frequencies)
        a = np.asarray(self.amplitudes)
        ph = np.asarray(self.phases)
        h = np.empty_like(x)
        dh = np.empty_like(x)
        for i in range(0, x.size, chunk):
            arg = np.outer(x[i:i + chunk] - self.start, k) + ph
            h[i:i + chunk] = np.cos(arg) @ a
            dh[i:i + chunk] = -np.sin(arg) @ (a * k)
        return h, dh

    def height_slope_at(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Height [m] and slope dh/dx [-] at the distances ``x`` (zero outside)."""
        w, dw = self._window(x)
        h, dh = self._series(x)
        return w * h, w * dh + dw * h

    def height_at(self, x: np.ndarray) -> np.ndarray:
        """Height [m] at the distances ``x`` (zero outside the section)."""
        return self.height_slope_at(x)[0]

    def slope_at(self, x: np.ndarray) -> np.ndarray:
        """dh/dx [-] at the distances ``x``."""
        return self.height_slope_at(x)[1]


@dataclass(frozen=True)
class RoadProfile:
    """Constant grade plus bumps and rough sections placed by distance (module docstring).

    The default is a flat, level road. Examples::

        RoadProfile(grade=-5.0)                               # 5 % downhill
        RoadProfile(bumps=(Bump(position=20.0, height=0.05, length=0.6),))
        RoadProfile(rough=(RoughRoad.iso8608("B", rng, start=0.0, length=300.0),))
    """

    grade: float = bounded(0.0, -100.0, 100.0,
                           doc="constant grade, rise over run in percent, uphill positive [%]")
    bumps: tuple[Bump, ...] = ()
    rough: tuple[RoughRoad, ...] = ()
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        validate_fields(self)
        for name, cls in (("bumps", Bump), ("rough", RoughRoad)):
            items = getattr(self, name)
            if isinstance(items, cls):
                items = (items,)
            try:
                items = tuple(items)
            except TypeError:
                raise TypeError(f"RoadProfile.{name} must be a sequence of {cls.__name__}"
                                ) from None
            for i, item in enumerate(items):
                if not isinstance(item, cls):
                    raise TypeError(f"RoadProfile.{name}[{i}] must be a {cls.__name__}, got "
                                    f"{type(item).__name__}")
            object.__setattr__(self, name, items)

    @classmethod
    def from_angle(cls, angle: float, **kwargs: Any) -> RoadProfile:
        """A profile whose grade is given as an angle θ [rad] (uphill positive)."""
        angle = check_real("angle", angle, -math.pi / 4, math.pi / 4)
        return cls(grade=100.0 * math.tan(angle), **kwargs)

    @property
    def angle(self) -> float:
        """Grade angle θ = atan(grade/100) [rad], uphill positive."""
        return math.atan(self.grade / 100.0)

    @property
    def is_flat(self) -> bool:
        """True when there are no bumps and no rough sections (a grade may remain)."""
        return not self.bumps and not self.rough

    def height(self, x: Any) -> np.ndarray:
        """Local height of the surface above the (graded) mean plane [m], vectorised."""
        xs = np.asarray(x, dtype=float)
        flat = np.atleast_1d(xs).ravel()
        out = np.zeros_like(flat)
        for part in self.bumps + self.rough:
            out += part.height_at(flat)
        return out.reshape(xs.shape)

    def slope(self, x: Any) -> np.ndarray:
        """Local slope dh/dx of the surface relative to the mean plane [-], vectorised."""
        xs = np.asarray(x, dtype=float)
        flat = np.atleast_1d(xs).ravel()
        out = np.zeros_like(flat)
        for part in self.bumps + self.rough:
            out += part.slope_at(flat)
        return out.reshape(xs.shape)

    def world_points(self, x: Any) -> tuple[np.ndarray, np.ndarray]:
        """Horizontal and vertical world coordinates [m] of the surface at road distance
        ``x`` (for drawing): the road frame rotated by the grade angle."""
        xs = np.asarray(x, dtype=float)
        h = self.height(xs)
        c, s = math.cos(self.angle), math.sin(self.angle)
        return xs * c - h * s, xs * s + h * c

    def evaluator(self, spacing: float = 0.025) -> Evaluator:
        """A fast scalar function ``x -> (height, slope)`` for the physics step.

        Bumps are evaluated exactly; rough sections by cubic Hermite interpolation in a
        table of exact heights and slopes every ``spacing`` metres (built once, cached).
        """
        spacing = check_real("spacing", spacing, 0.0, 0.5, low_open=True)
        key = ("evaluator", spacing)
        if key not in self._cache:
            self._cache[key] = _build_evaluator(self, spacing)
        return self._cache[key]

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_cache"] = {}
        return state


def _zero(x: float) -> tuple[float, float]:
    return 0.0, 0.0


def _bump_terms(bumps: tuple[Bump, ...]) -> Evaluator:
    ordered = sorted(bumps, key=lambda b: b.position)
    starts = [b.position for b in ordered]
    max_len = max(b.length for b in ordered)
    params = [(b.position, b.end, 0.5 * b.height, 2.0 * math.pi / b.length) for b in ordered]
    cos, sin = math.cos, math.sin

    def bumps_at(x: float) -> tuple[float, float]:
        h = 0.0
        s = 0.0
        for i in range(bisect.bisect_left(starts, x - max_len), bisect.bisect_right(starts, x)):
            x0, x1, half, k = params[i]
            if x <= x1:
                arg = k * (x - x0)
                h += half * (1.0 - cos(arg))
                s += half * k * sin(arg)
        return h, s

    return bumps_at


def _rough_table(section: RoughRoad, spacing: float) -> Evaluator:
    n = int(math.ceil(section.length / spacing))
    step = section.length / n
    nodes = section.start + step * np.arange(n + 1)
    h_nodes, s_nodes = section.height_slope_at(nodes)
    hs, ss = h_nodes.tolist(), s_nodes.tolist()
    x0, x1, last = section.start, section.end, n - 1

    def rough_at(x: float) -> tuple[float, float]:
        if x <= x0 or x >= x1:
            return 0.0, 0.0
        u = (x - x0) / step
        i = int(u)
        if i > last:
            i = last
        t = u - i
        h0, h1 = hs[i], hs[i + 1]
        m0, m1 = ss[i] * step, ss[i + 1] * step
        t2 = t * t
        t3 = t2 * t
        h = ((2 * t3 - 3 * t2 + 1) * h0 + (t3 - 2 * t2 + t) * m0
             + (-2 * t3 + 3 * t2) * h1 + (t3 - t2) * m1)
        dh = ((6 * t2 - 6 * t) * h0 + (3 * t2 - 4 * t + 1) * m0
              + (-6 * t2 + 6 * t) * h1 + (3 * t2 - 2 * t) * m1) / step
        return h, dh

    return rough_at


def _build_evaluator(profile: RoadProfile, spacing: float) -> Evaluator:
    parts: list[Evaluator] = []
    if profile.bumps:
        parts.append(_bump_terms(profile.bumps))
    parts += [_rough_table(r, spacing) for r in profile.rough]
    if not parts:
        return _zero
    if len(parts) == 1:
        return parts[0]

    def summed(x: float) -> tuple[float, float]:
        h = 0.0
        s = 0.0
        for part in parts:
            dh, ds = part(x)
            h += dh
            s += ds
        return h, s

    return summed


def as_profile(profile: RoadProfile | None) -> RoadProfile:
    """``None`` (a flat, level road) or a :class:`RoadProfile` unchanged."""
    if profile is None:
        return FLAT
    if isinstance(profile, RoadProfile):
        return profile
    raise TypeError(f"profile must be a RoadProfile or None, got {type(profile).__name__}")


FLAT = RoadProfile()
"""A flat, level road."""
