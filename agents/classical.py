"""Classical ABS and traction controllers, one interface, registered by name.

Every controller acts on the observation (by field name, so it works with the
"estimated" and the "both" layouts); only the ``oracle`` reads ``info["true"]``.

    ctrl = make_controller("pid_slip", env)   # env: a tire_env env (wrapped or not)
    obs, info = env.reset(seed=0); ctrl.reset()
    action = ctrl.act(obs, info)

Controllers keep their own command level in [0, 1] and emit it as the continuous
action 2·level − 1, or, for ``action_type="discrete"``, as the valve action (build 2,
hold 1, dump 0) that moves the env's level toward theirs.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from tire_env.envs.base import SPEED_SCALE, WHEEL_ACCEL_SCALE
from tire_env.params import GRAVITY

STEP_DOUBLING = 0.08
"""The rule-based controller's step build rate doubles every this many seconds [s]."""
GAIN_SPEED = 12.0
"""Below this speed [m/s] the slip loops' gains fall in proportion to the speed."""


def brake_lead(level: float, now: float, dt: float, time_constant: float) -> float:
    """The command that brings a first-order brake (lag ``time_constant`` [s]) from the
    torque level ``now`` to ``level`` (both in [0, 1] of τ_max) within one control step
    ``dt``: past the target by the lag's share, 1/(1 − e^(−dt/τ)); its rate limits still
    bound how fast it gets there."""
    if time_constant <= 0.0:
        return level
    alpha = 1.0 - math.exp(-dt / time_constant)
    return now + (min(max(level, 0.0), 1.0) - now) / alpha


class Controller:
    """Base: field lookup, action encoding, the command level."""

    name = "controller"
    tasks: tuple[str, ...] = ("abs",)
    needs_true = False

    def __init__(self, env: Any):
        base = env.unwrapped
        self.env = base
        self.task = base.task
        if self.task not in self.tasks:
            raise ValueError(f"controller {self.name!r} does not support the "
                             f"{self.task!r} task; it supports {list(self.tasks)}")
        self.fields = {n: i for i, n in enumerate(base.observation_fields)}
        self.discrete = base.action_type == "discrete"
        self.dt = base.control_dt
        self.level = 0.0

    def reset(self) -> None:
        """Start of an episode."""
        self.level = 0.0

    def field(self, obs: np.ndarray, name: str) -> float:
        """One observation component by name (``*_est`` falls back to the true field)."""
        if name in self.fields:
            return float(obs[self.fields[name]])
        raise ValueError(f"controller {self.name!r} needs observation field {name!r}; this "
                         f"env observes {sorted(self.fields)}")

    def encode(self, level: float) -> Any:
        """Command level in [0, 1] → the env's action."""
        level = min(max(level, 0.0), 1.0)
        if not self.discrete:
            self.level = level
            return np.array([2.0 * level - 1.0], dtype=np.float32)
        env_level = 0.5 * (self.env.last_action + 1.0)
        tol = 0.5 * self.env.build_rate * self.dt
        self.level = level
        if level > env_level + tol:
            return 2
        if level < env_level - tol:
            return 0
        return 1

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> Any:
        raise NotImplementedError


class FullBrake(Controller):
    """Full command all the time: locks the wheel (ABS) / full torque (traction)."""

    name = "full_brake"
    tasks = ("abs", "traction")

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> Any:
        return self.encode(1.0)


