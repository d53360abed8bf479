"""One object that turns the sensor samples of a control step into estimates.

Sensor samples in (arrays of one control step: time, in-tire circumferential
acceleration, encoder angle and speed, chassis acceleration, wheel torque, optional GNSS
speed), estimates out:

* **speed, wheel speed, friction force** — the Kalman filter of :mod:`estimators.kalman`
  on [a_x, ω] (+ GNSS when a fix is present), input the measured torque. Without GNSS it
  runs the steady-state gain from the first sample (the free-rolling start is known as
  well as the converged filter knows it), which advances a whole control step in one
  matrix product and equals the full filter once converged (tests/test_pipeline.py);
  with GNSS it runs the full filter sample by sample, the fix's latency compensated by
  the filter's own speed change over that latency.
* **contact length** — per revolution, eq. (1), by :mod:`estimators.contact_patch`. The
  speed in eq. (1) is R·ω from the encoder: the patch is crossed while the *wheel* turns
  through it, so (t₂ − t₁)·R·ω is the patch length also when the wheel slips (with the
  vehicle speed it would read 2a/(1 + κ) under braking). At free rolling, where the
  network was trained, the two speeds agree.
* **normal load** — the load network on (length, speed), held between revolutions; the
  nominal load until the first valid revolution.
* μ̂ = F̂x/F̂z (eq. 13) and κ̂ = (R·ω̂ − v̂)/max(v̂, v_ε) (eq. 14).

Validity flags say which estimates are good: a window with non-finite samples is
flagged and the last good estimate held (the Kalman filter skips the missing
measurements; the load holds its last good value). No estimate is ever NaN.

Depends on numpy, filterpy (through the Kalman module) and the exported load-network
weights only; it never imports ``tire_env``, so it runs on logged data.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from estimators.contact_patch import ContactPatchTracker, PatchConfig
from estimators.kalman import KalmanParams, NumpyKF, SteadyStateKF, initial_state
from estimators.load_net import LoadNetwork

SPEED_EPS = 0.5
"""v_ε [m/s] of the slip definition κ = (R·ω − v)/max(v, v_ε)."""
STANDSTILL_SPEED = 0.1
"""Below this estimated speed [m/s], a wheel that did not turn in a step is at rest."""


@dataclass(frozen=True)
class PipelineConfig:
    """Constants of the wheel and the sensors the pipeline needs.

    Attributes:
        kalman: the Kalman filter's parameters (mass, radius, inertia, dt, noises).
        nominal_load: load reported until the first valid revolution [N].
        sample_rate_hz: sensor sample rate [Hz] (1/kalman.dt).
        patch_angle: encoder angle of the contact centre (the accelerometer's mounting
            angle); None locates it from the first revolutions.
        full_scale: in-tire accelerometer saturation [m/s^2] (to flag clipped peaks).
        gnss_latency: delay of each GNSS fix [s].
        patch: contact-patch processing settings.
        track_nis: also compute the normalised innovation squared of every sample.
        rolling_resistance: f_r of the rolling-resistance drag on the hub,
            F_res = f_r·F̂z·clip(R·ω/v̂, 0, 1) (none on a locked, sliding tire); a known
            input of the filter, so ``kalman.resistive_force`` should be 0.
        max_speed_change: a revolution whose wheel speed varied by more than this
            fraction of its mean is not used for the load (see ``_steady_revolution``).
    """

    kalman: KalmanParams
    nominal_load: float
    sample_rate_hz: float = 1000.0
    patch_angle: float | None = 0.0
    full_scale: float | None = None
    gnss_latency: float = 0.1
    patch: PatchConfig = field(default_factory=PatchConfig)
    track_nis: bool = False
    rolling_resistance: float = 0.0
    max_speed_change: float = 0.1

    def __post_init__(self) -> None:
        if not isinstance(self.kalman, KalmanParams):
            raise TypeError("PipelineConfig.kalman must be a KalmanParams")
        for name in ("nominal_load", "sample_rate_hz"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ValueError(f"PipelineConfig.{name}={v!r} must be a positive number")
        if abs(self.kalman.dt * self.sample_rate_hz - 1.0) > 1e-9:
            raise ValueError(f"PipelineConfig.sample_rate_hz={self.sample_rate_hz!r} must equal "
                             f"1/kalman.dt={1.0 / self.kalman.dt!r}")
        if not (math.isfinite(self.gnss_latency) and 0.0 <= self.gnss_latency <= 1.0):
            raise ValueError(f"PipelineConfig.gnss_latency={self.gnss_latency!r} must lie in "
                             "[0, 1] s")


class StepSamples(NamedTuple):
    """The samples of one control step, arrays of equal length k (NaN marks a missing
    sample)."""

    t: np.ndarray
    """sample times [s]"""
    circumferential: np.ndarray
    """in-tire circumferential acceleration [m/s^2]"""
    encoder_angle: np.ndarray
    """encoder angle [rad]"""
    encoder_omega: np.ndarray
    """encoder wheel speed [rad/s]"""
    accel: np.ndarray
    """chassis longitudinal acceleration [m/s^2]"""
    torque: np.ndarray
    """measured net wheel torque [N m]"""
    gnss: np.ndarray | None = None
    """GNSS speed [m/s] where a fix arrives, NaN elsewhere (or None: no GNSS)"""


ESTIMATE_KEYS = ("speed", "wheel_speed", "friction_force", "normal_load", "mu", "slip",
                 "contact_length", "wheel_accel", "torque", "nis")


class EstimatorPipeline:
    """Kalman filter + contact patch + load network, fed one control step at a time.

    Args:
        config: the wheel's and the sensors' constants.
        load_net: the trained load network for this tire and sample rate (None: the
            load stays at ``config.nominal_load``, flagged invalid).
    """

    def __init__(self, config: PipelineConfig, load_net: LoadNetwork | None = None):
        self.config = config
        self.load_net = load_net
        kp = config.kalman
        self.radius = kp.radius
        self._steady = SteadyStateKF(kp)
        self._full_params = kp
        self._full: NumpyKF | None = None
        self.tracker = ContactPatchTracker(config.sample_rate_hz,
                                           patch_angle=config.patch_angle,
                                           full_scale=config.full_scale, config=config.patch)
        self._lat_n = max(1, int(round(config.gnss_latency * config.sample_rate_hz)))
        self.reset(0.0)

    # ------------------------------------------------------------------------------------
    def reset(self, omega0: float, torque0: float = 0.0) -> dict[str, Any]:
        """Start an episode from free rolling at wheel speed ``omega0`` [rad/s]."""
        if not math.isfinite(omega0):
            raise ValueError(f"omega0 must be finite, got {omega0!r}")
        self.x = initial_state(float(omega0), self.radius, torque0).astype(float)
        self._full = None
        self._last_torque = float(torque0) if math.isfinite(torque0) else 0.0
        self._v_hist: deque[float] = deque([float(self.x[0])] * (self._lat_n + 1),
                                           maxlen=self._lat_n + 1)
        self.tracker.reset()
        # wheel speed history long enough for the slowest revolution the tracker keeps
        self._speed_hist: deque[tuple[float, float]] = deque(
            maxlen=int(self.tracker.max_revolution_time * self.config.sample_rate_hz) + 1)
        self.load = self.config.nominal_load
        self.load_valid = False
        self.contact_length = 0.0
        self.revolutions = 0
        self._omega_prev = float(self.x[1])
        self.last = self._estimates(valid_kf=True, valid_torque=True, wheel_accel=0.0,
                                    torque=self._last_torque, nis=0.0)
        return self.last

    def _estimates(self, *, valid_kf: bool, valid_torque: bool, wheel_accel: float,
                   torque: float, nis: float) -> dict[str, Any]:
        v, w, fx = (float(self.x[0]), float(self.x[1]), float(self.x[2]))
        v_pos = max(v, 0.0)
        slip = (self.radius * w - v_pos) / max(v_pos, SPEED_EPS)
        return {
            "speed": v_pos, "wheel_speed": w, "friction_force": fx,
            "normal_load": self.load, "mu": fx / max(self.load, 1e-9), "slip": slip,
            "contact_length": self.contact_length, "wheel_accel": wheel_accel,
            "torque": torque, "nis": nis,
            "valid_speed": valid_kf, "valid_friction": valid_kf and valid_torque,
            "valid_load": self.load_valid,
            "valid": valid_kf and valid_torque and self.load_valid,
            "revolutions": self.revolutions, "standstill": False, "gnss_fix": False,
        }

    # ------------------------------------------------------------------------------------
    def update(self, s: StepSamples) -> dict[str, Any]:
        """Feed the samples of one control step; returns the estimates after it."""
        k = len(s.t)
        if k == 0:
            raise ValueError("samples: an empty control step (no sensor samples)")
        for name in ("circumferential", "encoder_angle", "encoder_omega", "accel", "torque"):
            if len(getattr(s, name)) != k:
                raise ValueError(f"samples.{name} must have {k} entries like samples.t")
        omega0 = float(self.x[1])
        finite_in = bool(np.isfinite(s.accel).all() and np.isfinite(s.encoder_omega).all()
                         and np.isfinite(s.torque).all())
        gnss_here = s.gnss is not None and bool(np.isfinite(s.gnss).any())
        nis = 0.0
        if self._at_standstill(s):
            # Zero-velocity update: the wheel has not turned in the whole step and the
            # speed estimate is down to a crawl, so the vehicle stands. The body is then
            # held by static friction and a_x = Fx/m no longer holds (the tire's residual
            # deflection pushes against the ground); the filter's model does not apply.
            self.x = np.array([0.0, 0.0, self.x[2], 0.0])
            if self._full is not None:
                self._full.x = self.x.copy()
            self._update_load(s)
            torque_ok = np.isfinite(s.torque)
            torque = float(np.mean(s.torque[torque_ok])) if torque_ok.any() else \
                self._last_torque
            self.last = self._estimates(valid_kf=True, valid_torque=False, wheel_accel=0.0,
                                        torque=torque, nis=0.0)
            self.last["standstill"] = True
            self.last["gnss_fix"] = gnss_here
            return self.last
        # Rolling-resistance drag, a known input that varies with the rolling fraction:
        # the filter runs on a_x + F_res/m (so its Fx is the tire force) and v̂ takes the
        # drag separately — exact, since v enters neither the innovations nor the other
        # states (without GNSS; the full filter applies it per sample).
        f_res = self._resistive_force(s)
        kp = self.config.kalman
        accel = np.asarray(s.accel, dtype=float) + f_res / kp.mass
        # the encoder's ω is late by omega_lag: its known torque term (kalman.py)
        omega = np.asarray(s.encoder_omega, dtype=float) + kp.omega_lag * np.nan_to_num(
            np.asarray(s.torque, dtype=float), nan=self._last_torque) / kp.inertia
        if s.gnss is None and self._full is None:
            res = self._steady.run_window(self.x, s.torque, accel, omega,
                                          prev_torque=self._last_torque,
                                          return_nis=self.config.track_nis)
            valid_kf = bool(res.valid.all())
            x_new = res.x.copy()
            x_new[0] -= float(np.sum(f_res)) * self.config.kalman.dt / self.config.kalman.mass
            self._last_torque = float(res.last_torque)
            if res.nis is not None:
                nis = float(np.mean(res.nis))
        else:
            x_new, valid_kf, nis = self._full_filter(s, accel, omega, f_res)
        if np.all(np.isfinite(x_new)):
            self.x = np.asarray(x_new, dtype=float)
        else:  # pragma: no cover - the filters never return NaN; hold if they did
            valid_kf = False
        self._update_load(s)
        dt_step = float(s.t[-1] - s.t[0]) + self.config.kalman.dt
        wheel_accel = (float(self.x[1]) - omega0) / dt_step
        torque_ok = np.isfinite(s.torque)
        torque = float(np.mean(s.torque[torque_ok])) if torque_ok.any() else self._last_torque
        self.last = self._estimates(valid_kf=valid_kf and finite_in, valid_torque=True,
                                    wheel_accel=wheel_accel, torque=torque, nis=nis)
        self.last["gnss_fix"] = gnss_here
        self.last["standstill"] = False
        return self.last

    def _steady_revolution(self, t0: float, t1: float) -> bool:
        """The wheel speed changed by at most ``max_speed_change`` over the revolution:
        eq. (1) and the network assume a wheel turning at a steady speed (the paper's
        trailer runs at constant speed); a revolution of hard acceleration or braking
        skews the peak timing and is not used."""
        v = [vi for ti, vi in self._speed_hist if t0 <= ti <= t1 and math.isfinite(vi)]
        if not v:
            return False
        mean = sum(v) / len(v)
        return mean > 0.0 and (max(v) - min(v)) / mean <= self.config.max_speed_change

    def _at_standstill(self, s: StepSamples) -> bool:
        w = np.asarray(s.encoder_omega, dtype=float)
        return bool(np.all(w == 0.0)) and float(self.x[0]) < STANDSTILL_SPEED

    def _resistive_force(self, s: StepSamples) -> np.ndarray:
        fr = self.config.rolling_resistance
        if fr == 0.0:
            return np.zeros(len(s.t))
        w = np.nan_to_num(np.asarray(s.encoder_omega, dtype=float), nan=float(self.x[1]))
        rolling = np.clip(self.radius * w / max(float(self.x[0]), SPEED_EPS), 0.0, 1.0)
        return fr * self.load * rolling

    def _full_filter(self, s: StepSamples, accel: np.ndarray, omega: np.ndarray,
                     f_res: np.ndarray) -> tuple[np.ndarray, bool, float]:
        """Sample-by-sample filter with the GNSS row; the fix's latency is compensated."""
        if self._full is None:
            self._full = NumpyKF(self._full_params, float(self.x[0]), float(self.x[1]),
                                 torque0=self._last_torque)
            self._full.x = self.x.copy()
        kf = self._full
        kp = self.config.kalman
        valid = True
        nis_sum, nis_n = 0.0, 0
        for j in range(len(s.t)):
            g = None
            if s.gnss is not None and math.isfinite(s.gnss[j]):
                # z(t − L) ≈ v(t) − (v̂(t) − v̂(t − L)): move the late fix to now
                g = float(s.gnss[j]) + (float(kf.x[0]) - self._v_hist[0])
            kf.x = kf.x - np.array([float(f_res[j]) * kp.dt / kp.mass, 0.0, 0.0, 0.0])
            step = kf.step(float(s.torque[j]), float(accel[j]), float(omega[j]),
                           gnss_speed=g)
            valid &= bool(step.valid)
            if step.dof:
                nis_sum += float(step.nis)
                nis_n += 1
            self._v_hist.append(float(kf.x[0]))
        return kf.x.copy(), valid, nis_sum / max(nis_n, 1)

    def _update_load(self, s: StepSamples) -> None:
        speed = self.radius * np.asarray(s.encoder_omega, dtype=float)
        self._speed_hist.extend(zip(np.asarray(s.t, dtype=float).tolist(), speed.tolist(),
                                    strict=True))
        for rev in self.tracker.push(s.t, s.circumferential, s.encoder_angle, speed):
            if not rev.valid or not self._steady_revolution(rev.t_start, rev.t_end):
                continue
            self.revolutions += 1
            self.contact_length = float(rev.length)
            if self.load_net is None:
                continue
            load, in_range = self.load_net.predict_one(float(rev.length), float(rev.speed))
            if math.isfinite(load) and load > 0.0:
                self.load = load
                self.load_valid = in_range
