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

Sensor faults (``detect_faults``). Before the filter each control step's samples are
screened, and what is found is named in ``faults`` (a tuple of strings) and clears the
``valid_*`` flags; distrusted samples are treated as missing, so the filter carries on
with the sensors it can still believe and every estimate holds or coasts on the model
until the fault clears:

* ``<channel>_missing``: non-finite samples (dropouts) of accel, encoder, torque,
  tire_accel. Missing torque samples are replaced by the wheel's balance
  τ = J·ω̇ + R·m·a_x + M_rr (with the torque held instead, the ω row would drag F̂x
  and v̂ away).
* ``encoder_stuck``: the angle does not advance between samples while the encoder's own
  speed says it must (more than 3 counts a sample). Angle and speed are then missing.
  An encoder stuck at 0 reads as a locked wheel and is not told from one (at a lock the
  measured torque is R·Fx, so a zero reading with a spin-up the torque predicts looks
  exactly like a biased a_x, and the a_x monitor below may take it for one).
* ``encoder_glitch``: a speed sample off the curve through its neighbours (second
  difference above ``omega_glitch``): missing counts, a spike; that sample is missing.
* ``accel_inconsistent`` (consistency checks only): the chassis a_x disagrees with the
  wheel — the residual a_x − (τ − J·ω̇ − R·F_res)/(R·m) per block of at least 10 samples,
  whose median over the last ``bias_window`` blocks exceeds ``bias_threshold`` plus
  eight standard errors (from the sensors' noise): a bias step or a clipping sensor.
  a_x is then missing (the filter runs on ω and τ) until the median falls below half
  the threshold (a gross one — one block beyond ten thresholds, or three beyond three —
  trips at once). The single-wheel model must hold for this, so ``consistency_checks``
  is off by default: the env turns it on in the quasi-static world; on the multibody
  half car the chassis' a_x differs from the corner's Fx/m by several m/s² (load
  transfer, rear brake) and the checks stay off.
* ``tire_accel_saturated``: three or more in-tire samples of one step at the same,
  largest value (a clipped sensor reads its limit): they are missing, the revolution is
  not used, the load is held.
* ``gnss_outage``: no GNSS fix for ``gnss_timeout`` s although GNSS is fitted.
* ``load_stale``: the last revolution was lost to missing or clipped samples; the load
  is the last good one until a revolution succeeds again.

A step with missing or distrusted samples runs the full filter (the steady-state gain
without its a_x column is unstable, see ``estimators.step_kernel``); ``REJOIN`` clean samples
later the steady-state path takes over again. Without a fault none of this changes a
number of the estimates (tested against ``detect_faults=False``); it costs ≈10 µs per
control step.

Depends on numpy, scipy and numba (through the Kalman module) and the exported load-network
weights only; it never imports ``tire_env``, so it runs on logged data.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from estimators import load_kernel as _load
from estimators import screen_kernel as _screen
from estimators import step_kernel as _step
from estimators import update_kernel as _update
from estimators.contact_patch import (
    MISSING,
    NON_FINITE,
    SATURATED,
    ContactPatchTracker,
    PatchConfig,
)
from estimators.kalman import (
    KalmanParams,
    SteadyStateKF,
    _augmented_B,
    discretize,
    initial_covariance,
    initial_state,
    measurement_model,
)
from estimators.load_net import LoadNetwork
from estimators.screen_kernel import BLOCK, FAULTS, GROSS, SAT_MIN, SAT_REPEATS

__all__ = ["BLOCK", "GROSS", "SAT_MIN", "SAT_REPEATS", "EstimatorPipeline", "PipelineConfig",
           "StepSamples", "load_window_for", "standstill_offset"]

SPEED_EPS = 0.5
"""v_ε [m/s] of the slip definition κ = (R·ω − v)/max(v, v_ε)."""
ROLLING_SPEED = _screen.ROLLING_SPEED
"""[m/s]: below this rolling speed R·|ω| the rolling-resistance moment fades linearly to 0
(the wheel model's ``tire_env.physics.wheel.ROLLING_SPEED``)."""
STANDSTILL_SPEED = _step.STANDSTILL_SPEED
"""Below this estimated speed [m/s], a wheel that did not turn in a step is at rest."""
_LOST_CODES = np.array([MISSING, NON_FINITE, SATURATED], dtype=np.int64)
"""Reason codes of a revolution lost to missing or clipped samples (the load is stale)."""
REJOIN = _step.REJOIN
"""Clean samples after a fault before the steady-state filter takes over again."""

def _trimmed_mean(values: Any) -> float:
    """The load window's mean of one window of floats
    (:func:`estimators.load_kernel.trimmed_mean`: without the lowest and the highest)."""
    v = np.array(values, dtype=np.float64).reshape(-1)
    return float(_load.trimmed_mean(v, np.empty(v.size)))


LOW_RATE_LOAD_WINDOW = 16
"""Revolutions in the load's trimmed mean below 1 kHz (:func:`load_window_for`)."""


def load_window_for(sample_rate_hz: float) -> int:
    """The load window of an accelerometer at ``sample_rate_hz``: 3 revolutions (their
    median) from 1 kHz up, :data:`LOW_RATE_LOAD_WINDOW` below.

    Below 1 kHz the car's patch crossing at 50 km/h spans ~4 samples and the timing of
    its peaks comes in steps of a sample: one revolution's load scatters by ~10 % (sd)
    about an unbiased mean, against ~2 % at 1 kHz. Averaging more revolutions is what
    the measurement supports; the price is lag (16 revolutions are 2.3 s at 50 km/h).
    ``python scripts/load_window.py --rate 500`` prints the per-revolution scatter and
    the error of each window.
    """
    return 3 if sample_rate_hz >= 1000.0 else LOW_RATE_LOAD_WINDOW


@functools.lru_cache(maxsize=32)
def _steady_covariance(kp: KalmanParams) -> np.ndarray:
    """Posterior covariance of the [a_x, ω] filter after 2000 samples from
    :func:`initial_covariance` (its observable part has converged; v's keeps growing, as
    it does inside the steady-state path): the full filter's start when it takes over."""
    F, _, Q = discretize(kp)
    H, R, _ = measurement_model(kp, gnss=False)
    P = initial_covariance(kp, 20.0)
    eye = np.eye(len(P))
    for _ in range(2000):
        P = F @ P @ F.T + Q
        K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
        A = eye - K @ H
        P = A @ P @ A.T + K @ R @ K.T  # Joseph form
    P.setflags(write=False)  # shared by every pipeline of these parameters
    return P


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
        rolling_resistance: f_r of the rolling-resistance moment on the wheel,
            M_rr = f_r·F̂z·R·clip(R·ω/ROLLING_SPEED, −1, 1) (the full f_r·F̂z·R while it
            rolls, none on a locked, sliding tire); a known input of the ω row (the
            torque balance J·ω̇ = τ − M_rr − R·Fx), no term on the body, so
            ``kalman.resistive_torque`` should be 0.
        max_speed_change: a revolution whose wheel speed varied by more than this
            fraction of its mean is *transient* (see ``_speed_change``): with
            ``patch.patch_speed`` (the default: eq. (1) with the speed of the patch
            crossing) a braked one is used and flagged, an accelerating one is not
            (``_usable``); without it none is used.
        load_window: the load is the trimmed mean (without the lowest and the highest)
            of the last this many revolutions' loads — their median for 3 (a revolution
            whose peak fell on the in-patch vibration is an outlier; 1: the last
            revolution's alone); the envs take :func:`load_window_for` their rate.
        max_transient_change: a transient revolution whose speed varied by more than this
            is not used either (below ≈3 m/s at the end of a stop, where the lobes sink
            into the gravity ramp).
        encoder_resolution: angle of one encoder count [rad] (for the stuck-encoder test).
        detect_faults: screen the samples for sensor faults (module docstring).
        consistency_checks: also test a_x against the wheel's torque balance (needs the
            single-wheel model to hold: off for a vehicle whose chassis does not follow it).
        omega_glitch: largest second difference of the encoder speed between samples
            that is physical [rad/s] (the wheel's angular acceleration times dt, plus
            margin); beyond it a sample is a glitch.
        bias_threshold: smallest a_x inconsistency flagged [m/s^2] (eight standard
            errors of the residual are added to it).
        bias_window: blocks (of at least 10 samples) in the median of the a_x residual.
        gnss_timeout: time without a fix after which GNSS is flagged out [s].
        load_transfer_gain: M·h/(L·n_front) of the vehicle [N/(m/s^2)]: between
            revolutions the load moves with the chassis deceleration,
            F̂z = F̂z(last revolution) − gain·(a_x − a_x(last revolution)), and before the
            first one F̂z = nominal − gain·a_x (the rigid-body load transfer; 0: held, as
            for the single wheel, whose load does not move).
    """

    kalman: KalmanParams
    nominal_load: float
    sample_rate_hz: float = 1000.0
    patch_angle: float | None = 0.0
    full_scale: float | None = None
    gnss_latency: float = 0.1
    patch: PatchConfig = field(default_factory=lambda: PatchConfig(patch_speed=True))
    track_nis: bool = False
    rolling_resistance: float = 0.0
    max_speed_change: float = 0.1
    max_transient_change: float = 0.5
    load_window: int = 3
    encoder_resolution: float = 2.0 * math.pi / 2048
    detect_faults: bool = True
    consistency_checks: bool = False
    omega_glitch: float = 8.0
    bias_threshold: float = 0.2
    bias_window: int = 10
    gnss_timeout: float = 0.5
    load_transfer_gain: float = 0.0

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
        for name in ("encoder_resolution", "omega_glitch", "bias_threshold", "gnss_timeout",
                     "max_speed_change", "max_transient_change"):
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, int | float) and math.isfinite(v)
                                           and v > 0):
                raise ValueError(f"PipelineConfig.{name}={v!r} must be a positive number")
        for name in ("detect_faults", "consistency_checks"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"PipelineConfig.{name} must be True or False, got "
                                 f"{getattr(self, name)!r}")
        g = self.load_transfer_gain
        if isinstance(g, bool) or not (isinstance(g, int | float) and math.isfinite(g)
                                       and g >= 0):
            raise ValueError(f"PipelineConfig.load_transfer_gain={g!r} must be a finite "
                             "number >= 0 [N/(m/s^2)]")
        if self.consistency_checks and self.kalman.accel_input:
            raise ValueError("PipelineConfig.consistency_checks needs the paper's filter "
                             "form: with kalman.accel_input the chassis a_x is the "
                             "vehicle's, not this wheel's")
        lw = self.load_window
        if isinstance(lw, bool) or not isinstance(lw, int) or not 1 <= lw <= 100:
            raise ValueError(f"PipelineConfig.load_window={lw!r} is not valid; allowed an "
                             "integer in [1, 100]")
        w = self.bias_window
        if isinstance(w, bool) or not isinstance(w, int) or not 3 <= w <= 1000:
            raise ValueError(f"PipelineConfig.bias_window={w!r} is not valid; allowed an "
                             "integer in [3, 1000]")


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


def standstill_offset(accel: np.ndarray) -> float:
    """The accelerometer offset from samples taken at rest [m/s^2]: their mean (missing
    samples skipped; 0 when none is finite).

    At a standstill the chassis accelerometer reads the specific force of gravity along
    its axis, g·sin(grade), plus its own bias — the reading a hill-start assistant
    takes while the brake holds the car. Subtracted from a_x afterwards
    (:meth:`EstimatorPipeline.reset`), it leaves the vehicle's acceleration; without it
    the speed estimate of a launch up a 5 % grade gains 0.49 m/s every second.
    """
    a = np.asarray(accel, dtype=float).reshape(-1)
    a = a[np.isfinite(a)]
    return float(a.mean()) if a.size else 0.0


ESTIMATE_KEYS = ("speed", "wheel_speed", "friction_force", "normal_load", "mu", "slip",
                 "contact_length", "wheel_accel", "torque", "nis")


class _Work:
    """The arrays one control step of k samples works in (the pipeline keeps one per k it
    has seen: every step's values are written before they are read)."""

    def __init__(self, k: int, steady: SteadyStateKF, track_nis: bool) -> None:
        self.samples = np.empty((8, k))  # t, circ, angle, ω, a_x, τ; a_x, τ as measured
        self._views()
        self.no_gnss = np.full((1, k), np.nan)
        self.flags = np.zeros((1, len(FAULTS)), dtype=bool)
        self.out_f = np.zeros((1, 3))
        self.out_b = np.zeros((1, 5), dtype=bool)
        # the steady-state filter's window product (and its innovations, for the NIS)
        self.window = steady.window_matrix(k)
        self.innovations = steady.innovation_rows(k) if track_nis else (
            np.zeros((0, steady._nz, 4 + 3 * k)), np.zeros((0, steady._nz)))

    def _views(self) -> None:
        self.rows = tuple(self.samples[c:c + 1] for c in range(8))  # (1, k) views

    def __getstate__(self) -> dict[str, Any]:
        return {k: v for k, v in self.__dict__.items() if k != "rows"}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._views()  # (a pickle copies views: they are made again on the samples)


class EstimatorPipeline:
    """Kalman filter + contact patch + load network, fed one control step at a time
    (a step is the compiled kernel :func:`estimators.update_kernel.update`, run for this
    one wheel: the batched pipeline runs it for N).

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
        # the full filter's model (kf_kernel.kf_window), its covariance and inputs held
        F, B, Q = _augmented_B(kp)
        H, R, offset = measurement_model(kp, gnss=True)
        self._kf_model = (F, B, Q, H, np.ascontiguousarray(np.diag(R)), offset)
        self._P = np.zeros((1, 4, 4))
        self._kf_torque = np.zeros(1)
        self._kf_accel = np.zeros(1)
        self._full_on = np.zeros(1, dtype=bool)  # the full filter runs (else steady-state)
        self._P_rejoin = _steady_covariance(kp)
        self.tracker = ContactPatchTracker(config.sample_rate_hz,
                                           patch_angle=config.patch_angle,
                                           full_scale=config.full_scale, config=config.patch)
        self._lat_n = max(1, int(round(config.gnss_latency * config.sample_rate_hz)))
        self._constants_of: PipelineConfig | None = None
        self._net_of = load_net
        self._net = _update.network_arrays(load_net)
        self._work: dict[int, _Work] = {}
        self._constants()
        self._row = np.zeros(1, dtype=np.int64)
        self.reset(0.0)

    def _constants(self) -> None:
        """The kernels' constant vectors from ``self.config`` (built again when the config
        is replaced)."""
        config = self.config
        if self._net_of is not self.load_net:  # (the network replaced)
            self._net = _update.network_arrays(self.load_net)
            self._net_of = self.load_net
        if self._constants_of is config:
            return
        self._work.clear()  # (their windows follow config.track_nis)
        kp = config.kalman
        # a_x residual of a block of >= BLOCK samples: its noise, hence the threshold
        fs = config.sample_rate_hz
        sig_tau = kp.inertia * math.sqrt(kp.omega_model_psd * fs)
        rm = kp.radius * kp.mass
        n = BLOCK
        sig_e = math.sqrt(kp.accel_noise_std**2 / n + (sig_tau / rm) ** 2 / n
                          + (2.0 * kp.omega_noise_std * kp.inertia * fs / (n * rm)) ** 2)
        self.bias_threshold = config.bias_threshold + 8.0 * 1.2533 * sig_e / math.sqrt(
            config.bias_window)
        """a_x inconsistency flagged [m/s^2]: the configured floor plus eight standard
        errors of the median residual"""
        self._lc = _load.constants(config.max_speed_change, config.max_transient_change,
                                   config.patch.patch_speed, config.load_transfer_gain)
        self._c = _screen.constants(kp.dt, config.encoder_resolution, config.omega_glitch,
                                    kp.inertia, kp.radius, kp.mass, kp.accel_input,
                                    config.rolling_resistance, self.bias_threshold)
        self._pc = {gnss: _step.constants(kp.omega_lag, config.detect_faults,
                                          config.consistency_checks, gnss, kp.accel_input)
                    for gnss in (False, True)}
        self._constants_of = config

    # ------------------------------------------------------------------------------------
    def reset(self, omega0: float, torque0: float = 0.0, accel_offset: float = 0.0
              ) -> dict[str, Any]:
        """Start an episode from free rolling at wheel speed ``omega0`` [rad/s].

        ``accel_offset`` [m/s^2]: what the chassis accelerometer reads with the vehicle
        at rest (:func:`standstill_offset`) — a road grade's g·sin(grade) and the sensor's
        bias, which the accelerometer cannot tell from acceleration. The filter takes
        a_x − offset; the load transfer keeps the raw reading (the grade's gravity
        shifts the load as an acceleration would).
        """
        if not math.isfinite(omega0):
            raise ValueError(f"omega0 must be finite, got {omega0!r}")
        if isinstance(accel_offset, bool) or not isinstance(accel_offset, int | float) \
                or not math.isfinite(accel_offset):
            raise ValueError(f"accel_offset must be a finite number [m/s^2], got "
                             f"{accel_offset!r}")
        self.accel_offset = float(accel_offset)
        self._offset = np.array([self.accel_offset])
        self.x = np.ascontiguousarray(initial_state(float(omega0), self.radius, torque0),
                                      dtype=np.float64)
        self._full_on[0] = False
        self._tq_last = np.array([float(torque0) if math.isfinite(torque0) else 0.0])
        # the filter's speeds of the last samples (the GNSS fix's latency), a ring
        self._v_hist = np.full((1, self._lat_n + 1), float(self.x[0]))
        self._v_pos = np.zeros(1, dtype=np.int64)
        self.tracker.reset()
        # the load's state: one row of the load kernels' arrays (estimators.load_kernel)
        self._load = np.array([float(self.config.nominal_load)])
        self._loads = np.zeros((1, self.config.load_window))  # the last loads (a ring)
        self._loads_n = np.zeros(1, dtype=np.int64)
        self._load_valid = np.zeros(1, dtype=bool)
        self._a_step = np.zeros(1)  # mean chassis a_x of the last step (load transfer)
        self._a_ref = np.zeros(1)  # ... at the load's last revolution (0: free rolling)
        # (step end, step a_x) of the last steps, as long as the slowest revolution kept
        hist = int(self.tracker.max_revolution_time * self.config.sample_rate_hz) + 1 \
            if self.config.load_transfer_gain else 1
        self._a_hist = np.zeros((1, hist, 2))
        self._a_n = np.zeros(1, dtype=np.int64)
        self._contact = np.zeros(1)
        self._speed_change = np.zeros(1)
        self._revs = np.zeros(1, dtype=np.int64)
        self._last_rev = np.zeros((1, 3))
        # fault screening state: one row of the screening kernels' arrays
        w0 = float(self.x[1])
        self._w_hist = np.array([[w0, w0]])  # the last two encoder speeds delivered
        self._phi_prev = np.array([math.nan])  # the last encoder angle
        self._accel_bad = np.zeros(1, dtype=bool)
        self._resid = np.zeros((1, self.config.bias_window))  # the last blocks' residuals
        self._resid_n = np.zeros(1, dtype=np.int64)
        self._block = np.array([[0.0, 0.0, 0.0, 0.0, math.nan, math.nan]])  # Σa Στ ΣM n t0 ω0
        self._load_stale = np.zeros(1, dtype=bool)
        self._last_fix = math.nan
        self._clean = np.zeros(1, dtype=np.int64)
        self._sat = np.array([[0.0, 0.0, -math.inf]])  # record peak, times met, when last
        self._tire_noisy = np.zeros(1, dtype=bool)  # learned from the first valid revolution
        self.last = self._estimates(valid_kf=True, valid_torque=True, wheel_accel=0.0,
                                    torque=float(self._tq_last[0]), nis=0.0)
        return self.last

    def _estimates(self, *, valid_kf: bool, valid_torque: bool, wheel_accel: float,
                   torque: float, nis: float, det: tuple[str, ...] = (),
                   valid_wheel: bool = True, valid_gnss: bool = True) -> dict[str, Any]:
        v, w, fx, _ = self.x.tolist()
        v_pos = max(v, 0.0)
        slip = (self.radius * w - v_pos) / max(v_pos, SPEED_EPS)
        load = self.load
        if self.config.load_transfer_gain:
            load = max(load - self.config.load_transfer_gain
                       * (float(self._a_step[0]) - float(self._a_ref[0])), 0.0)
        valid_load = self.load_valid and not self._load_stale[0] and not (
            det and any(d.startswith("tire_accel") for d in det))
        return {
            "speed": v_pos, "wheel_speed": w, "friction_force": fx,
            "normal_load": load, "mu": fx / max(load, 1e-9), "slip": slip,
            "contact_length": self.contact_length, "wheel_accel": wheel_accel,
            "torque": torque, "nis": nis,
            "valid_speed": valid_kf, "valid_friction": valid_kf and valid_torque,
            "valid_load": valid_load,
            "valid": (valid_kf and valid_torque and valid_load and valid_wheel
                      and valid_gnss),
            "valid_wheel": valid_wheel, "valid_gnss": valid_gnss, "faults": det,
            "revolutions": self.revolutions, "standstill": False, "gnss_fix": False,
            "load_speed_change": self.load_speed_change,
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
        self._constants()
        w = self._work.get(k)
        if w is None:
            w = self._work[k] = _Work(k, self._steady, self.config.track_nis)
        buf = w.samples  # copies: the kernel sets the distrusted samples NaN in place
        for c, a in enumerate((s.t, s.circumferential, s.encoder_angle, s.encoder_omega,
                               s.accel, s.torque, s.accel, s.torque)):
            buf[c] = a
        t2, circ2, phi2, w2, a2, tq2, a_raw, tq_raw = w.rows
        tracker = self.tracker
        tracker.accept_times(buf[0])  # (checked before any state changes)
        flags = w.flags
        flags[:] = False
        gnss_here = s.gnss is not None and bool(np.isfinite(s.gnss).any())
        valid_gnss = True
        if s.gnss is not None and self.config.detect_faults:
            valid_gnss = self._gnss_ok(s, gnss_here, flags)
        if s.gnss is not None:
            gnss = np.array(s.gnss, dtype=np.float64).reshape(1, k)
            if not self._full_on[0]:  # GNSS aiding from the start: the filter's own prior
                self._start_full(initial_covariance(self._full_params, float(self.x[0])))
        else:
            gnss = w.no_gnss
        track = tracker.patch_angle is not None
        ts = tracker._state
        if track:
            ts._reserve(self._row, k)
        x = self.x.reshape(1, 4)
        W, g = w.window
        Ys, gys = w.innovations
        _update.update(
            self._row, t2, circ2, phi2, w2, a2, tq2, a_raw, tq_raw, gnss, flags, w.out_f,
            w.out_b, x, self._load, self._w_hist, self._phi_prev, self._sat,
            self._tire_noisy, self._accel_bad, self._c, self._pc[s.gnss is not None],
            self._tq_last, self._offset, self._block, self._resid, self._resid_n,
            self._full_on, self._clean, self._P, self._P_rejoin, self._kf_torque,
            self._kf_accel, self._v_hist, self._v_pos, *self._kf_model, W, g, Ys, gys,
            self.config.kalman.dt, self.radius, track, ts.data, ts.free, ts.n_free,
            ts.table, ts.n_chunks, ts.start, ts.length, ts.rev, ts.hi, ts.has_rev,
            tracker.patch_angle if track else 0.0, ts.capacity, ts.max_revolution_time,
            ts.sample_rate_hz, ts.full_scale, ts.cfg, ts.scratch, _LOST_CODES, self._lc,
            self._load_stale, self._revs, self._contact, self._speed_change, *self._net,
            self._a_step, self._a_hist, self._a_n, self._loads, self._loads_n,
            self._load_valid, self._a_ref, self._last_rev)
        f, b = w.out_f[0].tolist(), w.out_b[0].tolist()
        still = b[_update.O_STILL]
        if not track:  # the patch angle is being located: the tracker's own face
            self._locate_and_load(t2[0], circ2[0], phi2[0], w2[0])
            flags[0, _screen.STALE] = bool(self._load_stale[0]) and (
                self.config.detect_faults or still)
        on = flags[0].tolist()
        det = tuple(FAULTS[j] for j, hit in enumerate(on) if hit) if True in on else ()
        self.last = self._estimates(valid_kf=b[_update.O_VALID_KF],
                                    valid_torque=b[_update.O_VALID_TORQUE],
                                    wheel_accel=f[_update.O_WHEEL_ACCEL],
                                    torque=f[_update.O_TORQUE], nis=f[_update.O_NIS],
                                    det=det, valid_wheel=b[_update.O_VALID_WHEEL],
                                    valid_gnss=valid_gnss)
        self.last["gnss_fix"] = gnss_here
        self.last["standstill"] = still
        return self.last

    def _gnss_ok(self, s: StepSamples, fix: bool, flags: np.ndarray) -> bool:
        t_end = float(s.t[-1])
        if fix:
            self._last_fix = float(s.t[np.flatnonzero(np.isfinite(s.gnss))[-1]])
            return True
        if not math.isfinite(self._last_fix):
            self._last_fix = float(s.t[0])
        if t_end - self._last_fix > self.config.gnss_timeout:
            flags[0, _screen.GNSS_OUTAGE] = True
            return False
        return True

    def _start_full(self, P0: np.ndarray) -> None:
        """Hand the state to the full filter, from covariance ``P0``."""
        self._full_on[0] = True
        self._P[0] = P0
        self._kf_torque[0] = self._tq_last[0]
        self._kf_accel[0] = 0.0

    def _locate_and_load(self, t: np.ndarray, circumferential: np.ndarray,
                         encoder_angle: np.ndarray, encoder_omega: np.ndarray) -> None:
        """While the patch angle is not known (the kernel tracks no revolution): the
        step's screened samples to the tracker, which locates the angle and then tracks
        what it held; the revolutions that gives into the load (the kernel's
        :func:`~estimators.update_kernel.loads`)."""
        out = self.tracker.push_accepted(t, circumferential, encoder_angle,
                                         self.radius * encoder_omega)
        if out is None:
            return
        ints = np.ascontiguousarray(np.column_stack((out.env, out.round, out.ints)))
        _update.loads(ints, out.floats, out.stats, _LOST_CODES, self._lc, self._load_stale,
                      self._tire_noisy, self._revs, self._contact, self._speed_change,
                      *self._net, self._a_step, self._a_hist, self._a_n, self._loads,
                      self._loads_n, self._load, self._load_valid, self._a_ref,
                      self._last_rev)

    # the load's state as the pipeline's attributes
    @property
    def load(self) -> float:
        """The load estimate of the last revolutions [N] (nominal before the first)."""
        return float(self._load[0])

    @property
    def load_valid(self) -> bool:
        """Whether a revolution has given the load yet."""
        return bool(self._load_valid[0])

    @property
    def revolutions(self) -> int:
        """Revolutions used so far."""
        return int(self._revs[0])

    @property
    def contact_length(self) -> float:
        """Contact length of the last revolution used [m]."""
        return float(self._contact[0])

    @property
    def load_speed_change(self) -> float:
        """(max − min)/mean wheel speed over the last revolution used."""
        return float(self._speed_change[0])

    @property
    def last_revolution(self) -> tuple[float, float, float] | None:
        """(t_start, t_end, load) of the last revolution used for the load [s, s, N]."""
        if not self._load_valid[0]:
            return None
        t0, t1, load = self._last_rev[0].tolist()
        return (t0, t1, load)
