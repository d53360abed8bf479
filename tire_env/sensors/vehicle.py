"""Vehicle sensors: chassis accelerometer, wheel-torque sensor, GNSS (VBOX) speed.

Each sensor reads the true signal at its sample instants and adds what a real sensor
adds: white noise, a bias drawn at reset (accelerometer), range saturation,
quantisation, and for GNSS a low rate and a latency. All randomness comes from the
``np.random.Generator`` passed in. The noise ``scale`` multiplies every noise figure
(0 gives an ideal sensor; the bias draw is scaled too).

Inputs broadcast over a leading batch axis: ``measure(x)`` takes ``(..., k)`` arrays of
k samples.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass

import numpy as np

from tire_env._validation import bounded, check_real, validate_fields
from tire_env.core import readings as _readings
from tire_env.params import GRAVITY
from tire_env.sensors.noise import NormalBlocks

_NO_NORMALS = np.zeros((0, 0))  # (a sensor without noise reads none)


def read_acceleration(a: np.ndarray, bias: np.ndarray, extra: np.ndarray,
                      normals: np.ndarray | None, std: float,
                      params: ChassisAccelerometerParams) -> np.ndarray:
    """The chassis accelerometer's readings (R, k) of the true a_x ``a`` (R, k) with each
    row's drawn ``bias`` (R,) and injected ``extra`` bias (R,): white noise σ = ``std``
    from the standard ``normals`` (R, k), saturation, quantisation (the compiled kernel
    :func:`tire_env.core.readings.acceleration_rows`). The single sensor and the vector
    env's wheels read through this."""
    out = np.empty(a.shape)
    _readings.acceleration_rows(a, bias, extra, _NO_NORMALS if normals is None else normals,
                                std, params.range, params.resolution, out)
    return out


def read_torque(torque: np.ndarray, normals: np.ndarray | None, std: float,
                params: TorqueSensorParams) -> np.ndarray:
    """The torque sensor's readings (R, k) of the true wheel torque (R, k): gain error,
    white noise σ = ``std`` from the standard ``normals`` (R, k), saturation,
    quantisation (:func:`tire_env.core.readings.torque_rows`)."""
    out = np.empty(torque.shape)
    _readings.torque_rows(torque, params.relative_error,
                          _NO_NORMALS if normals is None else normals, std, params.range,
                          params.resolution, out)
    return out


@dataclass(frozen=True)
class ChassisAccelerometerParams:
    """Single-axis longitudinal accelerometer on the chassis (the paper's robot has one)."""

    noise_std: float = bounded(0.05, 0.0, 10.0, doc="white noise σ [m/s^2]")
    bias_std: float = bounded(0.0, 0.0, 5.0, doc="σ of the bias drawn at reset [m/s^2]")
    range: float = bounded(16 * 9.81, 0.0, 1e4, low_open=True, doc="± full scale [m/s^2]")
    resolution: float = bounded(0.001, 0.0, 1.0, doc="quantisation step [m/s^2]")

    def __post_init__(self) -> None:
        validate_fields(self)


class ChassisAccelerometer:
    """Measures the body's longitudinal acceleration a_x."""

    def __init__(self, params: ChassisAccelerometerParams | None = None, *,
                 rng: np.random.Generator, scale: float = 1.0):
        self.params = params or ChassisAccelerometerParams()
        self.scale = check_real("noise scale", scale, 0.0, 100.0)
        self.rng = rng
        self._normals = NormalBlocks(rng)  # every draw (bias, noise) in order, in blocks
        self.bias = 0.0
        self.extra_bias = 0.0  # a bias step injected by a fault
        self._biases = np.zeros((2, 1))  # the two as the kernel's rows (set per read)

    @property
    def noise_std(self) -> float:
        """Effective white-noise σ [m/s^2] (what the Kalman filter's R should use)."""
        return self.params.noise_std * self.scale

    def reset(self) -> None:
        """Draw a new bias (σ = bias_std·scale)."""
        std = self.params.bias_std * self.scale
        # rng.normal(0, σ) is 0 + σ·z: the same number from the block
        self.bias = float(0.0 + std * self._normals.take(1)[0]) if std > 0 else 0.0
        self.extra_bias = 0.0

    def measure(self, ax: np.ndarray) -> np.ndarray:
        """Samples of the true a_x → measured a_x (noise, bias, saturation, quantisation)."""
        ax = np.asarray(ax, dtype=float)
        std = self.noise_std
        z = self._normals.take(ax.size).reshape(1, -1) if std > 0 else None
        biases = self._biases
        biases[0, 0], biases[1, 0] = self.bias, self.extra_bias
        return read_acceleration(np.ascontiguousarray(ax).reshape(1, -1), biases[0],
                                 biases[1], z, std, self.params).reshape(ax.shape)


