"""The scenario suites: controllers × surfaces (and μ-jumps) × speeds × observations.

Two tasks (:data:`SUITES`). ``abs`` (the default): each episode is one ABS stop; its row
holds the env's ``episode_metrics`` — stopping distance, the ideal distance d* (the
physical bound of this wheel, the distance at which ∫2·a_max(v, x) dx reaches v₀²),
efficiency d*/d, adhesion utilisation ε (ECE R13-H style), lock-up time, slip RMSE to
the peak slip — and the estimators' errors. ``traction``: each episode is one launch of
``tire_env/Traction-v0`` from rest or a rolling start to its target speed; the row holds
the launch time, the ideal time T* (:func:`tire_env.metrics.ideal_launch`), efficiency
T*/T and what spinning costs (time and distance beyond the peak slip, the longest run
beyond it, the energy dissipated in the contact). Output: a terminal table, JSON/CSV
rows (:data:`ROW_KEYS`, :data:`TRACTION_ROW_KEYS`; a figure that does not apply is
``None`` — JSON ``null``, an empty CSV cell — never a number), and figures (one per
scenario and the headline summary, :mod:`tire_env._plotting`) as PNG, SVG or PDF.
"""

from __future__ import annotations

import csv
import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import tire_env  # noqa: F401  (registers the ids)
from agents.classical import CONTROLLERS, make_controller
from agents.scoring import score_episode
from tire_env.metrics import ideal_launch, ideal_stopping_distance
from tire_env.surfaces import SURFACES, Road

ENV_ID = "tire_env/ABS-v0"
DEFAULT_SURFACES = ("dry_asphalt", "wet_asphalt", "snow", "ice", "cobblestone_wet",
                    "dry_asphalt->ice", "ice->dry_asphalt")
DEFAULT_SPEEDS_KMH = (50.0, 100.0)
JUMP_AT = 20.0
"""μ-jumps happen this far into the stop (launch) [m] — or at 40 % of the ideal stop
(launch) on the first surface if that is shorter, so the jump always falls inside it."""

HEAD_KEYS = ("controller", "surface", "initial_speed_kmh", "observation", "observes",
             "episode", "finished")
"""The scenario columns of a row: ``observes`` says what the controller reads (the
observation mode, or the true state for the oracle), ``finished`` whether the episode
ended (stopped, or reached the launch target) before the time limit."""
ROW_KEYS = (*HEAD_KEYS, "stopping_distance_m", "ideal_distance_m", "efficiency",
            "adhesion_utilization", "lock_time_s", "max_lock_duration_s", "slip_rmse",
            "speed_rmse_mps", "mu_rmse", "load_error_pct", "stopping_time_s")
TRACTION_ROW_KEYS = (*HEAD_KEYS, "launch_time_s", "ideal_time_s", "efficiency", "distance_m",
                     "ideal_distance_m", "beyond_peak_time_s", "beyond_peak_distance_m",
                     "max_beyond_peak_s", "contact_energy_kj", "spin_time_s", "slip_rmse")
ESTIMATOR_KEYS = ("speed_rmse_mps", "mu_rmse", "load_error_pct")
TARGET_SPEED = 15.0
"""Target speed of the traction suite's launches [m/s] (the env's default)."""


@dataclass(frozen=True)
class Suite:
    """One task's scenario suite: its env, default scenarios and row layout."""

    task: str
    env_id: str
    surfaces: tuple[str, ...]
    speeds_kmh: tuple[float, ...]
    speed_limits_kmh: tuple[float, float]
    row_keys: tuple[str, ...]
    controllers: tuple[str, ...]


SUITES = {
    "abs": Suite("abs", ENV_ID, DEFAULT_SURFACES, DEFAULT_SPEEDS_KMH, (5.0, 250.0), ROW_KEYS,
                 ("full_brake", "rule_based", "pid_slip", "adaptive_slip", "oracle")),
    "traction": Suite(
        "traction", "tire_env/Traction-v0",
        ("snow", "ice", "wet_asphalt", "cobblestone_wet", "snow->wet_asphalt",
         "wet_asphalt->snow", "snow@5%"),
        (0.0, 20.0), (0.0, TARGET_SPEED * 3.6 - 1.0), TRACTION_ROW_KEYS,
        ("full_brake", "tcs", "pid_slip", "adaptive_slip", "oracle")),
}
"""The scenario suites by task: ``tire-env compare --task abs|traction``. The traction
suite launches from rest and from a 20 km/h rolling start to 15 m/s on snow, ice, wet
asphalt, wet cobblestone, μ-jumps both ways and a hill start on snow up a 5 % grade (the
multibody half car, :func:`split_grade`); full_brake is full throttle there."""


