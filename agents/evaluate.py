"""The scenario suite: controllers × surfaces (and μ-jumps) × speeds × observations.

Each episode is one ABS stop; its row holds the env's ``episode_metrics`` — stopping
distance, the ideal distance d* (the physical bound of this wheel, the distance at
which ∫2·a_max(v, x) dx reaches v₀²), efficiency d*/d, adhesion utilisation ε (ECE R13-H
style), lock-up time, slip RMSE to the peak slip — and the estimators' errors.
Output: a terminal table, JSON/CSV rows (:data:`ROW_KEYS`), and figures (one per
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
from tire_env.metrics import ideal_stopping_distance
from tire_env.surfaces import SURFACES, Road

ENV_ID = "tire_env/ABS-v0"
DEFAULT_SURFACES = ("dry_asphalt", "wet_asphalt", "snow", "ice", "cobblestone_wet",
                    "dry_asphalt->ice", "ice->dry_asphalt")
DEFAULT_SPEEDS_KMH = (50.0, 100.0)
JUMP_AT = 20.0
"""μ-jumps happen this far into the stop [m] — or at 40 % of the ideal stop on the first
surface if that is shorter, so the jump always falls inside the stop."""

ROW_KEYS = ("controller", "surface", "initial_speed_kmh", "observation", "observes",
            "episode", "finished", "stopping_distance_m", "ideal_distance_m", "efficiency",
            "adhesion_utilization", "lock_time_s", "max_lock_duration_s", "slip_rmse",
            "speed_rmse_mps", "mu_rmse", "load_error_pct", "stopping_time_s")
"""Columns of a per-episode row; a figure that does not apply (the estimator errors with
true observations, ε when no window was measured) is ``None`` (JSON ``null``, an empty
CSV cell), never a number."""
METRIC_KEYS = ROW_KEYS[7:]
ESTIMATOR_KEYS = ("speed_rmse_mps", "mu_rmse", "load_error_pct")


def parse_surface(label: str, initial_speed: float = 100 / 3.6,
                  vehicle: str = "passenger_car") -> Road:
    """``name`` → uniform road; ``A->B`` → μ-jump from A to B (see :data:`JUMP_AT`)."""
    parts = label.split("->")
    for p in parts:
        if p not in SURFACES:
            raise ValueError(f"surface {p!r} in {label!r} is not valid; choose from "
                             f"{sorted(SURFACES)} or FROM->TO")
    if len(parts) == 1:
        return Road.uniform(parts[0])
    if len(parts) == 2:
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
    m = info.get("episode_metrics") or env.unwrapped._episode_metrics()
    row = {
        "stopping_distance_m": m["stopping_distance"], "ideal_distance_m": m["ideal_distance"],
        "efficiency": m["efficiency"], "adhesion_utilization": m["adhesion_utilization"],
        "lock_time_s": m["lock_time"], "max_lock_duration_s": m["max_lock_duration"],
        "slip_rmse": m["slip_rmse"], "speed_rmse_mps": m["speed_rmse"], "mu_rmse": m["mu_rmse"],
        "load_error_pct": m["load_error_pct"], "stopping_time_s": m["stopping_time"],
    }
    # the env marks a figure it could not compute with -1 (all of them are >= 0 otherwise)
    row = {k: (None if v is None or (isinstance(v, float) and (v < 0 or not math.isfinite(v)))
               else v) for k, v in row.items()}
    if env.unwrapped.observation_mode == "true":
        row.update(dict.fromkeys(ESTIMATOR_KEYS))
    row["finished"] = bool(term)
    return Episode(row, traces)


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
        from agents.rl import load_policy

        policy = load_policy(policy_path)
        true_inputs = (policy.metadata["observation"] == "estimated"
                       and env.unwrapped.observation_mode == "true")
        return policy.bind(env, true_inputs=true_inputs)
    raise ValueError(f"controller {name!r} is not valid; choose from "
                     f"{sorted(CONTROLLERS) + ['ppo']}")


def compare(controllers: Sequence[str], surfaces: Sequence[str] = DEFAULT_SURFACES,
            speeds_kmh: Sequence[float] = DEFAULT_SPEEDS_KMH,
            observations: Sequence[str] = ("estimated",), *, episodes: int = 1, seed: int = 0,
            policy_path: str | None = None, vehicle: str = "passenger_car",
            env_kwargs: dict[str, Any] | None = None, keep_traces: bool = False,
            progress: Callable[[str], None] | None = None
            ) -> tuple[list[dict[str, Any]], dict[tuple, dict[str, np.ndarray]]]:
    """Run the suite; returns the rows and (with ``keep_traces``) the traces by
    (controller, surface, speed, observation)."""
    for s in surfaces:
        parse_surface(s)
    for v in speeds_kmh:
        if not (isinstance(v, int | float) and math.isfinite(v) and 5.0 <= v <= 250.0):
            raise ValueError(f"speed {v!r} km/h is not valid; allowed [5, 250]")
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes={episodes!r} must be a positive integer")
    rows: list[dict[str, Any]] = []
    traces: dict[tuple, dict[str, np.ndarray]] = {}
    for obs_mode in observations:
        env = gym.make(ENV_ID, vehicle=vehicle, observation=obs_mode, **(env_kwargs or {}))
        actors = {c: make_actor(c, env, policy_path) for c in controllers}
        for label in surfaces:
            for v_kmh in speeds_kmh:
                road = parse_surface(label, v_kmh / 3.6, vehicle)
                for c, actor in actors.items():
                    for ep in range(episodes):
                        opts = {"road": road, "initial_speed": v_kmh / 3.6}
                        res = run_episode(env, actor, seed=seed + ep, options=opts)
                        row = {"controller": c, "surface": label, "initial_speed_kmh": v_kmh,
                               "observation": obs_mode,
                               "observes": observes(c, actor, obs_mode), "episode": ep,
                               **res.row}
                        row = {k: row[k] for k in ROW_KEYS}
                        rows.append(row)
                        if keep_traces and ep == 0:
                            traces[(c, label, v_kmh, obs_mode)] = res.traces
                        if progress:
                            eff = row["efficiency"]
                            progress(f"{obs_mode:9s} {label:18s} {v_kmh:5.0f} km/h {c:14s} "
                                     f"eff {'-' if eff is None else f'{eff:.3f}'}"
                                     f"{'' if row['finished'] else ' (not stopped)'}")
        env.close()
    return rows, traces


def aggregate(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (controller, surface, speed, observation): the mean of every metric over the
    episodes, its sample standard deviation (``*_std``; None for one episode), the number
    of episodes and how many of them finished (the vehicle stopped). A metric no episode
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
        for k in METRIC_KEYS:
            vals = [float(r[k]) for r in rs if r[k] is not None]
            row[k] = float(np.mean(vals)) if vals else None
        for k in METRIC_KEYS:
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


def format_table(rows: list[dict[str, Any]]) -> str:
    """Markdown table of the aggregated rows (means over the episodes, d and efficiency
    ± their standard deviation; – where a figure does not apply; "stopped" = episodes
    that ended at standstill)."""
    head = ("| controller | surface | v0 km/h | obs | stopped | d [m] | d* [m] | efficiency | "
            "ε | lock [s] | slip RMSE | v̂ RMSE | μ̂ RMSE |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    lines = [head]
    for r in rows:
        obs = r["observation"] if r["observes"] == r["observation"] else f"{r['observation']}*"
        lines.append(
            f"| {r['controller']} | {r['surface']} | {r['initial_speed_kmh']:.0f} | {obs} | "
            f"{r['finished']}/{r['episodes']} | "
            f"{_cell(r, 'stopping_distance_m', '.2f', spread=True)} | "
            f"{_cell(r, 'ideal_distance_m', '.2f')} | "
            f"{_cell(r, 'efficiency', '.3f', spread=True)} | "
            f"{_cell(r, 'adhesion_utilization', '.3f')} | {_cell(r, 'lock_time_s', '.2f')} | "
            f"{_cell(r, 'slip_rmse', '.3f')} | {_cell(r, 'speed_rmse_mps', '.3f')} | "
            f"{_cell(r, 'mu_rmse', '.3f')} |")
    notes = sorted({(r["controller"], r["observes"]) for r in rows
                    if r["observes"] != r["observation"]})
    if notes:
        lines.append("")
    lines += [f"* {c} observes the {what}" for c, what in notes]
    return "\n".join(lines)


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
                     *, braking: bool = True) -> list[dict[str, Any]]:
    """The μ–slip curve of each surface of a scenario at the mid-stop speed v₀/2 and the
    static load, with its peak slip κ*, labelled with both (for the figures)."""
    from tire_env.metrics import peak_at
    from tire_env.params import get_vehicle
    from tire_env.physics.tire import mu_slip_curve
    from tire_env.surfaces import get_surface

    car = get_vehicle(vehicle)
    v = initial_speed_kmh / 3.6 / 2.0
    k = np.linspace(0.0, 1.0, 801)
    out = []
    for name in label.split("->"):
        surf = get_surface(name)
        mu = np.abs(mu_slip_curve(surf, -k if braking else k, normal_load=car.normal_load,
                                  speed=v, tire=car.tire))
        _, k_pk = peak_at(surf, car, v, car.normal_load, braking=braking)
        out.append({"label": f"{name}, {3.6 * v:.0f} km/h, Fz {car.normal_load:.0f} N",
                    "slip": k, "mu": mu, "k_peak": abs(k_pk)})
    return out


def scenario_file(label: str, speed_kmh: float, obs: str) -> str:
    """The file name (without ending) of one scenario's figure."""
    return f"{label.replace('->', '_to_')}_{speed_kmh:.0f}kmh_{obs}"


