"""Throughput benchmark: tire-env against CartPole, single env against the batched one.

Every figure is measured in its own child process (a fresh interpreter), which also
reports its own peak resident memory (:func:`peak_memory_mb`), so figures of one
configuration never mix with another's. All figures of a run come from the same
machine in the same minutes: compare them with each other, not with another machine's.

Figures (env steps per second unless named otherwise; keys of the JSON):

* ``cartpole_single_steps_per_s`` — ``gym.make("CartPole-v1")``, random actions.
* ``cartpole_vector_1024_steps_per_s`` — Gymnasium's native vector CartPole, N = 1024.
* ``single_{estimated,true}_steps_per_s`` — ``gym.make("tire_env/ABS-v0")``.
* ``vector_{N}_{estimated,true}_steps_per_s`` — the native batched ABS env, on its
  default threads (one per core, ``num_threads``).
* ``physics_ceiling_4096_steps_per_s`` — only the physics kernel
  (:func:`tire_env.core.wheel.advance_rows`) on 4096 wheels, ten physics steps per env
  step, on the env's threads: what the batched env cannot beat.
* ``meta.threads`` — the threads the batched env uses on this machine.
* ``sensor_kernel_us_per_wheel_step`` — one wheel-step of the in-tire accelerometer's
  kernel (:func:`tire_env.core.accelerometer.samples`, 1024 wheels on one thread) [µs];
  ``sensor_normals_per_wheel_step`` — the standard normals a wheel-step draws (all its
  sensors); ``sensor_ns_per_normal`` — one of them from a numpy generator [ns];
  ``sensor_ceiling_steps_per_s`` — what these two alone allow on the env's threads,
  threads × 10⁶/(kernel + normals × ns/1000): a bound of the batched estimated figure that
  no change outside the sensor model lifts.
* ``first_step_{cold,warm}_s`` — wall time of a fresh interpreter that imports tire_env,
  makes the default env, resets it and takes one step [s]: cold with an empty numba cache
  (every kernel compiles, as on a machine's first import), warm with the cache filled.
* ``ppo_{single,vector_64,vector_256}_steps_per_s`` — stable-baselines3 PPO training
  (collection and updates) through ``DummyVecEnv`` of one env, or through
  :func:`agents.sb3_vec.make_sb3_vec_env`.
* ``peak_memory_mb_<figure>`` — peak RSS of that figure's child [MB]; ``peak_memory_mb_4096``
  is the batched env at N = 4096 with estimated observations.
* ``*_vs_cartpole`` — ratios to the matching CartPole figure.

Actions are drawn uniformly from the action space (seeded) for the env figures; the env
keywords are the defaults (dry asphalt, 100 km/h), so the figures describe the default
``gym.make`` env.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

ENV_ID = "tire_env/ABS-v0"
VECTOR_SIZES = (64, 1024, 4096)
PPO_SIZES = (64, 256)


def ppo_hyperparams(num_envs: int) -> dict[str, Any]:
    """PPO settings of the training figures: ``agents.rl.default_hyperparams("ppo", N)``
    (its rollout length per env), with the rollout split into the same number of
    minibatches for every N — the number the single env's defaults use (4) — so that the
    gradient steps per rollout do not grow with N (larger minibatches, as usual for many
    envs)."""
    from agents.rl import default_hyperparams

    try:
        hp = default_hyperparams("ppo", n_envs=num_envs)
    except TypeError:  # an older signature without n_envs
        hp = default_hyperparams("ppo")
    single = default_hyperparams("ppo")
    minibatches = max(1, single["n_steps"] // single["batch_size"])
    hp["batch_size"] = max(single["batch_size"], hp["n_steps"] * num_envs // minibatches)
    return hp


# --- the measurements (run in a child) --------------------------------------------------------


def _timed_loop(step: Callable[[], Any], min_steps: int, min_time: float) -> tuple[int, float]:
    """Call ``step`` until both ``min_steps`` calls and ``min_time`` seconds have passed."""
    n = 0
    t0 = time.perf_counter()
    while True:
        step()
        n += 1
        if n >= min_steps and time.perf_counter() - t0 >= min_time:
            return n, time.perf_counter() - t0


def _single(env: Any, n_actions: int, min_time: float, warmup: int = 20) -> float:
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(n_actions)]
    env.reset(seed=0)
    state = {"k": 0}

    def one() -> None:
        _, _, term, trunc, _ = env.step(actions[state["k"] % n_actions])
        state["k"] += 1
        if term or trunc:
            env.reset()

    for _ in range(warmup):
        one()
    n, dt = _timed_loop(one, 50, min_time)
    return n / dt


def _vector(env: Any, num_envs: int, min_time: float, warmup: int = 3) -> float:
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(8)]
    env.reset(seed=0)
    state = {"k": 0}

    def one() -> None:
        env.step(actions[state["k"] % len(actions)])
        state["k"] += 1

    for _ in range(warmup):
        one()
    n, dt = _timed_loop(one, 5, min_time)
    return num_envs * n / dt


def measure(name: str, quick: bool = False) -> dict[str, float]:
    """One figure (``name`` as in the module docstring, without ``_steps_per_s``)."""
    import gymnasium as gym

    import tire_env  # noqa: F401  (registers the ids)

    t_env = 1.0 if quick else 3.0
    if name == "cartpole_single":
        return {name: _single(gym.make("CartPole-v1"), 256, t_env)}
    if name == "cartpole_vector_1024":
        env = gym.make_vec("CartPole-v1", num_envs=1024, vectorization_mode="vector_entry_point")
        return {name: _vector(env, 1024, t_env)}
    if name.startswith("single_"):
        obs = name.split("_", 1)[1]
        return {name: _single(gym.make(ENV_ID, observation=obs), 256, t_env)}
    if name.startswith("vector_"):
        _, n, obs = name.split("_")
        env = gym.make_vec(ENV_ID, num_envs=int(n), vectorization_mode="vector_entry_point",
                           observation=obs)
        return {name: _vector(env, int(n), t_env)}
    if name == "physics_ceiling_4096":
        return {name: _physics_ceiling(4096, t_env)}
    if name == "sensor_cost":
        return _sensor_cost(t_env)
    if name.startswith("ppo_"):
        return {name: _ppo(name, quick)}
    raise ValueError(f"unknown benchmark figure {name!r}")


def _physics_ceiling(batch: int, min_time: float) -> float:
    """Control steps of ``batch`` wheels through the physics kernel alone (ten 1 ms
    substeps each, what the native vector env's physics runs, on its threads), no sensors
    or estimators."""
    import numpy as np

    from tire_env.core import wheel as kw
    from tire_env.core.layout import friction_constants
    from tire_env.envs._vector_parts import _check_num_threads, _Threads
    from tire_env.physics.wheel import WheelModel, initial_state, wheel_constants
    from tire_env.surfaces import get_surface

    model = WheelModel.from_vehicle("passenger_car")
    c = np.broadcast_to(wheel_constants(model, 1e-3), (batch, 27))
    fc = np.broadcast_to(friction_constants(get_surface("dry_asphalt")), (batch, 5))
    rng = np.random.default_rng(0)
    brake = rng.uniform(0.0, model.brake_max, batch)
    drive = np.zeros(batch)
    fz_in = np.full(batch, -1.0)
    st = np.array(initial_state(np.full(batch, 100 / 3.6), model))
    out = np.zeros((7, batch))
    rec = np.zeros((5, 0, 0))

    threads = _Threads(_check_num_threads(None))
    ranges = threads.ranges(batch)

    def control_step() -> None:
        threads.map(lambda lh: kw.advance_rows(st, out, c, fc, brake, drive, fz_in, 10, rec,
                                               *lh), ranges)

    control_step()
    n, dt = _timed_loop(control_step, 5, min_time)
    threads.close()
    return batch * n / dt


def _sensor_cost(min_time: float) -> dict[str, float]:
    """The per-wheel cost of the sensors' kernel and of their noise (module docstring)."""
    import gymnasium as gym
    import numpy as np

    from tire_env.core import accelerometer as ka

    n = 1024
    env = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point",
                       num_threads=1)
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.full((n, 1), 0.3, dtype=np.float32))
    sensors = env.sensors
    g = sensors.sched.groups[-1]
    p = g.pattern
    rows = np.arange(n)
    out = [np.empty((n, g.n_out)) for _ in range(4)]
    tn, rs = sensors.tire_noise, sensors.real_stream

    def sense() -> None:  # from the same state each time (copies of what it advances)
        ka.samples(rows, sensors.rec, p.step, p.weights, p.lag, p.reach, g.decay_out,
                   g.last_row, g.a_n, g.first_out, sensors.sched.m, sensors.sst.copy(), sensors.sc,
                   tn.buf, np.zeros(n, np.int64), rs.buf, np.zeros(n, np.int64), *out)

    sense()
    k, dt = _timed_loop(sense, 5, min_time)
    kernel_us = dt / k / n * 1e6
    real = sensors.real
    normals = 3 * g.n_out + (0 if real.ideal else (g.n_int if real.jitter_std else 0)
                             + (g.n_out if real.vibration_density else 0))
    gen = np.random.default_rng(0)
    buf = np.empty(normals * 64)

    def draw() -> None:
        gen.standard_normal(out=buf)

    k, dt = _timed_loop(draw, 5, min_time)
    ns = dt / k / buf.size * 1e9
    threads = _vector_threads()  # (the env above ran on one, to time one thread)
    env.close()
    return {"sensor_kernel_us_per_wheel_step": kernel_us,
            "sensor_normals_per_wheel_step": float(normals), "sensor_ns_per_normal": ns,
            "sensor_ceiling": threads * 1e6 / (kernel_us + normals * ns / 1000.0)}