def get_suite(task: str) -> Suite:
    """The suite of ``task``, else ValueError naming the valid ones."""
    if task not in SUITES:
        raise ValueError(f"task {task!r} is not valid; choose one of {sorted(SUITES)}")
    return SUITES[task]


def split_grade(label: str) -> tuple[str, float | None]:
    """``NAME@G%`` → (NAME, G): a hill start on a grade of G % (uphill positive), run in
    the multibody world (the quasi-static one is flat); any other label → (label, None)."""
    if "@" not in label:
        return label, None
    name, _, grade = label.partition("@")
    if not grade.endswith("%"):
        raise ValueError(f"surface {label!r}: a grade is written NAME@G% (e.g. snow@5%)")
    try:
        g = float(grade[:-1])
    except ValueError:
        raise ValueError(f"surface {label!r}: the grade {grade!r} is not a number") from None
    if not (math.isfinite(g) and -30.0 <= g <= 30.0):
        raise ValueError(f"surface {label!r}: grade {g!r} % is not valid; allowed [-30, 30]")
    return name, g


def parse_surface(label: str, initial_speed: float | None = None,
                  vehicle: str = "passenger_car", task: str = "abs") -> Road:
    """``name`` → uniform road; ``A->B`` → μ-jump from A to B (see :data:`JUMP_AT`);
    ``initial_speed`` [m/s] defaults to 100 km/h (abs) or rest (traction)."""
    traction = get_suite(task).task == "traction"
    label, grade = split_grade(label)
    if grade is not None and (not traction or "->" in label):
        raise ValueError(f"surface {label!r}@{grade:g}%: a hill start is a traction scenario "
                         "on one surface (--task traction)")
    if initial_speed is None:
        initial_speed = 0.0 if traction else 100 / 3.6
    parts = label.split("->")
    for p in parts:
        if p not in SURFACES:
            raise ValueError(f"surface {p!r} in {label!r} is not valid; choose from "
                             f"{sorted(SURFACES)} or FROM->TO")
    if len(parts) == 1:
        return Road.uniform(parts[0])
    if len(parts) == 2:
        if traction:
            first = ideal_launch(initial_speed, TARGET_SPEED, parts[0], vehicle)[1]
        else:
            first = ideal_stopping_distance(initial_speed, parts[0], vehicle)
        return Road.mu_jump(parts[0], parts[1], min(JUMP_AT, 0.4 * first))
    raise ValueError(f"surface {label!r}: use NAME or FROM->TO")


@dataclass
class Episode:
    """Metrics row and per-step traces of one episode."""

    row: dict[str, Any]
    traces: dict[str, np.ndarray]


def run_episode(env: gym.Env, actor: Any, *, seed: int, options: dict[str, Any]) -> Episode:
    """One stop with ``actor.act(obs, info)``; returns its metrics and traces."""
    obs, info = env.reset(seed=seed, options=options)
    if hasattr(actor, "reset"):
        actor.reset()
    keys = ("t", "v", "v_est", "w", "w_est", "slip", "slip_est", "mu", "mu_est", "x")
    rows: list[tuple[float, ...]] = []
    r_e = env.unwrapped.vehicle.rolling_radius
    while True:
        obs, _, term, trunc, info = env.step(actor.act(obs, info))
        t, e = info["true"], info["estimated"]
        rows.append((info["time"], t["speed"], e["speed"], r_e * t["wheel_speed"],
                     r_e * e["wheel_speed"], t["slip"], e["slip"], t["mu"], e["mu"],
                     t["distance"]))
        if term or trunc:
            break
    traces = {k: np.array(c) for k, c in zip(keys, zip(*rows, strict=True), strict=True)}
    m = score_episode(env, info, term)  # the scoring rl.run_scenarios uses too
    if env.unwrapped.task == "traction":
        row = {
            "launch_time_s": m["launch_time"], "ideal_time_s": m["ideal_time"],
            # a launch cut by the time limit did not reach the target: no efficiency
            "efficiency": m["efficiency"], "distance_m": m["distance"],
            "ideal_distance_m": m["ideal_distance"],
            "beyond_peak_time_s": m["beyond_peak_time"],
            "beyond_peak_distance_m": m["beyond_peak_distance"],
            "max_beyond_peak_s": m["max_beyond_peak_duration"],
            "contact_energy_kj": m["contact_energy"] / 1e3, "spin_time_s": m["spin_time"],
            "slip_rmse": m["slip_rmse"]}
        return Episode(_applicable(row, env, term), traces)
    row = {
        "stopping_distance_m": m["stopping_distance"], "ideal_distance_m": m["ideal_distance"],
        "efficiency": m["efficiency"], "adhesion_utilization": m["adhesion_utilization"],
        "lock_time_s": m["lock_time"], "max_lock_duration_s": m["max_lock_duration"],
        "slip_rmse": m["slip_rmse"], "speed_rmse_mps": m["speed_rmse"], "mu_rmse": m["mu_rmse"],
        "load_error_pct": m["load_error_pct"], "stopping_time_s": m["stopping_time"],
    }
    return Episode(_applicable(row, env, term), traces)


