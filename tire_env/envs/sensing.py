"""The env's sensors and estimators: physics states of a control step in, estimates out.

Per control step the env records the K physics-step states; :class:`Sensing` turns them
into the samples the real car would have — the in-tire accelerometer and encoder, the
chassis accelerometer, the torque sensor and optionally GNSS — and feeds them to the
:class:`~estimators.pipeline.EstimatorPipeline`. The first four are one row of
:class:`~tire_env.envs.sensor_rows.SensorRows`, the arrays the vector env senses its N
wheels on (one compiled call a step); the three-axis samples (``all_axes=True``) take the
sensor objects of :mod:`tire_env.sensors` (:class:`~tire_env.sensors.IntelligentTire`,
:class:`~tire_env.sensors.vehicle.ChassisAccelerometer`, ...), with the same numbers. With ``estimate=False`` (observation
"true") the sensors and estimators are skipped entirely.

All randomness comes from generators spawned from the env's ``np_random`` at reset.

Sensor faults (``faults=``, :mod:`tire_env.envs.faults`) are applied to the samples
between the sensors and the pipeline; without faults that step is skipped entirely.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from estimators.kalman import KalmanParams
from estimators.load_net import LoadNetwork, cache_dir, find_cached, load_shipped
from estimators.pipeline import (
    EstimatorPipeline,
    PipelineConfig,
    StepSamples,
    load_window_for,
    standstill_offset,
)
from tire_env.envs.faults import FaultInjector, FaultSpec
from tire_env.params import GRAVITY, VehicleParams
from tire_env.sensors.accelerometer import TireSamples
from tire_env.sensors.encoder import Encoder
from tire_env.sensors.intelligent_tire import IntelligentTire, default_accelerometer
from tire_env.sensors.realism import get_realism, texture_of
from tire_env.sensors.vehicle import (
    ChassisAccelerometer,
    ChassisAccelerometerParams,
    GnssParams,
    GnssSpeed,
    TorqueSensor,
    TorqueSensorParams,
    level_acceleration,
)

ENCODER_COUNTS = 16384
"""Counts per revolution of the wheel encoder (the paper's "accurate encoder")."""

OMEGA_NOISE_STD = 0.004
"""ω noise [rad/s] the Kalman filter assumes for the encoder read at the sample rate. The
M/T speed over one sample is the mean over it, i.e. ω half a sample late — modelled in
the filter (``omega_lag``); what remains is the edge-timer jitter and the curvature of
ω within a sample."""

_ROW0 = np.zeros(1, dtype=np.int64)  # the one wheel's row of the sensor rows

STANDSTILL_HOLD = 0.5
"""Seconds of chassis-accelerometer samples the filter averages for its offset before an
episode of the multibody world, read at rest (part of a hill hold's ~2 s) or while the
car cruises at a steady speed (at the default noise, 0.05 m/s² white, the mean of 500
samples is good to 0.002 m/s²)."""

MULTIBODY_SPEED_CHANGE = 0.5
"""Largest relative change of the wheel speed over a revolution whose contact patch is
used for the load in the multibody world (the quasi-static world keeps the pipeline's
0.1: its load does not move). The revolution window is centred on the patch, so V̄ is the
speed at the patch under a steady deceleration; measured on ABS stops of the half car
(dry, wet, snow from 100 and 50 km/h) the per-revolution load error is 2.5 % RMS for
Δv/v < 0.05, 2.5–4.4 % for 0.1–0.5 and 16–24 % beyond 0.5 (the last revolutions below
≈3 m/s, where the patch lobes sink into the gravity ramp)."""

OFF_ESTIMATE = {"speed": 0.0, "wheel_speed": 0.0, "friction_force": 0.0, "normal_load": 0.0,
                "mu": 0.0, "slip": 0.0, "contact_length": 0.0, "wheel_accel": 0.0,
                "torque": 0.0, "nis": 0.0, "valid_speed": False, "valid_friction": False,
                "valid_load": False, "valid": False, "revolutions": 0, "gnss_fix": False,
                "load_speed_change": 0.0}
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
    """Sensors and estimator pipeline of one env (see the module docstring).

    The in-tire accelerometer emulates its circumferential axis only, the one the
    estimators use; ``all_axes=True`` emulates radial and lateral too, with the same
    circumferential numbers (:class:`~tire_env.sensors.IntelligentTire`, ``axes``), for
    the samples of :attr:`last_samples`.
    """

    def __init__(self, vehicle: VehicleParams, *, physics_dt: float, sensor_rate_hz: float,
                 samples_per_step: int, noise: float, gnss: bool, estimate: bool,
                 load_network: LoadNetwork | None = None, track_nis: bool = False,
                 faults: FaultSpec = (), world: str = "quasi_static",
                 nominal_load: float | None = None, all_axes: bool = False,
                 realism: Any = None, mu_jerk_psd: float | None = None):
        self.vehicle = vehicle
        self.dt = physics_dt
        self.rate = sensor_rate_hz
        self.k = samples_per_step
        self.noise = noise
        self.use_gnss = gnss
        self.estimate = estimate
        self.multibody = world == "multibody"
        self.all_axes = bool(all_axes)
        self.realism = get_realism(realism)
        self._texture_surface: Any = None  # the surface whose texture the sensor has
        self._samples: Any = None  # the in-tire samples of the last control step
        self._pending: Any = None  # ... as the sensor rows' readings, until asked for
        self._states: list[tuple[float, ...]] = []
        self.injector: FaultInjector | None = None
        if not estimate:
            if faults:
                raise ValueError("faults= needs the estimators: they act on the sensor "
                                 "samples, which observation='true' does not simulate; use "
                                 "observation='estimated' or 'both'")
            return
        self.load_net = _check_network(load_network, vehicle, sensor_rate_hz)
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
            # how fast μ may move: the filter's default (kalman.MU_JERK_PSD) unless the
            # manoeuvre's own is known (the robot experiment's gradual brake ramp)
            jerk_psd=None if mu_jerk_psd is None
            else (vehicle.mass * GRAVITY) ** 2 * float(mu_jerk_psd),
            # the half car's chassis a_x is both axles' deceleration, not this wheel's
            # Fx/m: the filter's vehicle form takes it as the speed's input (kalman.py)
            accel_input=world == "multibody",
        )
        self.pipeline = EstimatorPipeline(
            PipelineConfig(kalman=kp,
                           nominal_load=vehicle.normal_load if nominal_load is None
                           else nominal_load,
                           sample_rate_hz=sensor_rate_hz,
                           load_window=load_window_for(sensor_rate_hz),
                           patch_angle=(-spec.mounting_angle) % (2.0 * math.pi),
                           full_scale=spec.full_scale,
                           gnss_latency=GnssParams().latency, track_nis=track_nis,
                           rolling_resistance=vehicle.tire.rolling_resistance,
                           encoder_resolution=2.0 * math.pi / ENCODER_COUNTS,
                           # the consistency checks of a_x against the wheel need the
                           # single-wheel model; the half car's chassis does not follow it
                           consistency_checks=world == "quasi_static",
                           # the half car's load moves while it brakes: revolutions of a
                           # steady deceleration are used (MULTIBODY_SPEED_CHANGE)
                           # and its load moves with the deceleration between them
                           **({"max_speed_change": MULTIBODY_SPEED_CHANGE,
                               "load_transfer_gain": vehicle.load_transfer_gain}
                              if self.multibody else {})),
            self.load_net)
        # the sensors as one row of the arrays the vector env senses its N wheels on; the
        # three-axis samples, and control steps too long for the rows' patterns (over
        # MAX_ROW_SAMPLES internal samples), keep the sensor objects
        # (:mod:`tire_env.sensors`), with the same circumferential numbers
        self._rows: Any = None
        if not self.all_axes:
            from tire_env.envs.sensor_rows import MAX_ROW_SAMPLES, SensorRows

            self._substeps = round(self.k / (self.rate * self.dt))
            try:
                rows = SensorRows(1, self, self._substeps)
            except ValueError:  # (more internal samples a step than the rows take)
                rows = None
            if rows is not None and rows.sched.max_samples()[0] < MAX_ROW_SAMPLES:
                self._rows = rows
                self._step_index = np.zeros(1, dtype=np.int64)
        if faults:
            self.injector = FaultInjector(faults, sample_rate_hz=sensor_rate_hz,
                                          encoder_resolution=2.0 * math.pi / ENCODER_COUNTS,
                                          accel_range=self.accel_params.range, gnss=gnss)

    # ---- episode ---------------------------------------------------------------------------
    def reset(self, rng: np.random.Generator, world: Any, scenario: Any) -> None:
        """New generators for every random component, sensors and estimators at rest."""
        if not self.estimate:
            return
        seeds = rng.integers(0, 2**63 - 1, size=4)
        gens = [np.random.default_rng(int(s)) for s in seeds]
        if self.injector is not None:  # drawn after the sensors': same noise as without
            self.injector.reset(np.random.default_rng(int(rng.integers(0, 2**63 - 1))))
        self._texture_surface = None
        self._texture = 1.0  # (the sensor object's until the surface is known)
        if self._rows is not None:
            self._rows.reset(_ROW0, [gens[:3]])
            self._step_index[0] = 0
            self.tire = self.chassis = self.torque = None
        else:
            enc = Encoder(ENCODER_COUNTS, sample_rate_hz=self.rate,
                          omega_window=1.0 / self.rate)
            self.tire = IntelligentTire(self.vehicle, self.tire_spec, encoder=enc,
                                        rng=gens[0], noise_draw="output",
                                        axes="all" if self.all_axes else "circumferential",
                                        realism=self.realism)
            self.chassis = ChassisAccelerometer(self.accel_params, rng=gens[1],
                                                scale=self.noise)
            self.chassis.reset()
            self.torque = TorqueSensor(self.torque_params, rng=gens[2], scale=self.noise)
        self.gnss = GnssSpeed(GnssParams(), rng=gens[3], scale=self.noise) \
            if self.use_gnss else None
        s, o = world.state, world.outputs
        self._last = (world.time, float(s.angle), float(s.omega), float(o.half_length),
                      float(s.ax), float(o.wheel_torque), float(s.v), float(o.fz))
        offset = 0.0
        if self.multibody:
            self._last += world.chassis_accelerometer()
            offset = self._standstill(world, gens[1])
        self.pipeline.reset(float(s.omega), accel_offset=offset)

    def _standstill(self, world: Any, rng: np.random.Generator) -> float:
        """The accelerometer's offset, read before the episode while the car's true
        acceleration is zero.

        The half car's chassis accelerometer reads gravity along its axis: on a grade
        g·sin(grade), which it cannot tell from acceleration (level_acceleration). Before
        an episode the car either stood still, and a hill-hold function keeps its brake
        applied for about 2 s after the driver releases the pedal (Bosch Automotive
        Handbook, 9th ed., brake-control systems: hill hold control), or cruised at a
        steady speed, where the wheel speeds say the acceleration is zero and the
        reading is the grade (the principle of grade estimation from a longitudinal
        accelerometer and the wheel speeds: Lingman and Schmidtbauer, "Road slope and
        vehicle mass estimation using Kalman filtering", Vehicle System Dynamics 37
        suppl., 2002). The filter takes the mean of the last :data:`STANDSTILL_HOLD` s
        of those samples (estimators.pipeline.standstill_offset), with the sensor's own
        bias and noise. The samples come from a child of the accelerometer's generator,
        so every other random stream is the one without the hold.
        """
        f0, pitch0 = world.chassis_accelerometer()
        n = max(1, round(STANDSTILL_HOLD * self.rate))
        hold = ChassisAccelerometer(self.accel_params, rng=rng.spawn(1)[0], scale=self.noise)
        hold.bias = float(self._rows.bias[0]) if self._rows is not None else self.chassis.bias
        return standstill_offset(level_acceleration(hold.measure(np.full(n, f0)),
                                                    np.full(n, pitch0)))

    def initial_estimate(self) -> dict[str, Any]:
        """Estimates before the first step."""
        return dict(self.pipeline.last) if self.estimate else dict(OFF_ESTIMATE)

    def begin_step(self) -> list[tuple[float, ...]] | None:
        """Start the rows of a control step; returns the list the physics steps' rows go
        to (what :meth:`record` appends), None without estimators."""
        if self.estimate:
            self._states = [self._last]
            return self._states
        return None

    def begin_rows(self, n: int) -> np.ndarray | None:
        """:meth:`begin_step` for a step of ``n`` physics steps recorded at once: the
        step's rows as an array (n + 1, 8), the last step's end first (the world's
        ``advance(out=rows[1:])`` fills the rest); None without estimators."""
        if self.estimate and not self.multibody:
            rows = np.empty((n + 1, len(self._last)))
            rows[0] = self._last
            self._states = rows
            return rows
        return None

    def record(self, world: Any) -> None:
        """Store the state after one physics step."""
        if self.estimate:
            s, o = world.state, world.outputs
            # end_step makes one float64 array of the rows: no float() per value here
            row = (world.time, s.angle, s.omega, o.half_length, s.ax, o.wheel_torque, s.v,
                   o.fz)
            if self.multibody:
                row += world.chassis_accelerometer()
            self._states.append(row)

    def end_step(self, world: Any = None) -> dict[str, Any]:
        """Samples of the control step → estimates (``world``: for the surface's texture
        under the wheel; None keeps the last one)."""
        if not self.estimate:
            return dict(OFF_ESTIMATE)
        st = self._states if type(self._states) is np.ndarray else \
            np.array(self._states, dtype=float)
        self._last = tuple(st[-1].tolist())
        if self._rows is not None:
            return self._end_rows(st, world)
        if world is not None and self.tire.constants is not None \
                and self.realism.vibration_density:
            surface = world.surface
            if surface is not self._texture_surface:
                self._texture_surface = surface
                self.tire.texture = texture_of(surface)
        t, angle, omega, half, ax, torque, _, fz = st.T[:8]
        samples = self.tire.step(t, angle, omega, half, hub_accel_x=ax, normal_load=fz)
        # zero-order hold: a sample at time t_j reads the physics step that contains it
        # (the ceil and the clip in float math on the ~10 sample times: the same indices
        # as the array expression, without its six small numpy calls)
        t0, dt, last = float(t[0]), self.dt, len(t) - 1
        idx = np.array([min(max(math.ceil((tj - t0) / dt - 1e-9), 1), last)
                        for tj in samples.t.tolist()], dtype=np.intp)
        if self.multibody:
            # the half car's accelerometer is on the chassis: it reads the specific force
            # along its tilted axis, levelled with the ride-height pitch (level_acceleration)
            f_body, pitch = st.T[8:]
            accel = level_acceleration(self.chassis.measure(f_body[idx]), pitch[idx])
        else:
            accel = self.chassis.measure(ax[idx])
        tau = self.torque.measure(torque[idx])
        self._samples = samples
        return self._estimate(st, samples.t, samples.circumferential, samples.encoder_angle,
                              samples.encoder_omega, accel, tau)

    def _estimate(self, st: np.ndarray, t: np.ndarray, circumferential: np.ndarray,
                  encoder_angle: np.ndarray, encoder_omega: np.ndarray, accel: np.ndarray,
                  torque: np.ndarray) -> dict[str, Any]:
        """The step's readings (at the output times ``t``; ``st`` the physics rows) with
        the GNSS speed and the injected faults, into the estimators."""
        gnss = self.gnss.measure(t, np.interp(t, st[:, 0], st[:, 6])) if self.gnss else None
        step = StepSamples(t=t, circumferential=circumferential, encoder_angle=encoder_angle,
                           encoder_omega=encoder_omega, accel=accel, torque=torque, gnss=gnss)
        if self.injector is not None:
            step = self.injector.apply(step)
        return dict(self.pipeline.update(step))

    def _end_rows(self, st: np.ndarray, world: Any) -> dict[str, Any]:
        """:meth:`end_step` on the sensor rows (one wheel): the compiled sensor step
        :func:`tire_env.core.sensing.sense_rows`, then the estimators."""
        rows = self._rows
        n = self._step_index
        sched = rows.sched
        t_out = None
        if st.shape[0] != self._substeps + 1:  # an episode's end within the step
            g, t_out = sched.partial(int(n[0]), st.shape[0] - 1)
        else:
            if int(n[0]) >= len(sched.group_of):
                sched.lookup(n)
            g = sched.groups[int(sched.group_of[n[0]])]
        texture = None
        if not rows.real.ideal and rows.real.vibration_density:
            if world is not None and world.surface is not self._texture_surface:
                self._texture_surface = world.surface
                self._texture = texture_of(world.surface)
            texture = self._texture
        rows.begin(n, texture)
        rows.rec[:, 0, :st.shape[0]] = st.T[1:6]
        # the half car's accelerometer is on the chassis: it reads the specific force
        # along its tilted axis, levelled with the ride-height pitch (level_acceleration)
        body = None
        if self.multibody:
            body = np.zeros((1, self._substeps + 1))
            body[0, :st.shape[0]] = st[:, 8]
        t_out, y, true_angle, true_omega, length, enc_angle, enc_omega, accel, tau = \
            rows.sense(_ROW0, g, n, body, t_out)[:, 0]
        if self.multibody:
            accel = level_acceleration(accel, st[g.zoh, 9])
        n[0] += 1
        self._pending = (t_out, y, enc_angle, enc_omega, length, true_angle, true_omega,
                         st[:, 7], g)
        return self._estimate(st, t_out, y, enc_angle, enc_omega, accel, tau)

    @property
    def last_samples(self) -> Any:
        """The in-tire samples of the last control step (a
        :class:`~tire_env.sensors.TireSamples`; None before the first)."""
        if self._pending is not None:
            t_out, y, enc_angle, enc_omega, length, true_angle, true_omega, fz, g = \
                self._pending
            self._pending = None
            self._samples = TireSamples(
                t=t_out, radial=None, circumferential=y, lateral=None,
                encoder_angle=enc_angle, encoder_omega=enc_omega, true_contact_length=length,
                true_angle=true_angle, true_omega=true_omega,
                true_normal_load=(fz @ g.lin)[g.first_out::self._rows.sched.m])
        return self._samples

    def active_faults(self, t: float) -> tuple[str, ...]:
        """Kinds of the faults injected at time ``t`` (the truth; () without faults)."""
        return self.injector.active_kinds(t) if self.injector is not None else ()