def _ppo(name: str, quick: bool) -> float:
    import torch
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.rl import _build_model, make_env
    from agents.sb3_vec import make_sb3_vec_env

    torch.set_num_threads(1)
    if name == "ppo_single":
        n_envs = 1
        venv = DummyVecEnv([lambda: make_env(ENV_ID, {}, mu_jump_prob=0.0,
                                             per_step_reward=True)])
    else:
        n_envs = int(name.rsplit("_", 1)[1])
        venv = make_sb3_vec_env(ENV_ID, n_envs, seed=0, per_step_reward=True)
    hp = ppo_hyperparams(n_envs)
    rollout = hp["n_steps"] * n_envs
    rollouts = 1 if quick else 2
    model = _build_model("ppo", venv, hp, 0, None)  # as tire-env train builds it
    model.learn(rollout)  # warm-up: first rollout and update (imports, allocation)
    t0 = time.perf_counter()
    model.learn(rollouts * rollout, reset_num_timesteps=False)
    dt = time.perf_counter() - t0
    venv.close()
    return rollouts * rollout / dt


def peak_memory_mb() -> float:
    """Peak resident memory of this process [MB]: Linux's VmHWM, which exec resets (the
    ``ru_maxrss`` of a child keeps the high-water mark of the parent it was forked from);
    ``resource.getrusage`` where /proc is missing."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    import resource

    kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return kb / (1024.0 * 1024.0) if sys.platform == "darwin" else kb / 1024.0


def _child_main(name: str, quick: bool) -> None:
    out = measure(name, quick)
    out[f"peak_memory_mb_{name}"] = peak_memory_mb()
    print(json.dumps(out))


# --- the driver --------------------------------------------------------------------------------


def figure_names(quick: bool = False, ppo: bool = True) -> list[str]:
    """The figures of one run, in order."""
    names = ["cartpole_single", "cartpole_vector_1024", "single_estimated", "single_true"]
    for n in VECTOR_SIZES:
        names.append(f"vector_{n}_estimated")
    names += [f"vector_{n}_true" for n in VECTOR_SIZES]
    names.append("physics_ceiling_4096")
    names.append("sensor_cost")
    names += ["first_step_cold", "first_step_warm"]
    if ppo:
        names.append("ppo_single")
        names += [f"ppo_vector_{n}" for n in PPO_SIZES]
    return names


_FIRST_STEP = ("import gymnasium as gym, numpy as np, tire_env; "
               "env = gym.make('tire_env/ABS-v0'); env.reset(seed=0); "
               "env.step(np.array([0.5], dtype=np.float32))")


def first_step_seconds(cold: bool) -> float:
    """Wall time [s] of a fresh interpreter importing tire_env and taking the default
    env's first step; ``cold``: with an empty numba cache (a temporary NUMBA_CACHE_DIR)."""
    import tempfile

    env = _child_env()
    with tempfile.TemporaryDirectory() as tmp:
        if cold:
            env["NUMBA_CACHE_DIR"] = tmp
        else:  # fill the cache first
            subprocess.run([sys.executable, "-c", _FIRST_STEP], env=env, check=True,
                           capture_output=True, timeout=900)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", _FIRST_STEP], env=env, check=True,
                       capture_output=True, timeout=900)
        return time.perf_counter() - t0