def _applicable(row: dict[str, Any], env: gym.Env, terminated: bool) -> dict[str, Any]:
    """None for what does not apply: the env marks a figure it could not compute with
    −1 (all of them are ≥ 0 otherwise); the estimator errors of true observations."""
    out = {k: (None if v is None or (isinstance(v, float) and (v < 0 or not math.isfinite(v)))
               else v) for k, v in row.items()}
    if env.unwrapped.observation_mode == "true":
        out.update({k: None for k in ESTIMATOR_KEYS if k in out})
    out["finished"] = bool(terminated)
    return out


def observes(name: str, actor: Any, obs_mode: str) -> str:
    """What a controller's row observes: the env's observation mode, or what it reads
    instead (the oracle the true state and the surface's peak; PPO fed true states)."""
    if getattr(actor, "needs_true", False):
        return "true state and the surface's peak slip (info['true'], privileged)"
    if name == "ppo" and getattr(actor, "true_inputs", False):
        return "true states in place of its estimated inputs"
    return obs_mode


def make_actor(name: str, env: gym.Env, policy_path: str | None = None) -> Any:
    """A classical controller by name, or ``ppo`` (the shipped or given RL policy).

    The policy is bound to ``env`` (:meth:`agents.rl.Policy.bind`): an
    estimated-observation policy in an env that observes ``"true"`` is fed the true
    states in place of the estimates (a perfect estimator: its "true" rows show the cost
    of estimation); with ``"both"`` it reads the estimated fields, as in training.
    """
    if name in CONTROLLERS:
        return make_controller(name, env)
    if name == "ppo":
        from agents.rl import default_policy, load_policy

        policy = load_policy(policy_path or default_policy(env.unwrapped.spec.id
                                                           if env.unwrapped.spec else ENV_ID))
        true_inputs = (policy.metadata["observation"] == "estimated"
                       and env.unwrapped.observation_mode == "true")
        return policy.bind(env, true_inputs=true_inputs)
    raise ValueError(f"controller {name!r} is not valid; choose from "
                     f"{sorted(CONTROLLERS) + ['ppo']}")


