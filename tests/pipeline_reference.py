"""The plain Python estimator pipeline the compiled kernels replaced: the fault screening
and the a_x monitor (``estimators/screen_kernel.py``) as the package wrote them before,
sample by sample in Python and numpy, inside the whole scalar pipeline of the time. Tests
hold :class:`~estimators.pipeline.EstimatorPipeline` and
:class:`~estimators.batch.BatchEstimatorPipeline` to it, estimate for estimate
(tests/test_vector.py); nothing in the package imports it.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np
from tracker_reference import ReferenceTracker as ContactPatchTracker

from estimators.contact_patch import MISSING, NON_FINITE, REASONS, SATURATED
from estimators.kalman import NumpyKF, SteadyStateKF, initial_state
from estimators.load_net import LoadNetwork
from estimators.pipeline import (
    REJOIN,
    ROLLING_SPEED,
    SPEED_EPS,
    STANDSTILL_SPEED,
    PipelineConfig,
    StepSamples,
    _steady_covariance,
)
from estimators.screen_kernel import BLOCK, GROSS, SAT_MIN, SAT_REPEATS

_add_reduce = np.add.reduce
_LOST = (REASONS[MISSING], REASONS[NON_FINITE], REASONS[SATURATED])
_KF_FAULTS = ("accel_missing", "accel_inconsistent", "torque_missing")


def trimmed_means(buf: np.ndarray, count: np.ndarray) -> np.ndarray:
    """Mean of the first ``count[r]`` values of each row of ``buf`` without the lowest and
    the highest (all of them for one or two): the median of three or four. Summed in
    ascending order, one after the other (the load window as numpy, one row per wheel)."""
    out = np.empty(buf.shape[0])
    for c in np.unique(count).tolist():
        sel = count == c
        v = np.sort(buf[sel, :c], axis=1)
        lo, hi = (0, c) if c <= 2 else (1, c - 1)
        total = 0.0 + v[:, lo]
        for j in range(lo + 1, hi):
            total = total + v[:, j]
        out[sel] = total / (hi - lo)
    return out


def _trimmed_mean(values: Any) -> float:
    v = np.asarray(values, dtype=np.float64).reshape(1, -1)
    return float(trimmed_means(v, np.array([v.shape[1]]))[0])


class FaultScreening:
    """The screening steps of the estimator pipeline (a base of
    :class:`~estimators.pipeline.EstimatorPipeline`, which holds their state)."""

    config: Any

    def _screen(self, s: StepSamples, det: list[str]) -> tuple[StepSamples, bool]:
        """The samples with what is not to be believed set missing (module docstring),
        and whether a_x, ω and τ are then all finite."""
        cfg = self.config
        w = np.asarray(s.encoder_omega, dtype=float)
        phi = np.asarray(s.encoder_angle, dtype=float)
        k = len(w)
        dt = cfg.kalman.dt
        wl = w.tolist()
        # second differences of ω, and the angle the speeds say the wheel turned
        a0, b0 = a, b = self._w_hist
        d2max, wsum = 0.0, 0.0
        for x in wl:
            d = abs(x - 2.0 * b + a)
            if d > d2max or d != d:  # NaN counts as a jump
                d2max = d if d == d else math.inf
            wsum += x
            a, b = b, x
        self._w_hist = (a, b)
        phi_prev = self._phi_prev
        self._phi_prev = float(phi[-1])
        bad_w: np.ndarray | None = None
        bad_phi: np.ndarray | None = None
        if not math.isfinite(wsum) or not math.isfinite(self._phi_prev):
            fin = np.isfinite(w) & np.isfinite(phi)
            if not fin.all():
                det.append("encoder_missing")
        # stuck: the angle did not advance while the speed says it must
        res = cfg.encoder_resolution
        advance = self._phi_prev - phi_prev
        if not (abs(advance - wsum * dt) <= max(2.0 * res, 0.05 * abs(wsum) * dt)):
            frozen = np.diff(phi, prepend=phi_prev) == 0.0
            stuck = frozen & (np.abs(w) * dt > 3.0 * res)
            if stuck.any():
                det.append("encoder_stuck")
                bad_w = bad_phi = stuck | (frozen & (w != 0.0))
        if d2max > cfg.omega_glitch:
            hist = np.concatenate(((a0, b0), w))
            with np.errstate(invalid="ignore", over="ignore"):  # inf − inf of a dropout
                d2 = np.abs(hist[2:] - 2.0 * hist[1:-1] + hist[:-2])
            glitch = d2 > cfg.omega_glitch  # NaN compares False
            if glitch.any():
                det.append("encoder_glitch")
                bad_w = glitch if bad_w is None else bad_w | glitch
        # a clipped in-tire sensor: its lobes all peak at exactly the same value
        circ = np.asarray(s.circumferential, dtype=float)
        cl = circ.tolist()
        bad_c = None
        c_ok = math.isfinite(sum(cl))
        if not c_ok and not np.isfinite(circ).all():
            det.append("tire_accel_missing")
        cmax = 0.0
        if self._tire_noisy and float(self.x[0]) > 1.0:
            if c_ok:
                cmax = max(max(cl), -min(cl))
            elif np.isfinite(circ).any():
                cmax = float(np.nanmax(np.abs(circ)))
        if cmax >= SAT_MIN:
            t_end = float(s.t[-1])
            if cmax > self._sat[0] or t_end - self._sat[2] > 0.5:
                self._sat = [cmax, 1, t_end]  # a new record (or the old one has aged)
            elif cmax == self._sat[0]:
                self._sat[1] += 1
                self._sat[2] = t_end
                if self._sat[1] >= SAT_REPEATS:
                    det.append("tire_accel_saturated")
                    bad_c = np.abs(circ) == cmax
        # sums: NaN (or an absurd value) anywhere shows; the monitor uses them too
        self._sums = (sum(s.accel.tolist()), sum(s.torque.tolist()))
        a_ok, t_ok = math.isfinite(self._sums[0]), math.isfinite(self._sums[1])
        if not a_ok and not np.isfinite(s.accel).all():
            det.append("accel_missing")
        tau_fill = None
        if not t_ok and not np.isfinite(s.torque).all():
            det.append("torque_missing")
            tau_fill = self._virtual_torque(s, w, b0, bad_w)
        if bad_w is None and bad_c is None and not self._accel_bad and tau_fill is None:
            return s, a_ok and t_ok and math.isfinite(wsum)
        out: dict[str, np.ndarray] = {}
        if tau_fill is not None:
            out["torque"] = tau_fill
        if bad_w is not None:
            out["encoder_omega"] = np.where(bad_w, np.nan, w)
        if bad_phi is not None:
            out["encoder_angle"] = np.where(bad_phi, np.nan, phi)
        if bad_c is not None:
            out["circumferential"] = np.where(bad_c, np.nan, s.circumferential)
        if self._accel_bad:
            out["accel"] = np.full(k, np.nan)
        s = s._replace(**out)
        return s, bool(np.isfinite(s.accel).all() and np.isfinite(s.encoder_omega).all()
                       and np.isfinite(s.torque).all())

    def _virtual_torque(self, s: StepSamples, w: np.ndarray, w_before: float,
                        bad_w: np.ndarray | None) -> np.ndarray:
        """Missing torque samples from the wheel's balance, τ = J·ω̇ + R·m·a_x + M_rr:
        without it the filter would hold the last torque, and the ω row, fed a wrong
        input, would drag F̂x (and so v̂) away while the torque is out."""
        kp = self.config.kalman
        tau = np.array(s.torque, dtype=float)
        miss = ~np.isfinite(tau)
        if self._accel_bad:
            return tau
        ww = np.where(bad_w, np.nan, w) if bad_w is not None else w
        m_rr = self._rolling_moment(s)  # while rolling, none on a locked wheel
        with np.errstate(invalid="ignore", over="ignore"):  # missing ω or a_x: no value
            dw = np.diff(ww, prepend=w_before) / kp.dt
            if kp.accel_input:  # a_x is the vehicle's: the wheel's force is F̂x
                virt = kp.inertia * dw + kp.radius * float(self.x[2]) + m_rr
            else:
                virt = kp.inertia * dw + kp.radius * (
                    kp.mass * np.asarray(s.accel, dtype=float)) + m_rr
        use = miss & np.isfinite(virt)
        tau[use] = virt[use]
        return tau

    def _monitor(self, raw: StepSamples, s: StepSamples, m_rr: np.ndarray,
                 det: list[str]) -> None:
        """Consistency of a_x with the wheel's torque balance (bias steps, clipping)."""
        kp = self.config.kalman
        blk = self._block
        w = s.encoder_omega
        t = s.t
        w_end, t_end = float(w[-1]), float(t[-1])
        acc, tq = raw.accel, raw.torque  # as measured (not the virtual torque)
        a_sum, tau_sum = self._sums  # of raw (from _screen)
        n = len(t)
        if not (math.isfinite(a_sum) and math.isfinite(tau_sum)):
            fa, ft = np.isfinite(acc), np.isfinite(tq)
            if fa.sum() < 0.5 * n or ft.sum() < 0.5 * n:
                blk[3], blk[4] = 0, math.nan  # too little to judge: start again
                self._flag_accel(det)
                return
            a_sum = float(acc[fa].mean()) * n
            tau_sum = float(tq[ft].mean()) * n
        fr_sum = sum(m_rr.tolist())
        if not math.isfinite(w_end):
            blk[3], blk[4] = 0, math.nan
            self._flag_accel(det)
            return
        if blk[3] == 0:
            if not math.isfinite(blk[4]):  # a block starts at a good speed sample
                blk[4], blk[5] = t_end, w_end
                self._flag_accel(det)
                return
            blk[0] = blk[1] = blk[2] = 0.0
        blk[0] += a_sum
        blk[1] += tau_sum
        blk[2] += fr_sum
        blk[3] += n
        if blk[3] >= BLOCK:
            m = blk[3]
            span = t_end - blk[4]
            a_w = ((blk[1] / m - blk[2] / m - kp.inertia * (w_end - blk[5]) / span)
                   / kp.radius) / kp.mass
            self._resid.append(blk[0] / m - a_w)
            blk[3], blk[4], blk[5] = 0, t_end, w_end
            r = self._resid
            thr = self.bias_threshold
            if not self._accel_bad and len(r) == r.maxlen and max(map(abs, r)) <= thr:
                self._flag_accel(det)  # all within the threshold: nothing to test
                return
            last3 = sorted((r[-1], r[-2], r[-3]))[1] if len(r) >= 3 else r[-1]
            level = sorted(r)[len(r) // 2] if len(r) == r.maxlen else math.nan
            if not self._accel_bad:
                # gross: one block beyond GROSS thresholds, or the median of three beyond
                # three (clipping in hard braking); else the median of the window
                self._accel_bad = (abs(r[-1]) > GROSS * thr
                                   or (len(r) >= 3 and abs(last3) > max(1.0, 3.0 * thr))
                                   or abs(level) > thr)
            elif abs(level) < 0.5 * thr and abs(last3) < 0.5 * thr:
                self._accel_bad = False  # consistent again
        self._flag_accel(det)

    def _flag_accel(self, det: list[str]) -> None:
        if self._accel_bad:
            det.append("accel_inconsistent")

    def _gnss_ok(self, s: StepSamples, fix: bool, det: list[str]) -> bool:
        t_end = float(s.t[-1])
        if fix:
            self._last_fix = float(s.t[np.flatnonzero(np.isfinite(s.gnss))[-1]])
            return True
        if not math.isfinite(self._last_fix):
            self._last_fix = float(s.t[0])
        if t_end - self._last_fix > self.config.gnss_timeout:
            det.append("gnss_outage")
            return False
        return True


class ReferencePipeline(FaultScreening):
    """Kalman filter + contact patch + load network, fed one control step at a time
    (the fault screening's steps are :class:`~estimators.screening.FaultScreening`'s).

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
        self.reset(0.0)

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
        self._loads: deque[float] = deque(maxlen=self.config.load_window)
        self.load_valid = False
        self._a_step = 0.0  # mean chassis a_x of the last step (load transfer)
        self._a_ref = 0.0  # ... at the load's last revolution (0: free rolling)
        self._a_hist: deque[tuple[float, float]] = deque(maxlen=self._speed_hist.maxlen)
        self.contact_length = 0.0
        self.load_speed_change = 0.0
        self._falling = False  # the wheel speed fell over the last revolution examined
        self.revolutions = 0
        self.last_revolution: tuple[float, float, float] | None = None
        """(t_start, t_end, load) of the last revolution used for the load [s, s, N]"""
        self._omega_prev = float(self.x[1])
        # fault screening state
        w0 = float(self.x[1])
        self._w_hist = (w0, w0)  # the last two encoder speeds delivered
        self._phi_prev = math.nan  # the last encoder angle
        self._accel_bad = False
        self._resid: deque[float] = deque(maxlen=self.config.bias_window)
        self._block = [0.0, 0.0, 0.0, 0, math.nan, math.nan]  # Σa, Στ, ΣF_res, n, t0, ω0
        self._load_stale = False
        self._last_fix = math.nan
        self._clean = 0
        self._sums = (0.0, 0.0)
        self._sat = [0.0, 0, -math.inf]  # in-tire record peak, times met, when last met
        self._tire_noisy = False  # learned from the first valid revolution
        self.last = self._estimates(valid_kf=True, valid_torque=True, wheel_accel=0.0,
                                    torque=self._last_torque, nis=0.0)
        return self.last

    def _estimates(self, *, valid_kf: bool, valid_torque: bool, wheel_accel: float,
                   torque: float, nis: float, det: tuple[str, ...] = (),
                   valid_wheel: bool = True, valid_gnss: bool = True) -> dict[str, Any]:
        v, w, fx = (float(self.x[0]), float(self.x[1]), float(self.x[2]))
        v_pos = max(v, 0.0)
        slip = (self.radius * w - v_pos) / max(v_pos, SPEED_EPS)
        load = self.load
        if self.config.load_transfer_gain:
            load = max(load - self.config.load_transfer_gain * (self._a_step - self._a_ref),
                       0.0)
        valid_load = self.load_valid and not self._load_stale and not (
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
        omega0 = float(self.x[1])
        raw = s
        det: list[str] = []
        if self.config.detect_faults:
            s, finite_in = self._screen(s, det)
        else:
            finite_in = bool(np.isfinite(s.accel).all() and np.isfinite(s.encoder_omega).all()
                             and np.isfinite(s.torque).all())
        gnss_here = s.gnss is not None and bool(np.isfinite(s.gnss).any())
        valid_gnss = True
        if s.gnss is not None and self.config.detect_faults:
            valid_gnss = self._gnss_ok(s, gnss_here, det)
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
            self._block[3] = 0  # the residual blocks restart when the wheel moves
            self._block[4] = math.nan
            if self._load_stale:
                det.append("load_stale")
            self.last = self._estimates(valid_kf=True, valid_torque=False, wheel_accel=0.0,
                                        torque=torque, nis=0.0, det=tuple(det),
                                        valid_wheel=not any(d.startswith("encoder") for d in det),
                                        valid_gnss=valid_gnss)
            self.last["standstill"] = True
            self.last["gnss_fix"] = gnss_here
            return self.last
        # Rolling resistance, a moment on the wheel that varies with its rolling: a known
        # input of the ω row, the filter's torque input τ − M_rr (a_x is the contact
        # force's alone: the body has no rolling-resistance term).
        m_rr = self._rolling_moment(s)
        if self.config.detect_faults and self.config.consistency_checks:
            was_bad = self._accel_bad
            self._monitor(raw, s, m_rr, det)
            if self._accel_bad and not was_bad:  # tripped by this step: not used now
                s = s._replace(accel=np.full(len(s.t), np.nan))
                finite_in = False
                self._choose_filter(False, len(s.t))
        kp = self.config.kalman
        accel = np.asarray(s.accel, dtype=float) - self.accel_offset
        # the known net torque τ − M_rr; the encoder's ω is late by omega_lag: its known
        # torque term (kalman.py)
        tau_in = np.asarray(s.torque, dtype=float) - m_rr
        if not finite_in:
            tau_in = np.nan_to_num(tau_in, nan=self._last_torque)
        omega = np.asarray(s.encoder_omega, dtype=float) + kp.omega_lag * tau_in / kp.inertia
        if s.gnss is None:
            self._choose_filter(finite_in and not det, len(s.t))
        if s.gnss is None and self._full is None:
            res = self._steady.run_window(self.x, np.asarray(s.torque, dtype=float) - m_rr,
                                          accel, omega, prev_torque=self._last_torque,
                                          return_nis=self.config.track_nis)
            valid_kf = bool(res.valid.all())
            x_new = res.x.copy()
            self._last_torque = float(res.last_torque)
            if res.nis is not None:
                nis = float(np.mean(res.nis))
        else:
            x_new, valid_kf, nis = self._full_filter(s, accel, omega, m_rr)
        if all(map(math.isfinite, x_new.tolist())):
            self.x = np.asarray(x_new, dtype=float)
        else:  # pragma: no cover - the filters never return NaN; hold if they did
            valid_kf = False
        self._update_load(s)
        dt_step = float(s.t[-1] - s.t[0]) + self.config.kalman.dt
        wheel_accel = (float(self.x[1]) - omega0) / dt_step
        if finite_in:
            torque = float(_add_reduce(s.torque)) / k  # np.mean's sum and division
        else:
            torque_ok = np.isfinite(s.torque)
            torque = float(np.mean(s.torque[torque_ok])) if torque_ok.any() else \
                self._last_torque
        valid_wheel = True
        if self.config.detect_faults:
            if self._load_stale:
                det.append("load_stale")
            if det:
                valid_wheel = not any(d.startswith("encoder") for d in det)
                if not valid_wheel or any(d in _KF_FAULTS for d in det):
                    valid_kf = False
        self.last = self._estimates(valid_kf=valid_kf and finite_in, valid_torque=True,
                                    wheel_accel=wheel_accel, torque=torque, nis=nis,
                                    det=tuple(det), valid_wheel=valid_wheel,
                                    valid_gnss=valid_gnss)
        self.last["gnss_fix"] = gnss_here
        self.last["standstill"] = False
        return self.last

    def _choose_filter(self, clean: bool, k: int) -> None:
        """The steady-state gain holds only while both measurements arrive: with a_x
        missing, (I − K H) F of the gain's ω column alone has an eigenvalue above 1 (the
        estimate diverges within a second). So a step with missing or distrusted samples
        switches to the full filter, which propagates P; after ``REJOIN`` clean samples
        (P has re-converged) it returns to the steady-state path."""
        if not clean:
            self._clean = 0
            if self._full is None:
                self._full = NumpyKF(self._full_params, float(self.x[0]), float(self.x[1]),
                                     torque0=self._last_torque,
                                     P0=_steady_covariance(self._full_params))
                self._full.x = self.x.copy()
        elif self._full is not None:
            self._clean += k
            if self._clean >= REJOIN:
                self._full = None

    def _speed_change(self, t0: float, t1: float) -> float:
        """(max − min)/mean of the wheel speed over the revolution (inf without samples):
        eq. (1) with the revolution's mean speed assumes a wheel turning steadily (the
        paper's trailer runs at constant speed); with the speed of the patch crossing
        (``patch.patch_speed``) a braked revolution measures its patch too, and this
        says how transient it was."""
        v = [vi for ti, vi in self._speed_hist if t0 <= ti <= t1 and math.isfinite(vi)]
        if not v:
            return math.inf
        self._falling = v[-1] < v[0]
        mean = sum(v) / len(v)
        return (max(v) - min(v)) / mean if mean > 0.0 else math.inf

    def _usable(self, change: float) -> bool:
        """Steady (≤ ``max_speed_change``), or with ``patch.patch_speed`` a braked
        revolution (the speed falling over it) up to ``max_transient_change``. An
        accelerating one beyond the steady limit stays unused: the first turn of the
        robot's spin-up from rest (its speed loop's α decaying within the turn, which the
        first-harmonic baseline does not follow) read +24 %."""
        cfg = self.config
        if change <= cfg.max_speed_change:
            return True
        return cfg.patch.patch_speed and self._falling and change <= cfg.max_transient_change

    def _at_standstill(self, s: StepSamples) -> bool:
        if float(self.x[0]) >= STANDSTILL_SPEED:
            return False
        w = np.asarray(s.encoder_omega, dtype=float)
        if np.all(w == 0.0):
            return True
        ok = np.isfinite(w)  # missing samples do not say the wheel turned
        return bool(ok.any() and np.all(w[ok] == 0.0))

    def _rolling_moment(self, s: StepSamples) -> np.ndarray:
        """M_rr = f_r·F̂z·R·clip(R·ω/ROLLING_SPEED, −1, 1) per sample [N m]."""
        fr = self.config.rolling_resistance
        if fr == 0.0:
            return np.zeros(len(s.t))
        w = np.asarray(s.encoder_omega, dtype=float)
        if not math.isfinite(float(w.sum())):
            w = np.nan_to_num(w, nan=float(self.x[1]))
        # (np.minimum/maximum: the same numbers as np.clip, faster)
        rolling = np.minimum(np.maximum(self.radius * w / ROLLING_SPEED, -1.0), 1.0)
        return fr * self.load * self.radius * rolling

    def _full_filter(self, s: StepSamples, accel: np.ndarray, omega: np.ndarray,
                     m_rr: np.ndarray) -> tuple[np.ndarray, bool, float]:
        """Sample-by-sample filter with the GNSS row; the fix's latency is compensated."""
        if self._full is None:
            self._full = NumpyKF(self._full_params, float(self.x[0]), float(self.x[1]),
                                 torque0=self._last_torque)
            self._full.x = self.x.copy()
        kf = self._full
        valid = True
        nis_sum, nis_n = 0.0, 0
        for j in range(len(s.t)):
            g = None
            if s.gnss is not None and math.isfinite(s.gnss[j]):
                # z(t − L) ≈ v(t) − (v̂(t) − v̂(t − L)): move the late fix to now
                g = float(s.gnss[j]) + (float(kf.x[0]) - self._v_hist[0])
            step = kf.step(float(s.torque[j]) - float(m_rr[j]), float(accel[j]),
                           float(omega[j]),
                           gnss_speed=g)
            valid &= bool(step.valid)
            if step.dof and math.isfinite(step.nis):  # absurd input: no NIS, not inf
                nis_sum += float(step.nis)
                nis_n += 1
            self._v_hist.append(float(kf.x[0]))
        return kf.x.copy(), valid, nis_sum / max(nis_n, 1)

    def _update_load(self, s: StepSamples) -> None:
        gain = self.config.load_transfer_gain
        if gain:
            a = np.asarray(s.accel, dtype=float)
            ok = np.isfinite(a)
            if ok.any():
                self._a_step = float(a[ok].mean())
                self._a_hist.append((float(s.t[-1]), self._a_step))
        speed = self.radius * np.asarray(s.encoder_omega, dtype=float)
        self._speed_hist.extend(zip(np.asarray(s.t, dtype=float).tolist(), speed.tolist(),
                                    strict=True))
        for rev in self.tracker.push(s.t, s.circumferential, s.encoder_angle, speed):
            if not rev.valid and rev.reason in _LOST:
                self._load_stale = True  # lost to missing or clipped samples
            if not rev.valid:
                continue
            change = self._speed_change(rev.t_start, rev.t_end)
            if not self._usable(change):
                continue
            self.load_speed_change = change
            self._load_stale = False
            # the repeat test needs a noisy sensor (a noiseless one repeats its peaks)
            self._tire_noisy = rev.noise_rms > 0.1
            self.revolutions += 1
            self.contact_length = float(rev.length)
            if self.load_net is None:
                continue
            load, in_range = self.load_net.predict_one(float(rev.length), float(rev.speed))
            # outside the network's trained range (e.g. the first turn of a spin-up from
            # rest, below the campaign's slowest test) the map is an extrapolation: unused
            if math.isfinite(load) and load > 0.0 and in_range:
                self.load_valid = True
                self.last_revolution = (float(rev.t_start), float(rev.t_end), load)
                if gain:  # the deceleration the revolution's load goes with
                    acc = [ai for ti, ai in self._a_hist if rev.t_start <= ti <= rev.t_end]
                    self._a_ref = sum(acc) / len(acc) if acc else self._a_step
                # the trimmed mean of the last load_window revolutions, each referred to
                # the static load (load + gain·a_ref) and brought back to this a_ref
                self._loads.append(load + gain * self._a_ref)
                self.load = _trimmed_mean(self._loads) - gain * self._a_ref


