"""The scenario suite: controllers × surfaces (and μ-jumps) × speeds × observations.

Each episode is one ABS stop; its row holds the env's ``episode_metrics`` — stopping
distance, the ideal distance d* (the physical bound of this wheel, the distance at
which ∫2·a_max(v, x) dx reaches v₀²), efficiency d*/d, adhesion utilisation ε (ECE R13-H
style), lock-up time, slip RMSE to the peak slip — and the estimators' errors.
Output: a terminal table, JSON/CSV rows, PNG plots.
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
from tire_env.metrics import ideal_stopping_distance
from tire_env.surfaces import SURFACES, Road

ENV_ID = "tire_env/ABS-v0"
DEFAULT_SURFACES = ("dry_asphalt", "wet_asphalt", "snow", "ice", "cobblestone_wet",
                    "dry_asphalt->ice", "ice->dry_asphalt")
DEFAULT_SPEEDS_KMH = (50.0, 100.0)
JUMP_AT = 20.0
"""μ-jumps happen this far into the stop [m] — or at 40 % of the ideal stop on the first
surface if that is shorter, so the jump always falls inside the stop."""

ROW_KEYS = ("controller", "surface", "initial_speed", "observation", "episode",
            "stopping_distance_m", "ideal_distance_m", "efficiency", "adhesion_utilization",
            "lock_time_s", "max_lock_duration_s", "slip_rmse", "speed_rmse_mps", "mu_rmse",
            "load_error_pct", "stopping_time_s")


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
    keys = ("t", "v", "v_est", "w", "w_est", "slip", "slip_est", "mu", "mu_est")
    rows: list[tuple[float, ...]] = []
    r_e = env.unwrapped.vehicle.rolling_radius
    while True:
        obs, _, term, trunc, info = env.step(actor.act(obs, info))
        t, e = info["true"], info["estimated"]
        rows.append((info["time"], t["speed"], e["speed"], r_e * t["wheel_speed"],
                     r_e * e["wheel_speed"], t["slip"], e["slip"], t["mu"], e["mu"]))
        if term or trunc:
            break
    traces = {k: np.array(c) for k, c in zip(keys, zip(*rows, strict=True), strict=True)}
    m = score_episode(env, info, term)  # the scoring rl.run_scenarios uses too
    row = {
        "stopping_distance_m": m["stopping_distance"], "ideal_distance_m": m["ideal_distance"],
        "efficiency": m["efficiency"], "adhesion_utilization": m["adhesion_utilization"],
        "lock_time_s": m["lock_time"], "max_lock_duration_s": m["max_lock_duration"],
        "slip_rmse": m["slip_rmse"], "speed_rmse_mps": m["speed_rmse"], "mu_rmse": m["mu_rmse"],
        "load_error_pct": m["load_error_pct"], "stopping_time_s": m["stopping_time"],
        "finished": m["finished"],
    }
    return Episode(row, traces)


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
                        row = {"controller": c, "surface": label, "initial_speed": v_kmh,
                               "observation": obs_mode, "episode": ep, **res.row}
                        rows.append(row)
                        if keep_traces and ep == 0:
                            traces[(c, label, v_kmh, obs_mode)] = res.traces
                        if progress:
                            progress(f"{obs_mode:9s} {label:18s} {v_kmh:5.0f} km/h {c:14s} "
                                     f"eff {_cell(row['efficiency'], '.3f')}")
        env.close()
    return rows, traces


def aggregate(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Mean over episodes per (controller, surface, speed, observation), and how many of
    them finished (a stop cut by the time limit has no distance or efficiency)."""
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["controller"], r["surface"], r["initial_speed"],
                           r["observation"]), []).append(r)
    out = []
    for (c, s, v, o), rs in groups.items():
        row: dict[str, Any] = {"controller": c, "surface": s, "initial_speed": v,
                               "observation": o, "episodes": len(rs),
                               "finished": sum(bool(r["finished"]) for r in rs)}
        for k in ROW_KEYS[5:]:  # over the episodes that have the figure; None: none has
            vals = [float(r[k]) for r in rs if r[k] is not None]
            row[k] = float(np.mean(vals)) if vals else None
        out.append(row)
    return out


def _cell(value: Any, fmt: str) -> str:
    return "–" if value is None else format(value, fmt)