def retrain_command(vehicle: VehicleParams, rate: float) -> str:
    """The one ``tire-env retrain-load`` command that trains (and caches) the load network
    for this vehicle's tire at this rate."""
    from tire_env.params import get_vehicle

    base = vehicle.name if vehicle.name in ("passenger_car", "robot", "trailer") \
        else "passenger_car"
    ref = get_vehicle(base).tire
    parts = [f"--tire {f.name}={getattr(vehicle.tire, f.name)!r}"
             for f in dataclasses.fields(vehicle.tire)
             if getattr(vehicle.tire, f.name) != getattr(ref, f.name)]
    return " ".join([f"tire-env retrain-load --vehicle {base}", *parts,
                     f"--sample-rate {rate:g}"])


def _find_network(vehicle: VehicleParams, rate: float) -> LoadNetwork:
    """The shipped network of the family member nearest to the rate if it fits the tire,
    else the one ``tire-env retrain-load`` cached for this tire, else a ValueError naming
    the command that makes it."""
    from tire_env.calibration import tire_fingerprint
    from tire_env.params import VEHICLES

    fp = tire_fingerprint(vehicle.tire)
    # the vehicle's own name first, then any preset whose tire it has (a renamed or
    # re-massed vehicle on a preset's tire: the network depends on the tire alone)
    for name in (vehicle.name, *(n for n in VEHICLES if n != vehicle.name)):
        try:
            net = load_shipped(name, rate)
        except ValueError:
            continue
        if _mismatch(net, vehicle) == []:
            return net
    cached = find_cached(vehicle.name, fp, rate)
    if cached is not None:
        return LoadNetwork.load(cached)
    raise ValueError(
        f"vehicle={vehicle.name!r}, sensor_rate_hz={rate:g}: no load network for this tire "
        f"(none ships for it, none in the cache {cache_dir()}); make it with: "
        f"{retrain_command(vehicle, rate)} — or pass load_network= (a .npz or "
        f"LoadNetwork), or use observation='true'")