def level_acceleration(specific_force: np.ndarray, pitch: np.ndarray,
                       gravity: float = GRAVITY) -> np.ndarray:
    """Longitudinal acceleration from a strapdown accelerometer tilted by ``pitch``.

    A chassis accelerometer reads the specific force a − g along its own axis; pitched
    by θ (nose up positive) on a level road that is f = a_x cos θ + (a_z + g) sin θ, so
    1° of braking dive reads as 0.17 m/s² of extra deceleration, which the speed
    integral accumulates. With θ from ride-height sensors and a_z ≈ 0,
    a_x = (f − g sin θ)/cos θ. A road grade is not seen by ride heights: g·sin(grade)
    stays in the result (the accelerometer cannot tell it from acceleration); the
    multibody world's envs read it before the episode, at rest or at a steady speed
    (``Sensing._standstill``).

    Args:
        specific_force: accelerometer samples [m/s^2].
        pitch: chassis pitch relative to the road at the samples, nose up positive [rad].
        gravity: g [m/s^2].
    """
    th = np.asarray(pitch, dtype=float)
    return (np.asarray(specific_force, dtype=float) - gravity * np.sin(th)) / np.cos(th)


@dataclass(frozen=True)
class TorqueSensorParams:
    """Wheel-torque measurement.

    For the robot the torque is the motor current times the torque constant (the paper:
    "in DC motors, the input current is proportional to the output torque"), so the
    noise is the current sensor's noise times k_t; for a car it stands for the torque
    computed from the measured brake pressure.
    """

    noise_std: float = bounded(10.0, 0.0, 1e4, doc="white noise σ [N m]")
    relative_error: float = bounded(0.0, 0.0, 0.5, doc="gain error (1 + e)·τ [-]")
    range: float = bounded(1e4, 0.0, 1e6, low_open=True, doc="± full scale [N m]")
    resolution: float = bounded(0.0, 0.0, 100.0, doc="quantisation step [N m]")

    def __post_init__(self) -> None:
        validate_fields(self)

    @classmethod
    def from_current_sensor(cls, current_noise_std: float, torque_constant: float,
                            max_current: float) -> TorqueSensorParams:
        """Current-based torque sensing: σ_τ = k_t·σ_I, range k_t·I_max."""
        return cls(noise_std=torque_constant * current_noise_std,
                   range=torque_constant * max_current, resolution=0.0)


class TorqueSensor:
    """Measures the net torque τ = τ_drive − τ_brake that acts on the wheel."""

    def __init__(self, params: TorqueSensorParams | None = None, *,
                 rng: np.random.Generator, scale: float = 1.0):
        self.params = params or TorqueSensorParams()
        self.scale = check_real("noise scale", scale, 0.0, 100.0)
        self.rng = rng
        self._normals = NormalBlocks(rng)

    @property
    def noise_std(self) -> float:
        """Effective white-noise σ [N m]."""
        return self.params.noise_std * self.scale

    def measure(self, torque: np.ndarray) -> np.ndarray:
        """Samples of the true wheel torque → measured torque."""
        tau = np.asarray(torque, dtype=float)
        std = self.noise_std
        z = self._normals.take(tau.size).reshape(1, -1) if std > 0 else None
        return read_torque(np.ascontiguousarray(tau).reshape(1, -1), z, std,
                           self.params).reshape(tau.shape)


@dataclass(frozen=True)
class GnssParams:
    """GNSS/VBOX speed over ground: low rate, noise, latency."""

    rate_hz: float = bounded(10.0, 0.0, 100.0, low_open=True, doc="output rate [Hz]")
    noise_std: float = bounded(0.1, 0.0, 10.0, doc="speed noise σ [m/s]")
    latency: float = bounded(0.1, 0.0, 1.0, doc="delay of each fix [s]")

    def __post_init__(self) -> None:
        validate_fields(self)


class GnssSpeed:
    """Speed fixes at ``rate_hz``, each reporting the speed ``latency`` seconds earlier.

    :meth:`measure` takes the sample times and true speeds of an interval (in time
    order, intervals consecutive) and returns an array of the same shape holding a fix
    where one arrives and NaN elsewhere.
    """

    def __init__(self, params: GnssParams | None = None, *, rng: np.random.Generator,
                 scale: float = 1.0):
        self.params = params or GnssParams()
        self.scale = check_real("noise scale", scale, 0.0, 100.0)
        self.rng = rng
        self.outage = False  # set by fault injection: no fixes arrive
        self.reset()

    @property
    def noise_std(self) -> float:
        """Effective speed noise σ [m/s]."""
        return self.params.noise_std * self.scale

    def reset(self) -> None:
        """Forget the history; the next fix is due at t = 0."""
        self._hist_t: list[float] = []
        self._hist_v: list[float] = []
        self._next_fix = 0.0

    def measure(self, t: np.ndarray, v: np.ndarray) -> np.ndarray:
        """True speeds at sample times → fixes (NaN where no fix arrives)."""
        t = np.asarray(t, dtype=float)
        v = np.asarray(v, dtype=float)
        out = np.full(v.shape, np.nan)
        self._hist_t.extend(t.tolist())
        self._hist_v.extend(v.tolist())
        period = 1.0 / self.params.rate_hz
        lat = self.params.latency
        for j, tj in enumerate(t):
            if tj + 1e-12 < self._next_fix + lat:
                continue
            t_fix = self._next_fix
            self._next_fix += period
            if self.outage:
                continue
            v_fix = float(np.interp(t_fix, self._hist_t, self._hist_v))
            if self.noise_std > 0:
                v_fix += float(self.rng.normal(0.0, self.noise_std))
            out[j] = max(v_fix, 0.0)
        # keep only the history the latency needs (a margin of one fix period)
        cutoff = self._next_fix - period
        drop = bisect.bisect_left(self._hist_t, cutoff) - 1
        if drop > 0:
            del self._hist_t[:drop], self._hist_v[:drop]
        return out