# typical magnitudes of the estimates (a value near 0 is compared on this scale)
SCALES = {"speed": 40.0, "wheel_speed": 100.0, "slip": 1.0, "normal_load": 4000.0,
          "friction_force": 4000.0, "mu": 1.0, "contact_length": 0.2, "wheel_accel": 1000.0,
          "torque": 3000.0, "nis": 1.0, "load_speed_change": 0.1}


def assert_estimates_close(got: dict[str, Any], want: dict[str, Any], where: object,
                           rel: float = 1e-9) -> None:
    """Two pipelines' estimates (dicts) agree: flags, faults and counts exactly, floats to
    ``rel`` of their value (of their typical magnitude near 0). The compiled pipeline sums
    the steady-state window product and the load network in plain order where this
    reference takes numpy's BLAS, so they differ in the last bits."""
    assert got.keys() == want.keys(), where
    for key, ref in want.items():
        val = got[key]
        if isinstance(ref, bool | str | tuple | int):
            assert val == ref, f"{where} {key}: {val!r} != {ref!r}"
            continue
        scale = SCALES.get(key, 1.0)
        assert abs(float(val) - float(ref)) <= rel * max(abs(float(ref)), 1e-3 * scale), (
            f"{where} {key}: {val!r} vs {ref!r}")
