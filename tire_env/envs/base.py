"""Shared machinery of the single-wheel envs: world, sensors, estimators, observation.

The env is thin: it wires a world (quasi-static or multibody), the sensors, the
estimator pipeline and a reward, and does no physics of its own. Subclasses
(:class:`~tire_env.envs.abs_env.ABSEnv`, :class:`~tire_env.envs.traction_env.TractionEnv`)
say what the action drives, what the reward is and when the episode ends.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from tire_env._validation import check_real
from tire_env.envs import options as opt
from tire_env.envs.faults import resolve_faults
from tire_env.envs.sensing import Sensing
from tire_env.metrics import peak_at
from tire_env.params import GRAVITY
from tire_env.physics.world import QuasiStaticWorld
from tire_env.surfaces import Road

SPEED_SCALE = 40.0
"""Speeds in the observation are divided by this [m/s]."""
WHEEL_ACCEL_SCALE = 10.0 * GRAVITY
"""Wheel circumferential accelerations R·ω̇ are divided by this [m/s^2]."""

# (name, low, high, unit and scale) of each observation component, in order.
ESTIMATED_FIELDS = (
    ("speed_est", -0.5, 2.0, "v̂ / 40 m/s (Kalman filter)"),
    ("slip_est", -1.5, 1.5, "κ̂ = (R·ω − v̂)/max(v̂, 0.5) (eq. 14)"),
    ("mu_est", -2.0, 2.0, "μ̂ = F̂x/F̂z (eq. 13)"),
    ("load_est", 0.0, 3.0, "F̂z / nominal Fz (load network)"),
    ("wheel_speed", -0.5, 2.0, "R·ω / 40 m/s (encoder)"),
    ("wheel_accel", -5.0, 5.0, "R·ω̇ / (10 g) (encoder)"),
    ("torque", -2.0, 2.0, "measured wheel torque / τ_max"),
    ("last_action", -1.0, 1.0, "previous action (continuous) or command level"),
    ("valid", 0.0, 1.0, "1 when every estimate is valid, else 0"),
)
TRUE_FIELDS = (
    ("speed", 0.0, 2.0, "v / 40 m/s"),
    ("slip", -1.5, 1.5, "κ"),
    ("mu", -2.0, 2.0, "μ = Fx/Fz"),
    ("load", 0.0, 3.0, "Fz / nominal Fz"),
    ("wheel_speed_true", -0.5, 2.0, "R_e·ω / 40 m/s"),
    ("wheel_accel_true", -5.0, 5.0, "R_e·ω̇ / (10 g)"),
    ("brake", 0.0, 1.0, "actual brake torque / τ_max (drive / τ_max for traction)"),
    ("last_action_true", -1.0, 1.0, "previous action"),
    ("mu_peak", 0.0, 2.0, "peak |μ| of the surface under the wheel at this speed"),
    ("slip_peak", -1.0, 1.0, "slip κ* at that peak"),
)

_FLOAT_ACTIONS = (np.dtype(np.float32), np.dtype(np.float64))

RewardFn = Callable[[dict[str, Any]], float]


class WheelEnv(gym.Env):
    """Base class; see the subclasses' docstrings for the full description."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 50}

    #: "abs" or "traction"; set by subclasses
    task = "abs"
    default_surface = "dry_asphalt"
    default_speed: Any = 100 / 3.6
    speed_limits = (0.0, 70.0)
    #: speed [m/s] at which the world stops being stepped within a control step (the
    #: episode ends there); None: every substep runs. Set by the task.
    _stop_within_step: float | None = None
    #: time [s] at which the task truncates the episode itself (set at reset); None: never
    _time_limit: float | None = None

    def __init__(self, *, vehicle: Any = "passenger_car", surface: Any = None, road: Any = None,
                 initial_speed: Any = None, observation: str = "estimated",
                 action_type: str = "continuous", action_scale: str = "linear",
                 noise: float = 1.0, randomize: bool = False,
                 sensor_rate_hz: float = 1000.0, control_rate_hz: float = 100.0,
                 physics_rate_hz: float = 1000.0, world: str = "quasi_static",
                 road_profile: Any = None, load_transfer: bool = False, gnss: bool = False,
                 load_network: Any = None, faults: Any = None,
                 reward_fn: RewardFn | None = None, render_mode: str | None = None,
                 brake: str | None = None, load_model: str = "payload",
                 sensor_realism: Any = "paper", **task_kwargs: Any):
        self.vehicle = opt.check_vehicle_kw(vehicle)
        if brake is not None:
            self.vehicle = self.vehicle.with_brake(brake)
        self.brake = brake
        self.load_model = opt.check_choice_kw("load_model", load_model, opt.LOAD_MODELS)
        self._road = opt.resolve_road(surface, road, self.default_surface)
        speed = self.default_speed if initial_speed is None else initial_speed
        self.speed_range = opt.check_speed_spec("initial_speed", speed, *self.speed_limits)
        self.observation_mode = opt.check_choice_kw("observation", observation,
                                                    opt.OBSERVATIONS)
        self.action_type = opt.check_choice_kw("action_type", action_type, opt.ACTION_TYPES)
        self.action_scale = opt.check_choice_kw("action_scale", action_scale,
                                                opt.ACTION_SCALES)
        if self.action_scale != "linear" and self.action_type != "continuous":
            raise ValueError(f"action_scale={self.action_scale!r} needs "
                             f"action_type='continuous'")
        self.noise = check_real("noise", noise, 0.0, 10.0)
        if not isinstance(randomize, bool):
            raise ValueError(f"randomize must be True or False, got {randomize!r}")
        self.randomize = randomize
        self.physics_rate_hz = opt.check_rate("physics_rate_hz", physics_rate_hz, 100.0, 1e5)
        self.control_rate_hz = opt.check_rate("control_rate_hz", control_rate_hz, 1.0, 1e4)
        self.sensor_rate_hz = opt.check_rate("sensor_rate_hz", sensor_rate_hz, 250.0, 2e4)
        self.substeps = opt.whole_ratio("physics_rate_hz", self.physics_rate_hz,
                                        "control_rate_hz", self.control_rate_hz)
        self.samples_per_step = opt.whole_ratio("sensor_rate_hz", self.sensor_rate_hz,
                                                "control_rate_hz", self.control_rate_hz)
        self.dt = 1.0 / self.physics_rate_hz
        self.control_dt = 1.0 / self.control_rate_hz
        self.world_kind = opt.check_choice_kw("world", world, opt.WORLDS)
        if self.world_kind == "multibody" and self.load_model != "payload":
            raise ValueError(f"load_model={self.load_model!r} needs world='quasi_static'; the "
                             "multibody half car's load is its mass (a payload)")
        if road_profile is not None:
            from tire_env.physics.road_profile import RoadProfile

            if not isinstance(road_profile, RoadProfile):
                raise ValueError(f"road_profile must be a tire_env.physics.road_profile."
                                 f"RoadProfile or None, got {type(road_profile).__name__}")
            if self.world_kind != "multibody":
                raise ValueError("road_profile (grade, bumps, roughness) needs "
                                 "world='multibody'; the quasi-static world is flat")
            radius = self.vehicle.tire.radius
            for i, bump in enumerate(road_profile.bumps):
                if abs(bump.height) > radius:
                    raise ValueError(f"road_profile.bumps[{i}].height={bump.height!r} m is "
                                     f"more than the wheel radius {radius:g} m; the tire "
                                     f"model cannot roll over it (limit ±{radius:g} m)")
        self.road_profile = road_profile
        if not isinstance(load_transfer, bool):
            raise ValueError(f"load_transfer must be True or False, got {load_transfer!r}")
        self.load_transfer = load_transfer
        if not isinstance(gnss, bool):
            raise ValueError(f"gnss must be True or False, got {gnss!r}")
        self.gnss = gnss
        self.faults = resolve_faults(faults)
        from tire_env.sensors.realism import get_realism

        self.sensor_realism = get_realism(sensor_realism)
        if not gnss and not isinstance(self.faults, str):
            for i, f in enumerate(self.faults):
                if f.kind == "gnss_outage":
                    raise ValueError(f"faults[{i}] is a 'gnss_outage', which does nothing "
                                     f"without GNSS; pass gnss=True or drop the fault")
        if reward_fn is not None and not callable(reward_fn):
            raise ValueError("reward_fn must be a callable taking the step's info dict")
        self.reward_fn = reward_fn
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode={render_mode!r} is not valid; choose one of "
                             f"{self.metadata['render_modes']} or None")
        self.render_mode = render_mode
        # frames at the control rate: human mode and recorded videos run at real time
        self.metadata = {**type(self).metadata,
                         "render_fps": max(1, round(float(control_rate_hz)))}
        import inspect

        allowed = set(inspect.signature(self._configure_task).parameters)
        unknown = sorted(set(task_kwargs) - allowed)
        if unknown:
            raise ValueError(f"unknown keyword(s) {unknown} for {type(self).__name__}; its own "
                             f"keywords are {sorted(allowed)} besides the common ones")
        self._configure_task(**task_kwargs)

        self.world = self._make_world()
        # the multibody half car's own static front load (from its CG), fixed at build
        self._front_static = float(self.world.static_loads[0]) \
            if self.world_kind == "multibody" else self.vehicle.normal_load
        self.sensing = Sensing(self.vehicle, physics_dt=self.dt,
                               sensor_rate_hz=self.sensor_rate_hz,
                               samples_per_step=self.samples_per_step, noise=self.noise,
                               gnss=self.gnss, estimate=self.observation_mode != "true",
                               load_network=_load_network(load_network),
                               faults=self.faults, world=self.world_kind,
                               nominal_load=self._front_static,
                               realism=self.sensor_realism)
        self.action_space = (spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
                             if self.action_type == "continuous" else spaces.Discrete(3))
        fields = {"estimated": ESTIMATED_FIELDS, "true": TRUE_FIELDS,
                  "both": ESTIMATED_FIELDS + TRUE_FIELDS}[self.observation_mode]
        self.observation_fields = tuple(f[0] for f in fields)
        self._obs_low = np.array([f[1] for f in fields], dtype=np.float32)
        self._obs_high = np.array([f[2] for f in fields], dtype=np.float32)
        self.observation_space = spaces.Box(self._obs_low, self._obs_high, dtype=np.float32)
        self._obs_bounds = tuple(zip(self._obs_low.astype(float).tolist(),
                                     self._obs_high.astype(float).tolist(), strict=True))
        self._obs_estimated = self.observation_mode in ("estimated", "both")
        self._obs_true = self.observation_mode in ("true", "both")
        # the constants the observation divides by (the vehicle is frozen)
        self._nominal_load = self.vehicle.normal_load
        self._act_max = self.vehicle.brake.max_torque if self.task == "abs" \
            else self.vehicle.motor.max_torque

        self.scenario = opt.Scenario(self._road, self.speed_range[0], self.vehicle.normal_load)
        self._renderer: Any = None
        self._traces: Any = None
        if render_mode is not None:
            from tire_env.envs.rendering import Traces

            self._traces = Traces()  # sampled every control step, drawn by render()
        self._started = False
        self._ended = False
        # (world state, scenario, surface, peak) of the last _surface_peak lookup
        self._peak_memo: tuple[Any, ...] = (None, None, None, None)

    # ---- hooks for subclasses -------------------------------------------------------------
    def _configure_task(self) -> None:
        """Validate and store the task's own keywords (subclasses)."""

    def _commands(self, level: float) -> tuple[float, float]:
        raise NotImplementedError

    def _hold_level(self) -> float:
        """The command level the discrete "hold" action sets (default: the last one)."""
        return self.level

    def _task_reset(self) -> None:
        raise NotImplementedError

    def _task_step(self, prev: dict[str, float]) -> tuple[float, bool]:
        raise NotImplementedError

    def _episode_metrics(self) -> dict[str, float]:
        raise NotImplementedError

    # ---- world -----------------------------------------------------------------------------
    def _make_world(self) -> Any:
        if self.world_kind == "multibody":
            from tire_env.physics.multibody import MultibodyWorld

            return MultibodyWorld(self.vehicle, self._road, self.road_profile, dt=self.dt)
        return QuasiStaticWorld(self.vehicle, self._road, dt=self.dt,
                                load_transfer=self.load_transfer)

    # ---- Gymnasium API -----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        base = opt.draw_scenario(self.np_random, road=self._road, speed_range=self.speed_range,
                                 vehicle=self.vehicle, randomize=self.randomize,
                                 load_model=self.load_model)
        if options:
            if not isinstance(options, dict):
                raise ValueError(f"options must be a dict, got {type(options).__name__}")
            base = opt.scenario_from_options(options, base, self.vehicle, self.speed_limits,
                                             self.np_random, self.load_model)
        if self.world_kind == "multibody":
            # the half car's own front load (its CG), scaled like the randomised load
            base = opt.Scenario(base.road, base.initial_speed,
                                self._front_static * base.normal_load / self.vehicle.normal_load)
        self.scenario = base
        if self.world_kind == "multibody":  # a payload: the half car's mass follows its load
            self.world.reset(base.initial_speed, road=base.road, normal_load=base.normal_load)
        else:
            self.world.reset(base.initial_speed, road=base.road, normal_load=base.normal_load,
                             mass=base.mass or None)
        self.sensing.reset(self.np_random, self.world, base)
        self.time = 0.0
        self.level = 0.0  # brake/drive command level in [0, 1]
        self.last_action = -1.0
        self._wheel_accel = 0.0
        self._started = True
        self._ended = False
        self._task_reset()
        self._est = self.sensing.initial_estimate()
        info = self._info()
        if self._traces is not None:
            self._traces.clear()
            self._traces.record(info)
        if self.render_mode == "human":
            self.render()
        return self._observation(), info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if not self._started:
            raise RuntimeError("call reset() before step()")
        if self._ended:
            # Gymnasium: after terminated or truncated the episode is over; stepping on
            # would integrate a stopped car and keep paying rewards. The vector env
            # resets such an env itself (its autoreset mode).
            raise RuntimeError("the episode has ended (terminated or truncated); call "
                               "reset() before step()")
        self._apply_action(action)
        brake_cmd, drive_cmd = self._commands(self.level)
        s0 = self.world.state
        prev = {"speed": float(s0.v), "distance": float(s0.x)}  # what _task_step reads
        w0 = float(s0.omega)
        stop = self._stop_within_step
        if stop is None and self.world_kind == "quasi_static":
            # the substeps in one loop, the sensing rows written as they are made
            rows = self.sensing.begin_rows(self.substeps)
            self.world.advance(self.substeps, brake_cmd, drive_cmd,
                               out=None if rows is None else rows[1:])
        else:
            self.sensing.begin_step()
            for _ in range(self.substeps):
                self.world.step(brake_cmd, drive_cmd)
                self.sensing.record(self.world)
                if stop is not None and self.world.state.v <= stop:
                    break  # the vehicle has stopped: the episode ends at this physics step
        self.time += self.control_dt
        self._wheel_accel = (float(self.world.state.omega) - w0) / self.control_dt
        self._est = self.sensing.end_step(self.world)
        reward, terminated = self._task_step(prev)
        # the task's own time limit (ABS: scaled from the stop's bound); None: none
        limit = self._time_limit
        truncated = not terminated and limit is not None and self.time >= limit - 1e-9
        info = self._info()
        if self.reward_fn is not None:
            value = self.reward_fn(info)
            if isinstance(value, bool) or not isinstance(value, int | float | np.integer
                                                         | np.floating):
                raise ValueError(f"reward_fn must return a real number, got {value!r} "
                                 f"({type(value).__name__})")
            reward = float(value)
            if not np.isfinite(reward):
                raise ValueError(f"reward_fn returned a non-finite reward {reward!r}")
        if terminated or truncated:
            info["episode_metrics"] = self._episode_metrics()
            self._ended = True
        if self._traces is not None:
            self._traces.record(info)
        if self.render_mode == "human":
            self.render()
        return self._observation(), float(reward), bool(terminated), bool(truncated), info

    def _apply_action(self, action: Any) -> None:
        if self.action_type == "continuous":
            if type(action) is np.ndarray and action.shape == (1,) \
                    and action.dtype in _FLOAT_ACTIONS:
                x = float(action[0])  # what the float64 conversion below gives
            else:
                if isinstance(action, bool | str | bytes) or action is None or \
                        np.asarray(action).dtype.kind not in "fiu":
                    raise ValueError(f"action must be a number in [-1, 1] (a float or a "
                                     f"1-element float array), got {action!r} "
                                     f"({type(action).__name__})")
                a = np.asarray(action, dtype=np.float64).reshape(-1)
                if a.size != 1:
                    raise ValueError(f"action must hold one value, got shape "
                                     f"{np.shape(action)}")
                x = float(a[0])
            if not math.isfinite(x):
                raise ValueError(f"action must be finite, got {x!r}")
            x = min(max(x, -1.0), 1.0)  # out-of-range actions are clipped
            if self.action_scale == "log":
                x = float(opt.log_scale(x)[0])
            self.last_action = x
            self.level = 0.5 * (x + 1.0)
        else:
            if isinstance(action, np.ndarray) and action.size == 1:
                action = action.reshape(-1)[0]
            if isinstance(action, bool) or not isinstance(action, int | np.integer) \
                    or not 0 <= int(action) <= 2:
                raise ValueError(f"action must be 0 (dump), 1 (hold) or 2 (build), got "
                                 f"{action!r}")
            # Valve-like: build/dump move the command at fixed rates; hold keeps it
            # (the task says what is held, :meth:`_hold_level`).
            a = int(action)
            if a == 1:
                self.level = min(max(self._hold_level(), 0.0), 1.0)
            else:
                rate = -self.dump_rate if a == 0 else self.build_rate
                self.level = min(max(self.level + rate * self.control_dt, 0.0), 1.0)
            self.last_action = 2.0 * self.level - 1.0

    # ---- what is known --------------------------------------------------------------------
    def _truth(self) -> dict[str, float]:
        s, o = self.world.state, self.world.outputs
        return {"speed": float(s.v), "wheel_speed": float(s.omega), "slip": float(o.slip),
                "normal_load": float(o.fz), "friction_force": float(o.fx), "mu": float(o.mu),
                "contact_length": float(2.0 * o.half_length), "distance": float(s.x),
                "rolling_radius": float(o.rolling_radius)}

    def _peak(self) -> tuple[float, float]:
        return self._surface_peak()[1]

    def _surface_peak(self) -> tuple[Any, tuple[float, float]]:
        """The surface under the wheel and its (peak |μ|, slip at the peak) now, looked up
        once per world state (the reward, the info and the observation all ask)."""
        s = self.world.state
        memo = self._peak_memo
        if memo[0] is s and memo[1] is self.scenario:
            return memo[2], memo[3]
        surface = self.world.surface
        peak = peak_at(surface, self.vehicle, float(s.v), self.scenario.normal_load,
                       braking=self.task == "abs")
        self._peak_memo = (s, self.scenario, surface, peak)
        return surface, peak

    def _info(self) -> dict[str, Any]:
        true = self._truth()
        surface, (mu_pk, k_pk) = self._surface_peak()
        true.update(mu_peak=mu_pk, slip_peak=k_pk, surface=surface.name)
        est = dict(self._est)
        return {"true": true, "estimated": est, "distance": true["distance"],
                "time": self.time, "brake_torque": float(self.world.state.brake),
                "drive_torque": float(self.world.state.drive),
                "faults": self.sensing.active_faults(self.time)}

    def _observation(self) -> np.ndarray:
        parts = []
        if self._obs_estimated:
            e = self._est
            r = self.vehicle.rolling_radius
            parts += [e["speed"] / SPEED_SCALE, e["slip"], e["mu"],
                      e["normal_load"] / self._nominal_load,
                      r * e["wheel_speed"] / SPEED_SCALE,
                      r * e["wheel_accel"] / WHEEL_ACCEL_SCALE,
                      e["torque"] / self.vehicle.brake.max_torque, self.last_action,
                      1.0 if e["valid"] else 0.0]
        if self._obs_true:
            s, o = self.world.state, self.world.outputs  # what _truth() reports
            _, (mu_pk, k_pk) = self._surface_peak()
            act = (s.brake if self.task == "abs" else s.drive) / self._act_max
            r_e = float(o.rolling_radius)
            parts += [float(s.v) / SPEED_SCALE, float(o.slip), float(o.mu),
                      float(o.fz) / self._nominal_load,
                      r_e * float(s.omega) / SPEED_SCALE,
                      r_e * self._wheel_accel / WHEEL_ACCEL_SCALE,
                      act, self.last_action, mu_pk, k_pk]
        # NaN → 0, then clipped to the bounds: min(max(x, lo), hi) as the comparisons it
        # makes (float math: ~10 values, no numpy calls)
        out = []
        append = out.append
        for x, (lo, hi) in zip(parts, self._obs_bounds, strict=True):
            x = float(x)
            if x != x:
                x = 0.0
            m = lo if lo > x else x
            append(hi if hi < m else m)
        return np.array(out, dtype=np.float32)

    # ---- rendering --------------------------------------------------------------------------
    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode= to "
                            "gym.make")
            return None
        if self._renderer is None:
            from tire_env.envs.rendering import Renderer

            self._renderer = Renderer(self, human=self.render_mode == "human")
        return self._renderer.draw()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # ---- pickling: the renderer holds pygame objects -----------------------------------------
    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_renderer"] = None
        return state

    @property
    def road(self) -> Road:
        """The road of the current episode."""
        return self.scenario.road


def _load_network(value: Any) -> Any:
    """The ``load_network`` keyword: None (the shipped weights), a path or a LoadNetwork."""
    if value is None:
        return None
    from estimators.load_net import LoadNetwork

    if isinstance(value, LoadNetwork):
        return value
    if isinstance(value, str | os.PathLike):
        return LoadNetwork.load(value)
    raise ValueError(f"load_network must be None, a path to a .npz or a LoadNetwork, got "
                     f"{type(value).__name__}")