class RuleBased(Controller):
    """Bosch-style ABS cycling on wheel deceleration and slip thresholds.

    Phases of the classic control cycle (Bosch Automotive Handbook, "ABS control
    cycle"): (1) build until the wheel's circumferential deceleration R·ω̇ passes −a;
    (2) hold; (3) dump once the slip passes λ₁ while the wheel is not re-accelerating,
    until it stops decelerating and the slip is back; (4) hold while it re-accelerates
    past +a; (5) rebuild quickly
    to a share of the command at which the wheel became unstable, then in small steps
    until −a is passed again. Like the hydraulic unit remembering the lock pressure, the
    dump and step rates are fractions of that lock command per second, so one tuning
    serves ice and dry asphalt alike. (6) While stepping, a tire that stays in its
    linear range — |μ̂|/|κ̂| above ``linear_slope``, far below the peak, for
    ``fast_after`` s — says the road has got better (a low-to-high μ jump): the lock
    level is forgotten and the brake builds fast again (the slip-slope idea of Gustafsson
    1997, "Slip-based tire-road friction estimation"; the car's tire has
    |μ|/|κ| ≈ C_κ/Fz ≈ 26 at small slip, 2–5 near the peak of ice or snow). Below
    ``cutout_speed`` the ABS switches off and the brake is applied fully, as production
    systems do near standstill. A wheel deeper in slip than ``deep_slip`` is locking (a
    sudden low-μ patch): the command goes to zero at once (the outlet valve fully open;
    the modulator's dump rate bounds how fast the torque falls). On ice, whose sliding
    friction falls with the sliding speed, a wheel that has locked spins back up at only
    μ_k(v)·Fz·R/J, so the lock is cut short only by releasing it before it is complete.
    """

    name = "rule_based"

    def __init__(self, env: Any, *, decel_threshold: float = 1.4 * GRAVITY,
                 accel_threshold: float = 0.9 * GRAVITY, slip_threshold: float = 0.14,
                 build_rate: float = 8.0, rebuild_share: float = 0.93, step_rate: float = 0.6,
                 dump_rate: float = 12.0, cutout_speed: float = 2.5,
                 linear_slope: float = 12.0, fast_after: float = 0.05,
                 deep_slip: float = 0.3):
        super().__init__(env)
        self.cutout_speed = cutout_speed
        self.linear_slope = linear_slope
        self.deep_slip = deep_slip
        self.fast_after = fast_after
        self.a_minus = -decel_threshold / WHEEL_ACCEL_SCALE
        self.a_plus = accel_threshold / WHEEL_ACCEL_SCALE
        self.slip_thr = slip_threshold
        self.build_rate = build_rate
        self.rebuild_share = rebuild_share
        self.step_rate = step_rate
        self.dump_rate = dump_rate
        self.reset()

    def reset(self) -> None:
        super().reset()
        self.phase = "build"
        self.lock_level: float | None = None  # command at which the wheel last became unstable
        self.dump_from = 1.0  # command when the current dump began
        self.step_time = 0.0
        self.linear_time = 0.0  # how long the tire has stayed in its linear range

    def _friction_level(self, obs: np.ndarray) -> float:
        """The estimated friction torque R·|μ̂|·F̂z as a command level."""
        if "mu_est" in self.fields:
            mu, load = self.field(obs, "mu_est"), self.field(obs, "load_est")
        else:
            mu, load = self.field(obs, "mu"), self.field(obs, "load")
        v = self.env.vehicle
        return v.rolling_radius * abs(mu) * load * v.normal_load / v.brake.max_torque

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> Any:
        acc = self.field(obs, "wheel_accel" if "wheel_accel" in self.fields
                         else "wheel_accel_true")
        slip = self.field(obs, "slip_est" if "slip_est" in self.fields else "slip")
        speed = SPEED_SCALE * self.field(obs, "speed_est" if "speed_est" in self.fields
                                         else "speed")
        if speed < self.cutout_speed:
            # ABS cut-out at walking pace: lock-up costs nothing any more
            return self.encode(1.0)
        mu = self.field(obs, "mu_est" if "mu_est" in self.fields else "mu")
        if self.phase == "step" and self.lock_level is not None \
                and abs(mu) > self.linear_slope * max(abs(slip), 0.002):
            self.linear_time += self.dt
            if self.linear_time > self.fast_after:  # the road got better: build fast
                self.lock_level = None
        else:
            self.linear_time = 0.0
        ph, level = self.phase, self.level
        if ph != "dump" and slip < -self.slip_thr and acc < self.a_plus:
            # past the slip threshold and not recovering: whatever the phase, dump; the
            # road's limit is the friction torque the estimators report at this moment
            ph = "dump"
            self.dump_from = level
            self.lock_level = min(max(self._friction_level(obs), 0.02), level) \
                if level > 0.0 else 0.02
        elif ph in ("build", "step") and acc < self.a_minus:
            ph = "hold1"
        elif ph == "hold1" and acc > self.a_minus:
            ph = "step"
        elif ph == "dump" and acc > self.a_minus and slip > -self.slip_thr:
            ph = "hold2"
        elif ph == "hold2" and acc < self.a_plus:
            ph = "step"
            level = max(level, self.rebuild_share * (self.lock_level or 1.0))
        self.step_time = self.step_time + self.dt if ph == "step" else 0.0
        self.phase = ph
        if ph == "build" or (ph == "step" and self.lock_level is None):
            level += self.build_rate * self.dt  # no lock seen yet: keep building fast
        elif ph == "step":
            # small steps, doubling every STEP_DOUBLING s while the wheel stays stable
            # (the road may have got better)
            level += self.step_rate * self.lock_level * 2.0 ** (
                self.step_time / STEP_DOUBLING) * self.dt
        elif ph == "dump":
            # a wheel deep in slip (locking, e.g. on a sudden patch of ice): dump all
            level = 0.0 if slip < -self.deep_slip \
                else level - self.dump_rate * self.dump_from * self.dt
        return self.encode(level)


