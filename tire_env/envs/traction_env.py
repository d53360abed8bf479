"""tire_env/Traction-v0: launch one driven wheel from rest on a low-μ road."""

from __future__ import annotations

import numpy as np

from tire_env._validation import check_real
from tire_env.core import tasks as _tasks
from tire_env.core.tasks import BEYOND_PEAK_MIN, BEYOND_PEAK_SHARE, SPIN_SLIP
from tire_env.envs.base import WheelEnv
from tire_env.metrics import LaunchBody, ideal_launch, launch_limit, peak_at

LAUNCH_TIME_LIMIT = 60.0
"""A launch not at the target speed after this long is truncated [s] (what the 6000
registered steps were at the default 100 Hz; now at any control rate)."""
__all__ = ["BEYOND_PEAK_MIN", "BEYOND_PEAK_SHARE", "LAUNCH_TIME_LIMIT", "SPIN_SLIP",
           "TractionEnv", "check_launch_speed"]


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
    With T* the ideal launch time and a_max(v, x) its acceleration — the best steady
    operating point of the road's μ–slip curve and the motor's torque and power curve at
    the wheel speed that slip needs, with the wheel's spin inertia and rolling
    resistance, all the way (:func:`tire_env.metrics.launch_limit_table`,
    :func:`tire_env.metrics.ideal_launch`; in the
    multibody world for the half car on its grade, :class:`~tire_env.metrics.LaunchBody`):

        r = (a / a_max)·Δt/T*  −  Δt/T*  −  spin_penalty·[κ > 0.5]·Δt/T*

    so the return is about ``1 − T/T*``: the quickest launch has the best return.

    ## Starting State
    ``initial_speed`` (default 0 m/s, value or range), wheel rolling freely, no torque.

    ## Episode End
    Terminated when the speed reaches ``target_speed`` (default 15 m/s); then
    ``info["episode_metrics"]`` holds the launch time, the ideal time T* and distance,
    efficiency T*/T, the spin time (κ > 0.5), the slip RMSE to the peak slip and what
    spinning costs: the time and distance beyond the peak slip
    (κ > κ*(v) + max(κ*/2, 0.05), :func:`tire_env.core.tasks.beyond_peak`), the
    longest run beyond it, and the energy dissipated in the contact ∫|Fx·(R_e·ω − v)| dt
    (sampled at the control rate; on a real car lost lateral grip and tread wear).
    Truncated by the env itself after :data:`LAUNCH_TIME_LIMIT` (60 s), with
    ``info["episode_metrics"]`` of the unfinished launch (no efficiency).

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
        # the multibody half car: its mass, the rear wheel, the grade (LaunchBody)
        self._launch_body = LaunchBody.for_world(self.world, sc.normal_load) \
            if self.world_kind == "multibody" else None
        # the corner's mass: a payload carried changes it (the scenario's, where it has one)
        self._launch_mass = getattr(sc, "mass", 0.0) or None
        t_star, d_star = ideal_launch(sc.initial_speed, self.target_speed, sc.road,
                                      self.vehicle, sc.normal_load, self._launch_body,
                                      self._launch_mass)
        self.ideal_time = max(t_star, self.control_dt)
        self.ideal_distance = d_star
        self._time_limit = LAUNCH_TIME_LIMIT
        self._acc = np.zeros((1, _tasks.TRACTION_FIELDS))  # the episode's sums (core.tasks)

    def _task_step(self, prev: dict[str, float]) -> tuple[float, bool]:
        s, o = self.world.state, self.world.outputs
        dt = self.control_dt
        v0, v = prev["speed"], float(s.v)
        fz = self.scenario.normal_load
        surf = self.world.road.surface_at(prev["distance"])
        _, k_pk = peak_at(surf, self.vehicle, v0, fz, braking=False)
        a_max = launch_limit(surf, self.vehicle, v0, fz, self._launch_body, self._launch_mass)
        reward = _tasks.traction_row(
            self._acc[0], v0, v, prev["distance"], float(s.x), float(o.slip), a_max, k_pk,
            dt, self.ideal_time, self.spin_penalty, float(o.fx),
            float(o.rolling_radius) * float(s.omega))
        return reward, v >= self.target_speed

    def _episode_metrics(self) -> dict[str, float]:
        spin = {k: float(v[0]) for k, v in _tasks.traction_metrics(self._acc).items()}
        return {"launch_time": self.time, "ideal_time": self.ideal_time,
                "ideal_distance": self.ideal_distance,
                "efficiency": self.ideal_time / self.time if self.time > 0 else 0.0,
                **spin, "distance": float(self.world.state.x),
                "initial_speed": self.scenario.initial_speed}

    def metrics_doc(self) -> dict[str, str]:
        """Units of :attr:`info["episode_metrics"]`."""
        return {"launch_time": "s", "ideal_time": "s", "ideal_distance": "m",
                "efficiency": "-", "spin_time": "s", "slip_rmse": "-",
                "beyond_peak_time": "s", "beyond_peak_distance": "m",
                "max_beyond_peak_duration": "s", "contact_energy": "J", "distance": "m",
                "initial_speed": "m/s"}
