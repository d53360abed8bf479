"""The env's sensors and estimators: physics states of a control step in, estimates out.

Per control step the env records the K physics-step states; :class:`Sensing` turns them
into the samples the real car would have — the in-tire accelerometer and encoder
(:class:`~tire_env.sensors.IntelligentTire`), the chassis accelerometer, the torque
sensor and optionally GNSS — and feeds them to the
:class:`~estimators.pipeline.EstimatorPipeline`. With ``estimate=False`` (observation
"true") the sensors and estimators are skipped entirely.

All randomness comes from generators spawned from the env's ``np_random`` at reset.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from estimators.kalman import KalmanParams
from estimators.load_net import LoadNetwork, load_shipped
from estimators.pipeline import EstimatorPipeline, PipelineConfig, StepSamples
from tire_env.params import VehicleParams
from tire_env.sensors.encoder import Encoder
from tire_env.sensors.intelligent_tire import IntelligentTire, default_accelerometer
from tire_env.sensors.vehicle import (
    ChassisAccelerometer,
    ChassisAccelerometerParams,
    GnssParams,
    GnssSpeed,
    TorqueSensor,
    TorqueSensorParams,
)

ENCODER_COUNTS = 16384
"""Counts per revolution of the wheel encoder (the paper's "accurate encoder")."""

OMEGA_NOISE_STD = 0.004
"""ω noise [rad/s] the Kalman filter assumes for the encoder read at the sample rate. The
M/T speed over one sample is the mean over it, i.e. ω half a sample late — modelled in
the filter (``omega_lag``); what remains is the edge-timer jitter and the curvature of
ω within a sample."""

OFF_ESTIMATE = {"speed": 0.0, "wheel_speed": 0.0, "friction_force": 0.0, "normal_load": 0.0,
                "mu": 0.0, "slip": 0.0, "contact_length": 0.0, "wheel_accel": 0.0,
                "torque": 0.0, "nis": 0.0, "valid_speed": False, "valid_friction": False,
                "valid_load": False, "valid": False, "revolutions": 0, "gnss_fix": False}
"""``info["estimated"]`` when the estimators are off (observation="true")."""


def torque_sensor_params(vehicle: VehicleParams) -> TorqueSensorParams:
    """The robot senses torque through motor current (σ_I = 0.05 A); cars through brake
    pressure (σ = 0.4 % of τ_max)."""
    if vehicle.name == "robot":
        return TorqueSensorParams.from_current_sensor(0.05, vehicle.motor.torque_constant,
                                                      4.0 * vehicle.motor.max_torque
                                                      / vehicle.motor.torque_constant)
    return TorqueSensorParams(noise_std=0.004 * vehicle.brake.max_torque,
                              range=2.0 * vehicle.brake.max_torque)


class Sensing:
    """Sensors and estimator pipeline of one env (see the module docstring)."""

    def __init__(self, vehicle: VehicleParams, *, physics_dt: float, sensor_rate_hz: float,
                 samples_per_step: int, noise: float, gnss: bool, estimate: bool,
                 load_network: LoadNetwork | None = None, track_nis: bool = False):
        self.vehicle = vehicle
        self.dt = physics_dt
        self.rate = sensor_rate_hz
        self.k = samples_per_step
        self.noise = noise
        self.use_gnss = gnss
        self.estimate = estimate
        self._states: list[tuple[float, ...]] = []
        if not estimate:
            return
        self.load_net = load_network if load_network is not None else load_shipped(
            vehicle.name, sensor_rate_hz)
        self.accel_params = ChassisAccelerometerParams()
        self.torque_params = torque_sensor_params(vehicle)
        spec = default_accelerometer(vehicle, sample_rate_hz=sensor_rate_hz)
        if noise != 1.0:
            spec = spec.replace(noise_density=spec.noise_density * noise)
        self.tire_spec = spec
        kp = KalmanParams(
            mass=vehicle.mass, radius=vehicle.rolling_radius, inertia=vehicle.wheel.inertia,
            dt=1.0 / sensor_rate_hz,
            accel_noise_std=max(self.accel_params.noise_std * noise, 1e-3),
            omega_noise_std=OMEGA_NOISE_STD, omega_lag=0.5 / sensor_rate_hz,
            omega_model_psd=max(1e-2, (self.torque_params.noise_std * noise) ** 2
                                / sensor_rate_hz / vehicle.wheel.inertia**2),
        )
        self.pipeline = EstimatorPipeline(
            PipelineConfig(kalman=kp, nominal_load=vehicle.normal_load,
                           sample_rate_hz=sensor_rate_hz,
                           patch_angle=(-spec.mounting_angle) % (2.0 * math.pi),
                           full_scale=spec.full_scale,
                           gnss_latency=GnssParams().latency, track_nis=track_nis,
                           rolling_resistance=vehicle.tire.rolling_resistance),
            self.load_net)

    # ---- episode ---------------------------------------------------------------------------
    def reset(self, rng: np.random.Generator, world: Any, scenario: Any) -> None:
        """New generators for every random component, sensors and estimators at rest."""
        if not self.estimate:
            return
        seeds = rng.integers(0, 2**63 - 1, size=4)
        gens = [np.random.default_rng(int(s)) for s in seeds]
        enc = Encoder(ENCODER_COUNTS, sample_rate_hz=self.rate, omega_window=1.0 / self.rate)
        self.tire = IntelligentTire(self.vehicle, self.tire_spec, encoder=enc, rng=gens[0])
        self.chassis = ChassisAccelerometer(self.accel_params, rng=gens[1], scale=self.noise)
        self.chassis.reset()
        self.torque = TorqueSensor(self.torque_params, rng=gens[2], scale=self.noise)
        self.gnss = GnssSpeed(GnssParams(), rng=gens[3], scale=self.noise) \
            if self.use_gnss else None
        s, o = world.state, world.outputs
        self._last = (world.time, float(s.angle), float(s.omega), float(o.half_length),
                      float(s.ax), float(o.wheel_torque), float(s.v), float(o.fz))
        self.pipeline.reset(float(s.omega))

    def initial_estimate(self) -> dict[str, Any]:
        """Estimates before the first step."""
        return dict(self.pipeline.last) if self.estimate else dict(OFF_ESTIMATE)

    def begin_step(self) -> None:
        if self.estimate:
            self._states = [self._last]

    def record(self, world: Any) -> None:
        """Store the state after one physics step."""
        if self.estimate:
            s, o = world.state, world.outputs
            self._states.append((world.time, float(s.angle), float(s.omega),
                                 float(o.half_length), float(s.ax), float(o.wheel_torque),
                                 float(s.v), float(o.fz)))

    def end_step(self) -> dict[str, Any]:
        """Samples of the control step → estimates."""
        if not self.estimate:
            return dict(OFF_ESTIMATE)
        st = np.array(self._states)
        self._last = tuple(st[-1])
        t, angle, omega, half, ax, torque, v, fz = st.T
        samples = self.tire.step(t, angle, omega, half, hub_accel_x=ax, normal_load=fz)
        # zero-order hold: a sample at time t_j reads the physics step that contains it
        idx = np.clip(np.ceil((samples.t - t[0]) / self.dt - 1e-9).astype(int), 1, len(t) - 1)
        accel = self.chassis.measure(ax[idx])
        tau = self.torque.measure(torque[idx])
        gnss = self.gnss.measure(samples.t, np.interp(samples.t, t, v)) if self.gnss else None
        est = self.pipeline.update(StepSamples(
            t=samples.t, circumferential=samples.circumferential,
            encoder_angle=samples.encoder_angle, encoder_omega=samples.encoder_omega,
            accel=accel, torque=tau, gnss=gnss))
        self.last_samples = samples
        return {k: (float(v) if isinstance(v, float) and math.isfinite(v) else v)
                for k, v in est.items()}