class TCS(Controller):
    """Rule-based traction control in the style of production TCS: drive-torque reduction
    and restore on wheel-acceleration and slip thresholds.

    The driver asks for full torque; the TCS takes it away when the driven wheel starts to
    spin and gives it back in steps (the engine-intervention cycle of Bosch, *Automotive
    Handbook*, 9th ed. 2014, "Traction control system (TCS)", and Bosch, *Safety, Comfort
    and Convenience Systems*, 2006, "Traction control system": the wheel's acceleration
    and slip past thresholds start the torque reduction, the torque is restored once the
    wheel runs stable again). Signals: the wheel's circumferential acceleration R·ω̇
    (encoder), the slip κ̂ and the transmitted friction torque R·|μ̂|·F̂z (estimates; the
    true fields with ``observation="true"``). The body's acceleration is estimated as
    â = |μ̂|·F̂z/m, so the wheel's *excess* acceleration R·ω̇ − â is the share of the drive
    torque the road does not take — it grows the moment the torque passes the peak of the
    μ–slip curve (Burckhardt 1993, *Fahrwerktechnik: Radschlupf-Regelsysteme*: the wheel
    is unstable past the peak, its slip runs away).

    The slip thresholds scale with the friction the road has shown, μ_ref (the largest
    |μ̂| of the last second): a brush tire's slip at the peak is κ* ≈ 3·μ·Fz/C_κ
    (Pacejka 2012, *Tire and Vehicle Dynamics*, §3.2; ≈ 0.2·μ for the car's tire on the
    catalogue's surfaces: 0.012 on ice, 0.15 on wet asphalt), so κ_ref = ``slip_per_mu``·μ_ref
    stands for the peak slip on any road. Phases, one per control step:

    1. ``build`` — the driver's demand: the command rises at ``build_rate`` [1/s].
    2. ``reduce`` — triggered when the excess acceleration passes what a torque surplus of
       ``accel_share`` of the transmitted friction torque gives the wheel (R²·ΔT/J; at
       least ``accel_threshold``) for ``persist`` s with the slip above ``slip_share``·κ_ref
       (a torque step gives a short excess while the tire's deflection builds up, a
       wheel past the peak a lasting one), or when the
       slip passes ``deep_share``·κ_ref + ``deep_min`` (the backup threshold of a wheel
       spinning up slowly): the command drops at once to ``reduce_share`` of the friction
       torque the estimates report at that moment (the road's limit; remembered as the
       *spin level*), then falls at ``dump_rate`` spin levels per second (to
       ``dump_floor`` of the spin level, to zero while past the backup threshold) until
       the wheel no longer gains on the body and the slip is back below the first
       threshold.
    3. ``hold`` — the command is held until the slip is below ``slip_restore`` of its
       value at the trigger, or for at most ``hold_time``.
    4. ``restore`` — the command rises quickly (``rebuild_rate`` spin levels per second)
       to ``rebuild_share`` of the spin level, then in small steps: ``step_rate`` spin
       levels per second, doubling every ``step_doubling`` s while the wheel stays stable
       (the road may have got better), until the next trigger. A trigger within
       ``settle_time`` of the last keeps at least ``settle_share`` of the spin level (the
       wheel is still settling, its μ̂ below the road's) unless the wheel is past the
       backup threshold (the road has got worse).

    The rates are fractions of the spin level, so one tuning serves ice and wet asphalt
    (as the ABS cycle's rates are fractions of its lock pressure in :class:`RuleBased`).
    A production TCS also brakes the spinning wheel (brake intervention: it acts faster
    than a combustion engine's torque reduction and holds an open differential's spinning
    side); this env drives one wheel with one torque channel and a motor whose torque
    lags by 10 ms, so reducing the drive torque is the intervention here.
    Selectable as ``tcs``, and as ``rule_based`` on the traction task.
    """

    name = "tcs"
    tasks = ("traction",)

    def __init__(self, env: Any, *, build_rate: float = 10.0,
                 accel_threshold: float = 0.1 * GRAVITY, accel_share: float = 0.08,
                 slip_per_mu: float = 0.2, slip_share: float = 1.0, deep_share: float = 2.0,
                 deep_min: float = 0.15, reduce_share: float = 0.85, dump_rate: float = 2.0,
                 dump_floor: float = 0.5, slip_restore: float = 0.5, hold_time: float = 0.1,
                 rebuild_share: float = 0.95, rebuild_rate: float = 4.0, step_rate: float = 0.3,
                 step_doubling: float = 0.15, settle_time: float = 0.3,
                 settle_share: float = 0.95, memory: float = 1.0, persist: float = 0.02):
        super().__init__(env)
        self.build_rate = build_rate
        self.a_plus = accel_threshold
        self.accel_share = accel_share
        self.slip_per_mu = slip_per_mu
        self.slip_share = slip_share
        self.deep_share = deep_share
        self.deep_min = deep_min
        self.reduce_share = reduce_share
        self.dump_rate = dump_rate
        self.dump_floor = dump_floor
        self.slip_restore = slip_restore
        self.hold_time = hold_time
        self.rebuild_share = rebuild_share
        self.rebuild_rate = rebuild_rate
        self.step_rate = step_rate
        self.step_doubling = step_doubling
        self.settle_time = settle_time
        self.settle_share = settle_share
        self._decay = math.exp(-self.dt / memory)
        self.persist = persist - 1e-9
        v = self.env.vehicle
        self._torque_scale = v.rolling_radius * v.normal_load / v.motor.max_torque
        self._accel_scale = v.normal_load / v.mass
        # excess wheel acceleration R·ω̇ − â per unit command level of surplus torque
        self._surplus_accel = v.rolling_radius * v.motor.max_torque / v.wheel.inertia
        self._est = "slip_est" in self.fields
        self.reset()

    def reset(self) -> None:
        super().reset()
        self.phase = "build"
        self.spin_level: float | None = None
        self.trigger_slip = 0.0
        self.phase_time = 0.0
        self.since_trigger = math.inf
        self.mu_ref = 0.0
        self.excess_time = 0.0

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> Any:
        est = self._est
        slip = self.field(obs, "slip_est" if est else "slip")
        mu = abs(self.field(obs, "mu_est" if est else "mu"))
        load = self.field(obs, "load_est" if est else "load")
        wheel_acc = WHEEL_ACCEL_SCALE * self.field(obs, "wheel_accel" if est
                                                   else "wheel_accel_true")
        self.mu_ref = max(mu, self.mu_ref * self._decay)
        k_ref = self.slip_per_mu * self.mu_ref
        excess = wheel_acc - mu * load * self._accel_scale
        friction_level = mu * load * self._torque_scale
        a_plus = max(self.a_plus, self.accel_share * friction_level * self._surplus_accel)
        first = slip > self.slip_share * k_ref
        deep = slip > self.deep_share * k_ref + self.deep_min
        # the excess must last: a torque step gives a short one while the tire's
        # deflection builds up (its relaxation), a wheel past the peak a lasting one
        self.excess_time = self.excess_time + self.dt if excess > a_plus and first else 0.0
        ph, level = self.phase, self.level
        if (self.excess_time >= self.persist or deep) and ph in ("build", "restore"):
            ph = "reduce"
            # the road's limit is the friction torque at the trigger; a second trigger
            # soon after the last (the wheel still settling) does not lower it by much
            # (a deep spin is no settling: the road has got worse, e.g. a μ-jump down)
            recent = self.spin_level is not None and self.since_trigger < self.settle_time \
                and not deep
            floor = self.settle_share * self.spin_level if recent and self.spin_level else 0.0
            self.spin_level = max(friction_level, floor, 0.01)
            self.since_trigger = 0.0
            self.trigger_slip = slip
            level = min(level, self.reduce_share * self.spin_level)
            self.phase_time = 0.0
        elif ph == "reduce" and excess <= 0.0 and not first:
            ph = "hold"
            self.phase_time = 0.0
        elif ph == "hold" and (slip < self.slip_restore * self.trigger_slip
                               or self.phase_time >= self.hold_time):
            ph = "restore"
            self.phase_time = 0.0
        self.phase = ph
        spin = self.spin_level or 0.0
        if ph == "build":
            level += self.build_rate * self.dt
        elif ph == "reduce":
            # a wheel deep in spin has spin energy to lose: the torque goes down to zero
            floor = 0.0 if deep else self.dump_floor * spin
            level = max(level - self.dump_rate * spin * self.dt, floor)
        elif ph == "restore":
            if level < self.rebuild_share * spin:  # quickly back near the limit
                level = min(level + self.rebuild_rate * spin * self.dt,
                            self.rebuild_share * spin)
                self.phase_time = 0.0
            else:  # then in small steps, doubling while the wheel stays stable
                level += self.step_rate * spin * 2.0 ** (
                    self.phase_time / self.step_doubling) * self.dt
        self.phase_time += self.dt
        self.since_trigger += self.dt
        return self.encode(level)


