"""tire_env/ABS-v0: brake one wheel from speed to standstill on estimator output."""

from __future__ import annotations

from typing import Any

import numpy as np

from tire_env._validation import check_real
from tire_env.core import tasks as _tasks
from tire_env.core.tasks import LOCK_MIN_SPEED, LOCK_SLIP
from tire_env.envs.base import WheelEnv
from tire_env.metrics import decel_limit, ideal_stop

__all__ = ["LOCK_MIN_SPEED", "LOCK_SLIP", "ABSEnv", "stop_time_limit"]


STOP_TIME_FACTOR = 4.0
STOP_TIME_MARGIN = 5.0
"""A stop is truncated at ``STOP_TIME_FACTOR·d*/v₀ + STOP_TIME_MARGIN`` [s]: twice the
duration of a stop at constant deceleration over the ideal distance d* (2·d*/v₀, i.e. an
efficiency of 0.5 at constant deceleration), plus a margin for the brake's ramp-up."""


def stop_time_limit(ideal_distance: float | np.ndarray, initial_speed: float | np.ndarray
                    ) -> float | np.ndarray:
    """The time limit [s] of a stop from ``initial_speed`` [m/s] whose bound is
    ``ideal_distance`` [m] (:data:`STOP_TIME_FACTOR`)."""
    return STOP_TIME_FACTOR * ideal_distance / np.maximum(initial_speed, 1e-3) \
        + STOP_TIME_MARGIN


