"""Soak test: many control steps over randomized scenarios, checking invariants.

Every episode draws a scenario — env id (ABS / Traction), vehicle preset, world
(quasi_static or multibody; multibody with a road profile in 60 % of its episodes: up to
three bumps up to the wheel's radius and as steep as allowed, an ISO 8608 section of
class A–G, or a grade; whole episodes on class H break the braked-wheel invariant, see
docs/reliability.md), road (uniform, μ-jump, patch, checkerboard), initial
speed, observation and action type, control rate, noise, domain randomisation, GNSS,
load transfer, sensor faults (none, the "random" preset or a drawn list) — and a driver
(a classical controller, random actions or a random walk). A share of the episodes runs
through the native vector env (``vectorization_mode="vector_entry_point"``), 8 envs at
a time (it supports neither the multibody world, GNSS nor faults= — the single env
covers those).

Invariants, at every step of every env: no exception; observation finite and inside its
space; reward finite; every number in ``info`` finite (estimates, truth, episode
metrics); vehicle speed ≥ 0 (multibody: ≥ −0.05 m/s, its hub rolls back a little as
the chassis pitches back after a stop; a launch on a rising road: no faster backwards
than its energy allows, :class:`RollBack`); under braking (ABS) the wheel never spins
backwards (multibody: round-off, −1e-9 rad/s); estimated speed ≥ 0.

Memory: the resident set size is sampled every ``--report`` steps; after a warm-up (the
first sample: imports, caches, the first envs of each kind) it must stay flat. The
report gives the RSS at each checkpoint, the growth from the first checkpoint to the
last, and the peak (``ru_maxrss``).

    python scripts/soak.py                      # 10⁶ steps, 2 worker processes
    python scripts/soak.py --steps 100000 --workers 1 --json soak.json

Exit code 0 when no invariant was broken, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import resource
import sys
import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

SURFACES = ("dry_asphalt", "wet_asphalt", "dry_concrete", "cobblestone_dry",
            "cobblestone_wet", "snow", "ice")
MULTIBODY_SPEED_FLOOR = -0.05
MULTIBODY_OMEGA_FLOOR = -1e-9
MAX_EPISODE = 1500  # control steps per episode (truncated beyond)
VECTOR_BUDGET = 2400  # env steps per vector-env run (8 envs × 300 steps)


def _rss_mb() -> float:
    """Current resident set size [MB] (Linux /proc; else the peak)."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except OSError:  # pragma: no cover - not Linux
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


# --- scenarios ---------------------------------------------------------------------------

def _road(rng: np.random.Generator) -> dict[str, Any]:
    from tire_env.surfaces import Road

    kind = rng.choice(["name", "name", "jump", "patch", "checkerboard"])
    a, b = (str(s) for s in rng.choice(SURFACES, size=2))
    if kind == "name":
        return {"surface": a}
    if kind == "jump":
        return {"road": Road.mu_jump(a, b, float(rng.uniform(1.0, 40.0)))}
    if kind == "patch":
        return {"road": Road.patch(a, b, float(rng.uniform(0.5, 20.0)),
                                   float(rng.uniform(0.5, 10.0)))}
    return {"road": Road.checkerboard(a, b, float(rng.uniform(0.5, 8.0)))}


def _faults(rng: np.random.Generator, gnss: bool) -> Any:
    from tire_env.envs.faults import random_faults

    u = rng.random()
    if u < 0.35:
        return None
    if u < 0.7:
        return "random"
    return list(random_faults(rng, gnss=gnss, horizon=4.0))


def _profile(rng: np.random.Generator, radius: float) -> Any:
    """A road profile of the multibody world: bumps up to the wheel's radius (as steep as
    allowed), an ISO 8608 section of class A–G, or a grade — or none."""
    from tire_env.physics.road_profile import MAX_BUMP_SLOPE, Bump, RoadProfile, RoughRoad

    u = rng.random()
    if u < 0.4:
        return None
    if u < 0.7:
        bumps = []
        for _ in range(int(rng.integers(1, 4))):
            h = float(rng.uniform(-0.5, 1.0)) * radius
            length = np.pi * abs(h) / MAX_BUMP_SLOPE * float(rng.uniform(1.0, 4.0)) + 0.05
            bumps.append(Bump(position=float(rng.uniform(0.5, 30.0)), height=h,
                              length=float(length)))
        return RoadProfile(bumps=tuple(bumps))
    if u < 0.9:
        cls = str(rng.choice(list("ABCDEFG")))  # H: outside the model (docs/reliability.md)
        return RoadProfile(rough=(RoughRoad.iso8608(cls, rng, start=float(rng.uniform(0, 5)),
                                                    length=float(rng.uniform(20, 200))),))
    return RoadProfile(grade=float(rng.uniform(-10.0, 10.0)))


