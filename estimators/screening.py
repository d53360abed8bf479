"""The fault screening of :class:`~estimators.pipeline.EstimatorPipeline`: the steps that
decide which of a control step's samples are to be believed (the faults they name are in
:mod:`estimators.pipeline`'s docstring). :class:`FaultScreening` holds them; the pipeline
is one (its state is the pipeline's, set up by its ``reset``)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from estimators.pipeline import StepSamples

SAT_MIN = 20.0
"""In-tire peaks below this [m/s^2] are not tested for clipping."""
SAT_REPEATS = 6
"""A step maximum of the in-tire signal met exactly this often (no larger one between,
each within 0.5 s of the last) is a clipped sensor: noise makes real peaks differ."""
BLOCK = 10
"""Samples in one block of the a_x consistency residual (at least)."""
GROSS = 10.0
"""An a_x residual of one block beyond this many thresholds trips at once (≈3 m/s² for
the car; the model error of the single-wheel world stays below 1.1 m/s², lock-ups
included)."""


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
