"""How far the emulated in-tire sensor falls short of the ideal one: its error sources.

The kinematic emulation (:mod:`tire_env.sensors.intelligent_tire`) puts the
circumferential peaks exactly on the tire model's patch edges and sees a smooth road. A
real intelligent tire does not; :class:`SensorRealism` adds, each switchable (a zero
turns it off) and each seeded from the sensor's own generator:

1. **Where the peaks are.** The belt leaves the circle before the leading edge and
   returns to it after the trailing edge: the carcass bends over a zone beyond the
   footprint whose length is set by the belt's bending stiffness against the inflation
   pressure (a beam on an elastic foundation whose stiffness grows with the pressure:
   decay length ∝ p^(−1/4); Pacejka 2012, ch. 9, the flexible-ring tire). The peaks
   therefore lead the leading edge and lag the trailing edge by ``bending_length`` (at
   the reference pressure, as a fraction of the tire radius); the peak-to-peak time is a
   biased proxy of the contact length whose bias relative to the length falls with the
   load (the zone does not grow with the footprint). The pressure distribution also
   shifts forward by the rolling-resistance lever e = f_r·R (M_y = f_r·F_z·R; the
   forward-shifted vertical force of MF-Swift, Pacejka 2012, ch. 9–10), f_r growing with speed as
   f_r(V) = f_r0·(1 + (V/V_r)²) (V_r = 33 m/s: f_r doubles at about 120 km/h; the
   quadratic speed term of the rolling-resistance models, e.g. SAE J2452): the entry
   peak leads by l_b + e, the exit lags by l_b − e.
2. **Vibration in the patch.** While the sensor is in the footprint its tread block hits
   the road and rides over the texture: band-limited vibration on the circumferential
   axis (a first-order band to :data:`VIBRATION_CORNER` in series with the sensor's own
   bandwidth, so a faster sensor sees more of it, up to the belt's band), RMS growing
   as V^1.5 (``vibration_exponent``: between V^0.5, a road texture of ISO 8608 waviness 2
   seen through a fixed band, and V², the tread block's impact, a kinematic acceleration
   like the peaks themselves) and scaled by the surface's macrotexture
   (:data:`TEXTURE`: cobblestone far rougher than asphalt).
   In-tire accelerometers show this in-patch content clearly above the sensor noise and
   rising with speed (Savaresi, Tanelli et al., IFAC 2006; Singh & Taheri, Vibration
   2(2), 2019, who classify the road from it); the density here is set so that the
   paper's own peak picking lands in the paper's error band (``calibration``).
3. **Pressure and temperature.** The cold pressure is set with a gauge (``pressure_std``
   of the set value) and the gas temperature at the start differs from run to run
   (``temperature_std``) and rises while driving (``warmup_rate``); at constant volume
   the absolute pressure follows the temperature (ideal gas). The footprint then changes
   at the same load: δ ∝ p^(−n) (the tire's ``pressure_exponent``) and a ∝ √δ for a small
   deflection, so a ∝ p^(−n/2); the load network sees only the length and the speed.
   The forces of the tire model stay those of the nominal pressure (a second-order
   effect on the stop; the sensor sees the drifted footprint).
4. **Installation and acquisition.** The sensor's axis is tilted against the
   circumferential direction by a glueing error (``tilt_std``): the circumferential
   reading takes sin(tilt) of the radial one (ω²R outside the patch, dropping to ~0
   inside it). (Its radius differs from the liner's by the container's height tolerance,
   ~0.5 mm: that scales the amplitudes by ~0.2 % and moves no peak, so it is left out.)
   The ADC trigger jitters (``jitter_std``: the sample is taken at
   t + δt, so the sensor's angle is off by ω·δt). The encoder's code wheel runs
   eccentric (``eccentricity``: a once-per-revolution angle error A·sin(φ + φ₀), a run-out
   of 0.05 mm on a 50 mm code radius is 1 mrad).
5. **Range.** The accelerometer saturates at its full scale (±500 g for car tires, the
   range of the in-tire MEMS sensors in use); that is the spec's ``range_g``, applied to
   every axis.

Presets (:data:`PRESETS`): ``"paper"`` — the sensor as good as the paper's, calibrated
(``tests/test_calibration.py``) so that the paper's own algorithm at 1 kHz lands in its
error band; ``"ideal"`` — none of the above (the kinematic sensor).

The episode (run) constants are drawn once when the sensor is built
(:func:`draw_constants`); the per-sample draws (jitter, vibration) come from one stream
of standard normals, per step first the jitter of each internal sample, then the
vibration of each output sample.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from tire_env._validation import bounded, validate_fields

P_ATM = 101325.0
"""Atmospheric pressure [Pa] (gauge → absolute)."""
T_REF = 293.15
"""Gas temperature of the set (cold) pressure [K]."""
SHIFT_SPEED = 33.0
"""V_r of f_r(V) = f_r0·(1 + (V/V_r)²) [m/s] (f_r doubles near 120 km/h)."""
VIBRATION_SPEED = 10.0
"""Reference speed of the vibration density [m/s]."""
VIBRATION_CORNER = 1500.0
"""Upper corner of the in-patch vibration [Hz]: tread-block impacts and texture reach the
liner through the tread and belt, whose transmission falls off above ~1–2 kHz (the
in-patch content of in-tire accelerometers that the road-classification studies use lies
below ~2 kHz: Singh & Taheri 2019)."""

TEXTURE = {
    "dry_asphalt": 1.0, "wet_asphalt": 1.0, "dry_concrete": 0.8,
    "cobblestone_dry": 3.0, "cobblestone_wet": 3.0, "snow": 0.5, "ice": 0.3,
}
"""In-patch vibration of each surface relative to dense asphalt [-]: scaled with the
macrotexture depth (ISO 13473-1 mean profile depth: dense asphalt ~0.5–1 mm, brushed
concrete slightly less, cobblestone setts several mm with joints); snow damps the
impacts, ice is smooth. A surface not listed counts as asphalt."""


SMALL_TIRE_RADIUS = 0.2
"""Below this radius [m] a tire is the robot's kind: a solid rubber wheel without tread
blocks (the same split as the default accelerometer's range)."""
SMALL_TIRE_VIBRATION = 0.1
"""In-patch vibration of such a wheel relative to a treaded tire's [-]: without tread
blocks no block impacts, only the road texture (its sensor's noise density is a tenth of
the car sensor's as well)."""


def tire_vibration_factor(tire_radius: float) -> float:
    """:data:`SMALL_TIRE_VIBRATION` for a small tread-less wheel, else 1."""
    return SMALL_TIRE_VIBRATION if tire_radius < SMALL_TIRE_RADIUS else 1.0


def texture_of(surface: Any) -> float:
    """Texture factor of a surface (name or object with ``.name``)."""
    name = surface if isinstance(surface, str) else getattr(surface, "name", "")
    return TEXTURE.get(name, 1.0)


@dataclass(frozen=True)
class SensorRealism:
    """The error sources of the in-tire sensor (module docstring); all zero: ideal."""

    name: str = "custom"
    bending_length: float = bounded(
        0.0, 0.0, 0.2, doc="peak lead/lag beyond the edges at p_ref, fraction of R [-]")
    pressure_shift: bool = True
    """the rolling-resistance forward shift of the peaks (needs bending_length > 0)"""
    vibration_density: float = bounded(
        0.0, 0.0, 100.0,
        doc="in-patch vibration density at 10 m/s on asphalt [m/s^2/√Hz]")
    vibration_exponent: float = bounded(
        1.5, 0.0, 3.0, doc="the vibration RMS grows as (V/10 m/s)^this [-]")
    pressure_std: float = bounded(0.0, 0.0, 0.2, doc="set pressure scatter, fraction [-]")
    temperature_std: float = bounded(0.0, 0.0, 50.0, doc="start gas temperature scatter [K]")
    warmup_rate: float = bounded(0.0, 0.0, 1.0, doc="gas temperature rise while driving [K/s]")
    tilt_std: float = bounded(0.0, 0.0, 0.2, doc="axis tilt scatter [rad]")
    jitter_std: float = bounded(0.0, 0.0, 1e-4, doc="sample-time jitter RMS [s]")
    eccentricity: float = bounded(0.0, 0.0, 0.05, doc="encoder once-per-rev error [rad]")

    def __post_init__(self) -> None:
        validate_fields(self)
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"SensorRealism.name must be a non-empty string, got {self.name!r}")

    @property
    def ideal(self) -> bool:
        """No error source is on."""
        return not (self.bending_length or self.vibration_density or self.pressure_std
                    or self.temperature_std or self.warmup_rate or self.tilt_std
                    or self.jitter_std or self.eccentricity)

    def replace(self, **changes: Any) -> SensorRealism:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


