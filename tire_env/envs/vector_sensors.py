"""The sensors of the native vector env (:class:`_VectorSensors`, a part of
:class:`~tire_env.envs.vector.WheelVectorEnv`): every wheel's in-tire accelerometer,
encoder, chassis accelerometer and torque sensor on (N, samples) arrays, through the
single sensor's own functions (the contour kernel, the AR(1) noises, the ADC, the M/T
speed, the chassis and torque readings) and each wheel's own generators, into the
batched estimators."""

from __future__ import annotations

import math

import numpy as np

from estimators.batch import BatchEstimatorPipeline
from tire_env.envs._vector_parts import (
    _Group,
    _Schedule,
    _Stream,
)
from tire_env.sensors.encoder import back_fill, mt_speed
from tire_env.sensors.intelligent_tire import (
    _liner,
    adc_read,
    ar1,
    patch_half_angle,
    unit_ar1,
)
from tire_env.sensors.realism import (
    Constants,
    draw_constants,
    in_patch,
    patch_of,
    sensed_patch,
    texture_of,
    tire_vibration_factor,
    vibration_pole,
    vibration_rms,
)
from tire_env.sensors.vehicle import read_acceleration, read_torque

_NOISE_BLOCK = 64  # control steps of noise drawn ahead per refill (at most)
_NOISE_BYTES = 32 * 2**20  # budget of the noise drawn ahead, all envs together
_SENSE_ROWS = 1024
"""Wheels sensed together (:meth:`_VectorSensors._sense`): a large batch in slices of this
many keeps the stages' temporaries small (a (1024, 73) float64 array is 0.6 MB) without
adding numpy calls that matter; each wheel's numbers do not depend on the slicing."""