def _child_env() -> dict[str, str]:
    env = dict(os.environ)
    env.setdefault("OMP_NUM_THREADS", "1")
    root = str(Path(__file__).resolve().parents[1])
    env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _vector_threads() -> int:
    """Threads the batched env uses by default here (``num_threads=None``)."""
    from tire_env.envs._vector_parts import _check_num_threads

    return _check_num_threads(None)


def run_child(name: str, quick: bool, timeout: float = 900.0) -> dict[str, float]:
    """Measure one figure in a fresh interpreter; returns its figures."""
    if name.startswith("first_step_"):
        return {f"{name}_s": first_step_seconds(cold=name.endswith("cold"))}
    env = _child_env()
    cmd = [sys.executable, "-m", "agents.bench", "--child", name] + (["--quick"] if quick
                                                                       else [])
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-5:]
        raise RuntimeError(f"benchmark {name!r} failed: " + " | ".join(tail))
    return json.loads(proc.stdout.strip().splitlines()[-1])


def run(quick: bool = False, ppo: bool = True, names: Sequence[str] | None = None,
        progress: Callable[[str, dict[str, float]], None] | None = None) -> dict[str, Any]:
    """All figures (each in its own child), ratios and the context of the run."""
    t0 = time.perf_counter()
    figures: dict[str, Any] = {}
    for name in names or figure_names(quick, ppo):
        res = run_child(name, quick)
        for key, val in res.items():
            figures[key if key.startswith(("peak_memory", "first_step", "sensor_"))
                    and key != "sensor_ceiling" else f"{key}_steps_per_s"] = val
        if progress is not None:
            progress(name, res)
    out = dict(figures)
    if "peak_memory_mb_vector_4096_estimated" in figures:
        out["peak_memory_mb_4096"] = figures["peak_memory_mb_vector_4096_estimated"]
    _ratios(out)
    out["meta"] = {"quick": quick, "python": platform.python_version(),
                   "machine": platform.machine(), "cpus": os.cpu_count(),
                   "threads": _vector_threads(),
                   "wall_time_s": time.perf_counter() - t0,
                   "ppo_hyperparams": {str(n): ppo_hyperparams(n) for n in (1, *PPO_SIZES)}
                   if ppo else {}}
    return out