def draw_scenario(rng: np.random.Generator, *, vector: bool) -> dict[str, Any]:
    """One episode's env id, keywords and driver."""
    env_id = "tire_env/ABS-v0" if rng.random() < 0.75 else "tire_env/Traction-v0"
    vehicle = str(rng.choice(["passenger_car", "passenger_car", "trailer", "robot"]))
    world = "quasi_static" if vector or rng.random() < 0.7 else "multibody"
    observation = str(rng.choice(["estimated", "estimated", "both", "true"]))
    kw: dict[str, Any] = {
        "vehicle": vehicle, "world": world, "observation": observation,
        "action_type": str(rng.choice(["continuous", "continuous", "discrete"])),
        "control_rate_hz": float(rng.choice([50.0, 100.0, 100.0, 200.0])),
        "noise": float(rng.choice([0.0, 0.5, 1.0, 1.0, 2.0, 3.0])),
        "randomize": bool(rng.random() < 0.3), **_road(rng),
    }
    if not vector:
        kw["gnss"] = bool(rng.random() < 0.2)
        if observation != "true":
            kw["faults"] = _faults(rng, kw["gnss"])
    if world == "quasi_static":
        kw["load_transfer"] = bool(rng.random() < 0.2)
    else:
        from tire_env.params import get_vehicle

        profile = _profile(rng, get_vehicle(vehicle).tire.radius)
        if profile is not None:
            kw["road_profile"] = profile
    if observation == "true" and rng.random() < 0.3:
        kw["sensor_rate_hz"] = float(rng.choice([2000.0, 5000.0]))
    top = 3.0 if vehicle == "robot" else 45.0
    if env_id == "tire_env/ABS-v0":
        lo = float(rng.uniform(1.0, top))
        kw["initial_speed"] = lo if rng.random() < 0.7 else (lo, min(1.5 * lo, 70.0))
    else:
        kw["target_speed"] = 3.0 if vehicle == "robot" else float(rng.uniform(8.0, 25.0))
        kw["initial_speed"] = float(rng.uniform(0.0, 0.3 * kw["target_speed"]))
    driver = str(rng.choice(["pid_slip", "rule_based", "adaptive_slip", "full_brake",
                             "random", "walk"]))
    if env_id == "tire_env/Traction-v0" and driver == "rule_based":
        driver = "walk"
    return {"env_id": env_id, "kwargs": kw, "driver": driver}


def _label(sc: dict[str, Any]) -> str:
    kw = dict(sc["kwargs"])
    if "road" in kw:
        kw["road"] = kw["road"].label
    if kw.get("road_profile") is not None:
        prof = kw["road_profile"]
        kw["road_profile"] = {"grade": prof.grade,
                              "bumps": [(b.position, b.height, b.length) for b in prof.bumps],
                              "rough": [r.iso_class for r in prof.rough]}
    if isinstance(kw.get("faults"), list):
        kw["faults"] = [f"{f.kind}@{f.start:.2f}+{f.duration:.2f}" for f in kw["faults"]]
    return json.dumps({"env": sc["env_id"], "driver": sc["driver"], **kw}, default=str)


# --- invariants --------------------------------------------------------------------------

def _bad_numbers(x: Any, where: str, out: list[str]) -> None:
    if isinstance(x, dict):
        for k, v in x.items():
            _bad_numbers(v, f"{where}.{k}", out)
    elif isinstance(x, list | tuple):
        for i, v in enumerate(x):
            _bad_numbers(v, f"{where}[{i}]", out)
    elif isinstance(x, np.ndarray):
        if x.dtype.kind == "f" and not np.all(np.isfinite(x)):
            out.append(where)
    elif isinstance(x, float | np.floating) and not math.isfinite(x):
        out.append(where)