class PIDSlip(Controller):
    """PI(D) on the estimated slip to a fixed target, with anti-windup.

    u = u_ff + Kp·e + Ki·∫e + Kd·ė, e = κ̂ − κ* for braking (more brake makes κ more
    negative) and e = κ* − κ̂ for traction; the integrator stops while the output is
    saturated (conditional integration).
    """

    name = "pid_slip"
    tasks = ("abs", "traction")

    def __init__(self, env: Any, *, target: float | None = None, kp: float = 4.0,
                 ki: float = 40.0, kd: float = 0.0):
        super().__init__(env)
        self.target = target if target is not None else (-0.10 if self.task == "abs"
                                                         else 0.08)
        self.kp, self.ki, self.kd = kp, ki, kd
        self.reset()

    def reset(self) -> None:
        super().reset()
        self.integral = 0.0
        self.prev_e: float | None = None

    def slip(self, obs: np.ndarray) -> float:
        return self.field(obs, "slip_est" if "slip_est" in self.fields else "slip")

    def feedforward(self, obs: np.ndarray) -> float:
        """Command that balances the wheel against the current friction force,
        R·|μ̂|·F̂z/τ_max: the PI term then only sets the wheel's deceleration."""
        if "mu_est" in self.fields:
            mu, load = self.field(obs, "mu_est"), self.field(obs, "load_est")
        else:
            mu, load = self.field(obs, "mu"), self.field(obs, "load")
        v = self.env.vehicle
        tau_max = v.brake.max_torque if self.task == "abs" else v.motor.max_torque
        return v.rolling_radius * abs(mu) * load * v.normal_load / tau_max

    def control(self, slip: float, target: float, ff: float = 0.0, speed: float = 1e9
                ) -> float:
        """PI(D) output in [0, 1]; gains scheduled with speed, since the slip responds to
        the torque like 1/v (the same Δω is a larger slip at low speed)."""
        g = min(1.0, max(speed / GAIN_SPEED, 0.1))
        e = (slip - target) if self.task == "abs" else (target - slip)
        de = 0.0 if self.prev_e is None else (e - self.prev_e) / self.dt
        self.prev_e = e
        u = ff + g * (self.kp * e + self.kd * de) + self.ki * self.integral
        if 0.0 < u < 1.0 or (u >= 1.0 and e < 0) or (u <= 0.0 and e > 0):
            self.integral += g * e * self.dt
        return min(max(ff + g * (self.kp * e + self.kd * de) + self.ki * self.integral, 0.0),
                   1.0)

    def speed(self, obs: np.ndarray) -> float:
        """Estimated (or true) forward speed [m/s]."""
        return SPEED_SCALE * self.field(obs, "speed_est" if "speed_est" in self.fields
                                        else "speed")

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> Any:
        return self.encode(self.control(self.slip(obs), self.target, self.feedforward(obs),
                                        self.speed(obs)))


