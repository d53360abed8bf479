"""Road surfaces (friction parameters of the brush tire) and roads made of them.

A surface sets friction only — static and kinetic μ and the sliding-speed law; the tread
stiffness, relaxation length and contact patch are the tire's. Each catalogue surface is
fitted so that its steady-state μ–slip curves, for the passenger car's tire at its static
load and speeds of 5–30 m/s, match Burckhardt's speed-extended curve for that surface
(Burckhardt 1993, *Fahrwerktechnik: Radschlupf-Regelsysteme*; Kiencke & Nielsen 2005,
*Automotive Control Systems*, §7.1 and Table 7.1):

    μ_B(s, v) = (c1·(1 − exp(−c2·s)) − c3·s)·exp(−c4·s·v) ,   s = −κ ∈ [0, 1] (brake slip)

The fit is made by ``scripts/fit_surfaces.py``; ``tire-env curves`` prints the table at
10, 20 and 30 m/s and ``tests/test_surfaces.py`` holds every surface to it (where the one
tire cannot reach a reference, the test and docs/physics.md say by how much).
"""

from __future__ import annotations

import bisect
import dataclasses
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from tire_env._validation import bounded, check_choice, check_real, validate_fields

SPEED_DECAY = 0.02
"""c4 [s/m] of the speed-extended Burckhardt curve, every surface: the low end of the
range 0.02–0.04 s/m of Kiencke & Nielsen (2005, §7.1). At the low end so that a locked
wheel on dry asphalt keeps the drag factor of accident-reconstruction tables at low
sliding speed (0.7–1.0 below ~15 m/s; Fricke 1990, *Traffic Accident Reconstruction*,
Northwestern University Traffic Institute)."""


@dataclass(frozen=True)
class Burckhardt:
    """Burckhardt's reference curve, speed-extended (Kiencke & Nielsen 2005, §7.1):

        μ(s, v) = (c1(1 − e^{−c2 s}) − c3 s) · e^{−c4 s v} ,   s = brake slip, v = speed

    c1, c2, c3 are the static curve (v → 0, Table 7.1); the factor e^{−c4 s v} is the
    fall of friction with the sliding speed s·v.
    """

    c1: float
    c2: float
    c3: float
    c4: float = SPEED_DECAY

    def mu(self, brake_slip: np.ndarray | float, speed: float = 0.0) -> np.ndarray:
        """|μ| at brake slip s = −κ ∈ [0, 1] and speed v [m/s]."""
        s = np.asarray(brake_slip, dtype=float)
        return (self.c1 * (1.0 - np.exp(-self.c2 * s)) - self.c3 * s) * np.exp(
            -self.c4 * s * speed)

    def peak(self, speed: float = 0.0, points: int = 20001) -> tuple[float, float]:
        """(brake slip at the peak, peak μ) at a speed; at v = 0 analytically,
        s* = ln(c1 c2 / c3)/c2, else on a grid of ``points`` slips."""
        if speed == 0.0:
            if self.c3 <= 0.0:
                return 1.0, float(self.mu(1.0))
            s = min(1.0, float(np.log(self.c1 * self.c2 / self.c3) / self.c2))
            return s, float(self.mu(s))
        grid = np.linspace(0.0, 1.0, points)
        mu = self.mu(grid, speed)
        i = int(np.argmax(mu))
        return float(grid[i]), float(mu[i])