PRESETS = {
    "ideal": SensorRealism("ideal"),
    "paper": SensorRealism(
        "paper",
        bending_length=0.015,  # 4.7 mm on the car's 0.31 m tire (≈5 % of its a at 4 kN)
        vibration_density=0.07,  # the paper's algorithm lands in its band (test_calibration)
        pressure_std=0.01,  # a digital gauge, ±2–3 kPa on 230 kPa
        temperature_std=2.0,
        warmup_rate=0.005,  # 0.3 K/min
        # 0.5° RMS: the kinematic contour's radial edge spikes are sharper than a real
        # carcass's, and through a tilt beyond ~1.5° they swamp the circumferential lobes
        tilt_std=math.radians(0.5),
        jitter_std=0.5e-6,
        eccentricity=1e-3,
    ),
}
"""The realism presets by name."""

DEFAULT = "paper"
"""Preset of the envs and the trailer campaign."""


def get_realism(realism: str | SensorRealism | None) -> SensorRealism:
    """A preset by name (None: ideal) or the object itself."""
    if realism is None:
        return PRESETS["ideal"]
    if isinstance(realism, SensorRealism):
        return realism
    if isinstance(realism, str) and realism in PRESETS:
        return PRESETS[realism]
    raise ValueError(f"sensor_realism={realism!r} is not valid; choose one of "
                     f"{sorted(PRESETS)} or pass a SensorRealism")