def plot_scenarios(traces: dict[tuple, dict[str, np.ndarray]], out_dir: str | Path,
                   vehicle: str = "passenger_car", *, fmt: str = "png",
                   dpi: int | None = None) -> list[Path]:
    """Per scenario a figure (:func:`tire_env._plotting.scenario_figure`): a row per
    controller with speed, slip and μ, true and estimated (dashed), κ* and the μ-jump
    position, and the operating points over the labelled reference curve."""
    from tire_env import _plotting

    out = Path(out_dir)
    scen: dict[tuple, dict[str, dict[str, np.ndarray]]] = {}
    for (c, s, v, o), tr in traces.items():
        scen.setdefault((s, v, o), {})[c] = tr
    paths = []
    for (s, v, o), by_c in scen.items():
        road = parse_surface(s, v / 3.6, vehicle)
        jump = road.starts[1] if len(road.starts) > 1 else None
        fig = _plotting.scenario_figure(
            by_c, title=f"{s}, {v:.0f} km/h, {o} observations: true (solid), estimated "
                        f"(dashed)", references=reference_curves(s, v, vehicle), jump_at=jump)
        paths.append(_plotting.save(fig, out / scenario_file(s, v, o), fmt,
                                    dpi or _plotting.DEFAULT_DPI))
    return paths