class RollBack:
    """How fast a launch may roll back on a rising road. Only gravity and the rebound of
    what the car ran into drive it backwards (the drive torque is forward), so its energy
    per unit mass, e = v²/2 + g·h, never exceeds the highest it has had: back through a
    point at height h it is at most v = √(2 (e_top − g h)) (less: the wheels' spin, the
    rolling resistance, the dampers and the drive take their share). A wheel of radius R
    at x rests on the highest road within x ± R (on a kerb's flank the contact is ahead
    of the hub), which is the height taken for e_top.

    A half car launched at 2.4 m/s against a 0.25 m kerb with random throttle rolls back
    off it at −0.96 m/s (with a weak steady throttle at −2.56) — physics, where a floor
    of −0.05 m/s called it a violation. Braking (ABS) has no such allowance: a
    braked wheel holds the car."""

    def __init__(self, profile: Any, radius: float):
        from tire_env.params import GRAVITY

        self.profile, self.radius, self.e_top, self.g = profile, radius, -math.inf, GRAVITY

    @staticmethod
    def applies(profile: Any) -> bool:
        """Whether the road rises anywhere (a bump up, a rough section, an uphill)."""
        return profile is not None and (profile.grade > 0.0 or bool(profile.rough)
                                        or any(b.height > 0.0 for b in profile.bumps))

    def _road(self, xs: np.ndarray) -> np.ndarray:
        """Road height above the start's level at ``xs`` [m], the grade included."""
        return self.profile.height(xs) + self.profile.grade / 100.0 * xs

    def floor(self, distance: float, speed: float) -> float:
        """The lowest speed allowed at this distance along the road [m/s]."""
        under = float(np.max(self._road(distance + self.radius * np.linspace(-1.0, 1.0, 41))))
        self.e_top = max(self.e_top, 0.5 * speed * speed + self.g * under)
        e_here = self.g * float(self._road(np.asarray(distance, dtype=float)))
        return MULTIBODY_SPEED_FLOOR - math.sqrt(2.0 * max(self.e_top - e_here, 0.0))


def check_step(space: Any, obs: np.ndarray, reward: float, info: dict, *, multibody: bool,
               abs_task: bool, worst: dict[str, float] | None = None,
               rollback: RollBack | None = None) -> list[str]:
    """The invariants broken by one step of one env (names); ``worst`` keeps the lowest
    speed and (under braking) wheel speed seen; ``rollback``: a launch on a rising road
    may roll back as fast as gravity allows (:class:`RollBack`)."""
    bad: list[str] = []
    if not np.all(np.isfinite(obs)):
        bad.append("obs_not_finite")
    elif not space.contains(np.asarray(obs, dtype=np.float32)):
        bad.append("obs_outside_space")
    if not math.isfinite(float(reward)):
        bad.append("reward_not_finite")
    nums: list[str] = []
    _bad_numbers(info, "info", nums)
    bad += [f"not_finite:{n}" for n in nums[:3]]
    t = info["true"]
    if worst is not None:
        worst["speed"] = min(worst.get("speed", math.inf), float(t["speed"]))
        if abs_task:
            worst["wheel_speed"] = min(worst.get("wheel_speed", math.inf),
                                       float(t["wheel_speed"]))
    floor = MULTIBODY_SPEED_FLOOR if multibody else 0.0
    if rollback is not None:
        floor = rollback.floor(float(t["distance"]), float(t["speed"]))
    if t["speed"] < floor:
        bad.append("negative_speed")
    if abs_task and t["wheel_speed"] < (MULTIBODY_OMEGA_FLOOR if multibody else 0.0):
        bad.append("wheel_backwards_under_braking")
    if info["estimated"].get("speed", 0.0) < 0.0:
        bad.append("negative_estimated_speed")
    return bad


# --- drivers -----------------------------------------------------------------------------

class Driver:
    """Actions for one env: a classical controller, random actions or a random walk."""

    def __init__(self, name: str, env: Any, rng: np.random.Generator):
        from agents.classical import make_controller

        self.name, self.rng = name, rng
        self.discrete = env.unwrapped.action_type == "discrete"
        self.ctrl = make_controller(name, env) if name not in ("random", "walk") else None
        self.x = 0.0

    def reset(self) -> None:
        self.x = float(self.rng.uniform(-1, 1))
        if self.ctrl is not None:
            self.ctrl.reset()

    def act(self, obs: np.ndarray, info: dict) -> Any:
        if self.ctrl is not None:
            return self.ctrl.act(obs, info)
        if self.name == "random":
            u = float(self.rng.uniform(-1.3, 1.3))
        else:
            self.x = float(np.clip(self.x + self.rng.normal(0.0, 0.15), -1.2, 1.2))
            u = self.x
        if self.discrete:
            return int(np.clip(round(u + 1.0), 0, 2))
        return np.array([u], dtype=np.float32)