def _ratios(out: dict[str, Any]) -> None:
    cs, cv = out.get("cartpole_single_steps_per_s"), out.get("cartpole_vector_1024_steps_per_s")
    for key in list(out):
        if not key.endswith("_steps_per_s") or key.startswith("cartpole"):
            continue
        ref = cv if key.startswith(("vector_", "physics_", "sensor_")) else cs
        if ref:
            out[key.replace("_steps_per_s", "_vs_cartpole")] = out[key] / ref
    v = out.get("vector_4096_estimated_steps_per_s")
    c = out.get("physics_ceiling_4096_steps_per_s")
    if v and c:
        out["vector_4096_estimated_vs_physics_ceiling"] = v / c
    s, p = out.get("single_estimated_steps_per_s"), out.get("vector_4096_estimated_steps_per_s")
    if s and p:
        out["vector_4096_estimated_vs_single"] = p / s
    ps, p256 = out.get("ppo_single_steps_per_s"), out.get("ppo_vector_256_steps_per_s")
    if ps and p256:
        out["ppo_vector_256_vs_single"] = p256 / ps


GOALS = (
    ("single_estimated_steps_per_s", ">=", 10_000.0),
    ("single_true_steps_per_s", ">=", 50_000.0),
    ("vector_4096_estimated_steps_per_s", ">=", 1_000_000.0),
    ("physics_ceiling_4096_steps_per_s", ">=", 5_000_000.0),
    ("vector_4096_estimated_vs_physics_ceiling", ">=", 0.5),
    ("ppo_vector_256_steps_per_s", ">=", 15_000.0),
    ("peak_memory_mb_4096", "<=", 300.0),
    ("first_step_warm_s", "<=", 2.0),
)
"""The project's performance targets (the benchmarks page's table, agents/experiments.py);
``tire-env bench`` itself prints the figures and their references only."""