def plot_summary(agg: list[dict[str, Any]], out_dir: str | Path, *, fmt: str = "png",
                 dpi: int | None = None) -> list[Path]:
    """The headline figure per observation mode: stopping distance with d* marked and
    efficiency, per controller and scenario (grouped bars)."""
    from tire_env import _plotting

    paths = []
    for obs in dict.fromkeys(r["observation"] for r in agg):
        rows = [r for r in agg if r["observation"] == obs]
        n = max(r["episodes"] for r in rows)
        fig = _plotting.summary_figure(
            rows, title=f"Stopping distance and efficiency, {obs} observations "
                        f"({n} episode{'s' if n > 1 else ''} per bar"
                        f"{', mean ± s.d.' if n > 1 else ''})")
        paths.append(_plotting.save(fig, Path(out_dir) / f"summary_{obs}", fmt,
                                    dpi or _plotting.DEFAULT_DPI))
    return paths


def run_compare(args: Any, out: Callable[[str], None] = print) -> int:
    """The ``tire-env compare`` command (args from :mod:`agents.cli`)."""
    t0 = time.perf_counter()
    vehicle = getattr(args, "vehicle", None) or "passenger_car"
    rows, traces = compare(args.controllers, args.surfaces, args.speeds, args.observations,
                           episodes=args.episodes, seed=args.seed, policy_path=args.policy,
                           vehicle=vehicle,
                           keep_traces=bool(args.plots),
                           progress=(lambda s: out("  " + s)) if args.verbose else None)
    agg = aggregate(rows)
    out(format_table(agg))
    if args.json:
        out(f"wrote {write_json(agg, args.json)}")
    if args.csv:
        out(f"wrote {write_csv(agg, args.csv)}")
    if args.plots:
        fmt, dpi = getattr(args, "format", "png"), getattr(args, "dpi", None)
        summary = plot_summary(agg, args.plots, fmt=fmt, dpi=dpi)
        paths = plot_scenarios(traces, args.plots, vehicle, fmt=fmt, dpi=dpi)
        for p in summary:
            out(f"wrote {p}")
        out(f"wrote {len(paths)} scenario figures to {args.plots}/")
    out(f"({len(rows)} episodes in {time.perf_counter() - t0:.1f} s)")
    return 0
