"""The sensors of the native vector env (:class:`_VectorSensors`, a part of
:class:`~tire_env.envs.vector.WheelVectorEnv`): every wheel's in-tire accelerometer,
encoder, chassis accelerometer and torque sensor on (N, samples) arrays, through the
sensors' one compiled step (:func:`tire_env.core.sensing.sense_rows`) and each wheel's
own generators, into the batched estimators."""

from __future__ import annotations

import math

import numpy as np

from estimators.batch import BatchEstimatorPipeline
from tire_env.core import accelerometer as ka
from tire_env.core import sensing as _sensing
from tire_env.envs._vector_parts import (
    _Group,
    _Schedule,
    _Stream,
)
from tire_env.sensors.realism import (
    Constants,
    draw_constants,
    patch_of,
    sensed_scale,
    texture_of,
    tire_vibration_factor,
)

_NOISE_BLOCK = 64  # control steps of noise drawn ahead per refill (at most)
_NOISE_BYTES = 32 * 2**20  # budget of the noise drawn ahead, all envs together
_SENSE_ROWS = 1024
"""Wheels sensed together (:meth:`_VectorSensors._sense`): a large batch in slices of this
many keeps the stages' temporaries small without adding numpy calls that matter; each
wheel's numbers do not depend on the slicing."""
_SENSE_MIN = 512
"""Fewest wheels of a slice made smaller to give each thread one (two threads on 1 024
wheels' estimated observations gave 1.15× one thread, on 256 in slices of 128 0.9×)."""