def compare(controllers: Sequence[str], surfaces: Sequence[str] | None = None,
            speeds_kmh: Sequence[float] | None = None,
            observations: Sequence[str] = ("estimated",), *, episodes: int = 1, seed: int = 0,
            policy_path: str | None = None, vehicle: str = "passenger_car",
            env_kwargs: dict[str, Any] | None = None, keep_traces: bool = False,
            progress: Callable[[str], None] | None = None, task: str = "abs"
            ) -> tuple[list[dict[str, Any]], dict[tuple, dict[str, np.ndarray]]]:
    """Run the suite of ``task`` (default surfaces and speeds: the suite's); returns the
    rows and (with ``keep_traces``) the traces by (controller, surface, speed,
    observation)."""
    suite = get_suite(task)
    surfaces = suite.surfaces if surfaces is None else surfaces
    speeds_kmh = suite.speeds_kmh if speeds_kmh is None else speeds_kmh
    for s in surfaces:
        parse_surface(s, task=task)
    lo, hi = suite.speed_limits_kmh
    for v in speeds_kmh:
        if not (isinstance(v, int | float) and math.isfinite(v) and lo <= v <= hi):
            raise ValueError(f"speed {v!r} km/h is not valid for the {task} task; "
                             f"allowed [{lo:g}, {hi:g}]")
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes={episodes!r} must be a positive integer")
    rows: list[dict[str, Any]] = []
    traces: dict[tuple, dict[str, np.ndarray]] = {}
    for obs_mode in observations:
        envs: dict[float | None, tuple[gym.Env, dict[str, Any]]] = {}
        for label in surfaces:
            surface_label, grade = split_grade(label)
            if grade not in envs:
                kw = dict(env_kwargs or {})
                if grade is not None:  # a hill start: the multibody half car on its grade
                    from tire_env.physics.road_profile import RoadProfile

                    kw.update(world="multibody", road_profile=RoadProfile(grade=grade))
                env = gym.make(suite.env_id, vehicle=vehicle, observation=obs_mode, **kw)
                envs[grade] = (env, {c: make_actor(c, env, policy_path) for c in controllers})
            env, actors = envs[grade]
            for v_kmh in speeds_kmh:
                road = parse_surface(surface_label, v_kmh / 3.6, vehicle, task)
                for c, actor in actors.items():
                    for ep in range(episodes):
                        opts = {"road": road, "initial_speed": v_kmh / 3.6}
                        res = run_episode(env, actor, seed=seed + ep, options=opts)
                        row = {"controller": c, "surface": label, "initial_speed_kmh": v_kmh,
                               "observation": obs_mode,
                               "observes": observes(c, actor, obs_mode), "episode": ep,
                               **res.row}
                        row = {k: row[k] for k in suite.row_keys}
                        rows.append(row)
                        if keep_traces and ep == 0:
                            traces[(c, label, v_kmh, obs_mode)] = res.traces
                        if progress:
                            eff = row["efficiency"]
                            progress(f"{obs_mode:9s} {label:18s} {v_kmh:5.0f} km/h {c:14s} "
                                     f"eff {'-' if eff is None else f'{eff:.3f}'}"
                                     f"{'' if row['finished'] else ' (not ended)'}")
        for env, _ in envs.values():
            env.close()
    return rows, traces