# --- the runs ----------------------------------------------------------------------------

def _single_episode(sc: dict[str, Any], seed: int, rng: np.random.Generator,
                    budget: int) -> tuple[int, list[str]]:
    import gymnasium as gym

    env = gym.make(sc["env_id"], max_episode_steps=MAX_EPISODE, **sc["kwargs"])
    try:
        base = env.unwrapped
        multibody, abs_task = base.world_kind == "multibody", base.task == "abs"
        drv = Driver(sc["driver"], env, rng)
        try:
            obs, info = env.reset(seed=seed)
        except ValueError as e:  # a hill the tire cannot climb: refused, with its reason
            if "cannot accelerate" not in str(e):
                raise
            return 0, []
        drv.reset()
        worst: dict[str, float] = {}
        profile = sc["kwargs"].get("road_profile")
        rollback = RollBack(profile, base.vehicle.tire.radius) \
            if multibody and not abs_task and RollBack.applies(profile) else None
        bad = check_step(env.observation_space, obs, 0.0, info, multibody=multibody,
                         abs_task=abs_task, worst=worst, rollback=rollback)
        n = 0
        while n < budget:
            obs, r, term, trunc, info = env.step(drv.act(obs, info))
            n += 1
            bad += check_step(env.observation_space, obs, r, info, multibody=multibody,
                              abs_task=abs_task, worst=worst, rollback=rollback)
            if term or trunc:
                break
        return n, sorted(set(bad)) + ([f"worst:{worst}"] if bad else [])
    finally:
        env.close()


def _vector_episode(sc: dict[str, Any], seed: int, rng: np.random.Generator, budget: int,
                    n_envs: int = 8) -> tuple[int, list[str]]:
    import gymnasium as gym

    envs = gym.make_vec(sc["env_id"], num_envs=n_envs,
                        vectorization_mode="vector_entry_point", **sc["kwargs"])
    try:
        space = envs.single_observation_space
        abs_task = sc["env_id"] == "tire_env/ABS-v0"
        discrete = sc["kwargs"]["action_type"] == "discrete"
        obs, info = envs.reset(seed=seed)
        bad: list[str] = []
        worst: dict[str, float] = {}
        steps = 0
        x = rng.uniform(-1, 1, n_envs)
        while steps + n_envs <= budget:
            x = np.clip(x + rng.normal(0.0, 0.15, n_envs), -1.2, 1.2)
            act = np.clip(np.round(x + 1.0), 0, 2).astype(np.int64) if discrete \
                else x.astype(np.float32)[:, None]
            obs, r, term, trunc, info = envs.step(act)
            steps += n_envs
            for i in range(n_envs):
                one = {"true": {k: v[i] for k, v in info["true"].items()},
                       "estimated": {k: v[i] for k, v in info["estimated"].items()}}
                if "episode_metrics" in info:
                    one["episode_metrics"] = {k: v[i] for k, v in
                                              info["episode_metrics"].items()}
                bad += check_step(space, obs[i], r[i], one, multibody=False,
                                  abs_task=abs_task, worst=worst)
        return steps, sorted(set(bad)) + ([f"worst:{worst}"] if bad else [])
    finally:
        envs.close()


def next_episode(rng: np.random.Generator, has_vector: bool, vector_share: float
                 ) -> tuple[dict[str, Any], int, bool]:
    """The next episode of a worker: (scenario, seed, in the vector env?). Drawn from the
    worker's scenario stream only, so episode k of a seed is known without running the
    episodes before it (``--replay``)."""
    vector = has_vector and bool(rng.random() < vector_share)
    ep_seed = int(rng.integers(0, 2**31 - 1))
    return draw_scenario(np.random.default_rng(ep_seed), vector=vector), ep_seed, vector


def run_episode(sc: dict[str, Any], ep_seed: int, vector: bool, budget: int
                ) -> tuple[int, list[str]]:
    """One episode; its driver's randomness comes from its own seed."""
    drv_rng = np.random.default_rng(ep_seed + 1)
    return (_vector_episode if vector else _single_episode)(sc, ep_seed, drv_rng, budget)