class _VectorSensors:
    """What WheelVectorEnv's sensors hold and do (their state arrays are the env's)."""

    def _init_sensing(self) -> None:
        n = self.num_envs
        sens = self._tmpl.sensing
        self.tire_spec = spec = sens.tire_spec
        self._sched = _Schedule(self.vehicle, spec, self.substeps, self.dt,
                                self._tmpl.sensor_rate_hz, sens.realism)
        tire = self._sched._tire
        self._sigma_int = tire._sigma_int
        if spec.dropout_probability > 0.0:  # pragma: no cover - no env keyword sets it
            raise ValueError("accelerometer dropouts are not supported by the vector env")
        enc = tire.encoder  # the single env's encoder settings
        self._res = enc.resolution
        self._enc_w = enc.window
        self._enc_rate = enc.sample_rate_hz
        self._enc_timer = enc.timer_resolution
        n_int, n_out = self._sched.max_samples()
        self._real = sens.realism
        # steps drawn ahead per stream: fewer refills (a Python call per wheel each) with
        # more, memory grows with N × steps × draws per step. The budget is shared with
        # steps ∝ 1/√(draws per step), which gives the fewest refills per step for it
        # (the sensor's error sources draw ~8× more per step than each other stream)
        per = [n_out] * 3 + ([] if self._real.ideal else [n_int + n_out])
        share = _NOISE_BYTES / (8 * n * sum(math.sqrt(c) for c in per))
        steps = [int(min(_NOISE_BLOCK, max(4, share / math.sqrt(max(c, 1))))) for c in per]
        self._tire_noise = _Stream(n, steps[0] * n_out)
        self._accel_noise = _Stream(n, steps[1] * n_out)
        self._torque_noise = _Stream(n, steps[2] * n_out)
        # the sensor's error sources (IntelligentTire._contour / _vibration, per env): the
        # jitter and the vibration take their normals from one stream
        self._real_stream = _Stream(n, 0 if self._real.ideal else steps[3] * (n_int + n_out))
        self._real_c = np.zeros((4, n))  # Constants per env, one row per field
        self._real_patch = patch_of(self.vehicle.tire)
        self._streams = [self._tire_noise, self._accel_noise, self._torque_noise] + (
            [] if self._real.ideal else [self._real_stream])  # what memory_bytes counts
        # the accelerometer kernel's constants (the template sensor's: the same tire,
        # specification and error sources) and per-wheel state (core.accelerometer)
        self._sc = tire.kernel_constants(spec.gravity)
        self._sc_lag: int | None = None  # the first output's lag noise_first is set for
        self._sst = ka.wheel_state(n)
        self._accel_params = sens.accel_params
        self._torque_params = sens.torque_params
        self._noise_scale = sens.noise
        self._bias = np.zeros(n)
        self._filt_y = np.zeros(n)
        self._hist_c = np.zeros((n, self._enc_w))
        self._hist_e = np.zeros((n, self._enc_w))
        self._enc_last = np.zeros((n, 2))  # read angle and time of the last sample
        k1 = self.substeps + 1
        self._rec_arr = np.zeros((5, n, k1))  # what the kernel records, as below

        self.pipeline = BatchEstimatorPipeline(n, sens.pipeline.config, sens.load_net)

    def _reset_sensing(self, idx: np.ndarray, gens: list[list[np.random.Generator]]) -> None:
        ap = self._accel_params
        sc = self._noise_scale
        for j, i in enumerate(idx.tolist()):
            g = gens[j]
            _noise_rng, _drop_rng, circ_rng = g[0].spawn(3)  # IntelligentTire._set_rng
            self._tire_noise.reset(i, circ_rng)
            if not self._real.ideal:
                const_rng, stream_rng = g[0].spawn(1)[0].spawn(2)
                self._real_c[:, i] = draw_constants(self._real, const_rng)
                self._real_stream.reset(i, stream_rng)
            # ChassisAccelerometer.reset draws its bias first
            self._bias[i] = float(g[1].normal(0.0, ap.bias_std * sc)) \
                if ap.bias_std * sc > 0 else 0.0
            self._accel_noise.reset(i, g[1])
            self._torque_noise.reset(i, g[2])
        st = self._sst
        st[ka.W_NOISE_FRESH, idx] = 1.0
        st[ka.W_VIB_FRESH, idx] = 1.0
        if not self._real.ideal:
            st[ka.W_TCOS, idx] = np.cos(self._real_c[2, idx])
            st[ka.W_TSIN, idx] = np.sin(self._real_c[2, idx])
        s = self.state
        rec = self._rec
        rec["angle"][idx, -1] = s.angle[idx]
        rec["omega"][idx, -1] = s.omega[idx]
        rec["half"][idx, -1] = self._out["half_length"][idx]
        rec["ax"][idx, -1] = s.ax[idx]
        rec["torque"][idx, -1] = self._out["wheel_torque"][idx]
        self.pipeline.reset(idx, s.omega[idx])

    # ---- sensors ------------------------------------------------------------------------
    def _sense(self) -> None:
        """Sensing.end_step of every env: sensor samples of the step → estimates.

        Envs at different step indices can use different sample patterns (a fresh
        episode's first step holds one sample more); each pattern is a group.
        """
        n_prev = self.n_step - 1
        gids = self._sched.lookup(n_prev)
        uniq = np.unique(gids)
        groups = [(self._sched.groups[g], np.flatnonzero(gids == g) if uniq.size > 1
                   else np.arange(self.num_envs)) for g in uniq.tolist()]
        st = self._sst
        st[ka.W_FIRST] = n_prev == 0
        real = not self._real.ideal
        if real:
            # the patch the sensor sees this step: realism.sensed_patch's factor and bending
            t0 = self._sched._t[n_prev * self._sched.k]
            st[ka.W_FACTOR], st[ka.W_BEND] = sensed_scale(
                self._real, Constants(*self._real_c), self._real_patch, t0)
            if self._real.vibration_density:
                names = self._roads.surface_names(self._roads.segment(self.state.x))
                uniq, inv = np.unique(names, return_inverse=True)  # a few surfaces, N wheels
                st[ka.W_TEXTURE] = np.array([texture_of(nm) for nm in uniq.tolist()])[inv] \
                    * tire_vibration_factor(self.vehicle.tire.radius)
        if self._sc_lag != self._sched.first_lag:  # (known from the first output sample)
            self._sc_lag = self._sched.first_lag
            self._sc[ka.NOISE_FIRST] = self._sched._tire._ar.first_scale(self._sc_lag)
        for g, rows_all in groups:
            # slices of _SENSE_ROWS, smaller where that gives each thread one (but at
            # least _SENSE_MIN wheels: below it a thread's hand-over costs more than it saves)
            k = min(_SENSE_ROWS, max(_SENSE_MIN, -(-rows_all.size // self._threads.count)))
            # the sensor in slices of wheels (over the threads: the streams grow first, so
            # that the slices share nothing), the estimators once for the group
            self._tire_noise.ensure(g.n_out)
            self._real_stream.ensure(g.n_int + g.n_out if real else 0)
            self._accel_noise.ensure(g.n_out)
            self._torque_noise.ensure(g.n_out)
            parts = self._threads.map(lambda rows, g=g: self._sense_rows(rows, g, n_prev),
                                      [rows_all[i:i + k] for i in range(0, rows_all.size, k)])
            readings = parts[0] if len(parts) == 1 else tuple(
                np.concatenate(a) for a in zip(*parts, strict=True))
            self.pipeline.update(rows_all, *readings)

    def _sense_rows(self, rows: np.ndarray, g: _Group, n_prev: np.ndarray
                    ) -> tuple[np.ndarray, ...]:
        """The sensor readings of the step of some wheels of one group (times, the
        circumferential ADC counts, the encoder's angle and speed, chassis acceleration,
        hub torque), for the estimators: the compiled kernel
        :func:`tire_env.core.sensing.sense_rows` on the normals drawn ahead."""
        n_out = g.n_out
        real = self._real
        if self._sigma_int > 0.0 and n_out:
            self._tire_noise.reserve(rows, n_out)
        if not real.ideal:
            self._real_stream.reserve(rows, (g.n_int if real.jitter_std else 0)
                                      + (n_out if real.vibration_density else 0))
        ap, tp = self._accel_params, self._torque_params
        a_std = ap.noise_std * self._noise_scale
        t_std = tp.noise_std * self._noise_scale
        if a_std > 0.0:
            self._accel_noise.reserve(rows, n_out)
        if t_std > 0.0:
            self._torque_noise.reserve(rows, n_out)
        n_prev = n_prev[rows]
        t_out = self._sched.out_j[n_prev, :n_out] / self._sched.rate_int
        out = np.empty((8, rows.size, n_out))
        p = g.pattern
        tn, rs, an, tq = (self._tire_noise, self._real_stream, self._accel_noise,
                          self._torque_noise)
        _sensing.sense_rows(
            rows, self._rec_arr, p.step, p.weights, p.lag, p.reach, g.decay_out,
            g.last_row, g.a_n, g.first_out, self._sched.m, self._sst, self._sc, tn.buf,
            tn.ptr, rs.buf, rs.ptr, t_out, g.zoh, n_prev == 0,
            0.0 if real.ideal else real.eccentricity, self._real_c[3], self._res,
            self._enc_timer, self._enc_rate, self._hist_c, self._hist_e, self._enc_last,
            self._bias, an.buf, an.ptr, a_std, ap.range, ap.resolution, tq.buf, tq.ptr,
            tp.relative_error, t_std, tp.range, tp.resolution, *out)
        return t_out, out[0], out[4], out[5], out[6], out[7]