@dataclass(frozen=True)
class Surface:
    """Friction parameters of one road surface for the brush tire.

    Attributes:
        name: catalogue name.
        mu_static: μ_s, limits adhesion in the contact patch [-].
        mu_kinetic: μ_k0, sliding friction at zero sliding speed [-] (≤ μ_s).
        mu_sliding: μ_∞, sliding friction at high sliding speed [-] (≤ μ_k0).
        stribeck_speed: v_St of the decay μ_k(v_s) = μ_∞ + (μ_k0 − μ_∞)e^{−v_s/v_St} [m/s].
        reference: Burckhardt coefficients the surface was fitted to, if any.

    A surface sets friction only; the tread stiffness, relaxation length and contact
    patch are the tire's (:class:`~tire_env.params.TireParams`).
    """

    name: str = "custom"
    mu_static: float = bounded(1.0, 0.0, 3.0, low_open=True)
    mu_kinetic: float = bounded(0.9, 0.0, 3.0)
    mu_sliding: float = bounded(0.8, 0.0, 3.0)
    stribeck_speed: float = bounded(10.0, 0.0, 1e3, low_open=True)
    reference: Burckhardt | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"Surface.name must be a non-empty string, got {self.name!r}")
        validate_fields(self)
        if self.mu_kinetic > self.mu_static:
            raise ValueError(
                f"Surface.mu_kinetic={self.mu_kinetic!r} exceeds mu_static={self.mu_static!r}; "
                "allowed range [0, mu_static]")
        if self.mu_sliding > self.mu_kinetic:
            raise ValueError(
                f"Surface.mu_sliding={self.mu_sliding!r} exceeds mu_kinetic={self.mu_kinetic!r}; "
                "allowed range [0, mu_kinetic]")
        if self.reference is not None and not isinstance(self.reference, Burckhardt):
            raise TypeError("Surface.reference must be a Burckhardt or None")

    def replace(self, **changes: object) -> Surface:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


# Burckhardt's coefficients (Kiencke & Nielsen 2005, Table 7.1).
BURCKHARDT = MappingProxyType({
    "dry_asphalt": Burckhardt(1.2801, 23.99, 0.52),
    "wet_asphalt": Burckhardt(0.857, 33.822, 0.347),
    "dry_concrete": Burckhardt(1.1973, 25.168, 0.5373),
    "cobblestone_dry": Burckhardt(1.3713, 6.4565, 0.6691),
    "cobblestone_wet": Burckhardt(0.4004, 33.708, 0.1204),
    "snow": Burckhardt(0.1946, 94.129, 0.0646),
    "ice": Burckhardt(0.05, 306.39, 0.0),
})

# Fitted by scripts/fit_surfaces.py (passenger-car tire at its static load, 5–30 m/s,
# against the speed-extended Burckhardt curves): (μ_s, μ_k0, μ_∞, v_St [m/s]).
# Figures in tests/test_surfaces.py and `tire-env curves`.
_FITTED = {
    "dry_asphalt": (1.694, 1.112, 0.3927, 10.4),
    "wet_asphalt": (1.124, 0.7848, 0.2714, 9.36),
    "dry_concrete": (1.602, 1.045, 0.3567, 8.867),
    "cobblestone_dry": (0.9771, 0.9771, 0.3509, 11.58),
    "cobblestone_wet": (0.4133, 0.3806, 0.1346, 12.59),
    "snow": (0.2262, 0.1897, 0.06693, 10.46),
    "ice": (0.04974, 0.04974, 0.0, 50.64),
}

SURFACES = MappingProxyType({
    name: Surface(name, *vals, reference=BURCKHARDT[name]) for name, vals in _FITTED.items()
})
"""The surface catalogue by name (read-only)."""


def get_surface(surface: str | Surface) -> Surface:
    """A catalogue surface by name, a TOML/JSON file (:mod:`tire_env.param_files`), or a
    user's :class:`Surface` unchanged.

    Raises:
        ValueError: unknown name (the message lists the valid ones), or a bad file.
        TypeError: neither a name nor a :class:`Surface`.
    """
    if isinstance(surface, Surface):
        return surface
    from tire_env.param_files import is_param_file, load_surface

    if is_param_file(surface):
        return load_surface(surface)
    if isinstance(surface, str):
        return SURFACES[check_choice("surface", surface, SURFACES)]
    raise TypeError(
        f"surface must be a name {sorted(SURFACES)} or a Surface, got {type(surface).__name__}")