class ABSEnv(WheelEnv):
    """Anti-lock braking of one wheel, observed through an intelligent tire's estimators.

    ## Description
    One corner of a vehicle (default: a quarter of a 1500 kg car) brakes from an initial
    speed to standstill on a road made of surfaces placed by distance. A brush tire gives
    the longitudinal force; a brake actuator (by default a hydraulic ABS modulator: lag
    and build/dump rate limits) applies the torque the agent commands. What the agent sees by default is what a real car would know: the
    Kalman filter's speed and friction-force estimates, the normal load from the
    contact-patch length (in-tire accelerometer) through the load network, hence μ̂ and
    slip κ̂ (Khaleghian, Ghasemalizadeh & Taheri 2016). The env does no physics itself.

    ## Action Space
    ``action_type="continuous"`` (default): ``Box(-1, 1, (1,), float32)``, mapped linearly
    to the brake torque command ``(a + 1)/2 · τ_max`` (−1: released, +1: full). Values
    outside [−1, 1] are clipped; NaN or infinite actions raise ``ValueError``.
    With ``action_scale="log"`` the command is ``0.01^((1 − a)/2) · τ_max`` instead (equal
    steps of a are equal torque ratios; the shipped PPO policy acts on this scale, see
    :func:`tire_env.envs.options.log_scale`); ``last_action`` in the observation is then
    the equivalent linear action.
    ``action_type="discrete"``: ``Discrete(3)`` like an ABS valve — 0 dump (command falls
    at ``dump_rate`` of full scale per second), 1 hold (the brake torque stays where it
    is), 2 build (rises at ``build_rate``); both rates default to the brake's own.

    ## Observation Space
    ``Box(float32)`` with finite bounds (values are clipped into them, also after the
    episode ends). ``observation="estimated"`` (default):

    | # | name | unit and scale |
    |---|------|----------------|
    | 0 | speed_est | v̂ / 40 m/s, Kalman filter, bounds [−0.5, 2] |
    | 1 | slip_est | κ̂ = (R·ω − v̂)/max(v̂, 0.5 m/s), [−1.5, 1.5] |
    | 2 | mu_est | μ̂ = F̂x/F̂z, [−2, 2] |
    | 3 | load_est | F̂z / nominal static load, [0, 3] |
    | 4 | wheel_speed | R·ω_encoder / 40 m/s, [−0.5, 2] |
    | 5 | wheel_accel | R·ω̇_encoder / (10 g), [−5, 5] |
    | 6 | torque | measured wheel torque / τ_max, [−2, 2] |
    | 7 | last_action | previous action, [−1, 1] |
    | 8 | valid | 1 when every estimate is valid, [0, 1] |

    ``observation="true"``: privileged states — v/40, κ, μ, Fz/Fz_nom, R_e·ω/40,
    R_e·ω̇/(10 g), brake torque/τ_max, last action, peak |μ| of the surface under the
    wheel at this speed, and the slip at that peak. ``"both"``: the two concatenated.

    ## Rewards
    Per control step of length Δt, with d* and T* the distance and time of the ideal
    stop (the body decelerating at what this world can physically do all the way:
    μ_peak(v, x)·Fz/m for the single wheel, both axles with their brake distribution for
    the multibody half car; :func:`tire_env.metrics.ideal_stop`, docs/physics.md):

        r = (a / a_max)·Δt/T*  −  Δx/d*  −  lock_penalty·[κ < −0.9]·Δt/T*

    where a is the deceleration achieved in the step and a_max what the road could give
    at that speed and place. On a uniform road the first term sums to 1 over any stop
    (less T*(v_end)/T*, the ideal time from the speed v_end ≤ ``stop_speed`` the episode
    ends at: below v_stop/v₀), so the return is ``1 − d/d* − lock penalty``, the lock
    penalty being ``lock_penalty``·(time locked above ``stop_speed``)/T*: the shortest
    stop has the best return (tests/test_references.py holds it to 5e-4).
    Pass ``reward_fn(info) -> float`` to use your own.

    ## Starting State
    Free rolling (R_e·ω = v) at ``initial_speed`` (a value, or a ``(low, high)`` range
    drawn uniformly at reset), brake released. ``randomize=True`` also draws the surface
    (uniform over dry/wet asphalt, dry concrete, wet cobblestone, snow, ice) and the
    normal load (×U(0.85, 1.15); a payload, mass and load together, unless
    ``load_model="downforce"``). ``reset(options={"surface"|"road", "initial_speed",
    "normal_load"})`` overrides the scenario for one episode.

    ## Episode End
    Terminated when the vehicle speed falls to ``stop_speed`` (default 0.1 m/s) — in the
    multibody world at the physics step where it does (the half car would otherwise rock
    back on its tires within the rest of the control step); then
    ``info["episode_metrics"]`` holds the stopping distance, the ideal distance d*,
    efficiency d*/d, adhesion utilisation ε (mean deceleration over the mean of what the
    road could give between 0.8 v₀ and 0.2 v₀, ECE R13-H style), lock time above 5 m/s,
    slip RMSE to the peak slip and the estimators' errors; ``finished`` is 1. The env
    truncates a stop itself at ``4·d*/v₀ + 5 s`` (:func:`stop_time_limit`: twice a stop at
    constant deceleration over d*; no fixed registered limit, so a real stop from 250 km/h
    on ice is not cut); the metrics of a truncated stop have ``finished`` 0 and −1 (not
    computed) for the stopping distance, time and efficiency.

    ## Arguments
    ``gym.make("tire_env/ABS-v0", **kwargs)``; every keyword has a default:

    | keyword | default | meaning |
    |---|---|---|
    | vehicle | "passenger_car" | preset name (passenger_car, trailer, robot) or VehicleParams |
    | surface / road | "dry_asphalt" | a surface name or Surface, or a Road (μ-jumps, patches) |
    | initial_speed | 27.78 (100 km/h) | [m/s], a value or a (low, high) range, within [1, 70] |
    | observation | "estimated" | "estimated", "true" or "both" |
    | action_type | "continuous" | "continuous" or "discrete" |
    | action_scale | "linear" | "linear" or "log" (continuous only; see Action Space) |
    | noise | 1.0 | sensor noise scale (0: noiseless sensors) |
    | randomize | False | domain randomisation of surface, load and speed at reset |
    | sensor_rate_hz | 1000 | sensor sample rate, a whole multiple of the control rate |
    | control_rate_hz | 100 | agent steps per second |
    | physics_rate_hz | 1000 | physics steps per second, a whole multiple of the control rate |
    | world | "quasi_static" | "quasi_static" or "multibody" (pymunk half car) |
    | road_profile | None | a RoadProfile (grade, bumps, ISO 8608 roughness); multibody only |
    | load_transfer | False | quasi-static front-wheel load transfer |
    | gnss | False | GNSS speed (10 Hz, 0.1 s latency) as a third Kalman measurement |
    | faults | None | sensor faults to inject (see tire_env.envs.faults) |
    | reward_fn | None | callable(info) -> float replacing the default reward |
    | lock_penalty | 0.1 | weight of the lock-up term of the default reward |
    | build_rate / dump_rate | brake's | discrete valve rates [full scale per s] (car: 10 / 25) |
    | brake | None | "hydraulic" or "brake_by_wire" (None: the vehicle's own; the car's is hydraulic) |
    | load_model | "payload" | what a drawn or set load is: "payload" (mass too) or "downforce" |
    | stop_speed | 0.1 | speed that ends the episode [m/s] |
    | render_mode | None | "human" or "rgb_array" |

    ## Version History
    * v0: initial release.
    """

    task = "abs"
    default_surface = "dry_asphalt"
    default_speed = 100 / 3.6
    speed_limits = (1.0, 70.0)

    def _configure_task(self, *, lock_penalty: float = 0.1, build_rate: float | None = None,
                        dump_rate: float | None = None, stop_speed: float = 0.1) -> None:
        self.lock_penalty = check_real("lock_penalty", lock_penalty, 0.0, 1e3)
        # the valves move the command as fast as the modulator builds and dumps
        br = self.vehicle.brake
        self.build_rate = br.rate_limit / br.max_torque if build_rate is None else \
            check_real("build_rate", build_rate, 0.0, 1e3, low_open=True)
        self.dump_rate = br.dump_rate / br.max_torque if dump_rate is None else \
            check_real("dump_rate", dump_rate, 0.0, 1e3, low_open=True)
        self.stop_speed = check_real("stop_speed", stop_speed, 0.0, 1.0, low_open=True)
        # The multibody half car keeps moving after its hubs stop: it rocks back on the
        # tires' longitudinal compliance (the stored carcass deflection springs back) and
        # on its suspension. The stop ends the episode at the physics step where it happens.
        if self.world_kind == "multibody":
            self._stop_within_step = self.stop_speed

    def _commands(self, level: float) -> tuple[float, float]:
        return level * self.vehicle.brake.max_torque, 0.0

    def _hold_level(self) -> float:
        """Hold closes both valves: the brake torque stays where it is."""
        return float(self.world.state.brake) / self.vehicle.brake.max_torque

    def _task_reset(self) -> None:
        sc = self.scenario
        # what this world can physically do (tire_env.metrics): the half car through both
        # axles with its brake distribution, or the single wheel with its mass and load
        if self.world_kind == "multibody":
            self._limits = {"half_car": self.world.ideal_model}
        else:
            self._limits = {"mass": sc.mass or None, "load_transfer": self.load_transfer}
        self.ideal_distance, self.ideal_time = ideal_stop(sc.initial_speed, sc.road,
                                                          self.vehicle, sc.normal_load,
                                                          **self._limits)
        # d* is the bound of a smooth road (the half car's includes its grade); bumps and
        # roughness change what the tire can transmit, so there the efficiency d*/d is
        # undefined
        prof = self.road_profile
        self._ideal_applies = prof is None or prof.is_flat
        self._time_limit = stop_time_limit(self.ideal_distance, sc.initial_speed)
        self._acc = _tasks.abs_accumulator(1)  # the episode's sums (core.tasks)

    def _task_step(self, prev: dict[str, float]) -> tuple[float, bool]:
        s, o = self.world.state, self.world.outputs
        dt = self.control_dt
        v0, v = prev["speed"], float(s.v)
        fz = self.scenario.normal_load
        road = self.world.road
        if self.world_kind == "multibody":
            x = prev["distance"]
            a_max = decel_limit(road.surface_at(x), self.vehicle, v0, fz,
                                rear=road.surface_at(max(x - self.vehicle.wheelbase, 0.0)),
                                **self._limits)
        else:
            a_max = decel_limit(road.surface_at(prev["distance"]), self.vehicle, v0, fz,
                                **self._limits)
        # (the peak slip only where the kernel reads it: above 2 m/s)
        k_pk = self._peak()[1] if v > 2.0 else 0.0
        est = self._est
        valid = bool(est.get("valid_speed", False))
        reward = _tasks.abs_row(
            self._acc[0], v0, v, prev["distance"], float(s.x), float(o.slip), a_max, k_pk,
            self.time, dt, self.scenario.initial_speed, self.ideal_time,
            self.ideal_distance, self.lock_penalty, self.stop_speed, valid,
            float(est["speed"]) if valid else 0.0, float(est["mu"]) if valid else 0.0,
            float(est["normal_load"]) if valid else 0.0, float(o.mu), float(o.fz))
        return reward, v <= self.stop_speed

    def _episode_metrics(self) -> dict[str, float]:
        s = self.world.state
        m = _tasks.abs_metrics(
            self._acc, np.array([float(s.x)]), np.array([float(s.v) <= self.stop_speed]),
            np.array([self.time]), np.array([self.ideal_distance]),
            np.array([self.ideal_time]), np.array([self.scenario.initial_speed]),
            self._ideal_applies)
        return {k: (float(v[0]) if np.isfinite(v[0]) else -1.0) for k, v in m.items()}

    def metrics_doc(self) -> dict[str, Any]:
        """Units of :attr:`info["episode_metrics"]` (−1 marks a figure that could not be
        computed, e.g. the estimator errors with observation="true")."""
        return {"stopping_distance": "m", "ideal_distance": "m", "efficiency": "-",
                "adhesion_utilization": "-", "lock_time": "s", "slip_rmse": "-",
                "speed_rmse": "m/s", "mu_rmse": "-", "load_error_pct": "%"}