class AdaptiveSlip(PIDSlip):
    """Tracks the slip of the estimated μ peak: a PI slip loop whose target is moved by
    extremum seeking on (κ̂, |μ̂|).

    The target is dithered by ±``dither`` around its centre; the correlation of the
    measured |μ̂| with the dither estimates d|μ|/dκ and moves the centre up the slope
    (Ariyur & Krstić 2003, ch. 1), bounded to [κ_min, κ_max].

    The friction the road shows bounds how deep the target goes: a brush tire's peak slip
    lies at or below the slip where its whole patch slides, 3·μ_s·Fz/C_κ (Pacejka 2012,
    *Tire and Vehicle Dynamics*, §3.2), so it grows with the friction level; on the
    catalogue's surfaces the car's tire peaks at |κ*| = 0.13–0.18·μ_peak (``tire-env
    curves``). After ``prior_after`` s (the brake's first build), the target is no deeper
    than ``slip_per_mu``·μ_ref (and no shallower than the inner bound), μ_ref the largest
    |μ̂| seen since, fading with the time constant ``memory`` s: on snow
    and ice, whose peaks sit at |κ| ≈ 0.03 and 0.01 and whose curves past it are too
    flat for the extremum seeking to find within a stop, the target starts near the
    peak; on dry asphalt the bound stays above it.
    """

    name = "adaptive_slip"
    tasks = ("abs", "traction")

    def __init__(self, env: Any, *, start: float | None = None, dither: float = 0.01,
                 period: float = 0.2, gain: float = 0.6, bounds: tuple[float, float] | None = None,
                 kp: float = 4.0, ki: float = 40.0, slip_per_mu: float = 0.2,
                 memory: float = 1.0, prior_after: float = 0.3):
        super().__init__(env, target=start, kp=kp, ki=ki)
        self.dither = dither
        self.period = period
        self.gain = gain
        self.slip_per_mu = slip_per_mu
        self.prior_after = prior_after
        self._decay = math.exp(-self.dt / memory)
        self.bounds = bounds or ((-0.25, -0.03) if self.task == "abs" else (0.02, 0.3))
        self.reset()

    def reset(self) -> None:
        super().reset()
        self.centre = self.target
        self.t = 0.0
        self.mu_avg: float | None = None
        self.mu_ref = 0.0

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> Any:
        mu = abs(self.field(obs, "mu_est" if "mu_est" in self.fields else "mu"))
        phase = math.sin(2.0 * math.pi * self.t / self.period)
        self.t += self.dt
        # high-pass |μ̂| with a running mean, demodulate with the dither
        self.mu_avg = mu if self.mu_avg is None else self.mu_avg + 0.1 * (mu - self.mu_avg)
        grad = (mu - self.mu_avg) * phase  # ∝ d|μ|/d|κ| · dither
        sign = -1.0 if self.task == "abs" else 1.0  # |κ| grows toward −1 when braking
        lo, hi = self.bounds
        self.centre = min(max(self.centre + sign * self.gain * grad * self.dt, lo), hi)
        if self.slip_per_mu > 0.0 and self.t > self.prior_after:
            # the brush tire's peak slip grows with the friction the road shows: no
            # deeper than slip_per_mu·μ_ref (μ_ref the largest recent |μ̂|)
            self.mu_ref = max(mu, self.mu_ref * self._decay)
            cap = max(self.slip_per_mu * self.mu_ref, min(abs(lo), abs(hi)))
            target = min(max(self.centre, -cap), cap) + sign * self.dither * phase
        else:
            target = self.centre + sign * self.dither * phase
        return self.encode(self.control(self.slip(obs), target, self.feedforward(obs),
                                        self.speed(obs)))