class Constants(NamedTuple):
    """What one run (episode) of one sensor draws once."""

    pressure_factor: float
    """p_set/p_nominal [-]"""
    temperature: float
    """gas temperature offset at the start [K]"""
    tilt: float
    """axis tilt [rad]"""
    encoder_phase: float
    """phase of the encoder's eccentricity [rad]"""


def draw_constants(realism: SensorRealism, rng: np.random.Generator) -> Constants:
    """The run's constants: three normals and a uniform from ``rng``, in this order."""
    z = rng.standard_normal(3)
    phase = float(rng.uniform(-math.pi, math.pi))
    return Constants(1.0 + realism.pressure_std * float(z[0]),
                     realism.temperature_std * float(z[1]), realism.tilt_std * float(z[2]),
                     phase)


class Patch(NamedTuple):
    """The per-tire constants the contour needs (from TireParams)."""

    radius: float
    pressure: float  # nominal gauge pressure [Pa]
    reference_pressure: float
    exponent: float
    rolling_resistance: float


def patch_of(tire: Any) -> Patch:
    return Patch(float(tire.radius), float(tire.inflation_pressure),
                 float(tire.reference_pressure), float(tire.pressure_exponent),
                 float(tire.rolling_resistance))


def pressure_ratio(realism: SensorRealism, c: Constants, patch: Patch, t: Any) -> Any:
    """p(t)/p_nominal: the set pressure and the gas temperature (ideal gas, constant volume)
    at time ``t`` since the start [s]."""
    # (a float time in float arithmetic: the same numbers without numpy's scalar overhead)
    since = max(t, 0.0) if type(t) is float else np.maximum(t, 0.0)
    temp = c.temperature + realism.warmup_rate * since
    p_set = patch.pressure * c.pressure_factor
    p_abs = (p_set + P_ATM) * (1.0 + temp / T_REF)
    return (p_abs - P_ATM) / patch.pressure


