"""The sensors of one wheel or N as arrays: the state both envs' sensing runs on.

:class:`SensorRows` holds, for N wheels, what the sensor objects of
:mod:`tire_env.sensors` hold for one (the in-tire accelerometer's filter and noise state,
the encoder's history, the chassis accelerometer's bias, the normals each sensor's
generator draws, the physics states of the step) and senses a control step of any of
them with one call of the compiled kernel :func:`tire_env.core.sensing.sense_rows`.
The single env (:class:`tire_env.envs.sensing.Sensing`) runs it with N = 1, the vector env
(:class:`tire_env.envs.vector_sensors._VectorSensors`) with its N, in slices on its
threads; a wheel's numbers do not depend on which, or on the slicing.

The sample pattern of a control step (interpolation and filter matrices, output times, the
zero-order hold) depends only on its index since the episode's reset
(:class:`~tire_env.envs._vector_parts._Schedule`), so wheels at the same index share it.
The normals are drawn by each wheel's numpy generators ahead of the kernel, in blocks, in
the order the sensor objects draw them: same seed, same readings.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from tire_env.core import accelerometer as ka
from tire_env.core import sensing as _sensing
from tire_env.envs._vector_parts import _Group, _Schedule, _Stream
from tire_env.sensors.intelligent_tire import _SMALL_N
from tire_env.sensors.realism import (
    Constants,
    draw_constants,
    patch_of,
    sensed_scale,
    tire_vibration_factor,
)

MAX_ROW_SAMPLES = _SMALL_N
"""Most internal accelerometer samples a control step of the rows may hold (the sample
pattern's matrices; the single env keeps the sensor objects beyond)."""
_NOISE_BLOCK = 64  # control steps of noise drawn ahead per refill (at most)
_NOISE_BYTES = 32 * 2**20  # budget of the noise drawn ahead, all wheels together


class SensorRows:
    """The sensors of ``n`` wheels (see the module docstring).

    Args:
        n: wheels.
        sensing: the env's :class:`~tire_env.envs.sensing.Sensing` (its vehicle, physics
            step, sample rate, accelerometer specification, error sources, chassis and
            torque sensors' parameters and noise scale).
        substeps: physics steps per control step.
    """

    def __init__(self, n: int, sensing: Any, substeps: int) -> None:
        spec = sensing.tire_spec
        self.n = n
        self.sched = _Schedule(sensing.vehicle, spec, substeps, sensing.dt, sensing.rate,
                               sensing.realism)
        tire = self.sched._tire
        self.sigma_int = tire._sigma_int
        if spec.dropout_probability > 0.0:  # pragma: no cover - no env keyword sets it
            raise ValueError("accelerometer dropouts are not supported by the sensor rows")
        enc = tire.encoder  # the single env's encoder settings
        self._res = enc.resolution
        self._enc_rate = enc.sample_rate_hz
        self._enc_timer = enc.timer_resolution
        n_int, n_out = self.sched.max_samples()
        self.real = real = sensing.realism
        # steps drawn ahead per stream: fewer refills (a Python call per wheel each) with
        # more, memory grows with N × steps × draws per step. The budget is shared with
        # steps ∝ 1/√(draws per step), which gives the fewest refills per step for it
        # (the sensor's error sources draw ~8× more per step than each other stream)
        per = [n_out] * 3 + ([] if real.ideal else [n_int + n_out])
        share = _NOISE_BYTES / (8 * n * sum(math.sqrt(c) for c in per))
        steps = [int(min(_NOISE_BLOCK, max(4, share / math.sqrt(max(c, 1))))) for c in per]
        self.tire_noise = _Stream(n, steps[0] * n_out)
        self.accel_noise = _Stream(n, steps[1] * n_out)
        self.torque_noise = _Stream(n, steps[2] * n_out)
        # the sensor's error sources (IntelligentTire._contour / _vibration, per wheel): the
        # jitter and the vibration take their normals from one stream
        self.real_stream = _Stream(n, 0 if real.ideal else steps[3] * (n_int + n_out))
        self.real_c = np.zeros((4, n))  # Constants per wheel, one row per field
        self._one: Constants | None = None  # wheel 0's as floats (set at reset)
        self._real_patch = patch_of(sensing.vehicle.tire)
        self._texture_factor = tire_vibration_factor(sensing.vehicle.tire.radius)
        self.streams = [self.tire_noise, self.accel_noise, self.torque_noise] + (
            [] if real.ideal else [self.real_stream])  # what memory_bytes counts
        # the accelerometer kernel's constants (the template sensor's: the same tire,
        # specification and error sources) and per-wheel state (core.accelerometer)
        self.sc = tire.kernel_constants(spec.gravity)
        self._sc_lag: int | None = None  # the first output's lag noise_first is set for
        self.sst = ka.wheel_state(n)
        self.accel_params = sensing.accel_params
        self.torque_params = sensing.torque_params
        noise = sensing.noise
        self._accel_std = self.accel_params.noise_std * noise
        self._torque_std = self.torque_params.noise_std * noise
        self._bias_std = self.accel_params.bias_std * noise
        self.bias = np.zeros(n)
        self._hist_c = np.zeros((n, enc.window))
        self._hist_e = np.zeros((n, enc.window))
        self._enc_last = np.zeros((n, 2))  # read angle and time of the last sample
        # the physics states of the step each wheel's sensors read: angle, ω, contact
        # half-length, hub a_x, wheel torque at the k + 1 states (the vector env's physics
        # kernel records into it)
        self.rec = np.zeros((5, n, substeps + 1))

    def reset(self, idx: np.ndarray, gens: list[list[np.random.Generator]]) -> None:
        """New episodes for the wheels ``idx``: each its sensors' generators (``gens[j]``:
        the in-tire accelerometer's, the chassis accelerometer's, the torque sensor's),
        drawn from as the sensor objects draw at their construction and reset."""
        for j, i in enumerate(idx.tolist()):
            g = gens[j]
            _noise_rng, _drop_rng, circ_rng = g[0].spawn(3)  # IntelligentTire._set_rng
            self.tire_noise.reset(i, circ_rng)
            if not self.real.ideal:
                const_rng, stream_rng = g[0].spawn(1)[0].spawn(2)
                self.real_c[:, i] = draw_constants(self.real, const_rng)
                self.real_stream.reset(i, stream_rng)
            # ChassisAccelerometer.reset draws its bias first
            self.bias[i] = float(g[1].normal(0.0, self._bias_std)) \
                if self._bias_std > 0 else 0.0
            self.accel_noise.reset(i, g[1])
            self.torque_noise.reset(i, g[2])
        st = self.sst
        st[ka.W_NOISE_FRESH, idx] = 1.0
        st[ka.W_VIB_FRESH, idx] = 1.0
        if not self.real.ideal:
            st[ka.W_TCOS, idx] = np.cos(self.real_c[2, idx])
            st[ka.W_TSIN, idx] = np.sin(self.real_c[2, idx])
            self._one = Constants(*self.real_c[:, 0].tolist())  # (wheel 0's, as floats)

    def begin(self, n_prev: np.ndarray, texture: Any = None) -> None:
        """Start a control step of every wheel, each at step index ``n_prev`` (N,) since its
        reset: the patch each sensor sees (realism.sensed_patch's factor and bending, at the
        step's start) and the road's ``texture`` under each wheel (N,) or for all, when the
        error sources have a vibration (a float, or an array (N,))."""
        st = self.sst
        real = self.real
        if self.n == 1:  # one wheel: in float arithmetic, as the sensor objects compute
            n = int(n_prev[0])
            st[ka.W_FIRST, 0] = n == 0
            if not real.ideal:
                st[ka.W_FACTOR, 0], st[ka.W_BEND, 0] = sensed_scale(
                    real, self._one, self._real_patch, float(self.sched._t[n * self.sched.k]))
                if real.vibration_density:
                    # (a float from the single env, an array (1,) from a vector env of one)
                    tex = texture[0] if isinstance(texture, np.ndarray) else texture
                    st[ka.W_TEXTURE, 0] = tex * self._texture_factor
        else:
            st[ka.W_FIRST] = n_prev == 0
            if not real.ideal:
                st[ka.W_FACTOR], st[ka.W_BEND] = sensed_scale(
                    real, Constants(*self.real_c), self._real_patch,
                    self.sched._t[n_prev * self.sched.k])
                if real.vibration_density:
                    st[ka.W_TEXTURE] = texture * self._texture_factor
        if self._sc_lag != self.sched.first_lag:  # (known from the first output sample)
            self._sc_lag = self.sched.first_lag
            self.sc[ka.NOISE_FIRST] = self.sched._tire._ar.first_scale(self._sc_lag)

    def ensure(self, g: _Group) -> None:
        """Room in the normals' buffers for a step of group ``g`` (before :meth:`sense` of
        disjoint rows runs on several threads)."""
        real = not self.real.ideal
        self.tire_noise.ensure(g.n_out)
        self.real_stream.ensure(g.n_int + g.n_out if real else 0)
        self.accel_noise.ensure(g.n_out)
        self.torque_noise.ensure(g.n_out)

    def sense(self, rows: np.ndarray, g: _Group, n_prev: np.ndarray,
              chassis_in: np.ndarray | None = None, t_out: np.ndarray | None = None
              ) -> np.ndarray:
        """The sensor readings of the step of the wheels ``rows`` (R,), all of group ``g``
        (``n_prev`` (R,) their step indices; ``chassis_in`` (N, k+1) what the chassis
        accelerometer senses at the physics states, by default the hub's a_x of
        :attr:`rec`; ``t_out`` the output times where they are not the schedule's, a
        step cut short): (9, R, n) — the output times, the in-tire
        accelerometer's circumferential ADC reading, the true angle, speed and contact
        length at the samples, the encoder's angle and speed, the chassis acceleration
        and the torque readings (:func:`tire_env.core.sensing.sense_rows`)."""
        n_out = g.n_out
        real = self.real
        draws = ((self.tire_noise, n_out if self.sigma_int > 0.0 else 0),
                 (self.real_stream, 0 if real.ideal else
                  (g.n_int if real.jitter_std else 0) + (n_out if real.vibration_density else 0)),
                 (self.accel_noise, n_out if self._accel_std > 0.0 else 0),
                 (self.torque_noise, n_out if self._torque_std > 0.0 else 0))
        for stream, count in draws:
            if count:
                stream.reserve(rows, count)
        out = np.empty((9, rows.size, n_out))
        if t_out is not None:
            out[0] = t_out
        elif rows.size == 1:
            out[0, 0] = self.sched.t_out[int(n_prev[0]), :n_out]
        else:
            out[0] = self.sched.t_out[n_prev, :n_out]
        p = g.pattern
        ap, tp = self.accel_params, self.torque_params
        tn, rs, an, tq = self.tire_noise, self.real_stream, self.accel_noise, self.torque_noise
        _sensing.sense_rows(
            rows, self.rec, self.rec[3] if chassis_in is None else chassis_in, p.step,
            p.weights, p.lag, p.reach, g.decay_out, g.last_row, g.a_n, g.first_out,
            self.sched.m, self.sst, self.sc, tn.buf, tn.ptr, rs.buf, rs.ptr, out[0], g.zoh, n_prev == 0, 0.0 if real.ideal else real.eccentricity,
            self.real_c[3], self._res, self._enc_timer, self._enc_rate, self._hist_c,
            self._hist_e, self._enc_last, self.bias, an.buf, an.ptr, self._accel_std,
            ap.range, ap.resolution, tq.buf, tq.ptr, tp.relative_error, self._torque_std,
            tp.range, tp.resolution, *out[1:])
        return out