def replay(spec: str, vector_share: float) -> int:
    """Run episode ``EPISODE`` of worker seed ``SEED`` ("SEED:EPISODE") with tracebacks."""
    import gymnasium as gym

    import tire_env  # noqa: F401

    seed, k = (int(x) for x in spec.split(":"))
    rng = np.random.default_rng(seed)
    has_vector = gym.spec("tire_env/ABS-v0").vector_entry_point is not None
    for _ in range(k + 1):
        sc, ep_seed, vector = next_episode(rng, has_vector, vector_share)
    print(f"episode {k} of seed {seed}: {'vector env, ' if vector else ''}{_label(sc)}")
    n, bad = run_episode(sc, ep_seed, vector, VECTOR_BUDGET if vector else MAX_EPISODE)
    print(f"{n} steps; broken: {bad or 'nothing'}")
    return 1 if bad else 0


def run(steps: int, seed: int, report: int, vector_share: float, label: str = "",
        log: Any = print) -> dict[str, Any]:
    """Soak ``steps`` control steps; returns the summary."""
    import gymnasium as gym

    import tire_env  # noqa: F401

    has_vector = gym.spec("tire_env/ABS-v0").vector_entry_point is not None
    rng = np.random.default_rng(seed)
    done, episodes, next_report = 0, 0, report
    t0 = time.perf_counter()
    violations: list[dict[str, Any]] = []
    counts: dict[str, int] = {}
    checkpoints: list[dict[str, float]] = []
    by_kind = {"single_quasi_static": 0, "single_multibody": 0, "vector": 0}
    while done < steps:
        # the vector env takes its share of the steps (not of the episodes: its
        # episodes hold 8 envs)
        sc, ep_seed, vector = next_episode(rng, has_vector, vector_share)
        budget = min(VECTOR_BUDGET if vector else MAX_EPISODE, steps - done)
        if vector and budget < 8:
            vector, sc = False, draw_scenario(np.random.default_rng(ep_seed), vector=False)
        where = {"replay": f"python scripts/soak.py --replay {seed}:{episodes}",
                 "scenario": _label(sc), "seed": ep_seed}
        try:
            n, bad = run_episode(sc, ep_seed, vector, budget)
        except Exception as err:  # an exception is a broken invariant too
            n, bad = 1, [f"exception:{type(err).__name__}: {err}"]
            violations.append({**where, "broken": bad,
                               "traceback": traceback.format_exc(limit=-4)})
        else:
            if bad:
                violations.append({**where, "broken": bad})
        for b in bad:
            if b.startswith("worst:"):
                continue
            key = b.split(":")[0] if b.startswith("exception") else b
            counts[key] = counts.get(key, 0) + 1
        kind = "vector" if vector else f"single_{sc['kwargs']['world']}"
        by_kind[kind] += n
        done += n
        episodes += 1
        if done >= next_report or done >= steps:
            el = time.perf_counter() - t0
            cp = {"steps": done, "seconds": el, "rss_mb": _rss_mb(), "episodes": episodes,
                  "violations": len(violations)}
            checkpoints.append(cp)
            log(f"{label}{done:>9d} steps  {el:8.1f} s  {1e5 * el / done:7.1f} s/1e5  "
                f"RSS {cp['rss_mb']:7.1f} MB  episodes {episodes}  "
                f"violations {len(violations)}")
            while next_report <= done:
                next_report += report
    el = time.perf_counter() - t0
    rss = [c["rss_mb"] for c in checkpoints]
    return {"steps": done, "episodes": episodes, "seconds": el,
            "seconds_per_1e5_steps": 1e5 * el / max(done, 1), "steps_by_kind": by_kind,
            "vector_env": "included" if has_vector else "not available",
            "violations": violations, "violation_counts": counts,
            "rss_mb": rss, "rss_growth_mb": (rss[-1] - rss[0]) if len(rss) > 1 else 0.0,
            "peak_rss_mb": _peak_mb(), "checkpoints": checkpoints}