def sensed_scale(realism: SensorRealism, c: Constants, patch: Patch, t: Any
                 ) -> tuple[Any, Any]:
    """(f, l_b) of the half-length the sensor's peaks span, a_s = a·f + l_b, at time ``t``
    [s]: f = (p/p₀)^(−n/2) (1 without the pressure's error sources), l_b =
    l_b0·R·(p_ref/p)^(1/4) (0 without bending)."""
    ratio = pressure_ratio(realism, c, patch, t)
    f = ratio ** (-0.5 * patch.exponent) if (
        realism.pressure_std or realism.temperature_std or realism.warmup_rate) \
        else 1.0 + 0.0 * ratio
    if not realism.bending_length:
        return f, 0.0 * ratio
    p = patch.pressure * ratio
    return f, realism.bending_length * patch.radius * (patch.reference_pressure / p) ** 0.25


def sensed_patch(realism: SensorRealism, c: Constants, patch: Patch, half_length: Any,
                 omega: Any, t: Any) -> tuple[Any, Any]:
    """(half-length the sensor's peaks span [m], forward shift of their centre [m]).

    a_s = a·(p/p₀)^(−n/2) + l_b·(p_ref/p)^(1/4) (:func:`sensed_scale`), shift = f_r(V)·R
    (module docstring)."""
    f, lb = sensed_scale(realism, c, patch, t)
    a = half_length * f
    if not realism.bending_length:
        return a, 0.0
    shift = 0.0
    if realism.pressure_shift:
        v = np.abs(omega) * patch.radius
        shift = patch.rolling_resistance * patch.radius * (1.0 + (v / SHIFT_SPEED) ** 2)
    return a + lb, shift


def vibration_band(bandwidth_hz: float) -> float:
    """Corner of the vibration as the sensor reads it [Hz]: the belt's band f_v
    (:data:`VIBRATION_CORNER`) in series with the sensor's first-order f_c, as one
    first-order pole f_e = f_c·f_v/(f_c + f_v)."""
    return bandwidth_hz * VIBRATION_CORNER / (bandwidth_hz + VIBRATION_CORNER)


def vibration_rms(realism: SensorRealism, bandwidth_hz: float, speed: Any, texture: Any
                  ) -> Any:
    """RMS of the in-patch vibration at the output [m/s^2]: density ρ_v·(V/V_ref)^k·texture
    through the band of :func:`vibration_band`, RMS = ρ·√(π/2·f_e)."""
    return (realism.vibration_density * math.sqrt(0.5 * math.pi * vibration_band(bandwidth_hz))
            * (np.abs(speed) / VIBRATION_SPEED) ** realism.vibration_exponent * texture)


def vibration_pole(bandwidth_hz: float, sample_rate_hz: float) -> float:
    """AR(1) factor of the vibration between two output samples, exp(−2π·f_e/f_s): the
    unit-variance process e_k = ρ·e_{k−1} + √(1 − ρ²)·n_k that the RMS multiplies."""
    return math.exp(-2.0 * math.pi * vibration_band(bandwidth_hz) / sample_rate_hz)


def in_patch(position_angle: Any, half_angle: Any) -> Any:
    """1.0 where the sensor is within the patch |ψ| < θ (ψ any value), else 0.0."""
    return (np.cos(position_angle) > np.cos(half_angle)).astype(float)