def format_report(out: dict[str, Any]) -> str:
    """The figures as a table: steps per second with the CartPole reference beside each
    (× CartPole), the peak memory and the ratios between configurations."""
    rates = [k for k, v in out.items() if k.endswith("_steps_per_s") and isinstance(v, int | float)]
    lines = [f"{'steps per second':44s} {'value':>14s} {'× CartPole':>11s}"]
    for key in rates:
        ratio = out.get(key.replace("_steps_per_s", "_vs_cartpole"))
        cell = f"{ratio:>11.3f}" if isinstance(ratio, int | float) else f"{'(reference)':>11s}" \
            if key.startswith("cartpole") else f"{'':>11s}"
        lines.append(f"{key.removesuffix('_steps_per_s'):44s} {out[key]:>14,.0f} {cell}")
    mem = [k for k, v in out.items() if k.startswith("peak_memory") and isinstance(v, int | float)]
    if mem:
        lines += ["", f"{'peak memory':44s} {'MB':>14s}"]
        lines += [f"{k.removeprefix('peak_memory_mb_'):44s} {out[k]:>14,.1f}" for k in mem]
    firsts = [k for k, v in out.items() if k.startswith("first_step") and isinstance(v, float)]
    if firsts:
        lines += ["", f"{'import + first step':44s} {'s':>14s}"]
        lines += [f"{k.removesuffix('_s'):44s} {out[k]:>14.2f}" for k in firsts]
    sensor = [k for k in ("sensor_kernel_us_per_wheel_step", "sensor_normals_per_wheel_step",
                          "sensor_ns_per_normal") if isinstance(out.get(k), int | float)]
    if sensor:
        lines += ["", f"{'in-tire sensor, per wheel-step':44s} {'value':>14s}"]
        lines += [f"{k.removeprefix('sensor_'):44s} {out[k]:>14.2f}" for k in sensor]
    ratios = [k for k, v in out.items() if "_vs_" in k and not k.endswith("_vs_cartpole")
              and isinstance(v, int | float)]
    if ratios:
        lines += ["", f"{'ratios':44s} {'x':>14s}"]
        lines += [f"{k:44s} {out[k]:>14.3f}" for k in ratios]
    lines += ["", "references: × CartPole is against Gymnasium's CartPole-v1 measured in the "
              "same run — one env for the single-env and PPO rows, its vector env at N = 1024 "
              "for the vector and physics rows."]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m agents.bench``: the child entry (``--child NAME``) or a whole run."""
    import argparse

    p = argparse.ArgumentParser(prog="python -m agents.bench")
    p.add_argument("--child", metavar="NAME")
    p.add_argument("--quick", action="store_true")
    p.add_argument("--json", metavar="PATH")
    p.add_argument("--no-ppo", action="store_true")
    args = p.parse_args(argv)
    if args.child:
        _child_main(args.child, args.quick)
        return 0
    out = run(quick=args.quick, ppo=not args.no_ppo)
    print(format_report(out))
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2, sort_keys=True) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