class _VectorSensors:
    """What WheelVectorEnv's sensors hold and do (their state arrays are the env's)."""

    def _init_sensing(self) -> None:
        n = self.num_envs
        sens = self._tmpl.sensing
        self.tire_spec = spec = sens.tire_spec
        self._sched = _Schedule(self.vehicle, spec, self.substeps, self.dt,
                                self._tmpl.sensor_rate_hz)
        tire = self._sched._tire
        self._edge = tire.edge_length
        self._a = tire._a
        self._sigma_int = tire._sigma_int
        self._ar = tire._ar
        self._adc_consts = tire._adc
        self._ar_mats: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._mount = spec.mounting_angle
        if spec.dropout_probability > 0.0:  # pragma: no cover - no env keyword sets it
            raise ValueError("accelerometer dropouts are not supported by the vector env")
        self._liner = self.vehicle.tire.liner_radius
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
        self._noise_e = np.zeros(n)  # circumferential noise at the last output sample
        self._noise_fresh = np.ones(n, dtype=bool)  # no output sample yet
        self._accel_noise = _Stream(n, steps[1] * n_out)
        self._torque_noise = _Stream(n, steps[2] * n_out)
        # the sensor's error sources (IntelligentTire._contour / _vibration, per env)
        if not self._real.ideal:
            self._real_stream = _Stream(n, steps[3] * (n_int + n_out))
            self._real_c = np.zeros((4, n))  # Constants per env, one row per field
            self._real_patch = patch_of(self.vehicle.tire)
            self._vib_e = np.zeros(n)  # vibration AR(1) state (IntelligentTire._vibration)
            self._vib_fresh = np.ones(n, dtype=bool)
            self._vib_rho = vibration_pole(spec.bandwidth, spec.sample_rate_hz)
            self._vib_mats: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._streams = [self._tire_noise, self._accel_noise, self._torque_noise] + (
            [] if self._real.ideal else [self._real_stream])  # what memory_bytes counts
        self._accel_params = sens.accel_params
        self._torque_params = sens.torque_params
        self._noise_scale = sens.noise
        self._bias = np.zeros(n)
        self._filt_y = np.zeros(n)
        self._hist_c = np.zeros((n, self._enc_w))
        self._hist_e = np.zeros((n, self._enc_w))
        self._last_a = np.zeros((n, 1))
        self._last_t = np.zeros((n, 1))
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
                self._vib_fresh[i] = True
            self._noise_fresh[i] = True
            # ChassisAccelerometer.reset draws its bias first
            self._bias[i] = float(g[1].normal(0.0, ap.bias_std * sc)) \
                if ap.bias_std * sc > 0 else 0.0
            self._accel_noise.reset(i, g[1])
            self._torque_noise.reset(i, g[2])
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
        m = self._sched.m
        real = not self._real.ideal
        if real and self._real.vibration_density:
            names = self._roads.surface_names(self._roads.segment(self.state.x))
            uniq, inv = np.unique(names, return_inverse=True)  # a few surfaces, N wheels
            self._texture = np.array([texture_of(nm) for nm in uniq.tolist()])[inv] \
                * tire_vibration_factor(self.vehicle.tire.radius)
        k = _SENSE_ROWS
        for g, rows_all in groups:
            # the sensor in slices of wheels, the estimators once for the group
            parts = [self._sense_rows(rows_all[i:i + k], g, n_prev, m, real)
                     for i in range(0, rows_all.size, k)]
            readings = parts[0] if len(parts) == 1 else tuple(
                np.concatenate(a) for a in zip(*parts, strict=True))
            self.pipeline.update(rows_all, *readings)

    def _sense_rows(self, rows: np.ndarray, g: _Group, n_prev: np.ndarray, m: int,
                    real: bool) -> tuple[np.ndarray, ...]:
        """The sensor readings of the step of some wheels of one group (times, the
        circumferential ADC counts, the encoder's angle and speed, chassis acceleration,
        hub torque), for the estimators."""
        rec = self._rec
        phi, w = rec["angle"][rows], rec["omega"][rows]
        d = {"ang": phi @ g.h_phi + w @ g.h_w, "om": w @ g.lin,
             "alpha": w @ g.dif, "a_len": rec["half"][rows] @ g.lin,
             "hx": rec["ax"][rows] @ g.lin}
        if real:
            c = Constants(*(self._real_c[:, rows][:, :, None]))
            t0 = self._sched._t[n_prev[rows] * self._sched.k][:, None]
            a_s, shift = sensed_patch(self._real, c, self._real_patch, d["a_len"],
                                      d["om"], t0)
            # the sensor's angle ("psi"; the encoder reads the wheel's own, "ang")
            d["psi"] = d["ang"] + shift / self._liner
            if self._real.jitter_std:
                z = self._real_stream.take(rows, g.n_int)
                d["psi"] = d["psi"] + d["om"] * (self._real.jitter_std * z)
            d["a_len"] = a_s + np.zeros_like(d["ang"])
            d["tilt"] = c.tilt + np.zeros_like(d["ang"])
        return self._sense_group(rows, g, n_prev[rows], d, self._circumferential(d), m)

    def _circumferential(self, d: dict[str, np.ndarray]) -> np.ndarray:
        """The circumferential specific force of a group's samples (IntelligentTire._contour)."""
        spec = self.tire_spec
        tilted = not self._real.ideal and self._real.tilt_std > 0.0
        rad, circ = _liner(d["psi" if "psi" in d else "ang"] + self._mount, d["om"], d["alpha"],
                           d["a_len"], self._liner, self.vehicle.tire.radius, self._edge,
                           d["hx"], spec.gravity, tilted)
        if tilted:  # the radial axis leaks in
            tilt = d["tilt"]
            circ = np.cos(tilt) * circ + np.sin(tilt) * rad
        return circ

    def _sense_group(self, rows: np.ndarray, g: _Group, n_prev: np.ndarray,
                     d: dict[str, np.ndarray], circ: np.ndarray, m: int
                     ) -> tuple[np.ndarray, ...]:
        n_out = g.n_out
        t_out = self._sched.out_j[n_prev, :n_out] / self._sched.rate_int
        first = n_prev == 0
        y0 = self._filt_y[rows]
        if first.any():
            y0 = np.where(first, circ[:, 0], y0)
        y = circ @ g.mat_t + y0[:, None] * g.decay_out
        self._filt_y[rows] = y0 * self._a ** g.n_int + circ @ g.last_row
        if self._sigma_int > 0.0 and n_out:
            y = y + self._output_noise(rows, n_out)
        sel = slice(g.first_out, None, m)
        if not self._real.ideal and self._real.vibration_density and n_out:
            # IntelligentTire._vibration
            psi = d["psi"][:, sel] + self._mount
            gate = in_patch(psi, patch_half_angle(d["a_len"][:, sel], self.vehicle.tire.radius))
            z = self._real_stream.take(rows, n_out)
            e = unit_ar1(z, self._vib_fresh[rows], self._vib_e[rows], self._vib_rho,
                         self._vib_mats)
            self._vib_e[rows] = e[:, -1]
            self._vib_fresh[rows] = False
            rms = vibration_rms(self._real, self.tire_spec.bandwidth,
                                d["om"][:, sel] * self.vehicle.tire.radius,
                                self._texture[rows][:, None])
            y = y + gate * rms * e
        enc_ang, enc_om = self._encoder(rows, t_out, d["ang"][:, sel], d["om"][:, sel], first)
        rec = self._rec
        zoh = g.zoh
        accel = self._chassis(rows, rec["ax"][rows][:, zoh], n_out)
        tau = self._torque(rows, rec["torque"][rows][:, zoh], n_out)
        y = adc_read(y, self._adc_consts, self.tire_spec.full_scale)
        return t_out, y, enc_ang, enc_om, accel, tau

    def _output_noise(self, rows: np.ndarray, n_out: int) -> np.ndarray:
        """IntelligentTire._output_noise of the circumferential axis, per env."""
        rho, s_out = self._ar.rho, self._ar.sigma_out
        z = self._tire_noise.take(rows, n_out) * s_out
        fresh = self._noise_fresh[rows]
        e_prev = self._noise_e[rows]
        if fresh.any():
            if s_out > 0.0:  # (noise off: all zero already)
                first = self._ar.first(self._sched.first_lag) / s_out
                z[:, 0] = np.where(fresh, z[:, 0] * first, z[:, 0])
            e_prev = np.where(fresh, 0.0, e_prev)
            self._noise_fresh[rows] = False
        e = ar1(z, e_prev, rho, self._ar_mats)
        self._noise_e[rows] = e[:, -1]
        return e

    def _encoder(self, rows: np.ndarray, t: np.ndarray, ang: np.ndarray, om: np.ndarray,
                 first: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Encoder.read per env (own sample times, own history; back-filled at reset)."""
        res = self._res
        if not self._real.ideal and self._real.eccentricity:  # Encoder._imperfect
            ang = ang + self._real.eccentricity * np.sin(ang + self._real_c[3, rows][:, None])
        c = np.floor(ang * (1.0 / res))
        w = self._enc_w
        hc, he = self._hist_c[rows], self._hist_e[rows]
        la, lt = self._last_a[rows], self._last_t[rows]
        if first.any():
            pc, pe, pa, pt = back_fill(t[:, :1], ang[:, :1], om[:, :1], w, self._enc_rate, res)
            f = first[:, None]
            hc, he = np.where(f, pc, hc), np.where(f, pe, he)
            la, lt = np.where(f, pa, la), np.where(f, pt, lt)
        omega, hc, he = mt_speed(t, ang, c, lt, la, hc, he, res, self._enc_timer)
        self._hist_c[rows], self._hist_e[rows] = hc, he
        self._last_a[rows], self._last_t[rows] = ang[:, -1:], t[:, -1:]
        return c * res, omega

    def _chassis(self, rows: np.ndarray, ax: np.ndarray, k: int) -> np.ndarray:
        """ChassisAccelerometer.measure per env."""
        std = self._accel_params.noise_std * self._noise_scale
        z = self._accel_noise.take(rows, k) if std > 0 else None
        return read_acceleration(ax + self._bias[rows, None] + 0.0, z, std, self._accel_params)

    def _torque(self, rows: np.ndarray, tau: np.ndarray, k: int) -> np.ndarray:
        """TorqueSensor.measure per env."""
        std = self._torque_params.noise_std * self._noise_scale
        z = self._torque_noise.take(rows, k) if std > 0 else None
        return read_torque(tau, z, std, self._torque_params)