class Oracle(PIDSlip):
    """Knows the truth: tracks the true curve's peak slip with the true slip, plus a
    feed-forward of the torque that holds the wheel at the peak force.

    The reference for what a slip controller can reach; reads ``info["true"]``.
    """

    name = "oracle"
    tasks = ("abs", "traction")
    needs_true = True

    def __init__(self, env: Any, *, kp: float = 1.0, ki: float = 10.0,
                 ff_share: float | None = None, lead: bool = True):
        super().__init__(env, kp=kp, ki=ki)
        # the share of the peak-holding torque fed forward: 0.93 under braking, where the
        # brake's lag and rate limits make an overshoot past the peak a lock-up the slip
        # loop cannot take back within a step; all of it under drive, where the motor
        # answers within the step (measured, wet asphalt from rest, estimated
        # observations: 0.93 → efficiency 0.960, 1.0 → 0.974 — with less, the slip loop
        # spends the first second below the peak)
        self.ff_share = (0.93 if self.task == "abs" else 1.0) if ff_share is None \
            else float(ff_share)
        self.lead = lead

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> Any:
        t = info["true"]
        v = self.env.vehicle
        tau_max = v.brake.max_torque if self.task == "abs" else v.motor.max_torque
        # most of the torque that holds the wheel at the peak force, and the slip loop's
        # correction (negative too: a wheel deep in slip is released below it). Past the
        # peak the tire gives less than the peak force: the feed-forward holds what it
        # gives now, or a wheel that has gone past the peak (the start of a stop on dry
        # cobblestone, whose sliding μ is 2/3 of its peak) stays locked under a torque
        # above the sliding force's.
        mu = t["mu_peak"]
        if abs(t["slip"]) > abs(t["slip_peak"]):
            mu = min(mu, abs(t["mu"]))
        ff = self.ff_share * t["rolling_radius"] * mu * t["normal_load"] / tau_max
        u = self.control(t["slip"], t["slip_peak"], ff, speed=t["speed"])
        if self.lead and self.task == "abs":
            # knowing the actual brake torque, command past the target so that the
            # brake's first-order lag reaches it within one control step
            u = brake_lead(u, info["brake_torque"] / tau_max, self.dt, v.brake.time_constant)
        return self.encode(u)


CONTROLLERS: dict[str, Callable[..., Controller]] = {
    c.name: c for c in (FullBrake, RuleBased, TCS, PIDSlip, AdaptiveSlip, Oracle)
}


def make_controller(name: str, env: Any, **kwargs: Any) -> Controller:
    """A registered controller by name, bound to ``env``; ``rule_based`` is the ABS cycle
    on the ABS task and the :class:`TCS` on the traction task."""
    if name not in CONTROLLERS:
        raise ValueError(f"controller {name!r} is not valid; choose one of {sorted(CONTROLLERS)}")
    if name == "rule_based" and env.unwrapped.task == "traction":
        name = "tcs"
    return CONTROLLERS[name](env, **kwargs)


