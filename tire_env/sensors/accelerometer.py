"""The in-tire accelerometer's acquisition chain, apart from what it is mounted on:
its specification (:class:`AccelerometerSpec`, :func:`default_accelerometer`), its sample
clock (:class:`SampleClock`), what it delivers (:class:`TireSamples`), and the parts of
its output every emulation shares: the band-limited noise as an AR(1) at the output rate
(:class:`OutputNoise`, :func:`ar1`, :func:`unit_ar1`) and the ADC (:func:`adc_read`).
:mod:`tire_env.sensors.intelligent_tire` emulates the sensor on the liner contour with
them and gives these names too.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from tire_env._validation import bounded, check_real, validate_fields
from tire_env.params import GRAVITY, TireParams, VehicleParams, get_vehicle

MIN_SAMPLE_RATE = 250.0
"""Lowest supported accelerometer sample rate [Hz]."""
MAX_SAMPLE_RATE = 20000.0
"""Highest supported accelerometer sample rate [Hz]."""

_AR_MATRIX_N = 64  # up to this many output samples the output noise is one matrix product
_minimum = np.minimum
_maximum = np.maximum
_rint = np.rint  # what np.round does for decimals=0


def adc_read(y: np.ndarray, adc: tuple[float, float, float, float] | None,
             full_scale: float) -> np.ndarray:
    """Saturation and quantisation of the accelerometer's output: ``adc`` is
    (1/LSB, LSB, −full scale, full scale − LSB) of :attr:`AccelerometerSpec.lsb`, or None
    without an ADC (saturation at ±``full_scale`` only)."""
    if adc is not None:
        return _minimum(_maximum(_rint(y * adc[0]) * adc[1], adc[2]), adc[3])
    return _minimum(_maximum(y, -full_scale), full_scale)


# --- sensor parameters -----------------------------------------------------------------


@dataclass(frozen=True)
class AccelerometerSpec:
    """The in-tire triaxial accelerometer and its acquisition chain.

    The defaults are a ±500 g MEMS sensor of the kind used inside passenger-car tires,
    sampled at the paper's 1 kHz. :func:`default_accelerometer` picks a smaller range
    (and proportionally lower noise) for small tires such as the robot's.
    """

    sample_rate_hz: float = bounded(
        1000.0, MIN_SAMPLE_RATE, MAX_SAMPLE_RATE, doc="output sample rate f_s [Hz]")
    range_g: float = bounded(500.0, 0.0, 1.0e4, low_open=True, doc="full scale ±range [g]")
    noise_density: float = bounded(
        0.0196, 0.0, 10.0, doc="white noise density, each axis [m/s^2/√Hz] (2 mg/√Hz)")
    bandwidth_hz: float = bounded(
        0.0, 0.0, 1.0e6,
        doc="first-order −3 dB bandwidth [Hz]; 0: 0.4·f_s, the usual anti-alias setting")
    adc_bits: int = 16
    """ADC resolution over the full scale [bits] (0: no quantization)"""
    edge_length: float = bounded(
        0.0, 0.0, 1.0,
        doc="edge (transition) zone length along the liner [m]; 0: 0.15·R_l (8.6° of turn)")
    mounting_angle: float = bounded(
        0.0, -2.0 * math.pi, 2.0 * math.pi,
        doc="sensor angle from the contact centre when the encoder reads 0 [rad]")
    oversampling: int = 0
    """internal integration steps per output sample (0: enough for an 8 kHz grid)"""
    dropout_probability: float = bounded(
        0.0, 0.0, 1.0, high_open=True, doc="probability that a sample is lost (NaN) [-]")
    gravity: float = bounded(GRAVITY, 0.0, 20.0, doc="g seen by the sensor [m/s^2] (0: none)")

    def __post_init__(self) -> None:
        validate_fields(self)
        for name, low, high in (("adc_bits", 0, 32), ("oversampling", 0, 256)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or not (
                    low <= value <= high):
                raise ValueError(f"AccelerometerSpec.{name}={value!r} is not valid; allowed an "
                                 f"integer in [{low}, {high}]")
            object.__setattr__(self, name, int(value))
        if self.adc_bits and self.adc_bits < 4:
            raise ValueError(f"AccelerometerSpec.adc_bits={self.adc_bits!r} is not valid; allowed "
                             f"0 (no quantization) or 4..32")

    @property
    def bandwidth(self) -> float:
        """The first-order bandwidth in use [Hz]."""
        return self.bandwidth_hz if self.bandwidth_hz > 0.0 else 0.4 * self.sample_rate_hz

    @property
    def full_scale(self) -> float:
        """Saturation level [m/s^2]."""
        return self.range_g * GRAVITY

    @property
    def lsb(self) -> float:
        """ADC step [m/s^2] (0 without quantization)."""
        return 2.0 * self.full_scale / 2.0**self.adc_bits if self.adc_bits else 0.0

    @property
    def internal_steps(self) -> int:
        """Internal integration steps per output sample."""
        if self.oversampling:
            return self.oversampling
        return max(1, math.ceil(8000.0 / self.sample_rate_hz - 1e-9))

    @property
    def noise_rms(self) -> float:
        """Output noise RMS per axis after the bandwidth filter [m/s^2] (ρ·√(π/2·f_c))."""
        return self.noise_density * math.sqrt(0.5 * math.pi * self.bandwidth)

    def replace(self, **changes: Any) -> AccelerometerSpec:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


_SMALL_TIRE_RADIUS = 0.2  # [m] below this the default sensor is the small-range one


def default_accelerometer(vehicle: str | VehicleParams | TireParams, *,
                          sample_rate_hz: float = 1000.0) -> AccelerometerSpec:
    """The default sensor for a vehicle (or tire): ±500 g, 2 mg/√Hz on car-size tires;
    ±50 g, 0.2 mg/√Hz on small tires (R < 0.2 m, e.g. the robot's, whose centripetal
    acceleration at 2 m/s is only ~3 g)."""
    tire = vehicle if isinstance(vehicle, TireParams) else get_vehicle(vehicle).tire
    fs = check_real("sample_rate_hz", sample_rate_hz, MIN_SAMPLE_RATE, MAX_SAMPLE_RATE)
    if tire.radius < _SMALL_TIRE_RADIUS:
        return AccelerometerSpec(sample_rate_hz=fs, range_g=50.0, noise_density=0.00196)
    return AccelerometerSpec(sample_rate_hz=fs)


# --- the sample clock ------------------------------------------------------------------


class SampleClock:
    """A fixed-rate sample clock, independent of the physics step.

    Sample k is taken at ``offset + k/rate_hz``; integer indices, so no drift
    accumulates over long runs. :meth:`take` returns the samples of an interval and
    advances, so consecutive intervals never repeat or skip a sample.
    """

    def __init__(self, rate_hz: float, offset: float = 0.0) -> None:
        self.rate_hz = check_real("rate_hz", rate_hz, 0.0, 1e9, low_open=True)
        self.offset = check_real("offset", offset)
        self._next: int | None = None

    def reset(self) -> None:
        """Forget the position: the next :meth:`take` starts at its own interval."""
        self._next = None

    @property
    def next_index(self) -> int | None:
        """Index of the next sample to be taken (None before the first interval)."""
        return self._next

    def take(self, t_start: float, t_end: float) -> np.ndarray:
        """Indices of the samples with times in (t_start, t_end], [t_start, t_end] the
        first time; the clock then waits for the sample after ``t_end``."""
        first, last = self._take_range(t_start, t_end)
        return np.arange(first, last + 1, dtype=np.int64)

    def _take_range(self, t_start: float, t_end: float) -> tuple[int, int]:
        """:meth:`take` as the first and last index (an empty interval: last < first)."""
        if t_end < t_start:
            raise ValueError(f"t_end={t_end!r} is before t_start={t_start!r}")
        if self._next is None:
            first = math.ceil((t_start - self.offset) * self.rate_hz - 1e-7)
        else:
            first = max(self._next, math.floor((t_start - self.offset) * self.rate_hz + 1e-7) + 1)
        last = math.floor((t_end - self.offset) * self.rate_hz + 1e-7)
        self._next = max(last + 1, first)
        return first, last

    def times(self, indices: np.ndarray) -> np.ndarray:
        """Times of sample indices [s]."""
        return self.offset + indices / self.rate_hz


# --- the emulator ----------------------------------------------------------------------


class TireSamples(NamedTuple):
    """Samples of the intelligent tire over one interval.

    ``t`` has shape (n,); every other array has shape (..., n), the leading axes those
    of the physics states (none for one wheel, (N,) for N wheels on the same clock).
    """

    t: np.ndarray
    """sample times [s]"""
    radial: np.ndarray | None
    """radial specific force, toward the wheel centre [m/s^2] (None with
    ``axes="circumferential"``)"""
    circumferential: np.ndarray
    """circumferential specific force, in the direction of motion [m/s^2]"""
    lateral: np.ndarray | None
    """lateral specific force [m/s^2] (noise only: no lateral slip here; None with
    ``axes="circumferential"``)"""
    encoder_angle: np.ndarray
    """encoder angle, quantized to its counts [rad]"""
    encoder_omega: np.ndarray
    """wheel speed from the encoder [rad/s]"""
    true_contact_length: np.ndarray
    """contact length 2a of the tire model at the sample time [m] (for scoring)"""
    true_angle: np.ndarray
    """true wheel angle [rad]"""
    true_omega: np.ndarray
    """true wheel speed [rad/s]"""
    true_normal_load: np.ndarray | None
    """normal load [N] if it was given to :meth:`IntelligentTire.step`, else None"""


class OutputNoise(NamedTuple):
    """The first-order lag (pole ``a``) driven by white noise ``sigma`` on the internal
    grid, read every m-th sample: an AR(1) process (module docstring)."""

    rho: float
    """AR(1) factor a^m between two output samples"""
    sigma_out: float
    """innovation σ_m between two output samples"""
    a: float
    sigma: float

    @classmethod
    def of(cls, a: float, m: int, sigma: float) -> OutputNoise:
        return cls(a**m, math.sqrt(_lag_var(a, sigma, m)), a, sigma)

    def first(self, lag: int) -> float:
        """σ of the first output sample, ``lag`` internal samples after the filter's start
        value x₀ (which holds the full σ)."""
        return math.sqrt(self.a ** (2 * lag) * self.sigma**2 + _lag_var(self.a, self.sigma, lag))

    def first_scale(self, lag: int) -> float:
        """:meth:`first` over ``sigma_out``: what the first output sample's innovation is
        scaled by (1 where σ_out underflows to 0 and the noise is off)."""
        return self.first(lag) / self.sigma_out if self.sigma_out > 0.0 else 1.0


def _lag_var(a: float, sigma: float, k: int) -> float:
    """Variance the lag accumulates from k white-noise innovations."""
    return (1.0 - a) ** 2 * sigma**2 * (1.0 - a ** (2 * k)) / (1.0 - a * a) if a < 1.0 \
        else 0.0


def ar1(x: np.ndarray, e_prev: Any, rho: float,
        cache: dict[int, tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """e_k = ρ·e_{k−1} + x_k along the last axis of the innovations x (..., n), from the
    value e_prev (...,) before the first: one matrix product up to ``_AR_MATRIX_N``
    samples (:func:`ar_matrices`, kept in ``cache`` by n), scipy's lfilter beyond. The
    sensor's output noise and vibration, single wheel and vector env, pass through this."""
    n = x.shape[-1]
    if n <= _AR_MATRIX_N:
        mats = cache.get(n)
        if mats is None:
            mats = cache[n] = ar_matrices(rho, n)
        return x @ mats[0] + np.asarray(e_prev)[..., None] * mats[1]
    from scipy.signal import lfilter

    # (e_prev broadcast to the rows: a scalar start, e.g. a fresh batch, is every row's)
    zi = rho * np.broadcast_to(np.asarray(e_prev, dtype=float), x.shape[:-1])
    e, _zf = lfilter([1.0], [1.0, -rho], x, axis=-1, zi=zi[..., None])
    return e


def unit_ar1(z: np.ndarray, fresh: Any, e_prev: Any, rho: float,
             cache: dict[int, tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """The unit-variance AR(1) e_k = ρ·e_{k−1} + √(1 − ρ²)·z_k from the normals z (..., n);
    where ``fresh`` (a bool, or one per row) the first sample starts stationary (e = z)."""
    x = z * math.sqrt(1.0 - rho * rho)
    x[..., 0] = np.where(fresh, z[..., 0], x[..., 0])
    return ar1(x, np.where(fresh, 0.0, e_prev), rho, cache)


def ar_matrices(rho: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """e = innovations @ lt + e_prev·pw for e_k = ρ·e_{k−1} + innovation_k, k < n:
    lt[i, k] = ρ^(k−i) for k ≥ i (else 0), pw[k] = ρ^(k+1)."""
    k = np.arange(n)
    lag = k[None, :] - k[:, None]
    lt = np.where(lag >= 0, rho ** np.maximum(lag, 0), 0.0)
    return lt, rho ** (k + 1.0)
