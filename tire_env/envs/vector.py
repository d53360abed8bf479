"""The native vector envs: N copies of ``tire_env/ABS-v0`` / ``tire_env/Traction-v0`` in
one :class:`gymnasium.vector.VectorEnv`.

``gym.make_vec("tire_env/ABS-v0", num_envs=N, vectorization_mode="vector_entry_point")``
returns an :class:`ABSVectorEnv` (``TractionVectorEnv`` for the traction id); every
keyword of the single env is a keyword here too and means the same (the single env
validates them). The batch runs what N single envs run, on arrays:

* the same physics kernels (:func:`tire_env.core.wheel.advance_rows` runs the single
  world's :func:`~tire_env.core.wheel.substep` for each wheel of a range, the surface
  under each wheel looked up per physics step on a road of several surfaces, as the
  single world does);
* the same sensors: the in-tire accelerometer through the kernel
  :func:`tire_env.core.accelerometer.samples` (the single env's sensor runs it for its one
  wheel: contour, error sources, band-limit filter, output noise, vibration, ADC), the
  encoder, the chassis accelerometer and torque sensor; every wheel's noise comes from its
  own generators, spawned exactly as the single env spawns them, and is drawn ahead in
  blocks (a generator gives the same numbers however its draws are cut); of the in-tire
  accelerometer only the circumferential axis is simulated (the estimators use no other),
  whose noise has its own generator;
* the same estimators, batched (:class:`estimators.batch.BatchEstimatorPipeline`): the
  sensor-fault screening, the steady-state Kalman filter advancing all windows in one
  product (the full filter for wheels with distrusted samples), the contact patch tracked
  per revolution of each wheel
  (:class:`estimators.batch.BatchPatchTracker`: wheels at different speeds complete
  revolutions at different steps), the load network maps all completed revolutions at
  once;
* the same reward, termination, ``info`` and observation.

So env i of a batch reset with ``seed=[s_0, ..., s_{N-1}]`` (or ``seed=s``: s + i, as
:class:`~gymnasium.vector.SyncVectorEnv`) follows the trajectory of a single env reset
with ``seed=s_i`` to round-off (``tests/test_vector.py`` holds them within 1e-9 relative,
estimated observations included).

Autoreset: ``AutoresetMode.NEXT_STEP`` by default, as Gymnasium's vector envs — the step
after an episode ends resets that env (its action is ignored, its reward is 0, its
observation and info are the reset ones). ``autoreset_mode="SameStep"`` resets in the
ending step and returns the last observation and info in ``info["final_obs"]`` /
``info["final_info"]``; ``"Disabled"`` leaves resets to you
(``reset(options={"reset_mask": mask})``). ``info`` follows Gymnasium's vector
convention: every key holds an array of N values (a nested dict for ``"true"``,
``"estimated"`` and ``"episode_metrics"``), with a boolean mask ``"_key"`` saying which
envs hold it (``episode_metrics`` only the envs whose episode terminated in this step).

Beyond Gymnasium's API: ``reset(options=[dict | None] * N)`` gives each env its own
reset options (e.g. its own road), ``reset_envs(indices, options)`` resets some envs and
returns the observations (for drivers that reset themselves, ``"Disabled"`` mode: the
SB3 adapter :mod:`agents.sb3_vec` does), ``np_randoms`` / ``np_random_seeds`` are each
env's generator and seed. While stepping, numpy's BLAS runs on one thread (the products
here are small; threads only cost), restored afterwards.

Threads (``num_threads``): the physics and the sensors of a step run on contiguous
ranges of at least ``_vector_parts.SHARD_ROWS`` wheels (physics) and slices of
``vector_sensors._SENSE_ROWS`` wheels (sensors), spread over the env's worker threads;
their kernels release the GIL. A wheel's numbers do not depend on the split, so
``num_threads`` changes only the speed. The batched estimators run on the calling
thread, once for the batch.

Not supported here (ValueError): ``world="multibody"`` (pymunk steps one body at a
time), ``gnss=True`` (the full filter runs sample by sample), ``faults=`` (the fault
injector is per env; the batched estimators do screen faults as the single env's do),
``render_mode``; use ``vectorization_mode="sync"`` for those. ``reward_fn`` receives the
vector ``info`` (dict of arrays) and must return N rewards — a function written with
numpy operations serves both envs.

Memory: besides the per-env generators and state, the noise drawn ahead (at most
``sensor_rows._NOISE_BYTES``, all streams together), the sensing stages' temporaries
(a large batch is sensed in slices of ``vector_sensors._SENSE_ROWS`` wheels) and the sample
buffers of the revolution tracking, which hold each wheel's samples since its last
revolution window (up to 10 s of samples for a wheel that does not turn: as the single
env's tracker).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from tire_env.core import wheel as kw
from tire_env.core.layout import friction_constants
from tire_env.envs import options as opt
from tire_env.envs._vector_parts import (
    _BLAS1,
    MAX_NUM_ENVS,
    _accumulated,
    _check_num_envs,
    _check_num_threads,
    _Roads,
    _Threads,
)
from tire_env.envs.base import SPEED_SCALE, WHEEL_ACCEL_SCALE, WheelEnv
from tire_env.envs.sensing import OFF_ESTIMATE
from tire_env.envs.vector_sensors import _VectorSensors
from tire_env.physics.tire import contact_geometry
from tire_env.physics.wheel import (
    WheelModel,
    WheelOutputs,
    WheelState,
    initial_state,
    wheel_constants,
)

__all__ = ["MAX_NUM_ENVS", "ABSVectorEnv", "TractionVectorEnv", "WheelVectorEnv", "make_vector_env"]

_COMMON_KEYWORDS = frozenset({
    "vehicle", "surface", "road", "initial_speed", "observation", "action_type",
    "action_scale", "noise",
    "randomize", "sensor_rate_hz", "control_rate_hz", "physics_rate_hz", "world",
    "load_transfer", "gnss", "load_network", "reward_fn", "render_mode", "brake",
    "load_model", "sensor_realism"})

_TRUE_KEYS = ("speed", "wheel_speed", "slip", "normal_load", "friction_force", "mu",
              "contact_length", "distance", "rolling_radius")
_EST_KEYS = ("speed", "wheel_speed", "friction_force", "normal_load", "mu", "slip",
             "contact_length", "wheel_accel", "torque", "nis", "valid_speed", "valid_friction",
             "valid_load", "valid", "revolutions", "standstill", "gnss_fix",
             "load_speed_change")
_NO_RECORD = np.zeros((5, 0, 0))


class WheelVectorEnv(_VectorSensors, VectorEnv):
    """N single-wheel envs stepped as one batch (module docstring). Subclasses:
    :class:`ABSVectorEnv`, :class:`TractionVectorEnv`.

    Args:
        num_envs: number of envs N (>= 1).
        max_episode_steps: truncation after this many steps, besides the task's own time
            limit (``gym.make_vec`` passes the registered value: none; None: the task's
            limit only).
        autoreset_mode: ``AutoresetMode`` (or its value): NEXT_STEP (default), SAME_STEP
            or DISABLED.
        num_threads: threads that step the wheels' physics and sensors, each a range of
            at least 256 wheels (physics) and 512 (sensors) (None: one per core the
            process may use, at most 8). The numbers do not depend on it.
        **kwargs: the single env's keywords (``tire_env/ABS-v0`` docstring).
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}
    single_env_class: type[WheelEnv] = WheelEnv
    task = "abs"

    def __init__(self, num_envs: int = 1, *, max_episode_steps: int | None = None,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 num_threads: int | None = None, **kwargs: Any) -> None:
        self.num_envs = n = _check_num_envs(num_envs)
        self._threads = _Threads(_check_num_threads(num_threads))
        if max_episode_steps is not None and (
                isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps, int)
                or max_episode_steps < 1):
            raise ValueError(f"max_episode_steps must be None or a positive integer, got "
                             f"{max_episode_steps!r}")
        self.max_episode_steps = max_episode_steps
        try:
            self.autoreset_mode = autoreset_mode if isinstance(autoreset_mode, AutoresetMode) \
                else AutoresetMode(autoreset_mode)
        except ValueError:
            raise ValueError(f"autoreset_mode={autoreset_mode!r} is not valid; choose one of "
                             f"{[m.value for m in AutoresetMode]}") from None
        self.metadata = {**type(self).metadata, "autoreset_mode": self.autoreset_mode}
        allowed = _COMMON_KEYWORDS | self._task_keywords()
        unknown = sorted(set(kwargs) - allowed)
        if unknown:
            raise ValueError(f"unknown or unsupported keyword(s) {unknown} for "
                             f"{type(self).__name__}; it takes {sorted(allowed)} and num_envs, "
                             f"max_episode_steps, autoreset_mode, num_threads")
        for name, bad, why in (("world", "multibody", "the pymunk world steps one body at a "
                                "time"), ("gnss", True, "GNSS aiding runs the full filter "
                                          "sample by sample")):
            if name in kwargs and kwargs[name] == bad:
                raise ValueError(f"{name}={bad!r} is not supported by the vector env ({why}); "
                                 f"use gym.make_vec(..., vectorization_mode='sync')")
        if kwargs.get("render_mode") is not None:
            raise ValueError("render_mode is not supported by the vector env; use "
                             "gym.make_vec(..., vectorization_mode='sync') to render")
        # the single env validates every keyword and derives the settings
        self._tmpl = tmpl = self.single_env_class(**kwargs)
        self.vehicle = tmpl.vehicle
        self.observation_mode = tmpl.observation_mode
        self.action_type = tmpl.action_type
        self.action_scale = tmpl.action_scale
        self.substeps = tmpl.substeps
        self.dt = tmpl.dt
        self.control_dt = tmpl.control_dt
        self.reward_fn = tmpl.reward_fn
        self.estimate = self.observation_mode != "true"
        self.single_observation_space = tmpl.observation_space
        self.single_action_space = tmpl.action_space
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)
        self.observation_fields = tmpl.observation_fields
        self._obs_low = tmpl._obs_low
        self._obs_high = tmpl._obs_high
        self.model = WheelModel.from_vehicle(self.vehicle, load_transfer=tmpl.load_transfer,
                                             normal_load=np.full(n, self.vehicle.normal_load),
                                             mass=np.full(n, self.vehicle.mass))
        self._ctrl_time = _accumulated(self.control_dt, 0)
        self._roads = _Roads(n, self.vehicle.tire, braking=self.task == "abs")
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._seeds: list[int | None] = [None] * n
        self.scenarios: list[opt.Scenario | None] = [None] * n
        self._init_state()
        if self.estimate:
            self._init_sensing()
        self._started = False
        self._autoreset = np.zeros(n, dtype=bool)
        self._cache: dict[str, Any] = {}

    # ---- construction ------------------------------------------------------------------
    def _task_keywords(self) -> frozenset[str]:
        import inspect

        return frozenset(inspect.signature(self.single_env_class._configure_task).parameters
                         ) - {"self"}

    def _init_state(self) -> None:
        n = self.num_envs
        z = np.zeros(n)
        self._set_arrays(np.zeros((len(WheelState._fields), n)),
                         np.zeros((len(WheelOutputs._fields), n)))
        self._C = wheel_constants(self.model, self.dt)
        self._fz_in = np.full(n, -1.0)  # the quasi-static load of each wheel
        self.n_step = np.zeros(n, dtype=np.int64)
        self._time_limit = np.full(n, np.inf)  # the task's own truncation time [s]
        self.level = z.copy()
        self.last_action = np.full(n, -1.0)
        self.wheel_accel = z.copy()
        self.initial_speed = z.copy()
        self.normal_load = np.full(n, self.vehicle.normal_load)
        self._fric = self._roads.friction(np.zeros(n, dtype=np.int64))
        self._FC = friction_constants(self._fric)
        self._task_init()

    # ---- seeding and reset ---------------------------------------------------------------
    def _seed_list(self, seed: Any) -> list[int | None]:
        n = self.num_envs
        if seed is None:
            return [None] * n
        if isinstance(seed, int | np.integer) and not isinstance(seed, bool):
            return [int(seed) + i for i in range(n)]
        if isinstance(seed, list | tuple | np.ndarray):
            if len(seed) != n:
                raise ValueError(f"seed must be None, an int or a list of num_envs={n} seeds, "
                                 f"got a list of {len(seed)}")
            out: list[int | None] = []
            for i, s in enumerate(seed):
                if s is None:
                    out.append(None)
                elif isinstance(s, bool) or not isinstance(s, int | np.integer) or s < 0:
                    # as the single env: no floats (1.5 is not 1), no strings, no NaN
                    raise ValueError(f"seed[{i}]={s!r} is not valid; each seed must be None "
                                     f"or an integer >= 0")
                else:
                    out.append(int(s))
            return out
        raise ValueError(f"seed must be None, an int or a list of {n} ints, got "
                         f"{type(seed).__name__}")

    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset all envs (or those of ``options["reset_mask"]``).

        Args:
            seed: None (keep each env's generator; a random one the first time), an int
                (env i gets seed + i) or a list of N ints/None.
            options: the single env's reset options (applied to every env reset), plus
                ``"reset_mask"``: a bool array (N,) selecting the envs to reset.
        """
        with _BLAS1:
            return self._reset(seed, options)

    def _reset(self, seed: Any, options: Any) -> tuple[np.ndarray, dict[str, Any]]:
        seeds = self._seed_list(seed)
        if isinstance(seed, int | np.integer) and not isinstance(seed, bool):
            super().reset(seed=int(seed))
        opts = None
        mask = np.ones(self.num_envs, dtype=bool)
        if isinstance(options, list | tuple):
            # one dict (or None) per env: an extension for drivers with per-env scenarios
            if len(options) != self.num_envs:
                raise ValueError(f"options as a list must hold num_envs={self.num_envs} dicts, "
                                 f"got {len(options)}")
            for i, s in enumerate(seeds):
                if s is not None:
                    self._rngs[i], self._seeds[i] = seeding.np_random(s)
            groups: dict[int, list[int]] = {}
            for i, o in enumerate(options):
                if o is not None and not isinstance(o, dict):
                    raise ValueError(f"options[{i}] must be a dict or None, got "
                                     f"{type(o).__name__}")
                groups.setdefault(id(o), []).append(i)
            for js in groups.values():
                self._reset_envs(np.array(js), options[js[0]])
            self._started = True
            self._autoreset[:] = False
            return self._observation(), self._info(None)
        if options is not None:
            if not isinstance(options, dict):
                raise ValueError(f"options must be a dict, got {type(options).__name__}")
            opts = dict(options)
            if "reset_mask" in opts:
                mask = np.asarray(opts.pop("reset_mask"))
                if mask.shape != (self.num_envs,) or mask.dtype != np.bool_:
                    raise ValueError(f"options['reset_mask'] must be a bool array of shape "
                                     f"({self.num_envs},), got {mask.dtype} {mask.shape}")
                if not mask.any():
                    raise ValueError("options['reset_mask'] must select at least one env")
                if not self._started and not mask.all():
                    raise ValueError("the first reset must reset every env")
        idx = np.flatnonzero(mask)
        for i in idx.tolist():
            if seeds[i] is not None:
                self._rngs[i], self._seeds[i] = seeding.np_random(seeds[i])
        self._reset_envs(idx, opts)
        self._autoreset[idx] = False
        self._started = True
        info = self._info(idx)
        return self._observation(), info

    def reset_envs(self, indices: Any, options: dict[str, Any] | list[Any] | None = None
                   ) -> np.ndarray:
        """Reset some envs now and return the observations of all (no vector info).

        For drivers that reset envs themselves (``autoreset_mode="Disabled"``): each env
        continues its own generator, as a single env's ``reset()`` without a seed.

        Args:
            indices: the envs to reset (ints or a bool mask).
            options: the single env's reset options, one dict for all the envs or a list
                with one dict (or None) per index.
        """
        if not self._started:
            raise RuntimeError("call reset() before reset_envs()")
        with _BLAS1:
            return self._reset_some(indices, options)

    def _reset_some(self, indices: Any, options: Any) -> np.ndarray:
        n = self.num_envs
        sel = np.asarray(indices)
        if sel.dtype == np.bool_:
            if sel.shape != (n,):
                raise ValueError(f"indices as a mask must have shape ({n},), got {sel.shape}")
            idx = np.flatnonzero(sel)
        elif sel.dtype.kind in "iu" and sel.ndim <= 1:
            idx = sel.reshape(-1).astype(np.int64)
            bad = idx[(idx < 0) | (idx >= n)]
            if bad.size:
                raise ValueError(f"indices {bad[:10].tolist()} are out of range for "
                                 f"num_envs={n} (allowed 0 to {n - 1})")
        else:
            raise ValueError(f"indices must be env indices (integers 0 to {n - 1}) or a bool "
                             f"mask of shape ({n},), got {indices!r}")
        if isinstance(options, list | tuple):
            if len(options) != idx.size:
                raise ValueError(f"options must hold one dict per index ({idx.size}), got "
                                 f"{len(options)}")
            for o in options:
                if o is not None and not isinstance(o, dict):
                    raise ValueError(f"options must be dicts or None, got {type(o).__name__}")
            groups: dict[int, list[int]] = {}
            for j, o in enumerate(options):
                groups.setdefault(id(o), []).append(j)
            for js in groups.values():
                self._reset_envs(idx[js], options[js[0]])
        else:
            if options is not None and not isinstance(options, dict):
                raise ValueError(f"options must be a dict, got {type(options).__name__}")
            self._reset_envs(idx, options)
        self._autoreset[idx] = False
        return self._observation()

    def observe(self) -> np.ndarray:
        """The current observations (N, obs) without stepping."""
        return self._observation()

    def _reset_envs(self, idx: np.ndarray, options: dict[str, Any] | None) -> None:
        """Reset the envs ``idx`` as the single env's reset() does."""
        if idx.size == 0:
            return
        self._cache.clear()
        tmpl = self._tmpl
        speeds = np.empty(idx.size)
        loads = np.empty(idx.size)
        masses = np.empty(idx.size)
        gens = []
        for j, i in enumerate(idx.tolist()):
            rng = self._rngs[i]
            if rng is None:
                rng, self._seeds[i] = seeding.np_random()
                self._rngs[i] = rng
            sc = opt.draw_scenario(rng, road=tmpl._road, speed_range=tmpl.speed_range,
                                   vehicle=self.vehicle, randomize=tmpl.randomize,
                                   load_model=tmpl.load_model)
            if options:
                sc = opt.scenario_from_options(options, sc, self.vehicle, tmpl.speed_limits, rng,
                                               tmpl.load_model)
            self.scenarios[i] = sc
            speeds[j], loads[j] = sc.initial_speed, sc.normal_load
            masses[j] = sc.mass or self.vehicle.mass
            self._roads.set(i, sc.road, sc.normal_load)
            if self.estimate:
                seeds = rng.integers(0, 2**63 - 1, size=4)
                gens.append([np.random.default_rng(int(s)) for s in seeds])
        # the world: free rolling at the initial speed (QuasiStaticWorld.reset)
        self.normal_load[idx] = loads
        self.model.normal_load[idx] = loads
        self.model.mass[idx] = masses
        sub = self.model._replace(normal_load=loads, mass=masses)
        s0 = initial_state(speeds, sub)
        for name, val in zip(WheelState._fields, s0, strict=True):
            getattr(self.state, name)[idx] = val
        a, r_e = contact_geometry(loads, s0.v, self.vehicle.tire)
        out = self._out
        out["fz"][idx] = loads
        out["fx"][idx] = 0.0
        out["mu"][idx] = 0.0
        out["slip"][idx] = 0.0
        out["half_length"][idx] = a
        out["wheel_torque"][idx] = 0.0
        out["rolling_radius"][idx] = r_e
        self.initial_speed[idx] = speeds
        self.n_step[idx] = 0
        self.level[idx] = 0.0
        self.last_action[idx] = -1.0
        self.wheel_accel[idx] = 0.0
        seg = self._roads.segment(self.state.x)
        self._fric = self._roads.friction(seg)
        self._FC = friction_constants(self._fric)
        self._C = wheel_constants(self.model, self.dt)
        if self.estimate:
            self._reset_sensing(idx, gens)
        self._task_reset(idx)

    # ---- stepping -----------------------------------------------------------------------------
    def _check_actions(self, actions: Any) -> np.ndarray:
        n = self.num_envs
        kind = np.asarray(actions).dtype.kind
        if kind not in "fiu":
            raise ValueError(f"actions must be numbers (a float or integer array), got dtype "
                             f"{np.asarray(actions).dtype} ({type(actions).__name__})")
        if self.action_type == "continuous":
            a = np.asarray(actions, dtype=np.float64)
            if a.shape not in ((n, 1), (n,)):
                raise ValueError(f"actions must have shape ({n}, 1) (one value per env), got "
                                 f"{np.shape(actions)}")
            a = a.reshape(n)
            bad = ~np.isfinite(a)
            if bad.any():
                raise ValueError(f"actions must be finite; envs {np.flatnonzero(bad)[:10].tolist()}"
                                 f" got {a[bad][:10].tolist()}")
            return a
        a = np.asarray(actions)
        if a.shape not in ((n,), (n, 1)) or not np.issubdtype(a.dtype, np.integer):
            if a.shape in ((n,), (n, 1)) and np.issubdtype(a.dtype, np.floating) and np.all(
                    np.isfinite(a)) and np.all(a == np.round(a)):
                a = a.astype(np.int64)
            else:
                raise ValueError(f"actions must be {n} integers 0 (dump), 1 (hold) or 2 (build), "
                                 f"got shape {a.shape} dtype {a.dtype}")
        a = a.reshape(n)
        bad = (a < 0) | (a > 2)
        if bad.any():
            raise ValueError(f"actions must be 0 (dump), 1 (hold) or 2 (build); envs "
                             f"{np.flatnonzero(bad)[:10].tolist()} got {a[bad][:10].tolist()}")
        return a

    def _apply_actions(self, a: np.ndarray, live: np.ndarray) -> None:
        if self.action_type == "continuous":
            x = np.minimum(np.maximum(a, -1.0), 1.0)
            if self.action_scale == "log":
                x = opt.log_scale(x)
            self.last_action = np.where(live, x, self.last_action)
            self.level = np.where(live, 0.5 * (x + 1.0), self.level)
        else:
            rate = np.array([-self._tmpl.dump_rate, 0.0, self._tmpl.build_rate])[a]
            lv = np.minimum(np.maximum(self.level + rate * self.control_dt, 0.0), 1.0)
            lv = np.where(a == 1, np.minimum(np.maximum(self._hold_levels(), 0.0), 1.0), lv)
            self.level = np.where(live, lv, self.level)
            self.last_action = np.where(live, 2.0 * self.level - 1.0, self.last_action)

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                          dict[str, Any]]:
        """Step every env (Gymnasium's vector API; the module docstring for autoreset)."""
        with _BLAS1:
            return self._step(actions)

    def _step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                           dict[str, Any]]:
        if not self._started:
            raise RuntimeError("call reset() before step()")
        a = self._check_actions(actions)
        n = self.num_envs
        mode = self.autoreset_mode
        resetting = self._autoreset.copy() if mode == AutoresetMode.NEXT_STEP else \
            np.zeros(n, dtype=bool)
        if mode == AutoresetMode.DISABLED and self._autoreset.any():
            raise RuntimeError(f"envs {np.flatnonzero(self._autoreset)[:10].tolist()} ended; "
                               "reset them with reset(options={'reset_mask': mask}) before "
                               "stepping (autoreset_mode=DISABLED)")
        live = ~resetting
        self._cache.clear()
        self._apply_actions(a, live)
        brake_cmd, drive_cmd = self._commands(self.level)
        s = self.state
        prev = {"speed": s.v.copy(), "distance": s.x.copy(), "slip": self._out["slip"].copy()}
        w0 = s.omega.copy()
        self._physics(brake_cmd, drive_cmd)
        self.n_step += 1
        self._cache.clear()
        s = self.state
        self.wheel_accel = (s.omega - w0) / self.control_dt
        if self.estimate:
            self._sense()
        reward, terminated = self._task_step(prev)
        truncated = np.zeros(n, dtype=bool) if self.max_episode_steps is None else \
            self.n_step >= self.max_episode_steps
        # the task's own time limit (ABS: scaled from each stop's bound; else +inf)
        truncated = (truncated | (self.time >= self._time_limit - 1e-9)) & ~terminated
        info = None
        if self.reward_fn is not None:
            info = self._info(None)
            reward = np.asarray(self.reward_fn(info), dtype=np.float64)
            if reward.shape != (n,) or not np.all(np.isfinite(reward)):
                raise ValueError(f"reward_fn must return {n} finite rewards, got shape "
                                 f"{reward.shape}")
        reward = np.where(resetting, 0.0, reward)
        terminated = terminated & live
        truncated = truncated & live
        done = terminated | truncated
        metrics = self._episode_metrics(np.flatnonzero(done)) if done.any() else None
        final = None
        if mode == AutoresetMode.SAME_STEP and done.any():
            final_info = info if info is not None else self._info(None)
            if metrics is not None:
                final_info["episode_metrics"], final_info["_episode_metrics"] = metrics
            final = (self._observation(), final_info)
        if resetting.any():
            self._reset_envs(np.flatnonzero(resetting), None)
        if mode == AutoresetMode.SAME_STEP and done.any():
            self._reset_envs(np.flatnonzero(done), None)
        obs = self._observation()
        if info is None or resetting.any() or final is not None:
            info = self._info(None)
        if metrics is not None:
            info["episode_metrics"], info["_episode_metrics"] = metrics
        if final is not None:
            fobs = np.full(n, None, dtype=object)
            for i in np.flatnonzero(done).tolist():
                fobs[i] = final[0][i]
            finfo = _select_info(final[1], done)
            info["final_obs"], info["_final_obs"] = fobs, done.copy()
            info["final_info"], info["_final_info"] = finfo, done.copy()
        self._autoreset = done if mode != AutoresetMode.SAME_STEP else np.zeros(n, dtype=bool)
        return obs, reward.astype(np.float64), terminated, truncated, info

    @property
    def time(self) -> np.ndarray:
        """Each env's time since its reset [s] (the single env's accumulated ``time``)."""
        return self._control_time(self.n_step)

    def _control_time(self, n_step: np.ndarray) -> np.ndarray:
        top = int(n_step.max())
        if top >= len(self._ctrl_time):
            self._ctrl_time = _accumulated(self.control_dt, max(top + 1, 2 * len(self._ctrl_time)))
        return self._ctrl_time[n_step]

    def _physics(self, brake_cmd: Any, drive_cmd: Any) -> None:
        """The substeps of one control step (QuasiStaticWorld.advance: the kernel
        :func:`tire_env.core.wheel.advance_batch` over all wheels), recording the states
        the sensors need. The state and outputs are new arrays after every step (the
        info dicts already returned keep their values)."""
        n = self.num_envs
        st = np.array(self.state, dtype=np.float64)
        out = np.array([self._out[k] for k in WheelOutputs._fields], dtype=np.float64)
        b = np.ascontiguousarray(np.broadcast_to(np.asarray(brake_cmd, dtype=np.float64), (n,)))
        d = np.ascontiguousarray(np.broadcast_to(np.asarray(drive_cmd, dtype=np.float64), (n,)))
        rec = self._rec_arr if self.estimate else _NO_RECORD
        if self.estimate:
            rec[:, :, 0] = rec[:, :, -1]
        roads = self._roads
        ranges = self._threads.ranges(n)

        def run(fc: np.ndarray, steps: int, r: np.ndarray) -> None:
            self._threads.map(lambda lh: kw.advance_rows(st, out, self._C, fc, b, d,
                                                         self._fz_in, steps, r, *lh), ranges)
        if roads.uniform:
            run(self._FC, self.substeps, rec)
        else:
            for k in range(self.substeps):
                fc = friction_constants(roads.friction(roads.segment(st[5])))
                run(fc, 1, rec[:, :, k:k + 2] if self.estimate else rec)
        self._set_arrays(st, out)

    @property
    def _rec(self) -> dict[str, np.ndarray]:
        """The sensor records by name: rows of ``_rec_arr`` (a property, so that they stay
        views of it after unpickling)."""
        return dict(zip(("angle", "omega", "half", "ax", "torque"), self._rec_arr, strict=True))

    def _set_arrays(self, st: np.ndarray, out: np.ndarray) -> None:
        """``state`` and ``_out`` become the rows of the (8, N) state and (7, N) outputs."""
        self.state = WheelState._make(st)
        self._out = dict(zip(WheelOutputs._fields, out, strict=True))

    # ---- what is known ----------------------------------------------------------------------
    def _estimates(self) -> dict[str, np.ndarray]:
        if not self.estimate:
            n = self.num_envs
            out = {}
            for k, v in OFF_ESTIMATE.items():
                if isinstance(v, tuple | str):
                    arr = np.empty(n, dtype=object)
                    arr[:] = [v] * n
                    out[k] = arr
                else:
                    out[k] = np.full(n, v)
            return out
        return {k: v.copy() for k, v in self._est()._asdict().items()}

    def _truth(self) -> dict[str, np.ndarray]:
        s, o = self.state, self._out
        return {"speed": s.v, "wheel_speed": s.omega, "slip": o["slip"],
                "normal_load": o["fz"], "friction_force": o["fx"], "mu": o["mu"],
                "contact_length": 2.0 * o["half_length"], "distance": s.x,
                "rolling_radius": o["rolling_radius"]}

    def _peak_now(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        hit = self._cache.get("peak")
        if hit is None:
            seg = self._roads.segment(self.state.x)
            mu_pk, k_pk = self._roads.peak(seg, self.state.v)
            hit = self._cache["peak"] = (mu_pk, k_pk, seg)
        return hit

    def _est(self) -> Any:
        hit = self._cache.get("est")
        if hit is None:
            hit = self._cache["est"] = self.pipeline.estimates()
        return hit

    def _info(self, idx: np.ndarray | None) -> dict[str, Any]:
        """The vector info (Gymnasium convention); masks True for ``idx`` (None: all)."""
        n = self.num_envs
        # each key its own mask (Gymnasium's vector infos; wrappers write into them),
        # copies of one (ndarray.copy: a fraction of np.ones' cost at small N)
        if idx is None:
            base = np.ones(n, dtype=bool)
        else:
            base = np.zeros(n, dtype=bool)
            base[idx] = True
        mask_of = base.copy
        mu_pk, k_pk, seg = self._peak_now()
        true = {k: np.array(v, dtype=float) for k, v in self._truth().items()}
        true.update(mu_peak=mu_pk, slip_peak=k_pk, surface=self._roads.surface_names(seg))
        est = self._estimates()
        info: dict[str, Any] = {"true": _with_masks(true, mask_of),
                                "estimated": _with_masks(est, mask_of),
                                "distance": self.state.x.copy(),
                                "time": self.time.copy(),
                                "brake_torque": self.state.brake.copy(),
                                "drive_torque": self.state.drive.copy()}
        for key in list(info):
            info[f"_{key}"] = mask_of()
        return info

    def _observation(self) -> np.ndarray:
        cols = []
        v = self.vehicle
        if self.observation_mode in ("estimated", "both"):
            e = self._est()
            r = v.rolling_radius
            cols += [e.speed / SPEED_SCALE, e.slip, e.mu, e.normal_load / v.normal_load,
                     r * e.wheel_speed / SPEED_SCALE, r * e.wheel_accel / WHEEL_ACCEL_SCALE,
                     e.torque / v.brake.max_torque, self.last_action,
                     np.where(e.valid, 1.0, 0.0)]
        if self.observation_mode in ("true", "both"):
            s, o = self.state, self._out
            mu_pk, k_pk, _ = self._peak_now()
            act = s.brake / v.brake.max_torque if self.task == "abs" else \
                s.drive / v.motor.max_torque
            cols += [s.v / SPEED_SCALE, o["slip"], o["mu"], o["fz"] / v.normal_load,
                     o["rolling_radius"] * s.omega / SPEED_SCALE,
                     o["rolling_radius"] * self.wheel_accel / WHEEL_ACCEL_SCALE,
                     act, self.last_action, mu_pk, k_pk]
        obs = np.stack(cols, axis=1)
        obs = np.nan_to_num(obs, nan=0.0)
        return np.clip(obs, self._obs_low, self._obs_high).astype(np.float32)

    # ---- task hooks (subclasses) --------------------------------------------------------------
    def _task_init(self) -> None:
        raise NotImplementedError

    def _commands(self, level: np.ndarray) -> tuple[Any, Any]:
        raise NotImplementedError

    def _hold_levels(self) -> np.ndarray:
        """The command levels the discrete "hold" action sets (WheelEnv._hold_level)."""
        return self.level

    def _task_reset(self, idx: np.ndarray) -> None:
        raise NotImplementedError

    def _task_step(self, prev: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def _episode_metrics(self, idx: np.ndarray) -> tuple[dict[str, Any], np.ndarray]:
        raise NotImplementedError

    # ---- misc -------------------------------------------------------------------------------
    @property
    def np_randoms(self) -> tuple[np.random.Generator | None, ...]:
        """Each env's generator (what ``np_random`` is in a single env)."""
        return tuple(self._rngs)

    @property
    def np_random_seeds(self) -> tuple[int | None, ...]:
        """The seed each env's generator was made from (None before its first reset)."""
        return tuple(self._seeds)

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        """Gymnasium's vector ``call``: an attribute (or method result) per env."""
        attr = getattr(self, name)
        value = attr(*args, **kwargs) if callable(attr) else attr
        if isinstance(value, np.ndarray) and value.shape[:1] == (self.num_envs,):
            return tuple(value)
        return (value,) * self.num_envs

    def get_attr(self, name: str) -> tuple[Any, ...]:
        return self.call(name)

    def close_extras(self, **kwargs: Any) -> None:
        self._threads.close()
        self._tmpl.close()

    def memory_bytes(self) -> int:
        """Bytes held by the batch's big buffers (noise drawn ahead, sample pool)."""
        total = 0
        if self.estimate:
            total += sum(s.nbytes for s in self.sensors.streams)
            total += self.pipeline.tracker.nbytes
        return total


def _with_masks(d: dict[str, Any], mask_of: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        out[k] = v
        out[f"_{k}"] = mask_of()
    return out


def _select_info(info: dict[str, Any], mask: np.ndarray) -> dict[str, Any]:
    """A copy of a vector info whose masks are restricted to ``mask``."""
    out: dict[str, Any] = {}
    for k, v in info.items():
        if isinstance(v, dict):
            out[k] = _select_info(v, mask)
        elif k.startswith("_") and isinstance(v, np.ndarray) and v.dtype == np.bool_:
            out[k] = v & mask
        else:
            out[k] = v.copy() if isinstance(v, np.ndarray) else v
    return out


# --- the tasks ------------------------------------------------------------------------------


if TYPE_CHECKING:  # what __getattr__ below gives, for type checkers and linters
    from tire_env.envs.vector_tasks import ABSVectorEnv, TractionVectorEnv, make_vector_env

_TASKS = frozenset({"ABSVectorEnv", "TractionVectorEnv", "make_vector_env"})


def __getattr__(name: str) -> Any:
    """The tasks live in :mod:`tire_env.envs.vector_tasks` (they subclass WheelVectorEnv);
    ``tire_env.envs.vector.ABSVectorEnv`` and the others are found there when first asked
    for."""
    if name in _TASKS:
        from tire_env.envs import vector_tasks

        return getattr(vector_tasks, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