def _mismatch(net: LoadNetwork, vehicle: VehicleParams) -> list[str]:
    stored = net.metadata.get("tire_fingerprint")
    if not isinstance(stored, dict):
        return []
    tire = vehicle.tire
    # every constant of the tire the network was trained for (the contact length and the
    # sensor's errors depend on most of them)
    return [f"{k}: trained {stored[k]!r}, vehicle {getattr(tire, k)!r}" for k in
            sorted(stored) if hasattr(tire, k) and not math.isclose(
                float(stored[k]), float(getattr(tire, k)), rel_tol=1e-9, abs_tol=1e-12)]


def _check_network(net: LoadNetwork | None, vehicle: VehicleParams, rate: float
                   ) -> LoadNetwork:
    """The load network for this tire and sample rate (found by :func:`_find_network`
    when None), or a ValueError saying why the weights do not fit."""
    found = net is None
    if net is None:
        net = _find_network(vehicle, rate)
    if net.n_inputs != 2:
        raise ValueError(f"load_network takes {net.n_inputs} inputs (length, speed, "
                         "pressure); the env's estimator feeds it (length, speed) only")
    if not found and net.sample_rate_hz and not math.isclose(net.sample_rate_hz, rate,
                                                             rel_tol=1e-6):
        raise ValueError(f"load_network was trained at {net.sample_rate_hz:g} Hz, the env "
                         f"samples at sensor_rate_hz={rate:g}; retrain it (tire-env "
                         f"retrain-load --sample-rate {rate:g})")
    diff = _mismatch(net, vehicle)
    if diff:
        raise ValueError(f"load_network ({net.metadata.get('source', 'these weights')}, "
                         f"tire {net.tire_name!r}) does not fit the tire of vehicle="
                         f"{vehicle.name!r} ({'; '.join(diff)}): the contact length "
                         f"depends on these; make a network for this tire with: "
                         f"{retrain_command(vehicle, rate)} — or use observation='true'")
    return net