def format_table(rows: list[dict[str, Any]]) -> str:
    """Markdown table of the aggregated rows ("stopped": episodes that ended at
    standstill; – where a figure is not defined, e.g. no stop finished)."""
    head = ("| controller | surface | v0 km/h | obs | stopped | d [m] | d* [m] | efficiency | "
            "ε | lock [s] | slip RMSE | v̂ RMSE | μ̂ RMSE |\n|---|---|---|---|---|---|---|---|"
            "---|---|---|---|---|")
    lines = [head]
    for r in rows:
        lines.append(
            f"| {r['controller']} | {r['surface']} | {r['initial_speed']:.0f} | "
            f"{r['observation']} | {r['finished']}/{r['episodes']} | "
            f"{_cell(r['stopping_distance_m'], '.2f')} | {_cell(r['ideal_distance_m'], '.2f')} "
            f"| {_cell(r['efficiency'], '.3f')} | {_cell(r['adhesion_utilization'], '.3f')} | "
            f"{_cell(r['lock_time_s'], '.2f')} | {_cell(r['slip_rmse'], '.3f')} | "
            f"{_cell(r['speed_rmse_mps'], '.3f')} | {_cell(r['mu_rmse'], '.3f')} |")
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


def plot_scenarios(traces: dict[tuple, dict[str, np.ndarray]], out_dir: str | Path,
                   vehicle: str = "passenger_car") -> list[Path]:
    """Per scenario: speed, wheel speed and slip traces of every controller, and the
    μ–slip operating points over the true curve."""
    from tire_env._plotting import pyplot
    from tire_env.params import get_vehicle
    from tire_env.physics.tire import mu_slip_curve

    plt = pyplot()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    scen: dict[tuple, dict[str, dict[str, np.ndarray]]] = {}
    for (c, s, v, o), tr in traces.items():
        scen.setdefault((s, v, o), {})[c] = tr
    car = get_vehicle(vehicle)
    paths = []
    for (s, v, o), by_c in scen.items():
        fig, axes = plt.subplots(2, 2, figsize=(12, 8))
        for c, tr in by_c.items():
            (ln,) = axes[0, 0].plot(tr["t"], tr["v"], label=c)
            axes[0, 0].plot(tr["t"], tr["w"], ":", color=ln.get_color(), lw=1)
            axes[0, 1].plot(tr["t"], tr["slip"], color=ln.get_color(), label=c)
            axes[1, 0].plot(tr["t"], tr["mu"], color=ln.get_color(), label=c)
            axes[1, 1].plot(-tr["slip"], -tr["mu"], ".", ms=2, color=ln.get_color(), label=c)
        k = np.linspace(0, 1, 201)
        for name in s.split("->"):
            axes[1, 1].plot(k, -mu_slip_curve(name, -k, normal_load=car.normal_load,
                                              speed=v / 3.6 / 2, tire=car.tire), "k-", lw=1)
        axes[0, 0].set(xlabel="t [s]", ylabel="v (solid), R·ω (dotted) [m/s]")
        axes[0, 1].set(xlabel="t [s]", ylabel="slip κ [-]", ylim=(-1.05, 0.05))
        axes[1, 0].set(xlabel="t [s]", ylabel="μ [-]")
        axes[1, 1].set(xlabel="brake slip −κ [-]", ylabel="−μ [-]", xlim=(0, 1))
        for ax in axes.flat:
            ax.grid(alpha=0.3)
        axes[0, 0].legend(fontsize=8)
        fig.suptitle(f"{s}, {v:.0f} km/h, {o} observations")
        name = f"{s.replace('->', '_to_')}_{v:.0f}kmh_{o}.png"
        fig.savefig(out / name, dpi=90, bbox_inches="tight")
        plt.close(fig)
        paths.append(out / name)
    return paths


def run_compare(args: Any, out: Callable[[str], None] = print) -> int:
    """The ``tire-env compare`` command (args from :mod:`agents.cli`)."""
    t0 = time.perf_counter()
    rows, traces = compare(args.controllers, args.surfaces, args.speeds, args.observations,
                           episodes=args.episodes, seed=args.seed, policy_path=args.policy,
                           keep_traces=bool(args.plots),
                           progress=(lambda s: out("  " + s)) if args.verbose else None)
    agg = aggregate(rows)
    out(format_table(agg))
    if args.json:
        out(f"wrote {write_json(agg, args.json)}")
    if args.csv:
        out(f"wrote {write_csv(agg, args.csv)}")
    if args.plots:
        paths = plot_scenarios(traces, args.plots)
        out(f"wrote {len(paths)} plots to {args.plots}/")
    out(f"({len(rows)} episodes in {time.perf_counter() - t0:.1f} s)")
    return 0