def aggregate(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (controller, surface, speed, observation) (either task): the mean of every
    metric over the episodes, its sample standard deviation (``*_std``; None for one
    episode), the number of episodes and how many of them finished. A metric no episode
    has is None."""
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["controller"], r["surface"], r["initial_speed_kmh"],
                           r["observation"]), []).append(r)
    out = []
    for (c, s, v, o), rs in groups.items():
        row: dict[str, Any] = {"controller": c, "surface": s, "initial_speed_kmh": v,
                               "observation": o, "observes": rs[0]["observes"],
                               "episodes": len(rs),
                               "finished": sum(bool(r["finished"]) for r in rs)}
        keys = (TRACTION_ROW_KEYS if "launch_time_s" in rs[0] else ROW_KEYS)[len(HEAD_KEYS):]
        for k in keys:
            vals = [float(r[k]) for r in rs if r[k] is not None]
            row[k] = float(np.mean(vals)) if vals else None
        for k in keys:
            vals = [float(r[k]) for r in rs if r[k] is not None]
            row[f"{k}_std"] = float(np.std(vals, ddof=1)) if len(vals) > 1 else None
        out.append(row)
    return out


def _cell(r: dict[str, Any], key: str, fmt: str, *, spread: bool = False) -> str:
    value = r.get(key)
    if value is None:
        return "–"
    text = format(value, fmt)
    sd = r.get(f"{key}_std")
    return f"{text} ± {format(sd, fmt)}" if spread and sd is not None else text


def _obs(r: dict[str, Any]) -> str:
    return r["observation"] if r["observes"] == r["observation"] else f"{r['observation']}*"


def _notes(rows: list[dict[str, Any]]) -> list[str]:
    notes = sorted({(r["controller"], r["observes"]) for r in rows
                    if r["observes"] != r["observation"]})
    return ([""] if notes else []) + [f"* {c} observes the {what}" for c, what in notes]


def format_table(rows: list[dict[str, Any]]) -> str:
    """Markdown table of the aggregated rows (either task): means over the episodes, d
    and efficiency ± their standard deviation; – where a figure does not apply;
    "ended" = episodes that ended before the time limit."""
    if rows and "launch_time_s" in rows[0]:
        return format_traction_table(rows)
    head = ("| controller | surface | v0 km/h | obs | ended | d [m] | d* [m] | efficiency | "
            "ε | lock [s] | slip RMSE | v̂ RMSE | μ̂ RMSE |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    lines = [head]
    for r in rows:
        lines.append(
            f"| {r['controller']} | {r['surface']} | {r['initial_speed_kmh']:.0f} | {_obs(r)} | "
            f"{r['finished']}/{r['episodes']} | "
            f"{_cell(r, 'stopping_distance_m', '.2f', spread=True)} | "
            f"{_cell(r, 'ideal_distance_m', '.2f')} | "
            f"{_cell(r, 'efficiency', '.3f', spread=True)} | "
            f"{_cell(r, 'adhesion_utilization', '.3f')} | {_cell(r, 'lock_time_s', '.2f')} | "
            f"{_cell(r, 'slip_rmse', '.3f')} | {_cell(r, 'speed_rmse_mps', '.3f')} | "
            f"{_cell(r, 'mu_rmse', '.3f')} |")
    return "\n".join(lines + _notes(rows))


def format_traction_table(rows: list[dict[str, Any]]) -> str:
    """Markdown table of aggregated traction rows."""
    lines = ["| controller | surface | v0 km/h | obs | ended | T [s] | T* [s] | efficiency | "
             "beyond peak [s] | beyond peak [m] | longest [s] | contact energy [kJ] | "
             "slip RMSE |", "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(
            f"| {r['controller']} | {r['surface']} | {r['initial_speed_kmh']:.0f} | {_obs(r)} | "
            f"{r['finished']}/{r['episodes']} | {_cell(r, 'launch_time_s', '.2f', spread=True)} | "
            f"{_cell(r, 'ideal_time_s', '.2f')} | {_cell(r, 'efficiency', '.3f', spread=True)} | "
            f"{_cell(r, 'beyond_peak_time_s', '.2f')} | "
            f"{_cell(r, 'beyond_peak_distance_m', '.1f')} | {_cell(r, 'max_beyond_peak_s', '.2f')} | "
            f"{_cell(r, 'contact_energy_kj', '.1f')} | {_cell(r, 'slip_rmse', '.3f')} |")
    return "\n".join(lines + _notes(rows))


def write_json(rows: list[dict[str, Any]], path: str | Path) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(rows, indent=2))
    return p


def write_csv(rows: list[dict[str, Any]], path: str | Path) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    with p.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    return p


def reference_curves(label: str, initial_speed_kmh: float, vehicle: str = "passenger_car",
                     *, task: str = "abs") -> list[dict[str, Any]]:
    """The μ–slip curve of each surface of a scenario at its mid speed (v₀/2 for a stop,
    halfway to the target for a launch) and the static load, with its peak slip κ*,
    labelled with both (for the figures)."""
    from tire_env.metrics import peak_at
    from tire_env.params import get_vehicle
    from tire_env.physics.tire import mu_slip_curve
    from tire_env.surfaces import get_surface

    braking = task == "abs"
    car = get_vehicle(vehicle)
    v0 = initial_speed_kmh / 3.6
    v = v0 / 2.0 if braking else (v0 + TARGET_SPEED) / 2.0
    k = np.linspace(0.0, 1.0, 801)
    out = []
    for name in split_grade(label)[0].split("->"):
        surf = get_surface(name)
        mu = np.abs(mu_slip_curve(surf, -k if braking else k, normal_load=car.normal_load,
                                  speed=v, tire=car.tire))
        _, k_pk = peak_at(surf, car, v, car.normal_load, braking=braking)
        out.append({"label": f"{name}, {3.6 * v:.0f} km/h, Fz {car.normal_load:.0f} N",
                    "slip": k, "mu": mu, "k_peak": abs(k_pk)})
    return out


def scenario_file(label: str, speed_kmh: float, obs: str, task: str = "abs") -> str:
    """The file name (without ending) of one scenario's figure."""
    prefix = "" if task == "abs" else "traction_"
    stem = label.replace("->", "_to_").replace("@", "_up_").replace("%", "pct")
    return f"{prefix}{stem}_{speed_kmh:.0f}kmh_{obs}"


def plot_scenarios(traces: dict[tuple, dict[str, np.ndarray]], out_dir: str | Path,
                   vehicle: str = "passenger_car", task: str = "abs", *, fmt: str = "png",
                   dpi: int | None = None) -> list[Path]:
    """Per scenario a figure (:func:`tire_env._plotting.scenario_figure`): a row per
    controller with speed, slip and μ, true and estimated (dashed), κ* and the μ-jump
    position, and the operating points over the labelled reference curve (brake slip
    for ``abs``, drive slip for ``traction``)."""
    from tire_env import _plotting

    out = Path(out_dir)
    scen: dict[tuple, dict[str, dict[str, np.ndarray]]] = {}
    for (c, s, v, o), tr in traces.items():
        scen.setdefault((s, v, o), {})[c] = tr
    paths = []
    what = "" if task == "abs" else "launch, "
    for (s, v, o), by_c in scen.items():
        road = parse_surface(split_grade(s)[0], v / 3.6, vehicle, task)
        jump = road.starts[1] if len(road.starts) > 1 else None
        fig = _plotting.scenario_figure(
            by_c, title=f"{what}{s}, {v:.0f} km/h, {o} observations: true (solid), "
                        f"estimated (dashed)",
            references=reference_curves(s, v, vehicle, task=task), jump_at=jump,
            braking=task == "abs")
        paths.append(_plotting.save(fig, out / scenario_file(s, v, o, task), fmt,
                                    dpi or _plotting.DEFAULT_DPI))
    return paths


def plot_summary(agg: list[dict[str, Any]], out_dir: str | Path, *, fmt: str = "png",
                 dpi: int | None = None) -> list[Path]:
    """The headline figure per observation mode: stopping distance with d* marked (launch
    time with T* for traction) and efficiency, per controller and scenario (grouped
    bars)."""
    from tire_env import _plotting

    paths = []
    traction = bool(agg) and "launch_time_s" in agg[0]
    for obs in dict.fromkeys(r["observation"] for r in agg):
        rows = [r for r in agg if r["observation"] == obs]
        n = max(r["episodes"] for r in rows)
        what = "Launch time" if traction else "Stopping distance"
        fig = _plotting.summary_figure(
            rows, title=f"{what} and efficiency, {obs} observations "
                        f"({n} episode{'s' if n > 1 else ''} per bar"
                        f"{', mean ± s.d.' if n > 1 else ''})",
            **(_plotting.TRACTION_BARS if traction else {}))
        name = f"{'traction_' if traction else ''}summary_{obs}"
        paths.append(_plotting.save(fig, Path(out_dir) / name, fmt,
                                    dpi or _plotting.DEFAULT_DPI))
    return paths


def run_compare(args: Any, out: Callable[[str], None] = print) -> int:
    """The ``tire-env compare`` command (args from :mod:`agents.cli`)."""
    t0 = time.perf_counter()
    task = getattr(args, "task", "abs")
    vehicle = getattr(args, "vehicle", None) or "passenger_car"
    run: Callable[..., Any] = compare
    extra: dict[str, Any] = {}
    if getattr(args, "ray", False):
        try:
            import ray  # noqa: F401
        except ImportError:
            raise ValueError("--ray needs the [ray] extra (pip install 'tire-env[ray]')"
                             ) from None
        from agents.ray_compare import compare_ray

        run, extra = compare_ray, {"address": getattr(args, "address", None)}
    elif getattr(args, "address", None) is not None:
        raise ValueError("--address applies to --ray only")
    rows, traces = run(args.controllers, args.surfaces, args.speeds, args.observations,
                       episodes=args.episodes, seed=args.seed, policy_path=args.policy,
                       vehicle=vehicle, keep_traces=bool(args.plots),
                       progress=(lambda s: out("  " + s)) if args.verbose else None,
                       task=task, **extra)
    agg = aggregate(rows)
    out(format_table(agg))
    if args.json:
        out(f"wrote {write_json(agg, args.json)}")
    if args.csv:
        out(f"wrote {write_csv(agg, args.csv)}")
    if args.plots:
        fmt, dpi = getattr(args, "format", "png"), getattr(args, "dpi", None)
        for p in plot_summary(agg, args.plots, fmt=fmt, dpi=dpi):
            out(f"wrote {p}")
        paths = plot_scenarios(traces, args.plots, vehicle, task, fmt=fmt, dpi=dpi)
        out(f"wrote {len(paths)} scenario figures to {args.plots}/")
    out(f"({len(rows)} episodes in {time.perf_counter() - t0:.1f} s)")
    return 0
