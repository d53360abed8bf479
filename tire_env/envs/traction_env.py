"""tire_env/Traction-v0: launch one driven wheel from rest on a low-μ road."""

from __future__ import annotations

import math

from tire_env._validation import check_real
from tire_env.envs.base import WheelEnv
from tire_env.metrics import ideal_launch_time, peak_at

SPIN_SLIP = 0.5
"""A driven wheel with slip above this is counted as spinning."""


def check_launch_speed(initial_speed: float, target_speed: float) -> None:
    """A launch starts below its target speed (else it would end at once, efficiency 1)."""
    if initial_speed >= target_speed:
        raise ValueError(f"initial_speed={initial_speed!r} m/s must be below "
                         f"target_speed={target_speed!r} m/s (the launch would end at once)")


class TractionEnv(WheelEnv):
    """Traction control of one driven wheel, observed through the intelligent tire.

    ## Description
    One driven corner (default: a quarter of a 1500 kg car) launches from rest on a low-μ
    road (default snow) and accelerates to ``target_speed``. The agent commands the drive
    torque; too much spins the wheel past the peak of the μ–slip curve. Observations are
    the estimators' output by default, as in ``tire_env/ABS-v0``.

    ## Action Space
    ``"continuous"``: ``Box(-1, 1, (1,), float32)`` → drive torque ``(a + 1)/2 · τ_max``
    of the motor (also limited by its power); out-of-range values are clipped, NaN or
    infinite ones raise ``ValueError``. ``"discrete"``: ``Discrete(3)`` — 0 reduce,
    1 hold, 2 increase the torque command at ``dump_rate`` / ``build_rate``.

    ## Observation Space
    As ``tire_env/ABS-v0`` (the table there), with ``torque`` the measured wheel torque
    over the *brake's* τ_max and, in the true observation, the drive torque over the
    motor's τ_max in place of the brake torque, and the driving-side peak.

    ## Rewards
    With T* the ideal launch time (the body accelerating at (μ_peak,drive(v) − f_r)·Fz/m
    all the way, :func:`tire_env.metrics.ideal_launch_time`) and a_max that acceleration:

        r = (a / a_max)·Δt/T*  −  Δt/T*  −  spin_penalty·[κ > 0.5]·Δt/T*

    so the return is about ``1 − T/T*``: the quickest launch has the best return.

    ## Starting State
    ``initial_speed`` (default 0 m/s, value or range), wheel rolling freely, no torque.

    ## Episode End
    Terminated when the speed reaches ``target_speed`` (default 15 m/s); then
    ``info["episode_metrics"]`` holds the launch time, the ideal time, efficiency T*/T,
    spin time and slip RMSE to the peak slip. Truncated by ``max_episode_steps``
    (6000 steps: 60 s at the default control rate).

    ## Arguments
    As ``tire_env/ABS-v0`` (defaults: surface "snow", initial_speed 0), plus
    ``target_speed`` [m/s] and ``spin_penalty`` (default 1.0) instead of ``lock_penalty``
    and ``stop_speed``.

    ## Version History
    * v0: initial release.
    """

    task = "traction"
    default_surface = "snow"
    default_speed = 0.0
    speed_limits = (0.0, 40.0)

    def _configure_task(self, *, target_speed: float = 15.0, spin_penalty: float = 1.0,
                        build_rate: float = 1 / 0.3, dump_rate: float = 1 / 0.1) -> None:
        self.target_speed = check_real("target_speed", target_speed, 1.0, 60.0)
        self.spin_penalty = check_real("spin_penalty", spin_penalty, 0.0, 1e3)
        self.build_rate = check_real("build_rate", build_rate, 0.0, 1e3, low_open=True)
        self.dump_rate = check_real("dump_rate", dump_rate, 0.0, 1e3, low_open=True)
        if self.speed_range[1] >= self.target_speed:
            raise ValueError(f"initial_speed {self.speed_range} must stay below "
                             f"target_speed={self.target_speed!r}")

    def _commands(self, level: float) -> tuple[float, float]:
        return 0.0, level * self.vehicle.motor.max_torque

    def _task_reset(self) -> None:
        sc = self.scenario
        check_launch_speed(sc.initial_speed, self.target_speed)
        surf = sc.road.surface_at(0.0)
        self.ideal_time = max(ideal_launch_time(sc.initial_speed, self.target_speed, surf,
                                                self.vehicle, sc.normal_load), self.control_dt)
        self._acc = {"spin_time": 0.0, "slip_sq": 0.0, "slip_n": 0}

    def _task_step(self, prev: dict[str, float]) -> tuple[float, bool]:
        s, o = self.world.state, self.world.outputs
        dt = self.control_dt
        v0, v = prev["speed"], float(s.v)
        fz = self.scenario.normal_load
        surf = self.world.road.surface_at(prev["distance"])
        mu_pk, k_pk = peak_at(surf, self.vehicle, v0, fz, braking=False)
        a_max = max((mu_pk - self.vehicle.tire.rolling_resistance) * fz / self.vehicle.mass,
                    1e-3)
        spinning = float(o.slip) > SPIN_SLIP
        reward = ((v - v0) / dt / a_max - 1.0 - self.spin_penalty * spinning) \
            * dt / self.ideal_time
        self._acc["spin_time"] += dt * spinning
        self._acc["slip_sq"] += (float(o.slip) - k_pk) ** 2
        self._acc["slip_n"] += 1
        return reward, v >= self.target_speed

    def _episode_metrics(self) -> dict[str, float]:
        acc = self._acc
        return {"launch_time": self.time, "ideal_time": self.ideal_time,
                "efficiency": self.ideal_time / self.time if self.time > 0 else 0.0,
                "spin_time": acc["spin_time"],
                "slip_rmse": math.sqrt(acc["slip_sq"] / max(acc["slip_n"], 1)),
                "distance": float(self.world.state.x),
                "initial_speed": self.scenario.initial_speed}