@dataclass(frozen=True)
class Road:
    """Surfaces placed by travelled distance: segment i covers [starts[i], starts[i+1]).

    Build one with :meth:`uniform`, :meth:`mu_jump`, :meth:`patch`, :meth:`checkerboard`
    or directly from ``(start_distance, surface)`` pairs; the first segment starts at 0.
    """

    segments: tuple[tuple[float, Surface], ...]

    def __init__(self, segments: Iterable[tuple[float, str | Surface]]):
        segs = []
        for i, item in enumerate(segments):
            try:
                start, surf = item
            except (TypeError, ValueError):
                raise ValueError(
                    f"Road.segments[{i}] must be a (start_distance, surface) pair, got {item!r}"
                ) from None
            start = check_real(f"Road.segments[{i}] start", start, 0.0)
            segs.append((start, get_surface(surf)))
        if not segs:
            raise ValueError("Road.segments must hold at least one (start, surface) pair")
        if segs[0][0] != 0.0:
            raise ValueError(f"Road.segments[0] must start at 0 m, got {segs[0][0]!r}")
        for i in range(1, len(segs)):
            if segs[i][0] <= segs[i - 1][0]:
                raise ValueError(
                    f"Road.segments starts must increase; segment {i} starts at {segs[i][0]!r} "
                    f"after {segs[i - 1][0]!r}")
        object.__setattr__(self, "segments", tuple(segs))
        object.__setattr__(self, "_starts", [s for s, _ in segs])

    @classmethod
    def uniform(cls, surface: str | Surface) -> Road:
        """One surface everywhere."""
        return cls([(0.0, surface)])

    @classmethod
    def mu_jump(cls, before: str | Surface, after: str | Surface, at: float) -> Road:
        """``before`` up to ``at`` metres, ``after`` beyond (high→low or low→high μ)."""
        at = check_real("at", at, 0.0, low_open=True)
        return cls([(0.0, before), (at, after)])

    @classmethod
    def patch(cls, base: str | Surface, patch: str | Surface, start: float,
              length: float) -> Road:
        """``base`` with one patch of ``patch`` over [start, start + length)."""
        start = check_real("start", start, 0.0, low_open=True)
        length = check_real("length", length, 0.0, low_open=True)
        return cls([(0.0, base), (start, patch), (start + length, base)])

    @classmethod
    def checkerboard(cls, first: str | Surface, second: str | Surface, length: float,
                     count: int = 20) -> Road:
        """Alternating segments of ``length`` metres, ``count`` of them, then ``first``."""
        length = check_real("length", length, 0.0, low_open=True)
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            raise ValueError(f"count must be a positive integer, got {count!r}")
        return cls([(i * length, first if i % 2 == 0 else second) for i in range(count + 1)])

    @property
    def starts(self) -> Sequence[float]:
        """Start distance of each segment [m]."""
        return self._starts  # type: ignore[attr-defined]

    @property
    def surfaces(self) -> tuple[Surface, ...]:
        """Surface of each segment."""
        return tuple(s for _, s in self.segments)

    @property
    def is_uniform(self) -> bool:
        """True when all segments are the same surface."""
        return all(s == self.segments[0][1] for _, s in self.segments)

    def index_at(self, distance: float) -> int:
        """Segment index at a travelled distance [m]."""
        return max(bisect.bisect_right(self._starts, distance) - 1, 0)  # type: ignore[attr-defined]

    def surface_at(self, distance: float) -> Surface:
        """Surface at a travelled distance [m]."""
        return self.segments[self.index_at(distance)][1]

    @property
    def label(self) -> str:
        """``name`` for a uniform road, ``A->B`` for a μ-jump, ``A->B->A`` for a patch."""
        names = [s.name for _, s in self.segments]
        return names[0] if self.is_uniform else "->".join(names)


def as_road(road: str | Surface | Road) -> Road:
    """A surface name, a :class:`Surface` (uniform road) or a :class:`Road`."""
    if isinstance(road, Road):
        return road
    if isinstance(road, str | Surface):
        return Road.uniform(road)
    raise TypeError(
        f"road must be a surface name {sorted(SURFACES)}, a Surface or a Road, got "
        f"{type(road).__name__}")


def surface_choice(name: str) -> str:
    """Validate a catalogue surface name (for CLIs and env keywords)."""
    return check_choice("surface", name, SURFACES)