def _worker(args: tuple[int, int, int, float, int]) -> dict[str, Any]:
    steps, seed, report, share, idx = args
    return run(steps, seed, report, share, label=f"[worker {idx}] ",
               log=lambda s: print(s, flush=True))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=1_000_000, help="control steps in all")
    p.add_argument("--workers", type=int, default=2, help="processes (steps are split)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--report", type=int, default=100_000,
                   help="steps between progress lines and memory samples (per worker)")
    p.add_argument("--vector-share", type=float, default=0.05,
                   help="probability that an episode runs in the native vector env (8 envs, "
                        "2400 env steps: ≈18 %% of the steps at 0.05)")
    p.add_argument("--replay", metavar="SEED:EPISODE",
                   help="rerun one episode of a worker (as a violation record names it)")
    p.add_argument("--json", metavar="PATH", help="write the summary as JSON")
    a = p.parse_args(argv)
    if a.replay:
        parts = a.replay.split(":")
        if len(parts) != 2 or not all(x.isdigit() for x in parts):
            p.error(f"--replay={a.replay!r}: expected SEED:EPISODE (two integers)")
        return replay(a.replay, a.vector_share)
    if a.steps < 1:
        p.error(f"--steps={a.steps} must be >= 1")
    if not 1 <= a.workers <= 64:
        p.error(f"--workers={a.workers} is out of range; allowed 1 to 64")
    if a.report < 1:
        p.error(f"--report={a.report} must be >= 1")
    if not 0.0 <= a.vector_share <= 1.0:
        p.error(f"--vector-share={a.vector_share} is out of range; allowed [0, 1]")
    if a.json:
        from agents._paths import check_output

        try:  # before the run: an hour's summary is not lost to a bad path
            check_output("--json", a.json, "file")
        except ValueError as err:
            p.error(str(err))
    t0 = time.perf_counter()
    if a.workers == 1:
        results = [run(a.steps, a.seed, a.report, a.vector_share)]
    else:
        share = [a.steps // a.workers + (i < a.steps % a.workers) for i in range(a.workers)]
        seeds = np.random.SeedSequence(a.seed).spawn(a.workers)
        jobs = [(n, int(s.generate_state(1)[0]), min(a.report, n), a.vector_share, i)
                for i, (n, s) in enumerate(zip(share, seeds, strict=True))]
        with mp.get_context("spawn").Pool(a.workers) as pool:
            results = pool.map(_worker, jobs)
    wall = time.perf_counter() - t0
    steps = sum(r["steps"] for r in results)
    violations = [v for r in results for v in r["violations"]]
    counts: dict[str, int] = {}
    for r in results:
        for k, v in r["violation_counts"].items():
            counts[k] = counts.get(k, 0) + v
    cpu = sum(r["seconds"] for r in results)
    summary = {
        "steps": steps, "episodes": sum(r["episodes"] for r in results), "workers": a.workers,
        "wall_seconds": wall, "worker_seconds": cpu,
        "seconds_per_1e5_steps_per_worker": 1e5 * cpu / steps,
        "wall_seconds_per_1e5_steps": 1e5 * wall / steps,
        "steps_by_kind": {k: sum(r["steps_by_kind"][k] for r in results)
                          for k in results[0]["steps_by_kind"]},
        "vector_env": results[0]["vector_env"],
        "violation_count": len(violations), "violation_counts": counts,
        "violations": violations[:500],
        "rss_growth_mb": [r["rss_growth_mb"] for r in results],
        "rss_mb": [r["rss_mb"] for r in results],
        "peak_rss_mb": [r["peak_rss_mb"] for r in results],
    }
    print(f"\n{steps} steps in {wall:.0f} s wall ({summary['wall_seconds_per_1e5_steps']:.1f} s "
          f"per 1e5 steps; {summary['seconds_per_1e5_steps_per_worker']:.1f} s per 1e5 in "
          f"one process), {summary['episodes']} episodes, {a.workers} worker(s)")
    print(f"steps by kind: {summary['steps_by_kind']} (vector env: {summary['vector_env']})")
    for i, r in enumerate(results):
        print(f"worker {i}: RSS {', '.join(f'{x:.0f}' for x in r['rss_mb'])} MB; growth "
              f"first→last checkpoint {r['rss_growth_mb']:+.1f} MB; peak {r['peak_rss_mb']:.0f} MB")
    print(f"invariant violations: {len(violations)} {counts or ''}")
    for v in violations[:10]:
        print(f"  {v['broken']}  ({v['replay']})  {v['scenario']}")
    if a.json:
        Path(a.json).parent.mkdir(parents=True, exist_ok=True)
        Path(a.json).write_text(json.dumps(summary, indent=2, default=str) + "\n")
        print(f"wrote {a.json}")
    return 0 if not violations else 1


if __name__ == "__main__":
    sys.exit(main())
